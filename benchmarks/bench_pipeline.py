"""Benchmark (not a test): describe() stage by stage, the eigen-solvers, NumPy vs OpenCL assembly.

On TOSCA ``horse0`` (19k vertices), ``michael0`` (52k) and ``michael0`` subdivided once at the
edge midpoints (210k), one run measures

* each stage of :func:`~o3d_schrodinger.pipeline.describe` (``desc.timings``) and the whole call;
* on the same generalised problem ``(K + M diag(V)) phi = lambda M phi`` (the default cotangent
  operator): scipy ``eigsh`` shift-invert with ``M`` and its defaults and no thread limit, scipy
  ``eigsh`` with one BLAS thread, and the block solver of
  :func:`~o3d_schrodinger.spectral.spectrum.eigenpairs` (CHOLMOD when installed, and SuperLU), with the
  largest eigenvalue difference and eigenspace angle against ARPACK;
* the assembly: topology tables, cotangent stiffness + mass + gradient norm with the NumPy and
  OpenCL backends.

and prints markdown tables. Targets: describe on horse0 >= 5x faster than scipy ``eigsh`` with
default settings and >= 2x faster than ``eigsh`` with one BLAS thread; michael0 describe <= 5 s
on 2 cores; OpenCL assembly >= 3x NumPy at 50k and 200k vertices and >= 30 M triangles/s at 200k.

Run (timings on a shared machine are noisy: the fast paths are best of ``--repeat``, the
assembly, a matter of milliseconds, best of ``--assembly-repeat`` with the median beside it)::

    python benchmarks/bench_pipeline.py [--data DIR] [--repeat 2] [--assembly-repeat 20]
                                        [--scipy-max 60000]
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the checkout's package

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from o3d_schrodinger.spectral.factorization import factor_choice
from o3d_schrodinger.discretization.operators import (cotangent_operator,
                                                      vertex_gradient_norm)
from o3d_schrodinger.pipeline import describe
from o3d_schrodinger.spectral.spectrum import blas_threads, eigenpairs, solver_threads
from o3d_schrodinger.discretization.topology import build_topology

DEFAULT_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "tosca_textured"


def best_of(fn, repeat):
    """Best time of ``repeat`` calls of ``fn``, each from scratch (no factor outlives a describe;
    one describe still reuses its smoothing step's ordering)."""
    times, out = [], None
    for _ in range(max(repeat, 1)):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def load_meshes(data: Path):
    import open3d as o3d

    meshes = {}
    for name in ("horse0", "michael0"):
        path = data / f"{name}.ply"
        if not path.is_file():
            raise SystemExit(f"error: {path} not found (use --data)")
        meshes[name] = o3d.io.read_triangle_mesh(str(path))
    meshes["michael0 x4"] = meshes["michael0"].subdivide_midpoint(1)
    return meshes


def operator_of(desc):
    """The problem describe() solved: ``S = K + M diag(V)`` rebuilt from the repaired mesh, the
    mass, and describe's shift."""
    from o3d_schrodinger.pipeline import SHIFT_UNITS

    md = desc.mesh
    S, M = cotangent_operator(md.vertices, md.triangles, desc.potential, backend="numpy")
    mass = M.diagonal()
    shift = float(desc.potential.min()) - SHIFT_UNITS * desc.params["eigenvalue_unit"]
    return S, mass, shift


def eigenspace_angle(vals, X, Y, mass, rel=1e-3):
    """Largest sine between matching eigenspaces in the ``M`` inner product (clusters within
    ``rel``; last one excluded)."""
    w = np.sqrt(mass)[:, None]
    X, Y = X * w, Y * w
    groups = [[0]]
    for i in range(1, len(vals)):
        if vals[i] - vals[i - 1] > rel * abs(vals[i]):
            groups.append([])
        groups[-1].append(i)
    worst = 0.0
    for c in groups[:-1]:
        worst = max(worst, np.linalg.norm(X[:, c] - Y[:, c] @ (Y[:, c].T @ X[:, c]), 2))
    return worst


def scipy_eigsh(S, mass, k, shift, threads):
    """scipy's shift-invert eigsh of the generalised problem with its defaults (random start,
    ncv, tol=0)."""
    def run():
        vals, vecs = sla.eigsh(S.tocsc(), k=k, M=sp.diags(mass).tocsc(), sigma=shift, which="LM")
        order = np.argsort(vals)
        return vals[order], vecs[:, order]

    if threads is None:
        start = time.perf_counter()
        out = run()
        return time.perf_counter() - start, out
    with blas_threads(threads):
        start = time.perf_counter()
        out = run()
        return time.perf_counter() - start, out


def bench_assembly(mesh, repeat):
    v = np.asarray(mesh.vertices, dtype=np.float64)
    t = np.asarray(mesh.triangles, dtype=np.int32)
    intensity = np.asarray(mesh.vertex_colors, dtype=np.float64) @ np.array([0.299, 0.587, 0.114])
    t_topo, topo = best_of(lambda: build_topology(t, len(v)), repeat)
    out = {"topology": t_topo}
    results = {}
    for backend in ("numpy", "opencl"):
        def operator():  # one triangle pass and one row pass for K and M
            return cotangent_operator(v, t, backend=backend, topology=topo)

        def gradient():  # the texture gradient's two passes (describe takes it of the smoothed I)
            return vertex_gradient_norm(v, t, intensity, backend=backend, topology=topo)

        operator(), gradient()  # warm-up: kernel build, device copies of the topology
        times = []
        for _ in range(max(repeat, 1)):
            start = time.perf_counter()
            results[backend] = operator()
            times.append(time.perf_counter() - start)
        out[backend], out[backend + " median"] = min(times), float(np.median(times))
        out[backend + " gradient"], grad = best_of(gradient, repeat)
        results[backend] = (*results[backend], grad)
    bits = lambda a, b: np.array_equal(np.asarray(a).view(np.int64), np.asarray(b).view(np.int64))  # noqa: E731
    (Ka, ma, ga), (Kb, mb, gb) = results["numpy"], results["opencl"]
    same = bits(Ka.data, Kb.data) and bits(ma, mb) and bits(ga, gb)  # signed zeros too
    out["parity"] = "bit for bit" if same else "DIFFERENT"
    out["triangles"] = len(t)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="textured TOSCA folder")
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=2, help="repeats of the fast paths (best of)")
    ap.add_argument("--assembly-repeat", type=int, default=20,
                    help="runs of each assembly (best of; the median of the OpenCL operator's)")
    ap.add_argument("--assembly-only", action="store_true", help="only the assembly table")
    ap.add_argument("--scipy-max", type=int, default=60000,
                    help="run scipy eigsh only on meshes up to this many vertices")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    warnings.simplefilter("ignore")
    from threadpoolctl import threadpool_info

    blas = [f"{i['internal_api']} {i['num_threads']} threads" for i in threadpool_info()
            if i.get("user_api") == "blas"]
    print(f"BLAS: {', '.join(blas) or 'unknown'}; factorisation: "
          f"{factor_choice('auto', 60000)} at 60k vertices, {factor_choice('auto', 210000)} at "
          f"210k, {factor_choice('auto', 10**6)} at 1M\n")
    eig_rows, desc_rows, asm_rows = [], [], []
    for name, mesh in load_meshes(args.data).items():
        if args.assembly_only:
            asm_rows.append((name, len(mesh.vertices), bench_assembly(mesh, args.assembly_repeat)))
            continue
        repeat = args.repeat if len(mesh.vertices) <= args.scipy_max else 1  # the big one: once
        t_desc, desc = best_of(lambda: describe(mesh, k=args.k), repeat)
        n = len(desc.potential)
        desc_rows.append((name, n, t_desc, dict(desc.timings)))
        S, mass, shift = operator_of(desc)
        t_fast, (vals, vecs) = best_of(lambda: eigenpairs(S, args.k, mass, shift=shift), repeat)
        t_auto, _ = best_of(lambda: eigenpairs(S, args.k, mass, shift=shift,
                                               threads=solver_threads("auto")), repeat)
        t_slu, _ = best_of(lambda: eigenpairs(S, args.k, mass, shift=shift, factor="superlu"), 1)
        row = dict(name=name, n=n, describe=t_desc, fast=t_fast, auto=t_auto, superlu=t_slu)
        if n <= args.scipy_max:
            row["scipy1"], (rv, rx) = scipy_eigsh(S, mass, args.k, shift, 1)
            row["scipy"], _ = scipy_eigsh(S, mass, args.k, shift, None)
            row["eig_err"] = float(np.max(np.abs(vals - rv) / np.maximum(np.abs(rv), 1e-300)))
            row["angle"] = eigenspace_angle(rv, vecs, rx, mass)
        eig_rows.append(row)
        asm_rows.append((name, n, bench_assembly(mesh, args.assembly_repeat)))
        print(f"... {name} done", flush=True)

    if desc_rows:
        print_solver_tables(desc_rows, eig_rows, args.k)
    print_assembly_table(asm_rows)
    return 0


