"""When the kernels do not build, the message names the real cause and its fix: a selected
device that fails while another builds (fix: the selection, not a new PoCL), and PoCL's kernel
cache on a full disk (fix: space, not a new PoCL)."""

from __future__ import annotations

import pytest

from o3d_schrodinger.discretization import opencl
from o3d_schrodinger.errors import BackendFallbackWarning, KernelBuildError

UNKNOWN_CPU = "error: unknown target CPU 'generic'"


@pytest.fixture
def fresh():
    opencl.reset()
    yield
    opencl.reset()


@pytest.fixture
def two_platforms(monkeypatch, fresh, opencl_required):
    """The first platform's device fails every build (PoCL 3.0 on a CPU its LLVM cannot name),
    a second copy of it builds."""
    import pyopencl as cl

    real = cl.get_platforms()
    monkeypatch.setattr(cl, "get_platforms", lambda: [real[0]] + list(real))
    original = cl.Program.build
    seen = set()

    def build(self, options=None, devices=None, cache_dir=None):
        context = self.get_info(cl.program_info.CONTEXT)
        if not seen or context.int_ptr in seen:     # the first context tried: platform 0
            seen.add(context.int_ptr)
            raise cl.RuntimeError(f"clBuildProgram failed\n{UNKNOWN_CPU}")
        return original(self, options=options, devices=devices, cache_dir=cache_dir)

    monkeypatch.setattr(cl.Program, "build", build)


def test_a_selected_device_that_fails_names_the_one_that_builds(monkeypatch, two_platforms):
    monkeypatch.setenv(opencl.DEVICE_ENV, "0:0")
    outcome = opencl.probe()
    assert isinstance(outcome, opencl.Unavailable) and outcome.kind == "selection"
    assert "do not build on the device O3DS_OPENCL_DEVICE='0:0' selects" in outcome.reason
    assert UNKNOWN_CPU in outcome.reason and "but they build on 1:0" in outcome.reason
    assert outcome.fix.startswith("set O3DS_OPENCL_DEVICE=1:0, or unset O3DS_OPENCL_DEVICE")
    assert "apt-get" not in outcome.fix and "any device" not in outcome.reason
    with pytest.raises(KernelBuildError, match="but they build on 1:0"):
        opencl.resolve_backend("opencl")
    with pytest.warns(BackendFallbackWarning, match="set O3DS_OPENCL_DEVICE=1:0"):
        assert opencl.resolve_backend("auto") == "numpy"


def test_a_full_disk_under_the_pocl_cache_is_named_not_a_build_failure(monkeypatch, fresh,
                                                                        opencl_required, tmp_path):
    import pyopencl as cl

    def build(self, options=None, devices=None, cache_dir=None):   # what PoCL says then
        raise cl.RuntimeError("clBuildProgram failed: BUILD_PROGRAM_FAILURE - clBuildProgram "
                              "failed: BUILD_PROGRAM_FAILURE")

    monkeypatch.setattr(cl.Program, "build", build)
    monkeypatch.setenv("POCL_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(opencl, "disk_full", lambda folder: str(folder) == str(tmp_path))
    outcome = opencl.probe()
    assert outcome.kind == "cache-full"
    assert f"PoCL's kernel cache {tmp_path} is on a full disk (no space left on device)" in \
        outcome.reason
    assert outcome.fix.startswith("free space on that disk, or set POCL_CACHE_DIR")
    assert "install" not in outcome.fix
    with pytest.raises(KernelBuildError, match="no space left on device"):
        opencl.resolve_backend("opencl")
    opencl.reset()
    monkeypatch.setattr(opencl, "disk_full", lambda folder: False)   # space: a build failure
    assert opencl.probe().kind == "build"
