"""The real-scan benchmark: the signatures beside simple baselines, and two identity protocols.

For a labelled folder of textured meshes (``labels.csv``; the library behind
``o3d-schrodinger evaluate DIR --baselines``), every mesh is described as it is and through two
copies made with Open3D:

* ``decimated``: quadric decimation to :data:`DECIMATE` of its triangles, colours kept
  (``simplify_quadric_decimation``: Open3D interpolates them);
* ``cloud``: a Poisson-disk cloud of :data:`CLOUD_POINTS` points with the colours and the
  interpolated normals of the mesh (``sample_points_poisson_disk``), as a scanner would give it.

Three protocols are scored (:func:`score_benchmark`):

* ``category``: the originals among themselves, by class (nearest, second nearest, first and
  second tier, DCG, mAP: :func:`~o3d_schrodinger.retrieval.measuring.metrics.retrieval_metrics`);
* ``decimated`` and ``cloud`` (identity): each copy queries the originals; ``hits`` counts the
  copies whose nearest original is their own, ``class_hits`` those whose nearest original is of
  their class, ``map`` the mean of ``1 / rank`` of the own original (the average precision of
  a query with one relevant answer).

With ``perturbations`` (``evaluate DIR --perturb``), the scans-as-they-come protocol as well:
each perturbation of :mod:`~o3d_schrodinger.retrieval.measuring.perturb` (a one-sided cut,
noise along the normals, relighting, a strong decimation, a sparse noisy cloud without normals,
and cut + noise + relit), seeded per file, with its :class:`~o3d_schrodinger.retrieval.measuring.perturb.Magnitudes`;
each copy queries the originals and is scored as the two copies above, under
``doc["perturbations"][name][method]``.

Methods, each with its own distance:

* the project's signatures, each registered kind (:data:`KINDS_RUN`, or those asked) with
  ``V = 0`` and with the texture potential; a kind whose distance takes weights (``parts``,
  ``local``) with the weights of every task (:attr:`~o3d_schrodinger.signature.base.Kind.tasks`);
* ``ShapeDNA``: the ``V = 0`` spectrum of the same operator (the ``spectrum`` kind with
  ``potential="none"``, Euclidean distance: ShapeDNA of the cotangent operator);
* ``D2`` (the distances of all pairs of 6,000 area-weighted surface samples over their mean,
  32 bins), ``RGB`` (6 x 6 x 6 histogram of the same samples' colours) and ``D2+RGB`` (the sum
  of the two distances), each compared by L1
  (:func:`~o3d_schrodinger.retrieval.measuring.baselines.baseline_descriptors`); for a cloud,
  its points are the samples.
"""

from __future__ import annotations

import contextlib
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from o3d_schrodinger.parameters import resolve
from o3d_schrodinger.retrieval.measuring.metrics import retrieval_metrics
from o3d_schrodinger.signature.kinds import KINDS, kind_of

__all__ = ["DECIMATE", "CLOUD_POINTS", "SEED_MAX", "KINDS_RUN", "DESCRIBED", "POTENTIALS_RUN", "COPIES", "PROTOCOLS",
           "derived_copies", "benchmark_task", "run_benchmark", "score_benchmark",
           "format_benchmark", "format_perturbations", "benchmark_document", "described_kinds"]

#: Fraction of the triangles the decimated copy keeps.
DECIMATE = 0.3
#: Largest seed (Open3D's sampler takes a signed 32-bit seed, NumPy's a non-negative one).
SEED_MAX = 2 ** 31 - 1
#: Points of the Poisson-disk cloud.
CLOUD_POINTS = 8000
#: The order of the tables' rows; kinds registered later follow.
_ROW_ORDER = ("local", "parts", "spectrum", "histogram", "both")
#: Signature kinds scored: every registered kind.
KINDS_RUN = tuple(sorted(KINDS, key=lambda n: (_ROW_ORDER + (n,)).index(n)))
#: The kinds described: those no other kind is made of (one describe of ``both`` serves
#: ``histogram``, ``spectrum`` and ``both``), in the order of the registry.
DESCRIBED = tuple(n for n in KINDS if not any(n in k.made_of for k in KINDS.values()))
#: The prefix of a perturbed copy's name among a task's copies (``"perturbed:cut"``).
PERTURBED = "perturbed:"
POTENTIALS_RUN = ("none", "log-gradient")
COPIES = ("original", "decimated", "cloud")
PROTOCOLS = ("category", "decimated", "cloud")
_METRICS = ("nearest_correct", "second_nearest_correct", "first_tier", "second_tier", "dcg",
            "map")


