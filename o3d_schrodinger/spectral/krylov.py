"""Block Krylov-Schur eigen-solver for the shift-inverted operator, and its sparse factorisation.

:func:`eigenpairs <o3d_schrodinger.spectral.spectrum.eigenpairs>` needs the ``k`` eigenvalues of a sparse
symmetric positive semi-definite ``S`` nearest a shift ``sigma`` below its spectrum, i.e. the
``k`` largest eigenvalues ``theta = 1 / (lambda - sigma)`` of ``T = (S - sigma I)^-1``.
ARPACK's implicitly restarted Lanczos spends most of its time in level-2 BLAS
(re-orthogonalisation one vector at a time) and in one-column triangular solves. Here:

* the Krylov space grows by blocks of ``block`` columns, so each step is one multi-right-hand-side
  sparse solve and a few level-3 BLAS products;
* one classical Gram-Schmidt pass against the whole basis, a second only when a column lost more
  than ``1 - REORTH`` of its norm (the Daniel-Gragg-Kaufman-Stewart criterion), and a Cholesky
  QR (twice) inside the block, with a pivoted QR and fresh random directions when the block is
  rank deficient;
* thick restarts (Krylov-Schur, Stewart 2001): the best Ritz vectors are kept, the converged
  leading ones are locked (no longer rotated), the rest of the basis is rebuilt;
* the shift-invert point may lie inside the wanted eigenvalues (:func:`interior_shift_invert`:
  QDLDL's ``LDL^T`` of an indefinite matrix, whose inertia counts the eigenvalues below it);
* convergence when every wanted Ritz pair has ``||T x - theta x|| <= tol * |theta|``, read off the
  Krylov relation ``T Q = Q H + Q_next B`` (no extra solve).

The factorisation (``factor=``, :func:`factor_choice`) is a sparse Cholesky where one is
installed: CHOLMOD through scikit-sparse (``cholmod``; needs SuiteSparse from the system);
without it, up to ``QDLDL_MAX`` rows and with an OpenCL device, QDLDL's ``LDL^T`` (``qdldl``,
pip wheels) with its block solves in ``kernels/ldl.cl``; else CHOLMOD inside cholespy's
self-contained wheels (``cholespy``, a plain pip dependency); else SuperLU (scipy, symmetric mode,
minimum degree on ``A + A^T``). An indefinite shifted matrix falls back to SuperLU with partial
pivoting. All give the same eigenpairs to round-off (``tests/test_fast_eigen.py``).

Sylvester counts (:func:`count_below`) need an ``LDL^T`` of an indefinite matrix: scikit-sparse's
simplicial CHOLMOD gives one; cholespy gives only ``LL^T``, so without scikit-sparse the count
is QDLDL's (``qdldl``, pip wheels), else SuperLU's.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
from scipy.linalg.blas import dgemm
import scipy.sparse as sp
import scipy.sparse.linalg as sla

__all__ = ["FACTORS", "shift_invert", "count_below", "block_krylov_schur", "KrylovInfo",
           "cholmod_available", "cholespy_available", "qdldl_available", "factor_choice",
           "forget_released", "interior_shift_invert", "QDLDL_MAX", "CHOLESPY_MIN"]

log = logging.getLogger(__name__)
FACTORS = ("auto", "cholmod", "cholespy", "qdldl", "superlu")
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


def cholmod_available() -> bool:
    """True when ``sksparse.cholmod`` (scikit-sparse on SuiteSparse) imports."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def cholespy_available() -> bool:
    """True when ``cholespy`` (CHOLMOD in a self-contained wheel) imports."""
    try:
        import cholespy  # noqa: F401
    except ImportError:
        return False
    return True


