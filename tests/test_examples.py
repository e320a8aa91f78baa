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


def test_opencl_operators_uses_describes_default_potential(tmp_path):
    """The HKS operator is describe's (Belkin's operator, the default potential of the one
    options table), not the old alpha = 1000 lambda_u, beta = h."""
    out = tmp_path / "p"
    run_example("opencl_operators.py", out)
    with np.load(out / "hks.npz") as z:
        V, lam = z["potential"], z["eigenvalues"]
    import o3d_schrodinger as o3s

    zebra = next(s for s in o3s.embedded_dataset(poses=1) if s.name == "zebra0")
    d = o3s.describe(zebra.to_open3d().subdivide_midpoint(1), operator="belkin", k=len(lam))
    np.testing.assert_allclose(V, d.potential, rtol=1e-9, atol=1e-12 * d.potential.max())
    np.testing.assert_allclose(lam, d.eigenvalues, rtol=1e-8, atol=1e-10 * lam.max())


def test_opencl_operators_on_a_textured_obj(tmp_path):
    """An OBJ + MTL + PNG (colours only in the image) runs: its texture is baked first."""
    from textured import stripe, uv_sphere, write_obj

    V, F, UV = uv_sphere(16, 32)
    (folder := tmp_path / "obj").mkdir()
    obj = write_obj(folder, V, F, UV, stripe((np.arange(64) + 0.5)[::-1] / 64))
    out = tmp_path / "t"
    stdout = run_example("opencl_operators.py", out, str(obj))
    assert "assembly NumPy" in stdout
    with np.load(out / "hks.npz") as z:
        assert np.all(z["hks"] > 0) and z["potential"].max() > 0   # the stripes' edges


def test_bench_peers_says_what_it_needs(tmp_path):
    """Without LaPy the peer benchmark names it and the extra that installs it."""
    code = ("import sys; sys.modules['lapy'] = None; sys.path.insert(0, 'benchmarks'); "
            "import bench_peers; sys.exit(bench_peers.main([]))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "missing here: lapy" in proc.stderr and "pip install '.[bench]'" in proc.stderr


@pytest.mark.slow
def test_dask_index(tmp_path):
    require_module("dask.distributed", "the Dask example needs the test extra dask[distributed]")
    out = tmp_path / "d"
    stdout = run_example("dask_index.py", out)
    assert "2 Dask workers" in stdout
    report = json.loads((out / "query.json").read_text())
    assert report["results"][0]["distance"] < 1e-9             # the query is indexed itself
    assert report["results"][1]["class"] == report["results"][0]["class"]
