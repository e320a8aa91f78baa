"""Point clouds against their meshes: the spectrum of a cloud's operator against the mesh's.

For every mesh of the folders given (default: the real scans and one pose per TOSCA class
beside the checkout), Open3D's Poisson-disk sampler draws clouds of ``--points`` points (with
the mesh's interpolated normals, as a scanner would give them) for each seed, and this prints
the median relative error of ``lambda_2..lambda_k`` against the mesh's own cotangent spectrum
(``describe(mesh, potential="none")``) for

* ``ours``: the cloud's cotangent operator with normal-aware neighbourhoods (the default);
* ``ours, no normals``: the same with the plain 30 nearest neighbours (``normals="off"``, the
  operator before normal-aware neighbourhoods);
* ``robust-laplacian``: ``robust_laplacian.point_cloud_laplacian`` (Sharp & Crane), solved by
  the same eigen-solver, when the package is installed.

Nothing is written into the repository::

    python benchmarks/cloud_spectra.py --json clouds.json
    python benchmarks/cloud_spectra.py ../shared/data/real_dev --points 5000 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the checkout's package, not an installed copy
DATA = ROOT.parent / "shared" / "data"
TOSCA_ONE_PER_CLASS = ("cat0", "centaur0", "david0", "dog0", "horse0", "michael0", "victoria0",
                       "wolf0")


def default_meshes():
    out = []
    real = DATA / "real_dev"
    if (real / "labels.csv").is_file():
        with open(real / "labels.csv", newline="", encoding="utf-8") as fh:
            out += [real / r["file"] for r in csv.DictReader(fh)]
    tosca = DATA / "tosca_textured"
    out += [tosca / f"{n}.ply" for n in TOSCA_ONE_PER_CLASS if (tosca / f"{n}.ply").is_file()]
    return out


def relative_error(vals, ref) -> float:
    """Median of ``|vals_j - ref_j| / ref_j`` over ``j = 2..k``."""
    vals, ref = np.asarray(vals), np.asarray(ref)
    return float(np.median(np.abs(vals[1:] - ref[1:]) / ref[1:]))


def poisson_cloud(mesh, points: int, seed: int):
    """Open3D's Poisson-disk cloud of ``mesh`` with interpolated normals and colours."""
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(mesh)
    mesh.compute_vertex_normals()
    o3d.utility.random.seed(int(seed))
    return mesh.sample_points_poisson_disk(int(points))


def robust_laplacian_spectrum(cloud, k: int):
    try:
        import robust_laplacian
    except ImportError:
        return None
    from o3d_schrodinger.spectral.spectrum import eigenpairs

    L, M = robust_laplacian.point_cloud_laplacian(np.asarray(cloud.points))
    m = np.asarray(M.diagonal(), dtype=np.float64)
    vals, _ = eigenpairs(L.tocsr(), k, m, shift=-0.1 / m.sum())
    return vals


def measure(path, points, seeds, k=100):
    import open3d as o3d

    import o3d_schrodinger as o3s
    from o3d_schrodinger.pipeline import Points

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = o3s.describe(str(path), potential="none", k=k, keep_eigenvectors=False).eigenvalues
        mesh = o3d.io.read_triangle_mesh(str(path))
        rows = []
        for seed in seeds:
            cloud = poisson_cloud(mesh, points, seed)
            row = {"seed": int(seed)}
            for name, normals in (("ours", "auto"), ("ours, no normals", "off")):
                start = time.perf_counter()
                d = o3s.describe(Points(cloud, normals=normals), potential="none", k=k,
                                 keep_eigenvectors=False)
                row[name] = relative_error(d.eigenvalues, ref)
                row[name + " s"] = time.perf_counter() - start
                if normals == "auto":
                    row["normals"] = d.params.get("normals")
            start = time.perf_counter()
            rl = robust_laplacian_spectrum(cloud, k)
            if rl is not None:
                row["robust-laplacian"] = relative_error(rl, ref)
                row["robust-laplacian s"] = time.perf_counter() - start
            rows.append(row)
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("paths", nargs="*", type=Path, help="meshes or folders of meshes")
    p.add_argument("--points", type=int, default=8000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--json", type=Path)
    a = p.parse_args(argv)
    meshes = []
    for q in a.paths:
        meshes += sorted(q.glob("*.ply")) if q.is_dir() else [q]
    meshes = meshes or default_meshes()
    if not meshes:
        print("error: no meshes (give paths, or put the data beside the checkout)", file=sys.stderr)
        return 1
    methods = ("ours", "ours, no normals", "robust-laplacian")
    print(f"| mesh | {' | '.join(methods)} |  (median relative error of lambda_2..lambda_100, "
          f"{a.points} points, seeds {a.seeds})")
    print("|---|" + "---:|" * len(methods))
    doc = {"points": a.points, "seeds": a.seeds, "meshes": {}}
    for path in meshes:
        rows = measure(path, a.points, a.seeds)
        doc["meshes"][path.name] = rows
        cells = []
        for m in methods:
            vals = [r[m] for r in rows if m in r]
            cells.append(f"{100 * np.mean(vals):.2f} %" if vals else "-")
        print(f"| {path.stem} | {' | '.join(cells)} |", flush=True)
    summary = {}
    for m in methods:
        vals = [np.mean([r[m] for r in rows]) for rows in doc["meshes"].values()
                if all(m in r for r in rows)]
        if vals:
            summary[m] = {"median": float(np.median(vals)),
                          "within_2_percent": int(np.sum(np.array(vals) <= 0.02)),
                          "of": len(vals)}
    doc["summary"] = summary
    for m, s in summary.items():
        print(f"{m}: median {100 * s['median']:.2f} %, {s['within_2_percent']} of {s['of']} "
              "within 2 %")
    if a.json:
        a.json.write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
