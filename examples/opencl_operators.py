"""For CPU-parallel work: assemble the operators with the OpenCL kernels, then reuse them.

    python examples/opencl_operators.py [MESH] [--out DIR] [--subdivide N] [--repeat R]
    python examples/opencl_operators.py --small --out DIR     # the embedded zebra, for CI

Belkin's one-ring Laplacian ``Delta_s`` (the paper's operator, ``o3s.belkin_laplacian``;
describe's default cotangent operator is ``o3s.laplacian``) and the texture gradient norm
``|grad I|`` are OpenCL kernels (``backend="opencl"``, PoCL on the CPU's cores, double
precision, gather without atomics). This
script times them against the NumPy reference on the same mesh (the best of ``--repeat`` runs,
the shared topology built once), checks that both agree, and then uses the operators for two
things that are not the signature:

* **heat smoothing of the colours**: ``(Id + tau L)^{-1} c`` per channel, over about two edges
  (``smoothed.ply``, a denoised copy of the texture);
* **a texture-aware heat kernel signature per vertex**: ``HKS(x, t) = sum_j exp(-lambda_j t)
  phi_j(x)^2`` from the eigenpairs of ``S = -Delta_s + diag(V)``, Belkin's operator with the
  texture potential ``V`` that ``describe(mesh, operator="belkin")`` uses, its defaults
  included (``o3s.schrodinger_operator``: ``alpha0``, ``beta0``, the smoothing and the texture
  length of ``o3s.DEFAULTS``), at ``t0 / 3``, ``t0`` and ``3 t0`` (``hks.npz`` with ``V``, and
  ``hks.ply`` coloured by the middle time). Unlike the plain HKS it changes across colour
  edges, because heat is absorbed there.

A mesh whose colours are a UV texture (OBJ + MTL + image) is baked into vertex colours first
(``o3s.vertex_colors``), as ``describe`` reads it: Open3D's subdivision keeps vertex colours
and drops the texture. Writes ``timings.json`` with the assembly times of both backends.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import open3d as o3d

import o3d_schrodinger as o3s
from o3d_schrodinger.viz.camera import colormap
from o3d_schrodinger.discretization.opencl import resolve_backend
from o3d_schrodinger.discretization.operators import diffusivity, triangle_areas
from o3d_schrodinger.spectral.smoothing import heat_smooth
from o3d_schrodinger.discretization.topology import build_topology


def best_of(repeat, fn):
    times, value = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - start)
    return min(times), value


def assemble(v, t, intensity, s, backend, topology):
    L = o3s.belkin_laplacian(v, t, s, backend=backend, topology=topology)
    g = o3s.vertex_gradient_norm(v, t, intensity, backend=backend, topology=topology)
    return L, g


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mesh", nargs="?", help="textured mesh (default: the embedded zebra)")
    ap.add_argument("--out", default="opencl-out", help="output folder")
    ap.add_argument("--subdivide", type=int, default=None,
                    help="midpoint subdivisions first (x4 triangles each; default 2, 1 with --small)")
    ap.add_argument("--repeat", type=int, default=None, help="timing runs (default 5, 3 with --small)")
    ap.add_argument("--small", action="store_true", help="small input, for CI")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.mesh:
        mesh = o3d.io.read_triangle_mesh(args.mesh)
        if not mesh.has_vertex_colors():                    # a UV texture: its vertex colours
            mesh.vertex_colors = o3d.utility.Vector3dVector(o3s.vertex_colors(mesh))
            mesh.triangle_uvs = o3d.utility.Vector2dVector()   # subdivision cannot carry them
            mesh.textures = []
            mesh.remove_duplicated_vertices()   # the reader's copies at UV seams (same colours)
    else:
        mesh = next(s for s in o3s.embedded_dataset(poses=1) if s.name == "zebra0").to_open3d()
    levels = args.subdivide if args.subdivide is not None else (1 if args.small else 2)
    if levels:
        mesh = mesh.subdivide_midpoint(levels)              # interpolates the vertex colours
    md = o3s.as_mesh(mesh, need_colors=True)
    v, t, colors, intensity = md.vertices, md.triangles, md.colors, md.intensity
    repeat = args.repeat or (3 if args.small else 5)

    topology = build_topology(t, md.n)                      # shared by both backends
    s = o3s.belkin_bandwidth(v, t)
    opencl = resolve_backend("auto")                        # "numpy" when no OpenCL device
    timings = {"vertices": md.n, "triangles": int(len(t)), "opencl_backend": opencl}
    for backend in dict.fromkeys(["numpy", opencl]):
        assemble(v, t, intensity, s, backend, topology)      # warm-up (kernel build, caches)
        timings[backend], (L, g) = best_of(repeat, lambda: assemble(v, t, intensity, s, backend,
                                                                    topology))
    L_ref, g_ref = assemble(v, t, intensity, s, "numpy", topology)
    timings["max_relative_difference"] = float(max(
        abs(L - L_ref).max() / abs(L_ref).max(), np.abs(g - g_ref).max() / max(np.abs(g_ref).max(), 1e-300)))
    if opencl == "opencl":
        timings["speed_up"] = timings["numpy"] / timings["opencl"]
    print(f"{md.n} vertices, {len(t)} triangles: assembly NumPy {1e3 * timings['numpy']:.1f} ms, "
          f"{opencl} {1e3 * timings[opencl]:.1f} ms, max relative difference "
          f"{timings['max_relative_difference']:.1e}")

    # 1. heat smoothing of the colours over about two edges: kappa tau = 2 h^2
    kappa = diffusivity(L, v)
    h = float(np.median(np.linalg.norm(v[t[:, 0]] - v[t[:, 1]], axis=1)))
    tau = 2.0 * h * h / kappa
    smoothed = np.column_stack([heat_smooth(L, colors[:, c], tau) for c in range(3)])
    out_mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t))
    out_mesh.vertex_colors = o3d.utility.Vector3dVector(np.clip(smoothed, 0, 1))
    o3d.io.write_triangle_mesh(str(out / "smoothed.ply"), out_mesh)

    # 2. texture-aware HKS: eigenpairs of S = L + diag(V), with describe's Belkin operator and
    #    its default texture potential (the one options table: o3s.DEFAULTS); the same vertices
    S, _ = o3s.schrodinger_operator((v, t, colors), operator="belkin", min_component=0.0)
    L_desc, _ = o3s.laplacian((v, t), operator="belkin", min_component=0.0)
    V = (S - L_desc).diagonal()
    unit = diffusivity(L_desc, v) / float(triangle_areas(v, t).sum())
    k = 30 if args.small else 100
    lam, phi = o3s.eigenpairs(S, k)
    t0 = o3s.DEFAULTS["t0"]
    times = np.array([t0 / 3, t0, 3 * t0]) / unit            # absolute times, t = t0 / lambda_u
    hks = np.stack([(np.exp(-(lam - lam[0]) * tt) * phi ** 2).sum(axis=1) for tt in times], axis=1)
    np.savez_compressed(out / "hks.npz", hks=hks, times=times, eigenvalues=lam, potential=V)
    mid = hks[:, 1]
    rgb = colormap("inferno")((mid - mid.min()) / max(np.ptp(mid), 1e-300))[:, :3]
    out_mesh.vertex_colors = o3d.utility.Vector3dVector(rgb)
    o3d.io.write_triangle_mesh(str(out / "hks.ply"), out_mesh)
    (out / "timings.json").write_text(json.dumps(timings, indent=1))
    print(f"wrote smoothed.ply, hks.ply, hks.npz and timings.json to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
