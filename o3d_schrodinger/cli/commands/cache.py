"""``o3d-schrodinger cache info|clear``: what the cache folder holds, and emptying it.

The folder, its layout and its size limit (``O3DS_CACHE_MAX_MB``) are described in
:mod:`o3d_schrodinger.retrieval.storing.cache`; this command parses, calls it and prints.
"""

from __future__ import annotations

import json

__all__ = ["add_parser", "run"]


def add_parser(sub):
    p = sub.add_parser("cache", help="show or empty the signature and PoCL kernel caches",
                       description="The cache folder ($XDG_CACHE_HOME/o3d_schrodinger, else "
                                   "~/.cache/o3d_schrodinger) holds one signature per (file "
                                   "content, parameters) and PoCL's compiled kernels. It is kept "
                                   "under O3DS_CACHE_MAX_MB MiB (default 1024; 0: no limit), "
                                   "least recently used entries first out.")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    info = actions.add_parser("info", help="entries and size of the cache folder")
    info.add_argument("--json", action="store_true", help="print the numbers as one JSON object")
    clear = actions.add_parser("clear", help="delete every signature entry and every PoCL slot "
                                             "no running process holds")
    for q in (info, clear):
        q.add_argument("--cache", metavar="DIR", default=None,
                       help="cache folder (default: $XDG_CACHE_HOME/o3d_schrodinger)")
        q.set_defaults(run=run)
    p.set_defaults(run=run)


def _mib(n) -> str:
    return f"{n / 2 ** 20:.1f} MiB"


def run(args) -> int:
    from o3d_schrodinger.retrieval.storing.cache import ENV_MAX_MB, cache_info, clear_cache

    if args.action == "clear":
        res = clear_cache(args.cache)
        kept = f"; kept {res['kept']} in use" if res["kept"] else ""
        folder = cache_info(args.cache)["folder"]
        print(f"{folder}: removed {res['removed']} entries ({_mib(res['bytes'])}){kept}")
        return 0
    info = cache_info(args.cache)
    if args.json:
        print(json.dumps(info))
        return 0
    limit = "no limit" if info["limit_bytes"] is None else f"limit {_mib(info['limit_bytes'])}"
    sig, pocl, tmp = info["signature"], info["pocl"], info["temporary"]
    print(f"cache folder {info['folder']} ({limit}, {ENV_MAX_MB})")
    print(f"  signatures   {sig['entries']:6d} entries  {_mib(sig['bytes']):>12}")
    print(f"  PoCL kernels {pocl['entries']:6d} slots    {_mib(pocl['bytes']):>12}"
          f"  ({pocl['in_use']} in use)")
    if tmp["entries"]:
        print(f"  unfinished   {tmp['entries']:6d} files    {_mib(tmp['bytes']):>12}")
    print(f"  total                       {_mib(info['bytes']):>12}")
    return 0
