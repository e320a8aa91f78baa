"""The ``"local"`` signature: what the Schrodinger diffusion says near each point, as a
distribution over the surface, compared by a transport that tolerates missing mass.

Every global signature (the spectrum, the diffused coordinates' moments, the colour statistics)
is an integral over the whole surface, and a one-sided scan changes them all. Quantities read
at a point from the diffusion over a short time do not change where the surface is unchanged
around the point (the seed paper's remark that heat-kernel quantities are robust to partiality
holds for those). The ``local`` signature keeps their distribution:

1. **cells**: the ``samples`` farthest-point sources of :func:`~o3d_schrodinger.describe` and
   their Euclidean Voronoi cells; each cell weighs its area (a fraction of the surface) and
   carries the area-weighted means of the per-point quantities below;
2. **geometry** (:func:`local_moments`): at each point ``x`` and time ``t``, the second moments
   of the coordinates under the diffusion from ``x``,
   ``G_t(x) = int k_t(x, y) (y - m_t(x)) (y - m_t(x))^T dA(y) / int k_t(x, y) dA(y)`` with
   ``m_t(x)`` the diffused position and ``k_t`` the kernel of ``e^{-tH}``, ``H`` the
   Schrodinger operator with the texture potential (the one solve of the default kind). With
   the eigenvalues ``g1 >= g2 >= g3`` of ``G_t(x)``: ``g2 / g1`` (how round the patch is),
   ``g3 / g1`` (how far it leaves its tangent plane: curvature at the scale ``sqrt(t)``) and
   ``|x - m_t(x)| / sqrt(g1 + g2 + g3)`` (how far the diffusion drifts from ``x``: ``Delta x =
   2 H n``, the mean curvature, and the boundary of a cut). All three are ratios of lengths,
   so they do not change with a rigid motion or a uniform scaling, and they are local: a cut
   changes them only within a few ``sqrt(t)`` of its edge;
3. **colour** (:func:`exposure_invariant_colours`): the colours' *pooled ranks* (every channel
   value of every point ranked among all ``3n`` of them, by area), diffused by the same
   semigroup and divided by the diffused constant (a walk absorbed at texture edges averages
   the colours it survives). A new exposure, gain, gamma or offset applied to every channel
   alike (``c -> f(c)``, ``f`` increasing) leaves the pooled ranks exactly as they were, and the
   ranks keep which channel is the brightest (a red can stays red); a cut changes them only as
   much as it changes the colour distribution (as it does an RGB histogram).

Scale from the diffusion itself, not from the area
--------------------------------------------------
A cut changes the area, and with it every global unit (``area``, ``lambda_k``): the same
``t`` in units of ``1 / lambda_k`` is a shorter time on a cut copy (``lambda_k area`` follows
Weyl's law, so a copy with 65 % of the area reads the surface at ``0.65 t``). The geometry is
therefore sampled on a log-time grid (:data:`LOG2_TIMES`, in octaves of
``T = 4 ln 10 / (lambda_k - lambda_1)``, the time where the last mode's weight is ``1e-4``), and
the distance compares windows of :data:`WINDOW` columns shifted against each other by up to
:data:`MAX_SHIFT` steps (``+-0.75`` octave of time: area ratios 0.59-1.68), taking the best: a
change of scale (a uniform scaling, a cut, the extra area of a noisy surface) is a shift in log
time (the scale-invariant heat kernel signature's idea, here without its Fourier magnitude,
which throws away more than the shift). The shift is chosen by the weighted quartiles of each
feature per column (:func:`shift_costs`) and the transport is solved at that shift and its two
neighbours.

Distance
--------
:func:`local_distance`: the partial optimal transport (POT's ``partial_wasserstein``) of
:data:`SHARED` (half) of the surface between the two cell distributions (each normalised to
mass 1), its cost divided by the mass moved, so it is the mean ground distance of the best
matching half of each surface; a copy with up to half of the surface missing can still match
its original at no cost. The ground distance between two cells is
``sqrt(w_g mean((geometry difference)^2) + w_c mean((colour difference)^2))``; the weights per
task are :data:`WEIGHTS` (``"identity"``, the default: which object is this scan of, ``w_g =
w_c = 1``, both groups being dimensionless numbers of order one; ``"category"``: geometry
only). The distance is symmetric and ``d(a, a) = 0``.

With ``potential="none"`` the diffusion is the heat semigroup and the colour is left out (zero):
the signature is geometry only.
"""

from __future__ import annotations

