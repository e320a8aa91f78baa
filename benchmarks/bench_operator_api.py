"""Benchmark (not a test): the public ``o3s.laplacian`` against a plain SciPy cotangent Laplacian.

The mesh: a real scan of the development set (``ycb16k_pitcher_base``, 8,192 vertices)
subdivided with Open3D's ``subdivide_loop`` 3 times (524,288 vertices, 1,048,576 triangles), as
``benchmarks/bench_scaling.py`` makes it, in memory.

In one process, alternating, ``--repeat`` times each (best and median reported):

* **ours**: ``o3s.laplacian(mesh)`` of the Open3D mesh, the public call with its defaults
  (the operator over the vertices given: the input checks, the topology and the assembly);
* **ours (arrays)**: ``o3s.laplacian(vertices, triangles)``;
* **SciPy**: :func:`scipy_cotangent` below, fifteen lines of NumPy and SciPy (cotangent weights
  per triangle, a COO matrix summed into CSR, the diagonal, the lumped mass) on the same arrays;
* with ``--peers``: ``robust_laplacian.mesh_laplacian(v, f, mollify_factor=0)`` and
  ``igl.cotmatrix`` / ``igl.massmatrix`` where installed;
* with ``--variants``: ``o3s.laplacian(mesh, repair=True)`` (describe's checks and repairs)
  and ``backend="numpy"`` (the NumPy twin).

Each result is checked against SciPy's: the largest difference of ``K`` over its largest entry,
and of the mass; ``same`` when both are at most :data:`SAME_RTOL` (``K`` is the same to
rounding; ours sums the same terms in another order). The last line is issue 31's target: the
public call at least 3x faster than SciPy on the same arrays, with the same ``K``.
``--stages`` times the parts of the call one by one (the checks, the direct kernels, the seam
check) and describe's device topology.
``--old PATH`` runs ``o3s.laplacian(mesh)`` of another checkout in a child process, after the
in-process runs (before/after on the same machine in the same run).

Run::

    python benchmarks/bench_operator_api.py [--repeat 7] [--subdivide 3] [--peers]
        [--variants] [--stages] [--old ../old-checkout] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SCAN = ROOT.parent / "shared" / "data" / "real_dev" / "ycb16k_pitcher_base.ply"
#: Largest difference of K (over its largest entry) and of the mass that counts as the same
#: matrices: a few units of round-off.
SAME_RTOL = 1e-12


def scipy_cotangent(v, f):
    """The cotangent stiffness ``K`` and lumped mass ``M`` in plain SciPy: the reference."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cross = np.cross(b - a, c - a)
    twice = np.linalg.norm(cross, axis=1)                   # twice the triangle areas

    def half_cot(p, q, r):                                  # cot(angle at p) / 2
        return np.einsum("ij,ij->i", q - p, r - p) / (2.0 * twice)

    w = np.concatenate([half_cot(c, a, b), half_cot(a, b, c), half_cot(b, c, a)])
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    n = len(v)
    W = sp.coo_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(n, n)).tocsr()
    K = (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()
    mass = np.bincount(f.ravel(), weights=np.repeat(twice / 6.0, 3), minlength=n)
    return K, sp.diags(mass, format="csr")


def make_mesh(subdivide: int):
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(SCAN))
    return mesh.subdivide_loop(subdivide) if subdivide else mesh


def difference(got, ref) -> dict:
    """``K`` and mass of ``got`` against the reference's."""
    K, M = got[0], got[1]
    Kr, Mr = ref
    if K.shape != Kr.shape:
        return {"shape": list(K.shape), "reference_shape": list(Kr.shape)}
    top = float(abs(Kr).max())
    out = {"K_max_rel": float(abs(K - Kr).max()) / top,
           "mass_max_rel": float(np.max(np.abs(M.diagonal() - Mr.diagonal()))
                                 / np.max(Mr.diagonal()))}
    # the same K: the same matrix to rounding (ours sums the same terms in another order)
    out["same"] = bool(out["K_max_rel"] <= SAME_RTOL and out["mass_max_rel"] <= SAME_RTOL)
    return out


def timed(fn):
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def stages(mesh, backend="auto") -> dict:
    """The parts of ``o3s.laplacian(mesh)``, one by one (best of 3 each): the arrays and their
    checks, the operator (on OpenCL straight from the triangles, else the topology's tables and
    the assembly), the seam check on the boundary vertices."""
    from o3d_schrodinger.discretization.cotangent import cotangent_assembly, cotangent_direct
    from o3d_schrodinger.discretization.topology import build_topology, repeated_triangles
    from o3d_schrodinger.io.checks import validate_arrays
    from o3d_schrodinger.io.mesh import count_duplicate_points, given_arrays
    from o3d_schrodinger.pipeline import _check_extent

    def best(fn):
        return min(timed(fn)[0] for _ in range(3))

    def checks():
        g = given_arrays(mesh, colors=False)
        v, t = validate_arrays(g.vertices, g.triangles, copy=False, index_dtype=np.int32)
        _check_extent(v, "")
        return v, t

    v, t = checks()
    out = {"arrays and checks": best(checks)}
    if backend == "opencl":
        boundary = cotangent_direct(v, t).boundary
        out["operator (kernels/direct.cl)"] = best(lambda: cotangent_direct(v, t))
    else:
        topo = build_topology(t, len(v), backend=backend)
        boundary = topo.boundary_vertices
        out["topology"] = best(lambda: build_topology(t, len(v), backend=backend))
        out["repeated triangles"] = best(lambda: repeated_triangles(topo))
        out["assembly"] = best(lambda: cotangent_assembly(v, t, backend=backend, topology=topo))
    out["seam check (boundary vertices)"] = best(lambda: count_duplicate_points(v[boundary]))
    out["device topology (describe's)"] = best(lambda: build_topology(t, len(v), backend=backend))
    return out


