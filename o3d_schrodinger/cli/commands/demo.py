"""``o3d-schrodinger demo [--out DIR]``: the embedded data set, V = 0 against texture, end to end.

Writes ``DIR/data`` (one PLY per shape and ``labels.csv``), runs ``evaluate --compare`` on it,
prints the side-by-side table and writes ``DIR/results.json``, ``DIR/distance_matrices.png``
and ``DIR/zebra_fields.png`` (a zebra's texture, its potential and heat kernels from one
source at three times).
"""

from __future__ import annotations

from pathlib import Path

from o3d_schrodinger.cli.options import add_run_options, add_signature_options, signature_kwargs
from o3d_schrodinger.cli.commands.evaluate import compare_and_report

#: Multiples of the signature's diffusion time shown in the heat-kernel panels.
HEAT_TIMES = (0.5, 2.0, 8.0)
FIELD_SHAPE = "zebra1.ply"


def add_parser(sub):
    p = sub.add_parser("demo", help="embedded textured data set: V = 0 against the texture potential",
                       description="Write the embedded data set (horse and zebra share their "
                                   "geometry), compare V = 0 with the texture potential and write "
                                   "results.json and figures.")
    p.add_argument("--out", metavar="DIR", default="o3ds-demo",
                   help="output folder (default: ./%(default)s)")
    add_signature_options(p)
    add_run_options(p)
    p.set_defaults(run=run)


def field_figure_data(path, params):
    """Vertices, triangles, colours, the ``(title, values)`` fields of the zebra figure and the
    heat source (the vertex nearest the centroid)."""
    import numpy as np

    from o3d_schrodinger.spectral.diffusion import heat_kernel
    from o3d_schrodinger.pipeline import describe

    desc = describe(path, **params)
    md = desc.mesh
    v = md.vertices
    src = int(np.argmin(np.linalg.norm(v - v.mean(axis=0), axis=1)))   # mid-body, not a tip
    t = desc.params["t"]
    fields = [(f"potential V ({desc.params['potential']})", desc.potential)]
    for m in HEAT_TIMES:
        fields.append((f"heat kernel, {m:g} x signature t",
                       heat_kernel(desc.eigenvalues, desc.eigenvectors, [src], m * t,
                                   shifted=True)[0]))
    return v, md.triangles, md.colors, fields, src


def run(args) -> int:
    from o3d_schrodinger.retrieval.measuring.datasets import write_dataset
    from o3d_schrodinger.viz.figures import field_figure

    out = Path(args.out)
    if args.potential == "none":
        raise ValueError("demo compares V = 0 with a texture potential: choose a --potential "
                         "other than 'none'")
    data = write_dataset(out / "data")
    print(f"wrote the embedded data set to {data}")
    from o3d_schrodinger.signature.kinds import kind_of

    compare_and_report(data, data / "labels.csv", args,
                       title=f"embedded data set: {kind_of(args.signature).distance}",
                       json_path=out / "results.json", figure_path=out / "distance_matrices.png")
    params = signature_kwargs(args)
    v, t, c, fields, src = field_figure_data(data / FIELD_SHAPE, params)
    field_figure(v, t, fields, out / "zebra_fields.png", colors=c,
                 title=f"{FIELD_SHAPE}: texture, potential and heat kernels from vertex {src}")
    print(f"wrote {out / 'zebra_fields.png'}")
    return 0
