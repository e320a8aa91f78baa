"""Folders of shapes: listing, labels, and signatures computed in parallel with an on-disk cache.

Folder contract
---------------
* The shapes are the files directly in the folder (not in sub-folders) whose suffix is one of
  an input format's (:func:`~o3d_schrodinger.io.formats.input_suffixes`: meshes and point
  clouds, case-insensitive), sorted by name.
* ``labels.csv`` (optional): a header row with at least the columns ``file`` and ``class``
  (other columns are ignored); ``file`` is the mesh's file name inside the folder.

Cache
-----
One ``.npz`` per (file content, parameters): ``<cache>/<params_key>/<sha256 of the file>.npz``
(:class:`~o3d_schrodinger.retrieval.storing.cache.SignatureCache`). Renaming or copying a file reuses its entry;
changing one byte of it, or any signature parameter, or the package version, computes it anew.
Files are written to a temporary name, flushed to disk (``fsync``) and moved into place with
``os.replace``, so an interrupted run or a crash never leaves a partial entry; an entry that
cannot be read all the same (cut short, not a zip) is a miss with one
:class:`~o3d_schrodinger.errors.CacheWarning`, and is written anew. The default folder is
``$XDG_CACHE_HOME/o3d_schrodinger`` (``~/.cache/o3d_schrodinger``); after each run that wrote
entries the folder is trimmed to ``O3DS_CACHE_MAX_MB`` (:func:`~o3d_schrodinger.retrieval.storing.cache.evict`).
"""

from __future__ import annotations

import csv
import logging
import os
import sys
import time
import warnings
from collections.abc import Callable
from typing import Any
from pathlib import Path

import numpy as np

from o3d_schrodinger import memory
from o3d_schrodinger.errors import CacheWarning, user_stacklevel
from o3d_schrodinger.files import file_digest, os_reason
from o3d_schrodinger.retrieval.storing.cache import SignatureCache, default_cache_dir, evict
from o3d_schrodinger.retrieval.storing.keys import params_key
from o3d_schrodinger.retrieval.running.executor import Executor, open_executor, resolve_workers
from o3d_schrodinger.discretization.opencl import ensure_pocl_cache, prepare_environment
from o3d_schrodinger.io.formats import input_suffixes
from o3d_schrodinger.pipeline import describe, describe_each
from o3d_schrodinger.spectral.spectrum import usable_cpus

__all__ = ["list_meshes", "read_labels", "labels_from_names",
           "signature_task", "signature_set_task",
           "compute_signatures", "compute_signature_sets", "task_params", "largest_first",
           "default_cache_dir", "Progress", "rewarn"]

log = logging.getLogger(__name__)


def list_meshes(folder) -> list[Path]:
    """The input files directly inside ``folder`` (meshes and point clouds), sorted by name.

    Parameters
    ----------
    folder : str or os.PathLike

    Returns
    -------
    list of pathlib.Path
        Files whose suffix (any case) is an input format's
        (:func:`~o3d_schrodinger.io.formats.input_suffixes`); subfolders are not searched.

    Raises
    ------
    NotADirectoryError
        ``folder`` is not a directory.
    FileNotFoundError
        It holds no file of an input format.
    """
    folder = Path(os.fspath(folder))
    if not folder.is_dir():
        raise NotADirectoryError(f"{folder}: not a directory")
    suffixes = input_suffixes()
    paths = sorted((p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in suffixes),
                   key=lambda p: p.name)
    if not paths:
        raise FileNotFoundError(f"{folder}: no mesh files or point clouds ({', '.join(suffixes)})")
    return paths


def read_labels(csv_path) -> dict[str, str]:
    """``{file name: class}`` from a CSV with the columns ``file`` and ``class``.

    Other columns are ignored; surrounding spaces are stripped. Blank lines are skipped.

    Parameters
    ----------
    csv_path : str or os.PathLike
        A UTF-8 CSV file.

    Returns
    -------
    dict of str to str

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        Missing header or columns, an empty ``file`` or ``class`` cell, or a file listed twice;
        the message names the CSV file and the line. Also for a file that is not UTF-8 text.
    """
    csv_path = Path(os.fspath(csv_path))
    if not csv_path.is_file():
        raise FileNotFoundError(f"{csv_path}: no such labels file")
    try:
        return _read_labels(csv_path)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{csv_path}: not UTF-8 text (byte {exc.start}: {exc.reason}); save the "
                         "labels file as UTF-8") from None


