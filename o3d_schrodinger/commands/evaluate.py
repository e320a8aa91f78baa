"""``o3d-schrodinger evaluate DIR``: retrieval scores of a labelled folder of meshes.

The functions here are also the code path of ``demo`` and of ``examples/tosca_table1.py``:
:func:`load_collection` -> :func:`evaluate_potentials` -> :func:`format_table` /
:func:`results_document` / :func:`write_json` / :func:`write_figure`.
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import time
from pathlib import Path

from .common import add_signature_options, signature_kwargs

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


def add_parser(sub):
    p = sub.add_parser(
        "evaluate", help="retrieval scores (Table 1 of the paper) of a labelled folder of meshes",
        description="Compute the signature of every mesh in DIR, the EMD distance matrix and the "
                    "retrieval scores: nearest / second nearest in class, normalised mean "
                    "distances within and between classes, first and second tier, DCG, mAP.")
    p.add_argument("dir", metavar="DIR", help="folder of meshes (.ply .obj .off .stl .gltf .glb)")
    p.add_argument("--labels", metavar="CSV",
                   help="CSV with columns file,class (default: DIR/labels.csv; without it the "
                        "class is the file name without trailing digits)")
    add_signature_options(p)
    add_run_options(p)
    p.add_argument("--compare", action="store_true",
                   help="also run V = 0 (--potential none) and show both side by side")
    p.add_argument("--json", metavar="OUT.json", help="write scores, files, labels and distance matrices")
    p.add_argument("--figure", metavar="OUT.png", help="write the distance-matrix figure")
    p.set_defaults(run=run)


def add_run_options(p):
    """``--workers``, ``--cache``, ``--no-cache``, ``--emd``: how signatures are computed and compared."""
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes, one shape each (default: the usable CPUs, as for "
                        "index; 1 = in this process)")
    p.add_argument("--cache", metavar="DIR", default=None,
                   help="signature cache folder (default: $XDG_CACHE_HOME/o3d_schrodinger)")
    p.add_argument("--no-cache", action="store_true", help="compute every signature anew, store nothing")
    p.add_argument("--emd", choices=["closed-form", "pyemd"], default="closed-form",
                   help="EMD solver (default: %(default)s; both give the same numbers)")


def run_kwargs(args) -> dict:
    """Keywords of :func:`evaluate_potentials` from the options of :func:`add_run_options`."""
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    cache = False if args.no_cache else (args.cache if args.cache is not None else None)
    return dict(workers=args.workers, cache_dir=cache, method=args.emd)


def load_collection(folder, labels_csv=None):
    """Mesh paths of ``folder`` and their classes.

    Labels come from ``labels_csv`` or else ``folder/labels.csv``; without either, from the file
    names (:func:`~o3d_schrodinger.collection.labels_from_names`, logged). A mesh the labels do
    not list is an error; labels rows for files that are not in the folder are ignored.

    Returns
    -------
    paths : list of Path, labels : list of str
    """
    from ..collection import labels_from_names, list_meshes, read_labels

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


def evaluate_potentials(paths, labels, params, potentials, *, workers=None, cache_dir=None,
                        method="closed-form", progress=None) -> dict:
    """Signatures, distance matrix and metrics for each potential in ``potentials``.

    Parameters
    ----------
    paths : list of path-like
    labels : list of str
    params : dict
        :func:`~o3d_schrodinger.describe` keywords; ``potential`` is replaced by each entry.
    potentials : sequence of str

    Returns
    -------
    dict
        ``{potential: result}``, each ``result`` holding the keys of
        :func:`~o3d_schrodinger.retrieval.retrieval_metrics` plus ``potential``, ``files``,
        ``labels``, ``distance_matrix`` (``(N, N)`` ndarray), ``params`` (the keywords),
        ``cached`` (signatures read from the cache), ``wall_time_s`` and ``emd``.
    """
    import contextlib

    from ..collection import worker_pool

    out = {}
    with contextlib.ExitStack() as stack:
        # one pool for every potential: the workers start (and import) once
        pool = None if workers == 1 or len(paths) <= 1 else stack.enter_context(worker_pool(workers))
        for pot in potentials:
            out[pot] = _evaluate_one(paths, labels, {**params, "potential": pot}, pool=pool,
                                     cache_dir=cache_dir, method=method, progress=progress)
    return out


def _evaluate_one(paths, labels, kw, *, pool, cache_dir, method, progress):
    import numpy as np

    from ..collection import compute_signatures
    from ..retrieval import retrieval_metrics, signature_distance_matrix
    from ..signatures import DEFAULT_SIGNATURE

    start = time.perf_counter()
    sigs = compute_signatures(paths, kw, workers=1, cache_dir=cache_dir, progress=progress,
                              executor=pool)
    D = signature_distance_matrix(np.stack([s["signature"] for s in sigs]),
                                  kind=kw.get("signature", DEFAULT_SIGNATURE), bins=kw.get("bins", 120),
                                  method=method)
    wall = time.perf_counter() - start
    res = retrieval_metrics(D, labels)
    res.update(potential=kw["potential"], files=[Path(p).name for p in paths], labels=list(labels),
               distance_matrix=D, params=kw, cached=sum(s["cached"] for s in sigs),
               wall_time_s=wall, emd=method)
    return res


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
        return f"{v:.1f}" + (f" ({cached} cached)" if cached else "")
    return "nan" if isinstance(v, float) and math.isnan(v) else f"{v:.3f}"


def format_table(columns: dict) -> str:
    """The Table 1 layout: one row per metric of :data:`ROWS`, one column per entry of
    ``columns`` (``{header: result}``; a string value is printed as given, a missing one as -)."""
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
    """JSON document: ``results[main]`` at the top level, the other potentials under ``compare``."""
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
    """Write ``doc`` as strict JSON (NaN and infinities become ``null``)."""
    path = Path(os.fspath(path))
    if path.parent != Path(""):
        path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(_finite(doc), fh, indent=1, allow_nan=False)
        fh.write("\n")


def write_figure(results: dict, path, *, title=None) -> None:
    """Distance matrices of every potential in one figure (``figures.distance_matrix_figure``)."""
    from ..figures import distance_matrix_figure

    labels = next(iter(results.values()))["labels"]
    distance_matrix_figure({pot: res["distance_matrix"] for pot, res in results.items()}, labels,
                           path, title=title)


def potentials_to_run(potential: str, compare: bool) -> list[str]:
    """``["none", potential]`` with ``compare``, else ``[potential]``."""
    if not compare:
        return [potential]
    if potential == "none":
        raise ValueError("--compare sets V = 0 beside a texture potential: choose a --potential "
                         "other than 'none'")
    return ["none", potential]


def compare_and_report(folder, labels_csv, args, *, title=None, json_path=None, figure_path=None,
                       compare=True, out=None):
    """The whole of ``evaluate``: load, compute, print the table, write JSON and figure.

    Returns the results of :func:`evaluate_potentials`."""
    out = sys.stdout if out is None else out
    params = signature_kwargs(args)
    main = params.pop("potential")
    paths, labels = load_collection(folder, labels_csv)
    results = evaluate_potentials(paths, labels, params, potentials_to_run(main, compare),
                                  **run_kwargs(args))
    print(f"{folder}: {len(paths)} meshes, {len(set(labels))} classes", file=out)
    print(format_table(results), file=out)
    if json_path:
        write_json(results_document(results, main), json_path)
        print(f"wrote {json_path}", file=out)
    if figure_path:
        write_figure(results, figure_path, title=title)
        print(f"wrote {figure_path}", file=out)
    return results


def run(args) -> int:
    if args.bins < 2:
        import warnings

        warnings.warn(f"--bins {args.bins}: every signature is one bin holding all the mass, so "
                      "every distance is 0 and the scores below mean nothing", UserWarning,
                      stacklevel=2)
    compare_and_report(args.dir, args.labels, args, title=f"{Path(args.dir).name}: EMD distances",
                       json_path=args.json, figure_path=args.figure, compare=args.compare)
    return 0
