"""Table 1 of Iglesias & Kimmel on the textured TOSCA set: V = 0 against the texture potential.

Runs the library code of ``o3d-schrodinger evaluate DIR --compare``
(:mod:`o3d_schrodinger.retrieval.measuring.evaluation`) and prints our numbers next to the paper's. The data (academic use only, never copied into the repository) is looked for in
``shared/data/tosca_textured`` beside the checkout, or wherever ``--data`` points::

    python examples/tosca_table1.py                       # all 76 shapes: takes a while
    python examples/tosca_table1.py --json table1.json --figure table1.png --workers 2

Signatures are cached (``--cache``, ``--no-cache``), so a second run only redoes the metrics.
The paper scored 73 shapes; our folder holds 76, so the counts have another denominator.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from o3d_schrodinger.retrieval.measuring.evaluation import (evaluate_folder, format_table, results_document,
                                                  write_figure, write_json)
from o3d_schrodinger.cli.options import (add_run_options, add_signature_options, run_kwargs,
                                         signature_kwargs)

DEFAULT_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "tosca_textured"

#: Table 1 of the paper (73 shapes): V = 0 against the log-gradient texture potential.
PAPER = {
    "paper V=0": {"nearest_correct": "52/73", "second_nearest_correct": "41/73",
                  "mean_within": 0.144, "mean_between": 0.291},
    "paper texture": {"nearest_correct": "65/73", "second_nearest_correct": "50/73",
                      "mean_within": 0.117, "mean_between": 0.382},
}


def build_parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, default=DEFAULT_DATA,
                   help="textured TOSCA folder with labels.csv (default: shared/data/tosca_textured "
                        "beside the checkout)")
    add_signature_options(p)
    add_run_options(p)
    p.add_argument("--json", metavar="OUT.json", help="write scores and distance matrices")
    p.add_argument("--figure", metavar="OUT.png", help="write the distance-matrix figure")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if not (args.data / "labels.csv").is_file():
        print(f"error: textured TOSCA not found at {args.data} (use --data DIR)", file=sys.stderr)
        return 1
    if args.potential == "none":
        print("error: choose a texture --potential to compare with V = 0", file=sys.stderr)
        return 1
    results, main = evaluate_folder(args.data, signature_kwargs(args),
                                    labels_csv=args.data / "labels.csv", compare=True,
                                    **run_kwargs(args))
    first = next(iter(results.values()))
    print(f"{args.data}: {len(first['files'])} meshes, {len(set(first['labels']))} classes")
    print(format_table(results))
    if args.json:
        write_json(results_document(results, main), args.json)
        print(f"wrote {args.json}")
    if args.figure:
        write_figure(results, args.figure, title="textured TOSCA: EMD distances")
        print(f"wrote {args.figure}")
    columns = {"paper V=0": PAPER["paper V=0"], "ours V=0": results["none"],
               "paper texture": PAPER["paper texture"], f"ours {args.potential}": results[args.potential]}
    print("\nnext to the paper's Table 1:")
    print(format_table(columns))
    return 0


if __name__ == "__main__":
    sys.exit(main())