def _read_labels(csv_path: Path) -> dict[str, str]:
    with open(csv_path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.DictReader(fh)
        fields = [f.strip() for f in (reader.fieldnames or [])]
        missing = [c for c in ("file", "class") if c not in fields]
        if missing:
            raise ValueError(f"{csv_path}: the header must name the columns 'file' and 'class', "
                             f"got {fields or 'no header'}")
        reader.fieldnames = fields
        labels: dict[str, str] = {}
        for row in reader:
            line = reader.line_num
            if not any((v or "").strip() for v in row.values() if isinstance(v, str)):
                continue
            name = (row.get("file") or "").strip()
            cls = (row.get("class") or "").strip()
            if not name or not cls:
                raise ValueError(f"{csv_path}, line {line}: empty 'file' or 'class' cell "
                                 f"(file={name!r}, class={cls!r})")
            if name in labels:
                raise ValueError(f"{csv_path}, line {line}: {name!r} is listed twice")
            labels[name] = cls
    if not labels:
        raise ValueError(f"{csv_path}: no label rows")
    return labels


def labels_from_names(paths) -> list[str]:
    """Class of each file guessed from its name: the stem without trailing digits, ``_`` or ``-``
    (``cat10.ply`` -> ``cat``, ``horse_3.obj`` -> ``horse``).

    Parameters
    ----------
    paths : iterable of str or os.PathLike

    Returns
    -------
    list of str
        One class per path (the whole stem when nothing would be left).
    """
    out = []
    for p in paths:
        stem = Path(p).stem
        cls = stem.rstrip("0123456789").rstrip("_-") or stem
        out.append(cls)
    return out


def signature_task(path: str, params: dict) -> dict:
    """Signature of one mesh file: the unit of work of :func:`compute_signatures` (picklable).

    Sets a private ``POCL_CACHE_DIR`` when unset (see
    :func:`~o3d_schrodinger.discretization.opencl.ensure_pocl_cache`), and calls
    ``describe(path, **params)``. Warnings raised inside are caught and returned (a worker's
    stderr is not the user's).

    Parameters
    ----------
    path : str or os.PathLike
        The mesh file.
    params : dict or None
        :func:`~o3d_schrodinger.describe` keyword arguments.

    Returns
    -------
    dict
        ``file`` (name), ``digest`` (:func:`file_digest`), ``signature`` ``(bins,)`` ndarray,
        ``params`` (``Description.params``), ``timings`` (seconds per stage, plus ``total``) and
        ``warnings`` (list of ``(category, message)``).

    Raises
    ------
    Exception
        Whatever :func:`~o3d_schrodinger.describe` raises for the file (e.g.
        :class:`~o3d_schrodinger.errors.MeshFileError`, ``InvalidMeshError``, ``TypeError`` for
        a bad keyword), and ``OSError`` when the file cannot be read.
    """
    ensure_pocl_cache()
    path = os.fspath(path)
    digest = file_digest(path)
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        desc = describe(path, **(params or {}))
    timings = dict(desc.timings)
    timings["total"] = time.perf_counter() - start
    return {"file": Path(path).name, "digest": digest, "signature": np.asarray(desc.signature),
            "params": desc.params, "timings": timings,
            "warnings": [(w.category, str(w.message)) for w in caught]}


def signature_set_task(path: str, param_sets: list) -> list:
    """Signatures of one mesh file under several parameter sets (picklable): the file is read
    and discretised once for the sets that build it alike (:func:`~o3d_schrodinger.describe_each`),
    so two potentials of one shape cost one input stage.

    Parameters
    ----------
    path : str or os.PathLike
    param_sets : list of dict
        :func:`~o3d_schrodinger.describe` keyword arguments, one dict per signature.

    Returns
    -------
    list
        Per set, a dict as :func:`signature_task` returns (each with the warnings of the shared
        stages, and ``timings["total"]`` its own stages' time), or the exception that
        :func:`signature_task` would have raised for it: a set that fails costs no other set.

    Raises
    ------
    OSError
        The file cannot be read for its digest.
    """
    ensure_pocl_cache()
    path = os.fspath(path)
    digest = file_digest(path)
    out: list[dict | Exception] = []
    with warnings.catch_warnings(record=True):  # each set's warnings come back in its record
        warnings.simplefilter("always")
        each = describe_each(path, [dict(p or {}) for p in param_sets], errors="return")
    for i, (desc, caught) in enumerate(each):
        if desc is None:
            out.append(each.errors[i])
            continue
        timings = dict(desc.timings)
        timings["total"] = float(sum(desc.timings.values()))
        out.append({"file": Path(path).name, "digest": digest,
                    "signature": np.asarray(desc.signature), "params": desc.params,
                    "timings": timings, "warnings": [(w.category, str(w.message)) for w in caught]})
    return out


# --------------------------------------------------------------------------- driver
class Progress:
    """Progress of a run over files on stderr: ``step()`` per finished item, ``close()`` at the
    end (:class:`o3d_schrodinger.progress.Task`: counts, time so far and ETA).

    Parameters
    ----------
    total : int
        How many items.
    enabled : bool, optional
        ``True``: a bar redrawn in place; ``None``: a bar when stderr is a terminal, otherwise,
        inside :func:`o3d_schrodinger.progress.reporting` (the command line), a line every few
        seconds (:data:`o3d_schrodinger.progress.INTERVAL`) once the run has taken
        :data:`o3d_schrodinger.progress.MIN_SECONDS`; ``False``: nothing.
    label : str
        The word before the bar.
    """

    def __init__(self, total, enabled=None, label="signatures"):
        from o3d_schrodinger.progress import MIN_SECONDS, Task
        from o3d_schrodinger.progress import enabled as reporting_on

        tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
        bar = True if enabled else tty
        self.label, self.total, self.cached = label, total, 0
        # None: a bar on a terminal; lines elsewhere only where reporting is on (the command
        # line), so a library call stays quiet
        self.enabled = bool(enabled) or (enabled is None and (tty or reporting_on()))
        self._task = Task(label, total, enabled=self.enabled, bar=bar,
                          min_seconds=0.0 if bar else MIN_SECONDS)
        self.start = self._task.start

    @property
    def done(self):
        return self._task.done

    def step(self, cached=False):
        """One more item done (``cached``: read from the cache)."""
        self.cached += bool(cached)
        self._task.step(extra=f"{self.cached} cached")

    def break_line(self):
        """End the bar's line so that a message can follow on its own line."""
        self._task.break_line()

    def close(self):
        """End the bar's line (or print the last line)."""
        if self.total:
            self._task.close()


def rewarn(result: dict, stacklevel: int | None = None) -> None:
    """Raise again the warnings :func:`signature_task` caught, naming the file, at the line of
    the caller's code (the first frame outside the package,
    :func:`~o3d_schrodinger.errors.user_stacklevel`).

    Parameters
    ----------
    result : dict
        A result of :func:`signature_task` (or :func:`compute_signatures`): its ``file`` and
        ``warnings`` (list of ``(category, message)``) are read.
    stacklevel : int, optional
        As for :func:`warnings.warn`, counted from the caller of this function; default: the
        first frame outside the package.
    """
    from o3d_schrodinger.errors import BackendFallbackWarning

    level = user_stacklevel() if stacklevel is None else stacklevel + 1

    name = result["file"]
    for category, message in result.get("warnings", ()):
        # a fallback is about the machine, not the file: the same text from every worker
        about_file = not (isinstance(category, type) and issubclass(category, BackendFallbackWarning))
        text = f"{name}: {message}" if about_file and name not in message else message
        warnings.warn(text, category, stacklevel=level)


def task_params(params: dict, executor: Executor) -> dict:
    """``params`` for one task run by ``executor``: with ``threads`` set to the task's share of
    the CPUs (``cpus // workers``, 1 on a Dask scheduler's machines) unless given, so that
    parallel tasks do not each take every core (docs/benchmarks.md, "Speed"; ``threads``
    changes no signature).

    Parameters
    ----------
    params : dict
        :func:`~o3d_schrodinger.describe` keywords.
    executor : Executor

    Returns
    -------
    dict
        A new dict.
    """
    out = dict(params)
    if "threads" not in out and executor.workers > 1:
        out["threads"] = 1 if executor.mode == "dask" else max(1, usable_cpus() // executor.workers)
    return out


def largest_first(paths, executor: Executor) -> list[int]:
    """The order in which to hand the files ``paths`` to ``executor``: largest first when it
    runs several tasks at once (a run then ends on a short task, not on a long one that started
    last), as given otherwise.

    Parameters
    ----------
    paths : sequence of path-like
    executor : Executor

    Returns
    -------
    list of int
        Indices into ``paths``.
    """
    order = list(range(len(paths)))
    if executor.workers > 1:
        order.sort(key=lambda i: -os.stat(paths[i]).st_size)
    return order


def compute_signatures(paths, params, *, workers=None, cache_dir=None, progress=None,
                       executor=None) -> list[dict]:
    """Signatures of many mesh files: one file per task, cached on disk.

    Parameters
    ----------
    paths : sequence of str or path-like
        ``N`` mesh files.
    params : dict
        Keywords of :func:`~o3d_schrodinger.describe` (``{}`` for the defaults).
    workers : int, optional
        Worker processes (:class:`~o3d_schrodinger.retrieval.running.executor.WorkerPool`); default: the CPUs
        this process may use. ``1`` computes in this process. Never more processes than files
        to compute.
    cache_dir : path-like, None or False
        Cache folder; ``None``: :func:`default_cache_dir`; ``False``: no cache. After a run that
        wrote entries the folder is trimmed to its size limit
        (:func:`~o3d_schrodinger.retrieval.storing.cache.evict`).
    progress : bool, optional
        Progress bar on stderr; ``None``: only when stderr is a terminal.
    executor : Executor, optional
        Where to compute (any :class:`~o3d_schrodinger.retrieval.running.executor.Executor`: a
        :class:`~o3d_schrodinger.retrieval.running.executor.WorkerPool` to reuse, or a Dask one) instead of an executor opened for this call;
        ``workers`` is then ignored. The first task that fails raises its exception here.

    Returns
    -------
    list of dict
        ``N`` dicts in the order of ``paths``: the keys of :func:`signature_task` (``signature``
        a ``(bins,)`` ndarray) plus ``path`` (str) and ``cached`` (bool). Warnings caught in the
        workers (repairs, for example) are stored with the cache entry and raised again here on
        every run, naming their file.
    """
    return compute_signature_sets(paths, [params], workers=workers, cache_dir=cache_dir,
                                  progress=progress, executor=executor)[0]


def compute_signature_sets(paths, param_sets, *, workers=None, cache_dir=None, progress=None,
                           executor=None) -> list[list[dict]]:
    """:func:`compute_signatures` for several parameter sets at once (the potentials of an
    evaluation): one task per file computes every set not in the cache
    (:func:`signature_set_task`), reading and discretising the file once.

    Parameters
    ----------
    paths : sequence of str or path-like
        ``N`` mesh files.
    param_sets : sequence of dict
        ``P`` dicts of :func:`~o3d_schrodinger.describe` keywords.
    workers, cache_dir, progress, executor
        As for :func:`compute_signatures` (the progress bar counts ``N P`` signatures).

    Returns
    -------
    list of list of dict
        ``P`` lists (in the order of ``param_sets``), each as :func:`compute_signatures` returns
        for its set. Every signature equals the one :func:`compute_signatures` computes for that
        set alone, bit for bit, and has its own cache entry.
    """
    paths = [Path(os.fspath(p)) for p in paths]
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such mesh file")
    sets = [dict(params or {}) for params in param_sets]
    if not sets:
        raise ValueError("param_sets is empty: give at least one dict of describe() keywords")
    keys = _checked_keys(sets)
    nworkers = resolve_workers(workers)
    if executor is not None and not isinstance(executor, Executor):
        raise TypeError(f"executor must be an Executor, got {type(executor).__name__}")
    prepare_environment()
    cache = None if cache_dir is False else SignatureCache(cache_dir)
    store = _CacheWriter(cache)
    bar = Progress(len(paths) * len(sets), progress)

    results: list[list[dict | None]] = [[None] * len(paths) for _ in sets]
    todo = []  # (file index, indices of the sets it still needs)
    for i, p in enumerate(paths):
        missing = list(range(len(sets)))
        if cache is not None:
            digest = file_digest(p)
            missing = []
            for s, key in enumerate(keys):
                hit = cache.load(key, digest)
                if hit is None:
                    missing.append(s)
                    continue
                results[s][i] = found = {"file": p.name, "digest": digest, **hit, "path": str(p),
                                         "cached": True}
                rewarn(found)
                bar.step(cached=True)
        if missing:
            todo.append((i, missing))
    log.info("%d of %d signatures cached, %d to compute (params keys %s)",
             len(paths) * len(sets) - sum(len(m) for _, m in todo), len(paths) * len(sets),
             sum(len(m) for _, m in todo), ", ".join(keys))

    written = 0
    try:
        if todo:
            own = executor is None
            ex = open_executor(workers=nworkers, tasks=len(todo)) if executor is None else executor
            todo = [todo[j] for j in largest_first([paths[i] for i, _ in todo], ex)]
            try:
                if len(sets) == 1:  # one set: the plain task
                    fn: Callable[..., Any] = signature_task
                    tasks: list[tuple[tuple, dict]] = [((str(paths[i]), task_params(sets[0], ex)), {}) for i, _ in todo]
                else:
                    fn = signature_set_task
                    tasks = [((str(paths[i]), [task_params(sets[s], ex) for s in missing]), {})
                             for i, missing in todo]
                for j, outcome in ex.run(fn, tasks, [str(paths[i]) for i, _ in todo]):
                    if isinstance(outcome, BaseException):
                        raise outcome
                    i, missing = todo[j]
                    outcomes = [outcome] if fn is signature_task else outcome
                    failed = None  # a set that failed: raised after the file's other sets are kept
                    for s, one in zip(missing, outcomes):
                        if isinstance(one, BaseException):
                            failed = failed or one
                            continue
                        written += store(keys[s], one["digest"], one)
                        results[s][i] = made = {**one, "path": str(paths[i]), "cached": False}
                        rewarn(made)
                        bar.step()
                    if failed is not None:
                        raise failed
            finally:
                if own:
                    ex.close()
    finally:
        bar.close()
        if written and cache is not None:
            try:
                evict(cache.root)
            except OSError as exc:
                warnings.warn(f"signature cache {cache.root}: its size limit could not be "
                              f"applied ({exc})", CacheWarning, stacklevel=user_stacklevel())
    return _all_in(results)


def _all_in(results: list[list[dict | None]]) -> list[list[dict]]:
    """``results`` once every file's every set is in, from the cache or computed."""
    done = [[r for r in row if r is not None] for row in results]
    if any(len(a) != len(b) for a, b in zip(done, results)):
        raise RuntimeError("a signature was neither found in the cache nor computed")
    return done


def _checked_keys(sets) -> list:
    """The cache key of each parameter set (which checks the names and values), and the memory
    setting every describe reads: a bad ``O3DS_MEMORY`` is one error now, not one per file."""
    keys = [params_key(params) for params in sets]
    memory.available()
    return keys


class _CacheWriter:
    """``store(key, digest, result) -> 1 or 0``: writes cache entries while it can. The cache
    is an optimisation: a folder that cannot be written (a file, read-only, full, damaged) gets
    one :class:`~o3d_schrodinger.errors.CacheWarning`, at the start when it can be seen then,
    and the run goes on without storing."""

    def __init__(self, cache):
        self.cache, self.off = cache, cache is None
        if cache is not None:
            why = cache.unwritable()
            if why is not None:
                self._give_up(why)

    def _give_up(self, why):
        self.off = True
        warnings.warn(f"signature cache {self.cache.root} cannot be written ({why}): the "
                      "signatures are computed but not stored (--cache DIR moves the cache, "
                      "--no-cache turns it off)", CacheWarning, stacklevel=user_stacklevel())

    def __call__(self, key, digest, result) -> int:
        if self.off:
            return 0
        try:
            self.cache.store(key, digest, result)
        except OSError as exc:
            self._give_up(os_reason(exc))
            return 0
        return 1
