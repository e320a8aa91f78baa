"""``o3d-schrodinger render MESH --field ... -o OUT.png``: look at a mesh and its diffusion.

Panels, in this order: the texture, the potential ``V / lambda_u`` that ``describe`` uses, the
diffusion distance map ``d_t(s, .)`` at the signature's own time ``t0`` (divided by the RMS
distance), then one row of heat kernels ``h_t(s, .)`` (divided by their maximum) at each
``--t`` and, unless ``--no-compare`` or ``--potential none``, the same kernels with ``V = 0``
below them: where the texture has edges, the top row's heat stops at them. The source ``s`` is
marked by a cyan disc. The camera depends on the mesh and the source only, so every picture of
one mesh looks from the same side. Point clouds are drawn as dots.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from o3d_schrodinger.io.formats import format_names
from o3d_schrodinger.cli.options import add_signature_options, signature_kwargs

FIELDS = ["texture", "potential", "distance", "kernel"]
#: Multiples of t0 the kernel is shown at when --t is not given.
DEFAULT_T_FACTORS = (1.0 / 3.0, 1.0, 3.0)


def add_parser(sub):
    p = sub.add_parser(
        "render", help="draw a mesh's texture, potential, heat kernel or distance map as PNG",
        description="Compute the eigenpairs of MESH as describe does and draw one panel per "
                    "field: the texture, the potential V, the heat kernel h_t(source, .) at each "
                    "--t, the diffusion distance map d_t(source, .) at t0.")
    p.add_argument("mesh", metavar="MESH", help=f"mesh or point-cloud file ({format_names()})")
    p.add_argument("--field", choices=FIELDS, action="extend", nargs="+", default=None,
                   help="panels to draw; repeat or list several (default: all four)")
    p.add_argument("--source", type=int, default=None,
                   help="source vertex (index in the file) of kernel and distance (default: the "
                        "first farthest-point sample)")
    p.add_argument("--kernel-t0", "--t", dest="t", type=float, nargs="+", default=None,
                   metavar="T0",
                   help="times of the kernel panels, dimensionless like --t0 (in 1/lambda_u; "
                        "default: t0/3, t0, 3 t0); --t is the older spelling")
    p.add_argument("--view", type=float, nargs=2, default=None, metavar=("ELEV", "AZIM"),
                   help="camera elevation and azimuth in degrees, z up (default: along the "
                        "mesh's thinnest principal axis)")
    p.add_argument("--no-compare", dest="compare", action="store_false",
                   help="no second row of heat kernels with V = 0")
    p.add_argument("--title", default=None, help="figure title (default: file name and settings)")
    p.add_argument("--dpi", type=int, default=150, help="resolution (default: %(default)s)")
    add_signature_options(p)
    p.add_argument("-o", "--output", metavar="OUT.png", required=True, help="output PNG file")
    p.set_defaults(run=run)


def run(args) -> int:
    from o3d_schrodinger.export import field_values, source_vertex
    from o3d_schrodinger.viz.figures import field_figure
    from o3d_schrodinger.pipeline import T0, describe

    fields = list(dict.fromkeys(args.field or FIELDS))
    if args.dpi < 10:
        raise ValueError(f"--dpi must be at least 10, got {args.dpi}")
    t0 = T0 if args.t0 is None else args.t0
    times = args.t if args.t is not None else [f * t0 for f in DEFAULT_T_FACTORS]
    for t in times:
        if not (math.isfinite(t) and t > 0):
            raise ValueError(f"--kernel-t0 (--t) values must be positive and finite, got {t!r}")
    out = Path(args.output)
    if out.suffix.lower() != ".png":
        raise ValueError(f"-o must name a .png file, got {args.output!r}")
    if not out.parent.is_dir():
        raise OSError(f"-o {args.output}: directory {out.parent} does not exist")
    options = signature_kwargs(args)
    desc = describe(args.mesh, **options)
    md = desc.mesh
    if md is None:
        raise RuntimeError(f"{args.mesh}: describe returned no checked input to draw")
    try:  # --source is an index in the file; the library's indices are the described vertices'
        src = source_vertex(desc, None if args.source is None
                            else desc.index_from_input(args.source))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"--source {args.source}: {exc}") from None
    src_input = int(md.vertex_map[src])

    colors = None
    if "texture" in fields:
        if md.colors is None:
            raise ValueError(f"{args.mesh}: the mesh has no vertex colours, so --field texture "
                             "cannot be drawn")
        colors = md.colors
    p = desc.params
    panels = []
    if "potential" in fields:
        V, info = field_values(desc, "potential")
        panels.append((f"potential V ({p['potential']})", V,
                       dict(cmap=info["cmap"], vmin=0.0, vmax=info["vmax"], label=info["label"])))
    if "distance" in fields:
        d, info = field_values(desc, "distance", source=src)
        panels.append((f"diffusion distance, t0 = {p['t0']:.3g}", d,
                       dict(cmap=info["cmap"], vmin=0.0, vmax=info["vmax"], label=info["label"],
                            mark=src)))
    if "kernel" in fields:
        rows = [("V", desc)]
        if args.compare and p["potential"] != "none":
            plain: dict[str, Any] = dict(options, potential="none")
            rows.append(("V = 0", describe(args.mesh, **plain)))
        for name, dd in rows:
            for t in times:
                h, info = field_values(dd, "kernel", source=dd.index_from_input(src_input),
                                       t0=t)
                panels.append((f"heat kernel, {name}, t0 = {t:.3g}", h,
                               dict(cmap=info["cmap"], vmin=0.0, vmax=1.0, label=info["label"],
                                    mark=src)))
    title = args.title
    if title is None:
        kind = "points" if md.triangles.shape[0] == 0 else "vertices"
        title = f"{Path(md.source).name}: {p['n_vertices']} {kind}, potential {p['potential']}"
        if any(f in fields for f in ("kernel", "distance")):
            title += f", source vertex {src_input} (cyan); t0 in units of 1/lambda_u"
    ncols: int | None = None      # kernels: one row per potential, one column per time
    starts: tuple[int, ...] = ()
    if "kernel" in fields:
        lead = len(panels) - len(times) * len(rows)
        ncols = max(len(times), lead + (colors is not None))
        starts = tuple(lead + r * len(times) for r in range(len(rows)))
    triangles = md.triangles if md.triangles.shape[0] else None
    out = field_figure(md.vertices, triangles, panels, out, colors=colors, title=title,
                       view=None if args.view is None else tuple(args.view), focus=src,
                       ncols=ncols, row_starts=starts, dpi=args.dpi)
    count = len(panels) + (colors is not None)
    print(f"{args.mesh}: {count} panels ({', '.join(fields)}) -> {out}")
    return 0
