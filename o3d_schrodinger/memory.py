"""How much memory a describe will need, estimated before the heavy stages, and the refusal.

:func:`estimate` adds up the large arrays of the stages after the operator, from ``n``
(vertices), ``k`` (eigenpairs), whether the eigenvectors are wanted, and the solver's sizes:

* with the eigenvectors (``keep_eigenvectors``, or a signature that reads them), the block
  Krylov basis (``n (basis + block)`` doubles) and, at the end, the eigenvectors and their
  products (``ENDGAME_COPIES n k`` doubles; for ``parts`` the eigenvectors beside a second
  factorisation, its texture resolvents);
* the eigenvalues only (the default ``spectrum`` signature without ``keep_eigenvectors``, the
  CLI's ``describe``) from ``VALUES_MIN`` rows (below it the full solve runs and its vectors
  are dropped): the solver's float64 window (``WINDOW_LARGE + block`` columns) and the
  locked vectors in float32 (``4 k`` bytes a row);
* the sparse factorisation (``nnz(L)``, estimated for a fill-reducing order of a surface mesh as
  ``FILL_PER_LOG2 n log2 n``, with its index; the block solve keeps it by rows and by columns
  below ``factorization.ONE_COPY_MIN`` rows, by columns only from there), and its read-back
  from CHOLMOD (``READBACK_ENTRY_BYTES`` an entry), whichever is larger with the basis;
* the mesh, operators and per-vertex fields (``PER_VERTEX`` bytes a vertex).

:func:`check` compares the estimate with the memory the machine has available (``MemAvailable``
of ``/proc/meminfo``, psutil where that is missing, or the ``O3DS_MEMORY`` environment variable
in GiB). Where the default configuration does not fit and only the eigenvalues are wanted,
:func:`plan` picks the largest of ``WINDOWS`` that fits: the eigenvalues-only solve in that
window, with one copy of the factor, the same eigenvalues for more block solves (the memory
and the time of each window: ``docs/benchmarks.md``). Where nothing fits it raises
:class:`~o3d_schrodinger.errors.InsufficientMemoryError` with the figures of the least
configuration and a hint, instead of letting the machine swap.

The constants were measured on subdivided scans and TOSCA meshes (``benchmarks/bench_scaling.py``
prints the estimate beside the measured peak; ``docs/benchmarks.md``, "Large scans").
"""

from __future__ import annotations

import math
import os

from o3d_schrodinger.errors import InsufficientMemoryError

__all__ = ["estimate", "plan", "available", "check", "largest_fitting", "release_freed",
           "MEMORY_ENV", "HEADROOM", "WINDOWS"]