def derived_copies(path, *, decimate: float = DECIMATE, points: int = CLOUD_POINTS, seed: int = 0):
    """The decimated copy and the coloured cloud of a mesh file (module docstring).

    Parameters
    ----------
    path : path-like
        A mesh file (read and checked as :func:`~o3d_schrodinger.describe` reads it; UV
        textures become vertex colours).
    decimate : float
        Fraction of the triangles kept, in ``(0, 1]``.
    points : int
        Points of the cloud.
    seed : int
        Seed of Open3D's sampler.

    Returns
    -------
    decimated : open3d.geometry.TriangleMesh
    cloud : open3d.geometry.PointCloud
        With colours (when the mesh has them) and normals.
    """
    import open3d as o3d

    from o3d_schrodinger.io.mesh import as_mesh
    from o3d_schrodinger.io.meshfile import mesh_from_arrays

    md = as_mesh(path, warn=False, min_component=0.0)
    mesh = mesh_from_arrays(md.vertices, md.triangles, md.colors)
    target = max(4, int(round(decimate * len(md.triangles))))
    dec = mesh.simplify_quadric_decimation(target_number_of_triangles=target)
    dec.remove_unreferenced_vertices()
    mesh.compute_vertex_normals()
    o3d.utility.random.seed(int(seed))
    cloud = mesh.sample_points_poisson_disk(int(points))
    return dec, cloud


def described_kinds(kinds=KINDS_RUN) -> tuple:
    """The signatures to describe for the kinds scored: a kind of :data:`DESCRIBED`, or the
    described kind it is part of (``both`` for ``histogram`` and ``spectrum``).

    Parameters
    ----------
    kinds : sequence of str
        Of :data:`KINDS_RUN`.

    Returns
    -------
    tuple of str
        In the order of :data:`DESCRIBED`.
    """
    unknown = sorted(set(kinds) - set(KINDS_RUN))
    if unknown or not kinds:
        raise ValueError(f"the kinds scored are some of {KINDS_RUN}, got {list(kinds)}")
    return tuple(n for n in DESCRIBED
                 if n in kinds or any(k in KINDS[n].made_of for k in kinds))


def _arrays(mesh):
    v = np.asarray(mesh.vertices, dtype=np.float64).copy()
    t = np.asarray(mesh.triangles, dtype=np.int64).copy()
    c = np.asarray(mesh.vertex_colors, dtype=np.float64).copy() if mesh.has_vertex_colors() else None
    return v, t, c


