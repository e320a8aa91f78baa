"""What each part of the ``local`` signature adds: the scans-as-they-come protocol with variants.

For a labelled folder (``labels.csv``), every mesh (optionally decimated first to
``--originals-triangles``, e.g. TOSCA's 50k-vertex meshes to 8k vertices) and its perturbed
copies (``o3d_schrodinger.retrieval.measuring.perturb``, the magnitudes as flags) are described
once with the texture potential (one eigen-solve each, kept in ``--cache``, so variants and
reruns cost only their distances). Then the ``local`` signature is rebuilt from the stored
eigenpairs in each variant and scored as ``evaluate --perturb`` scores it (rank 1 of its own
original among the originals, mAP), beside the spectrum (the same eigen-solve), D2 and RGB
(6,000 area-weighted samples, as the benchmark's baselines), and the category protocol
(nearest original of the same class)::

    python benchmarks/scans_as_they_come.py ../shared/data/real_dev --cache /tmp/sac-real
    python benchmarks/scans_as_they_come.py ../shared/data/tosca_textured \\
        --originals-triangles 16000 --cache /tmp/sac-tosca --variants local geometry
    python benchmarks/scans_as_they_come.py ../shared/data/real_dev --cache /tmp/sac-real \\
        --cut 0.5 --noise 0.01 --perturbations cut noise cut+noise+relit

Variants (``--variants``): ``local`` (as the product computes it, identity weights),
``category`` (its category weights: geometry only), ``colour`` (colour only), ``raw-colour``
(the colours as they are instead of their pooled ranks), ``no-shift`` (one time window, no
log-time shift), ``full`` (a balanced transport of all the mass instead of half), and
``no-shift-category``, ``full-category`` (the same with the category weights: the geometry
alone, which the colour does not hide).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

VARIANTS = ("local", "category", "colour", "raw-colour", "no-shift", "full",
            "no-shift-category", "full-category")


def _original(path, triangles):
    from o3d_schrodinger.io.mesh import as_mesh
    from o3d_schrodinger.io.meshfile import mesh_from_arrays

    md = as_mesh(path, warn=False, min_component=0.0)
    if triangles and len(md.triangles) > triangles:
        m = mesh_from_arrays(md.vertices, md.triangles, md.colors)
        m = m.simplify_quadric_decimation(target_number_of_triangles=int(triangles))
        m.remove_unreferenced_vertices()
        return (np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64),
                np.clip(np.asarray(m.vertex_colors, dtype=np.float64), 0, 1))
    return md.vertices, md.triangles, md.colors


def describe_copy(job):
    """Describe one copy (cached): eigenpairs of the texture potential, mass, points, colours,
    sources, the spectrum signature and the baselines."""
    path, copy, triangles, magnitudes, seed, out = job
    if os.path.exists(out):
        return out
    from o3d_schrodinger.io.cloud import Points
    from o3d_schrodinger.pipeline import describe_discretization, discretize, resolve_options
    from o3d_schrodinger.retrieval.measuring.baselines import baseline_descriptors
    from o3d_schrodinger.retrieval.measuring.perturb import Magnitudes, perturbed_copy

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v, t, c = _original(path, triangles)
        obj = (v, t, c) if copy == "original" else perturbed_copy(
            v, t, c, copy, name=Path(path).name, seed=seed, magnitudes=Magnitudes(**magnitudes))
        options = resolve_options(signature="spectrum", threads=1)
        disc = discretize(Points(obj) if len(obj) == 2 else obj, options.build_options())
        d = describe_discretization(disc, options)
        base = (baseline_descriptors(obj[0], None, obj[1], rng=seed) if len(obj) == 2
                else baseline_descriptors(*obj, rng=seed))
    np.savez(out + ".part.npz", evals=d.eigenvalues, evecs=d.eigenvectors, mass=disc.mass,
             points=disc.points, colors=disc.data.colors, sources=d.samples,
             spectrum=d.signature, d2=base["D2"], rgb=base["RGB"])
    os.replace(out + ".part.npz", out)
    return out


def local_of(z, variant, cells):
    """The local signature of a stored description in a variant (module docstring)."""
    from o3d_schrodinger.signature import local as L

    colors = z["colors"]
    if variant == "raw-colour":
        original = L.pooled_ranks
        L.pooled_ranks = lambda c, m: np.asarray(c, dtype=np.float64)
        try:
            return L.local_signature(z["evals"], z["evecs"], z["mass"], z["points"],
                                     z["sources"], colors, cells_count=cells)
        finally:
            L.pooled_ranks = original
    return L.local_signature(z["evals"], z["evecs"], z["mass"], z["points"], z["sources"],
                             colors, cells_count=cells)


def local_distances(variant, Q, B, *, same=False):
    """Distances of the variant: rows of ``Q`` to rows of ``B`` (``same``: the symmetric
    matrix of ``B``)."""
    from o3d_schrodinger.signature import local as L

    weights = ("category" if variant.endswith("category")
               else {"colour": {"colour": 1.0}}.get(variant))
    saved = L.SHARED, L.MAX_SHIFT, L._SHIFTS
    if variant.startswith("full"):
        L.SHARED = 1.0
    if variant.startswith("no-shift"):
        L.MAX_SHIFT, L._SHIFTS = 0, (0,)
    try:
        if same:
            return L.local_matrix(B, weights)
        return np.stack([L.local_to_many(q, B, weights) for q in Q])
    finally:
        L.SHARED, L.MAX_SHIFT, L._SHIFTS = saved


def identity(D):
    n = len(D)
    own = D[np.arange(n), np.arange(n)]
    rank = 1 + np.sum(D < own[:, None], axis=1)
    return int(np.sum(np.argmin(D, axis=1) == np.arange(n))), float(np.mean(1.0 / rank))


def category(D, labels):
    D = D.copy()
    np.fill_diagonal(D, np.inf)
    lab = np.asarray(labels)
    return int(np.sum(lab[np.argmin(D, axis=1)] == lab))


def main(argv=None):
    from o3d_schrodinger.retrieval.measuring.perturb import MAGNITUDES, PERTURBATIONS

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("folder", type=Path)
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--originals-triangles", type=int, default=0)
    p.add_argument("--perturbations", nargs="+", default=list(PERTURBATIONS),
                   choices=PERTURBATIONS)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    p.add_argument("--cut", type=float, default=MAGNITUDES.cut)
    p.add_argument("--noise", type=float, default=MAGNITUDES.noise)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    with open(a.folder / "labels.csv", newline="") as fh:
        rows = sorted((r["file"], r["class"]) for r in csv.DictReader(fh))
    files, labels = [a.folder / r[0] for r in rows], [r[1] for r in rows]
    magnitudes = dict(MAGNITUDES.as_dict(), cut=a.cut, noise=a.noise)
    tag = hashlib.sha1(json.dumps(magnitudes, sort_keys=True).encode()).hexdigest()[:8]
    a.cache.mkdir(parents=True, exist_ok=True)
    jobs, where = [], {}
    for f in files:
        for copy in ("original", *a.perturbations):
            mtag = "" if copy == "original" else f"-{tag}"
            out = str(a.cache / f"{f.stem}-{a.originals_triangles}-s{a.seed}{mtag}__{copy}.npz")
            where[(f.name, copy)] = out
            jobs.append((str(f), copy, a.originals_triangles, magnitudes, a.seed, out))
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        for _ in pool.map(describe_copy, jobs):
            pass
    described = time.perf_counter() - start
    load = {k: dict(np.load(v, allow_pickle=False)) for k, v in where.items()}
    cells = len(load[(files[0].name, "original")]["sources"])
    doc = {"files": [f.name for f in files], "magnitudes": magnitudes, "scores": {}}
    methods = {f"local: {v}": v for v in a.variants}
    methods.update({"spectrum": "spectrum", "D2": "d2", "RGB": "rgb"})
    header = "| method | category | " + " | ".join(a.perturbations) + " |"
    print(f"{a.folder}: {len(files)} meshes; magnitudes {magnitudes}; described in "
          f"{described:.0f} s\n{header}\n|---|" + "---:|" * (1 + len(a.perturbations)))
    for name, m in methods.items():
        t0 = time.perf_counter()

        def stack(copy):
            if name.startswith("local"):
                return np.stack([local_of(load[(f.name, copy)], m, cells) for f in files])
            return np.stack([load[(f.name, copy)][m] for f in files])

        def dist(Q, B, same=False):
            if name.startswith("local"):
                return local_distances(m, Q, B, same=same)
            if m == "spectrum":
                return np.linalg.norm(Q[:, None] - B[None], axis=2)
            return np.abs(Q[:, None] - B[None]).sum(axis=2)

        B = stack("original")
        scores = {"category": category(dist(B, B, same=True), labels)}
        for copy in a.perturbations:
            scores[copy] = identity(dist(stack(copy), B))
        doc["scores"][name] = scores
        n = len(files)
        cells_text = " | ".join(f"{scores[c][0]}/{n} ({scores[c][1]:.2f})" for c in a.perturbations)
        print(f"| {name} | {scores['category']}/{n} | {cells_text} |", flush=True)
        doc["scores"][name]["seconds"] = time.perf_counter() - t0
    if a.json:
        a.json.write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