def print_solver_tables(desc_rows, eig_rows, k):
    stages = list(desc_rows[0][3])
    print("\n### describe (potential log-gradient, k = %d), seconds\n" % k)
    print("| mesh | vertices | " + " | ".join(stages) + " | whole describe |")
    print("|---|---:|" + "---:|" * (len(stages) + 1))
    for name, n, total, timings in desc_rows:
        print(f"| {name} | {n} | " + " | ".join(f"{timings.get(s, 0):.3f}" for s in stages)
              + f" | **{total:.2f}** |")

    print("\n### eigen-solve on the same operator, seconds (ratios: scipy time / ours)\n")
    print(f"(describe and 'block, own threads': threads='auto' = {solver_threads('auto')}; "
          "'block solver': one thread)\n")
    print("| mesh | vertices | scipy eigsh defaults | scipy eigsh 1 thread | block solver | "
          "block, own threads | block, SuperLU | describe vs defaults | describe vs 1 thread | "
          "solver vs 1 thread | max rel. eigenvalue diff | max eigenspace sine |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in eig_rows:
        if "scipy" in r:
            print(f"| {r['name']} | {r['n']} | {r['scipy']:.2f} | {r['scipy1']:.2f} | "
                  f"{r['fast']:.2f} | {r['auto']:.2f} | {r['superlu']:.2f} | "
                  f"{r['scipy'] / r['describe']:.1f}x | "
                  f"{r['scipy1'] / r['describe']:.1f}x | {r['scipy1'] / r['fast']:.1f}x | "
                  f"{r['eig_err']:.1e} | {r['angle']:.1e} |")
        else:
            print(f"| {r['name']} | {r['n']} | - | - | {r['fast']:.2f} | {r['auto']:.2f} | "
                  f"{r['superlu']:.2f} | - | - | - | - | - |")



def print_assembly_table(asm_rows):
    print("\n### assembly: cotangent stiffness + mass (CSR ready for scipy), and the texture "
          "gradient's passes, milliseconds\n")
    print("| mesh | vertices | triangles | topology (shared) | NumPy operator | OpenCL operator "
          "(median) | OpenCL gradient | OpenCL / NumPy | incl. topology | OpenCL M triangles/s "
          "(at the median) | OpenCL = NumPy |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for name, n, a in asm_rows:
        tp, tn, to, tm = a["topology"], a["numpy"], a["opencl"], a["opencl median"]
        print(f"| {name} | {n} | {a['triangles']} | {1e3 * tp:.0f} | {1e3 * tn:.0f} | "
              f"{1e3 * to:.1f} ({1e3 * tm:.1f}) | {1e3 * a['opencl gradient']:.1f} | "
              f"{tn / to:.1f}x | {(tp + tn) / (tp + to):.1f}x | {a['triangles'] / to / 1e6:.1f} "
              f"({a['triangles'] / tm / 1e6:.1f}) | {a['parity']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
