"""``o3d-schrodinger query MESH --db FILE.sqlite``: the indexed shapes nearest to MESH."""

from __future__ import annotations

import json

from o3d_schrodinger.io.formats import format_names
from o3d_schrodinger.signature.kinds import KINDS


def add_parser(sub):
    p = sub.add_parser("query", help="rank indexed shapes by distance to a mesh's signature",
                       description="Compute the signature of MESH with the parameters FILE.sqlite "
                                   "was built with (an indexed, unchanged file: its stored "
                                   "signature) and list the K nearest indexed shapes, "
                                   "nearest first, by the distance of the index's signature "
                                   "kind (Euclidean for spectra, closed-form EMD in bins for "
                                   "histograms). Files are named as they were given to `index`.")
    p.add_argument("mesh", metavar="MESH",
                   help=f"mesh or point-cloud file ({format_names()}), or an indexed shape as "
                        "a result names it")
    p.add_argument("--db", metavar="FILE.sqlite", required=True, help="index built by `index`")
    p.add_argument("-k", "--k", dest="k", type=int, default=10,
                   help="how many shapes (default: %(default)s; all when K exceeds the index "
                        "size)")
    tasks = list(dict.fromkeys(task for kind in KINDS.values() for task in kind.tasks))
    p.add_argument("--weights", choices=tasks, default=None,
                   help="'parts' indexes only: the task whose part weights the distance uses "
                        "(default: category)")
    p.add_argument("--json", action="store_true",
                   help='print {"results": [{"file", "key", "class", "distance"}, ...]}')
    p.set_defaults(run=run)


def run(args) -> int:
    from o3d_schrodinger.retrieval.storing.index import SignatureIndex
    from o3d_schrodinger.signature.kinds import kind_of

    if args.k < 1:
        raise ValueError(f"-k must be a positive integer, got {args.k}")
    with SignatureIndex(args.db) as idx:
        kind = idx.kind
        if args.weights is not None and not kind_of(kind).tasks:
            raise ValueError(f"--weights is for 'parts' indexes; {args.db} holds {kind!r} "
                             "signatures")
        ranked = idx.query(args.mesh, args.k, weights=args.weights)
    if args.json:
        print(json.dumps({"results": ranked}))
        return 0
    width = max(len("file"), *(len(r["file"]) for r in ranked))
    cwidth = max(len("class"), *(len(str(r["class"] or "-")) for r in ranked))
    column = kind_of(kind).column
    dw = max(10, len(column))
    print(f"{'rank':>4}  {'file':<{width}}  {'class':<{cwidth}}  {column:>{dw}}")
    for i, r in enumerate(ranked, 1):
        print(f"{i:>4}  {r['file']:<{width}}  {str(r['class'] or '-'):<{cwidth}}  "
              f"{r['distance']:>{dw}.4f}")
    return 0
