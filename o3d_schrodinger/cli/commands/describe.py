"""``o3d-schrodinger describe MESH -o OUT.npz``: the signature of one mesh."""

from __future__ import annotations

import sys
from pathlib import Path

from o3d_schrodinger.io.formats import format_names
from o3d_schrodinger.cli.options import add_signature_options, signature_kwargs


def add_parser(sub):
    p = sub.add_parser("describe", help="Schrodinger diffusion signature of one mesh",
                       description="Compute the signature of MESH and write it to OUT.npz "
                                   "(signature, eigenvalues, samples, potential, intensity, params).")
    p.add_argument("mesh", metavar="MESH", help=f"mesh or point-cloud file ({format_names()})")
    add_signature_options(p)
    p.add_argument("-o", "--output", metavar="OUT.npz", required=True, help="output file (.npz is appended when missing; a folder gets MESH's name)")
    p.add_argument("--timings", action="store_true", help="print each stage's time")
    p.add_argument("--eigenvectors", action="store_true",
                   help="also write the eigenvectors (n k values; o3d_schrodinger.load then gives "
                        "the whole description back)")
    p.set_defaults(run=run)


def output_path(output, mesh) -> Path:
    """Where ``-o`` writes: a folder gets ``<mesh stem>.npz`` inside it, a name without the
    ``.npz`` suffix gets it appended (as ``numpy.savez`` would, but said here)."""
    out = Path(output)
    if out.is_dir():
        return out / (Path(mesh).stem + ".npz")
    return out if out.suffix.lower() == ".npz" else out.with_name(out.name + ".npz")


def run(args) -> int:
    from o3d_schrodinger.pipeline import describe

    output = output_path(args.output, args.mesh)
    # without --eigenvectors the eigen-solve keeps none unless the signature reads them, and the
    # file holds none: a description o3s.load reads back (its eigenvectors None)
    desc = describe(args.mesh, **signature_kwargs(args), keep_eigenvectors=args.eigenvectors)
    desc.save(output, eigenvectors=args.eigenvectors)
    args.output = str(output)
    p = desc.params
    print(f"{args.mesh}: {p['n_vertices']} vertices, potential {p['potential']}, backend "
          f"{p['backend']}, lambda_1..k = {desc.eigenvalues[0]:.4g}..{desc.eigenvalues[-1]:.4g} -> "
          f"{args.output}")
    if args.timings:
        for stage, sec in desc.timings.items():
            print(f"  {stage:<10} {sec * 1000:9.1f} ms", file=sys.stdout)
    return 0
