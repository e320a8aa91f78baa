"""Every example in examples/ runs on small inputs (``--small``) and writes what it promises."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import require_module

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
#: Generous against a busy 2-core machine; each takes a few seconds when quiet.
TIMEOUT = 120


def run_example(name, out, *extra):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MPLBACKEND="Agg")
    env.pop("DISPLAY", None)                     # offscreen: no example may open a window
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), "--small", "--out", str(out), *extra],
                          cwd=out.parent, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, f"{name} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr
    return proc.stdout


def test_open3d_script(tmp_path):
    import open3d as o3d

    out = tmp_path / "a"
    stdout = run_example("open3d_script.py", out)
    assert "heat source vertex" in stdout
    for name in ("potential.ply", "kernel.ply"):
        mesh = o3d.io.read_triangle_mesh(str(out / name))
        assert len(mesh.triangles) > 1000 and mesh.has_vertex_colors()
    from pictures import assert_not_blank, read_png

    assert_not_blank(read_png(out / "fields.png"))
    with np.load(out / "signature.npz") as z:
        assert z["signature"].shape == (40,) and json.loads(str(z["params"]))["k"] == 40  # the spectrum


def test_scan_processing(tmp_path):
    import open3d as o3d

    out = tmp_path / "b"
    run_example("scan_processing.py", out)
    raw = o3d.io.read_triangle_mesh(str(out / "scan.obj"))
    assert raw.has_vertex_colors()
    assert len(np.asarray(raw.cluster_connected_triangles()[1])) == 2   # the scan has a fragment
    clean = o3d.io.read_triangle_mesh(str(out / "clean.ply"))
    assert clean.has_vertex_colors() and len(clean.triangles) <= 3000
    assert len(np.asarray(clean.cluster_connected_triangles()[1])) == 1
    report = json.loads((out / "query.json").read_text())
    assert report["clean"]["fragments_removed"] == 1 and report["clean"]["colours_kept"]
    assert report["results"][0]["class"] == "zebra"            # the scan was a zebra
    from o3d_schrodinger.retrieval.storing.index import open_index

    with open_index(out / "index.sqlite") as index:
        files, classes, _ = index.load()
    assert "clean.ply" in files and len(files) == 13


def test_opencl_operators(tmp_path, opencl_required):
    out = tmp_path / "c"
    stdout = run_example("opencl_operators.py", out)
    timings = json.loads((out / "timings.json").read_text())
    assert timings["opencl_backend"] == "opencl" and timings["max_relative_difference"] < 1e-12
    assert timings["numpy"] > 0 and timings["opencl"] > 0 and "assembly NumPy" in stdout
    with np.load(out / "hks.npz") as z:
        hks = z["hks"]
    assert hks.shape == (timings["vertices"], 3) and np.all(hks > 0)
    assert np.all(np.diff(hks.mean(axis=0)) < 0)               # heat spreads out over time
    for name in ("smoothed.ply", "hks.ply"):
        assert (out / name).stat().st_size > 0


@pytest.mark.slow
def test_dask_index(tmp_path):
    require_module("dask.distributed", "the Dask example needs the test extra dask[distributed]")
    out = tmp_path / "d"
    stdout = run_example("dask_index.py", out)
    assert "2 Dask workers" in stdout
    report = json.loads((out / "query.json").read_text())
    assert report["results"][0]["distance"] < 1e-9             # the query is indexed itself
    assert report["results"][1]["class"] == report["results"][0]["class"]
