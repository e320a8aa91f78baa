"""Reading the texture at one length: one implicit step of heat diffusion before its gradient.

Colour noise of standard deviation ``sigma`` on every vertex puts a gradient of order
``sigma / h`` (``h`` the edge length) everywhere, and texture detail finer than a mesh's edges
exists on a fine mesh and not on its decimation. Both make the potential follow the
triangulation. The intensity is therefore diffused over a *texture length*
``ell = max(texture_scale * sqrt(area), h)`` (:func:`texture_length`) first: a length of the
surface, not of the mesh, so every resolution from about 2k vertices up reads the same texture.

The smoothed intensity is ``I_s = (M + tau K)^{-1} M I``, one backward-Euler step of
``M dI/dt = -K I`` with the operator the pipeline builds anyway (for Belkin's pointwise
operator ``M = Id``). ``K ~ kappa (-Laplace-Beltrami)``, so the step is a heat diffusion for the
time ``kappa tau``, over a length ``sqrt(2 kappa tau)``. The option is the dimensionless
``smoothing = kappa tau / ell^2``: ``smoothing = 2`` (the default) diffuses over ``2 ell``,
``0.5`` over ``ell``. It is invariant to uniform scaling. The step keeps the area-weighted
mean intensity (``K`` has zero row sums) and maps a constant to itself.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from o3d_schrodinger.spectral.factorization import CVXOPT_MIN, QDLDL_MAX, cvxopt_available, qdldl_available, shift_invert

__all__ = ["heat_smooth", "smoothing_time", "texture_length", "TEXTURE_SCALE"]

# The smoothing step's factorisation: from CVXOPT_MIN vertices CHOLMOD's supernodal LL^T on
# OpenBLAS (cvxopt), below it QDLDL (AMD order, simplicial), as the eigen-solve's; why, measured
# against cholespy's CHOLMOD and AMG-preconditioned CG: docs/benchmarks.md, "Speed".
#: Default texture length, as a fraction of ``sqrt(area)`` (see :func:`texture_length`).
TEXTURE_SCALE = 0.05


def texture_length(area: float, spacing: float, scale: float = TEXTURE_SCALE) -> float:
    """The length over which the texture is read: ``max(scale * sqrt(area), spacing)``.

    The colours are smoothed over this length before their gradient, and ``beta`` is this length
    times ``beta0``, so the potential of a colour edge is the intensity jump across it whatever
    the resolution: a mesh decimated from 20k to 2k vertices (``spacing`` from 0.008 to 0.024
    ``sqrt(area)``), or a point cloud sampled from it, gets nearly the same potential (texture
    detail finer than the coarsest mesh is lost there, and smoothing over ``ell`` or more
    removes it from the finer one too). ``scale = 0``
    gives the resolution-bound rule (one spacing: the median edge).

    Parameters
    ----------
    area : float
        The surface area.
    spacing : float
        The median edge (a mesh) or median spacing (a point cloud).
    scale : float
        Fraction of ``sqrt(area)``, finite and >= 0 (default :data:`TEXTURE_SCALE`).

    Returns
    -------
    float
        ``ell``, a length.

    Raises
    ------
    TypeError
        ``scale`` is not a number (a bool included).
    ValueError
        ``scale`` is negative or not finite.
    """
    if isinstance(scale, bool) or not isinstance(scale, (int, float, np.floating, np.integer)):
        raise TypeError(f"texture_scale must be a number >= 0, got {type(scale).__name__}")
    if not (float(scale) >= 0 and math.isfinite(float(scale))):
        raise ValueError(f"texture_scale must be a finite number >= 0, got {scale!r}")
    return max(float(scale) * math.sqrt(area), float(spacing))

log = logging.getLogger(__name__)


def smoothing_time(smoothing: float, *, kappa: float, length: float) -> float:
    """``tau = smoothing * length^2 / kappa``; raises ``ValueError`` for a bad ``smoothing``.

    Parameters
    ----------
    smoothing : float
        The dimensionless ``kappa tau / ell^2``, finite and >= 0.
    kappa : float
        The operator's diffusivity (:func:`~o3d_schrodinger.discretization.operators.diffusivity`).
    length : float
        The texture length ``ell`` (:func:`texture_length`).

    Returns
    -------
    float
        ``tau`` (0.0 when ``smoothing`` is 0).

    Raises
    ------
    TypeError
        ``smoothing`` is not a number (a bool included).
    ValueError
        ``smoothing`` is negative or not finite.
    """
    if isinstance(smoothing, bool) or not isinstance(smoothing, (int, float, np.floating, np.integer)):
        raise TypeError(f"smoothing must be a number >= 0, got {type(smoothing).__name__}")
    smoothing = float(smoothing)
    if not (smoothing >= 0 and math.isfinite(smoothing)):
        raise ValueError(f"smoothing must be a finite number >= 0, got {smoothing!r}")
    if smoothing == 0:
        return 0.0
    return smoothing * length * length / kappa


def heat_smooth(L, values, tau: float, *, mass=None, factors=None) -> np.ndarray:
    """``(Id + tau L)^{-1} values``, or ``(M + tau K)^{-1} M values`` with a lumped ``mass``, by
    one sparse Cholesky factorisation.

    Parameters
    ----------
    L : (n, n) sparse, symmetric positive semi-definite
        A pointwise operator, or the stiffness ``K`` of a weak-form one (with ``mass``).
    values : (n,) array_like of float
    tau : float
        Diffusion time in the units of ``L`` (``>= 0``; 0 returns a copy).
    mass : (n,) array_like of float, optional
        The lumped mass ``M`` of ``K``: the step is then the backward-Euler step of
        ``M dI/dt = -K I``, which keeps the area-weighted mean and, for a cotangent ``K`` with
        obtuse triangles, may leave ``[0, 1]`` by round-off-sized amounts only.
    factors : FactorCache, optional
        Where the factorisation leaves its ordering for the eigen-solve of the same pattern
        (:class:`~o3d_schrodinger.spectral.factor_cache.FactorCache`, held by the pipeline for one
        ``describe``); without it nothing outlives the call.

    Returns
    -------
    (n,) float64

    Notes
    -----
    ``M + tau L`` is symmetric positive definite; it is factorised once: CHOLMOD's supernodal
    ``LL^T`` (cvxopt) from :data:`~o3d_schrodinger.spectral.factorization.CVXOPT_MIN` rows, QDLDL's
    ``LDL^T`` up to :data:`~o3d_schrodinger.spectral.factorization.QDLDL_MAX` rows, else the
    eigen-solver's factorisation; SuperLU as the fallback.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> L = sp.csr_matrix([[1.0, -1.0], [-1.0, 1.0]])
    >>> heat_smooth(L, [0.0, 1.0], 0.5).round(3).tolist()
    [0.25, 0.75]
    """
    x = np.asarray(values, dtype=np.float64)
    if tau == 0 or x.size == 0:
        return x.copy()
    m = np.ones(x.size) if mass is None else np.asarray(mass, dtype=np.float64)
    A = (sp.diags(m, format="csr") + tau * sp.csr_matrix(L)).tocsc()
    # solve for the deviation from one value: K maps constants to zero, so this is the same
    # step, and a constant intensity comes back exactly (its gradient, the potential, is 0)
    ref = float(x[0])
    b = m * (x - ref)
    if not np.any(b):
        return np.full(x.size, ref)
    # a smoothing length of several edges makes A ill-conditioned for CG (500-1800 Jacobi-CG
    # iterations on TOSCA); one sparse factorisation costs less
    if x.size >= CVXOPT_MIN and cvxopt_available():
        factor = "cvxopt"
    elif x.size <= QDLDL_MAX and qdldl_available():
        factor = "qdldl"
    else:
        factor = "auto"
    solve, name = shift_invert(A, factor=factor, cache=factors)
    del A
    y = np.asarray(solve(b[:, None])).reshape(-1)
    if name in ("qdldl", "cvxopt"):
        solve.release()  # into `factors`: the eigen-solve of the same pattern reuses the ordering
    del solve
    if not np.all(np.isfinite(y)):
        log.info("%s solve of (M + tau L) y = M I gave non-finite values; using SuperLU", name)
        y = sla.spsolve((sp.diags(m, format="csr") + tau * sp.csr_matrix(L)).tocsc(), b)
    y = y + ref
    return y
