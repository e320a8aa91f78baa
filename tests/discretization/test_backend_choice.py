"""The backend that runs: the first OpenCL device on which every kernel file builds, else NumPy
with one warning that names the cause and the fix; an explicit ``opencl`` that cannot build
fails with the same words.

The failing build is simulated (the project's machines may never show PoCL 3.0's "unknown
target CPU 'generic'"): a monkeypatched ``pyopencl.Program.build``, a broken kernel source, and
in a child process ``POCL_EXTRA_BUILD_FLAGS=-mcpu=x86-64``, which makes every PoCL build fail.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.discretization import opencl
from o3d_schrodinger.errors import BackendFallbackWarning, KernelBuildError, OpenCLUnavailableError

from conftest import IN_CI, ROOT, icosphere, striped_colors

FAST = dict(k=10, samples=10, bins=40)
UNKNOWN_CPU = "error: unknown target CPU 'generic'"


@pytest.fixture(scope="module")
def small():
    v, f = icosphere(2)
    v = v * (1 + 0.04 * np.random.default_rng(3).standard_normal((len(v), 1)))
    return v, f, striped_colors(v)


@pytest.fixture
def fresh():
    """A fresh probe before and after (the memo is keyed by the environment, not by patches)."""
    opencl.reset()
    yield
    opencl.reset()


@pytest.fixture
def broken_build(monkeypatch, fresh, opencl_required):
    """Every ``Program.build`` fails as PoCL 3.0 does on a CPU its LLVM cannot name."""
    import pyopencl as cl

    def build(self, options=None, devices=None, cache_dir=None):
        raise cl.RuntimeError(f"clBuildProgram failed: BUILD_PROGRAM_FAILURE\n\n"
                              f"Build on <device>:\n\n{UNKNOWN_CPU}\n")

    monkeypatch.setattr(cl.Program, "build", build)


def _same(a, b):
    return (np.array_equal(a.signature, b.signature)
            and np.array_equal(a.eigenvalues, b.eigenvalues))


def test_default_path_runs_opencl(small, fresh):
    """In CI the default backend must be OpenCL; elsewhere a machine without it skips."""
    outcome = opencl.probe()
    if isinstance(outcome, opencl.Unavailable):
        if IN_CI:
            pytest.fail(f"the default path must run OpenCL in CI: {outcome.message()}")
        pytest.skip(f"OpenCL is not usable here: {outcome.message()}")
    d = describe(small, **FAST)
    assert d.params["backend"] == "opencl"


def test_failing_build_auto_falls_back_once_with_cause_and_fix(small, broken_build):
    with pytest.warns(BackendFallbackWarning) as rec:
        assert opencl.resolve_backend("auto") == "numpy"
        d = describe(small, **FAST)
        describe(small, **FAST)
    assert len(rec) == 1
    text = str(rec[0].message)
    assert UNKNOWN_CPU in text and "pocl-opencl-icd" in text and "fix:" in text
    assert d.params["backend"] == "numpy"
    assert _same(d, describe(small, **FAST, backend="numpy"))
    assert not opencl.available()


def test_failing_build_explicit_opencl_names_device_error_and_fix(small, broken_build):
    with pytest.raises(KernelBuildError) as exc:
        describe(small, **FAST, backend="opencl")
    first = str(exc.value).splitlines()[0]
    device = opencl.list_devices()[0].split(None, 1)[1]
    assert device in first and UNKNOWN_CPU in first and "pocl-opencl-icd" in first
    assert "BUILD_PROGRAM_FAILURE" in exc.value.build_log
    assert "-cl-std=CL1.2" in exc.value.options
    assert isinstance(exc.value, OpenCLUnavailableError)  # `except OpenCLUnavailableError` holds


def test_failing_build_in_the_cli_is_one_line_with_the_fix(small, broken_build, cli, tmp_path):
    import open3d as o3d

    v, f, c = small
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    m.vertex_colors = o3d.utility.Vector3dVector(c)
    path = tmp_path / "s.ply"
    o3d.io.write_triangle_mesh(str(path), m)
    code, out, err = cli("describe", path, "--k", 10, "--samples", 10, "--backend", "opencl",
                         "-o", tmp_path / "x.npz")
    assert code == 1 and err.count("\n") == 1, err
    assert err.startswith("error: ") and UNKNOWN_CPU in err and "pocl-opencl-icd" in err
    assert "pthread" in err or ":0 " in err  # the device is named
    with warnings.catch_warnings():  # the suite ignores this warning (pyproject.toml); show it
        warnings.simplefilter("default", BackendFallbackWarning)
        code, out, err = cli("describe", path, "--k", 10, "--samples", 10, "-o",
                             tmp_path / "y.npz")
    assert code == 0 and "warning: OpenCL unusable" in err and UNKNOWN_CPU in err


def test_broken_kernel_source_falls_back_in_auto_and_fails_in_opencl(monkeypatch, fresh,
                                                                      opencl_required, small):
    broken = "__kernel void f(__global double *x) { x[0] = undefined_thing; }"
    monkeypatch.setattr(opencl, "kernel_source", lambda name: broken)
    with pytest.warns(BackendFallbackWarning, match="undefined_thing"):
        d = describe(small, **FAST)
    assert d.params["backend"] == "numpy"
    with pytest.raises(KernelBuildError, match="undefined_thing") as exc:
        describe(small, **FAST, backend="opencl")
    assert "undefined_thing" in exc.value.build_log


def test_missing_kernel_file_falls_back_in_auto_and_fails_in_opencl(monkeypatch, fresh,
                                                                    opencl_required, small,
                                                                    tmp_path):
    monkeypatch.setattr(opencl, "kernel_dir", lambda: tmp_path)
    with pytest.warns(BackendFallbackWarning, match="cotangent.cl cannot be read"):
        assert describe(small, **FAST).params["backend"] == "numpy"
    with pytest.raises(KernelBuildError, match="cotangent.cl cannot be read.*reinstall"):
        describe(small, **FAST, backend="opencl")


def test_first_platform_that_cannot_build_is_skipped_for_the_second(monkeypatch, fresh,
                                                                     opencl_required, small):
    """Two platforms, the first failing its builds: ``auto`` runs on the second."""
    import pyopencl as cl

    real = cl.get_platforms()
    first = real[0]
    monkeypatch.setattr(cl, "get_platforms", lambda: [first] + list(real))
    original = cl.Program.build
    seen = []

    def build(self, options=None, devices=None, cache_dir=None):
        seen.append(1)
        if len(seen) == 1:  # the first device's first kernel file
            raise cl.RuntimeError(f"clBuildProgram failed\n{UNKNOWN_CPU}")
        return original(self, options=options, devices=devices, cache_dir=cache_dir)

    monkeypatch.setattr(cl.Program, "build", build)
    outcome = opencl.probe()
    assert isinstance(outcome, opencl.Runtime), outcome
    assert outcome.report.platform_index == 1
    d = describe(small, **FAST)
    assert d.params["backend"] == "opencl"
    assert np.allclose(d.eigenvalues, describe(small, **FAST, backend="numpy").eigenvalues,
                       rtol=1e-10)


def test_a_failure_does_not_outlive_its_configuration(monkeypatch, fresh, opencl_required, small):
    """No sticky state: a failed probe is remembered for its configuration only."""
    monkeypatch.setenv("O3DS_DISABLE_OPENCL", "1")
    with pytest.warns(BackendFallbackWarning, match="O3DS_DISABLE_OPENCL"):
        assert opencl.resolve_backend("auto") == "numpy"
    with pytest.raises(OpenCLUnavailableError, match="O3DS_DISABLE_OPENCL"):
        opencl.resolve_backend("opencl")
    monkeypatch.delenv("O3DS_DISABLE_OPENCL")
    assert opencl.resolve_backend("opencl") == "opencl"
    assert describe(small, **FAST, backend="opencl").params["backend"] == "opencl"


def test_selection_that_matches_nothing_lists_the_devices(monkeypatch, fresh, opencl_required):
    monkeypatch.setenv(opencl.DEVICE_ENV, "no-such-device")
    with pytest.raises(OpenCLUnavailableError, match="no-such-device.*devices are"):
        opencl.resolve_backend("opencl")
    with pytest.warns(BackendFallbackWarning, match="no-such-device"):
        assert opencl.resolve_backend("auto") == "numpy"
    monkeypatch.setenv(opencl.DEVICE_ENV, "0:0")
    assert opencl.resolve_backend("opencl") == "opencl"


def test_first_error_line():
    log = ("clBuildProgram failed: BUILD_PROGRAM_FAILURE - clBuildProgram failed\n\nBuild on "
           "<pyopencl.Device 'pthread-AMD EPYC'>:\n\nerror: unknown target CPU 'generic'\n"
           "note: valid target CPU values are: nocona, core2\n")
    assert opencl.first_error_line(log) == UNKNOWN_CPU
    assert opencl.first_error_line("x.cl:3:5: error: use of undeclared identifier 'q'") == \
        "error: use of undeclared identifier 'q'"
    options = ("clBuildProgram failed: INVALID_BUILD_OPTIONS\n\nBuild on <dev>:\n\n"
               "Invalid build option: -mcpu=x86-64\n")
    assert opencl.first_error_line(options) == "Invalid build option: -mcpu=x86-64"


def _child(code, **env):
    full = {k: v for k, v in os.environ.items() if k not in opencl.CONFIG_ENV}
    full.update(env)
    full["PYTHONPATH"] = str(ROOT)
    return subprocess.run([sys.executable, "-c", code], env=full, capture_output=True,
                          text=True, timeout=300, cwd=str(ROOT.parent))


def test_pocl_extra_build_flags_make_every_build_fail_and_describe_falls_back(opencl_required):
    """The documented simulation: every PoCL build fails, the distro's and the wheel's alike."""
    code = ("import json, warnings\n"
            "import numpy as np\n"
            "from o3d_schrodinger.retrieval.measuring.datasets import embedded_dataset\n"
            "from o3d_schrodinger import describe\n"
            "from o3d_schrodinger.discretization import opencl\n"
            "s = embedded_dataset(poses=1)[0]\n"
            "mesh = (s.vertices, s.triangles, s.colors)\n"
            "with warnings.catch_warnings(record=True) as rec:\n"
            "    warnings.simplefilter('always')\n"
            "    d = describe(mesh, k=20, samples=20)\n"
            "    describe(mesh, k=20, samples=20)\n"
            "n = describe(mesh, k=20, samples=20, backend='numpy')\n"
            "try:\n"
            "    describe(mesh, k=20, samples=20, backend='opencl'); err = None\n"
            "except Exception as exc:\n"
            "    err = type(exc).__name__ + ': ' + str(exc).splitlines()[0]\n"
            "print(json.dumps(dict(backend=d.params['backend'], same=bool(np.array_equal("
            "d.signature, n.signature)), warnings=[str(w.message) for w in rec "
            "if w.category.__name__ == 'BackendFallbackWarning'], error=err)))\n")
    r = _child(code, POCL_EXTRA_BUILD_FLAGS="-mcpu=x86-64")
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["backend"] == "numpy" and got["same"]
    assert len(got["warnings"]) == 1 and "-mcpu=x86-64" in got["warnings"][0]
    assert got["error"].startswith("KernelBuildError") and "POCL_EXTRA_BUILD_FLAGS" in got["error"]


def test_a_command_over_many_files_prints_the_fallback_once(tmp_path, opencl_required):
    """Every worker process falls back and warns; the command prints the machine's warning
    once, not once per file or per worker (the simulated PoCL failure, in a child process)."""
    from o3d_schrodinger.retrieval.measuring.datasets import write_dataset

    folder = tmp_path / "shapes"
    write_dataset(folder, poses=1)
    env = {k: v for k, v in os.environ.items() if k not in opencl.CONFIG_ENV}
    env.update(POCL_EXTRA_BUILD_FLAGS="-mcpu=x86-64", PYTHONPATH=str(ROOT),
               XDG_CACHE_HOME=str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, "-m", "o3d_schrodinger", "evaluate", str(folder),
                        "--workers", "2", "--no-cache", "--k", "10", "--samples", "10"],
                       env=env, capture_output=True, text=True, timeout=600, cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "OpenCL unusable" in ln]
    assert len(lines) == 1 and "-mcpu=x86-64" in lines[0], r.stderr
    assert "nearest in class" in r.stdout
