"""How much memory a describe will need, estimated before the heavy stages, and the refusal.

:func:`estimate` adds up the large arrays of the stages after the operator, from ``n``
(vertices), ``k`` (eigenpairs) and the solver's sizes: the block Krylov basis
(``n (basis + block)`` doubles), the sparse factorisation (``nnz(L)``, estimated for a
fill-reducing order of a surface mesh as ``FILL_PER_LOG2 n log2 n``, stored with its index and
its row- and column-ordered copies for the block solve), the eigenvectors and their products at
the end (``ENDGAME_COPIES n k`` doubles) and the mesh, operators and per-vertex fields
(``PER_VERTEX`` bytes a vertex). :func:`check` compares the estimate with the memory the
machine has available (``MemAvailable`` of ``/proc/meminfo``, psutil where that is missing, or
the ``O3DS_MEMORY`` environment variable in GiB) and raises
:class:`~o3d_schrodinger.errors.InsufficientMemoryError` with the figures and a hint, instead
of letting the machine swap.

The constants were measured on subdivided scans and TOSCA meshes (``benchmarks/bench_scaling.py``
prints the estimate beside the measured peak).
"""

from __future__ import annotations

import math
import os

from o3d_schrodinger.errors import InsufficientMemoryError

__all__ = ["estimate", "available", "check", "MEMORY_ENV", "HEADROOM"]

#: Environment variable: the memory (GiB) describe may use, instead of what the machine has.
MEMORY_ENV = "O3DS_MEMORY"
#: Refuse when the estimate exceeds this fraction of the available memory.
HEADROOM = 0.9
#: ``nnz(L) ~ FILL_PER_LOG2 n log2(n)`` (AMD on surface meshes: 6.6-8.1M at 131k rows).
FILL_PER_LOG2 = 3.6
#: Bytes a factor entry costs at the solve: value and index, in the factorisation and in the
#: row- and column-ordered copies of the block solve.
FACTOR_ENTRY_BYTES = 36
#: Copies of the ``(n, k)`` eigenvectors alive at once at the end of the solve (the Ritz
#: vectors, their row-ordered copy, ``S X`` and the residual of the checks).
ENDGAME_COPIES = 4
#: Mesh, operators, intensity, gradient and the other per-vertex arrays (bytes a vertex).
PER_VERTEX = 700
#: The interpreter and its libraries (bytes).
BASE = 250 * 2 ** 20


def _basis_columns(k: int, block: int = 8) -> int:
    m = max(int(math.ceil(2.4 * k)), k + 8 * block)
    return -(-m // block) * block + block


def estimate(n: int, k: int, *, block: int = 8) -> dict:
    """Bytes a describe of ``n`` vertices with ``k`` eigenpairs needs at its peak, by part.

    Parameters
    ----------
    n, k : int
    block : int
        The Krylov block.

    Returns
    -------
    dict
        ``basis``, ``factor``, ``eigenvectors``, ``mesh`` and ``total`` (bytes); ``total`` is
        the base, the mesh and the larger of the solve (basis and factor) and its end
        (eigenvectors).

    Examples
    --------
    >>> e = estimate(2_000_000, 100)
    >>> round(e["basis"] / 2**30, 1), e["total"] > e["basis"]
    (3.7, True)
    """
    n, k = int(n), int(k)
    basis = 8 * n * _basis_columns(k, block)
    nnz = FILL_PER_LOG2 * n * math.log2(max(n, 2))
    factor = int(FACTOR_ENTRY_BYTES * nnz)
    vectors = 8 * n * k * ENDGAME_COPIES
    mesh = PER_VERTEX * n
    total = BASE + mesh + max(basis + factor, vectors)
    return {"basis": basis, "factor": factor, "eigenvectors": vectors, "mesh": mesh,
            "total": int(total)}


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
    return f"{b / 2 ** 30:.1f} GiB"


def check(n: int, k: int, *, source: str = "input", block: int = 8) -> dict:
    """Raise :class:`~o3d_schrodinger.errors.InsufficientMemoryError` when a describe of ``n``
    vertices with ``k`` eigenpairs would not fit the available memory; return the estimate.

    Parameters
    ----------
    n, k : int
    source : str
        Named in the message.
    block : int

    Returns
    -------
    dict
        :func:`estimate`, with ``available`` (bytes or None).

    Raises
    ------
    InsufficientMemoryError
        The estimate exceeds ``HEADROOM`` of the available memory.
    """
    est = estimate(n, k, block=block)
    have = available()
    est["available"] = have
    if have is not None and est["total"] > HEADROOM * have:
        # the largest n that fits, for the hint (the estimate grows about linearly in n)
        fits = int(n * HEADROOM * have / est["total"])
        smaller_k = next((kk for kk in (50, 30, 20, 10) if kk < k
                          and estimate(n, kk, block=block)["total"] <= HEADROOM * have), None)
        hint = [f"decimate the mesh to about {max(fits, 1000):,} vertices "
                "(e.g. Open3D's simplify_quadric_decimation)"]
        if smaller_k is not None:
            hint.insert(0, f"use --k {smaller_k} (k={smaller_k} needs "
                           f"{_gib(estimate(n, smaller_k, block=block)['total'])})")
        raise InsufficientMemoryError(
            f"{source}: {n:,} vertices with k={k} need about {_gib(est['total'])} of memory "
            f"(Krylov basis {_gib(est['basis'])}, factorisation {_gib(est['factor'])}, mesh and "
            f"operators {_gib(est['mesh'])}), but {_gib(have)} is available; "
            + " or ".join(hint))
    return est

