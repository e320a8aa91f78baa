"""Benchmark (not a test): our eigen-solver against the peers on the same generalised problem.

Rows, all in this one process and session, one BLAS thread, best of ``--repeat``:

* **a** ``describe`` of the mesh (whole signature; its eigen-solve on ``K + M diag(V)``), and our
  solver alone on the V = 0 cotangent problem ``K phi = lambda M phi``;
* **b** LaPy's FEM ``Solver(mesh).eigs(k)`` with its defaults (consistent mass, SuperLU, ARPACK),
  and our solver on LaPy's lumped-mass problem ``Solver(mesh, lump=True)`` against LaPy's own
  ``eigs`` of that same problem;
* **c** robust-laplacian's ``mesh_laplacian`` + scipy ``eigsh(L, k, M, sigma)`` (ARPACK shift-invert,
  ``tol=0``), against our solver on the same ``L`` and ``M``.

Equal accuracy is checked where the problem is the same (b lumped, c): the largest relative
eigenvalue difference and the largest sine between matching eigenspaces (clusters within 1e-6
relative; the last cluster, which a solver may cut, is left out). The table gives seconds and
the ratio peer / ours.

The rows above run our solver with one thread, as the peers; a second table gives our describe
and solver with ``threads="auto"`` (their own threads share the basis products; OpenBLAS stays
at one thread) and checks that the eigenpairs are the same bit for bit.

The third mesh is ``michael0`` subdivided at its edge midpoints (210k vertices). Also measured: a
batch of describes as 1 worker x 2 solver threads against 2 workers x 1 thread.

Needs the peers, which the ``bench`` extra installs (``pip install '.[bench]'``: LaPy and
robust-laplacian); without one it says which and exits with status 2. Run::

    python benchmarks/bench_peers.py [--data DIR] [--repeat 3] [--meshes horse0,michael0,michael0x4]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the checkout's package

import numpy as np
import scipy
import scipy.sparse.linalg as sla

from o3d_schrodinger.spectral.factorization import factor_choice
from o3d_schrodinger.discretization.operators import cotangent_operator, triangle_areas
from o3d_schrodinger.pipeline import describe
from o3d_schrodinger.spectral.spectrum import blas_threads, eigenpairs, solver_threads

from bench_pipeline import DEFAULT_DATA, best_of, eigenspace_angle  # noqa: E402 - sibling script


def load_mesh(data: Path, name: str):
    import open3d as o3d

    base = name[:-2] if name.endswith("x4") else name
    path = data / f"{base}.ply"
    if not path.is_file():
        raise SystemExit(f"error: {path} not found (use --data)")
    mesh = o3d.io.read_triangle_mesh(str(path))
    return mesh.subdivide_midpoint(1) if name.endswith("x4") else mesh


def accuracy(vals_a, X, vals_b, Y, mass, rel=1e-6):
    """Largest relative eigenvalue difference and eigenspace sine (lumped ``M`` inner product).

    The zero eigenvalue (V = 0) is compared relative to the first non-zero one."""
    ev = float(np.max(np.abs(vals_a - vals_b) / np.maximum(np.abs(vals_b), abs(vals_b[1]))))
    return ev, eigenspace_angle(vals_b, X, Y, mass, rel=rel)


def arpack(L, M, k, sigma):
    vals, vecs = sla.eigsh(L.tocsc(), k=k, M=M.tocsc(), sigma=sigma, which="LM")
    order = np.argsort(vals)
    return vals[order], vecs[:, order]


def run_mesh(name, mesh, k, repeat):
    import lapy
    import robust_laplacian

    v = np.asarray(mesh.vertices, dtype=np.float64)
    t = np.asarray(mesh.triangles, dtype=np.int64)
    n = len(v)
    area = float(triangle_areas(v, t).sum())
    shift = -0.1 / area  # describe's shift for the cotangent operator (SHIFT_UNITS / area)
    reps = repeat if n <= 60000 else 1
    row = {"name": name, "n": n}
    # a: describe, and our solver on the V = 0 problem
    describe(mesh, k=k)  # warm-up (kernel build)
    row["describe"], desc = best_of(lambda: describe(mesh, k=k, threads=1), reps)
    row["describe_eigen"] = float(desc.timings.get("eigen", np.nan))
    K, mass = cotangent_operator(v, t, backend="numpy")
    row["ours_v0"], _ = best_of(lambda: eigenpairs(K, k, mass=mass, shift=shift), reps)
    # b: LaPy with its defaults, then the lumped problem both ways
    tria = lapy.TriaMesh(v, t.astype(np.int32))

    def lapy_default():
        return lapy.Solver(tria).eigs(k=k)

    row["lapy"], _ = best_of(lapy_default, reps)
    solver = lapy.Solver(tria, lump=True)
    A, B = solver.stiffness.tocsc(), solver.mass.tocsc()
    row["lapy_lumped"], (lv, lx) = best_of(lambda: solver.eigs(k=k), reps)
    b_mass = B.diagonal()
    row["ours_lapy"], (ov, ox) = best_of(lambda: eigenpairs(A, k, mass=b_mass, shift=shift), reps)
    row["acc_b"] = accuracy(ov, ox, lv, lx, b_mass)
    # c: robust-laplacian + eigsh, and ours on the same L, M

    def robust():
        L, M = robust_laplacian.mesh_laplacian(v, t)
        return L, M, arpack(L, M, k, shift)

    row["robust"], (L, M, (rv, rx)) = best_of(robust, reps)
    row["robust_eigsh"], _ = best_of(lambda: arpack(L, M, k, shift), reps)
    m = M.diagonal()
    row["ours_robust"], (ov, ox) = best_of(lambda: eigenpairs(L, k, mass=m, shift=shift), reps)
    row["acc_c"] = accuracy(ov, ox, rv, rx, m)
    # the same with the solver's own threads (threads="auto"): the same eigenpairs bit for bit
    auto = solver_threads("auto")
    row["describe_auto"], _ = best_of(lambda: describe(mesh, k=k, threads=auto), reps)
    row["ours_robust_auto"], (av, ax) = best_of(
        lambda: eigenpairs(L, k, mass=m, shift=shift, threads=auto), reps)
    row["auto_same"] = bool(np.array_equal(av, ov) and np.array_equal(ax, ox))
    return row


def _describe_batch(args):
    path, threads, k = args
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(path)
    start = time.perf_counter()
    describe(mesh, k=k, threads=threads)
    return time.perf_counter() - start


def workers_vs_threads(data, k, count=4):
    """A batch of describes as 1 worker x 2 threads and 2 workers x 1 thread (wall seconds)."""
    paths = [str(p) for p in sorted(data.glob("horse*.ply"))[:count]]
    out = {}
    ctx = mp.get_context("spawn")
    for workers, threads in ((1, 2), (2, 1)):
        with ctx.Pool(workers) as pool:
            pool.map(_describe_batch, [(paths[0], threads, k)] * workers)  # warm-up per worker
            start = time.perf_counter()
            pool.map(_describe_batch, [(p, threads, k) for p in paths])
            out[(workers, threads)] = time.perf_counter() - start
    return out, len(paths)


def versions():
    import lapy
    import open3d
    import robust_laplacian
    from threadpoolctl import threadpool_info

    blas = ", ".join(f"{i['internal_api']} {i.get('version', '')}" for i in threadpool_info()
                     if i.get("user_api") == "blas")
    try:
        import importlib.metadata as md
        rl = md.version("robust-laplacian")
        cs = md.version("cholespy")
    except Exception:  # noqa: BLE001 - versions are informative only
        rl = getattr(robust_laplacian, "__version__", "?")
        cs = "?"
    return (f"Python {platform.python_version()}, NumPy {np.__version__}, SciPy {scipy.__version__}"
            f" ({blas}), Open3D {open3d.__version__}, LaPy {lapy.__version__}, "
            f"robust-laplacian {rl}, cholespy {cs}; factorisation: {factor_choice()}")


def print_rows(rows, repeat, k):
    print(f"### k = {k} eigenpairs, seconds (best of {repeat}; one run above 60k "
          "vertices), one BLAS thread; ratio = peer / ours\n")
    print("| mesh | vertices | a: describe (its eigen-solve) | a: ours on V=0 | "
          "b: LaPy defaults | b: LaPy lumped | ours on LaPy lumped | b ratio (defaults; lumped) "
          "| c: robust-laplacian + eigsh (eigsh alone) | ours on same L, M | c ratio (eigsh alone) "
          "| max eigenvalue diff b; c | max eigenspace sine b; c |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['name']} | {r['n']} | {r['describe']:.2f} ({r['describe_eigen']:.2f}) | "
              f"{r['ours_v0']:.2f} | {r['lapy']:.2f} | {r['lapy_lumped']:.2f} | "
              f"{r['ours_lapy']:.2f} | {r['lapy'] / r['ours_v0']:.1f}x; "
              f"{r['lapy_lumped'] / r['ours_lapy']:.1f}x | {r['robust']:.2f} "
              f"({r['robust_eigsh']:.2f}) | {r['ours_robust']:.2f} | "
              f"{r['robust'] / r['ours_robust']:.1f}x "
              f"({r['robust_eigsh'] / r['ours_robust']:.1f}x) | "
              f"{r['acc_b'][0]:.1e}; {r['acc_c'][0]:.1e} | "
              f"{r['acc_b'][1]:.1e}; {r['acc_c'][1]:.1e} |")
    auto = solver_threads("auto")
    print(f"\n### the same, our solver with its own threads (threads='auto' = {auto} here; "
          "OpenBLAS at one thread, the basis products shared by rows), peers as above\n")
    print("| mesh | describe | ours on robust-laplacian's L, M | c ratio (eigsh alone) "
          "| same eigenpairs as one thread |")
    print("|---|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['name']} | {r['describe_auto']:.2f} | {r['ours_robust_auto']:.2f} | "
              f"{r['robust'] / r['ours_robust_auto']:.1f}x "
              f"({r['robust_eigsh'] / r['ours_robust_auto']:.1f}x) | "
              f"{'bit for bit' if r['auto_same'] else 'DIFFERENT'} |")


#: The peers this benchmark measures: (module, distribution), all in the ``bench`` extra.
PEERS = (("lapy", "lapy"), ("robust_laplacian", "robust-laplacian"))


def missing_peers() -> list:
    """The distributions of :data:`PEERS` that cannot be imported here."""
    import importlib

    missing = []
    for module, dist in PEERS:
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(dist)
    return missing


def main(argv=None):
    missing = missing_peers()
    if missing:
        print(f"bench_peers.py measures against {', '.join(d for _, d in PEERS)}; missing here: "
              f"{', '.join(missing)}. Install them with: pip install '.[bench]' (or pip install "
              f"{' '.join(missing)})", file=sys.stderr)
        return 2
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="textured TOSCA folder")
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3, help="best of this many (1 for > 60k)")
    ap.add_argument("--meshes", default="horse0,michael0,michael0x4",
                    help="comma-separated TOSCA names ('x4': subdivided once); '' for none")
    ap.add_argument("--no-workers", action="store_true", help="skip the workers x threads row")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; load average before: "
          f"{os.getloadavg()[0]:.2f}")
    print(versions(), "\n", flush=True)
    rows = []
    with blas_threads(1):
        for name in filter(None, args.meshes.split(",")):
            rows.append(run_mesh(name, load_mesh(args.data, name), args.k, args.repeat))
            print(f"... {name} done", flush=True)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}\n")
    if rows:
        print_rows(rows, args.repeat, args.k)
    if not args.no_workers:
        out, count = workers_vs_threads(args.data, args.k)
        print(f"\n### {count} describes of the first horses, wall seconds\n")
        print("| 1 worker x 2 threads | 2 workers x 1 thread |")
        print("|---:|---:|")
        print(f"| {out[(1, 2)]:.2f} | {out[(2, 1)]:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
