"""The keywords of :func:`~o3d_schrodinger.describe` and of a collection run as ``argparse``
options, for the command line and for scripts (``examples/tosca_table1.py``).

:func:`add_signature_options` / :func:`signature_kwargs` turn the describe keywords into options
and back; :func:`add_run_options` / :func:`run_kwargs` do the same for how a collection is
computed (workers, cache, EMD solver: the keywords of
:func:`~o3d_schrodinger.retrieval.evaluation.evaluate_potentials`).
"""

from __future__ import annotations

__all__ = ["POTENTIAL_CHOICES", "add_signature_options", "signature_kwargs", "add_run_options",
           "run_kwargs"]

POTENTIAL_CHOICES = ["none", "log-gradient", "gradient", "intensity", "log-intensity"]


def add_signature_options(p, *, potential_default="log-gradient"):
    """Add the parameters of :func:`o3d_schrodinger.describe` to ``p`` as options.

    Parameters
    ----------
    p : argparse.ArgumentParser
    potential_default : str
        Default of ``--potential``.
    """
    p.add_argument("--potential", choices=POTENTIAL_CHOICES, default=potential_default,
                   help="potential V (default: %(default)s; 'none' is plain heat diffusion)")
    p.add_argument("--k", type=int, default=100, help="eigenpairs (default: %(default)s)")
    p.add_argument("--samples", type=int, default=100, help="farthest-point sources (default: %(default)s)")
    p.add_argument("--bins", type=int, default=120, help="histogram bins (default: %(default)s)")
    p.add_argument("--backend", choices=["auto", "opencl", "numpy"], default="auto",
                   help="Laplacian/gradient implementation (default: %(default)s = OpenCL when available)")
    p.add_argument("--operator", choices=["cotangent", "belkin"], default="cotangent",
                   help="surface Laplacian: 'cotangent' (default; stiffness with lumped mass, the "
                        "generalised eigenproblem) or 'belkin' (the paper's Gaussian one-ring)")
    p.add_argument("--signature", choices=["spectrum", "histogram", "both"], default="spectrum",
                   help="the area-normalised reweighted 'spectrum' (default; ShapeDNA of the "
                        "Schrodinger operator), the paper's distance 'histogram', or 'both'")
    p.add_argument("--bandwidth", default="robust",
                   help="Gaussian bandwidth of --operator belkin: 'robust' (default), 'paper' "
                        "(median edge / 5) or a number")
    p.add_argument("--t0", type=float, default=None, help="dimensionless diffusion time")
    p.add_argument("--alpha0", type=float, default=None, help="dimensionless potential strength")
    p.add_argument("--beta0", type=float, default=None, help="dimensionless gradient scale")
    p.add_argument("--keep-largest", action="store_true",
                   help="keep only the largest connected component of each mesh")
    p.add_argument("--min-component", type=float, default=None,
                   help="drop connected components under this fraction of the area as floating "
                        "fragments (default: the library's, 0.05; 0 keeps all)")
    p.add_argument("--smoothing", type=float, default=None,
                   help="heat-diffusion time, in squared texture lengths, that denoises the colours "
                        "before their gradient (default: the library's; 0 turns it off)")
    p.add_argument("--texture-scale", type=float, default=None,
                   help="texture length as a fraction of sqrt(area) (default: the library's; 0: "
                        "the median edge)")


def signature_kwargs(args) -> dict:
    """The :func:`~o3d_schrodinger.describe` keywords of parsed :func:`add_signature_options`.

    Options left at ``None`` (``--smoothing``, ``--min-component``, ``--texture-scale``) are
    left out, so that the library's defaults apply; a numeric ``--bandwidth`` becomes a float.
    """
    bw = args.bandwidth
    try:
        bw = float(bw)
    except (TypeError, ValueError):
        pass
    kwargs = dict(potential=args.potential, k=args.k, samples=args.samples, bins=args.bins,
                  backend=args.backend, operator=args.operator, signature=args.signature,
                  bandwidth=bw, t0=args.t0, alpha0=args.alpha0,
                  beta0=args.beta0, keep_largest=args.keep_largest)
    if getattr(args, "smoothing", None) is not None:
        kwargs["smoothing"] = args.smoothing
    if getattr(args, "min_component", None) is not None:
        kwargs["min_component"] = args.min_component
    if getattr(args, "texture_scale", None) is not None:
        kwargs["texture_scale"] = args.texture_scale
    return kwargs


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
    """Keywords of :func:`~o3d_schrodinger.retrieval.evaluation.evaluate_potentials` (``workers``,
    ``cache_dir``, ``method``) from parsed :func:`add_run_options`."""
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    cache = False if args.no_cache else (args.cache if args.cache is not None else None)
    return dict(workers=args.workers, cache_dir=cache, method=args.emd)