#: ``factor="auto"`` with both CHOLMODs installed: scikit-sparse's simplicial factor below this
#: many rows (it factorises 3x faster at 20k-50k), cholespy's supernodal one from here (its
#: multi-right-hand-side solves are 1.6x faster at 210k; bench: benchmarks/bench_peers.py).
CHOLESPY_MIN = 100_000
#: ``factor="auto"`` without scikit-sparse: QDLDL with the OpenCL block solve (see
#: :class:`_QdldlSolve`) up to this many rows, cholespy above. QDLDL's ``LDL^T`` also allows the
#: shift inside the spectrum (:func:`interior_shift_invert`): at 210k rows an eigen-solve took
#: 14.2 s against cholespy's 16.6 s below the spectrum with one thread, 10.7 s against 14.5 s
#: with two. Its AMD order fills more than cholespy's supernodal nested dissection: the smoothing
#: step of a million vertices took 128 s with it against 48 s (``benchmarks/bench_large.py``).
QDLDL_MAX = 250_000


def _opencl_available() -> bool:
    from o3d_schrodinger.discretization import opencl

    return opencl.available()


def factor_choice(factor: str = "auto", n: int = 0) -> str:
    """The factorisation ``factor`` resolves to here: ``cholmod``, ``cholespy``, ``qdldl`` or
    ``superlu``.

    Parameters
    ----------
    factor : {"auto", "cholmod", "cholespy", "qdldl", "superlu"}
    n : int
        Rows of the matrix. ``auto``: with scikit-sparse installed, its CHOLMOD below
        ``CHOLESPY_MIN`` rows and cholespy from there (when installed); without it, QDLDL up
        to ``QDLDL_MAX`` rows when an OpenCL device solves its blocks (it factorises 2x faster
        than cholespy and solves a block of 8 in ~0.7 of the time at 50k rows), else cholespy;
        SuperLU when none is installed.

    Returns
    -------
    str
    """
    if factor not in FACTORS:
        raise ValueError(f"factor must be one of {FACTORS}, got {factor!r}")
    if factor != "auto":
        return factor
    if cholmod_available():
        return "cholespy" if n >= CHOLESPY_MIN and cholespy_available() else "cholmod"
    if n <= QDLDL_MAX and qdldl_available() and _opencl_available():
        return "qdldl"  # (cholespy is not imported: 30 ms of a one-file process)
    return "cholespy" if cholespy_available() else "superlu"


class _CholespySolve:
    """``solve(B)`` with a cholespy factor (C-ordered right-hand sides and result)."""

    def __init__(self, A: sp.csc_matrix):
        from cholespy import CholeskySolverD, MatrixType

        self.n = A.shape[0]
        self._factor = CholeskySolverD(self.n, A.indptr.astype(np.int32),
                                       A.indices.astype(np.int32),
                                       np.ascontiguousarray(A.data, dtype=np.float64),
                                       MatrixType.CSC)

    def __call__(self, B):
        B = np.ascontiguousarray(B, dtype=np.float64)
        X = np.empty_like(B)
        self._factor.solve(B, X)
        return X


#: At most one QDLDL solver handed back by :meth:`_QdldlSolve.release` (its owner is done with
#: it), kept for the next QDLDL factorisation of the same sparsity pattern, which then skips the
#: AMD ordering and symbolic analysis (``qdldl.Solver.update``: 0.075 s against 0.25 s for a
#: fresh factorisation at 52k rows, the same factor bit for bit). ``describe`` factorises its
#: smoothing step and then its shift-inverted operator on one pattern.
_RELEASED: list = []
_RELEASED_LOCK = threading.Lock()


def forget_released() -> None:
    """Drop the factor a finished solve handed back (:meth:`_QdldlSolve.release`), so the next
    factorisation starts afresh: for a benchmark that repeats one solve, whose later runs would
    otherwise reuse the first run's ordering."""
    with _RELEASED_LOCK:
        _RELEASED.clear()


def _take_released(U: sp.csc_matrix):
    """The released solver whose pattern is ``U``'s, or None; the pool is emptied either way."""
    with _RELEASED_LOCK:
        entry = _RELEASED.pop() if _RELEASED else None
    if entry is None:
        return None
    indptr, indices, solver = entry
    if np.array_equal(indptr, U.indptr) and np.array_equal(indices, U.indices):
        return solver
    return None