def benchmark_task(path, params: dict, *, decimate: float = DECIMATE, points: int = CLOUD_POINTS,
                   seed: int = 0, perturbations=(), magnitudes=None, kinds=KINDS_RUN) -> dict:
    """Every signature and baseline of one mesh file and its copies.

    Parameters
    ----------
    path : str
    params : dict
        :func:`~o3d_schrodinger.describe` keywords (``potential`` and ``signature`` are set by
        the benchmark).
    decimate, points, seed
        As :func:`derived_copies`; ``seed`` also seeds the perturbed copies.
    perturbations : sequence of str
        Of :data:`~o3d_schrodinger.retrieval.measuring.perturb.PERTURBATIONS`: the copies
        ``"perturbed:<name>"`` made too.
    magnitudes : Magnitudes, optional
        Of the perturbations (default: the protocol's).
    kinds : sequence of str
        Of :data:`KINDS_RUN`: the kinds to describe (:func:`described_kinds`).

    Returns
    -------
    dict
        ``{"file", "seconds", "signatures": {copy: {(kind, potential): signature}},
        "baselines": {copy: {"D2", "RGB"}}, "sizes": {copy: vertices or points}, "bins",
        "options"}``, ``kind`` one of :data:`DESCRIBED`, ``options`` the resolved describe
        options (but ``signature`` and ``potential``) and ``"warnings": [(category, message)]``
        the machine's (OpenCL's fallback), not the repairs of the copies.

    Raises
    ------
    Exception
        What describing the file or one of its copies raised, its message naming the file and
        the copy.
    """
    from o3d_schrodinger.errors import BackendFallbackWarning
    from o3d_schrodinger.pipeline import Points, describe_each
    from o3d_schrodinger.retrieval.measuring.baselines import baseline_descriptors
    from o3d_schrodinger.retrieval.measuring.perturb import MAGNITUDES, perturbed_copy

    start = time.perf_counter()
    params = {k: v for k, v in params.items() if k not in ("potential", "signature")}
    magnitudes = MAGNITUDES if magnitudes is None else magnitudes
    machine = {}  # OpenCL's fallback: about the machine, so passed on (the repairs are not)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("ignore")
        warnings.simplefilter("always", BackendFallbackWarning)
        dec, cloud = derived_copies(path, decimate=decimate, points=points, seed=seed)
        inputs = {"original": str(path), "decimated": _arrays(dec), "cloud": Points(cloud)}
        perturbed = {}
        if perturbations:
            v, t, c = _arrays_of_original(path)
            for name in perturbations:
                copy = perturbed_copy(v, t, c, name, name=Path(path).name, seed=seed,
                                      magnitudes=magnitudes)
                perturbed[PERTURBED + name] = copy
                inputs[PERTURBED + name] = Points(copy) if len(copy) == 2 else copy
        sets = [dict(params, signature=s, potential=p) for p in POTENTIALS_RUN
                for s in described_kinds(kinds)]
        options = resolve(params)
        out = {"file": Path(path).name, "signatures": {}, "baselines": {}, "sizes": {},
               "bins": options["bins"], "options": options}
        for copy, obj in inputs.items():
            sigs = {}
            described_sets = describe_each(obj, sets, errors="return")
            for i, (opts, (desc, got)) in enumerate(zip(sets, described_sets)):
                for w in got:
                    if issubclass(w.category, BackendFallbackWarning):
                        machine[str(w.message)] = w.category
                if desc is None:
                    exc = described_sets.errors[i]
                    raise _named(exc, path, copy, decimate, points) from exc
                sigs[(opts["signature"], opts["potential"])] = desc.signature
                out["sizes"][copy] = int(desc.params["n_vertices"])
            out["signatures"][copy] = sigs
        v, t, c = _arrays_of_original(path)
        out["baselines"]["original"] = baseline_descriptors(v, t, c, rng=seed)
        out["baselines"]["decimated"] = baseline_descriptors(*_arrays(dec), rng=seed)
        out["baselines"]["cloud"] = baseline_descriptors(
            np.asarray(cloud.points), None,
            np.asarray(cloud.colors) if cloud.has_colors() else None, rng=seed)
        for name, copy in perturbed.items():
            out["baselines"][name] = (baseline_descriptors(copy[0], None, copy[1], rng=seed)
                                      if len(copy) == 2 else baseline_descriptors(*copy, rng=seed))
    for w in caught:
        if issubclass(w.category, BackendFallbackWarning):
            machine[str(w.message)] = w.category
    out["warnings"] = [(category, message) for message, category in machine.items()]
    out["seconds"] = time.perf_counter() - start
    return out


