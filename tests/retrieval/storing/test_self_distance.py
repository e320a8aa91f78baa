"""What a query's distance to its own indexed file is: exactly 0 on one installation and BLAS
kernel whatever the thread counts (test_index_faults.py), rounding under another OpenBLAS
kernel (OPENBLAS_CORETYPE): about 1e-12, ranked first by many orders of magnitude."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from shape_folders import cli_env, write_folder


@pytest.mark.slow
def test_under_another_blas_kernel_the_self_distance_is_rounding(tmp_path):
    folder = tmp_path / "f"
    write_folder(folder, 3)
    db = tmp_path / "i.sqlite"
    env = cli_env()
    r = subprocess.run([sys.executable, "-m", "o3d_schrodinger", "index", str(folder), "--db",
                        str(db), "--workers", "2", "--k", "20"], env=env, capture_output=True,
                       text=True, timeout=600, cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "o3d_schrodinger", "query",
                        str(folder / "shape01.ply"), "--db", str(db), "--json"],
                       env={**env, "OPENBLAS_CORETYPE": "Sandybridge"}, capture_output=True,
                       text=True, timeout=600, cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    first, second = json.loads(r.stdout)["results"][:2]
    assert first["file"].endswith("shape01.ply")
    assert first["distance"] <= 1e-9 * second["distance"]     # measured: 0 to 1e-12
