"""The real-scan benchmark's messages: a copy too small for k names the file and the copy, and
OpenCL's fallback warning reaches the user as in every other command."""

from __future__ import annotations

import pytest

from o3d_schrodinger.discretization import opencl
from o3d_schrodinger.errors import BackendFallbackWarning, InvalidMeshError
from o3d_schrodinger.retrieval.measuring.realbench import run_benchmark

import subprocess

from conftest import ROOT
from shape_folders import cli_command, cli_env, write_folder

SMALL = dict(k=10, samples=10, bins=30)


@pytest.fixture
def folder(tmp_path):
    write_folder(tmp_path / "f", 2)                  # 642-vertex shapes
    return tmp_path / "f"


@pytest.mark.parametrize("workers", [1, 2])
def test_a_decimated_copy_below_k_plus_2_names_the_file_and_the_copy(folder, workers):
    paths = sorted(folder.glob("*.ply"))
    with pytest.raises(InvalidMeshError, match=r"shape0[01]\.ply \(its copy decimated to 0\.05 of "
                                               r"the triangles: --decimate keeps more\): mesh has "
                                               r"\d+ usable vertices, at least 62"):
        run_benchmark(paths, ["a", "b"], dict(SMALL, k=60), workers=workers, decimate=0.05,
                      points=500)


def test_the_opencl_fallback_is_not_hidden(folder, monkeypatch):
    monkeypatch.setenv("O3DS_DISABLE_OPENCL", "1")
    opencl.reset()
    try:
        with pytest.warns(BackendFallbackWarning, match="O3DS_DISABLE_OPENCL"):
            run_benchmark(sorted(folder.glob("*.ply")), ["a", "b"], SMALL, workers=1,
                          points=500)
    finally:
        opencl.reset()


def test_the_command_prints_the_fallback_once(folder):
    r = subprocess.run(cli_command("evaluate", folder, "--baselines", "--k", "10",
                                   "--cloud-points", "500", "--workers", "2"),
                       capture_output=True, text=True, timeout=600, cwd=str(ROOT),
                       env=dict(cli_env(), O3DS_DISABLE_OPENCL="1"))
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("warning: OpenCL unusable") == 1, r.stderr