def _named(exc, path, copy, decimate, points):
    """``exc`` again with the file and the copy it was raised for in its message (a copy is
    described from arrays or an Open3D cloud, whose messages cannot name the file)."""
    what = {"original": "",
            "decimated": f" (its copy decimated to {decimate:g} of the triangles: --decimate "
                         "keeps more)",
            "cloud": f" (its Poisson-disk cloud of {points} points: --cloud-points sets them)"}
    if copy.startswith(PERTURBED):
        what[copy] = (f" (its perturbed copy {copy[len(PERTURBED):]!r} of --perturb: its "
                      "magnitude flags set it)")
    text = str(exc)
    if copy == "original" and str(path) in text:
        return exc
    message = f"{path}{what[copy]}: {text}"
    try:
        return type(exc)(message)
    except Exception:  # noqa: BLE001 - an exception class with other arguments
        return RuntimeError(message)


def _arrays_of_original(path):
    from o3d_schrodinger.io.mesh import as_mesh

    md = as_mesh(path, warn=False, min_component=0.0)
    return md.vertices, md.triangles, md.colors


def run_benchmark(paths, labels, params: dict | None = None, *, workers=None, executor=None,
                  decimate: float = DECIMATE, points: int = CLOUD_POINTS, seed: int = 0,
                  progress=None, keep_results: bool = False, perturbations=(),
                  magnitudes=None, kinds=KINDS_RUN) -> dict:
    """:func:`benchmark_task` of every file, then :func:`score_benchmark`.

    Parameters
    ----------
    paths : sequence of path-like
        ``N`` mesh files.
    labels : sequence of str
        Their classes.
    params : dict, optional
        :func:`~o3d_schrodinger.describe` keywords for every signature.
    workers : int, optional
        Processes (default: the usable CPUs; 1: this process); ignored with ``executor``.
    executor : Executor, optional
    decimate, points, seed
        As :func:`derived_copies`.
    progress : callable, optional
        Called with ``(done, total, file)`` after each file.
    keep_results : bool
        Keep the tasks' signatures and baselines under ``"results"`` (not JSON-able).
    perturbations, magnitudes, kinds
        As :func:`benchmark_task`.

    Returns
    -------
    dict
        :func:`score_benchmark`'s document, with ``"files"``, ``"labels"``, ``"setup"`` and
        ``"wall_time_s"``.
    """
    from o3d_schrodinger import memory
    from o3d_schrodinger.retrieval.measuring.perturb import MAGNITUDES, PERTURBATIONS

    magnitudes = MAGNITUDES if magnitudes is None else magnitudes
    perturbations = tuple(perturbations)
    unknown = sorted(set(perturbations) - set(PERTURBATIONS))
    if unknown:
        raise ValueError(f"unknown perturbation(s) {unknown}; they are {PERTURBATIONS}")
    described_kinds(kinds)
    from o3d_schrodinger.retrieval.running.collection import task_params
    from o3d_schrodinger.retrieval.running.executor import open_executor

    # checked before the first file's work (Open3D's sampler would refuse the seed after it)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= SEED_MAX:
        raise ValueError(f"seed must be an integer in [0, {SEED_MAX}], got {seed!r}")
    if not 0 < decimate <= 1:
        raise ValueError(f"decimate must lie in (0, 1], got {decimate!r}")
    memory.available()
    paths = [str(p) for p in paths]
    start = time.perf_counter()
    results: list[Any] = [None] * len(paths)  # each file's outcome (a dict), in order
    with contextlib.ExitStack() as stack:
        if executor is None:
            executor = stack.enter_context(open_executor(workers=workers, tasks=len(paths)))
        kw = task_params(dict(params or {}), executor)
        tasks = [((p, kw), dict(decimate=decimate, points=points, seed=seed,
                                perturbations=perturbations, magnitudes=magnitudes,
                                kinds=tuple(kinds))) for p in paths]
        for done, (i, outcome) in enumerate(executor.run(benchmark_task, tasks, labels=paths), 1):
            if isinstance(outcome, BaseException):
                raise outcome
            for category, message in outcome.get("warnings", ()):
                warnings.warn(message, category, stacklevel=2)
            results[i] = outcome
            if progress is not None:
                progress(done, len(paths), outcome["file"])
    doc = score_benchmark(results, list(labels))
    doc["files"] = [r["file"] for r in results]
    doc["labels"] = list(labels)
    doc["setup"] = {"decimate": decimate, "cloud_points": points, "seed": seed,
                    "params": {k: v for k, v in (params or {}).items()},
                    "sizes": {c: [r["sizes"][c] for r in results] for c in COPIES},
                    "kinds": list(kinds)}
    if perturbations:
        doc["setup"]["perturbations"] = list(perturbations)
        doc["setup"]["magnitudes"] = magnitudes.as_dict()
        doc["setup"]["perturbed_sizes"] = {p: [r["sizes"][PERTURBED + p] for r in results]
                                           for p in perturbations}
    doc["wall_time_s"] = time.perf_counter() - start
    if keep_results:
        doc["results"] = results
    return doc


