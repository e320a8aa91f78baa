"""Command line: ``o3d-schrodinger COMMAND ...``.

Each command lives in ``o3d_schrodinger/cli/commands/<name>.py`` with ``add_parser(subparsers)``
and ``run(args) -> int``; it parses, calls the library and prints, and heavy imports happen
inside ``run``. Exit status: 0 on success, 1 on bad input (one line ``error: ...`` on stderr, no
traceback), 2 on usage errors, 130 on Ctrl-C, 143 on SIGTERM.

:func:`main` leaves no process-wide state behind: warnings are printed as ``warning: ...``
inside a :func:`warnings.catch_warnings` block around the command, its stderr log handler is
removed and the root logger's level and the SIGTERM handler are restored when it returns.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import warnings

__all__ = ["main", "COMMANDS"]

#: Command modules, in the order ``--help`` lists them.
COMMANDS = ["describe", "evaluate", "demo", "render", "index", "query", "cache", "info"]


def _build_parser():
    parser = argparse.ArgumentParser(
        prog="o3d-schrodinger",
        description="Schrodinger diffusion signatures and retrieval for textured meshes.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log details to stderr")
    from o3d_schrodinger._version import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"o3d_schrodinger.cli.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"o3d_schrodinger.cli.commands.{name}":
                continue  # command not built yet
            raise
        module.add_parser(sub)
    return parser


def _expected_errors():
    from o3d_schrodinger.errors import O3DSchrodingerError

    return (O3DSchrodingerError, ValueError, TypeError, OSError, IndexError)


class Terminated(KeyboardInterrupt):
    """SIGTERM (from ``timeout``, systemd, a batch scheduler), raised like Ctrl-C so that every
    ``finally`` runs: worker pools are killed and reaped, the index is closed."""


def _on_sigterm(signum, frame):
    raise Terminated()


_OUTPUT_OPTIONS = (("output", "-o"), ("json", "--json"), ("figure", "--figure"))


def _check_output(parser, option, value, *, folder_ok=False):
    """An output path must be writable before any work is done (``folder_ok``: a folder is
    allowed, the command picks the name inside it)."""
    import os
    from pathlib import Path

    p = Path(value)
    if p.is_dir():
        if folder_ok and os.access(p, os.W_OK):
            return
        parser.error(f"{option} {value}: is a folder" + ("" if folder_ok else ", expected a file path"))
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        parser.error(f"{option} {value}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        parser.error(f"{option} {value}: not writable")


def _check_usage(parser, args) -> None:
    """Option values that cannot work are usage errors (exit 2) before any work starts: the
    describe options by :func:`o3d_schrodinger.parameters.resolve` (every one, used or not)."""
    from o3d_schrodinger.parameters import from_arguments, resolve

    value = getattr(args, "workers", None)
    if value is not None and value < 1:
        parser.error(f"--workers must be a positive integer, got {value}")
    given = from_arguments(args)
    if given:
        try:
            resolve(given)
        except (TypeError, ValueError) as exc:
            parser.error(_as_flags(str(exc)))
        from o3d_schrodinger.memory import available

        try:  # the memory setting of every describe, checked once (not blamed on each file)
            available()
        except ValueError as exc:
            parser.error(str(exc))
    for attr, option in _OUTPUT_OPTIONS:
        value = getattr(args, attr, None)
        if isinstance(value, str) and value:
            _check_output(parser, option, value, folder_ok=args.command == "describe")


def _as_flags(message: str) -> str:
    """The library's message with each option named as its flag (``min_component`` ->
    ``--min-component``)."""
    import re

    from o3d_schrodinger.parameters import PARAMETERS

    for p in PARAMETERS:
        message = re.sub(rf"(?<![\w-]){p.name}(?!\w)", p.flag, message, count=1)
    return message


def _warning_printer():
    """``warnings.showwarning`` for one command: ``warning: <message>`` on stderr, and a
    machine-wide warning (OpenCL's fallback, raised again for every worker) only once."""
    from o3d_schrodinger.errors import BackendFallbackWarning

    seen = set()

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, BackendFallbackWarning):
            if str(message) in seen:
                return
            seen.add(str(message))
        print(f"warning: {message}", file=sys.stderr)

    return show


def _log_handler(verbose):
    """A stderr handler on the root logger when it has none (as ``logging.basicConfig``), and
    the root level; returns what :func:`_restore_logging` needs to undo both."""
    root = logging.getLogger()
    handler = None
    if not root.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        root.addHandler(handler)
    level = root.level
    root.setLevel(logging.INFO if verbose else logging.WARNING)
    return handler, level


def _restore_logging(state) -> None:
    handler, level = state
    root = logging.getLogger()
    root.setLevel(level)
    if handler is not None:
        root.removeHandler(handler)
        handler.close()


def main(argv=None) -> int:
    """Run ``o3d-schrodinger ARGV`` (default ``sys.argv[1:]``) and return the exit status."""
    import signal

    parser = _build_parser()
    args = parser.parse_args(argv)
    _check_usage(parser, args)
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread
        previous = None
    logs = _log_handler(args.verbose)
    from o3d_schrodinger.errors import InsufficientMemoryError
    from o3d_schrodinger.progress import reporting

    try:
        # long stages report on stderr (a bar on a terminal, lines every few seconds otherwise)
        with warnings.catch_warnings(), reporting(True):  # both undone on the way out
            warnings.showwarning = _warning_printer()
            return int(args.run(args) or 0)
    except Terminated:
        print("error: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except InsufficientMemoryError as exc:  # refused before the work, with the figures
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except MemoryError:
        print("error: out of memory (the input is too large for this machine)", file=sys.stderr)
        return 1
    except _expected_errors() as exc:
        text = " ".join(str(exc).split("\n")[0].split()) or type(exc).__name__
        print(f"error: {text}", file=sys.stderr)
        return 1
    finally:
        _restore_logging(logs)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