import math

import numpy as np

from o3d_schrodinger.signature.base import Kind

__all__ = ["LOCAL", "LocalKind", "LOG2_TIMES", "WINDOW", "MAX_SHIFT", "SHARED", "FEATURES", "WEIGHTS",
           "DEFAULT_WEIGHTS", "time_unit", "local_moments", "symmetric_eigenvalues", "pooled_ranks",
           "exposure_invariant_colours", "cells", "local_signature", "local_length",
           "split_local", "local_weights", "shift_costs", "local_distance", "local_to_many",
           "local_matrix"]

#: The geometry's times, in octaves of :func:`time_unit` (``t = T 2^u``): seven columns a
#: quarter-octave apart, from ``T / 2`` to ``1.41 T``.
LOG2_TIMES = tuple(-1.0 + 0.25 * i for i in range(7))
#: Columns compared at once, and the largest shift (in columns) between two surfaces' windows.
WINDOW, MAX_SHIFT = 3, 3
#: Fraction of each surface the partial transport matches.
SHARED = 0.5
#: The geometric features, per time.
FEATURES = ("roundness g2/g1", "thickness g3/g1", "drift |x - m_t| / sqrt(g1 + g2 + g3)")
#: Weights of the ground distance per task: ``{"geometry": w_g, "colour": w_c}``.
WEIGHTS = {"identity": {"geometry": 1.0, "colour": 1.0},
           "category": {"geometry": 1.0, "colour": 0.0}}
DEFAULT_WEIGHTS = "identity"
_NF = len(FEATURES)
_NT = len(LOG2_TIMES)
#: Values per cell: its weight, the geometry (times x features) and the colour (3).
_PER_CELL = 1 + _NT * _NF + 3


def time_unit(eigenvalues) -> float:
    """``T = 4 ln 10 / (lambda_k - lambda_1)``: the time at which the last of the ``k`` modes
    weighs ``1e-4`` against the first (Sun, Ovsjanikov and Guibas's smallest heat-kernel time).

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
        Ascending.

    Returns
    -------
    float
    """
    lam = np.asarray(eigenvalues, dtype=np.float64)
    gap = float(lam[-1] - lam[0])
    if not (np.isfinite(gap) and gap > 0):
        raise ValueError("the eigenvalues must span a positive range")
    return 4.0 * math.log(10.0) / gap


def _diffuse(eigenvalues, eigenvectors, mass, F, t):
    """``e^{-t (H - lambda_1)} F`` on the span of the eigenvectors, for each column of ``F``
    (``(n, c)``) and each time in ``t``: ``(n, len(t), c)`` (one product with the basis)."""
    phi = np.asarray(eigenvectors, dtype=np.float64)
    lam = np.asarray(eigenvalues, dtype=np.float64)
    coef = phi.T @ (np.asarray(mass, dtype=np.float64)[:, None] * F)      # (k, c)
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    w = np.exp(-np.outer(lam - lam[0], t))                                 # (k, T)
    return (phi @ (w[:, :, None] * coef[:, None, :]).reshape(len(lam), -1)).reshape(
        phi.shape[0], t.size, F.shape[1])


def symmetric_eigenvalues(a, b, c, d, e, f) -> np.ndarray:
    """Eigenvalues (descending) of the symmetric 3 x 3 matrices ``[[a, b, c], [b, d, e],
    [c, e, f]]``, in closed form (the trigonometric solution of the characteristic cubic).

    Parameters
    ----------
    a, b, c, d, e, f : array_like of float
        The entries, arrays of one shape.

    Returns
    -------
    (..., 3) float64

    Examples
    --------
    >>> symmetric_eigenvalues(*np.array([2.0, 1, 0, 2, 0, 5])[:, None]).round(12).tolist()
    [[5.0, 3.0, 1.0]]
    """
    q = (a + d + f) / 3.0
    p1 = b * b + c * c + e * e
    p2 = (a - q) ** 2 + (d - q) ** 2 + (f - q) ** 2 + 2.0 * p1
    p = np.sqrt(np.maximum(p2, 0.0) / 6.0)
    safe = np.where(p > 0, p, 1.0)
    A, D, F = (a - q) / safe, (d - q) / safe, (f - q) / safe
    B, C, E = b / safe, c / safe, e / safe
    r = 0.5 * (A * (D * F - E * E) - B * (B * F - E * C) + C * (B * E - D * C))
    phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
    e1 = q + 2.0 * p * np.cos(phi)
    e3 = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    return np.stack([e1, 3.0 * q - e1 - e3, e3], axis=-1)


