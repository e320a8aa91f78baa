"""Retrieval on sets that break shared triangulations and shared paint, beside simple baselines.

Builds, procedurally from a labelled textured collection (by default the textured TOSCA beside
the checkout; nothing is written into the repository):

* ``full``: the collection as it is (every shape of a class shares triangulation and paint);
* ``mixres`` (a): every shape decimated to its own random vertex count in 2k-20k;
* ``patterns`` (b): each class a *kind* of pattern in one two-colour palette, a fresh random
  instance per shape (full-resolution geometry);
* ``twins`` (c): the ``patterns`` set plus the 20 michael poses painted with a second kind,
  as a class of their own: the same geometries in two classes that only texture separates;
* ``scanlike``: every shape at its own resolution (as ``mixres``) with holes, floating
  fragments, vertex jitter and colour noise (:func:`o3d_schrodinger.retrieval.measuring.fairsets.scan_like`);
* ``sumner-twins``: the 52 Sumner-Popovic poses (``--sumner``, default the folder beside the
  checkout), each class painted in two ways, each way a class of its own (10 classes, 104
  meshes: :func:`o3d_schrodinger.retrieval.measuring.fairsets.twin_set`; one paint job per class and way,
  carried to every pose by vertex index); ``sumner-twins-fresh``: the same with a fresh
  instance of the pattern kind on every pose (harder: the paint varies within a class too).

For each set and each potential (``none``, ``log-gradient``) it computes ``signature="both"``
once and scores the histogram, the spectrum and both, and ``signature="parts"`` once, scored
with the weights of every task (``category``, ``articulated``, ``texture``); beside them D2 shape distributions, RGB histograms
of surface samples and, where ``lapy`` is installed, LaPy's ShapeDNA (FEM, 50 eigenvalues,
area-normalised and reweighted, Euclidean). Prints one table per set and writes JSON with
``--json``::

    python benchmarks/fair_benchmark.py --workers 2 --json fair.json
    python benchmarks/fair_benchmark.py --sets mixres --operator belkin
    python benchmarks/fair_benchmark.py --sets sumner-twins sumner-twins-fresh
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the checkout's package, not an installed copy
DEFAULT_DATA = Path(os.environ.get("O3DS_TOSCA_DIR", ROOT.parent / "shared" / "data" / "tosca_textured"))
DEFAULT_SUMNER = ROOT.parent / "shared" / "data" / "sumner_poses"
SETS = ("full", "mixres", "patterns", "twins", "scanlike", "sumner-twins", "sumner-twins-fresh")
TOSCA_SETS = SETS[:5]
#: Pattern kind of each TOSCA class, and the second kind of the twin class.
KINDS = {"cat": "spots", "centaur": "stripes-x", "david": "checks", "dog": "rings",
         "horse": "stripes-z", "michael": "waves", "victoria": "blotches", "wolf": "stripes-y"}
TWIN_CLASS, TWIN_KIND = "michael", "spots"


def load_labels(folder: Path):
    import csv

    with open(folder / "labels.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return [(folder / r["file"], r["class"]) for r in rows]


def build_sumner_twins(folder: Path, shared: bool = True, seed: int = 0):
    """The Sumner-Popovic twin set (module docstring)."""
    from o3d_schrodinger.io.formats import read_mesh_arrays
    from o3d_schrodinger.retrieval.measuring.fairsets import SUMNER_TWIN_KINDS, twin_set

    shapes = []
    for path, cls in load_labels(folder):
        v, t, _ = read_mesh_arrays(path)
        shapes.append((path.stem, cls, np.asarray(v, dtype=np.float64), np.asarray(t)))
    return twin_set(shapes, SUMNER_TWIN_KINDS, shared=shared, rng=seed)


def build_shapes(folder: Path, which: str, seed: int = 0, max_vertices: int | None = None,
                 sumner: Path = DEFAULT_SUMNER):
    """``[(name, class, (vertices, triangles, colors))]`` of the set ``which`` (every mesh first
    decimated to at most ``max_vertices``, for quick parameter studies)."""
    import open3d as o3d

    from o3d_schrodinger.retrieval.measuring.fairsets import (decimate, mixed_resolution_counts,
                                                    paint_pattern, scan_like)

    if which.startswith("sumner-twins"):
        return build_sumner_twins(sumner, shared=which == "sumner-twins", seed=seed)
    entries = load_labels(folder)
    rng = np.random.default_rng(seed)
    counts = mixed_resolution_counts(len(entries), rng=rng)
    out = []
    for i, (path, cls) in enumerate(entries):
        mesh = o3d.io.read_triangle_mesh(str(path))
        if max_vertices:
            mesh = decimate(mesh, max_vertices)
        if which in ("mixres", "scanlike"):
            mesh = decimate(mesh, int(counts[i]))
        v = np.asarray(mesh.vertices).copy()
        t = np.asarray(mesh.triangles).copy()
        c = np.asarray(mesh.vertex_colors).copy()
        if which in ("patterns", "twins"):
            c = paint_pattern(v, t, KINDS[cls], rng=rng)
        if which == "scanlike":
            v, t, c = scan_like(v, t, c, rng=rng)
        out.append((path.stem, cls, (v, t, c)))
        if which == "twins" and cls == TWIN_CLASS:
            out.append((path.stem + "-b", cls + "-b", (v, t, paint_pattern(v, t, TWIN_KIND, rng=rng))))
    return out


def _describe(args):
    """``(name, {"both": signature, "parts": signature}, seconds)`` of one shape."""
    name, arrays, params = args
    from threadpoolctl import threadpool_limits

    from o3d_schrodinger.pipeline import describe_each

    start = time.perf_counter()
    sets = [dict(params, signature=kind, keep_eigenvectors=False) for kind in ("both", "parts")]
    with threadpool_limits(limits=1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = {}
        for opts, (d, _) in zip(sets, describe_each(arrays, sets)):
            if isinstance(d, Exception):
                raise d
            out[opts["signature"]] = d.signature
    return name, out, time.perf_counter() - start


def _baselines(args):
    name, (v, t, c) = args
    from o3d_schrodinger.retrieval.measuring.baselines import d2_histogram, rgb_histogram

    return name, d2_histogram(v, t), rgb_histogram(v, t, c)


def _shapedna(args):
    name, (v, t, _) = args
    try:
        from lapy import Solver, TriaMesh
    except ImportError:
        return name, None
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        mesh = TriaMesh(v, t)
        evals, _ = Solver(mesh, lump=False).eigs(k=50)
    area = mesh.area()
    return name, evals * area / np.arange(1, 51)


def score(D, labels):
    from o3d_schrodinger.retrieval.measuring.metrics import retrieval_metrics

    m = retrieval_metrics(D, labels)
    return {k: m[k] for k in ("nearest_correct", "second_nearest_correct", "mean_within",
                               "mean_between", "first_tier", "second_tier", "dcg", "map")}


def run_set(folder, which, params, workers, shapedna=True, max_vertices=None,
            potentials=("none", "log-gradient"), baselines=True, sumner=DEFAULT_SUMNER,
            keep=None):
    from o3d_schrodinger.retrieval.measuring.baselines import l1_matrix
    from o3d_schrodinger.retrieval.measuring.metrics import signature_distance_matrix

    shapes = build_shapes(folder, which, max_vertices=max_vertices, sumner=sumner)
    names = [s[0] for s in shapes]
    labels = [s[1] for s in shapes]
    results = {}
    with cf.ProcessPoolExecutor(max_workers=workers) as pool:
        for pot in potentials:
            start = time.perf_counter()
            sigs = {n: s for n, s, _ in pool.map(
                _describe, [(n, a, {**params, "potential": pot}) for n, _, a in shapes])}
            wall = time.perf_counter() - start
            H = np.array([sigs[n]["both"] for n in names])
            P = np.array([sigs[n]["parts"] for n in names])
            if keep is not None:
                keep[pot] = {"names": names, "labels": labels, "both": H, "parts": P}
            bins = int(params.get("bins", 120))
            # the parts of the "both" signature, each by its own kind's distance
            for kind, part in (("histogram", H[:, :bins]), ("spectrum", H[:, bins:]),
                               ("both", H)):
                D = signature_distance_matrix(part, kind=kind, bins=bins)
                results[f"{pot}/{kind}"] = {**score(D, labels), "wall_s": wall}
            from o3d_schrodinger.signature.parts import WEIGHTS

            for weights in WEIGHTS:
                D = signature_distance_matrix(P, kind="parts", weights=weights)
                results[f"{pot}/parts ({weights})"] = {**score(D, labels), "wall_s": wall}
        if baselines:
            base = list(pool.map(_baselines, [(n, a) for n, _, a in shapes]))
            d2 = np.array([b[1] for b in base])
            rgb = np.array([b[2] for b in base])
            results["D2"] = score(l1_matrix(d2), labels)
            results["RGB"] = score(l1_matrix(rgb), labels)
        if shapedna:
            dna = list(pool.map(_shapedna, [(n, a) for n, _, a in shapes]))
            if all(x[1] is not None for x in dna):
                E = np.array([x[1] for x in dna])
                D = np.linalg.norm(E[:, None, :] - E[None, :, :], axis=2)
                results["ShapeDNA (LaPy)"] = score(D, labels)
    return {"n": len(shapes), "results": results}


def format_set(name, doc):
    n = doc["n"]
    lines = [f"## {name} ({n} shapes)", "",
             "| method | nearest | second | within | between | FT | ST | DCG | mAP |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for key, r in doc["results"].items():
        lines.append(f"| {key} | {r['nearest_correct']}/{n} | {r['second_nearest_correct']}/{n} | "
                     f"{r['mean_within']:.3f} | {r['mean_between']:.3f} | {r['first_tier']:.3f} | "
                     f"{r['second_tier']:.3f} | {r['dcg']:.3f} | {r['map']:.3f} |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, default=DEFAULT_DATA)
    p.add_argument("--sumner", type=Path, default=DEFAULT_SUMNER,
                   help="the Sumner-Popovic poses (labels.csv) for the sumner-twins sets")
    p.add_argument("--save", type=Path, help="also write the signatures (a pickle) here")
    p.add_argument("--sets", nargs="+", choices=SETS, default=list(SETS))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--operator", default="cotangent")
    p.add_argument("--t0", type=float, default=None)
    p.add_argument("--alpha0", type=float, default=None)
    p.add_argument("--texture-scale", type=float, default=None)
    p.add_argument("--smoothing", type=float, default=None)
    p.add_argument("--keep-largest", action="store_true")
    p.add_argument("--no-shapedna", action="store_true")
    p.add_argument("--no-baselines", action="store_true")
    p.add_argument("--max-vertices", type=int, default=None,
                   help="decimate every mesh to at most this many vertices first (quick studies)")
    p.add_argument("--potentials", nargs="+", default=["none", "log-gradient"])
    p.add_argument("--json", type=Path)
    a = p.parse_args(argv)
    if any(w in TOSCA_SETS for w in a.sets) and not (a.data / "labels.csv").is_file():
        print(f"error: no labels.csv in {a.data}", file=sys.stderr)
        return 1
    if any(w.startswith("sumner") for w in a.sets) and not (a.sumner / "labels.csv").is_file():
        print(f"error: no labels.csv in {a.sumner}", file=sys.stderr)
        return 1
    params = {"operator": a.operator}
    for key in ("t0", "alpha0", "smoothing"):
        if getattr(a, key) is not None:
            params[key] = getattr(a, key)
    if a.texture_scale is not None:
        params["texture_scale"] = a.texture_scale
    if a.keep_largest:
        params["keep_largest"] = True
    docs, saved = {}, {}
    for which in a.sets:
        start = time.perf_counter()
        saved[which] = {}
        docs[which] = run_set(a.data, which, params, a.workers,
                              shapedna=not a.no_shapedna and which != "patterns",  # = full
                              max_vertices=a.max_vertices, potentials=a.potentials,
                              baselines=not a.no_baselines, sumner=a.sumner,
                              keep=saved[which])
        print(format_set(which, docs[which]))
        print(f"\n({time.perf_counter() - start:.0f} s)\n", flush=True)
    if a.json:
        a.json.write_text(json.dumps({"params": params, "sets": docs}, indent=1))
    if a.save:
        import pickle

        a.save.write_bytes(pickle.dumps(saved))
    return 0


if __name__ == "__main__":
    sys.exit(main())
