"""``o3d-schrodinger index DIR --db FILE.sqlite``: signatures of a folder of meshes into SQLite.

Parses the options and prints; the work is :func:`~o3d_schrodinger.retrieval.running.indexing.index_folder` on an
:class:`~o3d_schrodinger.retrieval.running.executor.Executor`.

Incremental: files already indexed with the same bytes are skipped, changed files replaced.
Shapes are keyed by their path relative to the folder of FILE.sqlite, and ``query`` names them
as they were given here (DIR/NAME). Files without a class in the labels are counted in the
summary and listed on stderr. Each shape is committed
by this process as soon as its signature arrives, so an interrupted run (Ctrl-C, SIGTERM,
SIGKILL) loses nothing finished and a rerun completes it. Signatures are computed here
(``--workers 1``), on a pool of worker processes (``--workers N``, default: the usable CPUs;
a worker that crashes costs only its own file, the others go on on a fresh worker) or on a
running Dask cluster (``--scheduler tcp://HOST:PORT``; its workers must see the mesh files
under the same absolute paths). A file that fails never costs another file its entry.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from o3d_schrodinger.cli.options import add_signature_options, signature_kwargs
from o3d_schrodinger.io.formats import input_suffixes


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def add_parser(sub):
    p = sub.add_parser("index", help="index the signatures of a folder of meshes in SQLite",
                       description="Compute the signature of every mesh in DIR and store it, with "
                                   "its class and the parameters, in FILE.sqlite.")
    p.add_argument("dir", metavar="DIR", help="folder of meshes and point clouds ("
                   + " ".join(input_suffixes()) + ")")
    p.add_argument("--db", metavar="FILE.sqlite", required=True, help="index file (created if missing)")
    p.add_argument("--labels", metavar="CSV", default=None,
                   help="CSV with columns file,class (default: DIR/labels.csv when present)")
    add_signature_options(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                       help="worker processes, one shape each (default: the usable CPUs, as for "
                            "evaluate; 1 = in this process)")
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="compute on the running Dask cluster at ADDRESS (tcp://HOST:PORT)")
    p.add_argument("--new", action="store_true",
                   help="discard what FILE.sqlite holds and start a new index (needed to change "
                        "the signature options of an existing index)")
    p.add_argument("--prune", action="store_true",
                   help="remove indexed shapes whose file no longer exists (without it, they are "
                        "kept and a warning counts them)")
    p.set_defaults(run=run)


def _print_failure(name, message, removed):
    gone = " (its previous entry is removed)" if removed else ""
    print(f"failed: {name}: {message}{gone}", file=sys.stderr, flush=True)


def run(args) -> int:
    import contextlib

    from o3d_schrodinger.retrieval.running.executor import open_executor
    from o3d_schrodinger.retrieval.running.indexing import index_folder

    if not Path(args.dir).is_dir():
        raise ValueError(f"DIR must be a folder of mesh files, got {args.dir!r}")
    with contextlib.ExitStack() as stack:
        executor = None
        if args.scheduler:
            try:
                executor = stack.enter_context(open_executor(scheduler=args.scheduler))
            except OSError as exc:
                raise OSError(f"--scheduler {exc}") from exc
            except ImportError as exc:
                raise ValueError("--scheduler needs Dask: pip install 'dask[distributed]'") from exc
        res = index_folder(args.dir, args.db, signature_kwargs(args), labels=args.labels,
                           executor=executor, workers=args.workers, new=args.new,
                           prune=args.prune, on_failure=_print_failure)
    extra = f", {res.relabelled} relabelled" if res.relabelled else ""
    extra += f", {len(res.pruned)} pruned" if res.pruned else ""
    unlabelled = f", {len(res.unlabelled)} of them without a class" if res.unlabelled else ""
    print(f"{args.db}: {res.added} added, {res.replaced} replaced, {res.skipped} skipped"
          f"{extra}, {len(res.failed)} failed; {res.total} shapes indexed{unlabelled}")
    if res.unlabelled:
        shown = ", ".join(res.unlabelled[:5]) + (", ..." if len(res.unlabelled) > 5 else "")
        print(f"without a class: {shown} (labels: --labels CSV or DIR/labels.csv with the "
              "columns file,class)", file=sys.stderr)
    return 1 if res.failed else 0
