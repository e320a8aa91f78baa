"""``o3d-schrodinger render MESH --field ... -o OUT.png``: look at a mesh and its diffusion.

Panels, side by side, in this order: the texture, the potential V that ``describe`` uses, the
heat kernel ``h_t(source, .)`` at each ``--t``, and the diffusion distance map
``d_t(source, .)`` at the signature's own time ``t0``.
"""

from __future__ import annotations

import math
from pathlib import Path

from .common import add_signature_options, signature_kwargs

FIELDS = ["texture", "potential", "kernel", "distance"]
#: Multiples of t0 the kernel is shown at when --t is not given.
DEFAULT_T_FACTORS = (1.0 / 3.0, 1.0, 3.0)
#: Percentile that tops the colour range of the potential and distance panels.
ROBUST_PERCENTILE = 99.0


def add_parser(sub):
    p = sub.add_parser(
        "render", help="draw a mesh's texture, potential, heat kernel or distance map as PNG",
        description="Compute the eigenpairs of MESH as describe does and draw one panel per "
                    "field: the texture, the potential V, the heat kernel h_t(source, .) at each "
                    "--t, the diffusion distance map d_t(source, .) at t0.")
    p.add_argument("mesh", metavar="MESH", help="mesh file Open3D reads (PLY, OBJ, OFF, ...)")
    p.add_argument("--field", choices=FIELDS, action="extend", nargs="+", default=None,
                   help="panels to draw; repeat or list several (default: all four)")
    p.add_argument("--source", type=int, default=None,
                   help="source vertex (index in the file) of kernel and distance (default: the "
                        "first farthest-point sample)")
    p.add_argument("--t", type=float, nargs="+", default=None, metavar="T",
                   help="dimensionless times of the kernel panels, same unit as --t0 "
                        "(default: t0/3, t0, 3 t0)")
    p.add_argument("--view", type=float, nargs=2, default=None, metavar=("ELEV", "AZIM"),
                   help="camera elevation and azimuth in degrees, z up (default: along the "
                        "mesh's thinnest principal axis)")
    p.add_argument("--title", default=None, help="figure title (default: file name and settings)")
    p.add_argument("--dpi", type=int, default=150, help="resolution (default: %(default)s)")
    add_signature_options(p)
    p.add_argument("-o", "--output", metavar="OUT.png", required=True, help="output PNG file")
    p.set_defaults(run=run)


def _robust_max(values):
    """Colour range top: the ROBUST_PERCENTILE-th percentile, so a few extreme vertices
    (a sharp texture edge, an ear tip) do not leave the rest of the surface in one colour."""
    import numpy as np

    top = float(np.percentile(values, ROBUST_PERCENTILE))
    return top if top > float(np.min(values)) else None


def _source_index(desc, source):
    """Vertex index in describe's (repaired) mesh of the file's vertex ``source``."""
    n_in = desc.mesh.n_input_vertices
    if not 0 <= source < n_in:
        raise ValueError(f"--source must be a vertex index in [0, {n_in}), got {source}")
    inverse = desc.mesh.extra.get("inverse")
    if inverse is None:
        return source
    i = int(inverse[source])
    if i < 0:
        raise ValueError(f"--source {source}: that vertex was dropped while repairing the mesh "
                         f"({'; '.join(desc.mesh.repairs)})")
    return i


def run(args) -> int:
    import numpy as np

    from ..diffusion import diffusion_distances, heat_kernel
    from ..figures import field_figure
    from ..pipeline import T0, describe

    fields = list(dict.fromkeys(args.field or FIELDS))
    if args.dpi < 10:
        raise ValueError(f"--dpi must be at least 10, got {args.dpi}")
    t0 = T0 if args.t0 is None else args.t0
    times = args.t if args.t is not None else [f * t0 for f in DEFAULT_T_FACTORS]
    for t in times:
        if not (math.isfinite(t) and t > 0):
            raise ValueError(f"--t values must be positive and finite, got {t!r}")
    out = Path(args.output)
    if out.suffix.lower() != ".png":
        raise ValueError(f"-o must name a .png file, got {args.output!r}")
    if not out.parent.is_dir():
        raise OSError(f"-o {args.output}: directory {out.parent} does not exist")
    desc = describe(args.mesh, **signature_kwargs(args))
    md, vals, vecs = desc.mesh, desc.eigenvalues, desc.eigenvectors
    if md.triangles.shape[0] == 0:
        raise ValueError(f"{args.mesh}: holds points and no triangles; render draws triangle "
                         "meshes only")
    unit = desc.params["eigenvalue_unit"]
    src = int(desc.samples[0]) if args.source is None else _source_index(desc, args.source)
    src_label = int(md.vertex_map[src])

    colors = None
    if "texture" in fields:
        if md.colors is None:
            raise ValueError(f"{args.mesh}: the mesh has no vertex colours, so --field texture "
                             "cannot be drawn")
        colors = md.colors
    panels = []
    if "potential" in fields:
        V = desc.potential
        panels.append((f"potential V ({desc.params['potential']})", V,
                       dict(cmap="magma", vmax=_robust_max(V))))
    if "kernel" in fields:
        for t in times:
            h = heat_kernel(vals, vecs, np.array([src]), t / unit, shifted=True)[0]
            panels.append((f"heat kernel, t = {t:.3g}", h, dict(cmap="inferno", vmin=0.0)))
    if "distance" in fields:
        d = diffusion_distances(vals, vecs, np.array([src]), desc.params["t"])[0]
        panels.append((f"distance, t = {desc.params['t0']:.3g}", d,
                       dict(cmap="viridis", vmin=0.0, vmax=_robust_max(d))))
    p = desc.params
    title = args.title
    if title is None:
        title = (f"{Path(md.source).name}: {p['n_vertices']} vertices, k = {p['k']}, "
                 f"potential {p['potential']}")
        if any(f in fields for f in ("kernel", "distance")):
            title += f", source vertex {src_label}"
    out = field_figure(md.vertices, md.triangles, panels, out, colors=colors, title=title,
                       view=None if args.view is None else tuple(args.view),
                       focus=src if len(panels) > ("potential" in fields) else None, dpi=args.dpi)
    count = len(panels) + (colors is not None)
    print(f"{args.mesh}: {count} panels ({', '.join(fields)}) -> {out}")
    return 0
