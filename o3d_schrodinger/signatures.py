"""Histogram signatures of diffusion-distance maps.

Binning rule (shared by every shape, so signatures are comparable)
------------------------------------------------------------------
Distances are first divided by the shape's RMS diffusion distance over *all* vertex pairs,
``D_rms^2 = sum_j w_j^2 * 2 Var(phi_j)`` (exact from the spectrum, no sampling; ``w_j`` the
spectral weights). The ratios are binned on the fixed range ``[0, upper]`` (default 3) with
``bins`` equal bins; the few ratios above ``upper`` go to the last bin (counted in
``clipped``), none is dropped. The histogram is normalised to sum 1. The ratio is invariant to
rigid motions, vertex order, uniform scaling and (to first order) mesh resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .diffusion import spectral_weights

__all__ = ["HISTOGRAM_RULES", "rms_distance", "distance_histogram", "HistogramInfo"]

HISTOGRAM_RULES = ("rms", "max")


@dataclass(frozen=True)
class HistogramInfo:
    rule: str
    upper: float
    scale: float
    clipped: float  # fraction of values put in the last bin from above ``upper``

    def as_dict(self):
        return {"rule": self.rule, "range": [0.0, self.upper], "scale": self.scale,
                "clipped_fraction": self.clipped,
                "description": ("distance / RMS distance over all vertex pairs, fixed range"
                                if self.rule == "rms" else "distance / largest sampled distance")}


def rms_distance(eigenvalues, eigenvectors, t: float, *, shifted: bool = True) -> float:
    """RMS of ``d_t(x, y)`` over all ordered vertex pairs, exactly: ``sum_j w_j^2 2 Var(phi_j)``."""
    phi = np.asarray(eigenvectors, dtype=np.float64)
    w = spectral_weights(eigenvalues, t, power=1.0, shifted=shifted)
    var = phi.var(axis=0)
    return float(np.sqrt(np.sum(w * w * 2.0 * var)))


def distance_histogram(distances, *, bins: int = 120, rule: str = "rms", scale: float | None = None,
                       upper: float = 3.0):
    """One normalised histogram of all the values in ``distances``.

    Parameters
    ----------
    distances : array_like of float, any shape, ``>= 0``
    bins : int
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
    hist = np.bincount(idx, minlength=bins).astype(np.float64)
    hist /= hist.sum()
    clipped = float(np.mean(r > top))
    return hist, HistogramInfo(rule=rule, upper=top, scale=float(scale), clipped=clipped)