def local_moments(eigenvalues, eigenvectors, mass, points, times) -> np.ndarray:
    """The three geometric features (:data:`FEATURES`) at every point and time.

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
    eigenvectors : (n, k) array_like of float
        ``M``-orthonormal.
    mass : (n,) array_like of float
    points : (n, 3) array_like of float
    times : sequence of float
        In the eigenvalues' unit of time.

    Returns
    -------
    (n, len(times), 3) float64
    """
    x = np.asarray(points, dtype=np.float64)
    m = np.asarray(mass, dtype=np.float64)
    x = (x - (m @ x) / m.sum()) / math.sqrt(m.sum())          # dimensionless, centred
    iu = np.triu_indices(3)
    Q = np.column_stack([np.ones(len(x)), x, x[:, iu[0]] * x[:, iu[1]]])   # 1, x, x x^T (10)
    C = _diffuse(eigenvalues, eigenvectors, m, Q, times)                  # (n, T, 10)
    z = C[:, :, :1]
    z = np.where(np.abs(z) > 1e-300, z, 1e-300)
    mu = C[:, :, 1:4] / z
    S = C[:, :, 4:] / z                                       # xx, xy, xz, yy, yz, zz
    cov = [S[:, :, j] - mu[:, :, a] * mu[:, :, b] for j, (a, b) in enumerate(zip(*iu))]
    g = np.maximum(symmetric_eigenvalues(*cov), 0.0)          # (n, T, 3), g1 >= g2 >= g3
    g1 = np.maximum(g[..., 0], 1e-300)
    drift = np.linalg.norm(x[:, None, :] - mu, axis=2)
    return np.stack([g[..., 1] / g1, g[..., 2] / g1,
                     drift / np.sqrt(np.maximum(g.sum(axis=2), 1e-300))], axis=2)


def pooled_ranks(colors, mass) -> np.ndarray:
    """Each channel value's rank among all ``3n`` channel values of the surface, by area: the
    fraction of the (area-weighted) values below it plus half of those equal to it, in
    ``[0, 1]``.

    Any increasing ``f`` applied to every channel (``c -> f(c)``: exposure, gain, gamma, offset)
    leaves them unchanged.

    Parameters
    ----------
    colors : (n, 3) array_like of float
    mass : (n,) array_like of float

    Returns
    -------
    (n, 3) float64

    Examples
    --------
    >>> pooled_ranks([[0.1, 0.5, 0.9], [0.5, 0.5, 0.2]], [1.0, 1.0]).round(4).tolist()
    [[0.0833, 0.5833, 0.9167], [0.5833, 0.5833, 0.25]]
    """
    c = np.asarray(colors, dtype=np.float64)
    v = c.ravel()
    w = np.repeat(np.asarray(mass, dtype=np.float64), c.shape[1])
    uniq, inverse = np.unique(v, return_inverse=True)
    per = np.bincount(inverse, weights=w, minlength=uniq.size)
    below = np.cumsum(per) - per
    rank = (below + 0.5 * per) / w.sum()
    return rank[inverse].reshape(c.shape)


def exposure_invariant_colours(eigenvalues, eigenvectors, mass, colors, t) -> np.ndarray:
    """The pooled ranks (:func:`pooled_ranks`) diffused over the time ``t`` and divided by the
    diffused constant.

    Parameters
    ----------
    eigenvalues, eigenvectors, mass
        As :func:`local_moments`.
    colors : (n, 3) array_like of float
    t : float

    Returns
    -------
    (n, 3) float64
    """
    m = np.asarray(mass, dtype=np.float64)
    R = pooled_ranks(colors, m)
    D = _diffuse(eigenvalues, eigenvectors, m, np.column_stack([np.ones(len(m)), R]), [t])[:, 0]
    z = np.where(np.abs(D[:, :1]) > 1e-300, D[:, :1], 1e-300)
    return D[:, 1:] / z


