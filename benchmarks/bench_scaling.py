"""Benchmark (not a test): describe from 19k to 2.1M vertices against cotangent + scipy's eigsh.

Sizes: TOSCA's horse0 (19k) and michael0 (52k), and a real YCB scan (``ycb16k_pitcher_base``,
8192 vertices) subdivided with Open3D's ``subdivide_loop`` (colours kept) 2, 3 and 4 times
(131k, 524k, 2.1M vertices; written once to ``--work``, default a folder under the system's
temporary directory).

For each mesh, each in a child process of its own (so its peak resident memory is its own):

* **ours**: ``describe(path, keep_eigenvectors=False)``, the default options as the CLI's
  ``describe`` runs them (the ``spectrum`` signature, no eigenvectors kept, so the eigen-solve
  computes the eigenvalues only; ``--with-eigenvectors``: Python's default, which keeps them),
  timed in-process from the call to its return (the file read, checks, operator, smoothing and
  gradient, potential, eigen-solve and signature; not the interpreter's start or the imports),
  its stage times, the child's peak RSS (``ru_maxrss``) and ``memory.estimate`` beside it;
* **baseline**: the cotangent stiffness and lumped mass (this package's assembly) and
  ``scipy.sparse.linalg.eigsh(K, k=100, M, sigma=-1e-8)`` with one BLAS thread, timed from the
  mesh file's read to ``eigsh``'s return, and its peak RSS;
* **agreement**: in the baseline's child, this package's ``eigenpairs`` on the same ``K, M``
  (eigenvalues only, as describe runs it; with ``--with-eigenvectors`` the full solve): the
  largest relative difference of the 100 eigenvalues against ``eigsh``'s.

``--cli`` also runs the whole process ``python -m o3d_schrodinger describe MESH -o OUT.npz``
under ``/usr/bin/time -v`` (its wall time and maximum resident set size: the interpreter's
start, the imports, OpenCL's start and the ``.npz`` written included).

``--memory GIB`` runs ours with ``O3DS_MEMORY=GIB`` (a machine with that much memory: where
the default eigen-solve does not fit, describe runs the eigenvalues in a smaller window,
``memory.plan``; the window is printed beside the estimate).

``--old PATH`` runs the same describe child from another checkout (``PYTHONPATH=PATH``) right
after ours, for old against new on the same machine in the same run. Timings on a shared machine
swing: compare only within one run.

Run::

    python benchmarks/bench_scaling.py [--sizes 19k 52k 131k 524k 2m] [--baseline-max 600000]
        [--old ../old-checkout] [--memory 4] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "data"
SIZES = {"19k": ("tosca", "horse0.ply", 0), "52k": ("tosca", "michael0.ply", 0),
         "131k": ("scan", "ycb16k_pitcher_base.ply", 2), "524k": ("scan", "ycb16k_pitcher_base.ply", 3),
         "2m": ("scan", "ycb16k_pitcher_base.ply", 4)}

OURS = r"""
import json, resource, sys, time
sys.path.insert(0, {root!r})
from o3d_schrodinger.pipeline import describe
start = time.perf_counter()
desc = describe({path!r}, k={k}{keep})
seconds = time.perf_counter() - start
n = desc.params["n_vertices"]
window = None
try:
    from o3d_schrodinger import memory
    fit = None
    if hasattr(memory, "plan") and memory.available():  # the configuration describe ran
        fit = memory.plan(n, {k}, memory.HEADROOM * memory.available(), vectors={vectors})
    fit = fit or memory.estimate(n, {k}, vectors={vectors})
    est, window = fit["total"] / 2 ** 30, fit.get("window")
except TypeError:  # an older checkout
    est = None
