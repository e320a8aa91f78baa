"""The describe command's contract: options, OUT.npz keys, exit codes, one-line errors."""

import json
import subprocess
import sys

import numpy as np
import open3d as o3d
import pytest

from o3d_schrodinger.cli.main import main

from conftest import icosphere, striped_colors


@pytest.fixture
def ply(tmp_path):
    v, f = icosphere(3)
    v = v * np.array([1.0, 0.7, 1.4])
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    m.vertex_colors = o3d.utility.Vector3dVector(striped_colors(v))
    path = tmp_path / "shape.ply"
    o3d.io.write_triangle_mesh(str(path), m)
    return path


@pytest.mark.parametrize("backend", ["numpy", "opencl"])
def test_describe_writes_contract(ply, tmp_path, backend, request):
    if backend == "opencl":
        request.getfixturevalue("opencl_required")
    out = tmp_path / "out.npz"
    rc = main(["describe", str(ply), "--potential", "log-gradient", "--k", "20", "--samples", "15",
               "--bins", "50", "--signature", "histogram", "--backend", backend, "-o", str(out)])
    assert rc == 0
    z = np.load(out)
    n = len(icosphere(3)[0])
    assert z["signature"].shape == (50,) and z["signature"].sum() == pytest.approx(1)
    assert z["eigenvalues"].shape == (20,) and np.all(np.diff(z["eigenvalues"]) >= 0)
    assert z["samples"].shape == (15,) and z["samples"].dtype.kind == "i"
    assert z["potential"].shape == (n,) and z["intensity"].shape == (n,)
    params = json.loads(str(z["params"]))
    for key in ("bandwidth", "alpha", "beta", "t", "potential", "k", "samples", "bins", "histogram",
                "backend"):
        assert key in params, key
    assert params["backend"] == backend and params["k"] == 20 and params["potential"] == "log-gradient"
    assert params["operator"] == "cotangent" and params["signature"] == "histogram"
    # the default signature is the spectrum: one value per eigenpair
    rc = main(["describe", str(ply), "--k", "20", "--samples", "15", "--backend", backend,
               "-o", str(out)])
    z = np.load(out)
    assert rc == 0 and z["signature"].shape == (20,)
    assert json.loads(str(z["params"]))["signature"] == "spectrum"


@pytest.mark.parametrize("potential", ["none", "gradient", "intensity", "log-intensity"])
def test_describe_potentials(ply, tmp_path, potential):
    out = tmp_path / f"{potential}.npz"
    assert main(["describe", str(ply), "--potential", potential, "--k", "12", "--samples", "8",
                 "--backend", "numpy", "-o", str(out)]) == 0
    params = json.loads(str(np.load(out)["params"]))
    assert params["potential"] == potential


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "o3d_schrodinger", *args], capture_output=True,
                          text=True, timeout=120)


def test_bad_input_is_one_line_error(tmp_path, ply):
    missing = run_cli("describe", str(tmp_path / "nope.ply"), "-o", str(tmp_path / "x.npz"))
    assert missing.returncode == 1
    assert missing.stderr.strip().startswith("error: ") and "nope.ply" in missing.stderr
    assert "Traceback" not in missing.stderr and len(missing.stderr.strip().splitlines()) == 1
    junk = tmp_path / "junk.ply"
    junk.write_text("this is not a mesh\n")
    r = run_cli("describe", str(junk), "-o", str(tmp_path / "x.npz"))
    assert r.returncode == 1 and "junk.ply" in r.stderr and "Traceback" not in r.stderr
    few = run_cli("describe", str(ply), "--k", "5000", "-o", str(tmp_path / "x.npz"))
    assert few.returncode == 1 and "k + 2" in few.stderr


def test_usage_errors_exit_2(ply, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["describe", str(ply), "--potential", "bogus", "-o", str(tmp_path / "x.npz")])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["describe", str(ply)])
    assert exc.value.code == 2


@pytest.mark.tosca
def test_describe_real_tosca(tosca_dir, tmp_path):
    out = tmp_path / "wolf.npz"
    r = run_cli("describe", str(tosca_dir / "wolf1.ply"), "-o", str(out), "--timings")
    assert r.returncode == 0, r.stderr
    z = np.load(out)
    params = json.loads(str(z["params"]))
    assert params["n_vertices"] == 4344 and params["near_zero_eigenvalues"] == 1
    assert z["signature"].shape == (100,) and z["eigenvalues"].shape == (100,)