def cells(points, mass, sources) -> tuple:
    """The Euclidean Voronoi cells of ``sources``: each point's cell and each cell's area.

    Parameters
    ----------
    points : (n, 3) array_like of float
    mass : (n,) array_like of float
    sources : (m,) array_like of int

    Returns
    -------
    label : (n,) int64
        The cell (index into ``sources``) of each point.
    area : (m,) float64
    """
    p = np.asarray(points, dtype=np.float64)
    src = np.asarray(sources, dtype=np.int64)
    n = len(p)
    cols = [np.ascontiguousarray(p[:, j]) for j in range(p.shape[1])]
    best, d, tmp = np.full(n, np.inf), np.empty(n), np.empty(n)
    closer = np.empty(n, dtype=bool)
    label = np.zeros(n, dtype=np.int64)
    for j, s in enumerate(src):       # ties go to the earlier source
        np.subtract(cols[0], p[s, 0], out=d)
        np.multiply(d, d, out=d)
        for c in range(1, len(cols)):
            np.subtract(cols[c], p[s, c], out=tmp)
            np.multiply(tmp, tmp, out=tmp)
            np.add(d, tmp, out=d)
        np.less(d, best, out=closer)
        np.copyto(best, d, where=closer)
        label[closer] = j
    area = np.bincount(label, weights=np.asarray(mass, dtype=np.float64), minlength=len(src))
    return label, area


def _cell_means(F, label, mass, area):
    out = np.zeros((len(area), F.shape[1]))
    np.add.at(out, label, F * np.asarray(mass, dtype=np.float64)[:, None])
    return out / np.maximum(area, 1e-300)[:, None]


def local_length(cells_count: int) -> int:
    """Length of a ``local`` signature of ``cells_count`` cells.

    Parameters
    ----------
    cells_count : int

    Returns
    -------
    int
    """
    return int(cells_count) * _PER_CELL


def local_signature(eigenvalues, eigenvectors, mass, points, sources, colors=None, *,
                    cells_count: int | None = None) -> np.ndarray:
    """The ``local`` signature (module docstring).

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
        Ascending, of the operator whose eigenvectors are given (with the texture potential, or
        without).
    eigenvectors : (n, k) array_like of float
        ``M``-orthonormal.
    mass : (n,) array_like of float
        Lumped mass.
    points : (n, 3) array_like of float
    sources : (m,) array_like of int
        The cells' sources (farthest-point samples).
    colors : (n, 3) array_like of float, optional
        None: the colour part is zero (geometry only).
    cells_count : int, optional
        The cells the signature holds (default ``m``): a surface with fewer sources (fewer
        points than ``samples``) gets cells of weight 0, so every signature of one ``samples``
        has one length.

    Returns
    -------
    (cells_count * (1 + 3 len(LOG2_TIMES) + 3),) float64
        Per cell: its fraction of the area, the geometry (time-major) and the colour; cells in
        the order of ``sources``.
    """
    m = np.asarray(mass, dtype=np.float64)
    T = time_unit(eigenvalues)
    label, area = cells(points, m, sources)
    geo = local_moments(eigenvalues, eigenvectors, m, points, [T * 2.0 ** u for u in LOG2_TIMES])
    n = len(m)
    G = _cell_means(geo.reshape(n, -1), label, m, area)
    if colors is None:
        C = np.zeros((len(area), 3))
    else:
        C = _cell_means(exposure_invariant_colours(eigenvalues, eigenvectors, m, colors, T),
                        label, m, area)
    out = np.column_stack([area / area.sum(), G, C])
    count = len(area) if cells_count is None else int(cells_count)
    if count < len(area):
        raise ValueError(f"{len(area)} sources do not fit in {count} cells")
    if count > len(area):
        out = np.vstack([out, np.zeros((count - len(area), out.shape[1]))])
    return out.ravel()


def split_local(signature) -> tuple:
    """The cells of one ``local`` signature.

    Parameters
    ----------
    signature : (L,) array_like of float

    Returns
    -------
    weights : (m,) float64
    geometry : (m, len(LOG2_TIMES), 3) float64
    colour : (m, 3) float64

    Raises
    ------
    ValueError
        A length that is not a whole number of cells.
    """
    s = np.asarray(signature, dtype=np.float64).ravel()
    if s.size == 0 or s.size % _PER_CELL:
        raise ValueError(f"a 'local' signature has {_PER_CELL} values per cell, got {s.size} "
                         "values")
    c = s.reshape(-1, _PER_CELL)
    return c[:, 0], c[:, 1:1 + _NT * _NF].reshape(-1, _NT, _NF), c[:, 1 + _NT * _NF:]


