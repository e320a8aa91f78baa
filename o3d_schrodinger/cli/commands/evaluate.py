"""``o3d-schrodinger evaluate DIR``: retrieval scores of a labelled folder of meshes.

Parses the options and prints; the work is :mod:`o3d_schrodinger.retrieval.measuring.evaluation`
(:func:`~o3d_schrodinger.retrieval.measuring.evaluation.evaluate_folder` -> ``format_table`` / ``results_document``
/ ``write_json`` / ``write_figure``), shared with ``demo`` and ``examples/tosca_table1.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from o3d_schrodinger.cli.options import (add_run_options, add_signature_options, run_kwargs,
                                         signature_kwargs)
from o3d_schrodinger.io.formats import input_suffixes
from o3d_schrodinger.signature.kinds import KINDS, kind_of
from o3d_schrodinger.signature.learning import LEARN, learnable

__all__ = ["add_parser", "add_run_options", "compare_and_report", "run"]


def add_parser(sub):
    p = sub.add_parser(
        "evaluate", help="retrieval scores (Table 1 of the paper) of a labelled folder of meshes",
        description="Compute the signature of every mesh in DIR, the distance matrix (by the "
                    "signature's kind: Euclidean for spectra, EMD for histograms) and the "
                    "retrieval scores: nearest / second nearest in class, normalised mean "
                    "distances within and between classes, first and second tier, DCG, mAP.")
    p.add_argument("dir", metavar="DIR", help="folder of meshes and point clouds ("
                   + " ".join(input_suffixes()) + ")")
    p.add_argument("--labels", metavar="CSV",
                   help="CSV with columns file,class (default: DIR/labels.csv; without it the "
                        "class is the file name without trailing digits)")
    add_signature_options(p)
    add_run_options(p)
    p.add_argument("--compare", action="store_true",
                   help="also run V = 0 (--potential none) and show both side by side")
    tasks = list(dict.fromkeys(task for kind in KINDS.values() for task in kind.tasks))
    p.add_argument("--weights", choices=[*tasks, LEARN], default=None,
                   help="the task whose weights the distance uses: for a 'parts' signature "
                        "kinds of rigid objects (category), kinds of shapes in other poses "
                        "(articulated), or classes only the paint separates (texture; default "
                        "category); for a 'local' signature which object a scan shows "
                        "(identity, the default) or kinds of objects (category); 'learn' "
                        "('parts'): weights fitted to the labels, every score leave-one-out "
                        "(each query ranked by weights fitted without it), the weights fitted "
                        "on all labels printed and in --json")
    p.add_argument("--baselines", action="store_true",
                   help="the real-scan benchmark instead: every signature kind with V = 0 and "
                        "the texture potential beside D2, RGB, D2+RGB and ShapeDNA, on the "
                        "originals (category) and on two identity protocols (a decimated copy "
                        "and a coloured Poisson-disk cloud of each mesh find their original); "
                        "--potential and --signature are swept, the other options apply")
    p.add_argument("--decimate", type=float, default=None, metavar="F",
                   help="with --baselines: fraction of the triangles the decimated copy keeps "
                        "(default 0.3)")
    p.add_argument("--cloud-points", type=int, default=None, metavar="N",
                   help="with --baselines: points of the Poisson-disk cloud (default 8000)")
    p.add_argument("--seed", type=int, default=None,
                   help="with --baselines: seed of the cloud and baseline samples, in [0, "
                        "2**31 - 1] (default 0)")
    from o3d_schrodinger.retrieval.measuring.perturb import MAGNITUDES, PERTURBATIONS
    from o3d_schrodinger.retrieval.measuring.realbench import KINDS_RUN

    p.add_argument("--perturb", nargs="*", choices=PERTURBATIONS, default=None, metavar="NAME",
                   help="the real-scan benchmark with the scans-as-they-come protocol as well "
                        "(implies --baselines): each mesh's perturbed copies query the "
                        "originals, scored per perturbation (rank 1 and mAP); the names (default: "
                        f"all of {', '.join(PERTURBATIONS)}) choose some")
    m = MAGNITUDES
    p.add_argument("--cut", "--perturb-cut", dest="cut", type=float, default=None, metavar="F",
                   help="with --perturb: fraction of the area a one-sided cut removes "
                        f"(default {m.cut})")
    p.add_argument("--noise", "--perturb-noise", dest="noise", type=float, default=None,
                   metavar="F",
                   help="with --perturb: standard deviation of the displacement along the "
                        f"normals, in bounding-box diagonals (default {m.noise})")
    p.add_argument("--relight", type=float, nargs=3, default=None,
                   metavar=("GAIN", "GAMMA", "OFFSET"),
                   help="with --perturb: relit colours GAIN c^GAMMA + OFFSET (default "
                        f"{' '.join(str(x) for x in m.relight)})")
    p.add_argument("--perturb-decimate", type=float, default=None, metavar="F",
                   help="with --perturb: fraction of the triangles the strong decimation keeps "
                        f"(default {m.decimate})")
    p.add_argument("--sparse-points", type=int, default=None, metavar="N",
                   help=f"with --perturb: points of the sparse cloud (default {m.points})")
    p.add_argument("--cloud-noise", type=float, default=None, metavar="F",
                   help="with --perturb: standard deviation of the sparse cloud's position "
                        f"noise, in bounding-box diagonals (default {m.cloud_noise})")
    p.add_argument("--kinds", nargs="+", choices=KINDS_RUN, default=list(KINDS_RUN),
                   metavar="KIND",
                   help=f"with --baselines: the signature kinds scored (default: all of "
                        f"{', '.join(KINDS_RUN)})")
    p.add_argument("--json", metavar="OUT.json", help="write scores, files, labels and distance matrices")
    p.add_argument("--figure", metavar="OUT.png", help="write the distance-matrix figure")
    p.set_defaults(run=run)


def compare_and_report(folder, labels_csv, args, *, title=None, json_path=None, figure_path=None,
                       compare=True, out=None):
    """The whole of ``evaluate`` from parsed options: compute, print the table, write JSON and
    figure. Returns the results of :func:`~o3d_schrodinger.retrieval.measuring.evaluation.evaluate_potentials`."""
    from o3d_schrodinger.retrieval.measuring.evaluation import (evaluate_folder, format_table,
                                                      results_document, write_figure, write_json)

    out = sys.stdout if out is None else out
    results, main = evaluate_folder(folder, signature_kwargs(args), labels_csv=labels_csv,
                                    compare=compare, weights=getattr(args, "weights", None),
                                    **run_kwargs(args))
    first = next(iter(results.values()))
    print(f"{folder}: {len(first['files'])} meshes, {len(set(first['labels']))} classes", file=out)
    print(format_table(results), file=out)
    for pot, res in results.items():
        if res.get("weights_mode") == LEARN:
            shown = ", ".join(f"{p} {w:.3g}" for p, w in res["weights"].items())
            print(f"{pot}: scores leave-one-out (each query ranked by weights fitted without "
                  f"it); weights fitted on all {len(res['labels'])} labels: {shown}", file=out)
    if json_path:
        write_json(results_document(results, main), json_path)
        print(f"wrote {json_path}", file=out)
    if figure_path:
        write_figure(results, figure_path, title=title)
        print(f"wrote {figure_path}", file=out)
    return results


#: The perturbation magnitudes' flags: (flag, argparse attribute, Magnitudes field).
_MAGNITUDE_FLAGS = (("--cut", "cut", "cut"), ("--noise", "noise", "noise"),
                    ("--relight", "relight", "relight"),
                    ("--perturb-decimate", "perturb_decimate", "decimate"),
                    ("--sparse-points", "sparse_points", "points"),
                    ("--cloud-noise", "cloud_noise", "cloud_noise"))


def run_baselines(args, out=None) -> dict:
    """``evaluate DIR --baselines``: :func:`~o3d_schrodinger.retrieval.measuring.realbench.run_benchmark`
    on the folder, its tables printed, its JSON written with ``--json``."""
    from o3d_schrodinger.retrieval.running.collection import Progress
    from o3d_schrodinger.retrieval.measuring.evaluation import load_collection, write_json
    from o3d_schrodinger.retrieval.measuring.perturb import PERTURBATIONS, Magnitudes
    from o3d_schrodinger.retrieval.measuring.realbench import (CLOUD_POINTS, DECIMATE, KINDS_RUN,
                                                               SEED_MAX, benchmark_document,
                                                               format_benchmark,
                                                               format_perturbations,
                                                               run_benchmark)

    out = sys.stdout if out is None else out
    decimate = DECIMATE if args.decimate is None else args.decimate
    points = CLOUD_POINTS if args.cloud_points is None else args.cloud_points
    seed = 0 if args.seed is None else args.seed
    if not 0 < decimate <= 1:
        raise ValueError(f"--decimate must lie in (0, 1], got {decimate}")
    if points < 100:
        raise ValueError(f"--cloud-points must be at least 100, got {points}")
    if not 0 <= seed <= SEED_MAX:
        raise ValueError(f"--seed must lie in [0, {SEED_MAX}] (Open3D's sampler takes a 32-bit "
                         f"signed seed), got {seed}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    perturb = getattr(args, "perturb", None)
    perturbations = () if perturb is None else tuple(perturb or PERTURBATIONS)
    given: dict[str, Any] = {field: getattr(args, attr, None) for flag, attr, field in _MAGNITUDE_FLAGS}
    given = {field: value for field, value in given.items() if value is not None}
    if given and not perturbations:
        flags = [flag for flag, attr, _ in _MAGNITUDE_FLAGS if getattr(args, attr, None) is not None]
        raise ValueError(f"{' and '.join(flags)} only shape{'s' if len(flags) == 1 else ''} the "
                         "perturbed copies: add --perturb, or leave "
                         f"{'it' if len(flags) == 1 else 'them'} out")
    magnitudes = None
    if perturbations:
        if "relight" in given:
            given["relight"] = tuple(given["relight"])
        try:
            magnitudes = Magnitudes(**given)
        except ValueError as exc:
            raise ValueError(f"--perturb: {exc}") from None
    paths, labels = load_collection(args.dir, args.labels)
    params = {k: v for k, v in signature_kwargs(args).items() if k not in ("potential", "signature")}
    bar = Progress(len(paths), label="files")
    try:
        doc = run_benchmark(paths, labels, params, workers=args.workers, decimate=decimate,
                            points=points, seed=seed, progress=lambda *_: bar.step(),
                            perturbations=perturbations, magnitudes=magnitudes,
                            kinds=getattr(args, "kinds", None) or KINDS_RUN)
    finally:
        bar.close()
    print(f"{args.dir}: {len(paths)} meshes, {len(set(labels))} classes; copies: decimated to "
          f"{decimate:g} of the triangles, Poisson-disk clouds of {points} points", file=out)
    print(format_benchmark(doc), file=out)
    if perturbations and magnitudes is not None:
        m = magnitudes
        print(f"\nScans as they come (seed {seed}): each copy queries the originals, rank 1 "
              f"of {len(paths)} (mAP); cut {m.cut:g} of the area, noise {m.noise:g} and cloud "
              f"noise {m.cloud_noise:g} of the diagonal, relit {m.relight[0]:g} c^{m.relight[1]:g}"
              f" + {m.relight[2]:g}, decimated to {m.decimate:g}, clouds of {m.points} points",
              file=out)
        print(format_perturbations(doc), file=out)
    print(f"({doc['wall_time_s']:.0f} s)", file=out)
    if args.json:
        write_json(benchmark_document(doc), args.json)
        print(f"wrote {args.json}", file=out)
    return doc


def run(args) -> int:
    from o3d_schrodinger.parameters import used

    if args.baselines or args.perturb is not None:
        if args.figure or args.compare:
            raise ValueError("--baselines runs its own protocols: --figure and --compare are for "
                             "the plain evaluate")
        run_baselines(args)
        return 0
    alone = [flag for flag, value in (("--decimate", args.decimate),
                                      ("--cloud-points", args.cloud_points),
                                      ("--seed", args.seed),
                                      *((f, getattr(args, a, None)) for f, a, _ in _MAGNITUDE_FLAGS))
             if value is not None]
    if alone:
        raise ValueError(f"{' and '.join(alone)} only shape{'s' if len(alone) == 1 else ''} the "
                         "copies of --baselines (the real-scan benchmark): add --baselines, or "
                         f"leave {'it' if len(alone) == 1 else 'them'} out")
    if args.weights == LEARN and not learnable(kind_of(args.signature)):
        raise ValueError(f"--weights learn fits the part weights of --signature parts, not "
                         f"{args.signature!r}")
    if args.weights not in (None, LEARN) and args.weights not in kind_of(args.signature).tasks:
        with_tasks = [k.name for k in KINDS.values() if k.tasks]
        raise ValueError(f"--weights is for --signature {' or '.join(with_tasks)}, and a task of "
                         f"that kind (--signature {args.signature}: "
                         f"{', '.join(kind_of(args.signature).tasks) or 'none'})")

    if args.bins < 2 and used("bins", vars(args)):
        import warnings

        warnings.warn(f"--bins {args.bins}: every histogram is one bin holding all the mass, so "
                      "every histogram distance is 0 and the scores below mean nothing",
                      UserWarning, stacklevel=2)
    title = f"{Path(args.dir).name}: {kind_of(args.signature).distance}"
    compare_and_report(args.dir, args.labels, args, title=title,
                       json_path=args.json, figure_path=args.figure, compare=args.compare)
    return 0
