"""The k smallest eigenpairs of the Schrodinger operator ``S``.

Both solvers work on the shift-inverted operator ``(S - sigma I)^-1`` with the shift below the
spectrum: scipy's ``eigsh`` with ``sigma = 0`` fails on a Laplacian ("Factor is exactly
singular"), so ``sigma = min(V) - lambda_unit`` where ``S - min(V) I`` is positive semi-definite
and ``lambda_unit`` is the operator's natural small eigenvalue scale. The block solver with a
mass and QDLDL shifts inside the wanted eigenvalues instead (``interior=True``, about 20 % fewer
solves), and proves by the inertia of that shift that the pairs it found are the lowest.

``method="block"`` (the default for all but tiny operators) is the block Krylov-Schur solver of
:mod:`~o3d_schrodinger.spectral.krylov`: level-3 BLAS and multi-right-hand-side solves, with CHOLMOD when
scikit-sparse or cholespy is installed. ``method="scipy"`` is ARPACK through ``scipy.sparse.linalg.eigsh``,
kept as the reference; ``method="dense"`` is LAPACK on the dense matrix. The start vectors are
fixed, so repeated calls return the same eigenvectors even for repeated eigenvalues. BLAS runs
with one thread unless told otherwise: on two cores OpenBLAS's default threading makes ARPACK
several times slower.
"""

from __future__ import annotations

import contextlib
import logging
import os
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from o3d_schrodinger.discretization.mass import mass_diagonal
from o3d_schrodinger.errors import SpectrumError
from o3d_schrodinger.types import FactorName, SolverMethod, SparseMatrix
from o3d_schrodinger.spectral.krylov import (REORTH, ROW_PARTS, block_krylov_schur,
                                            block_krylov_schur_values, default_window)
from o3d_schrodinger.spectral.factorization import FACTORS, NotDefiniteError, count_below, factor_choice, interior_shift_invert, shift_invert

__all__ = ["eigenpairs", "rayleigh_quotients", "blas_threads", "solver_threads", "usable_cpus",
           "THREADS_ENV",
           "AUTO_THREADS_MAX", "check_operator", "check_converged", "default_shift", "checked_shift",
           "METHODS"]

log = logging.getLogger(__name__)
METHODS = ("auto", "block", "scipy", "dense")
#: ``method="auto"`` solves operators up to this size densely (LAPACK is exact and fast there).
DENSE_MAX = 1000
#: Residual tolerance of the block solver when ``tol=0`` (eigenvalues to ~1e-14 relative).
BLOCK_TOL = 1e-10
#: Largest block the solver grows to when a cluster is larger than the block (missed pairs).
BLOCK_MAX = 64
#: Largest true residual ``||S x - lambda x||`` accepted after convergence, relative to the
#: operator's norm (the solver's own tolerance gives ~1e-10 of ``||S - sigma I||``).
RESIDUAL_RTOL = 1e-7
#: Largest departure from orthonormality ``||X^T X - I||`` (estimated on ``PROBES`` random
#: vectors) accepted after convergence.
ORTHO_TOL = 1e-8
PROBES = 4
#: ``vectors=False`` runs the values-only solver (a window and float32 locked vectors) from this
#: many rows, where the memory is what limits; below it the full solve (its vectors dropped) was
#: faster: at 524k rows 54-61 s against 66-72 s (window 96 or 248) in interleaved eigen-solves on
#: a loaded machine, for 0.3 GiB more at its peak.
VALUES_MIN = 1_000_000
#: Rows per slice of the residual in :func:`check_converged`.
CHECK_ROWS = 65536
#: Eigenvalues closer than this fraction of ``top - shift`` form a cluster (``verify="auto"``).
CLUSTER_RTOL = 1e-6
#: The count check looks below the largest eigenvalue found minus this fraction of its distance to
#: the shift: a tie at the top within this band is not a missed eigenvalue.
COUNT_BAND = 1e-6


#: Environment variable giving the threads of a solve when ``threads="auto"``.
THREADS_ENV = "O3DS_THREADS"
#: ``threads="auto"`` without ``O3DS_THREADS``: the CPUs this process may use, at most this
#: many. The block solver keeps OpenBLAS at one thread (a second OpenBLAS thread made its tall
#: and thin products slower on two cores: four horse describes took 10.6 s as one worker with two
#: BLAS threads against 3.5 s as two workers with one) and shares its basis products by rows
#: among its own threads (:class:`~o3d_schrodinger.spectral.krylov._Rows`), with the same numbers
#: for any count. Our worker pools give each task ``cpus // workers`` (see
#: :func:`~o3d_schrodinger.retrieval.running.collection.task_params`), and a child process of
#: ``multiprocessing`` (someone else's pool) gets one.
AUTO_THREADS_MAX = ROW_PARTS


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the platform has one).

    Returns
    -------
    int
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - no affinity API
        return max(1, os.cpu_count() or 1)


