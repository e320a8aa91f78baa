"""A folder into an index: the signatures an index lacks computed on an executor and stored.

:func:`index_folder` plans with the index (:meth:`~o3d_schrodinger.retrieval.storing.index.SignatureIndex.plan`:
only new or changed files), runs the signature tasks
(:func:`~o3d_schrodinger.retrieval.running.collection.signature_task`) on any executor and
commits each shape as it arrives.
"""

from __future__ import annotations

import logging
import os
import warnings
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from o3d_schrodinger.retrieval.running.collection import (Progress, largest_first, list_meshes,
                                                          read_labels, rewarn, signature_task,
                                                          task_params)
from o3d_schrodinger.errors import user_stacklevel
from o3d_schrodinger.retrieval.running.executor import open_executor
from o3d_schrodinger.retrieval.storing.index import SignatureIndex

__all__ = ["IndexSummary", "index_folder"]

log = logging.getLogger(__name__)


@dataclass
class IndexSummary:
    """What :func:`index_folder` did.

    Attributes
    ----------
    added, replaced, skipped, relabelled : int
        Shapes new in the index, rewritten because their file changed, left as they were
        (same bytes), and left but given another class.
    pruned : list of str
        Keys removed because their file is gone (``prune=True``).
    failed : list of (str, str)
        ``(file name, one-line error)`` of each file whose signature could not be computed.
    missing : list of str
        Keys whose file is gone, kept (``prune=False``).
    duplicates : int
        Indexed shapes with the same bytes as another indexed file.
    unlabelled : list of str
        Files of the folder whose indexed shape has no class (not in the labels, or no labels
        at all); when a labels table was given or found, a ``UserWarning`` names them.
    total : int
        Shapes in the index afterwards.
    weights : dict or None
        The weights the index's queries use unless told otherwise
        (:attr:`~o3d_schrodinger.retrieval.storing.index.SignatureIndex.weights`: a task, or
        weights learned from its labels), None when none are stored.
    """

    added: int = 0
    replaced: int = 0
    skipped: int = 0
    relabelled: int = 0
    pruned: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    missing: list = field(default_factory=list)
    duplicates: int = 0
    unlabelled: list = field(default_factory=list)
    total: int = 0
    weights: dict | None = None


def _one_line(exc) -> str:
    text = " ".join(str(exc).split("\n")[0].split())
    return text or type(exc).__name__


def _folder_labels(folder: Path, labels) -> dict:
    if isinstance(labels, dict):
        return dict(labels)
    label_file = Path(os.fspath(labels)) if labels is not None else folder / "labels.csv"
    return read_labels(label_file) if labels is not None or label_file.is_file() else {}