class _QdldlSolve:
    """``solve(B)`` with a QDLDL ``LDL^T`` (AMD order, no pivoting) of a positive definite matrix
    (``definite=False``: of a symmetric indefinite one, all of whose pivots are non-zero; its
    ``negative`` pivots count its negative eigenvalues).

    It factorises 2x faster than cholespy's nested-dissection ``LL^T`` at 20k-50k rows. QDLDL
    itself solves one right-hand side at a time; a block of them goes to the OpenCL kernel
    ``kernels/ldl.cl`` (both triangular passes in one launch, 8 columns per double8 row), whose
    columns equal QDLDL's solves of them bit for bit. Without a usable OpenCL device the block is
    solved column by column with QDLDL: the same numbers, slower. A solver of the same pattern
    handed back with :meth:`release` is refactorised in place (its ordering reused).
    """

    def __init__(self, A: sp.csc_matrix, *, definite: bool = True):
        import qdldl

        self.n = A.shape[0]
        self._definite = definite
        U = self._upper(A)
        factor = _take_released(U)
        if factor is None:
            factor = qdldl.Solver(U, upper=True)
        else:
            factor.update(U, upper=True)
        self._pattern = (U.indptr, U.indices)
        self._factor = factor
        self._read_factor()

    @staticmethod
    def _upper(A):
        U = sp.triu(A, format="csc")
        U.sort_indices()
        return U

    def _read_factor(self):
        self._tables = self._factor.factors()  # L, D, P
        L, d = self._tables[0], self._tables[1]
        if not np.all(np.isfinite(d)) or not np.all(d > 0 if self._definite else d != 0):
            raise ValueError("not positive definite (a pivot <= 0)" if self._definite
                             else "a zero or non-finite pivot")
        #: Negative pivots: the eigenvalues of ``A`` below 0 (Sylvester's law of inertia).
        self.negative = int(np.count_nonzero(d < 0))
        #: ``max |L_ij|``: the growth of the factorisation (1-5 for a definite ``A``; an
        #: indefinite ``A`` close to singular gives large multipliers and a less accurate solve).
        self.growth = float(np.abs(L.data).max()) if L.nnz else 0.0
        self._device = None  # device copies of the factor, made at the first block solve
        self._blocks = {}    # right-hand side, work and solution buffers of the last block width

    def refactor(self, A: sp.csc_matrix) -> None:
        """Factorise ``A``, of this solver's pattern, in its place (the ordering reused).

        Raises
        ------
        ValueError
            A pivot that the solver does not accept (see the constructor), or another pattern.
        """
        U = self._upper(A)
        if not (np.array_equal(U.indptr, self._pattern[0])
                and np.array_equal(U.indices, self._pattern[1])):
            raise ValueError("refactor needs the sparsity pattern of the first factorisation")
        self._factor.update(U, upper=True)
        self._read_factor()

    def release(self) -> None:
        """Done with this solver: hand its factorisation to the next QDLDL factorisation of the
        same pattern (which overwrites it). Calling the solver afterwards is an error."""
        factor, self._factor = self._factor, None
        self._device, self._blocks, self._tables = False, {}, None
        if factor is not None:
            with _RELEASED_LOCK:
                _RELEASED[:] = [(self._pattern[0], self._pattern[1], factor)]

    def _device_tables(self):
        """``(context, queue, buffers)`` of the factor on the OpenCL device, made at the first
        call (the host copy of the factor is dropped then), or None without a device."""
        if self._device is None:
            from o3d_schrodinger.discretization import opencl

            if not opencl.available():
                self._device, self._tables = False, None
                return None
            import pyopencl as cl

            ctx, queue = opencl.get_context()
            opencl.get_program("ldl")  # a kernel that fails to build is an error, not a fallback
            L, d, perm = self._tables
            cols = sp.csc_matrix(L)
            cols.sort_indices()
            rows = sp.csr_matrix(cols)
            rows.sort_indices()
            ro = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
            arrays = (rows.indptr, rows.indices, rows.data, cols.indptr, cols.indices, cols.data)
            tables = [cl.Buffer(ctx, ro, hostbuf=np.ascontiguousarray(a, dtype=dt))
                      for a, dt in zip(arrays, (np.int32, np.int32, np.float64) * 2)]
            tables.append(cl.Buffer(ctx, ro, hostbuf=np.ascontiguousarray(1.0 / d)))
            tables.append(cl.Buffer(ctx, ro, hostbuf=np.ascontiguousarray(perm, dtype=np.int32)))
            self._device, self._tables = (ctx, queue, tables), None
        return self._device or None

    def __call__(self, B):
        if self._factor is None:
            raise RuntimeError("this QDLDL solver was released")
        B = np.asarray(B, dtype=np.float64)
        if B.ndim == 1:
            return np.asarray(self._factor.solve(B))
        device = self._device_tables() if B.shape[1] > 1 else None
        if device is None:
            return np.column_stack([self._factor.solve(np.ascontiguousarray(B[:, j]))
                                    for j in range(B.shape[1])])
        import pyopencl as cl

        from o3d_schrodinger.discretization.opencl import launch

        ctx, queue, tables = device
        m = B.shape[1]
        c = -(-m // 8)
        rhs = np.zeros((self.n, 8 * c))
        rhs[:, :m] = B
        if self._blocks.get("chunks") != c:  # device buffers for this block width, kept
            rw = cl.mem_flags.READ_WRITE
            self._blocks = {"chunks": c, "bufs": [cl.Buffer(ctx, rw, size=rhs.nbytes)
                                                  for _ in range(3)]}
        b_buf, work, out = self._blocks["bufs"]
        cl.enqueue_copy(queue, b_buf, rhs)
        launch("ldl", "ldl_solve", queue, (c,), (1,), np.int32(self.n), np.int32(c), *tables,
               b_buf, work, out)
        cl.enqueue_copy(queue, rhs, out)
        return rhs[:, :m]


def _is_positive_definite_hint(A: sp.csc_matrix) -> bool:
    """A cheap necessary condition for positive definiteness: a positive diagonal."""
    return bool(np.all(A.diagonal() > 0))


def shift_invert(A: sp.spmatrix, *, factor: str = "auto"):
    """Factorise the symmetric ``A`` (``S - sigma I``) once; return ``(solve, name)``.

    Parameters
    ----------
    A : (n, n) sparse symmetric matrix
    factor : {"auto", "cholmod", "cholespy", "qdldl", "superlu"}
        ``auto``: see :func:`factor_choice`; a Cholesky (or QDLDL) that finds ``A`` not positive
        definite falls back to SuperLU. ``qdldl`` solves a block of columns on the OpenCL
        device (``kernels/ldl.cl``), else one column at a time.

    Returns
    -------
    solve : callable
        ``solve(B)`` returns ``A^-1 B`` for ``B`` of shape ``(n,)`` or ``(n, m)``.
    name : str
        Which factorisation ran (``cholmod``, ``cholespy``, ``qdldl``, ``superlu-symmetric``
        or ``superlu``).

    Raises
    ------
    RuntimeError
        ``A`` is exactly singular (SuperLU) or CHOLMOD was requested but is missing.
    """
    if factor not in FACTORS:
        raise ValueError(f"factor must be one of {FACTORS}, got {factor!r}")
    A = sp.csc_matrix(A)
    A.sort_indices()
    if factor == "auto":
        factor = factor_choice("auto", A.shape[0])
    if factor in ("cholespy", "qdldl"):  # the pip wheels: LL^T, or LDL^T without pivoting
        available, solver = ((cholespy_available, _CholespySolve) if factor == "cholespy"
                             else (qdldl_available, _QdldlSolve))
        if not available():
            raise RuntimeError(f"factor={factor!r} needs {factor} (pip install {factor})")
        if _is_positive_definite_hint(A):
            try:
                return solver(A), factor
            except (RuntimeError, ValueError) as exc:  # not positive definite (a pivot <= 0)
                log.info("%s failed (%s): SuperLU with pivoting", factor, exc)
    elif factor == "cholmod":
        if cholmod_available():
            from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky

            try:
                F = cholesky(A, mode="simplicial", ordering_method="amd")
                return F, "cholmod"
            except CholmodNotPositiveDefiniteError:
                log.info("shifted operator is not positive definite: SuperLU with pivoting")
        else:
            raise RuntimeError("factor='cholmod' needs scikit-sparse (pip install scikit-sparse) "
                               "built on SuiteSparse (e.g. apt-get install libsuitesparse-dev)")
    try:
        lu = sla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options=dict(SymmetricMode=True))
        if np.all(lu.U.diagonal() > 0):  # a positive definite matrix: the no-pivot LU is stable
            return lu.solve, "superlu-symmetric"
    except RuntimeError:
        pass
    lu = sla.splu(A, permc_spec="MMD_AT_PLUS_A")
    return lu.solve, "superlu"


