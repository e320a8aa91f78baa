"""Histogram signatures of diffusion-distance maps.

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

from dataclasses import dataclass

import numpy as np

from o3d_schrodinger.spectral.diffusion import spectral_weights

__all__ = ["HISTOGRAM_RULES", "SIGNATURES", "rms_distance", "distance_histogram", "HistogramInfo",
           "spectrum_signature", "split_signature", "signature_length", "DEFAULT_SIGNATURE"]

HISTOGRAM_RULES = ("rms", "max")
#: Signature kinds: the paper's distance histogram, the area-normalised reweighted spectrum
#: (ShapeDNA of the Schrodinger operator), both side by side, the parts signature
#: (:mod:`~o3d_schrodinger.signature.parts`: geometry and texture kept apart) and the local
#: signature (:mod:`~o3d_schrodinger.signature.local`: the distribution of what the diffusion
#: says near each point, for scans that show part of a surface).
SIGNATURES = ("histogram", "spectrum", "both", "parts", "local")
#: The default kind: the spectrum retrieved at least as well as the histogram on every fair
#: benchmark (README, "Fair benchmarks").
DEFAULT_SIGNATURE = "spectrum"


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


def spectrum_signature(eigenvalues, area: float) -> np.ndarray:
    """ShapeDNA of the operator: ``lambda_j * area / j`` for ``j = 1..k``.

    Area normalisation makes it scale-invariant and reweighting by ``1 / j`` keeps every entry
    near ``4 pi`` (Weyl's law), so the Euclidean distance between two signatures weighs all the
    modes alike (Reuter et al.; LaPy's ``normalize_ev`` with ``method="geometry"`` and
    ``reweight_ev``). With a potential the eigenvalues carry the texture too.

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
        Ascending, the first one ``lambda_1``.
    area : float
        The surface area.

    Returns
    -------
    (k,) float64
    """
    lam = np.asarray(eigenvalues, dtype=np.float64)
    return lam * float(area) / np.arange(1, lam.size + 1)


def signature_length(kind: str = DEFAULT_SIGNATURE, *, bins: int = 120, k: int = 100,
                     samples: int = 100) -> int:
    """Length of a signature of ``kind``: ``bins``, ``k``, ``bins + k``, for ``"parts"`` the
    sum of :func:`~o3d_schrodinger.signature.parts.parts_length`, for ``"local"``
    :func:`~o3d_schrodinger.signature.local.local_length` of ``samples`` cells.

    Parameters
    ----------
    kind : {"histogram", "spectrum", "both", "parts", "local"}
    bins : int
        Histogram bins.
    k : int
        Eigenvalues in the spectrum part.
    samples : int
        Cells of a ``"local"`` signature.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        An unknown ``kind``.
    """
    if kind not in SIGNATURES:
        raise ValueError(f"signature must be one of {SIGNATURES}, got {kind!r}")
    if kind == "parts":
        from o3d_schrodinger.signature.parts import parts_length

        return sum(parts_length(k).values())
    if kind == "local":
        from o3d_schrodinger.signature.local import local_length

        return local_length(samples)
    return {"histogram": bins, "spectrum": k, "both": bins + k}[kind]


def split_signature(signature, kind: str, bins: int):
    """``(histogram, spectrum)`` parts of a signature of ``kind``; a missing part is ``None``.

    Parameters
    ----------
    signature : (..., L) array_like of float
        One signature or a stack of them (last axis the signature).
    kind : {"histogram", "spectrum", "both", "parts", "local"}
    bins : int
        Length of the histogram part (used by ``"both"`` only).

    Returns
    -------
    histogram : (..., bins) float64 or None
    spectrum : (..., L - bins) float64 or None
        For ``"parts"`` and ``"local"`` the whole signature (their parts:
        :func:`~o3d_schrodinger.signature.parts.split_parts`,
        :func:`~o3d_schrodinger.signature.local.split_local`).

    Raises
    ------
    ValueError
        An unknown ``kind``.
    """
    s = np.asarray(signature, dtype=np.float64)
    if kind == "histogram":
        return s, None
    if kind in ("spectrum", "parts", "local"):
        return None, s
    if kind == "both":
        return s[..., :bins], s[..., bins:]
    raise ValueError(f"signature must be one of {SIGNATURES}, got {kind!r}")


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
