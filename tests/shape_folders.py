"""Folders of small textured PLY meshes and a CLI runner, shared by the index and Dask tests."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from conftest import ROOT, icosphere

#: Signature options small enough for tests (about 30 ms a shape).
FAST = ["--k", "20", "--samples", "20", "--signature", "histogram"]


def shape_arrays(i: int):
    """Shape ``i``: a 642-vertex ellipsoid with grey stripes; its axes and stripes depend on ``i``."""
    v, f = icosphere(3)
    axes = np.array([1.0, 1.0 + 0.2 * (i % 4), 1.0 + 0.35 * ((i // 4) % 3)])
    v = v * axes
    coord = v[:, i % 3] / np.abs(v[:, i % 3]).max()
    level = 0.5 + 0.4 * np.sign(np.sin(np.pi * (2 + i % 5) * coord + 0.3))
    return v, f, np.repeat(level[:, None], 3, axis=1)


def shape_class(i: int) -> str:
    return "sphere" if i % 4 == 0 else f"ellipsoid{i % 4}"


def write_shape(path: Path, i: int) -> Path:
    import open3d as o3d

    v, f, c = shape_arrays(i)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    m.vertex_colors = o3d.utility.Vector3dVector(c)
    if not o3d.io.write_triangle_mesh(str(path), m, write_ascii=False):
        raise OSError(f"could not write {path}")
    return path


def write_folder(folder: Path, n: int, *, labels: bool = True) -> list:
    """``n`` shapes ``shape00.ply ...`` in ``folder`` and, with ``labels``, ``labels.csv``."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [write_shape(folder / f"shape{i:02d}.ply", i) for i in range(n)]
    if labels:
        with open(folder / "labels.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["file", "class"])
            w.writerows([p.name, shape_class(i)] for i, p in enumerate(paths))
    return paths


def cli_env() -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


def cli_command(*args) -> list:
    return [sys.executable, "-m", "o3d_schrodinger", *map(str, args)]


def run_cli(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    """``o3d-schrodinger ARGS`` in a fresh interpreter (stdout, stderr as text)."""
    return subprocess.run(cli_command(*args), capture_output=True, text=True, timeout=timeout,
                          env=cli_env(), cwd=str(ROOT))


def rankings(db) -> dict:
    """``{file name: [file names by ascending distance to it]}`` over every shape of the index
    ``db`` (names, not the paths the index keys by, so indexes of copies compare equal)."""
    from o3d_schrodinger.retrieval.storing.index import load_signatures, query

    files, _, H = load_signatures(db)
    # the index's own signatures, made with its parameters
    return {Path(f).name: [Path(r["file"]).name
                           for r in query(db, h, len(files), allow_mismatch=True)]
            for f, h in zip(files, H)}