#: :func:`interior_shift_invert` (``eigenpairs(interior=True)``) shifts into the wanted spectrum,
#: to about this fraction of the ``k`` wanted eigenvalues below the shift. Weyl's law
#: (``N(lambda) ~ area lambda / 4 pi``) places the shift; the inertia of its ``LDL^T`` counts the
#: eigenvalues below it.
#: With the shift below the spectrum the last wanted eigenvalues converge at the rate of their
#: gap relative to ``lambda_k - sigma``; from inside it is relative to about half that. On TOSCA's
#: michael0 (52k vertices, k = 100): 288-296 solves and 1 restart against 376 solves and 2
#: restarts; 304 from the 40th eigenvalue, 312 from the 50th (Weyl's law overestimates TOSCA's by
#: 7-18 %, so that count came out above half and the shift moved down).
INTERIOR_FRACTION = 0.45
#: The counts of eigenvalues below an interior shift that are accepted, as fractions of ``k``:
#: more than half of them and the ``k`` eigenvalues nearest the shift may not be the lowest.
INTERIOR_RANGE = (0.25, 0.5)
#: Largest ``max |L_ij|`` of an interior ``LDL^T`` accepted (1-5 below the spectrum, 40-200 inside
#: it on TOSCA; 1e4 next to an eigenvalue gave eigenvalues to 6e-11 instead of 2e-12).
INTERIOR_GROWTH = 1e3
#: Factorisations tried for an interior shift before the solve shifts below the spectrum.
INTERIOR_TRIES = 3