#: Environment variable: the memory (GiB) describe may use, instead of what the machine has.
MEMORY_ENV = "O3DS_MEMORY"
#: Refuse when the estimate exceeds this fraction of the available memory.
HEADROOM = 0.9
#: ``nnz(L) ~ FILL_PER_LOG2 n log2(n)`` (AMD on surface meshes: 6.6-8.1M at 131k rows).
FILL_PER_LOG2 = 3.6
#: The same for METIS's nested dissection, the order from ``factorization.ND_MIN`` rows (a
#: subdivided scan: 22.9M entries at 524k rows, 108.9M at 2.1M, 2.3 and 2.5 n log2 n).
FILL_PER_LOG2_ND = 2.6
#: Bytes a factor entry costs at the solve: value and index, in the block solve's row- and
#: column-ordered copies.
FACTOR_ENTRY_BYTES = 24
#: The same up to ``factorization.QDLDL_MAX`` rows, where QDLDL keeps its own factor and the
#: copy it hands out beside the solve's two, and the interior shift's refactorisations (131k
#: vertices: 1.23-1.31 GiB peak measured).
FACTOR_ENTRY_BYTES_QDLDL = 56
#: The same from ``factorization.ONE_COPY_MIN`` rows, where the block solve keeps one copy.
FACTOR_ENTRY_BYTES_ONE = 12
#: Bytes a factor entry costs while it is read back from CHOLMOD: ``cholmod.getfactor`` turns
#: the supernodal factor (its explicit zeros included) into a simplicial copy and cvxopt copies
#: that (16 bytes an entry each), then the solve's tables (12) are filled from cvxopt's copy a
#: column slice at a time. Measured: 5.38 GiB peak at 2.1M vertices (108.9M entries), where the
#: Krylov iteration after it peaked at 4.8 GiB.
READBACK_ENTRY_BYTES = 38
#: The block solve's right-hand sides, work and solution, and the new block (bytes a row).
SOLVE_BUFFERS = 256
#: Copies of the ``(n, k)`` eigenvectors alive at once at the end of the solve (the Ritz
#: vectors, their row-ordered copy, ``S X`` and the residual of the checks).
ENDGAME_COPIES = 4
#: Mesh, operators, intensity, gradient and the other per-vertex arrays (bytes a vertex) beside
#: the eigen-solve, with the topology dropped and the freed heap handed back
#: (:func:`release_freed`): 0.2 GiB at 524k vertices (1.35 kB a vertex before).
PER_VERTEX = 600
#: The interpreter, its libraries and the OpenCL runtime (bytes; 0.25 GiB measured with the
#: OpenCL context and programs, 0.33 GiB at the peak of a 19k-vertex describe).
BASE = 400 * 2 ** 20
# The solver's sizes this model follows (this module sits below the stages and imports none of
# them; tests/test_large_inputs.py checks that these equal spectral's):
#: ``spectrum.VALUES_MIN``: from here the eigenvalues-only solver runs without eigenvectors.
VALUES_MIN = 1_000_000
#: ``krylov.WINDOW_LARGE``: its float64 window there (columns).
WINDOW_LARGE = 64
#: Windows (columns) the eigenvalues-only solve is given, largest first, where its default
#: configuration (below ``VALUES_MIN`` the full solve, from there ``WINDOW_LARGE``) does not fit
#: the available memory; with a window the factor is kept once at any size. Each step down
#: costs block-column solves (TOSCA's michael0: 352, 488 and 776 for 96, 64 and 48 columns).
WINDOWS = (96, 64, 48, 32)
#: ``factorization.ONE_COPY_MIN``: from here the block solve keeps one copy of the factor.
ONE_COPY_MIN = 1_000_000
#: ``factorization.QDLDL_MAX`` and ``factorization.ND_MIN``: up to here QDLDL with AMD, from
#: here CHOLMOD with METIS.
QDLDL_MAX = ND_MIN = 250_000


_LIBC: list = []  # the C library, loaded once (ctypes)


def release_freed() -> bool:
    """Hand the memory freed inside the C heap back to the system (glibc's ``malloc_trim``).

    glibc serves allocations below its mmap threshold (which grows to 32 MiB as large blocks
    are freed) from its heap, and keeps what they free: at 524k vertices the mesh's topology,
    the smoothing step's temporaries and the factor's read-back left 0.3-0.5 GiB resident that
    no later array reused (the Krylov window and the factor are allocated afresh). The stages
    call this where such a set of arrays was dropped; it takes a few milliseconds.

    Returns
    -------
    bool
        False where the C library has no ``malloc_trim`` (not glibc).
    """
    if not _LIBC:
        try:
            import ctypes

            trim = ctypes.CDLL(None).malloc_trim
            trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
        except (OSError, AttributeError):
            trim = None
        _LIBC.append(trim)
    if _LIBC[0] is None:
        return False
    _LIBC[0](0)
    return True


