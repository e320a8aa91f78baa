"""What a signature kind costs: ``describe`` of one mesh with each kind, runs interleaved.

By default ``michael0`` of the textured TOSCA beside the checkout (52k vertices) with the texture
potential, ``signature="spectrum"`` (the default) against ``"parts"``,
one after the other ``--repeat`` times each (old, new, old, new, ...: a shared machine's load then
falls on both alike); prints the best and the median of the wall times and the stages of the
best run. ``--other-checkout DIR`` runs the first kind with the package of another checkout
(e.g. the main branch) in a child process, interleaved the same way::

    python benchmarks/signature_cost.py --repeat 5
    python benchmarks/signature_cost.py --other-checkout ../main --repeat 5
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MESH = ROOT.parent / "shared" / "data" / "tosca_textured" / "michael0.ply"

_CHILD = r"""
import json, sys, time, warnings
sys.path.insert(0, sys.argv[1])
warnings.simplefilter("ignore")
from o3d_schrodinger import describe
start = time.perf_counter()
d = describe(sys.argv[2], **json.loads(sys.argv[3]))
print(json.dumps({"wall": time.perf_counter() - start, "timings": d.timings}))
"""


def one_run(root: Path, mesh: Path, options: dict) -> dict:
    """``describe(mesh, **options)`` with the package under ``root``, in a fresh process (no
    warm caches), timed inside it."""
    out = subprocess.run([sys.executable, "-c", _CHILD, str(root), str(mesh), json.dumps(options)],
                         capture_output=True, text=True, check=True,
                         env=dict(os.environ, PYTHONWARNINGS="ignore"))
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--mesh", type=Path, default=DEFAULT_MESH)
    p.add_argument("--kinds", nargs=2, default=["spectrum", "parts"], metavar=("OLD", "NEW"))
    p.add_argument("--potential", default="log-gradient")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--other-checkout", type=Path, default=None,
                   help="run the OLD kind with this checkout's package")
    a = p.parse_args(argv)
    if not a.mesh.is_file():
        print(f"error: no mesh at {a.mesh}", file=sys.stderr)
        return 1
    roots = [a.other_checkout.resolve() if a.other_checkout else ROOT, ROOT]
    runs = {0: [], 1: []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(a.repeat):
            for i in (0, 1):
                runs[i].append(one_run(roots[i], a.mesh, {"signature": a.kinds[i],
                                                          "potential": a.potential}))
    med = {}
    for i in (0, 1):
        walls = sorted(r["wall"] for r in runs[i])
        med[i] = walls[len(walls) // 2]
        best = min(runs[i], key=lambda r: r["wall"])
        stages = ", ".join(f"{k} {v:.2f}" for k, v in best["timings"].items())
        print(f"{a.kinds[i]:>9} ({roots[i].name}): best {walls[0]:.2f} s, median {med[i]:.2f} s "
              f"of {len(walls)}; stages of the best: {stages}")
    print(f"{a.kinds[1]} / {a.kinds[0]}: {med[1] / med[0]:.2f} (medians)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
