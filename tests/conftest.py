"""Shared fixtures. Data paths come from this file's location, never the working directory."""

from __future__ import annotations

import importlib
import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
#: Textured TOSCA lives beside the checkout (academic-use data, never committed).
TOSCA_DIR = Path(os.environ.get("O3DS_TOSCA_DIR", ROOT.parent / "shared" / "data" / "tosca_textured"))
IN_CI = os.environ.get("CI", "").lower() not in ("", "0", "false")
#: Real textured scans for development (public scans, never committed) and the Sumner-Popovic
#: poses, beside the checkout.
REAL_DEV_DIR = Path(os.environ.get("O3DS_REAL_DEV_DIR", ROOT.parent / "shared" / "data" / "real_dev"))
SUMNER_DIR = Path(os.environ.get("O3DS_SUMNER_DIR", ROOT.parent / "shared" / "data" / "sumner_poses"))


def require_module(name: str, why: str):
    """``import name``: a failure in CI (where it must run), a skip with ``why`` elsewhere.

    ``pytest.importorskip`` would skip in CI too, and a skipped test passes CI silently."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        message = f"{name} cannot be imported ({exc}): {why}"
        if IN_CI:
            pytest.fail(message + " (must run in CI)", pytrace=False)
        pytest.skip(message)


def pytest_collection_modifyitems(config, items):
    """Every test that takes ``tosca_dir`` carries the ``tosca`` marker, so that ``-m "not tosca"``
    deselects it even where the decorator was forgotten; ``real_dev_dir`` and ``sumner_dir``
    give the ``data`` marker the same way."""
    for item in items:
        names = getattr(item, "fixturenames", ())
        if "tosca_dir" in names and item.get_closest_marker("tosca") is None:
            item.add_marker(pytest.mark.tosca)
        if ("real_dev_dir" in names or "sumner_dir" in names) and item.get_closest_marker("data") is None:
            item.add_marker(pytest.mark.data)


@pytest.fixture
def probe_importable(monkeypatch):
    """The tests folder on the ``PYTHONPATH`` that worker processes inherit, so that they import
    ``pool_probe.probe`` (a task for checking the executors) by its module name."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(ROOT / "tests"),
                                                                   os.environ.get("PYTHONPATH")])))


@pytest.fixture(scope="session")
def tosca_dir() -> Path:
    """The textured TOSCA folder: fails in CI when missing, skips elsewhere."""
    if not (TOSCA_DIR / "labels.csv").is_file():
        message = f"textured TOSCA not found at {TOSCA_DIR}"
        if IN_CI:
            pytest.fail(message + " (CI must have ../shared/data/tosca_textured)")
        pytest.skip(message)
    return TOSCA_DIR


def _data_folder(path: Path, what: str) -> Path:
    if not (path / "labels.csv").is_file():
        message = f"{what} not found at {path}"
        if IN_CI:
            pytest.fail(message + f" (CI must have ../shared/data/{path.name})")
        pytest.skip(message)
    return path


@pytest.fixture(scope="session")
def real_dev_dir() -> Path:
    """The real-scan development set: fails in CI when missing, skips elsewhere."""
    return _data_folder(REAL_DEV_DIR, "the real-scan development set")


@pytest.fixture(scope="session")
def sumner_dir() -> Path:
    """The Sumner-Popovic poses: fails in CI when missing, skips elsewhere."""
    return _data_folder(SUMNER_DIR, "the Sumner-Popovic poses")


def icosphere(subdivisions: int = 3, radius: float = 1.0):
    """Vertices on the sphere of ``radius`` and triangles of a subdivided icosahedron."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_icosahedron().subdivide_loop(subdivisions)
    v = np.asarray(m.vertices)
    v = radius * v / np.linalg.norm(v, axis=1, keepdims=True)
    return v, np.asarray(m.triangles).astype(np.int64)


def cluster_angles(vals, X, Y, rel=1e-3):
    """Largest sine of the angle between span(X_c) and span(Y_c) over eigenvalue clusters ``c``
    (consecutive eigenvalues within ``rel``), the last, possibly cut, cluster excluded."""
    groups = [[0]]
    for i in range(1, len(vals)):
        if vals[i] - vals[i - 1] <= rel * abs(vals[i]):
            groups[-1].append(i)
        else:
            groups.append([i])
    worst = 0.0
    for c in groups[:-1]:
        A, B = X[:, c], Y[:, c]
        worst = max(worst, np.linalg.norm(A - B @ (B.T @ A), 2))
    return worst


def striped_colors(vertices, frequency: float = 3.0):
    """Grey-level stripes along z, as (n, 3) colours in [0, 1]."""
    z = vertices[:, 2] / np.abs(vertices[:, 2]).max()
    level = 0.5 + 0.45 * np.sign(np.sin(np.pi * frequency * z))
    return np.repeat(level[:, None], 3, axis=1)


@pytest.fixture
def sphere():
    return icosphere(3)


@pytest.fixture
def textured_sphere():
    v, f = icosphere(3)
    return v, f, striped_colors(v)


@pytest.fixture(scope="session")
def opencl_required():
    """In CI the OpenCL path must run: a missing device is a failure there, a skip elsewhere."""
    from o3d_schrodinger.errors import OpenCLUnavailableError
    from o3d_schrodinger.discretization.opencl import get_context

    try:
        get_context()
    except OpenCLUnavailableError as exc:
        first = str(exc).splitlines()[0]  # a KernelBuildError's build log follows
        if IN_CI:
            pytest.fail(f"OpenCL must run in CI: {first}")
        pytest.skip(f"OpenCL is not usable here: {first}")


@pytest.fixture(params=["numpy", "opencl"])
def backend(request):
    """Both implementations; the OpenCL one must run in CI (see ``opencl_required``)."""
    if request.param == "opencl":
        request.getfixturevalue("opencl_required")
    return request.param


@pytest.fixture
def cli(monkeypatch, capsys):
    """``o3d-schrodinger ARGS`` in this process -> (exit status, stdout, stderr)."""
    import warnings

    from o3d_schrodinger.cli.main import main

    monkeypatch.setattr(warnings, "showwarning", warnings.showwarning)  # main() replaces it

    def call(*args):
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return call