_OLD = r"""
import json, sys, time, warnings
sys.path.insert(0, sys.argv[1])
warnings.simplefilter("ignore")
import open3d as o3d
import o3d_schrodinger as o3s
mesh = o3d.io.read_triangle_mesh(sys.argv[2]).subdivide_loop(int(sys.argv[3]))
o3s.laplacian(mesh)
times = []
for _ in range(int(sys.argv[4])):
    start = time.perf_counter(); o3s.laplacian(mesh); times.append(time.perf_counter() - start)
print(json.dumps(times))
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--subdivide", type=int, default=3)
    p.add_argument("--peers", action="store_true")
    p.add_argument("--variants", action="store_true")
    p.add_argument("--stages", action="store_true")
    p.add_argument("--old", type=Path, default=None)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    if not SCAN.is_file():
        print(f"error: no scan at {SCAN}", file=sys.stderr)
        return 1
    warnings.simplefilter("ignore")
    import o3d_schrodinger as o3s
    from o3d_schrodinger.discretization.opencl import resolve_backend

    mesh = make_mesh(a.subdivide)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    runs = {"ours": lambda: o3s.laplacian(mesh),
            "ours (arrays)": lambda: o3s.laplacian(v, f),
            "SciPy": lambda: scipy_cotangent(v, f)}
    if a.peers:
        try:
            import robust_laplacian
            runs["robust-laplacian"] = lambda: robust_laplacian.mesh_laplacian(
                v, f, mollify_factor=0.0)
        except ImportError:
            print("robust-laplacian is not installed: left out", file=sys.stderr)
        try:
            import igl
            runs["igl"] = lambda: (-igl.cotmatrix(v, f), igl.massmatrix(
                v, f, igl.MASSMATRIX_TYPE_BARYCENTRIC))
        except ImportError:
            print("igl is not installed: left out", file=sys.stderr)
    if a.variants:
        runs["ours, repair=True"] = lambda: o3s.laplacian(mesh, repair=True)
        runs["ours, backend='numpy'"] = lambda: o3s.laplacian(mesh, backend="numpy")
    backend = resolve_backend("auto")
    outputs = {name: fn() for name, fn in runs.items()}       # warm-up: kernels, caches
    times = {name: [] for name in runs}
    for _ in range(a.repeat):                                 # alternating: one load for all
        for name, fn in runs.items():
            times[name].append(timed(fn)[0])
    ref = outputs["SciPy"]
    out = {"n": int(len(v)), "m": int(len(f)), "backend": backend, "repeat": a.repeat,
           "cpus": os.cpu_count(), "load": os.getloadavg()[0], "runs": {}}
    for name in runs:
        out["runs"][name] = {"best": min(times[name]), "median": statistics.median(times[name]),
                             "agreement": difference(outputs[name], ref)}
    if a.stages:
        out["stages"] = stages(mesh, backend)
    if a.old:
        child = subprocess.run([sys.executable, "-c", _OLD, str(a.old.resolve()), str(SCAN),
                                str(a.subdivide), str(a.repeat)], capture_output=True, text=True,
                               env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))
        if child.returncode == 0:
            old = json.loads(child.stdout.strip().splitlines()[-1])
            out["runs"]["old checkout"] = {"best": min(old), "median": statistics.median(old)}
        else:
            print(f"--old failed: {child.stderr[-500:]}", file=sys.stderr)
    base = out["runs"]["SciPy"]["best"]
    print(f"{out['n']} vertices, {out['m']} triangles, backend {backend}, best of {a.repeat} "
          f"(load {out['load']:.1f} on {out['cpus']} CPUs)")
    for name, row in out["runs"].items():
        agree = row.get("agreement", {})
        print(f"  {name:24s} best {row['best']:.3f} s  median {row['median']:.3f} s  "
              f"SciPy/this {base / row['best']:.2f}x  "
              + "  ".join(f"{k} {val:.1e}" if isinstance(val, float) else f"{k} {val}"
                          for k, val in agree.items()))
    ours = out["runs"]["ours"]
    out["target"] = {"ratio_best": base / ours["best"],
                     "ratio_median": out["runs"]["SciPy"]["median"] / ours["median"],
                     "same_K": ours["agreement"].get("same", False)}
    print(f"  target: o3s.laplacian(mesh) {out['target']['ratio_best']:.2f}x faster than SciPy "
          f"(best), {out['target']['ratio_median']:.2f}x (median), same K: "
          f"{out['target']['same_K']} (needs >= 3x and the same K)")
    for name, seconds in out.get("stages", {}).items():
        print(f"  stage {name:20s} {seconds:.4f} s")
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
