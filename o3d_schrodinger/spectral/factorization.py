"""The sparse factorisations behind the shift-invert eigen-solve and the smoothing step.

The factorisation (``factor=``, :func:`factor_choice`) is a sparse Cholesky where one is
installed: CHOLMOD through scikit-sparse (``cholmod``; needs SuiteSparse from the system);
without it, with an OpenCL device, QDLDL's ``LDL^T`` (``qdldl``, pip wheels) up to
``QDLDL_MAX`` rows and above it CHOLMOD's supernodal ``LL^T`` from cvxopt's self-contained wheels
(``cvxopt``: OpenBLAS inside, METIS order through pymetis from ``ND_MIN`` rows), both with their
block solves in ``kernels/ldl.cl``; else CHOLMOD inside cholespy's wheels (``cholespy``); else
SuperLU (scipy, symmetric mode, minimum degree on ``A + A^T``). An indefinite shifted matrix
falls back to SuperLU with partial pivoting (``definite=True``: an error instead). All give the
same eigenpairs to round-off (``tests/test_fast_eigen.py``). Orderings are shared between the
factorisations of one ``describe`` through a
:class:`~o3d_schrodinger.spectral.factor_cache.FactorCache` it owns; this module keeps no factor
of its own.

:func:`shift_invert` turns a factorisation into the operator ``(S - sigma I)^-1`` the Krylov
solver (:mod:`~o3d_schrodinger.spectral.krylov`) iterates; :func:`interior_shift_invert` puts
the shift inside the wanted eigenvalues (QDLDL's ``LDL^T`` of an indefinite matrix, whose
inertia counts the eigenvalues below it).

Sylvester counts (:func:`count_below`) need an ``LDL^T`` of an indefinite matrix: scikit-sparse's
simplicial CHOLMOD gives one; cholespy gives only ``LL^T``, so without scikit-sparse the count
is QDLDL's (``qdldl``, pip wheels), else SuperLU's.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from o3d_schrodinger import memory
from o3d_schrodinger.spectral.factor_cache import FactorCache
from o3d_schrodinger.types import SparseMatrix

__all__ = ["FACTORS", "shift_invert", "count_below", "cholmod_available", "cholespy_available",
           "qdldl_available", "cvxopt_available", "factor_choice", "interior_shift_invert",
           "NotDefiniteError", "QDLDL_MAX", "CHOLESPY_MIN", "CVXOPT_MIN", "ND_MIN"]

log = logging.getLogger(__name__)
FACTORS = ("auto", "cholmod", "cholespy", "qdldl", "cvxopt", "superlu")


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


def cvxopt_available() -> bool:
    """Whether cvxopt's CHOLMOD can be used.

    Returns
    -------
    bool
        True when ``cvxopt.cholmod`` (CHOLMOD's supernodal ``LL^T`` on OpenBLAS, in cvxopt's
        self-contained wheels) imports.
    """
    try:
        import cvxopt.cholmod  # noqa: F401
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
#: The smoothing step (one solve) is factorised by CHOLMOD's supernodal ``LL^T`` (cvxopt, on
#: OpenBLAS) from this many rows. cholespy's CHOLMOD is supernodal on a reference BLAS and QDLDL
#: is simplicial: at 131k rows cvxopt's factorisation took 0.6 s, cholespy's 1.7 s and QDLDL's
#: 2.7 s; at 524k cholespy's took 16 s. The eigen-solve keeps QDLDL up to ``QDLDL_MAX`` rows
#: (its shift inside the spectrum, :func:`interior_shift_invert`, needs 296 block-column solves
#: at 131k against 368 from below, which outweighs the faster factorisation) and takes cvxopt
#: above (``factor_choice``).
CVXOPT_MIN = 100_000


def _opencl_available() -> bool:
    from o3d_schrodinger.discretization import opencl

    return opencl.available()


def factor_choice(factor: str = "auto", n: int = 0) -> str:
    """The factorisation ``factor`` resolves to here: ``cholmod``, ``cholespy``, ``qdldl`` or
    ``superlu``.

    Parameters
    ----------
    factor : {"auto", "cholmod", "cholespy", "qdldl", "cvxopt", "superlu"}
    n : int
        Rows of the matrix. ``auto``: with scikit-sparse installed, its CHOLMOD below
        ``CHOLESPY_MIN`` rows and cholespy from there (when installed); without it, when an
        OpenCL device solves the blocks, QDLDL up to ``QDLDL_MAX`` rows and cvxopt's
        supernodal CHOLMOD above (cholespy without cvxopt); without a device, cholespy (it factorises 2x faster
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
    if n > QDLDL_MAX and cvxopt_available() and _opencl_available():
        return "cvxopt"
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


#: From this many rows the block solve keeps the factor on the device by columns only
#: (``ldl_solve_cols``: its forward pass scatters), not by rows and by columns (``ldl_solve``,
#: both passes gather): half the factor's memory.
ONE_COPY_MIN = 1_000_000


def _aligned_zeros(shape, align: int = 4096):
    """A C-ordered float64 array of zeros whose data start on an ``align``-byte boundary (a
    ``USE_HOST_PTR`` buffer the kernels read as ``double8``)."""
    count = int(np.prod(shape))
    raw = np.zeros(count + align // 8, dtype=np.float64)
    skip = (-raw.ctypes.data % align) // 8
    return raw[skip:skip + count].reshape(shape)


class _LdlTables:
    """The block solve shared by the ``LDL^T`` factors of :class:`_QdldlSolve` and
    :class:`_CvxoptSolve`: ``self._tables = (L, d, perm)`` with ``P A P^T = L D L^T`` (``L``
    strictly lower, CSC; row ``i`` of ``P A P^T`` is row ``perm[i]`` of ``A``). A block of
    right-hand sides goes to the OpenCL kernel ``kernels/ldl.cl`` (both triangular passes in one
    launch, 8 columns per double8 row; splitting a block of 8 into two work-items of 4 columns
    was slower: the passes are bound by the factor's memory traffic, which each work-item reads
    whole); without a device, ``_solve_columns`` solves it.

    ``one_copy``: keep the factor by columns only at any size (set by the eigenvalues-only
    solve with a window, the memory-saving configuration), as from ``ONE_COPY_MIN`` rows."""

    one_copy = False

    def _device_tables(self):
        """``(context, queue, buffers)`` of the factor on the OpenCL device, made at the first
        call (the host copy of the factor is dropped then), or None without a device."""
        if self._device is None:
            from o3d_schrodinger.discretization import opencl

            if not opencl.available():
                self._device = False
                return None
            import pyopencl as cl

            ctx, queue = opencl.get_context()
            opencl.get_program("ldl")  # a kernel that fails to build is an error, not a fallback
            L, d, perm = self._tables
            self._tables = None
            log.debug("block solve: factor of %d rows with %d entries read back", self.n, L.nnz)
            # the device reads the host's arrays in place (USE_HOST_PTR: PoCL's CPU device
            # makes no copy of its own); they live as long as the buffers
            ro = cl.mem_flags.READ_ONLY | cl.mem_flags.USE_HOST_PTR
            self._host = []

            def upload(m):
                arrays = [np.ascontiguousarray(a, dtype=dt)
                          for a, dt in zip((m.indptr, m.indices, m.data),
                                           (np.int32, np.int32, np.float64))]
                self._host += arrays
                return [cl.Buffer(ctx, ro, hostbuf=a) for a in arrays]
            cols = sp.csc_matrix(L)
            del L
            cols.sort_indices()
            tables = []
            if self.n < ONE_COPY_MIN and not self.one_copy:
                rows = sp.csr_matrix(cols)
                rows.sort_indices()
                tables = upload(rows)
                del rows
            tables += upload(cols)
            del cols
            self._host += [np.ascontiguousarray(1.0 / d), np.ascontiguousarray(perm, dtype=np.int32)]
            tables += [cl.Buffer(ctx, ro, hostbuf=a) for a in self._host[-2:]]
            self._device = (ctx, queue, tables)
            memory.release_freed()  # the read-back's temporaries, before the Krylov space
            log.debug("block solve: factor on the device")
        return self._device or None

    def _block_solve(self, B):
        """``A^-1 B``, a new F-ordered array (the Krylov block's layout). The right-hand sides
        go through one host array per block width, which the device reads and overwrites in
        place (``USE_HOST_PTR``: no device copy of the block, one ``(n, 8)`` array less at the
        solve's peak, 134 MB at 2.1M rows)."""
        device = self._device_tables() if B.shape[1] > 1 else None
        if device is None:
            return self._solve_columns(B)
        import pyopencl as cl

        from o3d_schrodinger.discretization.opencl import launch

        ctx, queue, tables = device
        m = B.shape[1]
        c = -(-m // 8)
        if self._blocks.get("chunks") != c:  # the block's host array and buffers, kept
            self._blocks = {}  # (the previous width's freed first)
            rhs = _aligned_zeros((self.n, 8 * c))  # (the kernel reads double8 rows)
            rw = cl.mem_flags.READ_WRITE
            b_buf = cl.Buffer(ctx, rw | cl.mem_flags.USE_HOST_PTR, hostbuf=rhs)
            more = [cl.Buffer(ctx, rw, size=rhs.nbytes)
                    for _ in range(2 if len(tables) > 5 else 1)]
            self._blocks = {"chunks": c, "rhs": rhs,
                            "bufs": [b_buf] + more + [None] * (2 - len(more))}
        rhs = self._blocks["rhs"]
        b_buf, work, out = self._blocks["bufs"]
        rhs[:, :m] = B
        rhs[:, m:] = 0.0
        if len(tables) == 5:  # L by columns only: the solution overwrites the right-hand sides
            launch("ldl", "ldl_solve_cols", queue, (c,), (1,), np.int32(self.n), np.int32(c),
                   *tables, b_buf, work, b_buf)
            out = b_buf
        else:
            launch("ldl", "ldl_solve", queue, (c,), (1,), np.int32(self.n), np.int32(c),
                   *tables, b_buf, work, out)
        if out is b_buf:
            cl.enqueue_copy(queue, rhs, b_buf)  # synchronises the host array with the device
            return np.asfortranarray(rhs[:, :m])
        X = np.empty((self.n, 8 * c))
        cl.enqueue_copy(queue, X, out)
        return np.asfortranarray(X[:, :m]) if m < 8 * c else np.asfortranarray(X)


class _QdldlSolve(_LdlTables):
    """``solve(B)`` with a QDLDL ``LDL^T`` (AMD order, no pivoting) of a positive definite matrix
    (``definite=False``: of a symmetric indefinite one, all of whose pivots are non-zero; its
    ``negative`` pivots count its negative eigenvalues).

    It factorises 2x faster than cholespy's nested-dissection ``LL^T`` at 20k-50k rows. QDLDL
    itself solves one right-hand side at a time; a block of them goes to the OpenCL kernel
    ``kernels/ldl.cl`` (both triangular passes in one launch, 8 columns per double8 row), whose
    columns equal QDLDL's solves of them bit for bit. Without a usable OpenCL device the block is
    solved column by column with QDLDL: the same numbers, slower. With a ``cache``
    (:class:`FactorCache`) holding a solver of the same pattern, that one is refactorised in
    place (its ordering reused); :meth:`release` hands this one to the cache.
    """

    def __init__(self, A: sp.csc_matrix, *, definite: bool = True, cache: FactorCache | None = None):
        import qdldl

        self.n = A.shape[0]
        self._definite = definite
        self._cache = cache
        U = self._upper(A)
        self._pattern = (U.indptr, U.indices)
        factor = cache.take("qdldl", self._pattern) if cache is not None else None
        if factor is None:
            factor = qdldl.Solver(U, upper=True)
        else:
            factor.update(U, upper=True)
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
        """Done with this solver: hand its factorisation to the cache it was made with (the next
        QDLDL factorisation of the same pattern overwrites it), or drop it. Calling the solver
        afterwards is an error."""
        factor, self._factor = self._factor, None
        self._device, self._blocks, self._tables, self._host = False, {}, None, []
        if factor is not None and self._cache is not None:
            self._cache.put("qdldl", self._pattern, factor)

    def _solve_columns(self, B):
        return np.column_stack([self._factor.solve(np.ascontiguousarray(B[:, j]))
                                for j in range(B.shape[1])])

    def __call__(self, B):
        if self._factor is None:
            raise RuntimeError("this QDLDL solver was released")
        B = np.asarray(B, dtype=np.float64)
        if B.ndim == 1:
            return np.asarray(self._factor.solve(B))
        return self._block_solve(B)


#: :class:`_CvxoptSolve` orders matrices of this many rows or more by METIS's nested dissection
#: (pymetis), smaller ones by AMD: at 131k rows METIS took 1.1 s against 0.24 s for AMD, which
#: the solves did not win back; at 524k its factor had 23M entries against 38M.
ND_MIN = 250_000


def _pymetis_available() -> bool:
    try:
        import pymetis  # noqa: F401
    except ImportError:
        return False
    return True


def _fill_reducing_order(low: sp.csc_matrix, Ac, ordering: str):
    """A fill-reducing permutation (a cvxopt integer matrix) of the symmetric matrix whose lower
    triangle is ``low`` (``Ac``: the same in cvxopt)."""
    import cvxopt
    import cvxopt.amd

    if ordering == "amd":
        return cvxopt.amd.order(Ac, uplo="L")
    import pymetis

    n = low.shape[0]
    G = sp.csr_matrix((np.ones(low.nnz, dtype=np.int8), low.indices, low.indptr), shape=(n, n))
    G = (G + G.T).tocsr()
    G.setdiag(0)
    G.eliminate_zeros()
    G.sort_indices()
    perm, _ = pymetis.nested_dissection(pymetis.CSRAdjacency(G.indptr, G.indices))
    return cvxopt.matrix(np.asarray(perm, dtype=np.int64).tolist(), tc="i")


#: Factor entries per chunk when :class:`_CvxoptSolve` reads its factor back.
LDL_CHUNK = 1 << 22


class _CvxoptSolve(_LdlTables):
    """``solve(B)`` with CHOLMOD's supernodal ``LL^T`` of a positive definite matrix, from
    cvxopt's self-contained wheels (CHOLMOD on OpenBLAS: BLAS-3 on the supernodes).

    The fill-reducing ordering is METIS's nested dissection (pymetis) from ``ND_MIN`` rows when
    pymetis is installed (at 524k rows 23M factor entries against AMD's 38M), else AMD
    (``cvxopt.amd``); CHOLMOD postorders it, and the factor's permutation is read back
    (``cholmod.solve(sys=7)`` of ``0..n-1``), so the factor is ``L L^T`` of ``A[p][:, p]`` for a
    ``p`` known here: a block of right-hand sides goes to the OpenCL kernel
    ``kernels/ldl.cl`` with ``L`` written as ``L_u D L_u^T`` (``L_u = L diag(L)^-1``,
    ``D = diag(L)^2``). Without a device, CHOLMOD solves it (one column at a time in cvxopt).
    With a ``cache`` holding the symbolic factorisation of this pattern it is reused (only the
    numeric factorisation runs); :meth:`release` hands it to the cache.

    Raises
    ------
    ValueError
        ``A`` is not positive definite (CHOLMOD meets a pivot <= 0).
    """

    def __init__(self, A: sp.csc_matrix, *, cache: FactorCache | None = None):
        import cvxopt
        import cvxopt.cholmod as cholmod

        self.n = A.shape[0]
        self.negative = 0
        self._cache = cache
        low = sp.tril(A, format="csc")
        low.sort_indices()
        self._pattern = (low.indptr, low.indices)
        cols = np.repeat(np.arange(self.n, dtype=np.int64), np.diff(low.indptr))
        Ac = cvxopt.spmatrix(low.data, low.indices.astype(np.int64), cols, (self.n, self.n))
        del cols
        F = cache.take("cvxopt", self._pattern) if cache is not None else None
        options = dict(cholmod.options)
        cholmod.options["supernodal"] = 2  # supernodal LL^T (postordered)
        try:
            if F is None:
                #: the ordering: METIS nested dissection where pymetis is installed and the
                #: matrix is large, else AMD
                self.ordering = "metis" if self.n >= ND_MIN and _pymetis_available() else "amd"
                F = cholmod.symbolic(Ac, p=_fill_reducing_order(low, Ac, self.ordering),
                                     uplo="L")
            try:
                cholmod.numeric(Ac, F)
            except ArithmeticError as exc:
                if cache is not None:
                    cache.put("cvxopt", self._pattern, F)
                raise ValueError(f"not positive definite (CHOLMOD: a pivot <= 0 at column "
                                 f"{exc})") from None
        finally:
            cholmod.options.clear()
            cholmod.options.update(options)
        del Ac
        # the factor's permutation (CHOLMOD postorders the given one): x = P b of b = 0..n-1
        b = cvxopt.matrix(np.arange(self.n, dtype=np.float64))
        cholmod.solve(F, b, sys=7)
        self._perm = np.array(b, dtype=np.float64).ravel().astype(np.int32)
        self._F = F
        self._device, self._blocks, self._tables = None, {}, None
        self._cvxopt = (cvxopt, cholmod)

    def _device_tables(self):
        if self._device is None and self._tables is None:
            from o3d_schrodinger.discretization import opencl

            if not opencl.available():  # the host keeps solving with F (still numeric)
                self._device = False
                return None
            # reading the factor back leaves F symbolic: only when the device takes the tables
            self._tables = self._ldl_tables()
        return super()._device_tables()

    def _ldl_tables(self):
        """``(L_u strictly lower, d, perm)`` of the factor, from ``cholmod.getfactor``: the
        supernodes' explicit zeros (about a sixth of the entries) are dropped.

        cvxopt's ``CCS`` of the whole factor is a second copy of it (16 bytes an entry, 1.6 GiB
        at 2.1M rows); the factor is read a slice of about ``LDL_CHUNK`` entries' columns at a
        time instead, into tables sized for every entry and cut to the kept ones at the end (in
        place: ``realloc`` of a mapped block moves no data), so that beside cvxopt's factor only
        the tables and one slice are alive."""
        _, cholmod = self._cvxopt
        # a simplicial copy of the supernodal factor (F keeps only its symbolic part after it:
        # the block solves are the device's from here on)
        L = cholmod.getfactor(self._F)
        n, total = self.n, len(L)
        width = max(1, int(LDL_CHUNK * n / max(total, 1)))  # columns a slice
        ptr = np.zeros(n + 1, dtype=np.int64)
        rows = np.empty(max(total - n, 0), dtype=np.int32)
        scaled = np.empty(max(total - n, 0))
        diag = np.empty(n)
        at = 0
        for a in range(0, n, width):
            b = min(a + width, n)
            indptr, indices, values = (np.asarray(x).ravel() for x in L[:, a:b].CCS)
            first = indptr[:-1]  # each column's diagonal comes first (sorted rows)
            diag[a:b] = values[first]
            keep = values != 0.0
            keep[first] = False
            counts = np.add.reduceat(keep, first) if keep.size else np.zeros(b - a, np.int64)
            counts[np.diff(indptr) == 0] = 0  # (reduceat of an empty column: one entry)
            np.cumsum(counts, out=ptr[a + 1:b + 1])
            ptr[a + 1:b + 1] += at
            m = int(ptr[b] - at)
            cols = np.repeat(np.arange(b - a), np.diff(indptr))[keep]
            rows[at:at + m] = indices[keep]
            scaled[at:at + m] = values[keep] / diag[a:b][cols]
            at += m
            del indptr, indices, values, keep, cols
        del L
        rows.resize(at, refcheck=False)  # the explicit zeros' room handed back
        scaled.resize(at, refcheck=False)
        strict = sp.csc_matrix((scaled, rows, ptr.astype(np.int32)), shape=(n, n))
        strict.has_sorted_indices = True
        return strict, diag * diag, self._perm

    def _solve_columns(self, B):
        cvxopt, cholmod = self._cvxopt
        X = cvxopt.matrix(np.asfortranarray(B, dtype=np.float64))
        cholmod.solve(self._F, X)
        return np.array(X).reshape(B.shape)

    def release(self) -> None:
        """Done with this solver: hand its symbolic factorisation to the cache it was made with
        (or drop it). Calling the solver afterwards is an error."""
        F, self._F = self._F, None
        self._device, self._blocks, self._tables, self._host = False, {}, None, []
        if F is not None and self._cache is not None:
            self._cache.put("cvxopt", self._pattern, F)

    def __call__(self, B):
        if self._F is None:
            raise RuntimeError("this CHOLMOD solver was released")
        B = np.asarray(B, dtype=np.float64)
        if B.ndim == 1:
            return self._solve_columns(B[:, None]).reshape(-1)
        return self._block_solve(B)


class NotDefiniteError(ValueError):
    """:func:`shift_invert` with ``definite=True`` found ``A`` not positive definite."""


def _is_positive_definite_hint(A: sp.csc_matrix) -> bool:
    """A cheap necessary condition for positive definiteness: a positive diagonal."""
    return bool(np.all(A.diagonal() > 0))


def shift_invert(A: SparseMatrix, *, factor: str = "auto", cache: FactorCache | None = None,
                 definite: bool = False):
    """Factorise the symmetric ``A`` (``S - sigma I``) once; return ``(solve, name)``.

    Parameters
    ----------
    A : (n, n) sparse symmetric matrix
    factor : {"auto", "cholmod", "cholespy", "qdldl", "cvxopt", "superlu"}
        ``auto``: see :func:`factor_choice`; a Cholesky (or QDLDL) that finds ``A`` not positive
        definite falls back to SuperLU. ``qdldl`` and ``cvxopt`` solve a block of columns on
        the OpenCL device (``kernels/ldl.cl``), else one column at a time.
    cache : FactorCache, optional
        ``qdldl`` and ``cvxopt``: reuse the ordering of an earlier factorisation of this
        pattern held there; the caller hands the solver back with ``solve.release()``.
    definite : bool
        ``A`` must be positive definite: a factorisation that finds it is not raises
        :class:`NotDefiniteError` instead of falling back to SuperLU with pivoting.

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
    NotDefiniteError
        ``definite=True`` and ``A`` is not positive definite.
    """
    if factor not in FACTORS:
        raise ValueError(f"factor must be one of {FACTORS}, got {factor!r}")
    A = sp.csc_matrix(A)
    A.sort_indices()
    if factor == "auto":
        factor = factor_choice("auto", A.shape[0])
    if factor in ("cholespy", "qdldl", "cvxopt"):  # pip wheels: LL^T, or LDL^T without pivoting
        available, solver = {"cholespy": (cholespy_available, _CholespySolve),
                             "qdldl": (qdldl_available, _QdldlSolve),
                             "cvxopt": (cvxopt_available, _CvxoptSolve)}[factor]
        if not available():
            raise RuntimeError(f"factor={factor!r} needs {factor} (pip install {factor})")
        if _is_positive_definite_hint(A):
            try:
                return (solver(A) if factor == "cholespy" else solver(A, cache=cache)), factor
            except (RuntimeError, ValueError) as exc:  # not positive definite (a pivot <= 0)
                if definite:
                    raise NotDefiniteError(f"{factor}: {exc}") from None
                log.info("%s failed (%s): SuperLU with pivoting", factor, exc)
        elif definite:
            raise NotDefiniteError("a diagonal entry <= 0")
    elif factor == "cholmod":
        if cholmod_available():
            from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky

            try:
                F = cholesky(A, mode="simplicial", ordering_method="amd")
                return F, "cholmod"
            except CholmodNotPositiveDefiniteError:
                if definite:
                    raise NotDefiniteError("cholmod: not positive definite") from None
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
    if definite:
        raise NotDefiniteError("superlu: a pivot <= 0 without pivoting")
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


def interior_shift_invert(S: SparseMatrix, k: int, lower: float, area: float, *,
                          cache: FactorCache | None = None):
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
    cache : FactorCache, optional
        Where an earlier QDLDL factorisation of this pattern may be held (its ordering reused).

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
                solver = _QdldlSolve(A, definite=False, cache=cache)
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


def count_below(S: SparseMatrix, x: float, *, factor: str = "auto") -> int | None:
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
