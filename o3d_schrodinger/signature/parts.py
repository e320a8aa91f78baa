"""The ``"parts"`` signature: geometry and texture kept apart, each read off the diffusion.

One spectrum that mixes geometry and texture has to trade one against the other: a potential
weak enough to keep the classes of shapes apart moves the spectrum by a few per cent of a
typical distance, one strong enough to tell two paint jobs of one geometry apart drowns the
geometry. The ``parts`` signature keeps four dimensionless parts side by side, and its distance
(:mod:`~o3d_schrodinger.signature.kinds`) weighs them per task:

1. **spectrum**: ``log(lambda_j area / (4 pi j))``, ``j = 2..k``, of the operator *without*
   potential (``V = 0``): ShapeDNA relative to Weyl's law, so that a difference is a relative
   difference of eigenvalues;
2. **shape**: for each time ``t`` of :data:`SHAPE_TIMES` (in ``1 / lambda_u = area``), the
   logarithms of the three eigenvalues (descending) of
   ``G(t) = sum_j exp(-lambda_j t) c_j c_j^T / area^2`` with ``c_j = int (x - xbar) phi_j dA``:
   the second moments of the coordinate functions diffused by the heat semigroup (``t = 0``:
   their projection on the ``k`` modes). The coordinates are the quantity every surface
   diffuses (``Delta x = 2 H n``); what the intrinsic spectrum cannot see, how the surface sits
   in space (a plate against a bowl), is in their coefficients, and the eigenvalues of ``G``
   do not change with a rotation;
3. **colour**: for each ``tau`` of :data:`TEXTURE_TIMES` (in squared texture lengths), the six
   entries of ``C(tau) = F^T M (M + tau H)^-1 M F / area``, ``F`` the RGB colours and
   ``H = K + M diag(V)`` the Schrodinger operator with the texture potential: the colours
   diffused by the Schrodinger semigroup (the resolvent is its Laplace transform in time), a
   walk absorbed where the texture has edges;
4. **survival**: for the same ``tau``, the area-weighted quantiles at :data:`LEVELS` of
   ``s_tau = (M + tau H)^-1 M 1``: by Feynman-Kac, the probability that a walk from each point
   survives the potential over an exponential time of mean ``tau``. It is 1 without texture
   and falls near colour edges: its distribution over the surface says how much of the surface
   lies near edges, at three scales;
5. **potential**: what the potential does to the spectrum, ``(mu_j - lambda_j) area`` for
   ``j = 2..k``, with ``mu`` the Rayleigh-Ritz eigenvalues of ``H`` on the span of the ``k``
   eigenfunctions of part 1 (the eigenvalues of ``diag(lambda) + Phi^T M diag(V) Phi``, a
   ``k x k`` matrix; to first order in ``V`` the shifts ``int V phi_j^2 dA``). It does not
   depend on the basis chosen inside a repeated eigenvalue.

Parts 3 to 5 need a texture potential; with ``potential="none"`` they are zero, so the
signature is geometry only. Every part is invariant to rigid motions, uniform scaling and the
vertex order, and, up to discretisation error, to remeshing and to sampling as a point cloud.
One eigen-solve (``V = 0``) serves parts 1, 2 and 5; parts 3 and 4 take one sparse
factorisation of ``M + tau H`` per ``tau`` (four right-hand sides each).

Strength of the potential
-------------------------
With the cotangent operator ``lambda_u = 1 / area`` exactly, and ``alpha = alpha0 lambda_u``.
What the texture does to a walk is set by ``tau V``, not by the spectrum's scale: over the
resolvent's time ``tau`` a walk that stays where ``log(1 + beta |grad I|) = 1`` survives with
probability ``1 / (1 + tau alpha)``. With ``tau = (1, 4, 16) ell^2`` and ``ell = 0.05 sqrt(area)``
the default ``alpha0 = 100`` gives ``tau alpha = 0.25, 1, 4``: weak, comparable and strong
absorption, so the three scales read the texture from its finest edges to its large regions.
(The spectrum of ``K + M V`` is the wrong place for it: at ``alpha0 = 100`` the texture shifts
the cotangent eigenvalues by about half an eigenvalue spacing ``4 pi / area`` on average, and
the shifts differ between modes by a tenth of a spacing; Belkin's earlier operator, whose unit
``kappa / area`` was about 15 times larger against its own spacing, shifted them by about 12
spacings, 4 apart. That is the strength the texture lost with the operator; the README,
"Signatures", has the measurement.)

Distance
--------
``sum_p w_p rms_p / s_p`` over the five parts, ``rms_p`` the root mean square difference of
part ``p``'s values, ``s_p`` its unit (:data:`PART_SCALES`: the median distance between two
objects of the real-scan development set, rounded) and ``w_p`` the weight of the task
(:data:`WEIGHTS`). The same number for a pair, a matrix and a query: nothing depends on the
collection.

Weights of the parts signature, per task
----------------------------------------
Each part is first divided by its unit (:data:`PART_SCALES`), so a weight of 1 makes a typical
difference between two objects count 1. Two choices remain, and they depend on the task:

* whether the **shape** part (the coordinates' moments: how the surface sits in space) counts.
  It tells a plate from a bowl and a mug from a can, which the intrinsic spectrum cannot, but it
  changes with the pose of an articulated shape;
* how much the **texture** parts (colour, survival, potential) count against the geometry.

``"category"`` (the default): kinds of rigid objects (real scans): shape 1, texture 0.1, enough
to break ties without letting a paint job outweigh a shape; it also finds a decimated copy or a
sampled cloud of a scan among the others. ``"articulated"``: kinds of shapes in other poses
(TOSCA, the Sumner-Popovic poses): shape 0, texture 0.1. ``"texture"``: classes that only the
paint separates (one geometry painted in two ways): shape 0, texture 2. The texture weight of
``"category"`` was chosen on the real-scan development set (leave-one-out), the others on the
procedural fair sets (README, "Signatures").
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from o3d_schrodinger import progress
from o3d_schrodinger.discretization.mass import mass_diagonal
from o3d_schrodinger.signature.base import Kind
from o3d_schrodinger.types import Weights, WeightsTask

__all__ = ["PART_NAMES", "SHAPE_TIMES", "TEXTURE_TIMES", "LEVELS", "parts_length", "part_slices",
           "split_parts", "spectrum_part", "shape_part", "texture_parts", "potential_part",
           "weighted_quantiles", "PART_SCALES", "WEIGHTS", "DEFAULT_WEIGHTS", "part_weights",
           "part_distances", "PartsKind", "PARTS"]

#: The parts, in the order they are stored.
PART_NAMES = ("spectrum", "shape", "colour", "survival", "potential")
#: Times of the shape part, in ``1 / lambda_u`` (``area`` for the cotangent operator): all
#: ``k`` modes, then about the first 8 and the first 2 (``exp(-4 pi j t)`` at ``t = 0.01`` and
#: ``0.04``).
SHAPE_TIMES = (0.0, 0.01, 0.04)
#: Resolvent times of the colour and survival parts, in squared texture lengths ``ell^2``.
TEXTURE_TIMES = (1.0, 4.0, 16.0)
#: Quantile levels of the survival part.
LEVELS = tuple(np.round(np.linspace(0.05, 0.95, 10), 2).tolist())
_IU = np.triu_indices(3)


def parts_length(k: int) -> dict:
    """``{part: length}`` of a ``parts`` signature with ``k`` eigenvalues.

    Parameters
    ----------
    k : int
        Eigenpairs (at least 2).

    Returns
    -------
    dict
    """
    return {"spectrum": int(k) - 1, "shape": 3 * len(SHAPE_TIMES),
            "colour": 6 * len(TEXTURE_TIMES), "survival": len(LEVELS) * len(TEXTURE_TIMES),
            "potential": int(k) - 1}


def part_slices(length: int) -> dict:
    """``{part: slice}`` of a ``parts`` signature of ``length`` values.

    Parameters
    ----------
    length : int
        The signature's length (the spectrum part is what the fixed parts leave).

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        Too short for a ``parts`` signature.
    """
    fixed = sum(v for p, v in parts_length(2).items() if p not in ("spectrum", "potential"))
    if length < fixed + 2 or (length - fixed) % 2:
        raise ValueError(f"a 'parts' signature has {fixed} + 2 (k - 1) values for k eigenpairs, "
                         f"got {length}")
    sizes = parts_length((length - fixed) // 2 + 1)
    out, start = {}, 0
    for name in PART_NAMES:
        out[name] = slice(start, start + sizes[name])
        start += sizes[name]
    return out


def split_parts(signature) -> dict:
    """``{part: values}`` of one ``parts`` signature or a stack of them (last axis).

    Parameters
    ----------
    signature : (..., L) array_like of float

    Returns
    -------
    dict of (..., n_part) float64
    """
    s = np.asarray(signature, dtype=np.float64)
    return {name: s[..., sl] for name, sl in part_slices(s.shape[-1]).items()}


def spectrum_part(eigenvalues, area: float) -> np.ndarray:
    """``log(lambda_j area / (4 pi j))`` for ``j = 2..k`` (floored at ``1e-6``).

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
        Ascending eigenvalues of the operator without potential, in the unit where
        ``lambda area`` follows Weyl's law (``kappa = 1``).
    area : float

    Returns
    -------
    (k - 1,) float64

    Examples
    --------
    >>> import numpy as np
    >>> lam = 4 * np.pi * np.arange(1, 5) / 2.0       # exact Weyl law on an area of 2
    >>> np.round(spectrum_part(lam, 2.0), 12).tolist()
    [0.0, 0.0, 0.0]
    """
    lam = np.asarray(eigenvalues, dtype=np.float64)
    j = np.arange(2, lam.size + 1)
    return np.log(np.maximum(lam[1:] * float(area) / (4.0 * np.pi * j), 1e-6))


def shape_part(points, mass, eigenvalues, eigenvectors, area: float,
               times=SHAPE_TIMES) -> np.ndarray:
    """Log-eigenvalues of the diffused second moments of the coordinates (module docstring).

    Parameters
    ----------
    points : (n, 3) array_like of float
    mass : (n, n) diagonal sparse matrix or (n,) array_like of float
        Lumped mass (the eigenvectors are ``M``-orthonormal), or its diagonal.
    eigenvalues : (k,) array_like of float
        Of the operator without potential.
    eigenvectors : (n, k) array_like of float
    area : float
    times : sequence of float
        In ``area`` (``1 / lambda_u``).

    Returns
    -------
    (3 * len(times),) float64
        Per time, ``log`` of the eigenvalues of ``G(t)`` (descending, floored at ``1e-12``).
    """
    x = np.asarray(points, dtype=np.float64)
    vector = isinstance(mass, np.ndarray) and mass.ndim == 1   # the pipeline's own form
    m = np.asarray(mass, dtype=np.float64) if vector else mass_diagonal(mass, x.shape[0])
    x = x - (m @ x) / m.sum()
    c = np.asarray(eigenvectors, dtype=np.float64).T @ (m[:, None] * x)      # (k, 3)
    lam = (np.asarray(eigenvalues, dtype=np.float64) - float(np.min(eigenvalues))) * float(area)
    out = []
    for t in times:
        w = np.exp(-lam * float(t))
        G = (c * w[:, None]).T @ c / float(area) ** 2
        e = np.sort(np.linalg.eigvalsh(0.5 * (G + G.T)))[::-1]
        out.append(np.log(np.maximum(e, 1e-12)))
    return np.concatenate(out)


def weighted_quantiles(values, weights, levels=LEVELS) -> np.ndarray:
    """Quantiles of ``values`` under the distribution ``weights``: the cumulative weight of the
    sorted values, interpolated linearly.

    Parameters
    ----------
    values, weights : (n,) array_like of float
        ``weights >= 0``, not all zero.
    levels : sequence of float in [0, 1]

    Returns
    -------
    (len(levels),) float64

    Examples
    --------
    >>> weighted_quantiles([0.0, 1.0, 2.0], [1.0, 1.0, 2.0], [0.25, 0.5, 1.0]).tolist()
    [0.0, 1.0, 2.0]
    """
    v = np.asarray(values, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    order = np.argsort(v, kind="stable")
    cw = np.cumsum(w[order])
    cw = cw / cw[-1]
    return np.interp(np.asarray(levels, dtype=np.float64), cw, v[order])


def texture_parts(stiffness, mass, potential, colors, area: float, ell: float, *,
                  times=TEXTURE_TIMES, factors=None) -> tuple:
    """The colour and survival parts (module docstring).

    Parameters
    ----------
    stiffness : (n, n) sparse
        ``K``.
    mass : (n, n) diagonal sparse matrix or (n,) array_like of float
        Lumped mass ``M``, or its diagonal.
    potential : (n,) array_like of float
        ``V >= 0`` (in the eigenvalues' unit).
    colors : (n, 3) array_like of float
        RGB in ``[0, 1]``.
    area : float
    ell : float
        The texture length (``tau = times * ell^2``).
    times : sequence of float
        In ``ell^2``.
    factors : FactorCache, optional
        The pipeline's :class:`~o3d_schrodinger.spectral.factor_cache.FactorCache`: ``M + tau H``
        has the pattern of the eigen-solve's matrix, so every time reuses one ordering (the
        factorisation is the smoothing step's: QDLDL, or CHOLMOD through cvxopt on large
        meshes). Without it each time starts afresh.

    Returns
    -------
    colour : (6 * len(times),) float64
        Upper-triangle entries (``rr, rg, rb, gg, gb, bb``) of ``C(tau)``, per ``tau``.
    survival : (len(LEVELS) * len(times),) float64
        Quantiles of ``s_tau``, per ``tau``.
    """
    K = sp.csr_matrix(stiffness)
    vector = isinstance(mass, np.ndarray) and mass.ndim == 1   # the pipeline's own form
    m = np.asarray(mass, dtype=np.float64) if vector else mass_diagonal(mass, K.shape[0])
    V = np.asarray(potential, dtype=np.float64)
    F = np.asarray(colors, dtype=np.float64)
    H = (K + sp.diags(m * V)).tocsr()
    rhs = np.column_stack([m, m[:, None] * F])
    colour, survival = [], []
    for t in times:
        tau = float(t) * float(ell) ** 2
        U = _solve(sp.diags(m) + tau * H, rhs, factors)
        C = (F * m[:, None]).T @ U[:, 1:] / float(area)
        colour.append(0.5 * (C + C.T)[_IU])
        survival.append(weighted_quantiles(U[:, 0], m))
    return np.concatenate(colour), np.concatenate(survival)


def _solve(A, B, factors):
    """``A^-1 B`` for the symmetric positive definite ``A``, by the factorisation the smoothing
    step uses, its ordering taken from and handed back to ``factors``."""
    from o3d_schrodinger.spectral.factorization import (CVXOPT_MIN, QDLDL_MAX, cvxopt_available,
                                                        qdldl_available, shift_invert)

    n = A.shape[0]
    if n >= CVXOPT_MIN and cvxopt_available():
        factor = "cvxopt"
    elif n <= QDLDL_MAX and qdldl_available():
        factor = "qdldl"
    else:
        factor = "auto"
    solve, name = shift_invert(sp.csc_matrix(A), factor=factor, cache=factors)
    U = np.asarray(solve(B)).reshape(n, -1)
    if name in ("qdldl", "cvxopt"):
        solve.release()  # into `factors`: the next time reuses the ordering
    return U


def potential_part(eigenvalues, eigenvectors, mass, potential, area: float) -> np.ndarray:
    """``(mu_j - lambda_j) area``, ``j = 2..k``: the Rayleigh-Ritz eigenvalues ``mu`` of
    ``K + M diag(V)`` on the span of the eigenvectors of ``K`` (module docstring).

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
        Ascending eigenvalues of ``K phi = lambda M phi``.
    eigenvectors : (n, k) array_like of float
        ``M``-orthonormal.
    mass : (n, n) diagonal sparse matrix or (n,) array_like of float
    potential : (n,) array_like of float
        ``V``, in the eigenvalues' unit.
    area : float

    Returns
    -------
    (k - 1,) float64
        Zero for ``V = 0``.

    Examples
    --------
    >>> import numpy as np
    >>> phi = np.eye(3)                     # M = I, K = diag(0, 1, 2)
    >>> potential_part([0.0, 1.0, 2.0], phi, np.ones(3), np.full(3, 0.5), 1.0).tolist()
    [0.5, 0.5]
    """
    lam = np.asarray(eigenvalues, dtype=np.float64)
    phi = np.asarray(eigenvectors, dtype=np.float64)
    vector = isinstance(mass, np.ndarray) and mass.ndim == 1   # the pipeline's own form
    m = np.asarray(mass, dtype=np.float64) if vector else mass_diagonal(mass, phi.shape[0])
    mv = m * np.asarray(potential, dtype=np.float64)
    if not np.any(mv):
        return np.zeros(lam.size - 1)
    P = phi.T @ (mv[:, None] * phi)
    mu = np.linalg.eigvalsh(np.diag(lam) + 0.5 * (P + P.T))
    return (mu[1:] - lam[1:]) * float(area)


# --------------------------------------------------------------------------- the distance
#: Unit of each part of a ``parts`` signature in its distance: the median RMS difference
#: between two of the 17 real scans of the development set (the default texture potential),
#: rounded to one significant digit.
PART_SCALES = {"spectrum": 0.09, "shape": 0.9, "colour": 0.2, "survival": 0.02, "potential": 0.8}
#: Weights of the parts per task (module docstring).
WEIGHTS = {
    "category": {"spectrum": 1.0, "shape": 1.0, "colour": 0.1, "survival": 0.1, "potential": 0.1},
    "articulated": {"spectrum": 1.0, "shape": 0.0, "colour": 0.1, "survival": 0.1,
                    "potential": 0.1},
    "texture": {"spectrum": 1.0, "shape": 0.0, "colour": 2.0, "survival": 2.0, "potential": 2.0},
}
#: The task whose weights a ``parts`` distance uses unless told otherwise.
DEFAULT_WEIGHTS: WeightsTask = "category"


def part_weights(weights: Weights = None) -> dict:
    """``{part: weight / unit}`` of a ``parts`` distance.

    Parameters
    ----------
    weights : str, dict or None
        A task of :data:`WEIGHTS`, ``{part: weight}`` (missing parts weigh 0), or None for
        :data:`DEFAULT_WEIGHTS`.

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        An unknown task or part, or a weight that is negative or not finite.
    """
    if weights is None:
        weights = DEFAULT_WEIGHTS
    if isinstance(weights, str):
        if weights not in WEIGHTS:
            raise ValueError(f"weights must be one of {tuple(WEIGHTS)} or a dict of part "
                             f"weights, got {weights!r}")
        weights = WEIGHTS[weights]
    if not isinstance(weights, dict):
        raise ValueError(f"weights must be one of {tuple(WEIGHTS)} or a dict of part weights, "
                         f"got {type(weights).__name__}")
    unknown = sorted(set(weights) - set(PART_NAMES))
    if unknown:
        raise ValueError(f"unknown part(s) {unknown}; the parts are {PART_NAMES}")
    out = {}
    for name in PART_NAMES:
        w = weights.get(name, 0.0)
        if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(w) and w >= 0):
            raise ValueError(f"the weight of part {name!r} must be a finite number >= 0, "
                             f"got {w!r}")
        out[name] = float(w) / PART_SCALES[name]
    return out


def part_distances(A, B) -> dict:
    """``{part: (NA, NB) RMS differences}`` between the rows of two stacks of ``parts``
    signatures.

    Parameters
    ----------
    A : (NA, L) array_like of float
    B : (NB, L) array_like of float

    Returns
    -------
    dict of (NA, NB) float64
    """
    pa, pb = split_parts(np.atleast_2d(A)), split_parts(np.atleast_2d(B))
    out = {}
    for name in PART_NAMES:
        x, y = pa[name], pb[name]
        D = np.empty((x.shape[0], y.shape[0]))
        for i in range(x.shape[0]):    # differences, not the Gram trick: d(a, a) is exactly 0
            D[i] = np.sqrt(np.mean((y - x[i]) ** 2, axis=1)) if x.shape[1] else 0.0
        out[name] = D
    return out


# --------------------------------------------------------------------------- the kind
def _parts_of(ctx) -> list:
    """The five parts of a description (:class:`PartsKind`), in storage order."""
    disc, opts, tex = ctx.disc, ctx.options, ctx.texture
    vals, vecs, kappa, mass = ctx.eigenvalues, ctx.eigenvectors, ctx.kappa, disc.mass
    sizes = parts_length(opts.k)
    spectrum = spectrum_part(vals / kappa, disc.area)
    shape = shape_part(disc.points, mass, vals / kappa, vecs, disc.area)
    if opts.potential != "none":
        with progress.stage("parts", f"the texture parts: {len(TEXTURE_TIMES)} resolvents "
                            f"of {disc.n} rows"):
            colour, survival = texture_parts(disc.stiffness, mass, tex.potential,
                                             disc.data.colors, disc.area, tex.texture_length,
                                             factors=ctx.factors)
        shifts = potential_part(vals, vecs, mass, tex.potential, disc.area / kappa)
    else:  # geometry only: the texture parts are zero
        colour, survival = np.zeros(sizes["colour"]), np.zeros(sizes["survival"])
        shifts = np.zeros(sizes["potential"])
    ctx.lap("parts")
    return [spectrum, shape, colour, survival, shifts]


class PartsKind(Kind):
    """Geometry and texture kept apart (module docstring), compared by the weighted RMS
    distance of the parts. Its eigen-solve is the operator's without potential (``V = 0``);
    it reads the texture through the Schrodinger resolvent."""

    name = "parts"
    distance = "weighted RMS distance of the parts"
    column = "parts"
    description = "'parts' (geometry and texture kept apart, their distance weighted per task)"
    eigen_potential = "none"
    tasks = WEIGHTS
    default_task = DEFAULT_WEIGHTS
    record_keys = ("parts",)
    min_k = 2  # its spectrum and potential parts leave out the constant mode
    learnable = True  # the distance is sum_p w_p rms_p / s_p (signature/learning.py)

    def reads(self, options):
        # the texture length sets the resolvent times of the texture parts
        return frozenset({"texture_scale"} if options.get("potential") != "none" else ())

    def length(self, options):
        return sum(parts_length(options["k"]).values())

    def parts(self, options):
        return part_slices(self.length(options))

    def check(self, disc):
        if disc.mass is None:
            raise ValueError(f"{disc.source}: signature 'parts' needs an operator with a mass "
                             f"matrix (operator='cotangent'), not {disc.operator!r}")

    def compute(self, ctx):
        record = {"parts": {**parts_length(ctx.options.k),
                            "texture_times": [float(x) for x in TEXTURE_TIMES]}}
        return np.concatenate(_parts_of(ctx)), record

    def _distance(self, A, B, weights):
        self.check_weights(weights)
        w = part_weights(weights)
        D = part_distances(A, B)
        return sum(w[name] * D[name] for name in PART_NAMES)

    def part_matrices(self, signatures):
        H = self.finite(self.stack(signatures))
        unit = part_weights({name: 1.0 for name in PART_NAMES})
        out = {}
        for name, D in part_distances(H, H).items():
            D = unit[name] * D
            np.fill_diagonal(D, 0.0)
            out[name] = 0.5 * (D + D.T)
        return out

    def matrix(self, signatures, *, bins=None, method="closed-form", weights=None):
        H = self.finite(self.stack(signatures))
        D = self._distance(H, H, weights)
        np.fill_diagonal(D, 0.0)
        return 0.5 * (D + D.T)

    def to_many(self, query, signatures, *, bins=None, weights=None):
        q, H = self.query_and_stack(query, signatures)
        return self._distance(self.finite(q, "the query")[None, :], self.finite(H), weights)[0]

    def pair(self, a, b, *, bins=None, weights=None):
        a, b = self.two(a, b)
        a, b = self.finite(a, "the first signature"), self.finite(b, "the second signature")
        return float(self._distance(a[None, :], b[None, :], weights)[0, 0])


#: The ``"parts"`` kind.
PARTS = PartsKind()
