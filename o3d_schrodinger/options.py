"""Options shared by several commands."""

from __future__ import annotations

POTENTIAL_CHOICES = ["none", "log-gradient", "gradient", "intensity", "log-intensity"]


def add_signature_options(p, *, potential_default="log-gradient"):
    """The parameters of :func:`o3d_schrodinger.describe` as options."""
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
