"""The keywords of :func:`~o3d_schrodinger.describe` and of a collection run as ``argparse``
options, for the command line and for scripts (``examples/tosca_table1.py``).

:func:`add_signature_options` / :func:`signature_kwargs` turn the describe keywords into options
and back; :func:`add_run_options` / :func:`run_kwargs` do the same for how a collection is
computed (workers, cache, EMD solver: the keywords of
:func:`~o3d_schrodinger.retrieval.measuring.evaluation.evaluate_potentials`).
"""

from __future__ import annotations

from o3d_schrodinger.discretization.operators import POTENTIALS
from o3d_schrodinger.parameters import add_arguments, from_arguments

__all__ = ["POTENTIAL_CHOICES", "add_signature_options", "signature_kwargs", "add_run_options",
           "run_kwargs"]

POTENTIAL_CHOICES = list(POTENTIALS)
#: Options describe takes that the commands do not offer as flags (the worker pools set the
#: solver's threads per task).
_NOT_FLAGS = ("threads",)


def add_signature_options(p, *, potential_default="log-gradient"):
    """Add the parameters of :func:`o3d_schrodinger.describe` to ``p`` as options, made from
    :data:`o3d_schrodinger.parameters.PARAMETERS` (flags, defaults, units and help).

    Parameters
    ----------
    p : argparse.ArgumentParser
    potential_default : str
        Default of ``--potential``.
    """
    add_arguments(p, defaults={"potential": potential_default}, skip=_NOT_FLAGS)


def signature_kwargs(args) -> dict:
    """The :func:`~o3d_schrodinger.describe` keywords of parsed :func:`add_signature_options`
    (checked by :func:`o3d_schrodinger.parameters.resolve` before any work, see
    ``cli.main``)."""
    return from_arguments(args)


def add_run_options(p):
    """Add ``--workers``, ``--cache``, ``--no-cache``, ``--emd`` to ``p``: how the signatures of
    a collection are computed and compared.

    Parameters
    ----------
    p : argparse.ArgumentParser
    """
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes, one shape each (default: the usable CPUs, as for "
                        "index; 1 = in this process)")
    p.add_argument("--cache", metavar="DIR", default=None,
                   help="signature cache folder (default: $XDG_CACHE_HOME/o3d_schrodinger)")
    p.add_argument("--no-cache", action="store_true", help="compute every signature anew, store nothing")
    p.add_argument("--emd", choices=["closed-form", "pyemd"], default="closed-form",
                   help="EMD solver (default: %(default)s; both give the same numbers)")


def run_kwargs(args) -> dict:
    """Keywords of :func:`~o3d_schrodinger.retrieval.measuring.evaluation.evaluate_potentials` (``workers``,
    ``cache_dir``, ``method``) from parsed :func:`add_run_options`."""
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    cache = False if args.no_cache else (args.cache if args.cache is not None else None)
    return dict(workers=args.workers, cache_dir=cache, method=args.emd)