def interior_shift_invert(S: sp.spmatrix, k: int, lower: float, area: float):
    """A QDLDL ``LDL^T`` of ``S - sigma I`` for a shift ``sigma`` inside the lowest ``k``
    eigenvalues of the symmetric ``S``, or None when none was accepted in ``INTERIOR_TRIES``
    factorisations.

    ``sigma`` starts at Weyl's estimate of the ``INTERIOR_FRACTION k``-th eigenvalue above
    ``lower`` and moves by the count of negative pivots (toward the middle of ``INTERIOR_RANGE``)
    until that count lies in ``INTERIOR_RANGE`` and the factorisation's growth is below
    ``INTERIOR_GROWTH``. The later factorisations reuse the first one's ordering.

    Parameters
    ----------
    S : (n, n) sparse symmetric matrix
        A generalised problem's ``M^-1/2 S M^-1/2``.
    k : int
        The number of lowest eigenvalues wanted.
    lower : float
        A bound below the spectrum.
    area : float
        The sum of the mass (the surface area): Weyl's law ``N(lambda) ~ area lambda / 4 pi``.

    Returns
    -------
    (solve, sigma) or None
        ``solve(B) = (S - sigma I)^-1 B``, with ``solve.negative`` eigenvalues of ``S`` below
        ``sigma``; its owner calls ``solve.release()`` when done.
    """
    if not (np.isfinite(area) and area > 0):
        return None
    n = S.shape[0]
    eye = sp.eye(n, format="csc")
    low, high = (f * k for f in INTERIOR_RANGE)
    aim = 0.5 * (low + high)
    sigma = lower + 4.0 * np.pi * INTERIOR_FRACTION * k / area
    solver = None
    for _ in range(INTERIOR_TRIES):
        A = (S - sigma * eye).tocsc()
        count = None
        try:
            if solver is None:
                solver = _QdldlSolve(A, definite=False)
            else:
                solver.refactor(A)
        except (ValueError, RuntimeError) as exc:  # a zero pivot
            log.debug("interior shift %.6g: %s", sigma, exc)
        else:
            count = solver.negative
            if low <= count <= high and solver.growth <= INTERIOR_GROWTH:
                return solver, sigma
        log.debug("interior shift %.6g: %s eigenvalues below, growth %s", sigma, count,
                  None if solver is None else f"{solver.growth:.3g}")
        if count is None or low <= count <= high:  # off an eigenvalue it sits next to
            sigma = lower + 0.97 * (sigma - lower)
        else:  # the count grows about linearly with sigma (Weyl)
            sigma = lower + (sigma - lower) * min(aim / max(count, 1), 2.0)
    if solver is not None:
        solver.release()
    return None


