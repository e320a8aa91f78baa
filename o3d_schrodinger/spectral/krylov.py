"""Block Krylov-Schur eigen-solver for a shift-inverted operator.

:func:`eigenpairs <o3d_schrodinger.spectral.spectrum.eigenpairs>` needs the ``k`` eigenvalues of a sparse
symmetric positive semi-definite ``S`` nearest a shift ``sigma``, i.e. the ``k`` largest
eigenvalues ``theta = 1 / (lambda - sigma)`` of ``T = (S - sigma I)^-1``
(:mod:`~o3d_schrodinger.spectral.factorization` makes ``T``). ARPACK's implicitly restarted
Lanczos spends most of its time in level-2 BLAS (re-orthogonalisation one vector at a time) and
in one-column triangular solves. Here:

* the Krylov space grows by blocks of ``block`` columns, so each step is one multi-right-hand-side
  sparse solve and a few level-3 BLAS products;
* one classical Gram-Schmidt pass against the whole basis, a second only when a column lost more
  than ``1 - REORTH`` of its norm (the Daniel-Gragg-Kaufman-Stewart criterion), and a Cholesky
  QR (twice) inside the block, with a pivoted QR and fresh random directions when the block is
  rank deficient;
* thick restarts (Krylov-Schur, Stewart 2001): the best Ritz vectors are kept, the converged
  leading ones are locked (no longer rotated), the rest of the basis is rebuilt;
* convergence when every wanted Ritz pair has ``||T x - theta x|| <= tol * |theta|``, read off the
  Krylov relation ``T Q = Q H + Q_next B`` (no extra solve).
"""

from __future__ import annotations

import logging
import mmap
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
from scipy.linalg.blas import dgemm

__all__ = ["block_krylov_schur", "block_krylov_schur_values", "WINDOW", "WINDOW_LARGE", "default_window", "KrylovInfo", "REORTH", "STALL", "ROW_PARTS"]

log = logging.getLogger(__name__)
#: Second Gram-Schmidt pass when a column keeps less than this fraction of its norm. One pass
#: holds the Ritz residuals down to ~1e-12 relative on the operators measured (TOSCA, spheres);
#: ``reorth > 1`` makes it classical Gram-Schmidt twice, needed for tighter tolerances.
REORTH = 0.1
#: Give up when no further pair converged in this many restarts.
STALL = 12
_ROW_CHUNK = 8192  # rows per step of the in-place basis rotation at a restart
#: The basis products are summed over this many fixed row slices, whatever the thread count, so
#: one thread and several give the same numbers bit for bit.
ROW_PARTS = 4


@dataclass
class KrylovInfo:
    """Work done by :func:`block_krylov_schur`."""

    solves: int = 0
    restarts: int = 0
    second_passes: int = 0
    steps: int = 0
    converged: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _orthonormalise(W, Q, rng, gram=None, out=None):
    """``W = Qn R`` with orthonormal ``Qn`` also orthogonal to ``Q`` (already projected out).

    Cholesky QR twice (``gram``: ``W^T W`` when already known) when ``W`` is well conditioned;
    otherwise a pivoted QR in which directions lost to round-off are replaced by random ones
    orthogonal to ``Q`` (their rows of ``R`` are 0). ``Qn`` is written into ``out`` (a
    Fortran-ordered ``W``-shaped view, e.g. the next basis block) when given.
    """
    try:
        R1 = la.cholesky(W.T @ W if gram is None else gram)
        d = np.abs(np.diag(R1))
        if d.min() > 1e-5 * d.max():  # kappa(W) < ~1e5: the triangular inverses are accurate
            Q1 = dgemm(1.0, W, la.solve_triangular(R1, np.eye(len(R1))))
            R2 = la.cholesky(Q1.T @ Q1)
            inv2 = la.solve_triangular(R2, np.eye(len(R2)))
            if out is None:
                return dgemm(1.0, Q1, inv2), R2 @ R1
            Qn = dgemm(1.0, Q1, inv2, 0.0, out, overwrite_c=True)
            if not np.shares_memory(Qn, out):  # pragma: no cover - out was not Fortran-ordered
                out[...] = Qn
            return out, R2 @ R1
    except la.LinAlgError:
        pass
    Qn, Rp, piv = la.qr(W, mode="economic", pivoting=True)
    R = np.empty_like(Rp)
    R[:, piv] = Rp
    d = np.abs(np.diag(Rp))
    bad = np.flatnonzero(d <= 1e-10 * max(d.max(), np.finfo(float).tiny))
    if bad.size:
        good = np.setdiff1d(np.arange(W.shape[1]), bad)
        Z = rng.standard_normal((W.shape[0], bad.size))
        for _ in range(2):
            for basis in (Q, Qn[:, good]):
                Z -= basis @ (basis.T @ Z)
        Qn[:, bad] = la.qr(Z, mode="economic")[0]
        for _ in range(2):  # keep the random block orthogonal to the kept part of Qn too
            Qn[:, bad] -= Qn[:, good] @ (Qn[:, good].T @ Qn[:, bad])
            Qn[:, bad] = la.qr(Qn[:, bad], mode="economic")[0]
        R[bad, :] = 0.0
    if out is not None:
        out[...] = Qn
        return out, R
    return np.asfortranarray(Qn), R


