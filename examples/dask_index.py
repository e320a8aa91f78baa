"""For large collections: index a folder of meshes on a local Dask cluster, then query it.

    python examples/dask_index.py DIR --db INDEX.sqlite [--workers N] [--query MESH]
    python examples/dask_index.py --small --out DIR          # the embedded data set, for CI

Runs ``o3d-schrodinger index DIR --db INDEX.sqlite --workers N``: ``--workers N`` (N > 1)
starts a Dask ``LocalCluster`` of N single-threaded worker processes, one shape per task, and
every finished shape is committed to SQLite by this process as it arrives (an interrupted run
loses nothing and a rerun skips what is done). The same call with ``--scheduler
tcp://HOST:PORT`` uses a running cluster instead. Then it ranks the index against one mesh
(``o3d-schrodinger query``) and writes ``query.json``.

With ``--small`` the folder is the embedded data set with two poses per class (12 shapes) and
the signatures use k = 30 eigenpairs, so the whole run takes seconds.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import time
from pathlib import Path

import o3d_schrodinger as o3s
from o3d_schrodinger.cli import main as cli


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dir", nargs="?", help="folder of meshes (labels.csv with file,class optional)")
    ap.add_argument("--db", help="index file (default: OUT/index.sqlite)")
    ap.add_argument("--workers", type=int, default=2, help="Dask worker processes (default: 2)")
    ap.add_argument("--query", help="mesh to rank the index against (default: the first file)")
    ap.add_argument("--out", default="dask-out", help="output folder")
    ap.add_argument("--small", action="store_true", help="embedded data set and small k, for CI")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    folder = Path(args.dir) if args.dir else None
    if folder is None:
        if not args.small:
            ap.error("give a DIR, or --small for the embedded data set")
        folder = o3s.write_dataset(out / "data", poses=2)
    db = Path(args.db) if args.db else out / "index.sqlite"
    options = ["--k", "30", "--samples", "20"] if args.small else []

    start = time.perf_counter()
    status = cli(["index", str(folder), "--db", str(db), "--workers", str(args.workers), *options])
    if status:
        return status
    elapsed = time.perf_counter() - start
    query = args.query or str(sorted(p for p in folder.iterdir() if p.suffix == ".ply")[0])
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        status = cli(["query", query, "--db", str(db), "-k", "5", "--json"])
    if status:
        return status
    results = json.loads(buffer.getvalue())["results"]
    print(f"indexed {folder} with {args.workers} Dask workers in {elapsed:.1f} s; "
          f"nearest to {Path(query).name}:")
    for r in results:
        print(f"  {r['distance']:8.3f}  {r['class'] or '-':12s} {r['file']}")
    (out / "query.json").write_text(json.dumps({"query": Path(query).name, "seconds": elapsed,
                                                "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
