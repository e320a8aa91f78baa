"""Benchmark (not a test): one describe of a mesh with a million vertices, its time and peak memory.

The mesh is a textured torus of ``--radial`` x ``--tubular`` vertices (default 1000 x 1000), its
grid jittered so that the triangulation is irregular, painted with a smooth stripe pattern. The
describe runs in a child process, so the peak resident memory (``ru_maxrss`` of the child) is
the describe's own, interpreter and libraries included. Target: within 8 GiB.

Run::

    python benchmarks/bench_large.py [--radial 1000] [--tubular 1000] [--k 100]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys, time
sys.path.insert(0, {root!r})
import numpy as np
import open3d as o3d
from o3d_schrodinger import describe

radial, tubular, k = {radial}, {tubular}, {k}
mesh = o3d.geometry.TriangleMesh.create_torus(torus_radius=1.0, tube_radius=0.4,
                                              radial_resolution=radial,
                                              tubular_resolution=tubular)
v = np.asarray(mesh.vertices)
rng = np.random.default_rng(0)
h = 2 * np.pi * 0.4 / tubular
v += 0.15 * h * rng.standard_normal(v.shape)  # an irregular triangulation
mesh.vertices = o3d.utility.Vector3dVector(v)
stripes = 0.5 + 0.5 * np.sin(9.0 * np.arctan2(v[:, 1], v[:, 0]) + 4.0 * v[:, 2])
mesh.vertex_colors = o3d.utility.Vector3dVector(np.stack([stripes, 0.3 + 0.4 * stripes,
                                                          1.0 - stripes], axis=1))
start = time.perf_counter()
desc = describe(mesh, k=k)
total = time.perf_counter() - start
print(json.dumps({{"vertices": len(v), "triangles": len(mesh.triangles), "seconds": total,
                  "timings": desc.timings, "lambda_k": float(desc.eigenvalues[-1]),
                  "factor": desc.params.get("factorisation")}}))
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--radial", type=int, default=1000)
    ap.add_argument("--tubular", type=int, default=1000)
    ap.add_argument("--k", type=int, default=100)
    args = ap.parse_args(argv)
    code = CHILD.format(root=str(ROOT), radial=args.radial, tubular=args.tubular, k=args.k)
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    wall = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2 ** 20  # KiB -> GiB
    if proc.returncode != 0:
        print(proc.stderr[-3000:])
        return 1
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"| vertices | triangles | describe, s | whole process, s | peak memory, GiB | stages, s |")
    print("|---:|---:|---:|---:|---:|---|")
    stages = ", ".join(f"{k} {v:.1f}" for k, v in out["timings"].items())
    print(f"| {out['vertices']} | {out['triangles']} | {out['seconds']:.1f} | {wall:.1f} | "
          f"{peak:.2f} | {stages} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
