"""``o3d-schrodinger describe MESH -o OUT.npz``: the signature of one mesh."""

from __future__ import annotations

import sys

from .common import add_signature_options, signature_kwargs


def add_parser(sub):
    p = sub.add_parser("describe", help="Schrodinger diffusion signature of one mesh",
                       description="Compute the signature of MESH and write it to OUT.npz "
                                   "(signature, eigenvalues, samples, potential, intensity, params).")
    p.add_argument("mesh", metavar="MESH", help="mesh file Open3D reads (PLY, OBJ, OFF, ...)")
    add_signature_options(p)
    p.add_argument("-o", "--output", metavar="OUT.npz", required=True, help="output file")
    p.add_argument("--timings", action="store_true", help="print each stage's time")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..pipeline import describe

    desc = describe(args.mesh, **signature_kwargs(args))
    desc.save(args.output)
    p = desc.params
    print(f"{args.mesh}: {p['n_vertices']} vertices, potential {p['potential']}, backend "
          f"{p['backend']}, lambda_1..k = {desc.eigenvalues[0]:.4g}..{desc.eigenvalues[-1]:.4g} -> "
          f"{args.output}")
    if args.timings:
        for stage, sec in desc.timings.items():
            print(f"  {stage:<10} {sec * 1000:9.1f} ms", file=sys.stdout)
    return 0
