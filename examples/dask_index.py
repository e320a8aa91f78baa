"""For large collections: index a folder of meshes on a local Dask cluster, then query it.

    python examples/dask_index.py DIR --db INDEX.sqlite [--workers N] [--query MESH]
    python examples/dask_index.py --small --out DIR          # the embedded data set, for CI

Starts a Dask ``LocalCluster`` of N single-threaded worker processes
(``open_executor("dask-local")``) and runs ``o3s.index_folder`` on it, the
library code of ``o3d-schrodinger index DIR --db INDEX.sqlite --scheduler ADDRESS``: one shape
per task, every finished shape committed to SQLite by this process as it arrives (an
interrupted run loses nothing and a rerun skips what is done). Give
``--scheduler tcp://HOST:PORT`` to use a running cluster instead (its workers must see the
files at the same paths). Then it ranks the index against one mesh (what
``o3d-schrodinger query`` does) and writes ``query.json``.

With ``--small`` the folder is the embedded data set with two poses per class (12 shapes) and
the signatures use k = 30 eigenpairs, so the whole run takes seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import o3d_schrodinger as o3s
from o3d_schrodinger.retrieval.running.executor import open_executor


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
    params = {"k": 30, "samples": 20} if args.small else {}

    start = time.perf_counter()
    mode = "dask" if args.scheduler else "dask-local"
    with open_executor(mode, workers=args.workers, scheduler=args.scheduler) as executor:
        summary = o3s.index_folder(folder, db, params, executor=executor)
        workers = executor.workers
    if summary.failed:
        for name, message in summary.failed:
            print(f"failed: {name}: {message}", file=sys.stderr)
        return 1
    print(f"{db}: {summary.added} added, {summary.replaced} replaced, {summary.skipped} skipped; "
          f"{summary.total} shapes indexed")
    elapsed = time.perf_counter() - start
    query = args.query or str(sorted(p for p in folder.iterdir() if p.suffix == ".ply")[0])
    with o3s.open_index(db) as index:   # a file, an indexed key or a Description
        results = index.query(query, 5)
    print(f"indexed {folder} with {workers} Dask workers in {elapsed:.1f} s; "
          f"nearest to {Path(query).name}:")
    for r in results:
        print(f"  {r['distance']:8.3f}  {r['class'] or '-':12s} {r['file']}")
    (out / "query.json").write_text(json.dumps({"query": Path(query).name, "seconds": elapsed,
                                                "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
