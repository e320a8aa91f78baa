"""What this machine runs: versions, OpenCL devices and whether the kernels build on each, the
device ``backend="auto"`` takes, the sparse factorisation and the threads of the eigen-solve.

:func:`machine_report` is what ``o3d-schrodinger info`` prints and what ``scripts/setup``
reads (``info --json --check``) to decide whether to install the distribution's PoCL.
"""

from __future__ import annotations

import importlib.metadata
import platform
import sys
from typing import Any

from o3d_schrodinger.types import BackendName

__all__ = ["machine_report", "self_check", "DEPENDENCIES"]

#: Distributions whose versions the report lists (absent ones show as None).
DEPENDENCIES = ("numpy", "scipy", "open3d-cpu", "open3d", "pyopencl", "pocl-binary-distribution",
                "pyemd", "cholespy", "qdldl", "cvxopt", "pymetis", "scikit-sparse", "pillow",
                "threadpoolctl", "matplotlib", "dask", "distributed", "robust-laplacian")


def _version(dist: str):
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _solver(n_examples=(20_000, 500_000)) -> dict:
    from o3d_schrodinger.spectral import factorization
    from o3d_schrodinger.spectral.spectrum import solver_threads, usable_cpus

    choice = {str(n): factorization.factor_choice("auto", n) for n in n_examples}
    blas = []
    try:
        from threadpoolctl import threadpool_info

        blas = [{"library": i.get("internal_api"), "threads": i.get("num_threads"),
                 "version": i.get("version")} for i in threadpool_info()]
    except Exception:  # noqa: BLE001 - threadpoolctl is optional here
        pass
    return {"factorisation": choice,
            "rule": (f"scikit-sparse's CHOLMOD when installed; else, when an OpenCL device "
                     f"solves the blocks, QDLDL up to {factorization.QDLDL_MAX} rows and cvxopt's "
                     "supernodal CHOLMOD above (cholespy without cvxopt); cholespy without a "
                     "device; SuperLU when none is installed"),
            "threads": {"solver": solver_threads("auto"), "usable_cpus": usable_cpus(),
                        "blas": blas}}


def self_check() -> dict:
    """Describe a small embedded shape with NumPy and, when ``auto`` takes it, with OpenCL.

    Returns
    -------
    dict
        ``numpy`` and ``opencl`` (each ``{"ok": bool, "error": str or None}``, ``opencl`` None
        when ``auto`` does not use it) and ``agree`` (their eigenvalues within 1e-9 relative).
    """
    import warnings

    import numpy as np

    from o3d_schrodinger.discretization import opencl
    from o3d_schrodinger.pipeline import describe
    from o3d_schrodinger.retrieval.measuring.datasets import embedded_dataset

    shape = embedded_dataset(poses=1)[0]
    mesh = (shape.vertices, shape.triangles, shape.colors)
    out: dict[str, Any] = {}
    values: dict[str, np.ndarray] = {}
    backends: list[BackendName] = ["numpy", "opencl"] if opencl.available() else ["numpy"]
    for backend in backends:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                values[backend] = describe(mesh, k=20, samples=20, backend=backend).eigenvalues
            out[backend] = {"ok": True, "error": None}
        except Exception as exc:  # noqa: BLE001 - reported, not raised
            out[backend] = {"ok": False, "error": f"{type(exc).__name__}: {exc}".splitlines()[0]}
    out.setdefault("opencl", None)
    out["agree"] = (bool(np.allclose(values["numpy"], values["opencl"], rtol=1e-9))
                    if len(values) == 2 else None)
    return out


def machine_report(*, check: bool = False) -> dict:
    """Everything ``o3d-schrodinger info`` shows, as a JSON-able dict.

    Parameters
    ----------
    check : bool
        Also run :func:`self_check` (a few seconds).

    Returns
    -------
    dict
        ``package`` (name, version), ``python``, ``platform``, ``dependencies`` (distribution ->
        version or None), ``opencl`` (:func:`~o3d_schrodinger.discretization.opencl.survey`),
        ``backend`` (what ``auto`` runs: ``"opencl"`` or ``"numpy"``), ``solver`` (the
        factorisation at 20k and 500k rows, its rule, the thread counts) and, with ``check``,
        ``check``.
    """
    from o3d_schrodinger._version import __version__
    from o3d_schrodinger.discretization import opencl

    survey = opencl.survey()
    report = {"package": {"name": "o3d-schrodinger", "version": __version__},
              "python": sys.version.split()[0], "platform": platform.platform(),
              "machine": platform.machine(),
              "dependencies": {d: _version(d) for d in DEPENDENCIES},
              "opencl": survey, "backend": "opencl" if survey["auto"] else "numpy",
              "solver": _solver()}
    if check:
        report["check"] = self_check()
    return report