def _getter(name, potential, options):
    """``getter(result, copy) -> signature`` of kind ``name``: described, or the slice of the
    described kind made of it."""
    if name in DESCRIBED:
        return lambda r, c: r["signatures"][c][(name, potential)]
    whole = next(n for n in DESCRIBED if name in KINDS[n].made_of)
    part = KINDS[whole].parts(options)[name]
    return lambda r, c: r["signatures"][c][(whole, potential)][part]


def _methods(results):
    """``{method: (kind or "L1", weights, getter(result, copy) -> vector)}``, in table order;
    only the kinds whose signatures the results hold."""
    options = results[0].get("options") or resolve({"bins": results[0]["bins"]})
    held = {kind for kind, _ in results[0]["signatures"]["original"]}
    out = {}
    for pot in POTENTIALS_RUN:
        tag = "V=0" if pot == "none" else "texture"
        for name in KINDS_RUN:
            whole = name if name in DESCRIBED else next(
                n for n in DESCRIBED if name in KINDS[n].made_of)
            if whole not in held:
                continue
            get = _getter(name, pot, options)
            for weights in KINDS[name].tasks or (None,):
                label = f"{name} ({weights} weights)" if weights is not None else name
                out[f"{label}, {tag}"] = (name, weights, get)
    if "spectrum, V=0" in out:
        out["ShapeDNA (V=0 spectrum of the same operator)"] = out["spectrum, V=0"]
    out["D2"] = ("L1", None, lambda r, c: r["baselines"][c]["D2"])
    out["RGB"] = ("L1", None, lambda r, c: r["baselines"][c]["RGB"])
    out["D2+RGB"] = ("L1+", None, None)
    return out, options["bins"]


def _query_matrix(kind, weights, Q, B, bins):
    """``(NQ, NB)`` distances from each row of ``Q`` to each row of ``B``."""
    if kind == "L1":
        return np.abs(Q[:, None, :] - B[None, :, :]).sum(axis=2)
    k = kind_of(kind)
    return np.stack([k.to_many(q, B, bins=bins, weights=weights) for q in Q])


def _self_matrix(kind, weights, S, bins):
    if kind == "L1":
        return np.abs(S[:, None, :] - S[None, :, :]).sum(axis=2)
    return kind_of(kind).matrix(S, bins=bins, weights=weights)


def _identity_scores(Dq, lab, names) -> dict:
    """Scores of copies querying their originals (row ``i``'s own original is column ``i``)."""
    n = len(Dq)
    nearest = np.argmin(Dq, axis=1)
    own = Dq[np.arange(n), np.arange(n)]
    rank = 1 + np.sum(Dq < own[:, None], axis=1)
    return {"n": n, "hits": int(np.sum(nearest == np.arange(n))),
            "class_hits": int(np.sum(lab[nearest] == lab)),
            "map": float(np.mean(1.0 / rank)), "nearest": [names[j] for j in nearest]}


