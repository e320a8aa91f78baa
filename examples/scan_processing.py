"""For scanned meshes: clean a textured scan, decimate it with its colours, describe, index, query.

    python examples/scan_processing.py SCAN.obj --db INDEX.sqlite [--reference DIR] [--out DIR]
    python examples/scan_processing.py --small --out DIR     # a procedural scan, for CI

A raw scan has duplicated vertices, degenerate triangles, holes, noise and floating fragments
(bits of the table, the turntable, dust). This script, with Open3D only:

1. reads the OBJ (vertex colours, ``v x y z r g b``, or an MTL + image texture; a UV texture is
   turned into vertex colours first, so decimation can carry them);
2. cleans: duplicated vertices and triangles, degenerate triangles, non-manifold edges,
   unreferenced vertices;
3. removes every connected fragment below ``--min-fraction`` of the largest one's triangles;
4. decimates by quadric error (Open3D interpolates the vertex colours) to ``--triangles``;
5. describes the result, adds it to a signature index next to reference shapes and queries it.

With ``--small`` the scan is made here: the embedded data set's zebra with two holes, vertex
noise and a floating fragment, written as OBJ with vertex colours; the reference shapes are
the embedded data set (two poses per class). Writes ``clean.ply``, ``index.sqlite`` and
``query.json`` into DIR.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import open3d as o3d

import o3d_schrodinger as o3s
from o3d_schrodinger.retrieval.running.collection import signature_task
from o3d_schrodinger.retrieval.storing.index import open_index


def make_scan(path, *, seed=0):
    """A zebra 'scan' as OBJ with vertex colours: holes, noise and a floating fragment."""
    rng = np.random.default_rng(seed)
    zebra = next(s for s in o3s.embedded_dataset(poses=2) if s.name == "zebra1")
    v, t, c = zebra.vertices.copy(), zebra.triangles.copy(), zebra.colors.copy()
    h = np.median(np.linalg.norm(v[t[:, 0]] - v[t[:, 1]], axis=1))
    for centre in v[rng.choice(len(v), 2, replace=False)]:           # two holes
        t = t[np.linalg.norm(v[t].mean(axis=1) - centre, axis=1) > 2.5 * h]
    v = v + rng.normal(scale=0.1 * h, size=v.shape)                   # scanner noise
    blob = o3d.geometry.TriangleMesh.create_sphere(radius=3 * h, resolution=6)
    bv = np.asarray(blob.vertices) + v.max(axis=0) + 10 * h           # floating fragment
    t = np.vstack([t, np.asarray(blob.triangles) + len(v)])
    v, c = np.vstack([v, bv]), np.vstack([c, np.full((len(bv), 3), 0.3)])
    scan = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t))
    scan.vertex_colors = o3d.utility.Vector3dVector(c)
    if not o3d.io.write_triangle_mesh(str(path), scan, write_vertex_normals=False):
        raise OSError(f"could not write {path}")
    return path


def clean(mesh, *, min_fraction=0.05, triangles=None):
    """Cleaned, defragmented, decimated copy of an Open3D mesh (the input is not modified)."""
    m = o3d.geometry.TriangleMesh(mesh)
    if not m.has_vertex_colors() and m.has_triangle_uvs() and len(m.textures):
        from o3d_schrodinger.io.uvtexture import texture_vertex_colors

        m.vertex_colors = o3d.utility.Vector3dVector(texture_vertex_colors(m))
    m.remove_duplicated_vertices()
    m.remove_duplicated_triangles()
    m.remove_degenerate_triangles()
    m.remove_non_manifold_edges()
    cluster, count, _ = m.cluster_connected_triangles()
    cluster, count = np.asarray(cluster), np.asarray(count)
    small = count < min_fraction * count.max()
    m.remove_triangles_by_mask(small[cluster])
    m.remove_unreferenced_vertices()
    report = {"fragments_removed": int(small.sum()), "fragments_kept": int((~small).sum())}
    if triangles is not None and len(m.triangles) > triangles:
        m = m.simplify_quadric_decimation(int(triangles))
        m.remove_unreferenced_vertices()
    report.update(vertices=len(m.vertices), triangles=len(m.triangles),
                  colours_kept=bool(m.has_vertex_colors()))
    return m, report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scan", nargs="?", help="textured OBJ (or any mesh Open3D reads)")
    ap.add_argument("--db", help="signature index (default: DIR/index.sqlite)")
    ap.add_argument("--reference", help="folder of reference meshes with labels.csv to index first")
    ap.add_argument("--out", default="scan-out", help="output folder")
    ap.add_argument("--triangles", type=int, default=None, help="decimate to this many triangles")
    ap.add_argument("--min-fraction", type=float, default=0.05,
                    help="drop fragments below this fraction of the largest (default: 0.05)")
    ap.add_argument("--small", action="store_true", help="procedural scan and small k, for CI")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = dict(k=30, samples=20) if args.small else {}
    scan_path = args.scan
    reference = Path(args.reference) if args.reference else None
    if scan_path is None:
        if not args.small:
            ap.error("give a SCAN, or --small for a procedural one")
        scan_path = make_scan(out / "scan.obj")
        reference = reference or o3s.write_dataset(out / "reference", poses=2)

    raw = o3d.io.read_triangle_mesh(str(scan_path))
    mesh, report = clean(raw, min_fraction=args.min_fraction,
                         triangles=args.triangles or (3000 if args.small else None))
    report["input_vertices"], report["input_triangles"] = len(raw.vertices), len(raw.triangles)
    clean_path = out / "clean.ply"
    o3d.io.write_triangle_mesh(str(clean_path), mesh)
    print(f"{Path(scan_path).name}: {report['input_vertices']} -> {report['vertices']} vertices, "
          f"{report['fragments_removed']} fragment(s) removed, colours kept: {report['colours_kept']}")

    db = Path(args.db) if args.db else out / "index.sqlite"
    with open_index(db, params) as index:
        if reference is not None:
            labels = {}
            if (reference / "labels.csv").is_file():
                rows = (reference / "labels.csv").read_text().splitlines()[1:]
                labels = dict(line.split(",", 1) for line in rows if line)
            todo, _ = index.plan(sorted(p for p in reference.iterdir() if p.suffix in (".ply", ".obj", ".off")))
            for p in todo:
                index.add(signature_task(str(p), params), label=labels.get(p.name))
        desc = o3s.describe(mesh, **params)
        results = index.query(desc, k=5)
        index.add(signature_task(str(clean_path), params), label="scan")
    for r in results:
        print(f"  {r['distance']:8.3f}  {r['class'] or '-':12s} {r['file']}")
    (out / "query.json").write_text(json.dumps({"clean": report, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
