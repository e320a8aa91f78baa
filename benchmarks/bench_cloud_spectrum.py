"""A scanner's cloud against its mesh: the spectrum of a sparse, noisy cloud without normals.

For every mesh given (default: the real scans of ``real_dev`` (``labels.csv``) and horse0 and
cat0 of TOSCA, beside the checkout), this draws clouds the way a depth camera delivers them and
compares the ``V = 0`` spectrum of each cloud operator with the mesh's:

* the cloud: Open3D's Poisson-disk sampler (``sample_points_poisson_disk``, seeded) draws
  ``--points`` points (default 3,000); every coordinate gets Gaussian noise of standard
  deviation ``--noise`` times the bounding-box diagonal (default 0.002, i.e. 0.2 %; numpy's
  ``default_rng(seed)``); neither normals nor colours are passed on. ``--vertices`` also takes
  the mesh's own vertices as a cloud (with the same noise);
* the reference: ``describe(mesh, potential="none")``, the default mesh operator (cotangent
  stiffness, lumped mass), ``k = 100``; the shape name ``sphere`` is the unit sphere (an
  icosphere of 10,242 vertices to sample from) against its exact ``l(l+1)``, an outside fact;
* the comparison: both spectra are scale-normalised by their own area, ``lambda_j * A`` with
  ``A`` the sum of the operator's lumped mass (for a cloud that is the cloud's own area
  estimate, never the mesh's), and the error of a cloud is the median over ``j = 2..k`` of
  ``|lambda_j A - lambda_j^mesh A^mesh| / (lambda_j^mesh A^mesh)``. The area ratio
  ``A / A^mesh`` is printed beside it;
* the walls: the thickness of the solid under each mesh vertex (a ray cast along the inward
  vertex normal to the next surface), its first quartile in units of the noise's standard
  deviation (``wall q25 / sigma``): where two sheets lie less than about 2 sigma apart their
  points form one unimodal layer, and no cloud operator can tell the sheets apart; and
  ``flipped``: the fraction of the cloud's points (seed of the first row) where Open3D's oriented
  normal estimate points against the mesh's normal (``n . n_mesh < 0``, up to a global sign).

Methods (``--methods``, all but ``mesh normals`` by default):

* ``default``: ``describe(Points(cloud), potential="none")``, the product's cloud operator
  (cotangent operator of local Delaunay triangulations with normal-aware neighbourhoods;
  without input normals, Open3D's oriented estimate when it passes the orientation check);
* ``normals off``: the same with ``Points(cloud, normals="off")`` (plain 30 nearest);
* ``tufted IDT``: the default's own local triangulations (the same neighbourhoods) through
  robust-laplacian's ``mesh_laplacian``, i.e. Sharp & Crane's tufted intrinsic Delaunay
  Laplacian of that triangle soup (divided by 3, as the soup covers the surface three times);
* ``robust-laplacian``: ``robust_laplacian.point_cloud_laplacian(points)`` (its defaults:
  30 neighbours, mollification 1e-5);
* ``mesh normals``: not available to a user either: the default operator with the mesh's own
  vertex normals (the nearest vertex's) instead of an estimate, with the normal test's threshold
  ``n_i . n_j > c`` for each ``c`` of ``--normal-cos`` (the default's is
  :data:`~o3d_schrodinger.discretization.pointcloud.NORMAL_COS`);
* ``mesh at N``: not a cloud operator but the floor: the mesh itself decimated (quadric) to
  about as many vertices as the cloud has points, through the default mesh operator: what a
  good triangulation of that many points achieves.

Every method's spectrum is solved by the same eigen-solver. Nothing is written into the
repository::

    python benchmarks/bench_cloud_spectrum.py
    python benchmarks/bench_cloud_spectrum.py --points 3000 8000 --seeds 0 1 --json out.json
    python benchmarks/bench_cloud_spectrum.py --noise 0 --vertices ../shared/data/real_dev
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
TOSCA = ("horse0", "cat0")
K = 100
TARGET = 0.02
METHODS = ("default", "normals off", "tufted IDT", "robust-laplacian", "mesh at N",
           "mesh normals")


def default_meshes() -> list[Path]:
    out = []
    real = DATA / "real_dev"
    if (real / "labels.csv").is_file():
        with open(real / "labels.csv", newline="", encoding="utf-8") as fh:
            out += [real / r["file"] for r in csv.DictReader(fh)]
    out += [DATA / "tosca_textured" / f"{n}.ply" for n in TOSCA
            if (DATA / "tosca_textured" / f"{n}.ply").is_file()]
    return out


def sphere_mesh():
    """The unit icosphere (Open3D's icosahedron, 5 Loop subdivisions, projected): vertices and
    triangles."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_icosahedron().subdivide_loop(5)
    v = np.asarray(m.vertices, dtype=np.float64)
    return v / np.linalg.norm(v, axis=1, keepdims=True), np.asarray(m.triangles, dtype=np.int64)


def sphere_spectrum(k=K) -> np.ndarray:
    """``lambda_j * area`` of the unit sphere: ``4 pi l (l + 1)``, ``l`` repeated ``2 l + 1``
    times."""
    l = np.floor(np.sqrt(np.arange(k))).astype(np.float64)
    return 4.0 * np.pi * l * (l + 1.0)


def wall_quartile(mesh, noise_std) -> float:
    """First quartile of the wall thickness under the vertices over ``noise_std``."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(mesh)
    m.compute_vertex_normals()
    v = np.asarray(m.vertices)
    n = np.asarray(m.vertex_normals)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    rays = np.hstack([v - 1e-4 * diag * n, -n]).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    t = t[np.isfinite(t)]
    return float(np.quantile(t, 0.25) / noise_std) if t.size and noise_std > 0 else float("inf")


def relative_error(vals, ref) -> float:
    """Median of ``|vals_j - ref_j| / ref_j`` over ``j = 2..k`` (both already normalised)."""
    vals, ref = np.asarray(vals, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    return float(np.median(np.abs(vals[1:] - ref[1:]) / ref[1:]))


def noisy_cloud(mesh, points: int | None, noise: float, seed: int) -> np.ndarray:
    """``(n, 3)`` positions: a Poisson-disk cloud of ``points`` points (the mesh's vertices when
    ``points`` is None) with Gaussian noise of ``noise`` times the bounding-box diagonal."""
    import open3d as o3d

    if points is None:
        p = np.asarray(mesh.vertices, dtype=np.float64).copy()
    else:
        o3d.utility.random.seed(int(seed))
        p = np.asarray(mesh.sample_points_poisson_disk(int(points)).points, dtype=np.float64).copy()
    diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    return p + np.random.default_rng(seed).normal(0.0, noise * diag, p.shape)


def _normalised(L, mass, k=K):
    from o3d_schrodinger.spectral.spectrum import eigenpairs

    m = np.asarray(mass, dtype=np.float64).copy()
    m[m <= 0] = m[m > 0].min()                   # points in no triangle: the smallest area
    vals, _ = eigenpairs(L.tocsr(), k, m, shift=-0.1 / m.sum(), vectors=False)
    return vals * m.sum(), float(m.sum())


def _describe(cloud, normals):
    import o3d_schrodinger as o3s
    from o3d_schrodinger.pipeline import Points

    d = o3s.describe(Points((cloud,), normals=normals), potential="none", k=K,
                     keep_eigenvectors=False)
    return d.eigenvalues * d.params["area"], float(d.params["area"])


def _tufted(cloud):
    import robust_laplacian

    from o3d_schrodinger.discretization import pointcloud as pc

    knn = pc._neighbours(cloud, pc.NEIGHBORS)
    normals, _ = pc.point_normals(cloud, None, mode="auto", knn=knn)
    _, _, tri, _ = pc.cloud_operator(cloud, backend="numpy", knn=knn, normals=normals)
    L, M = robust_laplacian.mesh_laplacian(cloud, np.asarray(tri, dtype=np.int64))
    return _normalised(L / 3.0, M.diagonal() / 3.0)


def _mesh_normals(cloud, mesh_normals, cos):
    from o3d_schrodinger.discretization import pointcloud as pc
    from o3d_schrodinger.discretization.operators import cotangent_laplacian

    dist, idx, keep = pc.normal_neighbours(cloud, mesh_normals, min_cos=cos)
    tri = pc.local_triangulation(cloud, knn=(dist, idx), keep=keep)
    Kc, m = cotangent_laplacian(cloud, tri, backend="numpy")
    return _normalised(Kc / 3.0, m / 3.0)


def flipped_against(cloud, mesh_normals) -> float:
    """Fraction of points where Open3D's oriented estimate disagrees with the mesh's normal
    (``n . n_mesh < 0``), up to one global sign."""
    from o3d_schrodinger.discretization.pointcloud import estimate_normals

    f = float(np.mean(np.einsum("ij,ij->i", estimate_normals(cloud), mesh_normals) < 0))
    return min(f, 1.0 - f)


def _robust_laplacian(cloud):
    import robust_laplacian

    L, M = robust_laplacian.point_cloud_laplacian(cloud)
    return _normalised(L, M.diagonal())


def _mesh_at(mesh_arrays, n):
    from o3d_schrodinger.discretization.operators import cotangent_laplacian
    from o3d_schrodinger.io.meshfile import mesh_from_arrays

    v, t = mesh_arrays
    dec = mesh_from_arrays(v, t, None).simplify_quadric_decimation(
        target_number_of_triangles=max(4, 2 * int(n)))
    dec.remove_unreferenced_vertices()
    Kc, m = cotangent_laplacian(np.asarray(dec.vertices), np.asarray(dec.triangles),
                                backend="numpy")
    return _normalised(Kc, m)


def measure(path, sizes, seeds, noise, methods, normal_cos=(0.3,)) -> dict:
    """``{size label: [row per seed]}``, each row ``{method: {"error", "area_ratio", "s"}}``,
    and ``"wall_q25_sigma"``, ``"flipped"``."""
    from scipy.spatial import cKDTree

    import open3d as o3d

    import o3d_schrodinger as o3s
    from o3d_schrodinger.io.mesh import as_mesh

    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if str(path) == "sphere":
            v, t = sphere_mesh()
            area, ref = 4.0 * np.pi, sphere_spectrum()
        else:
            d = o3s.describe(str(path), potential="none", k=K, keep_eigenvectors=False)
            area = float(d.params["area"])
            ref = d.eigenvalues * area
            md = as_mesh(str(path), warn=False, min_component=0.0)
            v, t = md.vertices, md.triangles
        mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v),
                                         o3d.utility.Vector3iVector(t))
        diag = float(np.linalg.norm(np.ptp(np.asarray(v), axis=0)))
        out["wall_q25_sigma"] = wall_quartile(mesh, noise * diag)
        mesh.compute_vertex_normals()
        vertex_normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
        tree = cKDTree(np.asarray(v, dtype=np.float64))
        for size in sizes:
            label = "vertices" if size is None else str(size)
            rows = []
            for seed in seeds:
                cloud = noisy_cloud(mesh, size, noise, seed)
                row = {"seed": int(seed), "points": len(cloud)}
                normals = vertex_normals[tree.query(cloud)[1]]
                if "flipped" not in out:             # the first cloud's
                    out["flipped"] = flipped_against(cloud, normals)
                for name in methods:
                    if name == "mesh normals":
                        for c in normal_cos:
                            start = time.perf_counter()
                            vals, a = _mesh_normals(cloud, normals, c)
                            row[f"mesh normals, cos > {c:g}"] = {
                                "error": relative_error(vals, ref), "area_ratio": a / area,
                                "s": time.perf_counter() - start}
                        continue
                    start = time.perf_counter()
                    if name == "default":
                        vals, a = _describe(cloud, "auto")
                    elif name == "normals off":
                        vals, a = _describe(cloud, "off")
                    elif name == "tufted IDT":
                        vals, a = _tufted(cloud)
                    elif name == "robust-laplacian":
                        vals, a = _robust_laplacian(cloud)
                    else:
                        vals, a = _mesh_at((v, t), len(cloud))
                    row[name] = {"error": relative_error(vals, ref), "area_ratio": a / area,
                                 "s": time.perf_counter() - start}
                rows.append(row)
                if size is None:
                    break                        # the vertices are the same for every seed
            out[label] = rows
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("paths", nargs="*", type=Path, help="meshes or folders of meshes")
    p.add_argument("--points", type=int, nargs="+", default=[3000])
    p.add_argument("--vertices", action="store_true", help="also the mesh's vertices as a cloud")
    p.add_argument("--noise", type=float, default=0.002,
                   help="noise per coordinate, fraction of the bounding-box diagonal")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--methods", nargs="+", choices=METHODS,
                   default=[m for m in METHODS if m != "mesh normals"],
                   help="default: all but 'mesh normals'")
    p.add_argument("--normal-cos", type=float, nargs="+", default=[0.3],
                   help="thresholds of the 'mesh normals' method")
    p.add_argument("--json", type=Path)
    a = p.parse_args(argv)
    meshes = []
    for q in a.paths:
        meshes += sorted(q.glob("*.ply")) if q.is_dir() else [q]   # "sphere": the unit sphere
    meshes = meshes or default_meshes()
    if not meshes:
        print("error: no meshes (give paths, or put the data beside the checkout)", file=sys.stderr)
        return 1
    sizes = list(a.points) + ([None] if a.vertices else [])
    columns = [m for m in a.methods if m != "mesh normals"]
    if "mesh normals" in a.methods:
        columns += [f"mesh normals, cos > {c:g}" for c in a.normal_cos]
    print(f"median relative error of lambda_2..lambda_{K} (each spectrum times its own area), "
          f"noise {100 * a.noise:g} % of the diagonal, seeds {a.seeds}; area ratio of the "
          "default in brackets")
    print(f"| mesh | wall q25 / sigma | flipped | cloud | {' | '.join(columns)} |")
    print("|---|---:|---:|---|" + "---:|" * len(columns))
    doc = {"noise": a.noise, "seeds": a.seeds, "k": K, "meshes": {}}
    for path in meshes:
        res = measure(path, sizes, a.seeds, a.noise, a.methods, a.normal_cos)
        doc["meshes"][path.stem] = res
        wall, flipped = res["wall_q25_sigma"], res["flipped"]
        for label, rows in res.items():
            if label in ("wall_q25_sigma", "flipped"):
                continue
            cells = []
            for m in columns:
                e = np.mean([r[m]["error"] for r in rows])
                cell = f"{100 * e:.2f} %"
                if m == "default":
                    cell += f" ({np.mean([r[m]['area_ratio'] for r in rows]):.3f})"
                cells.append(cell)
            print(f"| {path.stem} | {wall:.1f} | {100 * flipped:.0f} % | {label} | "
                  f"{' | '.join(cells)} |", flush=True)
    summary = {}
    for label in ([str(s) for s in a.points] + (["vertices"] if a.vertices else [])):
        for m in columns:
            errs = np.array([np.mean([r[m]["error"] for r in res[label]])
                             for res in doc["meshes"].values()])
            summary[f"{label} / {m}"] = {"median": float(np.median(errs)),
                                         "within_2_percent": int(np.sum(errs <= TARGET)),
                                         "of": int(errs.size)}
    doc["summary"] = summary
    for key, s in summary.items():
        print(f"{key}: median {100 * s['median']:.2f} %, {s['within_2_percent']} of {s['of']} "
              "within 2 %")
    if a.json:
        a.json.write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