def qdldl_available() -> bool:
    """True when ``qdldl`` (a sparse ``LDL^T`` without pivoting, pip wheels) imports."""
    try:
        import qdldl  # noqa: F401
    except ImportError:
        return False
    return True


def count_below(S: sp.spmatrix, x: float, *, factor: str = "auto") -> int | None:
    """Number of eigenvalues of the symmetric ``S`` below ``x`` (Sylvester's law of inertia).

    The negative pivots of an ``LDL^T`` factorisation of ``S - x I`` without pivoting, from the
    first that is installed of CHOLMOD's simplicial ``LDL^T`` (scikit-sparse), QDLDL (``qdldl``)
    and SuperLU in symmetric mode (whose ``U`` diagonal is ``D``). ``factor="superlu"`` uses
    SuperLU only.

    Parameters
    ----------
    S : (n, n) sparse symmetric matrix
    x : float
    factor : {"auto", "cholmod", "cholespy", "qdldl", "superlu"}

    Returns
    -------
    int or None
        The count, or None when no symmetric factorisation could be made (e.g. ``x`` is an
        eigenvalue, or a zero pivot without pivoting).
    """
    A = sp.csc_matrix(S - x * sp.eye(S.shape[0], format="csc"))
    A.sort_indices()
    if factor in ("auto", "cholmod") and cholmod_available():
        from sksparse.cholmod import CholmodError, cholesky

        try:
            d = cholesky(A, mode="simplicial", ordering_method="amd").D()
            if np.all(np.isfinite(d)) and np.all(d != 0):
                return int(np.count_nonzero(d < 0))
        except CholmodError:
            pass
    if factor != "superlu" and qdldl_available():
        import qdldl

        try:
            d = qdldl.Solver(sp.triu(A, format="csc"), upper=True).factors()[1]
            if np.all(np.isfinite(d)) and np.all(d != 0):
                return int(np.count_nonzero(d < 0))
        except (ValueError, RuntimeError):  # a zero pivot
            pass
    try:
        lu = sla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options=dict(SymmetricMode=True))
    except RuntimeError:
        return None
    if not np.array_equal(lu.perm_r, lu.perm_c):  # a row exchange: U's diagonal is not D
        return None
    d = lu.U.diagonal()
    return int(np.count_nonzero(d < 0)) if np.all(np.isfinite(d)) else None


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


def block_krylov_schur(solve, n: int, k: int, *, block: int = 8, basis: int | None = None,
                       tol: float = 1e-10, seed: int = 0, rng=None, maxrestart: int = 60,
                       reorth: float = REORTH, threads: int = 1):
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
        return _krylov_schur(solve, n, k, block, basis, tol, seed, rng, maxrestart, reorth, rows)
    finally:
        rows.close()


def _krylov_schur(solve, n, k, block, basis, tol, seed, rng, maxrestart, reorth, rows):
    b = int(block)
    m_max = int(basis) if basis is not None else max(int(np.ceil(2.4 * k)), k + 8 * b)
    m_max = -(-m_max // b) * b
    M = m_max + b
    if M > n:
        raise RuntimeError(f"Krylov basis of {M} columns does not fit n = {n}")
    rng = np.random.default_rng(seed if rng is None else rng)
    Q = np.zeros((n, M), order="F")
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
            X = np.empty((n, k), order="F")
            is_locked = order < locked
            for j in np.flatnonzero(is_locked):  # column slices: contiguous copies
                X[:, j] = Q[:, order[j]]
            cols, Ys = np.flatnonzero(~is_locked), Y[:, order[~is_locked] - locked]

            def ritz_vectors(r):
                X[r, cols] = Q[r, locked:m] @ Ys
            rows.map(ritz_vectors)
            return thetas[order], X, info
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
