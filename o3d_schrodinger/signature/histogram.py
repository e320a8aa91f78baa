"""The ``"histogram"`` signature: the paper's histogram of diffusion distances, compared by EMD.

Binning rule (shared by every shape, so signatures are comparable)
------------------------------------------------------------------
Distances are first divided by the shape's RMS diffusion distance over *all* pairs of surface
points, ``D_rms^2 = sum_j w_j^2 * 2 Var(phi_j)`` (exact from the spectrum, no sampling; ``w_j``
the spectral weights, ``Var`` the area-weighted variance). Each distance counts with the area
of its target vertex times the area of its source's Voronoi cell, so the histogram is the
distribution over the surface, not over the vertex list. The ratios are binned on the fixed range ``[0, upper]`` (default 3) with
``bins`` equal bins; the few ratios above ``upper`` go to the last bin (counted in
``clipped``), none is dropped. The histogram is normalised to sum 1. The ratio is invariant to
rigid motions, vertex order, uniform scaling and (to first order) mesh resolution.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from o3d_schrodinger.signature.base import Kind, SignatureContext
from o3d_schrodinger.signature.emd import emd, emd_to_many, pairwise_emd
from o3d_schrodinger.spectral.diffusion import (diffusion_distances, source_areas,
                                                spectral_weights)

__all__ = ["HISTOGRAM_RULES", "rms_distance", "distance_histogram", "HistogramInfo",
           "HistogramKind", "HISTOGRAM"]

log = logging.getLogger(__name__)

HISTOGRAM_RULES = ("rms", "max")


@dataclass(frozen=True)
class HistogramInfo:
    """How a distance histogram was binned.

    Attributes
    ----------
    rule : {"rms", "max"}
        The normalisation rule.
    upper : float
        Upper end of the binned range ``[0, upper]`` of the divided distances (1 for ``"max"``).
    scale : float
        The value the distances were divided by (the largest distance for ``"max"``).
    clipped : float
        Fraction of values put in the last bin from above ``upper`` (weighted, with weights).
    """
    rule: str
    upper: float
    scale: float
    clipped: float  # fraction of values put in the last bin from above ``upper``

    def as_dict(self):
        return {"rule": self.rule, "range": [0.0, self.upper], "scale": self.scale,
                "clipped_fraction": self.clipped,
                "description": ("distance / RMS distance over all pairs of surface points, fixed "
                                "range; targets weighted by area, sources by their cells' areas"
                                if self.rule == "rms" else "distance / largest sampled distance")}


def rms_distance(eigenvalues, eigenvectors, t: float, *, shifted: bool = True,
                 weights=None) -> float:
    """RMS of ``d_t(x, y)`` over all pairs of surface points, exactly:
    ``sum_j w_j^2 2 Var(phi_j)``.

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
    eigenvectors : (n, k) array_like of float
    t : float
    shifted : bool
        Shift the eigenvalues by the smallest (see
        :func:`~o3d_schrodinger.spectral.diffusion.spectral_weights`).
    weights : (n,) array_like of float, optional
        The area each vertex stands for (the lumped mass): the pairs are then drawn from the
        surface, not from the vertex list, and the variance is the area-weighted one. Equal
        weights when omitted.

    Returns
    -------
    float
    """
    phi = np.asarray(eigenvectors, dtype=np.float64)
    w = spectral_weights(eigenvalues, t, power=1.0, shifted=shifted)
    if weights is None:
        var = phi.var(axis=0)
    else:
        a = np.asarray(weights, dtype=np.float64)
        a = a / a.sum()
        mean = a @ phi
        var = a @ (phi * phi) - mean * mean
    return float(np.sqrt(np.sum(w * w * 2.0 * np.maximum(var, 0.0))))


def distance_histogram(distances, *, bins: int = 120, rule: str = "rms", scale: float | None = None,
                       upper: float = 3.0, weights=None, source_weights=None):
    """One normalised histogram of all the values in ``distances``.

    Parameters
    ----------
    distances : array_like of float, any shape, ``>= 0``
        With ``weights``: ``(sources, n)``, each row one source's distances to every vertex.
    bins : int
    weights : (n,) array_like of float, optional
        The area of each target vertex: the histogram is then the distribution of distances to
        a point drawn uniformly on the surface, the same whatever the triangulation. Each
        value counts once when omitted.
    source_weights : (sources,) array_like of float, optional
        With ``weights``: the area each source (row) stands for
        (:func:`~o3d_schrodinger.spectral.diffusion.source_areas`); equal when omitted.
    rule : {"rms", "max"}
        ``rms``: divide by ``scale`` (the shape's RMS pair distance, see :func:`rms_distance`) and
        bin ``[0, upper]``; ``max``: divide by the largest value and bin ``[0, 1]``.
    Returns
    -------
    hist : (bins,) float64, sums to 1
    info : HistogramInfo
    """
    d = np.asarray(distances, dtype=np.float64).ravel()
    if not isinstance(bins, (int, np.integer)) or bins < 1:
        raise ValueError(f"bins must be a positive integer, got {bins!r}")
    if d.size == 0:
        raise ValueError("no distances to bin")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"{int((~np.isfinite(d)).sum())} distances are NaN or infinite")
    if rule == "rms":
        if scale is None or not (scale > 0 and np.isfinite(scale)):
            raise ValueError(f"rule 'rms' needs a positive finite scale, got {scale!r}")
        r = d / scale
        top = float(upper)
    elif rule == "max":
        scale = float(d.max())
        if not scale > 0:
            raise ValueError("all distances are zero: nothing to bin")
        r = d / scale
        top = 1.0
    else:
        raise ValueError(f"histogram rule must be one of {HISTOGRAM_RULES}, got {rule!r}")
    idx = np.minimum((r * (bins / top)).astype(np.int64), bins - 1)
    if weights is None:
        wv = None
    else:
        a = np.asarray(weights, dtype=np.float64).reshape(-1)
        D = np.asarray(distances)
        if D.ndim != 2 or D.shape[1] != a.size:
            raise ValueError(f"weights must have one value per column of distances "
                             f"{D.shape}, got {a.shape}")
        if not (np.all(np.isfinite(a)) and np.all(a >= 0) and a.sum() > 0):
            raise ValueError("weights must be finite, >= 0 and not all zero")
        if source_weights is None:
            ws = np.ones(D.shape[0])
        else:
            ws = np.asarray(source_weights, dtype=np.float64).reshape(-1)
            if ws.size != D.shape[0] or not (np.all(np.isfinite(ws)) and np.all(ws >= 0) and ws.sum() > 0):
                raise ValueError(f"source_weights must be {D.shape[0]} finite values >= 0, not all "
                                 f"zero, got shape {ws.shape}")
        wv = (ws[:, None] * a[None, :]).ravel()
    hist = np.bincount(idx, weights=wv, minlength=bins).astype(np.float64)
    hist /= hist.sum()
    clipped = float(np.mean(r > top)) if wv is None else float(np.sum(wv * (r > top)) / wv.sum())
    return hist, HistogramInfo(rule=rule, upper=top, scale=float(scale), clipped=clipped)


def _histogram_of(ctx: SignatureContext) -> tuple[np.ndarray, HistogramInfo]:
    """The distance histogram of a description (:class:`HistogramKind`), its stages lapped
    ``"distances"`` and ``"histogram"``."""
    disc, opts = ctx.disc, ctx.options
    vals, vecs, weight = ctx.eigenvalues, ctx.eigenvectors, disc.vertex_area
    log.info("stage distances: diffusion distances from %d sources", len(ctx.samples))
    D = diffusion_distances(vals, vecs, ctx.samples, ctx.t)
    ctx.lap("distances")
    scale = rms_distance(vals, vecs, ctx.t, weights=weight)
    cells = source_areas(disc.points, ctx.samples, weight)
    hist, info = distance_histogram(D, bins=opts.bins, rule=opts.histogram, scale=scale,
                                    upper=opts.histogram_upper, weights=weight,
                                    source_weights=cells)
    ctx.lap("histogram")
    return hist, info


class HistogramKind(Kind):
    """The paper's histogram of diffusion distances from farthest-point sources (module
    docstring), compared by EMD with ground distance ``|i - j|``, in bins
    (:mod:`~o3d_schrodinger.signature.emd`; the histograms must sum to 1)."""

    name = "histogram"
    distance = "EMD (bins)"
    column = "EMD (bins)"
    description = "the paper's distance 'histogram' (EMD)"
    options = ("samples", "bins", "t0", "histogram", "histogram_upper")
    record_keys = ("histogram", "ground_distance")

    def reads(self, options):
        rms = options.get("histogram") == "rms"   # the upper end is the fixed range's
        return frozenset(o for o in self.options if o != "histogram_upper" or rms)

    def length(self, options):
        return int(options["bins"])

    def compute(self, ctx):
        hist, info = _histogram_of(ctx)
        return hist, {"histogram": info.as_dict(), "ground_distance": "|i - j| in bins"}

    def matrix(self, signatures, *, bins=None, method="closed-form", weights=None):
        self.check_weights(weights)
        return pairwise_emd(self.stack(signatures), method=method)

    def to_many(self, query, signatures, *, bins=None, weights=None):
        self.check_weights(weights)
        q, H = self.query_and_stack(query, signatures)
        return emd_to_many(q, H)

    def pair(self, a, b, *, bins=None, weights=None):
        self.check_weights(weights)
        a, b = self.two(a, b)
        return emd(a, b)


#: The ``"histogram"`` kind.
HISTOGRAM = HistogramKind()
