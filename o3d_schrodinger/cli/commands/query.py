"""``o3d-schrodinger query MESH --db FILE.sqlite``: the indexed shapes nearest to MESH."""

from __future__ import annotations

import json
from types import SimpleNamespace

from o3d_schrodinger.io.formats import format_names


def add_parser(sub):
    p = sub.add_parser("query", help="rank indexed shapes by distance to a mesh's signature",
                       description="Compute the signature of MESH with the parameters FILE.sqlite "
                                   "was built with and list the K nearest indexed shapes, "
                                   "nearest first, by the distance of the index's signature "
                                   "kind (Euclidean for spectra, closed-form EMD in bins for "
                                   "histograms).")
    p.add_argument("mesh", metavar="MESH", help=f"mesh or point-cloud file ({format_names()})")
    p.add_argument("--db", metavar="FILE.sqlite", required=True, help="index built by `index`")
    p.add_argument("-k", type=int, default=10, help="how many shapes (default: %(default)s; "
                                                    "all when K exceeds the index size)")
    p.add_argument("--json", action="store_true",
                   help='print {"results": [{"file", "class", "distance"}, ...]}')
    p.set_defaults(run=run)


def run(args) -> int:
    from o3d_schrodinger.retrieval.running.collection import rewarn, signature_task
    from o3d_schrodinger.retrieval.storing.index import SignatureIndex
    from o3d_schrodinger.signature.kinds import kind_of

    if args.k < 1:
        raise ValueError(f"-k must be a positive integer, got {args.k}")
    with SignatureIndex(args.db) as idx:
        idx.check_current()
        result = signature_task(str(args.mesh), idx.params)
        rewarn(result)
        kind = idx.kind
        made = SimpleNamespace(signature=result["signature"], params=result["params"])
        ranked = idx.query(made, args.k)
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