def index_folder(folder, db, params=None, *, labels=None, executor=None, workers=None, new=False,
                 prune=False, progress=None, on_failure=None, weights=None) -> IndexSummary:
    """Compute the signature of every mesh in ``folder`` that ``db`` lacks, and store it.

    Incremental: files already indexed with the same bytes are skipped, changed files replaced.
    Each shape is committed as soon as its signature arrives (an interrupted run loses nothing
    finished; a rerun completes it), and a file that fails never costs another file its entry:
    its own stale entry is removed and the others go on.

    Parameters
    ----------
    folder : path-like
        Folder of mesh files (:func:`~o3d_schrodinger.retrieval.running.collection.list_meshes`).
    db : path-like
        Index file, created when missing (:class:`SignatureIndex`).
    params : dict, optional
        :func:`~o3d_schrodinger.describe` keywords of the index; default: those ``db`` was built
        with when it exists, else describe's defaults (``{}``).
    labels : path-like or dict, optional
        A labels CSV (``file,class``) or ``{file name: class}``; default ``folder/labels.csv``
        when present.
    executor : Executor, optional
        Where signatures are computed (:mod:`~o3d_schrodinger.retrieval.running.executor`; any mode). Default:
        one opened for this call from ``workers``.
    workers : int, optional
        Processes of that default executor (default: the usable CPUs; ``1``: this process).
    new : bool
        Discard what ``db`` holds (needed to change the parameters of an index).
    prune : bool
        Remove indexed shapes whose file no longer exists; without it they are kept and one
        ``UserWarning`` counts them.
    progress : bool, optional
        Progress bar on stderr; ``None``: when stderr is a terminal.
    on_failure : callable, optional
        ``on_failure(name, message, removed)`` as each file fails (``removed``: its previous
        entry was deleted); default: a log record at WARNING.
    weights : str, optional
        The weights the index's queries use unless told otherwise (``"parts"`` indexes): a
        task, or ``"learn"``: weights fitted to the labels of the indexed shapes after the
        run (:meth:`~o3d_schrodinger.retrieval.storing.index.SignatureIndex.set_weights`).
        Default: as stored; an index whose weights were learned refits them whenever a run
        adds, replaces, relabels or prunes a shape.

    Returns
    -------
    IndexSummary

    Notes
    -----
    Each shape is stored under its path relative to the index file's folder (the key) and
    with the path as given here (``folder`` joined with the file name), which query results
    report as their ``file``.

    Examples
    --------
    >>> import os, tempfile
    >>> import o3d_schrodinger as o3s
    >>> folder = tempfile.mkdtemp()
    >>> _ = o3s.write_dataset(folder, poses=1)
    >>> db = os.path.join(folder, "index.sqlite")
    >>> summary = o3s.index_folder(folder, db, dict(k=20, samples=10), workers=1)
    >>> summary.total, summary.unlabelled
    (6, [])
    >>> with o3s.open_index(db) as index:
    ...     best = index.query(os.path.join(folder, "zebra0.ply"), k=2)
    >>> best[0]["file"] == os.path.join(folder, "zebra0.ply"), round(best[0]["distance"], 9)
    (True, 0.0)
    """
    from o3d_schrodinger import memory
    from o3d_schrodinger.discretization.opencl import prepare_environment

    folder = Path(os.fspath(folder))
    if not folder.is_dir():
        raise ValueError(f"must be a folder of mesh files, got {os.fspath(folder)!r}")
    memory.available()  # a bad O3DS_MEMORY is one error now, not one per file
    if params is None:
        params = {}
        if not new and Path(os.fspath(db)).is_file():
            with SignatureIndex(db) as existing:
                params = dict(existing.params)
    prepare_environment()
    table = _folder_labels(folder, labels)
    _check_weights(weights, params, table, folder)
    listed = list_meshes(folder)                                # as given: folder / name
    paths = [Path(p).absolute() for p in listed]  # keep link names
    given = {p: str(q) for p, q in zip(paths, listed)}
    if on_failure is None:
        def on_failure(name, message, removed):
            log.warning("failed: %s: %s%s", name, message,
                        " (its previous entry is removed)" if removed else "")
    out = IndexSummary()
    counts: Counter[str] = Counter()
    with SignatureIndex(db, params, new=new) as idx:
        out.pruned = idx.prune() if prune else []
        todo, skipped = idx.plan(paths)
        out.skipped = len(skipped)
        out.relabelled = idx.set_classes({idx.key(p): table[p.name] for p in skipped
                                          if p.name in table})
        idx.set_paths({idx.key(p): given[p] for p in skipped})
        log.info("%d mesh files: %d to compute, %d already indexed", len(paths), len(todo),
                 len(skipped))
        bar = Progress(len(todo), progress)
        own = executor is None and bool(todo)
        ex = open_executor(workers=workers, tasks=len(todo)) if own else executor
        try:
            if todo:
                todo = [todo[j] for j in largest_first(todo, ex)]
                tasks: list[tuple[tuple, dict]] = [((str(p), task_params(params, ex)), {})
                                                   for p in todo]
                for i, outcome in ex.run(signature_task, tasks, [str(p) for p in todo]):
                    path = todo[i]
                    bar.step()
                    if isinstance(outcome, BaseException):  # this file's own stale entry only
                        out.failed.append((path.name, _one_line(outcome)))
                        removed = idx.remove(idx.key(path))
                        bar.break_line()
                        on_failure(path.name, _one_line(outcome), removed)
                        continue
                    rewarn(outcome)
                    what = idx.add({**outcome, "path": given[path]}, label=table.get(path.name))
                    counts[what] += 1
                    log.info("%s %s", what, outcome["file"])
        finally:
            bar.close()
            if own:
                ex.close()
        out.added, out.replaced = counts["added"], counts["replaced"]
        _warn_missing_and_unlabelled(idx, out, paths, table, folder, db, prune)
        digests = Counter(idx.digests().values())
        out.duplicates = sum(n - 1 for n in digests.values() if n > 1)
        if out.duplicates:
            warnings.warn(f"{db}: {out.duplicates} indexed shapes have the same bytes as another "
                          "indexed file (the same shape under two names)", UserWarning,
                          stacklevel=user_stacklevel())
        out.total = len(idx)
        out.weights = _store_weights(idx, weights, out)
    return out


