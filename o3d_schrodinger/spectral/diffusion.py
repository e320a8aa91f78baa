"""Heat kernels, Schrodinger diffusion distances and farthest-point sampling.

``d_t^2(x, y) = sum_j exp(-2 lambda_j t) (phi_j(x) - phi_j(y))^2`` and
``h_t(x, y) = sum_j exp(-lambda_j t) phi_j(x) phi_j(y)``, both for a set of sources against
every vertex with one matrix product.
"""

from __future__ import annotations

import numpy as np

__all__ = ["heat_kernel", "diffusion_distances", "farthest_point_sampling", "spectral_weights",
           "source_areas"]


def spectral_weights(eigenvalues, t: float, *, power: float = 2.0, shifted: bool = True):
    """``exp(-power * (lambda_j - lambda_1) * t)`` (``shifted``) or ``exp(-power * lambda_j * t)``.

    Shifting by the smallest eigenvalue multiplies every distance by the same factor
    ``exp(lambda_1 t)``: it changes no ratio between distances and keeps a strong or constant
    potential from underflowing every weight to zero.

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
    t : float
        Diffusion time, finite and >= 0.
    power : float
        Exponent factor (2 for squared distances, 1 for the heat kernel).
    shifted : bool
        Subtract the smallest eigenvalue first.

    Returns
    -------
    (k,) float64

    Raises
    ------
    ValueError
        Eigenvalues that are not finite, or ``t`` negative or not finite.
    """
    lam = np.asarray(eigenvalues, dtype=np.float64)
    if not np.all(np.isfinite(lam)):
        raise ValueError("eigenvalues must be finite")
    if not (np.isfinite(t) and t >= 0):
        raise ValueError(f"t must be finite and >= 0, got {t!r}")
    ref = lam.min() if shifted else 0.0
    return np.exp(-power * (lam - ref) * t)


def _sources(sources, n):
    src = np.atleast_1d(np.asarray(sources))
    if not np.issubdtype(src.dtype, np.integer):
        raise TypeError(f"sources must be integer vertex indices, got dtype {src.dtype}")
    if src.size and (src.min() < 0 or src.max() >= n):
        raise IndexError(f"source indices must lie in [0, {n}), got range [{src.min()}, {src.max()}]")
    return src


def heat_kernel(eigenvalues, eigenvectors, sources, t: float, *, shifted: bool = False):
    """``h_t(s, .)`` for every source ``s``: array ``(len(sources), n)``.

    With ``shifted=True`` the kernel is multiplied by ``exp(lambda_1 t)`` (no underflow for a
    strong potential; shapes unchanged).

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
    eigenvectors : (n, k) array_like of float
        One eigenvector per column.
    sources : int or (p,) array_like of int
        Vertex indices in ``[0, n)``.
    t : float
        Diffusion time, finite and >= 0.
    shifted : bool

    Returns
    -------
    (p, n) float64

    Raises
    ------
    TypeError
        ``sources`` not integers.
    IndexError
        A source outside ``[0, n)``.
    ValueError
        As :func:`spectral_weights`.
    """
    phi = np.asarray(eigenvectors, dtype=np.float64)
    src = _sources(sources, phi.shape[0])
    w = spectral_weights(eigenvalues, t, power=1.0, shifted=shifted)
    return (phi[src] * w) @ phi.T


def diffusion_distances(eigenvalues, eigenvectors, sources, t: float, *, shifted: bool = True):
    """Schrodinger diffusion distances ``d_t(s, .)``: array ``(len(sources), n)``, ``>= 0``.

    Computed as ``|Psi_s|^2 + |Psi_x|^2 - 2 Psi_s . Psi_x`` with ``Psi = phi * exp(-lambda t)``
    (one matrix product); round-off below zero is clipped. ``shifted`` (default) divides by
    ``exp(-lambda_1 t)``, see :func:`spectral_weights`.

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
    eigenvectors : (n, k) array_like of float
        One eigenvector per column.
    sources : int or (p,) array_like of int
        Vertex indices in ``[0, n)``.
    t : float
        Diffusion time, finite and >= 0.
    shifted : bool

    Returns
    -------
    (p, n) float64
        Zero at each source itself.

    Raises
    ------
    TypeError
        ``sources`` not integers.
    IndexError
        A source outside ``[0, n)``.
    ValueError
        As :func:`spectral_weights`.
    """
    phi = np.asarray(eigenvectors, dtype=np.float64)
    src = _sources(sources, phi.shape[0])
    w = spectral_weights(eigenvalues, t, power=1.0, shifted=shifted)
    psi = phi * w
    sq = np.einsum("ij,ij->i", psi, psi)
    d2 = sq[src][:, None] + sq[None, :] - 2.0 * (psi[src] @ psi.T)
    d2[np.arange(src.size), src] = 0.0
    return np.sqrt(np.maximum(d2, 0.0))


def farthest_point_sampling(points, count: int, *, start: int | None = None):
    """``count`` vertex indices by Euclidean farthest-point sampling.

    Deterministic: starts at ``start`` or, by default, at the point farthest from the centroid
    (which rigid motions and re-orderings of the points do not change); ties go to the lowest
    index. ``count`` larger than the number of points returns every point.

    Parameters
    ----------
    points : (n, 3) array_like of float
    count : int
        >= 1.
    start : int, optional
        Index of the first sample.

    Returns
    -------
    (min(count, n),) int64
        In the order picked, ``start`` first.

    Raises
    ------
    ValueError
        ``count < 1``.
    """
    p = np.asarray(points, dtype=np.float64)
    n = p.shape[0]
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    count = min(int(count), n)
    if start is None:
        start = int(np.argmax(np.sum((p - p.mean(axis=0)) ** 2, axis=1)))
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = start
    cols = [np.ascontiguousarray(p[:, j]) for j in range(p.shape[1])]  # one pass per coordinate
    sq, tmp = np.empty(n), np.empty(n)

    def squared_distances(i):  # ((dx^2 + dy^2) + dz^2), the order np.sum(axis=1) adds them in
        np.subtract(cols[0], p[i, 0], out=sq)
        np.multiply(sq, sq, out=sq)
        for j in range(1, len(cols)):
            np.subtract(cols[j], p[i, j], out=tmp)
            np.multiply(tmp, tmp, out=tmp)
            np.add(sq, tmp, out=sq)
        return sq

    dist = squared_distances(start).copy()
    for i in range(1, count):
        nxt = int(np.argmax(dist))
        chosen[i] = nxt
        np.minimum(dist, squared_distances(nxt), out=dist)
    return chosen


def source_areas(points, sources, weights) -> np.ndarray:
    """The area each source stands for: the summed ``weights`` of the points nearest to it.

    Farthest-point sources are spread evenly but not equally (the first ones sit on the tips),
    so a histogram that gives each source the area of its (Euclidean) Voronoi cell is a
    quadrature of the distance distribution over pairs of surface points, rather than over the
    sources picked. Returns ``(len(sources),)`` float64 summing to ``weights.sum()``.

    Parameters
    ----------
    points : (n, 3) array_like of float
    sources : (p,) array_like of int
        Indices into ``points``.
    weights : (n,) array_like of float
        The area of each point (e.g. the lumped mass).

    Returns
    -------
    (p,) float64

    Raises
    ------
    TypeError
        ``sources`` not integers.
    IndexError
        A source outside ``[0, n)``.
    """
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64)
    src = _sources(sources, p.shape[0])
    w = np.asarray(weights, dtype=np.float64)
    label = cKDTree(p[src]).query(p)[1]
    return np.bincount(label, weights=w, minlength=src.size)