def _ritz_pairs(H, locked, m, b, tol):
    """Ritz values (by decreasing ``|theta|``), their vectors in the basis, the residual block
    ``B Y`` and which pairs have converged, for the unlocked part of the basis ``[locked, m)``."""
    Ha = H[locked:m, locked:m]
    theta, Y = la.eigh(0.5 * (Ha + Ha.T))
    order = np.argsort(-np.abs(theta), kind="stable")
    theta, Y = theta[order], Y[:, order]
    BY = H[m:m + b, locked:m] @ Y
    conv = np.linalg.norm(BY, axis=0) <= tol * np.abs(theta)
    return theta, Y, BY, conv


class _Rows:
    """The rows ``[0, n)`` cut into ``ROW_PARTS`` fixed slices, and the threads that work on them.

    The tall products of the block solver (``Q^T W``, ``W - Q C``, the restart's ``Q Y``) read the
    basis from memory at about half the speed a plain sum streams it with one OpenBLAS thread,
    and OpenBLAS's own threads made them slower on two cores; one slice per Python thread (BLAS
    releases the GIL, one BLAS thread each) reads it on every core. The partial sums of
    ``Q^T W`` are added in slice order, so the result does not depend on the thread count.
    """

    def __init__(self, n: int, threads: int = 1):
        cuts = [(n * i // ROW_PARTS) // 8 * 8 for i in range(ROW_PARTS)] + [n]
        self.slices = [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
        self._pool = None
        if threads > 1 and len(self.slices) > 1:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(min(threads, len(self.slices)),
                                            thread_name_prefix="o3ds-rows")

    def map(self, fn, slices=None):
        """``[fn(rows) for rows in slices]`` (default: the fixed slices), on the threads when
        there are several."""
        slices = self.slices if slices is None else slices
        if self._pool is None:
            return [fn(r) for r in slices]
        return list(self._pool.map(fn, slices))

    def project(self, Q, W):
        """``Q^T W``, summed over the slices in order (a Fortran-ordered ``(Q cols, W cols)``).

        Each part is the wide product ``W^T Q`` (``(b, cols)``): OpenBLAS runs that shape 15 %
        faster than the tall ``Q^T W`` on the Fortran-ordered basis."""
        parts = self.map(lambda r: W[r].T @ Q[r])
        C = parts[0]
        for part in parts[1:]:
            C += part
        return C.T

    def subtract(self, W, Q, C):
        """``W -= Q C`` in place, slice by slice.

        Each slice's ``Q C`` is computed as the wide ``C^T Q^T`` (``(b, rows)``, C-ordered, i.e.
        laid out as W's Fortran-ordered rows): 20 % faster than the tall product."""
        Ct = np.ascontiguousarray(C.T)

        def one(r):
            part = np.empty((W.shape[1], r.stop - r.start))
            np.matmul(Ct, Q[r].T, out=part)
            W[r] -= part.T
        self.map(one)
        return W

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


def _basis(n: int, columns: int) -> np.ndarray:
    """A zeroed ``(n, columns)`` Fortran-ordered basis; on Linux in an anonymous memory map, so
    that :func:`_leading_columns` can hand the pages of the columns past the Ritz vectors back
    to the system (at 2.1M vertices the basis is 4 GB, the 100 Ritz vectors 1.7 GB)."""
    if not hasattr(mmap, "MADV_DONTNEED") or n * columns == 0:
        return np.zeros((n, columns), order="F")
    buf = mmap.mmap(-1, 8 * n * columns)
    return np.ndarray((n, columns), dtype=np.float64, buffer=buf, order="F")


def _leading_columns(Q: np.ndarray, k: int) -> np.ndarray:
    """``Q[:, :k]`` of a basis made by :func:`_basis`, the memory of the other columns freed:
    a view whose later pages are released (``madvise``), or a copy when ``Q`` is not mapped."""
    buf = Q.base
    if not isinstance(buf, mmap.mmap):
        return np.array(Q[:, :k], order="F")
    X = Q[:, :k]
    start = -(-8 * Q.shape[0] * k // mmap.PAGESIZE) * mmap.PAGESIZE
    if start < len(buf):
        buf.madvise(mmap.MADV_DONTNEED, start, len(buf) - start)
    return X


def block_krylov_schur(solve, n: int, k: int, *, block: int = 8, basis: int | None = None,
                       tol: float = 1e-10, seed: int = 0, rng=None, maxrestart: int = 60,
                       reorth: float = REORTH, threads: int = 1, progress=None):
    """The ``k`` eigenpairs of largest ``|theta|`` of the symmetric ``T``, given ``solve(X) = T X``.

    Parameters
    ----------
    solve : callable
        ``(n, block)`` float64 array -> ``(n, block)`` array, the operator ``T``.
    n, k : int
        Size of ``T`` and number of wanted eigenpairs.
    block : int
        Columns added per step.
    basis : int, optional
        Largest basis before a restart, rounded up to whole blocks (default ``2.4 k``, at least
        ``k + 8 block``).
    tol : float
        Relative residual ``||T x - theta x|| / |theta|`` each wanted pair must reach.
    seed : int
        Seed of the random start block when ``rng`` is not given (the result is deterministic
        for a fixed seed).
    rng : numpy.random.Generator or int, optional
        Source of the random start block and of the directions that replace lost ones
        (:func:`numpy.random.default_rng`); takes precedence over ``seed``.
    maxrestart : int
        Restarts before giving up (also after ``STALL`` restarts without a newly converged pair).
    reorth : float
        Second Gram-Schmidt pass when a column keeps less than this fraction of its norm after
        the first (``> 1``: always).
    threads : int
        Python threads sharing the basis products by rows (:class:`_Rows`; call it with one
        BLAS thread); the result is the same bit for bit for any number.
    progress : callable, optional
        ``progress(converged, k, solves)`` after each block step and at the end (a progress
        report; it must not raise): the pairs converged at the last restart and the columns
        solved so far.

    Returns
    -------
    theta : (k,) float64, by decreasing ``|theta|``
    X : (n, k) float64 (Fortran order), orthonormal Ritz vectors
    info : KrylovInfo

    Raises
    ------
    RuntimeError
        No convergence within ``maxrestart`` restarts (or a stall), or the basis does not fit
        (``n`` too small for ``basis + block`` columns).
    """
    rows = _Rows(n, threads)
    try:
        return _krylov_schur(solve, n, k, block, basis, tol, seed, rng, maxrestart, reorth, rows,
                             progress)
    finally:
        rows.close()


def _krylov_schur(solve, n, k, block, basis, tol, seed, rng, maxrestart, reorth, rows,
                  progress=None):
    b = int(block)
    m_max = int(basis) if basis is not None else max(int(np.ceil(2.4 * k)), k + 8 * b)
    m_max = -(-m_max // b) * b
    M = m_max + b
    if M > n:
        raise RuntimeError(f"Krylov basis of {M} columns does not fit n = {n}")
    rng = np.random.default_rng(seed if rng is None else rng)
    Q = _basis(n, M)
    H = np.zeros((M, M))
    Q[:, :b] = la.qr(rng.standard_normal((n, b)), mode="economic")[0]
    info = KrylovInfo()
    locked = 0              # leading basis columns that are converged, fixed Ritz vectors
    best, best_at = 0, 0    # most pairs converged so far, and at which restart
    applied, ncol = 0, b    # columns T has been applied to; columns in the basis
    rate, done = None, 0    # pairs converged per step in the last cycle; converged at its end
    while True:
        ritz, steps = None, 0
        while ncol + b <= M:  # expand by whole blocks
            a = applied
            W = np.array(solve(Q[:, a:a + b]), dtype=np.float64, order="F")
            info.solves += b
            info.steps += 1
            if not np.all(np.isfinite(W)):
                raise RuntimeError("the shift-invert solve returned non-finite values")
            Qc = Q[:, :ncol]
            C = rows.project(Qc, W)
            W = rows.subtract(W, Qc, C)
            gram = W.T @ W
            kept = np.diag(gram)  # |w - Q C|^2 against |w|^2 = |C|^2 + |w - Q C|^2
            if np.any(kept < reorth ** 2 * (kept + np.einsum("ij,ij->j", C, C))):
                info.second_passes += 1
                C2 = rows.project(Qc, W)
                W = rows.subtract(W, Qc, C2)
                C += C2
                gram = None
            _, R = _orthonormalise(W, Qc, rng, gram, out=Q[:, ncol:ncol + b])
            C[:locked] = 0.0  # locked pairs are deflated: their couplings are round-off
            H[:ncol, a:a + b] = C
            H[ncol:ncol + b, a:a + b] = R
            applied += b
            ncol += b
            steps += 1
            if progress is not None:
                progress(done, k, info.solves)
            # stop inside a cycle once every wanted pair converged: checked (one small eigh)
            # only from the step at which last cycle's pace says they may have
            if rate is not None and ncol + b <= M and done + rate * steps >= k - b:
                ritz = _ritz_pairs(H, locked, applied, b, tol)
                if ritz[3][:k - locked].all():
                    break
                ritz = None
        m = applied
        theta, Y, BY, conv = ritz if ritz is not None else _ritz_pairs(H, locked, m, b, tol)
        want = k - locked
        if conv[:want].all():
            thetas = np.r_[np.diag(H)[:locked], theta[:want]]
            info.converged = k
            order = np.argsort(-np.abs(thetas), kind="stable")
            # the columns of X written once, already in that order: a locked pair is its basis
            # vector, the others Q times their Ritz coefficients
            is_locked = order < locked
            kept = order[is_locked]
            cols, Ys = np.flatnonzero(~is_locked), Y[:, order[~is_locked] - locked]

            def ritz_vectors(r):  # into the basis's first k columns, row slice by row slice:
                part = np.empty((r.stop - r.start, k))  # each slice reads its own rows only
                part[:, is_locked] = Q[r, kept]
                part[:, cols] = Q[r, locked:m] @ Ys
                Q[r, :k] = part
            rows.map(ritz_vectors, [slice(r0, min(r0 + _ROW_CHUNK, n))
                                    for r0 in range(0, n, _ROW_CHUNK)])
            if progress is not None:
                progress(k, k, info.solves)
            return thetas[order], _leading_columns(Q, k), info
        now = locked + int(conv[:want].sum())
        rate, done = (now - done) / max(steps, 1), now
        if done > best:
            best, best_at = done, info.restarts
        if info.restarts >= maxrestart or info.restarts - best_at >= STALL:
            raise RuntimeError(f"no convergence after {info.restarts} restarts "
                               f"({done} of {k} pairs converged)")
        info.restarts += 1
        # thick restart: keep the best p Ritz vectors, lock the converged leading ones
        p = min(k + ((m - k) // 2) // b * b, m - b)
        p = max(p, locked + b)
        newly = 0
        while newly < want and conv[newly]:
            newly += 1
        keep = p - locked
        Yk = Y[:, :keep]

        def rotate(r):
            Q[r, locked:p] = Q[r, locked:m] @ Yk
        rows.map(rotate, [slice(r0, r0 + _ROW_CHUNK) for r0 in range(0, n, _ROW_CHUNK)])
        Q[:, p:p + b] = Q[:, m:m + b]
        locked_theta = np.diag(H)[:locked].copy()
        H[:] = 0.0
        H[np.arange(locked), np.arange(locked)] = locked_theta
        H[np.arange(locked, p), np.arange(locked, p)] = theta[:keep]
        H[p:p + b, locked:p] = BY[:, :keep]
        H[p:p + b, locked:locked + newly] = 0.0
        locked += newly
        applied, ncol = p, p + b
        info.converged = locked


#: :func:`block_krylov_schur_values`: columns of the float64 working basis (the next block
#: besides; the locked Ritz vectors live apart in float32) from ``WINDOW_MIN`` rows up to
#: ``WINDOW_LARGE_MIN``. Block-column solves for k = 100: on TOSCA's michael0 (52k vertices)
#: windows of 64, 96 and 240 columns took 488, 352 and 328, as many as
#: :func:`block_krylov_schur`'s 248 columns; on a 131k-vertex scan 64, 96, 128 and 240 columns
#: took 528, 360, 352 and 352 (before the solve stopped inside a cycle).
WINDOW = 96
#: The window from ``WINDOW_LARGE_MIN`` rows, where the memory is what limits (48 columns took
#: 776 solves on michael0).
WINDOW_LARGE = 64
WINDOW_LARGE_MIN = 1_000_000
#: Below this many rows the window is :func:`block_krylov_schur`'s whole basis (the fewest
#: solves; the memory is small there).
WINDOW_MIN = 250_000


def default_window(n: int, k: int, block: int = 8) -> int:
    """The window :func:`block_krylov_schur_values` runs with for ``k`` pairs of an operator of
    ``n`` rows.

    Parameters
    ----------
    n, k : int
        Rows of the operator and pairs wanted.
    block : int
        The Krylov block.

    Returns
    -------
    int
        :func:`block_krylov_schur`'s basis below ``WINDOW_MIN`` rows (at most what fits beside
        the ``k`` locked vectors), ``WINDOW`` up to ``WINDOW_LARGE_MIN``, ``WINDOW_LARGE`` from
        there.
    """
    if n < WINDOW_MIN:  # (at most what fits beside the k locked vectors)
        return max(min(max(int(np.ceil(2.4 * k)), k + 8 * block), n - k - block), 4 * block)
    return WINDOW_LARGE if n >= WINDOW_LARGE_MIN else WINDOW


#: Rows per chunk of the locked vectors converted to float64 (524k rows, 100 locked against a
#: block of 8, one thread: 0.53 s a projection with 8192 rows, 0.78 s with 1024, 1.07 s with 256).
_LOCKED_CHUNK = 8192


#: Ritz vectors formed, checked and locked at a time by :func:`block_krylov_schur_values` (a
#: restart may lock dozens: their ``(n, j)`` float64 vectors and the caller's products of them
#: were 1.5 GB at 2.1M rows for 30).
_LOCK_GROUP = 8


class _Locked:
    """The locked Ritz vectors of :func:`block_krylov_schur_values`, stored in float32 (4 bytes
    a vertex and pair): the solver only projects them out of each new block (the deflation), in
    float64, by row chunks of ``_ROW_CHUNK`` converted on the fly. Their rounding leaves a
    component of order ``eps32 / sqrt(n)`` of a new block along a true eigenvector, which the
    next projection removes again."""

    def __init__(self, n: int, k: int, rows: _Rows):
        self.Z = np.empty((n, k), dtype=np.float32, order="F")
        self.count = 0
        self._chunks = [slice(r0, min(r0 + _LOCKED_CHUNK, n)) for r0 in range(0, n, _LOCKED_CHUNK)]
        self._rows = rows

    def add(self, X):
        self.Z[:, self.count:self.count + X.shape[1]] = X
        self.count += X.shape[1]

    def _parts(self):
        """The chunks grouped into the row slices of :class:`_Rows` (one list per thread)."""
        return [[c for c in self._chunks if s.start <= c.start < s.stop] for s in self._rows.slices]

    def project_out(self, W):
        """``W -= Z Z^T W`` (float64 arithmetic); returns ``|Z^T W|^2`` per column."""
        L = self.count
        if L == 0:
            return np.zeros(W.shape[1])

        def dot(chunks):
            C = np.zeros((W.shape[1], L))
            for r in chunks:
                C += W[r].T @ self.Z[r, :L].astype(np.float64)
            return C
        C = None
        for part in self._rows.map(dot, self._parts()):
            C = part if C is None else C + part

        def sub(chunks):
            for r in chunks:
                W[r] -= self.Z[r, :L].astype(np.float64) @ C.T
        self._rows.map(sub, self._parts())
        return np.einsum("ij,ij->i", C, C)


def block_krylov_schur_values(solve, n: int, k: int, lock, *, block: int = 8,
                              window: int | None = None, tol: float = 1e-10, seed: int = 0,
                              rng=None,
                              maxrestart: int = 200, reorth: float = REORTH, threads: int = 1,
                              progress=None):
    """The ``k`` eigenvalues of largest ``|theta|`` of the symmetric ``T`` (``solve(X) = T X``)
    with a working basis of ``window`` columns: the memory of a few dozen vectors, not ``2.4 k``.

    The Krylov-Schur iteration of :func:`block_krylov_schur` on a window of the spectrum: each
    restart locks the leading converged Ritz pairs, hands their vectors to ``lock`` and keeps
    them only in float32, to project them out of every new block (deflation); the window moves
    on to the next pairs. With a shift below the spectrum (or inside it), the pairs lock from the
    one nearest the shift outwards.

    Parameters
    ----------
    solve : callable
        ``(n, block)`` float64 array -> ``(n, block)`` array, the operator ``T``.
    n, k : int
    lock : callable
        ``lock(X, theta)`` with the ``(n, j)`` float64 Ritz vectors (orthonormal, C order)
        of the pairs just locked and their values, before they are rounded to float32 (the
        caller's Rayleigh quotients and residual checks); it may raise to stop the solve.
    block, tol, seed, rng, reorth, threads, progress
        As :func:`block_krylov_schur`.
    window : int, optional
        Columns of the float64 basis before a restart, rounded up to whole blocks (at least
        ``4 block``; default :func:`default_window`).
    maxrestart : int
        Restarts before giving up (also after ``STALL`` restarts without a newly locked pair).

    Returns
    -------
    theta : (k,) float64
        In the order the pairs locked.
    info : KrylovInfo

    Raises
    ------
    RuntimeError
        No convergence, or the basis does not fit.
    """
    rows = _Rows(n, threads)
    try:
        window = default_window(n, k, block) if window is None else int(window)
        return _values_kernel(solve, n, k, lock, int(block), window, tol,
                              np.random.default_rng(seed if rng is None else rng), maxrestart,
                              reorth, rows, progress)
    finally:
        rows.close()


def _values_kernel(solve, n, k, lock, b, window, tol, rng, maxrestart, reorth, rows, progress):
    m_max = max(-(-window // b) * b, 4 * b)
    M = m_max + b
    if M + k > n:
        raise RuntimeError(f"Krylov window of {M} columns and {k} locked do not fit n = {n}")
    Q = np.zeros((n, M), order="F")
    H = np.zeros((M, M))
    Q[:, :b] = la.qr(rng.standard_normal((n, b)), mode="economic")[0]
    locked = _Locked(n, k, rows)
    thetas, info = [], KrylovInfo()
    applied, ncol, best_at = 0, b, 0
    while True:
        want, ritz = k - locked.count, None
        while ncol + b <= M:
            _values_step(solve, Q, H, applied, ncol, b, locked, rows, rng, reorth, info)
            applied += b
            ncol += b
            if progress is not None:
                progress(locked.count, k, info.solves)
            if applied - b >= want and ncol + b <= M:  # the last pairs may be done before the
                ritz = _ritz_pairs(H, 0, applied, b, tol)  # window is full (an eigh of <= M^2)
                if ritz[3][:want].all():
                    break
                ritz = None
        theta, Y, BY, conv = ritz if ritz is not None else _ritz_pairs(H, 0, applied, b, tol)
        newly = 0
        while newly < min(want, applied - b) and conv[newly]:
            newly += 1
        for j0 in range(0, newly, _LOCK_GROUP):  # a group at a time: (n, group) arrays only
            j1 = min(j0 + _LOCK_GROUP, newly)
            X = np.empty((n, j1 - j0))  # C-ordered: the caller's sparse products read rows
            Yn = Y[:, j0:j1]

            def ritz_rows(r):
                X[r] = Q[r, :applied] @ Yn
            rows.map(ritz_rows, [slice(r0, min(r0 + _ROW_CHUNK, n))
                                 for r0 in range(0, n, _ROW_CHUNK)])
            lock(X, theta[j0:j1])
            locked.add(X)
            del X
        if newly:
            thetas.extend(theta[:newly])
            best_at = info.restarts
        info.converged = locked.count
        if locked.count >= k:
            if progress is not None:
                progress(k, k, info.solves)
            return np.asarray(thetas[:k]), info
        if info.restarts >= maxrestart or info.restarts - best_at >= STALL:
            raise RuntimeError(f"no convergence after {info.restarts} restarts "
                               f"({locked.count} of {k} pairs converged)")
        info.restarts += 1
        applied, ncol = _values_restart(Q, H, theta, Y, BY, newly, applied, b, k - locked.count,
                                        rows)


def _values_step(solve, Q, H, a, ncol, b, locked, rows, rng, reorth, info):
    """One block step of :func:`block_krylov_schur_values`: ``T`` applied to the block at
    column ``a``, the result orthogonalised against the locked vectors and the window (twice
    when a column lost more than ``1 - reorth`` of its norm) and written at column ``ncol``."""
    W = solve(Q[:, a:a + b])  # a new F-ordered float64 array of the solve's is taken as is
    own = (isinstance(W, np.ndarray) and W.dtype == np.float64 and W.flags.f_contiguous
           and W.flags.writeable and not np.may_share_memory(W, Q))
    W = W if own else np.array(W, dtype=np.float64, order="F")
    info.solves += b
    info.steps += 1
    if not np.all(np.isfinite(W)):
        raise RuntimeError("the shift-invert solve returned non-finite values")
    Qc = Q[:, :ncol]
    gone = locked.project_out(W)
    C = rows.project(Qc, W)
    W = rows.subtract(W, Qc, C)
    gram = W.T @ W
    kept = np.diag(gram)
    if np.any(kept < reorth ** 2 * (kept + gone + np.einsum("ij,ij->j", C, C))):
        info.second_passes += 1
        locked.project_out(W)
        C2 = rows.project(Qc, W)
        W = rows.subtract(W, Qc, C2)
        C += C2
        gram = None
    _, R = _orthonormalise(W, Qc, rng, gram, out=Q[:, ncol:ncol + b])
    H[:ncol, a:a + b] = C
    H[ncol:ncol + b, a:a + b] = R


def _values_restart(Q, H, theta, Y, BY, newly, m, b, want, rows):
    """Thick restart of the window after ``newly`` pairs locked: the next ``p`` Ritz vectors
    stay (``p`` about half the window beyond the wanted ones), the residual block follows them.
    Returns ``(applied, ncol)``."""
    nev = min(want, m // 2 // b * b)  # (keeping 3/4 or all of it took more solves)
    p = max(min(nev + ((m - nev) // 2) // b * b, m - b), b)
    keep = Y[:, newly:newly + p]
    p = keep.shape[1]

    def rotate(r):
        Q[r, :p] = Q[r, :m] @ keep
    rows.map(rotate, [slice(r0, r0 + _ROW_CHUNK) for r0 in range(0, Q.shape[0], _ROW_CHUNK)])
    Q[:, p:p + b] = Q[:, m:m + b]
    H[:] = 0.0
    H[np.arange(p), np.arange(p)] = theta[newly:newly + p]
    H[p:p + b, :p] = BY[:, newly:newly + p]
    return p, p + b
