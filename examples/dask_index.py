"""For large collections: index a folder of meshes on a local Dask cluster, then query it.

    python examples/dask_index.py DIR --db INDEX.sqlite [--workers N] [--query MESH]
    python examples/dask_index.py --small --out DIR          # the embedded data set, for CI

Starts a Dask ``LocalCluster`` of N single-threaded worker processes and runs
``o3d-schrodinger index DIR --db INDEX.sqlite --scheduler ADDRESS`` against it: one shape per
task, every finished shape committed to SQLite by this process as it arrives (an interrupted
run loses nothing and a rerun skips what is done). Give ``--scheduler tcp://HOST:PORT`` to use
a running cluster instead (its workers must see the files at the same paths). Then it ranks
the index against one mesh (``o3d-schrodinger query``) and writes ``query.json``.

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
    ap.add_argument("--scheduler", help="address of a running Dask scheduler (default: start a "
                                        "LocalCluster of --workers processes)")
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
    with contextlib.ExitStack() as stack:
        address = args.scheduler
        if address is None:
            from dask.distributed import LocalCluster

            cluster = stack.enter_context(LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                                       processes=True, dashboard_address=None))
            address = cluster.scheduler_address
        status = cli(["index", str(folder), "--db", str(db), "--scheduler", address, *options])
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
