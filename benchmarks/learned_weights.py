"""Learned part weights (``evaluate --weights learn``) beside the presets, the default signature
and the D2 and RGB baselines, on labelled folders.

For each folder: the ``parts`` signature scored with each preset (``category``, ``articulated``,
``texture``) and with weights learned from the labels, leave-one-out (each query ranked by the
weights fitted without it: :func:`o3d_schrodinger.retrieval.measuring.evaluation.score_signatures`,
the code path of ``evaluate --weights learn``); the default signature (``spectrum``); and the
baselines of the real-scan benchmark (D2 of 20,000 point pairs in 64 bins, RGB 6x6x6 of 6,000
area-weighted samples, L1; :func:`o3d_schrodinger.retrieval.measuring.baselines.baseline_descriptors`).
Signatures come from the signature cache (``--cache``), so a rerun, or a run after
``evaluate`` on the same folder and options, recomputes nothing. Prints nearest in class
(of the scored queries) and mAP per method, the learned weights and the time the
leave-one-out fit took::

    python benchmarks/learned_weights.py ../shared/data/real_dev ../shared/data/tosca_textured
    python benchmarks/learned_weights.py ../shared/data/sumner_poses --potential none
    python benchmarks/learned_weights.py --write-sumner-twins /tmp/sumner-twins
    python benchmarks/learned_weights.py /tmp/sumner-twins --json out.json

``--write-sumner-twins DIR`` writes the Sumner-Popovic twin set of ``fair_benchmark.py``
(52 poses in 5 classes, each class painted in two ways, each way a class: 104 meshes in 10
classes) as PLY files and ``labels.csv`` into ``DIR``, outside the repository.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
DEFAULT_SUMNER = ROOT.parent / "shared" / "data" / "sumner_poses"


def write_sumner_twins(out: Path, sumner: Path = DEFAULT_SUMNER) -> Path:
    """The twin set of ``fair_benchmark.py`` as files (module docstring)."""
    import csv

    import open3d as o3d

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from fair_benchmark import build_sumner_twins

    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, cls, (v, t, c) in build_sumner_twins(sumner):
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v),
                                      o3d.utility.Vector3iVector(np.asarray(t, dtype=np.int32)))
        m.vertex_colors = o3d.utility.Vector3dVector(np.clip(c, 0.0, 1.0))
        if not o3d.io.write_triangle_mesh(str(out / f"{name}.ply"), m, write_ascii=False):
            raise OSError(f"could not write {out / name}.ply")
        rows.append((f"{name}.ply", cls))
    with open(out / "labels.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "class"])
        w.writerows(rows)
    return out


def _signatures(paths, params, cache, workers):
    from o3d_schrodinger.retrieval.running.collection import compute_signature_sets

    sigs = compute_signature_sets(paths, [params], cache_dir=cache, workers=workers)[0]
    return np.stack([s["signature"] for s in sigs]), sum(s["cached"] for s in sigs)


def _baselines(paths):
    from o3d_schrodinger.io.mesh import as_mesh
    from o3d_schrodinger.retrieval.measuring.baselines import baseline_descriptors, l1_matrix

    d2, rgb = [], []
    for p in paths:
        md = as_mesh(p, warn=False, min_component=0.0)
        b = baseline_descriptors(md.vertices, md.triangles, md.colors, rng=0)
        d2.append(b["D2"])
        rgb.append(b["RGB"])
    out = {"D2": l1_matrix(np.stack(d2))}
    if all(r is not None for r in rgb):
        out["RGB"] = l1_matrix(np.stack(rgb))
    return out


def run_folder(folder: Path, potential: str, cache, workers: int) -> dict:
    """Every method's scores on one folder (module docstring)."""
    from o3d_schrodinger.retrieval.measuring.evaluation import load_collection, score_signatures
    from o3d_schrodinger.retrieval.measuring.metrics import retrieval_metrics
    from o3d_schrodinger.signature.parts import WEIGHTS

    paths, labels = load_collection(folder)
    rows, extra = {}, {}
    H, cached = _signatures(paths, {"signature": "parts", "potential": potential}, cache, workers)
    for task in WEIGHTS:
        rows[f"parts {task}"] = score_signatures(H, labels, kind="parts", weights=task)
    start = time.perf_counter()
    learned = score_signatures(H, labels, kind="parts", weights="learn")
    extra["learn_seconds"] = time.perf_counter() - start
    rows["parts learn (leave-one-out)"] = learned
    extra["weights"] = learned["weights"]
    extra["weights_folds"] = learned["weights_folds"]
    S, _ = _signatures(paths, {"signature": "spectrum", "potential": potential}, cache, workers)
    rows["spectrum (default)"] = score_signatures(S, labels, kind="spectrum")
    for name, D in _baselines(paths).items():
        rows[name] = retrieval_metrics(D, labels)
    return {"folder": str(folder), "potential": potential, "n": len(paths),
            "classes": len(set(labels)), "cached_parts": cached,
            "rows": {k: {m: v[m] for m in ("nearest_correct", "queries", "map")}
                     for k, v in rows.items()}, **extra}


def format_folder(doc: dict) -> str:
    lines = [f"{doc['folder']} ({doc['n']} meshes, {doc['classes']} classes, potential "
             f"{doc['potential']})", f"  {'method':<30} {'nearest':>9} {'mAP':>7}"]
    for name, r in doc["rows"].items():
        lines.append(f"  {name:<30} {r['nearest_correct']:>4}/{r['queries']:<4} {r['map']:>7.3f}")
    shown = ", ".join(f"{p} {w:.3g}" for p, w in doc["weights"].items())
    lines.append(f"  learned on all labels: {shown}; leave-one-out fit {doc['learn_seconds']:.1f} s")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="*", type=Path)
    ap.add_argument("--potential", default="log-gradient")
    ap.add_argument("--cache", default=None, help="signature cache folder (default: the user's)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--write-sumner-twins", type=Path, metavar="DIR")
    ap.add_argument("--sumner", type=Path, default=DEFAULT_SUMNER)
    a = ap.parse_args(argv)
    if a.write_sumner_twins:
        print(f"wrote {write_sumner_twins(a.write_sumner_twins, a.sumner)}")
    docs = []
    for folder in a.folders:
        doc = run_folder(folder, a.potential, a.cache, a.workers)
        print(format_folder(doc), flush=True)
        docs.append(doc)
    if a.json:
        a.json.write_text(json.dumps(docs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