def local_weights(weights=None) -> dict:
    """The weights of the ground distance.

    Parameters
    ----------
    weights : str, dict or None
        A task of :data:`WEIGHTS`, ``{"geometry": w_g, "colour": w_c}`` (a missing group
        weighs 0), or None for :data:`DEFAULT_WEIGHTS`.

    Returns
    -------
    dict
        ``{"geometry": w_g, "colour": w_c}``.

    Raises
    ------
    ValueError
        An unknown task or group, or a weight that is negative or not finite, or both zero.
    """
    if weights is None:
        weights = DEFAULT_WEIGHTS
    if isinstance(weights, str):
        if weights not in WEIGHTS:
            raise ValueError(f"weights of a 'local' signature must be one of {tuple(WEIGHTS)} "
                             f"or a dict of 'geometry' and 'colour' weights, got {weights!r}")
        weights = WEIGHTS[weights]
    if not isinstance(weights, dict):
        raise ValueError(f"weights of a 'local' signature must be one of {tuple(WEIGHTS)} or a "
                         f"dict, got {type(weights).__name__}")
    unknown = sorted(set(weights) - {"geometry", "colour"})
    if unknown:
        raise ValueError(f"unknown group(s) {unknown} of a 'local' signature; the groups are "
                         "('geometry', 'colour')")
    out = {}
    for name in ("geometry", "colour"):
        w = weights.get(name, 0.0)
        if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(w) and w >= 0):
            raise ValueError(f"the weight of {name!r} must be a finite number >= 0, got {w!r}")
        out[name] = float(w)
    if not any(out.values()):
        raise ValueError("the geometry and colour weights of a 'local' signature cannot both be 0")
    return out


