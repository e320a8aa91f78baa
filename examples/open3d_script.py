"""For Open3D users: read a mesh, describe it, look at its potential and a heat kernel.

    python examples/open3d_script.py MESH [--out DIR] [--show]
    python examples/open3d_script.py --small --out DIR      # the embedded zebra, small k

Reads MESH with Open3D's tensor API (``open3d.t.io``; the legacy ``open3d.io`` works the
same), describes it, and writes into DIR:

* ``potential.ply``, ``kernel.ply``: meshes coloured by the potential V and by the heat kernel
  from the signature's first source (a cyan sphere marks it), for any Open3D viewer;
* ``fields.png``: the texture, V and the kernel side by side (offscreen, no window);
* ``signature.npz``: what ``o3d-schrodinger describe`` writes.

``--show`` also opens ``open3d.visualization.draw`` on the kernel mesh (needs a display).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import open3d as o3d

import o3d_schrodinger as o3s
from o3d_schrodinger.export import field_values
from o3d_schrodinger.viz.figures import field_figure


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mesh", nargs="?", help="mesh file (default with --small: the embedded zebra)")
    ap.add_argument("--out", default="open3d-script-out", help="output folder")
    ap.add_argument("--small", action="store_true", help="small input and k, for CI")
    ap.add_argument("--show", action="store_true", help="open an Open3D window on the kernel")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = args.mesh
    if path is None:
        if not args.small:
            ap.error("give a MESH, or --small for the embedded zebra")
        path = out / "zebra1.ply"
        zebra = next(s for s in o3s.embedded_dataset(poses=2) if s.name == "zebra1")
        o3d.io.write_triangle_mesh(str(path), zebra.to_open3d())

    mesh = o3d.t.io.read_triangle_mesh(str(path))          # tensor API; legacy works the same
    options = dict(k=40, samples=30) if args.small else {}
    desc = o3s.describe(mesh, **options)
    desc.save(out / "signature.npz")

    t = desc.params["t"]                # the signature's own time (absolute; t0 * desc.time_unit)
    potential = desc.to_open3d("potential")
    kernel = desc.to_open3d("kernel", t=t)
    for name, geometry in (("potential", potential), ("kernel", kernel)):
        if not o3d.io.write_triangle_mesh(str(out / f"{name}.ply"), geometry):
            raise OSError(f"could not write {out / name}.ply")

    V, v_info = field_values(desc, "potential")
    h, h_info = field_values(desc, "kernel", t=t)
    md = desc.mesh
    field_figure(md.vertices, md.triangles,
                 [(f"potential, {v_info['label']}", V, dict(cmap="magma", vmax=v_info["vmax"])),
                  (f"heat kernel, t0 = {h_info['t0']:g}", h, dict(cmap="inferno", vmin=0.0, vmax=1.0))],
                 out / "fields.png", colors=md.colors, focus=h_info["source"],
                 title=f"{Path(path).name}: {md.n} vertices", dpi=80 if args.small else 120)
    print(f"{Path(path).name}: {md.n} vertices, potential {desc.params['potential']}, "
          f"lambda_1 / lambda_u = {desc.eigenvalues[0] / desc.params['eigenvalue_unit']:.3g}, "
          f"heat source vertex {int(md.vertex_map[h_info['source']])}")
    print(f"wrote {', '.join(p.name for p in sorted(out.glob('*')) if p.suffix in ('.ply', '.png', '.npz'))} "
          f"to {out}")
    if args.show:
        o3d.visualization.draw([kernel, *desc.markers("kernel", source=h_info["source"])])
    return 0


if __name__ == "__main__":
    sys.exit(main())
