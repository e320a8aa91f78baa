"""Benchmark (not a test): the eigenvalues-only solve's windows against the full solve.

The windows ``memory.plan`` falls back to where the default eigen-solve does not fit the
available memory (``memory.WINDOWS``): for each, ``eigenpairs(K, k, mass=M, vectors=False,
window=w)`` on the cotangent ``K, M`` of one mesh, its block-column solves, its time and its
largest relative eigenvalue difference from the full solve's (``window`` none, with the
eigenvectors), in one process, one after the other.

Run::

    python benchmarks/bench_windows.py ../shared/data/tosca_textured/michael0.ply [--factor cvxopt]
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main(argv=None):
    import numpy as np
    import open3d as o3d

    from o3d_schrodinger import memory
    from o3d_schrodinger.discretization.operators import cotangent_laplacian
    from o3d_schrodinger.spectral.spectrum import eigenpairs, solver_threads

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mesh", type=Path)
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--factor", default="auto")
    args = ap.parse_args(argv)
    m = o3d.io.read_triangle_mesh(str(args.mesh))
    K, mass = cotangent_laplacian(np.asarray(m.vertices), np.asarray(m.triangles), backend="numpy")
    messages = []

    class Keep(logging.Handler):
        def emit(self, record):
            messages.append(record.getMessage())
    log = logging.getLogger("o3d_schrodinger")
    log.addHandler(Keep())
    log.setLevel(logging.DEBUG)
    ref = None
    for w in (None, *memory.WINDOWS):
        messages.clear()
        start = time.perf_counter()
        vals, _ = eigenpairs(K, args.k, mass=mass, threads=solver_threads("auto"),
                             vectors=w is None, window=w, factor=args.factor)
        seconds = time.perf_counter() - start
        found = [re.search(r"'solves': (\d+)", x) for x in messages if "Krylov-Schur" in x]
        ref = vals if ref is None else ref
        rel = float(np.max(np.abs(vals[1:] - ref[1:]) / ref[1:]))
        print(json.dumps({"n": K.shape[0], "window": w, "seconds": round(seconds, 2),
                          "solves": int(found[-1].group(1)) if found and found[-1] else None,
                          "max_rel_vs_full": rel}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