def _columns(s):
    """The windows of columns compared at shift ``s``: ``(first of a, first of b)``; the set of
    pairs is closed under swapping ``a`` and ``b`` with ``s -> -s``."""
    c = (_NT - WINDOW) // 2
    return c - (s // 2), c + (-(-s // 2))


_SHIFTS = tuple(range(-MAX_SHIFT, MAX_SHIFT + 1))
_QUARTILES = (0.25, 0.5, 0.75)


def _quartiles(w, geo):
    """``(times, 3, 3)`` weighted quartiles of each feature per column."""
    out = np.empty((geo.shape[1], geo.shape[2], len(_QUARTILES)))
    for i in range(geo.shape[1]):
        for f in range(geo.shape[2]):
            order = np.argsort(geo[:, i, f], kind="stable")
            cw = np.cumsum(w[order])
            out[i, f] = np.interp(_QUARTILES, cw / cw[-1], geo[order, i, f])
    return out


def shift_costs(qa, qb) -> np.ndarray:
    """The L1 difference of the quartiles of two surfaces' windows at each shift.

    Parameters
    ----------
    qa, qb : (len(LOG2_TIMES), 3, 3) array_like of float
        The area-weighted quartiles of each feature per column of two signatures.

    Returns
    -------
    (2 MAX_SHIFT + 1,) float64
        For the shifts ``-MAX_SHIFT..MAX_SHIFT``.
    """
    out = []
    for s in _SHIFTS:
        p, q = _columns(s)
        out.append(float(np.abs(qa[p:p + WINDOW] - qb[q:q + WINDOW]).sum()))
    return np.asarray(out)


class _Prepared:
    """One signature, split and with its quartiles."""

    def __init__(self, signature):
        w, self.geo, self.col = split_local(signature)
        total = w.sum()
        if not (np.all(np.isfinite(w)) and np.all(w >= 0) and total > 0):
            raise ValueError("the cell weights of a 'local' signature must be >= 0, not all 0")
        self.w = w / total
        self.q = _quartiles(self.w, self.geo)


def _partial_cost(a, b, M):
    import ot

    if SHARED >= 1:
        return float(ot.emd2(a, b, M))
    G = ot.partial.partial_wasserstein(a, b, M, m=SHARED)
    return float(np.sum(G * M) / SHARED)


def _pair(A: _Prepared, B: _Prepared, w: dict) -> float:
    if A.geo.shape[1:] != B.geo.shape[1:]:
        raise ValueError("'local' signatures of different layouts cannot be compared")
    colour = 0.0
    if w["colour"]:
        diff = A.col[:, None, :] - B.col[None, :, :]
        colour = w["colour"] * np.mean(diff * diff, axis=2)
    if not w["geometry"]:
        return _partial_cost(A.w, B.w, np.sqrt(colour + np.zeros((len(A.w), len(B.w)))))
    k = int(np.argmin(shift_costs(A.q, B.q)))
    best = np.inf
    for s in _SHIFTS[max(0, k - 1):k + 2]:
        p, q = _columns(s)
        ga = A.geo[:, p:p + WINDOW].reshape(len(A.w), -1)
        gb = B.geo[:, q:q + WINDOW].reshape(len(B.w), -1)
        diff = ga[:, None, :] - gb[None, :, :]   # differences, not the Gram trick: exact zeros
        M = np.sqrt(w["geometry"] * np.mean(diff * diff, axis=2) + colour)
        best = min(best, _partial_cost(A.w, B.w, M))
    return best


def local_distance(a, b, weights=None) -> float:
    """The distance of two ``local`` signatures (module docstring).

    Parameters
    ----------
    a, b : (L,) array_like of float
        ``local`` signatures (their cell counts may differ).
    weights : str, dict or None
        :func:`local_weights`.

    Returns
    -------
    float
        ``>= 0``; 0 for ``a`` equal to ``b``.
    """
    w = local_weights(weights)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape == b.shape and np.array_equal(a, b):
        return 0.0
    return _pair(_Prepared(a), _Prepared(b), w)


def local_to_many(query, signatures, weights=None) -> np.ndarray:
    """``(N,)`` distances from ``query`` to each of ``signatures`` (:func:`local_distance`).

    Parameters
    ----------
    query : (L,) array_like of float
    signatures : sequence of (L_i,) array_like of float, or (N, L) array
    weights : str, dict or None

    Returns
    -------
    (N,) float64
    """
    w = local_weights(weights)
    q = np.asarray(query, dtype=np.float64)
    Q = _Prepared(q)
    out = np.empty(len(signatures))
    for i, s in enumerate(signatures):
        s = np.asarray(s, dtype=np.float64)
        out[i] = 0.0 if s.shape == q.shape and np.array_equal(s, q) else _pair(Q, _Prepared(s), w)
    return out


def local_matrix(signatures, weights=None) -> np.ndarray:
    """``(N, N)`` symmetric distances between ``signatures`` (zero diagonal).

    Parameters
    ----------
    signatures : sequence of (L_i,) array_like of float, or (N, L) array
    weights : str, dict or None

    Returns
    -------
    (N, N) float64
    """
    w = local_weights(weights)
    P = [_Prepared(s) for s in signatures]
    n = len(P)
    D = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            D[i, j] = D[j, i] = _pair(P[i], P[j], w)
    return D


class LocalKind(Kind):
    """The distribution of local features over farthest-point cells (module docstring),
    compared by partial optimal transport at the best log-time shift. Its eigen-solve is the
    operator's with the texture potential (the default kind's: one solve)."""

    name = "local"
    distance = "partial transport of the local features"
    column = "partial OT"
    description = ("'local' (the distribution of local features, compared by partial "
                   "transport: a partial, noisy, relit or sparse scan finds its object)")
    options = ("samples",)
    tasks = WEIGHTS
    default_task = DEFAULT_WEIGHTS
    record_keys = ("local",)

    def length(self, options):
        return local_length(options["samples"])

    def check(self, disc):
        if disc.mass is None:
            raise ValueError(f"{disc.source}: signature 'local' needs an operator with a mass "
                             f"matrix (operator='cotangent'), not {disc.operator!r}")

    def compute(self, ctx):
        from o3d_schrodinger import progress

        disc, options = ctx.disc, ctx.options
        textured = options.potential != "none" and disc.data.colors is not None
        with progress.stage("local", f"local features of {disc.n} points in "
                            f"{len(ctx.samples)} cells"):
            sig = local_signature(ctx.eigenvalues, ctx.eigenvectors, disc.mass, disc.points,
                                  ctx.samples, disc.data.colors if textured else None,
                                  cells_count=options.samples)
        ctx.lap("local")
        record = {"local": {"cells": int(options.samples), "log2_times": list(LOG2_TIMES),
                            "time_unit": time_unit(ctx.eigenvalues), "window": WINDOW,
                            "max_shift": MAX_SHIFT, "shared": SHARED,
                            "features": list(FEATURES),
                            "colour": "pooled ranks, diffused" if textured else None}}
        return sig, record

    def matrix(self, signatures, *, bins=None, method="closed-form", weights=None):
        return local_matrix(self.stack(signatures), weights)

    def to_many(self, query, signatures, *, bins=None, weights=None):
        q, H = self.query_and_stack(query, signatures)
        return local_to_many(q, H, weights)

    def pair(self, a, b, *, bins=None, weights=None):
        a, b = self.two(a, b)
        return local_distance(a, b, weights)


#: The ``"local"`` kind.
LOCAL = LocalKind()