def _in_pool_process() -> bool:
    """True in a child process of ``multiprocessing`` (``ProcessPoolExecutor``, Dask's nanny
    workers, joblib's): its siblings run at the same time."""
    import multiprocessing

    return multiprocessing.parent_process() is not None


def solver_threads(threads="auto") -> int | None:
    """The threads a solve runs with.

    Parameters
    ----------
    threads : "auto", int >= 1 or None
        ``"auto"``: ``O3DS_THREADS`` when set; else 1 in a child process of
        ``multiprocessing`` (a process pool: its siblings share the cores), otherwise
        :func:`usable_cpus` up to ``AUTO_THREADS_MAX``. An int is taken as is; None leaves BLAS
        as it is (the block solver then runs one thread of its own).

    Returns
    -------
    int or None

    Raises
    ------
    ValueError
        ``threads`` or ``O3DS_THREADS`` is not a positive integer.
    """
    if threads is None:
        return None
    if isinstance(threads, str) and threads == "auto":
        env = os.environ.get(THREADS_ENV, "").strip()
        if not env:
            if _in_pool_process():  # the pool's processes share the cores already
                return 1
            return min(usable_cpus(), AUTO_THREADS_MAX)
        try:
            value = int(env)
        except ValueError:
            value = 0
        if value < 1:
            raise ValueError(f"{THREADS_ENV} must be a positive integer, got {env!r}")
        return value
    if not isinstance(threads, (int, np.integer)) or isinstance(threads, bool) or threads < 1:
        raise ValueError(f"threads must be 'auto', a positive integer or None, got {threads!r}")
    return int(threads)