def _basis_columns(k: int, block: int = 8) -> int:
    m = max(int(math.ceil(2.4 * k)), k + 8 * block)
    return -(-m // block) * block + block


def estimate(n: int, k: int, *, block: int = 8, vectors: bool = True,
             signature: str | None = None, window: int | None = None) -> dict:
    """Bytes a describe of ``n`` vertices with ``k`` eigenpairs needs at its peak, by part.

    Parameters
    ----------
    n, k : int
    block : int
        The Krylov block.
    vectors : bool
        The eigenvectors are computed (False: the eigenvalues only).
    signature : str, optional
        The signature kind; ``"parts"`` adds its texture resolvents (a factorisation beside the
        eigenvectors).
    window : int, optional
        With ``vectors=False``: the eigenvalues-only solve with this float64 window at any size
        (one copy of the factor); None: the default configuration.

    Returns
    -------
    dict
        ``basis``, ``factor``, ``readback``, ``eigenvectors``, ``mesh`` and ``total`` (bytes);
        ``total`` is
        the base, the mesh and the largest of the solve (basis and factor), the factor's
        read-back and the end (eigenvectors); ``vectors`` and ``window`` as given (None for the
        default configuration).

    Examples
    --------
    >>> e = estimate(2_000_000, 100)
    >>> round(e["basis"] / 2**30, 1), e["total"] > e["basis"]
    (3.7, True)
    """
    n, k = int(n), int(k)
    window = None if vectors or window is None else int(window)
    full = window is None and (vectors or n < VALUES_MIN)  # (the full solve, vectors or not)
    if full:
        basis = 8 * n * _basis_columns(k, block)
    else:
        w = WINDOW_LARGE if window is None else window
        basis = n * (8 * (-(-w // block) * block + block) + 4 * k)
    fill = FILL_PER_LOG2_ND if n >= ND_MIN else FILL_PER_LOG2
    nnz = fill * n * math.log2(max(n, 2))
    per_entry = (FACTOR_ENTRY_BYTES_QDLDL if n <= QDLDL_MAX else FACTOR_ENTRY_BYTES
                 if n < ONE_COPY_MIN and window is None else FACTOR_ENTRY_BYTES_ONE)
    factor = int(per_entry * nnz + SOLVE_BUFFERS * n)
    readback = int(READBACK_ENTRY_BYTES * nnz)
    # the full solve's end: its Ritz vectors formed beside the basis and the factor, then the
    # copies of the checks
    end = max(8 * n * k * ENDGAME_COPIES, basis + factor + 8 * n * k) if full else 0
    if vectors and signature == "parts":  # the resolvents' factorisation beside the vectors
        end = max(end, 8 * n * k + factor)
    mesh = PER_VERTEX * n
    total = BASE + mesh + max(basis + factor, readback, end)
    return {"basis": basis, "factor": factor, "readback": readback, "eigenvectors": end,
            "mesh": mesh, "total": int(total), "vectors": bool(vectors), "window": window}


def plan(n: int, k: int, budget: float, *, block: int = 8, vectors: bool = True,
         signature: str | None = None) -> dict | None:
    """The estimate of the configuration a describe runs in within ``budget`` bytes: the
    default one where it fits, else (the eigenvalues only) the largest of ``WINDOWS`` that
    fits and is smaller than the default's; None where none fits.

    Parameters
    ----------
    n, k, block, vectors, signature
        As :func:`estimate`.
    budget : float
        Bytes.

    Returns
    -------
    dict or None
        :func:`estimate` of that configuration (``window`` None for the default).

    Examples
    --------
    >>> plan(500_000, 100, 8 * 2 ** 30, vectors=False)["window"] is None  # the full solve
    True
    >>> plan(500_000, 100, 2 * 2 ** 30, vectors=False)["window"]
    96
    >>> plan(500_000, 100, 2 * 2 ** 30, vectors=True) is None
    True
    """
    for est in _configurations(n, k, block=block, vectors=vectors, signature=signature):
        if est["total"] <= budget:
            return est
    return None


def _configurations(n, k, *, block=8, vectors=True, signature=None):
    """:func:`estimate` of each configuration :func:`plan` tries, the default first."""
    yield estimate(n, k, block=block, vectors=vectors, signature=signature)
    if vectors:
        return
    largest = WINDOW_LARGE if n >= VALUES_MIN else None
    for w in WINDOWS:
        if largest is None or w < largest:
            yield estimate(n, k, block=block, vectors=False, signature=signature, window=w)


def _least(n, k, **kw):
    """The smallest estimate of :func:`plan`'s configurations."""
    return min(_configurations(n, k, **kw), key=lambda e: e["total"])


def available() -> int | None:
    """Bytes this process may still use: ``O3DS_MEMORY`` (GiB) when set, else ``MemAvailable``
    (``/proc/meminfo``), else psutil's figure.

    Returns
    -------
    int or None
        None when none is known.

    Raises
    ------
    ValueError
        ``O3DS_MEMORY`` is not a positive number.
    """
    env = os.environ.get(MEMORY_ENV, "").strip()
    if env:
        try:
            gib = float(env)
        except ValueError:
            gib = -1.0
        if not (gib > 0 and math.isfinite(gib)):
            raise ValueError(f"{MEMORY_ENV} must be a positive number of GiB, got {env!r}")
        return int(gib * 2 ** 30)
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import psutil
    except ImportError:
        return None
    return int(psutil.virtual_memory().available)


def _gib(b: float) -> str:
    return f"{b / 2 ** 30:.1f} GiB" if b >= 2 ** 30 else f"{b / 2 ** 20:.0f} MiB"


def check(n: int, k: int, *, source: str = "input", block: int = 8, vectors: bool = True,
          signature: str | None = None) -> dict:
    """Raise :class:`~o3d_schrodinger.errors.InsufficientMemoryError` when a describe of ``n``
    vertices with ``k`` eigenpairs would not fit the available memory; return the estimate.

    Parameters
    ----------
    n, k : int
    source : str
        Named in the message.
    block : int
    vectors, signature
        As :func:`estimate`.

    Returns
    -------
    dict
        :func:`estimate`, with ``available`` (bytes or None).

    Raises
    ------
    InsufficientMemoryError
        The estimate exceeds ``HEADROOM`` of the available memory.
    """
    have = available()
    if have is None:
        est = estimate(n, k, block=block, vectors=vectors, signature=signature)
    else:
        planned = plan(n, k, HEADROOM * have, block=block, vectors=vectors, signature=signature)
        if planned is None:
            least = _least(n, k, block=block, vectors=vectors, signature=signature)
            raise InsufficientMemoryError(_refusal(n, k, least, have, source, block, signature))
        est = planned
    est["available"] = have
    return est


def _refusal(n, k, est, have, source, block, signature):
    """The message of :func:`check`: the figures and what would fit."""
    vectors = est["vectors"]
    fits = largest_fitting(k, HEADROOM * have, block=block, vectors=vectors, signature=signature)

    def need(kk, vec=vectors):
        return _least(n, kk, block=block, vectors=vec, signature=signature)["total"]
    smaller_k = next((kk for kk in (50, 30, 20, 10) if kk < k and need(kk) <= HEADROOM * have),
                     None)
    hint = [f"decimate the mesh to about {fits:,} vertices (e.g. Open3D's "
            "simplify_quadric_decimation)"] if fits is not None and fits < n else []
    if smaller_k is not None:
        hint.insert(0, f"use --k {smaller_k} (k={smaller_k} needs {_gib(need(smaller_k))})")
    if vectors and signature in (None, "spectrum") and need(k, False) <= HEADROOM * have:
        hint.insert(0, f"describe with keep_eigenvectors=False (the eigenvalues only need "
                       f"{_gib(need(k, False))}; the CLI keeps none)")
    if not hint:  # not even the smallest mesh fits: the machine, not the mesh
        where = (f"{MEMORY_ENV}={os.environ[MEMORY_ENV].strip()} allows only that: raise it"
                 if os.environ.get(MEMORY_ENV, "").strip()
                 else "free memory (close other programs)")
        hint.append(f"the interpreter and its libraries alone take about {_gib(BASE)}, so no "
                    f"mesh fits; {where}")
    what = "with the eigenvectors" if vectors else "the eigenvalues only"
    if est.get("window"):
        what += f" in a window of {est['window']} columns"
    return (f"{source}: {n:,} vertices with k={k} need about {_gib(est['total'])} of memory "
            f"({what}: Krylov basis {_gib(est['basis'])}, factorisation {_gib(est['factor'])}, "
            + (f"eigenvectors {_gib(est['eigenvectors'])}, " if vectors else "")
            + f"the factor's read-back {_gib(est['readback'])}, "
            + f"mesh and operators {_gib(est['mesh'])}), but {_gib(have)} is available; "
            + " or ".join(hint))


def largest_fitting(k: int, budget: float, *, block: int = 8, vectors: bool = True,
                    signature: str | None = None) -> int | None:
    """The most vertices whose describe with ``k`` eigenpairs fits ``budget`` bytes by
    :func:`estimate`, rounded down to two significant digits (a target that itself fits), or
    None when not even ``k + 2`` vertices fit.

    Parameters
    ----------
    k : int
    budget : float
        Bytes.
    block : int
    vectors, signature
        As :func:`estimate`.

    Returns
    -------
    int or None

    Examples
    --------
    >>> n = largest_fitting(100, 8 * 2 ** 30)
    >>> estimate(n, 100)["total"] <= 8 * 2 ** 30 < estimate(2 * n, 100)["total"]
    True
    """
    def fits(m):
        return plan(m, k, budget, block=block, vectors=vectors, signature=signature) is not None

    lo = int(k) + 2
    if not fits(lo):
        return None
    hi = lo
    while fits(hi * 2) and hi < 2 ** 40:
        hi *= 2
    hi *= 2                                  # lo fits, hi does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    step = 10 ** max(len(str(lo)) - 2, 0)
    rounded = max(lo // step * step, int(k) + 2)
    return rounded if fits(rounded) else lo
