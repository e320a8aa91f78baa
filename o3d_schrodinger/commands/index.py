"""``o3d-schrodinger index DIR --db FILE.sqlite``: signatures of a folder of meshes into SQLite.

Incremental: files already indexed with the same bytes are skipped, changed files replaced.
Each shape is committed by this process as soon as its signature arrives, so an interrupted
run loses nothing finished and a rerun completes it. Signatures are computed here one by one
(default), on a local Dask cluster (``--workers N``; a process pool without Dask) or on a
running Dask cluster (``--scheduler tcp://HOST:PORT``; its workers must see the mesh files
under the same absolute paths).
"""

from __future__ import annotations

import logging
import sys
import warnings
from collections import Counter
from pathlib import Path

from .common import add_signature_options, signature_kwargs

log = logging.getLogger(__name__)


def add_parser(sub):
    p = sub.add_parser("index", help="index the signatures of a folder of meshes in SQLite",
                       description="Compute the signature of every mesh in DIR and store it, with "
                                   "its class and the parameters, in FILE.sqlite.")
    p.add_argument("dir", metavar="DIR", help="folder of mesh files")
    p.add_argument("--db", metavar="FILE.sqlite", required=True, help="index file (created if missing)")
    p.add_argument("--labels", metavar="CSV", default=None,
                   help="CSV with columns file,class (default: DIR/labels.csv when present)")
    add_signature_options(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1, metavar="N",
                       help="N > 1: compute on a local Dask cluster of N single-threaded processes "
                            "(a process pool when Dask is not installed)")
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="compute on the running Dask cluster at ADDRESS (tcp://HOST:PORT)")
    p.add_argument("--new", action="store_true",
                   help="discard what FILE.sqlite holds and start a new index (needed to change "
                        "the signature options of an existing index)")
    p.set_defaults(run=run)


def _one_line(exc) -> str:
    text = " ".join(str(exc).split("\n")[0].split())
    return text or type(exc).__name__


def rewarn(result) -> None:
    """Raise again here the warnings :func:`signature_task` caught, naming the file."""
    name = result["file"]
    for category, message in result.get("warnings", ()):
        warnings.warn(message if name in message else f"{name}: {message}", category, stacklevel=2)


def _serial(paths, params):
    from ..collection import signature_task

    for path in paths:
        try:
            yield path, signature_task(str(path), params)
        except Exception as exc:  # one bad mesh must not stop the others
            log.debug("%s failed", path, exc_info=True)
            yield path, exc


def _on_dask(client, paths, params):
    """Map the task over ``paths`` on ``client``; yield ``(path, result or exception)`` as each ends."""
    from distributed import as_completed

    from ..collection import signature_task

    futures = client.map(signature_task, [str(p) for p in paths], params=params)
    path_of = {f.key: p for f, p in zip(futures, paths)}
    try:
        for fut in as_completed(futures):
            try:
                yield path_of[fut.key], fut.result()
            except Exception as exc:
                yield path_of[fut.key], exc
            finally:
                fut.release()
    finally:  # interrupted: drop what is still queued
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)


def _quiet_dask():
    """Dask logs at INFO on its own handler; keep that for ``-v`` only."""
    if not logging.getLogger().isEnabledFor(logging.INFO):
        logging.getLogger("distributed").setLevel(logging.WARNING)


def _local_dask(paths, params, workers):
    from distributed import Client, LocalCluster

    _quiet_dask()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        yield from _on_dask(client, paths, params)


def _remote_dask(paths, params, address):
    try:
        from distributed import Client
    except ImportError as exc:
        raise ValueError("--scheduler needs Dask: pip install 'dask[distributed]'") from exc
    _quiet_dask()
    try:  # connect timeout: dask config distributed.comm.timeouts.connect (default 30 s)
        client = Client(address)
    except OSError as exc:
        raise OSError(f"--scheduler {address}: cannot connect ({_one_line(exc)})") from exc
    with client:
        yield from _on_dask(client, paths, params)


def _process_pool(paths, params, workers):
    """Without Dask: a pool of ``spawn`` processes (as in ``compute_signatures``), each result
    yielded as it ends so that it is committed at once and one bad mesh stops nothing."""
    import concurrent.futures as cf
    import multiprocessing

    from ..collection import signature_task

    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=min(workers, len(paths)), mp_context=ctx) as pool:
        futures = {pool.submit(signature_task, str(p), params): p for p in paths}
        try:
            for fut in cf.as_completed(futures):
                try:
                    yield futures[fut], fut.result()
                except Exception as exc:
                    yield futures[fut], exc
        finally:
            for fut in futures:
                fut.cancel()


def _results(paths, params, args):
    if not paths:
        return iter(())
    if args.scheduler:
        return _remote_dask(paths, params, args.scheduler)
    if args.workers > 1:
        try:
            import distributed  # noqa: F401
        except ImportError:
            log.info("Dask is not installed: using a process pool of %d workers", args.workers)
            return _process_pool(paths, params, args.workers)
        return _local_dask(paths, params, args.workers)
    return _serial(paths, params)


def run(args) -> int:
    from ..collection import list_meshes, read_labels
    from ..index import SignatureIndex

    folder = Path(args.dir)
    if not folder.is_dir():
        raise ValueError(f"DIR must be a folder of mesh files, got {args.dir!r}")
    if args.workers < 1:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    label_file = Path(args.labels) if args.labels else folder / "labels.csv"
    labels = read_labels(label_file) if args.labels or label_file.is_file() else {}
    paths = [Path(p).absolute() for p in list_meshes(folder)]  # keep link names
    params = signature_kwargs(args)
    counts, failed = Counter(), []
    with SignatureIndex(args.db, params, new=args.new) as idx:
        todo, skipped = idx.plan(paths)
        relabelled = idx.set_classes({p.name: labels[p.name] for p in skipped if p.name in labels})
        log.info("%d mesh files: %d to compute, %d already indexed", len(paths), len(todo), len(skipped))
        for path, outcome in _results(todo, params, args):
            if isinstance(outcome, BaseException):  # a changed file that now fails loses its entry
                failed.append(path.name)
                gone = " (its previous entry is removed)" if idx.remove(path.name) else ""
                print(f"failed: {path.name}: {_one_line(outcome)}{gone}", file=sys.stderr, flush=True)
                continue
            rewarn(outcome)
            what = idx.add(outcome, label=labels.get(outcome["file"]))
            counts[what] += 1
            log.info("%s %s", what, outcome["file"])
        total = len(idx)
    extra = f", {relabelled} relabelled" if relabelled else ""
    print(f"{args.db}: {counts['added']} added, {counts['replaced']} replaced, {len(skipped)} skipped"
          f"{extra}, {len(failed)} failed; {total} shapes indexed")
    return 1 if failed else 0
