"""``o3d-schrodinger index DIR --db FILE.sqlite``: signatures of a folder of meshes into SQLite.

Incremental: files already indexed with the same bytes are skipped, changed files replaced.
Shapes are keyed by their path relative to the folder of FILE.sqlite. Each shape is committed
by this process as soon as its signature arrives, so an interrupted run (Ctrl-C, SIGTERM,
SIGKILL) loses nothing finished and a rerun completes it. Signatures are computed here
(``--workers 1``), on a pool of worker processes (``--workers N``, default: the usable CPUs;
a worker that crashes costs only its own file, the others go on on a fresh worker) or on a
running Dask cluster (``--scheduler tcp://HOST:PORT``; its workers must see the mesh files
under the same absolute paths). A file that fails never costs another file its entry.
"""

from __future__ import annotations

import argparse
import logging
import sys
import warnings
from collections import Counter
from pathlib import Path

from .common import add_signature_options, signature_kwargs

log = logging.getLogger(__name__)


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
    p.add_argument("dir", metavar="DIR", help="folder of mesh files")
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
    """A :class:`~o3d_schrodinger.executor.WorkerPool`: each result yielded as it ends so that
    it is committed at once; a worker crash is that file's failure only."""
    from ..collection import signature_task
    from ..executor import WorkerPool

    with WorkerPool(min(workers, len(paths))) as pool:
        tasks = [((str(p), params), {}) for p in paths]
        for i, outcome in pool.run(signature_task, tasks, [str(p) for p in paths]):
            yield paths[i], outcome


def _results(paths, params, args):
    from ..executor import default_workers

    if not paths:
        return iter(())
    if args.scheduler:
        return _remote_dask(paths, params, args.scheduler)
    workers = args.workers if args.workers is not None else default_workers()
    if workers > 1 and len(paths) > 1:
        return _process_pool(paths, params, workers)
    return _serial(paths, params)


def run(args) -> int:
    from ..collection import _Progress, list_meshes, read_labels
    from ..index import SignatureIndex

    folder = Path(args.dir)
    if not folder.is_dir():
        raise ValueError(f"DIR must be a folder of mesh files, got {args.dir!r}")
    label_file = Path(args.labels) if args.labels else folder / "labels.csv"
    labels = read_labels(label_file) if args.labels or label_file.is_file() else {}
    paths = [Path(p).absolute() for p in list_meshes(folder)]  # keep link names
    params = signature_kwargs(args)
    counts, failed = Counter(), []
    with SignatureIndex(args.db, params, new=args.new) as idx:
        pruned = idx.prune() if args.prune else []
        todo, skipped = idx.plan(paths)
        relabelled = idx.set_classes({idx.key(p): labels[p.name] for p in skipped if p.name in labels})
        log.info("%d mesh files: %d to compute, %d already indexed", len(paths), len(todo), len(skipped))
        bar = _Progress(len(todo), bool(getattr(sys.stderr, "isatty", lambda: False)()))
        try:
            for path, outcome in _results(todo, params, args):
                bar.step()
                if isinstance(outcome, BaseException):  # this file's own stale entry only
                    failed.append(path.name)
                    gone = " (its previous entry is removed)" if idx.remove(idx.key(path)) else ""
                    if bar.enabled:
                        sys.stderr.write("\n")
                    print(f"failed: {path.name}: {_one_line(outcome)}{gone}", file=sys.stderr, flush=True)
                    continue
                rewarn(outcome)
                what = idx.add({**outcome, "path": str(path)}, label=labels.get(path.name))
                counts[what] += 1
                log.info("%s %s", what, outcome["file"])
        finally:
            bar.close()
        missing = [] if args.prune else idx.missing()
        if missing:
            shown = ", ".join(missing[:3]) + (", ..." if len(missing) > 3 else "")
            warnings.warn(f"{args.db}: {len(missing)} indexed shapes have no file any more "
                          f"({shown}); `index --prune` removes them", UserWarning, stacklevel=2)
        digests = Counter(idx.digests().values())
        twice = sum(n - 1 for n in digests.values() if n > 1)
        if twice:
            warnings.warn(f"{args.db}: {twice} indexed shapes have the same bytes as another "
                          "indexed file (the same shape under two names)", UserWarning, stacklevel=2)
        total = len(idx)
    extra = f", {relabelled} relabelled" if relabelled else ""
    extra += f", {len(pruned)} pruned" if pruned else ""
    print(f"{args.db}: {counts['added']} added, {counts['replaced']} replaced, {len(skipped)} skipped"
          f"{extra}, {len(failed)} failed; {total} shapes indexed")
    return 1 if failed else 0