print(json.dumps({{"seconds": seconds, "timings": desc.timings, "n": n, "window": window,
                  "factor": desc.params.get("factorisation"), "estimate_gib": est,
                  "eigenvalues": [float(x) for x in desc.eigenvalues],
                  "peak_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20}}))
"""

BASELINE = r"""
import json, resource, sys, time
sys.path.insert(0, {root!r})
import numpy as np, scipy.sparse as sp, scipy.sparse.linalg as sla
import open3d as o3d
from threadpoolctl import threadpool_limits
from o3d_schrodinger.discretization.operators import cotangent_laplacian
with threadpool_limits(1):
    start = time.perf_counter()
    mesh = o3d.io.read_triangle_mesh({path!r})
    K, M = cotangent_laplacian(np.asarray(mesh.vertices), np.asarray(mesh.triangles),
                               backend="numpy")
    vals = sla.eigsh(K.tocsc(), k={k}, M=M.tocsc(), sigma=-1e-8, which="LM")[0]
    seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20
vals = np.sort(vals)
from o3d_schrodinger.spectral.spectrum import eigenpairs
start = time.perf_counter()
from o3d_schrodinger.spectral.spectrum import solver_threads
ours = eigenpairs(K, {k}, M, threads=solver_threads("auto"), vectors={vectors})[0]
ours_seconds = time.perf_counter() - start
top = float(np.abs(vals).max())
rel = np.abs(ours - vals) / np.maximum(np.abs(vals), 1e-12 * top)
print(json.dumps({{"seconds": seconds, "peak_gib": peak, "ours_same_problem": ours_seconds,
                  "max_rel_diff": float(rel[1:].max()),
                  "lambda1_abs_diff": float(abs(ours[0] - vals[0]) / top)}}))
"""


def mesh_path(size: str, work: Path, data: Path) -> Path:
    kind, name, times = SIZES[size]
    if kind == "tosca":
        return data / "tosca_textured" / name
    src = data / "real_dev" / name
    out = work / f"{Path(name).stem}_loop{times}.ply"
    if not out.exists():
        import open3d as o3d

        mesh = o3d.io.read_triangle_mesh(str(src))
        sub = mesh.subdivide_loop(number_of_iterations=times)
        tmp = out.with_suffix(".tmp.ply")
        o3d.io.write_triangle_mesh(str(tmp), sub, write_ascii=False)
        os.replace(tmp, out)
    return out


def whole_process(path: Path, work: Path, root: Path) -> dict | None:
    """``/usr/bin/time -v python -m o3d_schrodinger describe`` of ``path``: wall s, peak GiB."""
    out = work / "cli-out.npz"
    env = dict(os.environ, PYTHONPATH=str(root))
    proc = subprocess.run(["/usr/bin/time", "-v", sys.executable, "-m", "o3d_schrodinger",
                           "describe", str(path), "-o", str(out)], capture_output=True, text=True,
                          env=env, timeout=3600)
    if proc.returncode != 0:
        print(proc.stderr[-2000:], file=sys.stderr)
        return None
    wall = peak = None
    for line in proc.stderr.splitlines():
        line = line.strip()
        if line.startswith("Elapsed (wall clock) time"):
            parts = [float(x) for x in line.rsplit(" ", 1)[1].split(":")]
            wall = sum(x * 60 ** i for i, x in enumerate(reversed(parts)))
        elif line.startswith("Maximum resident set size"):
            peak = int(line.rsplit(" ", 1)[1]) / 2 ** 20
    return {"seconds": wall, "peak_gib": peak}


def child(code: str, env=None, timeout=3600) -> dict | None:
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=timeout)
    if proc.returncode != 0:
        print(proc.stderr[-2000:], file=sys.stderr)
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="+", default=list(SIZES), choices=list(SIZES))
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--data", type=Path, default=DATA, help="folder holding tosca_textured/ and real_dev/")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "o3ds-bench-scaling",
                    help="where the subdivided meshes are written (once)")
    ap.add_argument("--baseline-max", type=int, default=600_000,
                    help="run the eigsh baseline up to this many vertices")
    ap.add_argument("--old", type=Path, help="another checkout whose describe runs beside ours")
    ap.add_argument("--cli", action="store_true",
                    help="also time the whole describe command with /usr/bin/time -v")
    ap.add_argument("--with-eigenvectors", action="store_true",
                    help="describe as Python's default does (keep_eigenvectors=True)")
    ap.add_argument("--memory", type=float,
                    help="O3DS_MEMORY (GiB) for our describe: the memory it may plan with")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args(argv)
    args.work.mkdir(parents=True, exist_ok=True)
    vectors = bool(args.with_eigenvectors)
    keep = "" if vectors else ", keep_eigenvectors=False"
    rows = []
    for size in args.sizes:
        path = mesh_path(size, args.work, args.data)
        row = {"size": size, "mesh": path.name}
        ours_env = None if args.memory is None else dict(os.environ, O3DS_MEMORY=str(args.memory))
        row["ours"] = child(OURS.format(root=str(ROOT), path=str(path), k=args.k, keep=keep,
                                        vectors=vectors), env=ours_env)
        if args.old is not None:
            env = dict(os.environ, PYTHONPATH=str(args.old.resolve()))
            row["old"] = child(OURS.format(root=str(args.old.resolve()), path=str(path), k=args.k,
                                           keep=keep, vectors=vectors), env=env)
        if args.cli:
            row["cli"] = whole_process(path, args.work, ROOT)
        n = (row["ours"] or {}).get("n", 0)
        if n and n <= args.baseline_max:
            row["baseline"] = child(BASELINE.format(root=str(ROOT), path=str(path), k=args.k,
                                                    vectors=vectors))
        rows.append(row)
        print(json.dumps(row_summary(row)), flush=True)
    print()
    print("| vertices | describe, s | stages (eigen / gradient), s | peak RSS, GiB (bytes a vertex; "
          "estimate GiB) | old describe, s | cotan + eigsh, s | eigsh peak, GiB | baseline / ours "
          "| max rel. eigenvalue diff | whole process, s (peak GiB) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for row in rows:
        s = row_summary(row)
        print(f"| {s['n']} | {s['ours_s']} | {s['stages']} | {s['peak']} | {s['old_s']} | "
              f"{s['base_s']} | {s['base_peak']} | {s['ratio']} | {s['agree']} | {s['cli']} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


def row_summary(row):
    o, b, old = row.get("ours") or {}, row.get("baseline") or {}, row.get("old") or {}
    cli = row.get("cli") or {}
    f = lambda x, d=1: "-" if x is None else f"{x:.{d}f}"  # noqa: E731
    t = o.get("timings", {})
    ratio = (b["seconds"] / o["seconds"]) if b and o else None
    agree = "-"
    if old.get("eigenvalues") and o.get("eigenvalues"):
        import numpy as np

        a, c = np.array(o["eigenvalues"]), np.array(old["eigenvalues"])
        agree_old = float((np.abs(a - c) / np.maximum(np.abs(c), 1e-12 * np.abs(c).max()))[1:].max())
    else:
        agree_old = None
    if b:
        agree = f"{b['max_rel_diff']:.1e}"
    return {"n": o.get("n", "-"), "ours_s": f(o.get("seconds")),
            "stages": f"{f(t.get('eigen'))} / {f(t.get('gradient'))}",
            "peak": (f"{f(o.get('peak_gib'), 2)} ({o['peak_gib'] * 2 ** 30 / o['n']:.0f} B; "
                     f"{f(o.get('estimate_gib'), 2)}"
                     + (f"; window {o['window']}" if o.get("window") else "") + ")")
            if o.get("peak_gib") else "-",
            "old_s": f(old.get("seconds")), "base_s": f(b.get("seconds")),
            "base_peak": f(b.get("peak_gib"), 2), "ratio": "-" if ratio is None else f"{ratio:.1f}x",
            "agree": agree, "old_vs_new_eigenvalues": agree_old, "factor": o.get("factor"),
            "cli": "-" if not cli else f"{f(cli.get('seconds'))} ({f(cli.get('peak_gib'), 2)})"}


if __name__ == "__main__":
    raise SystemExit(main())