@contextlib.contextmanager
def blas_threads(n: int = 1):
    """Limit BLAS/OpenMP threads inside the ``with`` block only (threadpoolctl).

    Parameters
    ----------
    n : int
        Threads inside the block; the previous limits come back when it ends.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        yield
        return
    with threadpool_limits(limits=n):
        yield


def check_operator(S: SparseMatrix, *, rtol: float = 1e-12) -> None:
    """Raise :class:`SpectrumError` unless ``S`` is square, finite and symmetric.

    Parameters
    ----------
    S : (n, n) sparse matrix
    rtol : float
        Largest ``|S - S^T|`` accepted, relative to ``max |S|``.

    Raises
    ------
    SpectrumError
        Not square, a NaN or infinite entry, or asymmetric beyond ``rtol``.
    """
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


def default_shift(S: SparseMatrix) -> float:
    """A shift strictly below the spectrum of ``S`` (Gershgorin), suited to ``S = L + diag(V)``.

    For ``S = L + diag(V)``: ``V = diag - (sum of |off-diagonal|)`` per row and ``S - min(V) I``
    is PSD. The shift steps below ``min(V)`` by the Laplacian's own small scale (mean weighted
    degree / n), so the shifted matrix is positive definite and the lowest eigenvalues stay well
    separated from the shift.

    Parameters
    ----------
    S : (n, n) sparse symmetric matrix

    Returns
    -------
    float
    """
    S = sp.csr_matrix(S)
    n = S.shape[0]
    diag = S.diagonal()
    offdiag = np.asarray(abs(S).sum(axis=1)).ravel() - np.abs(diag)
    vmin = float(np.min(diag - offdiag))
    step = float(np.mean(offdiag)) / n
    return vmin - (step if step > 0 else max(abs(vmin), 1.0) * 1e-12)


def _lower_shift(S: SparseMatrix, generalised: bool) -> float:
    """The default shift of :func:`eigenpairs`: :func:`default_shift`, and for the mass-scaled
    operator of a generalised problem at most ``mean(diag) / n`` below zero."""
    shift = default_shift(S)
    if generalised:
        # Gershgorin is loose for cotangent operators (obtuse triangles give positive
        # off-diagonals): S is PSD, so a small negative shift lies below the spectrum too.
        # mean(diag) / n is the eigenvalue scale of the lowest modes (a mesh Laplacian's
        # diagonal ~ 3.5 n / area, lambda_2 ~ 0.4-30 / area); a shift of 1e-3 mean(diag),
        # as before, sat hundreds of those units below them and slowed the solve 6x
        shift = max(shift, -float(np.abs(S.diagonal()).mean()) / S.shape[0])
    return shift


#: :func:`checked_shift` calls a shift singular when an eigenvalue lies within this fraction of
#: ``max |S_ii|`` below it (a Laplacian's 0 is +-1e-16 in floating point).
SINGULAR_RTOL = 1e-9


def checked_shift(S: SparseMatrix, shift: float, lower: float, *, factor: str = "auto",
                  known_bad: bool = False) -> float:
    """``shift`` when it lies below every eigenvalue of the symmetric ``S``, else ``lower``.

    The ``LDL^T`` inertia of ``S - shift I``
    (:func:`~o3d_schrodinger.spectral.factorization.count_below`) counts the eigenvalues below
    ``shift``; none may be. A shift with some below it, or one at which ``S - shift I`` is
    singular (an eigenvalue: 0 for a Laplacian, or one within ``SINGULAR_RTOL`` of the largest
    diagonal entry below it), is logged as such and replaced by ``lower``.

    Parameters
    ----------
    S : (n, n) sparse symmetric matrix
    shift : float
    lower : float
        A shift known to lie below the spectrum (e.g. :func:`default_shift`).
    factor : str
        The factorisation option of :func:`eigenpairs` (``"superlu"`` counts with SuperLU).
    known_bad : bool
        The caller already found ``S - shift I`` not positive definite: only the log line's
        figures are counted.

    Returns
    -------
    float
    """
    below = count_below(S, shift, factor=factor)
    if below == 0 and not known_bad:
        return shift
    if below:  # an eigenvalue within round-off of the shift counts as below it or not by chance
        scale = float(np.abs(S.diagonal()).max()) if S.shape[0] else 1.0
        near = count_below(S, shift - SINGULAR_RTOL * max(scale, abs(shift)), factor=factor)
        if near is not None and near < below:
            below = None
    if below is None:
        why = (f"shift {shift:.6g} is an eigenvalue of the operator (S - shift I is singular, "
               "e.g. shift=0 for a Laplacian)")
    elif below == 0:
        why = f"S - shift I is not numerically positive definite at shift {shift:.6g}"
    else:
        why = f"shift {shift:.6g} lies above {below} eigenvalue(s)"
    log.info("eigen-solver: %s; the shift must lie below the spectrum: using %.6g instead",
             why, lower)
    return lower


def _resolve_method(method: str, n: int, k: int, block: int) -> str:
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "block" and not _basis_fits(n, k, block):
        raise SpectrumError(f"method='block' needs more vertices than n = {n} for k = {k}, "
                            f"block = {block}; use method='auto'")
    if method != "auto":
        return method
    if n <= DENSE_MAX:
        return "dense"
    return "block" if _basis_fits(n // 2, k, block) else ("dense" if n <= 4000 else "scipy")


def _basis_fits(n, k, block):
    return max(int(np.ceil(2.4 * k)), k + 8 * block) + 2 * block <= n


def largest_cluster(vals: np.ndarray, shift: float, rel: float = CLUSTER_RTOL) -> int:
    """Size of the largest run of consecutive sorted ``vals`` within ``rel (top - shift)``.

    Parameters
    ----------
    vals : (k,) array_like of float
    shift : float
        The solver's shift, below ``vals``.
    rel : float
        Neighbours closer than ``rel * (max(vals) - shift)`` belong to one cluster.

    Returns
    -------
    int
        0 for no values.
    """
    v = np.sort(np.asarray(vals, dtype=np.float64))
    if v.size == 0:
        return 0
    gap = np.diff(v) > rel * (float(v[-1]) - shift)
    bounds = np.r_[0, np.flatnonzero(gap) + 1, v.size]
    return int(np.diff(bounds).max())


def _solve_block(S, k, shift, tol, rng, block, factor, verify, threads=1, area=None, cache=None,
                 progress=None, lower=None, window=None):
    """``(vals, vecs, S vecs or None)`` by block Krylov-Schur; a count of the eigenvalues below
    the largest found (:func:`~o3d_schrodinger.spectral.factorization.count_below`) proves none was
    missed, else the block grows.

    A block Krylov space of ``block`` random start vectors holds ``min(m, block)`` directions of
    an eigenspace of multiplicity ``m``: only a cluster of more than ``block`` eigenvalues can
    lose members, and then ``block`` of them are found. ``verify="auto"`` therefore counts only
    when a found cluster (within ``CLUSTER_RTOL``) has ``block`` members or more; ``True``
    always counts; ``False`` never.

    With ``area`` (the mass's sum) and QDLDL, the solve is shifted inside the spectrum first
    (:func:`~o3d_schrodinger.spectral.factorization.interior_shift_invert`). The ``k`` pairs nearest
    that shift are the ``k`` lowest exactly when every eigenvalue below it (the factor's
    negative pivots) is among them; when one is not, the solve runs again from ``shift``, below
    the spectrum. The eigenvalues of an interior solve are the Rayleigh quotients of its vectors
    (:func:`rayleigh_quotients`): ``sigma + 1 / theta`` carries the indefinite factorisation's
    round-off, up to 6e-11 relative against scipy's ``eigsh`` on TOSCA (david0), the quotients
    4e-14-3e-13."""
    n = S.shape[0]
    inner = None
    if area is not None and factor_choice(factor, n) == "qdldl":
        inner = interior_shift_invert(S, k, shift, area, cache=cache)
    if inner is not None:
        solve, centre = inner
        _one_copy(solve, window)
        try:
            out = _block_attempts(S, k, shift, tol, rng, block, factor, verify, threads, solve,
                                  "qdldl", centre=centre, below=solve.negative,
                                  progress=progress, window=window)
        finally:
            solve.release()
        if out is not None:
            return (out[0], None, None) if window else rayleigh_quotients(S, out[1])
    A = (S - shift * sp.eye(n, format="csc")).tocsc()
    try:
        solve, name = shift_invert(A, factor=factor, cache=cache, definite=True)
    except NotDefiniteError:  # the shift is not below the spectrum: move it there
        del A
        shift = checked_shift(S, shift, default_shift(S) if lower is None else lower,
                              factor=factor, known_bad=True)
        A = (S - shift * sp.eye(n, format="csc")).tocsc()
        solve, name = shift_invert(A, factor=factor, cache=cache)
    del A
    _one_copy(solve, window)
    try:
        return (*_block_attempts(S, k, shift, tol, rng, block, factor, verify, threads, solve,
                                 name, progress=progress, window=window), None)
    finally:
        if name in ("qdldl", "cvxopt"):  # the next factorisation of this pattern (another
            solve.release()              # potential of the same mesh) reuses the ordering


def _one_copy(solve, window):
    """With a ``window`` (the eigenvalues only, the memory-saving solve) the block solve keeps
    one copy of the factor (by columns) at any size."""
    if window and hasattr(solve, "one_copy"):
        solve.one_copy = True


def _block_attempts(S, k, shift, tol, rng, block, factor, verify, threads, solve, name,
                    centre=None, below=None, progress=None, window=None):
    """The remedies of :func:`_solve_block` around one factorisation ``solve`` of
    ``S - centre I`` (``centre`` defaults to ``shift``). With ``below`` (the eigenvalues under an
    interior ``centre``), None when the pairs found miss one of them. With a ``window``, the
    eigenvalues only (:func:`_values_only`): ``(vals, None)``."""
    n = S.shape[0]
    reorth = REORTH
    centre = shift if centre is None else centre
    while True:
        try:
            if window:
                theta, vecs, info = _values_only(S, solve, k, block, window, rng, tol, reorth,
                                                 threads, progress)
            else:
                theta, vecs, info = block_krylov_schur(solve, n, k, block=block, rng=rng,
                                                       tol=tol if tol > 0 else BLOCK_TOL,
                                                       reorth=reorth, threads=threads,
                                                       progress=progress)
        except RuntimeError as exc:
            if reorth <= 1.0:  # first remedy: Gram-Schmidt twice (a residual floor)
                log.info("block solver: %s; retrying with full re-orthogonalisation", exc)
                reorth = 2.0
                continue
            if block * 2 > BLOCK_MAX or not _basis_fits(n, k, block * 2):
                raise
            log.info("block solver did not converge with block %d: trying %d", block, block * 2)
            block *= 2
            continue
        vals, vecs = (vecs, None) if window else (centre + 1.0 / theta, vecs)
        log.debug("block Krylov-Schur (%s, block %d, shift %.6g%s): %s", name, block, centre,
                  f", window {window}" if window else "", info.as_dict())
        if below is not None:
            found = int(np.count_nonzero(theta < 0))
            if (found < below and largest_cluster(vals, shift) >= block
                    and block * 2 <= BLOCK_MAX and _basis_fits(n, k, block * 2)):
                log.info("%d eigenvalue(s) below the interior shift missed with block %d (a "
                         "larger cluster): trying %d", below - found, block, block * 2)
                block *= 2
                continue
            if found != below:
                log.info("interior shift %.6g: %d of the %d eigenvalues below it found; "
                         "solving from below the spectrum", centre, found, below)
                return None
        elif np.any(theta <= 0):  # a shift inside the spectrum: the pairs nearest it
            return vals, vecs
        if not verify:
            return vals, vecs
        if verify == "auto" and largest_cluster(vals, shift) < block:
            log.debug("no cluster of %d found: no eigenvalue can be missing", block)
            return vals, vecs
        top = float(vals.max())
        x = top - COUNT_BAND * (top - shift)
        below_x = count_below(S, x, factor=factor)
        found = int(np.count_nonzero(vals < x))
        if below_x is None:
            log.warning("eigen-solver: the eigenvalue count below %.6g could not be made (no "
                        "LDL^T without pivoting): missed eigenvalues are not ruled out", x)
        if below_x is None or below_x == found:
            return vals, vecs
        if below_x < found:
            raise RuntimeError(f"{found} eigenvalues found below {x:.6g} but the matrix has "
                               f"{below_x} (spurious eigenpairs)")
        if block * 2 > BLOCK_MAX or not _basis_fits(n, k, block * 2):
            raise RuntimeError(f"{below_x - found} eigenvalue(s) below {x:.6g} were missed with "
                               f"block {block}")
        log.info("%d eigenvalue(s) missed with block %d (a larger cluster): trying %d",
                 below_x - found, block, block * 2)
        block *= 2


def _values_only(S, solve, k, block, window, rng, tol, reorth, threads, progress):
    """``(theta, vals, info)`` of :func:`~o3d_schrodinger.spectral.krylov.block_krylov_schur_values`
    on ``solve``: ``vals`` the Rayleigh quotients of the Ritz vectors as they lock, each pair
    checked against the eigen-equation of ``S`` then (:data:`RESIDUAL_RTOL`, as
    :func:`check_converged` checks returned pairs); the vectors are not kept."""
    S = S.T if sp.isspmatrix_csc(S) else sp.csr_matrix(S)  # S is symmetric: rows, no copy
    norm = float(abs(S).sum(axis=0).max()) if S.nnz else 0.0
    quotients, worst = [], [0.0]

    def lock(X, theta):  # X: orthonormal columns, C-ordered
        SX = np.asarray(S @ X)
        vals = np.einsum("ij,ij->j", X, SX)
        SX -= X * vals
        worst[0] = max(worst[0], float(np.sqrt(np.einsum("ij,ij->j", SX, SX).max())))
        quotients.extend(vals)

    theta, info = block_krylov_schur_values(solve, S.shape[0], k, lock, block=block,
                                            window=window, tol=tol if tol > 0 else BLOCK_TOL,
                                            rng=rng, reorth=reorth, threads=threads,
                                            progress=progress)
    residual = worst[0] / max(norm, np.finfo(float).tiny)
    if not residual <= RESIDUAL_RTOL:
        raise SpectrumError(f"eigenvalues fail the eigen-equation: max ||S x - lambda x|| of the "
                            f"locked Ritz vectors is {residual:.2e} of ||S|| (accepted "
                            f"{RESIDUAL_RTOL:.0e})")
    log.debug("eigen-solver (values only) residual %.3g", residual)
    return theta, np.asarray(quotients), info


def rayleigh_quotients(S: SparseMatrix, vecs: np.ndarray, *, sort: bool = True):
    """``x^T S x / x^T x`` of every column of ``vecs``, ascending, with the columns and ``S X``
    in that order.

    For the low eigenvectors of a mesh operator the quotient's round-off is far below
    ``eps ||S||``, and its error from the vector's is quadratic.

    Parameters
    ----------
    S : (n, n) sparse symmetric matrix
    vecs : (n, k) array_like of float

    Returns
    -------
    vals : (k,) float64, ascending
    vecs : (n, k) float64, C-ordered, the columns in the order of ``vals``
    products : (n, k) float64, ``S vecs`` (for :func:`check_converged`)
    """
    X = np.ascontiguousarray(vecs, dtype=np.float64)  # scipy's product is 1.8x faster on rows
    SX = np.asarray((S if sp.isspmatrix_csr(S) else sp.csr_matrix(S)) @ X)
    vals = np.einsum("ij,ij->j", X, SX) / np.einsum("ij,ij->j", X, X)
    order = np.argsort(vals, kind="stable")
    if not sort or np.array_equal(order, np.arange(order.size)):
        return vals, X, SX
    return vals[order], np.ascontiguousarray(X[:, order]), np.ascontiguousarray(SX[:, order])


def check_converged(S: SparseMatrix, vals: np.ndarray, vecs: np.ndarray, *, seed: int = 0,
                    rng=None, residual_rtol: float = RESIDUAL_RTOL,
                    ortho_tol: float = ORTHO_TOL, products: np.ndarray | None = None) -> dict:
    """Check computed eigenpairs of the symmetric ``S`` against the eigen-equation itself.

    Parameters
    ----------
    S : (n, n) sparse symmetric matrix
    vals : (k,) float
    vecs : (n, k) float, meant to be orthonormal
    seed : int
        Seed of the random probes of the orthonormality estimate, when ``rng`` is not given.
    rng : numpy.random.Generator or int, optional
        Source of those probes; takes precedence over ``seed``.
    residual_rtol, ortho_tol : float
        Accepted ``max_j ||S x_j - lambda_j x_j|| / ||S||_1`` and ``||X^T X - I||`` (estimated
        as the largest ``||(X^T X - I) g|| / ||g||`` over ``PROBES`` Gaussian ``g``: ``k n``
        work a probe instead of ``k^2 n`` for the whole Gram matrix).
    products : (n, k) array_like of float, optional
        ``S vecs``, when the caller has it (:func:`rayleigh_quotients`).

    Returns
    -------
    dict
        ``residual`` and ``orthonormality``, the two measured values.

    Raises
    ------
    SpectrumError
        A check fails: the eigenpairs are wrong, whatever the solver reported.
    """
    # (scipy-stubs give the base class's sum(axis=...) no overload without out=; SciPy has it)
    norm = float(abs(S).sum(axis=0).max()) if S.nnz else 0.0  # type: ignore[call-overload]
    SX = sp.csr_matrix(S) @ np.ascontiguousarray(vecs) if products is None else products
    squares = np.zeros(vecs.shape[1])
    for r0 in range(0, vecs.shape[0], CHECK_ROWS):  # S x - lambda x by row slices: no (n, k) copy
        R = SX[r0:r0 + CHECK_ROWS] - vecs[r0:r0 + CHECK_ROWS] * vals
        squares += np.einsum("ij,ij->j", R, R)
    residual = float(np.sqrt(squares.max())) / max(norm, np.finfo(float).tiny)
    G = np.random.default_rng(seed if rng is None else rng).standard_normal((vecs.shape[1], PROBES))
    D = vecs.T @ (vecs @ G) - G
    ortho = float((np.linalg.norm(D, axis=0) / np.linalg.norm(G, axis=0)).max())
    if not residual <= residual_rtol:
        raise SpectrumError(f"eigenpairs fail the eigen-equation: max ||S x - lambda x|| is "
                            f"{residual:.2e} of ||S|| (accepted {residual_rtol:.0e})")
    if not ortho <= ortho_tol:
        raise SpectrumError(f"eigenvectors are not orthonormal: ||X^T X - I|| >= {ortho:.2e} "
                            f"(accepted {ortho_tol:.0e})")
    return {"residual": residual, "orthonormality": ortho}


def _solve_scipy(S, k, shift, tol, rng, maxiter):
    v0 = rng.standard_normal(S.shape[0])
    return sla.eigsh(S, k=k, sigma=shift, which="LM", v0=v0, tol=tol, maxiter=maxiter)


def _checked_mass(mass, n: int) -> np.ndarray:
    """The positive, finite ``(n,)`` diagonal of the lumped mass ``M`` (a diagonal matrix or its
    diagonal, :func:`~o3d_schrodinger.discretization.mass.mass_diagonal`)."""
    vector = isinstance(mass, np.ndarray) and mass.ndim == 1   # the pipeline's own form
    try:
        d = np.asarray(mass, dtype=np.float64) if vector else mass_diagonal(mass, n, name="mass M")
    except ValueError as exc:
        raise SpectrumError(str(exc)) from None
    if d.shape != (n,):
        raise SpectrumError(f"mass M must be the (n, n) lumped mass matrix or its (n,) diagonal, "
                            f"n = {n}; got shape {d.shape}")
    if not np.all(np.isfinite(d)) or not np.all(d > 0):
        zero = int(np.sum(d == 0))
        hint = (f"; {zero} zero masses are vertices of no triangle (laplacian(..., "
                "repair=True) drops them)" if zero else "")
        raise SpectrumError(f"mass M must be {n} positive finite values, got "
                            f"{int(np.sum(~(np.isfinite(d) & (d > 0))))} bad value(s){hint}")
    return d


def eigenpairs(S: SparseMatrix, k: int = 100, M=None, *, mass=None, shift: float | None = None,
               tol: float = 0.0, threads: int | None = 1, seed: int = 0, rng=None,
               psd_rtol: float = 1e-8,
               maxiter: int = 1000, method: SolverMethod = "auto", block: int = 8,
               factor: FactorName = "auto", verify: bool | str = "auto", interior: bool = True,
               factors=None, progress=None, vectors: bool = True, window: int | None = None
               ) -> tuple[np.ndarray, np.ndarray | None]:
    """The ``k`` smallest eigenpairs of ``S phi = lambda M phi``, ascending.

    The arguments follow :func:`scipy.sparse.linalg.eigsh`'s order: ``eigenpairs(S, k, M)``.

    Parameters
    ----------
    S : (n, n) sparse symmetric positive semi-definite matrix
    k : int
        Number of eigenpairs; ``k + 2 <= n`` is required.
    M : (n, n) diagonal sparse matrix, or (n,) array_like of float, optional
        A lumped (diagonal, positive) mass matrix, as :func:`~o3d_schrodinger.laplacian` returns
        it, or its diagonal (identity when omitted). The generalised problem is solved exactly
        as the standard problem of ``M^-1/2 S M^-1/2`` (same sparsity), whose eigenvectors
        ``psi`` give ``phi = M^-1/2 psi``. A matrix with off-diagonal entries (a consistent
        mass) is refused.
    mass : optional
        Deprecated: the same as ``M`` (its keyword-only name before), still accepted with a
        ``FutureWarning``; pass ``M``, as for ``eigsh``. Both at once is an error.
    shift : float, optional
        Shift-invert point, below the smallest eigenvalue (default: :func:`default_shift`; with
        a ``mass``, at most ``mean(diag) / n`` below zero, ``S`` being PSD). A shift that is not
        below the spectrum is moved there (and logged): the factorisation of ``S - shift I``
        shows it (a Cholesky or ``LDL^T`` that meets a pivot ``<= 0``), and the ``LDL^T``
        inertia says how many eigenvalues lie below it, or that ``S - shift I`` is singular
        (``shift`` is an eigenvalue, e.g. 0 for a Laplacian). The pairs returned are the ``k``
        lowest whatever the shift.
    tol : float
        ``scipy``: ARPACK's tolerance; ``block``: the relative residual of the shift-inverted
        pairs (0: machine precision for ARPACK, ``BLOCK_TOL`` for the block solver).
    threads : int or None
        Threads of the solve. The block solver runs OpenBLAS at one thread and shares its
        basis products among this many threads of its own (the same eigenpairs bit for bit for
        any number); ARPACK and the dense solver get this many BLAS threads. None leaves BLAS
        as it is (and the block solver at one thread).
    seed : int
        Seed of the fixed start vector(s), when ``rng`` is not given.
    rng : numpy.random.Generator or int, optional
        Source of every random number of the solve (start vectors, replacement directions,
        the probes of the orthonormality check): :func:`numpy.random.default_rng` of it.
        Takes precedence over ``seed``; the default (``seed=0``) makes repeated calls
        return the same eigenvectors.
    maxiter : int
        ARPACK restarts before giving up with :class:`SpectrumError` (shift-invert converges in a
        handful on a healthy operator; a numerically disconnected one can stall).
    method : {"auto", "block", "scipy", "dense"}
        ``auto``: ``dense`` up to ``DENSE_MAX`` vertices, else ``block`` (``dense`` or ``scipy``
        when the Krylov basis would not fit).
    block : int
        Block size of the block solver.
    factor : {"auto", "cholmod", "cholespy", "qdldl", "superlu"}
        Sparse factorisation of the block solver (``auto``: see
        :func:`~o3d_schrodinger.spectral.factorization.factor_choice`; ``qdldl`` solves a block on the
        OpenCL device, or a column at a time without one; see
        :mod:`~o3d_schrodinger.spectral.krylov`).
    verify : {"auto", True, False}
        Block solver: count the eigenvalues below the largest one found (one more sparse
        ``LDL^T``) and grow the block until none is missed. ``"auto"`` counts only when a
        cluster of ``block`` or more eigenvalues was found, the only case in which a block
        Krylov space can miss one (see ``_solve_block``); ``True`` always counts.
    factors : FactorCache, optional
        Orderings kept for the life of one ``describe``
        (:class:`~o3d_schrodinger.spectral.factor_cache.FactorCache`): the factorisation reuses the
        ordering of an earlier one of the same pattern held there, and leaves its own there.
    progress : callable, optional
        ``progress(converged, k)`` after each restart of the block solver (the pipeline's
        progress report); ignored by the other methods.
    interior : bool
        Block solver with a ``mass`` and QDLDL: shift inside the wanted spectrum (at Weyl's
        estimate of the ``factorization.INTERIOR_FRACTION k``-th eigenvalue, checked by the inertia of the
        factorisation), where the Krylov space converges in about 20 % fewer solves; the pairs
        found are proved to be the lowest ``k`` by the count of eigenvalues below that shift,
        else the solve is repeated from ``shift``. False: from ``shift`` only.

    vectors : bool
        Return the eigenvectors. False: the eigenvalues only; from ``VALUES_MIN`` rows (or with
        a ``window``) the block solver keeps no basis of ``2.4 k`` columns but a window of
        ``window`` (default :func:`~o3d_schrodinger.spectral.krylov.default_window`) in
        float64 and the converged vectors in float32 (about ``8 window + 4 k`` bytes a row
        instead of ``8 (2.4 k + block)``; see
        :func:`~o3d_schrodinger.spectral.krylov.block_krylov_schur_values`); each pair is
        checked against the eigen-equation as it converges, and its eigenvalue is the Rayleigh
        quotient of its vector then.
    window : int, optional
        The block solver's float64 window with ``vectors=False`` (at any size).

    Returns
    -------
    eigenvalues : (k,) float64, ascending, ``>= 0`` (round-off below zero is clipped)
    eigenvectors : (n, k) float64, ``M``-orthonormal columns (``phi^T M phi = I``), the
        largest-magnitude entry of each positive; None with ``vectors=False``

    Raises
    ------
    SpectrumError
        Asymmetric or non-finite ``S``, ``k`` too large, solver failure, a clearly negative
        eigenvalue (``S`` not PSD), or pairs that fail :func:`check_converged` (the true
        residual and orthonormality, checked after every iterative solve).
    """
    n = S.shape[0]
    if M is not None and mass is not None:
        raise TypeError("eigenpairs() got M and mass= (the same argument): pass M")
    if mass is not None:
        warnings.warn("eigenpairs(S, k, mass=...) is deprecated: pass the mass as the third "
                      "argument, eigenpairs(S, k, M), as for scipy.sparse.linalg.eigsh",
                      FutureWarning, stacklevel=2)
    mass = M if M is not None else mass
    _check_arguments(n, k, block, factor)
    which = _resolve_method(method, n, k, int(block))
    if window is None and not vectors and n >= VALUES_MIN:
        window = default_window(n, k, int(block))
    check_operator(S)
    S, scale, mass = _standard_problem(S, mass)
    diag = S.diagonal()
    lower = _lower_shift(S, scale is not None)
    if shift is None:
        shift = lower
    else:
        shift = float(shift)
        if not np.isfinite(shift):
            raise ValueError(f"shift must be a finite number or None, got {shift!r}")
        if which == "scipy":  # ARPACK returns the pairs nearest the shift: check it first
            shift = checked_shift(S, shift, lower, factor=factor)
    gen = np.random.default_rng(seed if rng is None else rng)
    own = 1  # threads of the block solver's own (BLAS kept at one thread each)
    if which == "block" and threads:
        own, threads = int(threads), 1
    elif which == "dense" and threads:
        # LAPACK's eigenpairs depend on its thread count (4e-13 on a 642-vertex mesh): one
        # thread gives the same bits whatever ``threads`` is, so a file indexed by a worker and
        # queried in-process is at distance 0 from itself
        threads = 1
    ctx = blas_threads(threads) if threads else contextlib.nullcontext()
    products = None  # S vecs, when the solver computed it
    vecs: np.ndarray | None
    try:
        with ctx:
            if which == "dense":  # all of them: the k lowest, whatever the shift
                vals, vecs = np.linalg.eigh(S.toarray())
                vals, vecs = vals[:k], vecs[:, :k]
            elif which == "block":
                area = float(mass.sum()) if interior and mass is not None else None
                vals, vecs, products = _solve_block(S, k, shift, tol, gen, int(block), factor,
                                                    verify, own, area, cache=factors,
                                                    progress=progress, lower=lower,
                                                    window=None if vectors else window)
            else:
                vals, vecs = _solve_scipy(S, k, shift, tol, gen, maxiter)
    except (sla.ArpackNoConvergence, sla.ArpackError, RuntimeError, np.linalg.LinAlgError) as exc:
        raise SpectrumError(f"eigen-solver ({which}) failed for k={k}, n={n}, "
                            f"shift={shift:.3g}: {exc}") from exc
    order = np.argsort(vals, kind="stable")
    if not np.array_equal(order, np.arange(order.size)):  # the block solver returns them sorted
        vals = vals[order]
        vecs = None if vecs is None else vecs[:, order]
        products = None if products is None else products[:, order]
    if not (np.all(np.isfinite(vals)) and (vecs is None or np.all(np.isfinite(vecs)))):
        raise SpectrumError("eigen-solver returned non-finite eigenpairs")
    if which != "dense" and vecs is not None:  # LAPACK is backward stable; the iterative
        checks = check_converged(S, vals, vecs, rng=gen, products=products)  # solvers are checked
        log.debug("eigen-solver (%s) checks: %s", which, checks)
    vals = _checked_values(vals, diag, psd_rtol)
    if not vectors:  # (below VALUES_MIN rows the full solve ran and was checked: its vectors go)
        return vals, None
    return vals, _normalised_vectors(vecs, scale)


def _check_arguments(n, k, block, factor):
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
        raise ValueError(f"k must be a positive integer, got {k!r}")
    if not isinstance(block, (int, np.integer)) or isinstance(block, bool) or block < 1:
        raise ValueError(f"block must be a positive integer, got {block!r}")
    if factor not in FACTORS:
        raise ValueError(f"factor must be one of {FACTORS}, got {factor!r}")
    if k + 2 > n:
        raise SpectrumError(f"k = {k} eigenpairs need at least k + 2 = {k + 2} vertices, the "
                            f"operator has {n}")


def _standard_problem(S, mass):
    """``(M^-1/2 S M^-1/2, M^-1/2, mass)`` (CSC, exactly symmetric), or ``(S, None, None)``
    without a mass."""
    n = S.shape[0]
    S = sp.csc_matrix(S)
    if mass is None:
        return S, None, None
    mass = _checked_mass(mass, n)
    scale = 1.0 / np.sqrt(mass)
    D = sp.diags(scale, format="csc")
    S = sp.csc_matrix(D @ S @ D)
    return (S + S.T) * 0.5, scale, mass  # exact symmetry after the scaling's round-off


def _checked_values(vals, diag, psd_rtol):
    """``vals`` with round-off below zero clipped; a clearly negative one raises."""
    # round-off in the eigenvalues is relative to the operator's norm, not to the eigenvalues
    # computed (which may all be tiny when the operator falls apart)
    tol = max(psd_rtol * abs(float(vals[-1])), 1e-12 * float(np.abs(diag).max()))
    if vals[0] < -tol:
        raise SpectrumError(f"operator is not positive semi-definite: smallest eigenvalue "
                            f"{vals[0]:.3g} (largest computed {vals[-1]:.3g})")
    return np.maximum(vals, 0.0)


def _normalised_vectors(vecs, scale):
    """``M^-1/2 vecs`` (in place) with each column's largest-magnitude entry positive, C-ordered."""
    if scale is not None:
        np.multiply(vecs, scale[:, None], out=vecs)  # every solver returns an array of its own
    # fix each eigenvector's sign: largest-magnitude entry positive (deterministic output); the
    # multiplication writes the C-ordered result
    idx = np.argmax(np.abs(vecs), axis=0)
    signs = np.sign(vecs[idx, np.arange(vecs.shape[1])])
    signs[signs == 0] = 1.0
    out = np.empty(vecs.shape, dtype=np.float64, order="C")
    return np.multiply(vecs, signs, out=out)
