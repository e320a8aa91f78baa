"""The units of the part distances of the ``both`` and ``parts`` signatures, measured on a folder.

A kind whose distance adds parts of different units divides each part by a fixed unit, so that
a pair's distance depends on that pair alone (never on the rest of a collection). The units are
*measured*, once: the median of each part's distance over the pairs of a development folder,
with the default options (the texture potential), rounded to one significant digit. They are
units, not tuned weights: they make a typical difference between two objects count 1 in each
part, and nothing here looks at labels.

This script prints what the current code measures on a folder (by default the real-scan
development set beside the checkout), beside the constants in the code
(:data:`o3d_schrodinger.signature.both.PART_UNITS`,
:data:`o3d_schrodinger.signature.parts.PART_SCALES`)::

    python benchmarks/kind_units.py [../shared/data/real_dev] [--json units.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
DEFAULT = ROOT.parent / "shared" / "data" / "real_dev"


def one_digit(x: float) -> float:
    """``x`` rounded to one significant digit."""
    return float(f"{x:.0e}") if x > 0 else 0.0


def main(argv=None) -> int:
    from o3d_schrodinger import describe
    from o3d_schrodinger.signature.both import PART_UNITS, part_distances as both_parts
    from o3d_schrodinger.signature.parts import PART_NAMES, PART_SCALES
    from o3d_schrodinger.signature.parts import part_distances as parts_parts

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("folder", nargs="?", type=Path, default=DEFAULT)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    files = sorted(f for f in a.folder.glob("*.ply"))
    if len(files) < 3:
        print(f"error: fewer than 3 PLY files in {a.folder}", file=sys.stderr)
        return 1
    both, parts, bins = [], [], None
    for f in files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = describe(f, signature="both", keep_eigenvectors=False)
            both.append(d.signature)
            bins = d.params["bins"]
            parts.append(describe(f, signature="parts", keep_eigenvectors=False).signature)
        print(f"described {f.name}", file=sys.stderr)
    off = ~np.eye(len(files), dtype=bool)
    out = {"folder": str(a.folder), "files": len(files), "both": {}, "parts": {}}
    for name, D in both_parts(np.array(both), np.array(both), bins=bins).items():
        med = float(np.median(D[off]))
        out["both"][name] = {"median": med, "unit": one_digit(med), "in_code": PART_UNITS[name]}
    P = parts_parts(np.array(parts), np.array(parts))
    for name in PART_NAMES:
        med = float(np.median(P[name][off]))
        out["parts"][name] = {"median": med, "unit": one_digit(med), "in_code": PART_SCALES[name]}
    for kind in ("both", "parts"):
        for name, row in out[kind].items():
            print(f"{kind:6s} {name:10s} median {row['median']:.4g}  one digit {row['unit']:g}  "
                  f"in the code {row['in_code']:g}")
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
