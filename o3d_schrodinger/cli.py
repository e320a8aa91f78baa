"""Command line: ``o3d-schrodinger COMMAND ...``.

Each command lives in ``o3d_schrodinger/commands/<name>.py`` with ``add_parser(subparsers)``
and ``run(args) -> int``; heavy imports happen inside ``run``. Exit status: 0 on success, 1 on
bad input (one line ``error: ...`` on stderr, no traceback), 2 on usage errors.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import warnings

__all__ = ["main", "COMMANDS"]

#: Command modules, in the order ``--help`` lists them.
COMMANDS = ["describe", "evaluate", "demo", "render", "index", "query"]


def _build_parser():
    parser = argparse.ArgumentParser(
        prog="o3d-schrodinger",
        description="Schrodinger diffusion signatures and retrieval for textured meshes.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log details to stderr")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"o3d_schrodinger.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"o3d_schrodinger.commands.{name}":
                continue  # command not built yet
            raise
        module.add_parser(sub)
    return parser


def _expected_errors():
    from .errors import O3DSchrodingerError

    return (O3DSchrodingerError, ValueError, TypeError, OSError, IndexError)


def main(argv=None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")

    def _warn(message, category, filename, lineno, file=None, line=None):
        print(f"warning: {message}", file=sys.stderr)

    warnings.showwarning = _warn
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except _expected_errors() as exc:
        text = " ".join(str(exc).split("\n")[0].split()) or type(exc).__name__
        print(f"error: {text}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
