"""Retrieval scores of a labelled collection of meshes: Table 1 of the paper as a library.

The code path of ``o3d-schrodinger evaluate`` and ``demo`` and of ``examples/tosca_table1.py``::

    load_collection -> evaluate_potentials -> format_table / results_document -> write_json
                                           -> write_figure

:func:`evaluate_folder` runs the first two for a folder. Signatures come from
:func:`~o3d_schrodinger.retrieval.running.collection.compute_signature_sets` (cached, on any
:class:`~o3d_schrodinger.retrieval.running.executor.Executor`; every potential of a file in one task, which
reads and discretises the file once), distances from
:func:`~o3d_schrodinger.retrieval.measuring.metrics.signature_distance_matrix`, scores from
:func:`~o3d_schrodinger.retrieval.measuring.metrics.retrieval_metrics`.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import time
from pathlib import Path
from typing import cast

import numpy as np

from o3d_schrodinger.retrieval.running.collection import (compute_signature_sets, labels_from_names,
                                                  list_meshes, read_labels)
from o3d_schrodinger.retrieval.running.executor import open_executor
from o3d_schrodinger.retrieval.measuring.metrics import retrieval_metrics, signature_distance_matrix
from o3d_schrodinger.parameters import DEFAULTS, resolve
from o3d_schrodinger.signature.kinds import kind_of
from o3d_schrodinger.types import EmdMethod, SignatureName
from o3d_schrodinger.signature.learning import (LEARN, fit_weights, learnable, learning_prior,
                                                loo_distance_matrix)

__all__ = ["ROWS", "load_collection", "evaluate_potentials", "evaluate_folder",
           "score_signatures",
           "potentials_to_run", "format_table", "results_document", "write_json", "write_figure"]

log = logging.getLogger(__name__)

#: Table rows: (metric key, row title).
ROWS = [
    ("nearest_correct", "nearest in class"),
    ("second_nearest_correct", "second nearest in class"),
    ("mean_within", "normalised mean distance within classes"),
    ("mean_between", "normalised mean distance between classes"),
    ("first_tier", "first tier"),
    ("second_tier", "second tier"),
    ("dcg", "DCG"),
    ("map", "mAP"),
    ("wall_time_s", "wall time (s)"),
]


def load_collection(folder, labels_csv=None):
    """Mesh paths of ``folder`` and their classes.

    Labels come from ``labels_csv`` or else ``folder/labels.csv``; without either, from the file
    names (:func:`~o3d_schrodinger.retrieval.running.collection.labels_from_names`, logged). A mesh the labels do
    not list is an error; labels rows for files that are not in the folder are ignored.

    Parameters
    ----------
    folder : path-like
    labels_csv : path-like, optional

    Returns
    -------
    paths : list of Path
        ``N`` mesh files, sorted by name.
    labels : list of str
        ``N`` classes, in the order of ``paths``.
    """
    folder = Path(os.fspath(folder))
    paths = list_meshes(folder)
    csv_path = Path(labels_csv) if labels_csv is not None else folder / "labels.csv"
    if labels_csv is None and not csv_path.is_file():
        log.warning("%s has no labels.csv: classes taken from the file names", folder)
        return paths, labels_from_names(paths)
    table = read_labels(csv_path)
    missing = [p.name for p in paths if p.name not in table]
    if missing:
        shown = ", ".join(missing[:5]) + (", ..." if len(missing) > 5 else "")
        raise ValueError(f"{csv_path}: no row for {len(missing)} of the {len(paths)} meshes in "
                         f"{folder} ({shown})")
    extra = sorted(set(table) - {p.name for p in paths})
    if extra:
        log.info("%s: %d rows name files that are not in %s (ignored)", csv_path, len(extra), folder)
    return paths, [table[p.name] for p in paths]


def evaluate_potentials(paths, labels, params, potentials, *, workers=None, executor=None,
                        cache_dir=None, method="closed-form", progress=None,
                        weights=None) -> dict:
    """Signatures, distance matrix and metrics for each potential in ``potentials``.

    Parameters
    ----------
    paths : list of path-like
        ``N`` mesh files.
    labels : list of str
        ``N`` classes.
    params : dict
        :func:`~o3d_schrodinger.describe` keywords; ``potential`` is replaced by each entry.
    potentials : sequence of str
    workers : int, optional
        Processes of the executor opened for the call (default: the usable CPUs; ``1``: this
        process); ignored with ``executor``.
    executor : Executor, optional
        Where to compute (:mod:`~o3d_schrodinger.retrieval.running.executor`, any mode); one executor serves
        every potential.
    cache_dir : path-like, None or False
        As for :func:`~o3d_schrodinger.retrieval.running.collection.compute_signatures`.
    method : str
        EMD solver, ``"closed-form"`` or ``"pyemd"``.
    progress : bool, optional
        Progress bar on stderr; ``None``: when stderr is a terminal.
    weights : str or dict, optional
        Part weights of a ``"parts"`` signature's distance
        (:func:`~o3d_schrodinger.signature.parts.part_weights`; default the category task's),
        or ``"learn"``: weights fitted to ``labels``
        (:mod:`~o3d_schrodinger.signature.learning`), the scores leave-one-out (each query
        ranked by weights fitted without it), ``weights`` the fit on every label.

    Returns
    -------
    dict
        ``{potential: result}``, each ``result`` holding the keys of
        :func:`~o3d_schrodinger.retrieval.measuring.metrics.retrieval_metrics` plus ``potential``, ``files``,
        ``labels``, ``distance_matrix`` (``(N, N)`` ndarray), ``params`` (the keywords),
        ``cached`` (signatures read from the cache), ``wall_time_s`` (the signatures of every
        potential, computed together, plus this potential's distances and scores),
        ``computed_with`` (the potentials whose signatures shared those tasks; the table marks a
        wall time shared by several as ``joint``) and ``emd``; for a kind with part weights
        ``weights`` (the task, the dict, or the weights fitted on every label) and
        ``weights_mode`` (``"preset"``, ``"dict"`` or ``"learn"``; with ``"learn"`` also
        ``weights_folds`` and ``scores``, and the rows of ``distance_matrix`` are the
        leave-one-out ones the scores read).
    """
    out = {}
    sets = [{**params, "potential": pot} for pot in potentials]
    with contextlib.ExitStack() as stack:
        if executor is None:  # one executor for every potential: the workers start once
            executor = stack.enter_context(open_executor(workers=workers, tasks=len(paths)))
        start = time.perf_counter()
        # one task per file for every potential: the file is read and discretised once
        all_sigs = compute_signature_sets(paths, sets, cache_dir=cache_dir, progress=progress,
                                          executor=executor)
        shared = time.perf_counter() - start
    for kw, sigs in zip(sets, all_sigs):
        out[kw["potential"]] = _evaluate_one(labels, kw, sigs, shared, method, weights)
        out[kw["potential"]]["computed_with"] = list(potentials)
    return out


def _evaluate_one(labels, kw, sigs, shared, method, weights=None):
    start = time.perf_counter()
    options = resolve(kw)
    res = score_signatures(np.stack([s["signature"] for s in sigs]), labels,
                           kind=options["signature"], bins=options["bins"], method=method,
                           weights=weights)
    res.update(potential=kw["potential"], files=[Path(s["path"]).name for s in sigs],
               params=kw, cached=sum(s["cached"] for s in sigs),
               wall_time_s=shared + time.perf_counter() - start, emd=method)
    return res


def score_signatures(signatures, labels, *, kind: str, bins: int | None = None,
                     method: EmdMethod = "closed-form", weights=None) -> dict:
    """The retrieval scores of a stack of signatures of one kind: what ``evaluate`` reports.

    Parameters
    ----------
    signatures : (N, L) array_like of float
    labels : sequence of N hashable
    kind : str
        The signatures' kind (it decides the distance).
    bins : int, optional
        As for :func:`~o3d_schrodinger.retrieval.measuring.metrics.signature_distance_matrix`.
    method : str
        EMD solver.
    weights : str or dict, optional
        A task, ``{part: weight}``, or ``"learn"``: weights fitted to ``labels``, every score
        leave-one-out (row ``i`` of the distance matrix ranks the others by the weights fitted
        without shape ``i``; :func:`~o3d_schrodinger.signature.learning.loo_distance_matrix`).

    Returns
    -------
    dict
        :func:`~o3d_schrodinger.retrieval.measuring.metrics.retrieval_metrics` of the distances
        plus ``labels``, ``distance_matrix`` and, for a kind with part weights, ``weights``
        (the task, the dict, or the weights fitted on every label) and ``weights_mode``
        (``"preset"``, ``"dict"`` or ``"learn"``; with ``"learn"`` also ``weights_folds``,
        each part's smallest and largest weight over the folds, and ``scores``:
        ``"leave-one-out"``).

    Raises
    ------
    ValueError
        ``"learn"`` for a kind whose weights cannot be learned, or labels with no class of two.
    """
    k = kind_of(kind)
    H = np.atleast_2d(np.asarray(signatures, dtype=np.float64))
    learned = None
    if weights == LEARN:
        D, learned = _learned(k, H, labels)
    else:
        # k.name is a name of the kinds' table, which SignatureName spells (tests/test_typing.py)
        D = signature_distance_matrix(H, kind=cast(SignatureName, k.name), bins=bins,
                                      method=method, weights=weights)
    res = retrieval_metrics(D, labels)
    res.update(labels=list(labels), distance_matrix=D)
    if learned is not None:
        res.update(learned)
    elif k.tasks:
        res["weights"] = weights if weights is not None else k.default_task
        res["weights_mode"] = "dict" if isinstance(res["weights"], dict) else "preset"
    return res


def _learned(kind, H, labels) -> tuple:
    """``(D, entries)`` of ``weights="learn"``: the leave-one-out distances (row ``i`` by the
    weights fitted without shape ``i``: the scores are never in-sample) and the result's
    ``weights`` (fitted on every label), ``weights_mode``, ``weights_folds`` (each part's
    smallest and largest weight over the folds) and ``scores`` (``"leave-one-out"``)."""
    if not learnable(kind):
        raise ValueError(f"--weights learn fits the part weights of a distance that is a "
                         f"weighted sum of part distances ('parts'); {kind.name!r} signatures "
                         "have no such weights")
    mats = kind.part_matrices(H)
    prior, starts = learning_prior(kind)
    D, folds = loo_distance_matrix(mats, labels, prior, starts=starts)
    fitted = fit_weights(mats, labels, prior, starts=starts)
    spread = {p: [min(f[p] for f in folds), max(f[p] for f in folds)] for p in fitted}
    return D, {"weights": fitted, "weights_mode": LEARN, "weights_folds": spread,
               "scores": "leave-one-out"}


def potentials_to_run(potential: str, compare: bool) -> list[str]:
    """``["none", potential]`` with ``compare``, else ``[potential]``.

    Parameters
    ----------
    potential : str
        A potential name (see :data:`~o3d_schrodinger.discretization.operators.POTENTIALS`).
    compare : bool
        Also run ``V = 0`` for comparison.

    Returns
    -------
    list of str

    Raises
    ------
    ValueError
        ``compare`` with ``potential == "none"`` (nothing to compare V = 0 with).
    """
    if not compare:
        return [potential]
    if potential == "none":
        raise ValueError("--compare sets V = 0 beside a texture potential: choose a --potential "
                         "other than 'none'")
    return ["none", potential]


def evaluate_folder(folder, params, *, labels_csv=None, compare=False, **run) -> tuple:
    """:func:`load_collection` then :func:`evaluate_potentials` for one folder.

    Parameters
    ----------
    folder : path-like
    params : dict
        :func:`~o3d_schrodinger.describe` keywords; ``potential`` (default ``"log-gradient"``)
        is the main potential.
    labels_csv : path-like, optional
    compare : bool
        Also run V = 0 (:func:`potentials_to_run`).
    **run
        ``workers``, ``executor``, ``cache_dir``, ``method``, ``progress``, ``weights`` of
        :func:`evaluate_potentials`.

    Returns
    -------
    results : dict
        As :func:`evaluate_potentials` returns.
    main : str
        The main potential (the key :func:`results_document` puts at the top level).
    """
    params = dict(params)
    main = params.pop("potential", DEFAULTS["potential"])
    if run.get("weights") == LEARN and labels_csv is None and \
            not (Path(os.fspath(folder)) / "labels.csv").is_file():
        raise ValueError(f"--weights learn fits the weights to the labels, and {folder} has no "
                         "labels.csv: give --labels CSV (columns file,class); classes guessed "
                         "from the file names are not labels to learn from")
    paths, labels = load_collection(folder, labels_csv)
    results = evaluate_potentials(paths, labels, params, potentials_to_run(main, compare), **run)
    return results, main


def _cell(key, res):
    v = res.get(key)
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    if key in ("nearest_correct", "second_nearest_correct"):
        return f"{v}/{res.get('queries', res.get('n'))}"
    if key == "wall_time_s":
        cached = res.get("cached")
        joint = len(res.get("computed_with") or ()) > 1  # one time for several potentials
        return f"{v:.1f}" + (" joint" if joint else "") + (f" ({cached} cached)" if cached else "")
    return "nan" if isinstance(v, float) and math.isnan(v) else f"{v:.3f}"


def format_table(columns: dict) -> str:
    """The Table 1 layout: one row per metric of :data:`ROWS`, one column per entry.

    Parameters
    ----------
    columns : dict
        ``{header: result}``; in a result a string value is printed as given, a missing one
        as ``-``.

    Returns
    -------
    str
        The table, lines joined by ``\\n`` (no trailing newline).
    """
    heads = list(columns)
    cells = [[_cell(key, columns[h]) for h in heads] for key, _ in ROWS]
    first = max(len(title) for _, title in ROWS)
    widths = [max(len(h), *(len(row[j]) for row in cells)) for j, h in enumerate(heads)]
    lines = [" " * first + "".join(f"  {h:>{w}}" for h, w in zip(heads, widths))]
    for (key, title), row in zip(ROWS, cells):
        lines.append(f"{title:<{first}}" + "".join(f"  {c:>{w}}" for c, w in zip(row, widths)))
    return "\n".join(lines)


def _plain(res):
    out = {}
    for key, val in res.items():
        if hasattr(val, "tolist"):
            val = val.tolist()
        out[key] = val
    return out


def results_document(results: dict, main: str) -> dict:
    """The JSON document of ``evaluate --json``.

    Parameters
    ----------
    results : dict
        As :func:`evaluate_potentials` returns.
    main : str
        The potential whose result goes at the top level; the others go under ``compare``.

    Returns
    -------
    dict
        Plain lists instead of arrays (``distance_matrix``: ``N`` lists of ``N`` floats).
    """
    doc = _plain(results[main])
    others = {pot: _plain(res) for pot, res in results.items() if pot != main}
    if others:
        doc["compare"] = others
    return doc


def _finite(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_json(doc: dict, path) -> None:
    """Write ``doc`` as strict JSON (NaN and infinities become ``null``); creates the folder.

    Parameters
    ----------
    doc : dict
        JSON-able values; floats that are not finite, in nested dicts, lists and tuples, are
        written as ``null``.
    path : str or os.PathLike
        The file, overwritten.

    Raises
    ------
    TypeError
        A value :mod:`json` cannot serialise.
    OSError
        The folder or file cannot be written.
    """
    path = Path(os.fspath(path))
    if path.parent != Path(""):
        path.parent.mkdir(parents=True, exist_ok=True)
    from o3d_schrodinger.files import write_atomically

    text = json.dumps(_finite(doc), indent=1, allow_nan=False) + "\n"
    with write_atomically(path, what="JSON file", mode="w") as fh:  # a full disk: no 0-byte file
        fh.write(text)


def write_figure(results: dict, path, *, title=None) -> None:
    """Distance matrices of every potential in one figure
    (:func:`~o3d_schrodinger.viz.figures.distance_matrix_figure`).

    Parameters
    ----------
    results : dict
        As :func:`evaluate_potentials` returns (each ``distance_matrix`` ``(N, N)``).
    path : path-like
        PNG to write.
    title : str, optional
    """
    from o3d_schrodinger.viz.figures import distance_matrix_figure

    labels = next(iter(results.values()))["labels"]
    distance_matrix_figure({pot: res["distance_matrix"] for pot, res in results.items()}, labels,
                           path, title=title)
