"""The k smallest eigenpairs of the Schrodinger operator ``S``.

scipy's shift-invert ``eigsh`` with ``sigma = 0`` fails on a Laplacian ("Factor is exactly
singular"), so the shift sits below the spectrum: ``sigma = min(V) - lambda_unit`` where
``S - min(V) I`` is positive semi-definite and ``lambda_unit`` is the operator's natural
eigenvalue unit. The start vector is fixed, so repeated calls return the same eigenvectors even
for repeated eigenvalues. ARPACK is run with one BLAS thread: on two cores OpenBLAS's default
threading makes it several times slower.
"""

from __future__ import annotations

import contextlib
import logging

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from .errors import SpectrumError

__all__ = ["eigenpairs", "blas_threads", "check_operator"]

log = logging.getLogger(__name__)


@contextlib.contextmanager
def blas_threads(n: int = 1):
    """Limit BLAS/OpenMP threads inside the block (threadpoolctl when available)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        yield
        return
    with threadpool_limits(limits=n):
        yield


def check_operator(S: sp.spmatrix, *, rtol: float = 1e-12) -> None:
    """Raise :class:`SpectrumError` unless ``S`` is square, finite and symmetric."""
    if S.shape[0] != S.shape[1]:
        raise SpectrumError(f"operator must be square, got shape {S.shape}")
    S = sp.csr_matrix(S)
    if not np.all(np.isfinite(S.data)):
        bad = int((~np.isfinite(S.data)).sum())
        raise SpectrumError(f"operator has {bad} NaN or infinite entries")
    scale = float(np.abs(S.data).max()) if S.nnz else 0.0
    asym = abs(S - S.T)
    if asym.nnz and float(asym.max()) > rtol * max(scale, 1e-300):
        raise SpectrumError(f"operator is not symmetric (max |S - S^T| = {float(asym.max()):.3g}, "
                            f"max |S| = {scale:.3g})")


def eigenpairs(S: sp.spmatrix, k: int = 100, *, shift: float | None = None, tol: float = 0.0,
               threads: int | None = 1, seed: int = 0, psd_rtol: float = 1e-8):
    """The ``k`` smallest eigenpairs of the symmetric positive semi-definite ``S``, ascending.

    Parameters
    ----------
    S : (n, n) sparse symmetric matrix
    k : int
        Number of eigenpairs; ``k + 2 <= n`` is required.
    shift : float, optional
        Shift-invert point, below the smallest eigenvalue. Default: ``min(diag) - mean(diag)/n``
        bounded away from zero, which suits ``S = L + diag(V)``.
    tol : float
        ARPACK tolerance (0: machine precision).
    threads : int or None
        BLAS threads during the solve (None: leave as is).
    seed : int
        Seed of the fixed start vector.

    Returns
    -------
    eigenvalues : (k,) float64, ascending, ``>= 0`` (round-off below zero is clipped)
    eigenvectors : (n, k) float64, orthonormal columns

    Raises
    ------
    SpectrumError
        Asymmetric or non-finite ``S``, ``k`` too large, solver failure, or a clearly negative
        eigenvalue (``S`` not PSD).
    """
    n = S.shape[0]
    if not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be a positive integer, got {k!r}")
    if k + 2 > n:
        raise SpectrumError(f"k = {k} eigenpairs need at least k + 2 = {k + 2} vertices, the "
                            f"operator has {n}")
    check_operator(S)
    S = sp.csc_matrix(S)
    diag = S.diagonal()
    if shift is None:
        lower = float(diag.min())
        # Gershgorin-free lower bound for L + diag(V): min(V) = min of the diagonal of S minus
        # the Laplacian's own diagonal is not known here, so step below a safe lower bound.
        offdiag_rowsum = np.asarray(abs(S).sum(axis=1)).ravel() - np.abs(diag)
        vmin = float(np.min(diag - offdiag_rowsum))  # = min(V) for S = L + diag(V)
        unit = float(np.mean(diag)) / n
        shift = min(vmin, lower) - max(unit, 1e-12 * max(abs(lower), 1e-300))
    v0 = np.random.default_rng(seed).standard_normal(n)
    ctx = blas_threads(threads) if threads else contextlib.nullcontext()
    try:
        with ctx:
            vals, vecs = sla.eigsh(S, k=k, sigma=shift, which="LM", v0=v0, tol=tol)
    except (sla.ArpackNoConvergence, sla.ArpackError, RuntimeError) as exc:
        raise SpectrumError(f"eigen-solver failed for k={k}, n={n}, shift={shift:.3g}: {exc}") from exc
    order = np.argsort(vals)
    vals = vals[order]
    vecs = vecs[:, order]
    if not (np.all(np.isfinite(vals)) and np.all(np.isfinite(vecs))):
        raise SpectrumError("eigen-solver returned non-finite eigenpairs")
    top = max(abs(float(vals[-1])), 1e-300)
    if vals[0] < -psd_rtol * top:
        raise SpectrumError(f"operator is not positive semi-definite: smallest eigenvalue "
                            f"{vals[0]:.3g} (largest computed {vals[-1]:.3g})")
    vals = np.maximum(vals, 0.0)
    # fix each eigenvector's sign: largest-magnitude entry positive (deterministic output)
    idx = np.argmax(np.abs(vecs), axis=0)
    signs = np.sign(vecs[idx, np.arange(vecs.shape[1])])
    signs[signs == 0] = 1.0
    return vals, vecs * signs