def score_benchmark(results, labels) -> dict:
    """Scores of every method in every protocol.

    Parameters
    ----------
    results : list of dict
        :func:`benchmark_task` of each file, in the order of ``labels``.
    labels : list of str

    Returns
    -------
    dict
        ``{"protocols": {protocol: {method: scores}}}``; ``category`` scores are those of
        :func:`~o3d_schrodinger.retrieval.measuring.metrics.retrieval_metrics` (without the matrix),
        ``decimated`` and ``cloud`` scores are ``hits``, ``class_hits``, ``n``, ``map`` (the
        mean of ``1 / rank`` of the own original) and ``nearest`` (the file each query found).
        With perturbed copies, ``"perturbations": {name: {method: scores}}`` as well, scored as
        ``decimated``.
    """
    methods, bins = _methods(results)
    lab = np.asarray(labels)
    names = [r["file"] for r in results]
    perturbed = [c for c in results[0]["signatures"] if c.startswith(PERTURBED)]
    copies = ("decimated", "cloud", *perturbed)
    mats = {}
    out: dict[str, dict] = {p: {} for p in PROTOCOLS}
    for name, (kind, weights, get) in methods.items():
        if kind == "L1+":
            continue
        base = np.stack([get(r, "original") for r in results]) if get else None
        if base is None or any(v is None for v in base):
            continue
        D = _self_matrix(kind, weights, base, bins)
        mats[name] = {"category": D}
        for copy in copies:
            Q = np.stack([get(r, copy) for r in results])
            mats[name][copy] = _query_matrix(kind, weights, Q, base, bins)
    if "D2" in mats and "RGB" in mats:
        mats["D2+RGB"] = {p: mats["D2"][p] + mats["RGB"][p] for p in ("category", *copies)}
    pert: dict[str, dict] = {c[len(PERTURBED):]: {} for c in perturbed}
    for name in methods:
        if name not in mats:
            continue
        m = retrieval_metrics(mats[name]["category"], labels)
        out["category"][name] = {key: m[key] for key in ("n", "queries", *_METRICS)}
        for copy in ("decimated", "cloud"):
            out[copy][name] = _identity_scores(mats[name][copy], lab, names)
        for copy in perturbed:
            pert[copy[len(PERTURBED):]][name] = _identity_scores(mats[name][copy], lab, names)
    doc = {"protocols": out}
    if perturbed:
        doc["perturbations"] = pert
    return doc


def format_benchmark(doc: dict) -> str:
    """The three tables of a benchmark document (markdown), one row per method.

    Parameters
    ----------
    doc : dict
        :func:`run_benchmark`'s document.

    Returns
    -------
    str
    """
    cat, dec, cld = (doc["protocols"][p] for p in PROTOCOLS)
    n = len(doc.get("files", ())) or next(iter(dec.values()))["n"]
    lines = [f"| method | category: nearest | second | FT | mAP | decimated copy finds its "
             f"original | cloud finds its mesh | cloud finds its class |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, c in cat.items():
        q = c["queries"]
        lines.append(f"| {name} | {c['nearest_correct']}/{q} | {c['second_nearest_correct']}/{q} | "
                     f"{c['first_tier']:.3f} | {c['map']:.3f} | {dec[name]['hits']}/{n} | "
                     f"{cld[name]['hits']}/{n} | {cld[name]['class_hits']}/{n} |")
    return "\n".join(lines)


def format_perturbations(doc: dict) -> str:
    """The table of the perturbation protocol (markdown): per method and perturbation, the
    copies that find their own original (rank 1) and the mean ``1 / rank`` (mAP).

    Parameters
    ----------
    doc : dict
        :func:`run_benchmark`'s document with ``"perturbations"``.

    Returns
    -------
    str
    """
    pert = doc["perturbations"]
    names = list(pert)
    lines = ["| method | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for method in next(iter(pert.values())):
        cells = [f"{pert[p][method]['hits']}/{pert[p][method]['n']} "
                 f"({pert[p][method]['map']:.2f})" for p in names]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def benchmark_document(doc: dict) -> dict:
    """``doc`` with plain JSON types (for :func:`~o3d_schrodinger.retrieval.measuring.evaluation.write_json`).

    Parameters
    ----------
    doc : dict

    Returns
    -------
    dict
    """
    def plain(x):
        if isinstance(x, dict):
            return {str(k): plain(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
        return x
    return plain(doc)