def _check_weights(weights, params, table, folder) -> None:
    """Refuse ``weights`` before any signature is computed: a kind without part weights, an
    unknown task, or ``"learn"`` without labels."""
    if weights is None:
        return
    from o3d_schrodinger.parameters import resolve
    from o3d_schrodinger.retrieval.storing.index import IndexWeightsError
    from o3d_schrodinger.signature.kinds import kind_of
    from o3d_schrodinger.signature.learning import LEARN, learnable

    kind = kind_of(resolve(params)["signature"])
    if weights == LEARN and not learnable(kind):
        raise IndexWeightsError(f"weights='learn' fits the part weights of a 'parts' index, not "
                                f"a {kind.name!r} one")
    if weights != LEARN and weights not in kind.tasks:
        raise IndexWeightsError(f"weights must be one of {(*kind.tasks, LEARN)} for a "
                                f"{kind.name!r} index, got {weights!r}" if kind.tasks else
                                f"a {kind.name!r} index has no part weights")
    if weights == LEARN and not table:
        raise IndexWeightsError(f"weights='learn' fits the weights to the labels, and there are "
                                f"none: give --labels CSV (columns file,class) or put a "
                                f"labels.csv in {folder}")


def _store_weights(idx, weights, out):
    """Store (or, learned ones after a change, refit) the index's weights; its spec."""
    from o3d_schrodinger.signature.learning import LEARN

    from o3d_schrodinger.retrieval.storing.index import IndexWeightsError

    stored = idx.weights
    changed = out.added or out.replaced or out.relabelled or out.pruned
    if weights is None and stored is not None and stored["mode"] == LEARN and changed:
        try:   # refit to the changed shapes and classes
            return idx.set_weights(LEARN)
        except IndexWeightsError as exc:
            warnings.warn(f"{exc}; the weights learned before are kept", UserWarning,
                          stacklevel=user_stacklevel())
            return stored
    if weights is not None:
        return idx.set_weights(weights)
    return stored


def _warn_missing_and_unlabelled(idx, out, paths, table, folder, db, prune):
    """Fill ``out.missing`` and ``out.unlabelled`` of :func:`index_folder` and warn of each:
    indexed shapes whose file is gone, indexed files without a class in the labels."""
    out.missing = [] if prune else idx.missing()
    if out.missing:
        shown = ", ".join(out.missing[:3]) + (", ..." if len(out.missing) > 3 else "")
        warnings.warn(f"{db}: {len(out.missing)} indexed shapes have no file any more "
                      f"({shown}); `index --prune` removes them", UserWarning, stacklevel=user_stacklevel())
    classes = idx.classes()
    out.unlabelled = [p.name for p in paths if idx.key(p) in classes
                      and classes[idx.key(p)] is None]
    if out.unlabelled and table:
        shown = ", ".join(out.unlabelled[:5]) + (", ..." if len(out.unlabelled) > 5 else "")
        warnings.warn(f"{db}: {len(out.unlabelled)} indexed file(s) of {folder} have no "
                      f"class in the labels ({shown}); add them to the labels CSV "
                      "(file,class) to label them", UserWarning, stacklevel=user_stacklevel())
    elif out.unlabelled:
        log.info("%s: no labels (%s/labels.csv or labels=): %d files indexed without a class",
                 db, folder, len(out.unlabelled))
