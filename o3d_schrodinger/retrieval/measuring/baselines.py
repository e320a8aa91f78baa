"""Simple baselines to report beside the Schrodinger signatures.

* :func:`d2_histogram`: Osada et al.'s D2 shape distribution, the histogram of distances between
  random pairs of points drawn uniformly (by area) on the surface, divided by their mean;
* :func:`rgb_histogram`: the colour distribution of points drawn uniformly on the surface
  (a joint RGB histogram), the texture-only baseline;
* :func:`l1_matrix`: all-pairs L1 distances, the usual comparison of both;
* :func:`baseline_descriptors`: both, as the real-scan benchmark defines them: one set of
  :data:`RGB_SAMPLES` (6,000) area-weighted coloured surface samples; D2 the distances of all
  pairs of those samples over their mean, in :data:`D2_BINS` (32) bins on ``[0, 3]``; RGB their
  colours in :data:`RGB_BINS` (6) bins per channel; both compared by L1. For a point cloud its
  points are the samples (Poisson-disk points are uniform by area; at most
  :data:`RGB_SAMPLES` of them, drawn without replacement).

Both histograms are distributions over the surface, not over the vertices, so they do not
change with the triangulation. They are baselines to report beside the signatures, never parts
of them.

References
----------
R. Osada, T. Funkhouser, B. Chazelle, D. Dobkin, "Shape distributions", ACM TOG 2002.
"""

from __future__ import annotations

import numpy as np

__all__ = ["surface_samples", "d2_histogram", "rgb_histogram", "l1_matrix", "d2_of_points",
           "d2_of_samples", "rgb_of_colors", "baseline_descriptors", "D2_PAIRS", "D2_BINS",
           "RGB_SAMPLES", "RGB_BINS"]

#: D2 of random point pairs (:func:`d2_of_points`, :func:`d2_histogram`): pairs, and the bins on
#: ``[0, 3]`` mean distances of every D2 here (the real-scan benchmark's included).
D2_PAIRS, D2_BINS = 20000, 32
#: The real-scan benchmark's samples (area-weighted, coloured: D2 of all their pairs and the
#: RGB histogram) and the RGB bins per channel.
RGB_SAMPLES, RGB_BINS = 6000, 6


def surface_samples(vertices, triangles, count: int, *, colors=None, rng=None):
    """``count`` points drawn uniformly (by area) on the triangles, with interpolated colours.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    count : int
    colors : (n, 3) array_like of float, optional
        Per-vertex colours, interpolated barycentrically at the samples.
    rng : int, numpy.random.Generator or None
        Seed or generator (:func:`numpy.random.default_rng`).

    Returns
    -------
    points : (count, 3) float64
    colors : (count, 3) float64 or None
    """
    rng = np.random.default_rng(rng)
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    a = 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)
    pick = rng.choice(len(t), size=count, p=a / a.sum())
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    w = np.column_stack([1 - s, s * (1 - r2), s * r2])
    tri = t[pick]
    pts = np.einsum("ni,nij->nj", w, v[tri])
    cols = None
    if colors is not None:
        c = np.asarray(colors, dtype=np.float64)
        cols = np.einsum("ni,nij->nj", w, c[tri])
    return pts, cols


def d2_histogram(vertices, triangles, *, pairs: int = 200000, bins: int = D2_BINS, upper: float = 3.0,
                 rng=0) -> np.ndarray:
    """D2 shape distribution: ``(bins,)`` histogram of pair distances over their mean, on
    ``[0, upper]`` (larger values in the last bin), normalised to sum 1.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    pairs : int
        Random point pairs (``2 * pairs`` surface samples).
    bins : int
    upper : float
        Upper end of the range, in units of the mean distance.
    rng : int, numpy.random.Generator or None
        Seed or generator of the samples.

    Returns
    -------
    (bins,) float64
    """
    p, _ = surface_samples(vertices, triangles, 2 * pairs, rng=rng)
    return _d2(p[:pairs], p[pairs:], bins, upper)


def _d2(a, b, bins, upper):
    return _d2_of_distances(np.linalg.norm(a - b, axis=1), bins, upper)


def _d2_of_distances(d, bins, upper):
    r = d / d.mean()
    idx = np.minimum((r * (bins / upper)).astype(np.int32), bins - 1)
    h = np.bincount(idx, minlength=bins).astype(np.float64)
    return h / h.sum()


def d2_of_points(points, *, pairs: int = D2_PAIRS, bins: int = D2_BINS, upper: float = 3.0,
                 rng=0) -> np.ndarray:
    """D2 of a point cloud: the distances of ``pairs`` random pairs of its points (drawn with
    replacement, the two of a pair distinct), over their mean, as :func:`d2_histogram`.

    Parameters
    ----------
    points : (n, 3) array_like of float, ``n >= 2``
    pairs, bins, upper, rng
        As :func:`d2_histogram`.

    Returns
    -------
    (bins,) float64
    """
    p = np.asarray(points, dtype=np.float64)
    rng = np.random.default_rng(rng)
    i = rng.integers(0, len(p), pairs)
    j = (i + rng.integers(1, len(p), pairs)) % len(p)
    return _d2(p[i], p[j], bins, upper)


def d2_of_samples(points, *, bins: int = D2_BINS, upper: float = 3.0) -> np.ndarray:
    """D2 of all ``n (n - 1) / 2`` pairs of ``points`` (surface samples), over their mean, as
    :func:`d2_histogram` bins them (6,000 samples: 18M distances, about 0.2 GB at once).

    Parameters
    ----------
    points : (n, 3) array_like of float, ``n >= 2``
    bins, upper
        As :func:`d2_histogram`.

    Returns
    -------
    (bins,) float64

    Examples
    --------
    >>> d2_of_samples([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]], bins=3).tolist()  # 3/4, 3/4, 3/2
    [0.6666666666666666, 0.3333333333333333, 0.0]
    """
    from scipy.spatial.distance import pdist

    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or len(p) < 2:
        raise ValueError(f"D2 needs at least 2 points, got {p.shape}")
    return _d2_of_distances(pdist(p), bins, upper)


def rgb_of_colors(colors, *, samples: int = RGB_SAMPLES, bins: int = RGB_BINS,
                  rng=0) -> np.ndarray:
    """Joint RGB histogram of ``samples`` colours drawn (with replacement) from ``colors``, as
    :func:`rgb_histogram` bins them.

    Parameters
    ----------
    colors : (n, 3) array_like of float in [0, 1]
    samples, bins, rng
        As :func:`rgb_histogram`.

    Returns
    -------
    (bins**3,) float64
    """
    c = np.asarray(colors, dtype=np.float64)
    c = c[np.random.default_rng(rng).integers(0, len(c), samples)]
    return _rgb(c, bins)


def _rgb(c, bins):
    q = np.clip((np.clip(c, 0, 1) * bins).astype(int), 0, bins - 1)
    idx = (q[:, 0] * bins + q[:, 1]) * bins + q[:, 2]
    h = np.bincount(idx, minlength=bins ** 3).astype(np.float64)
    return h / h.sum()


def baseline_descriptors(vertices, triangles=None, colors=None, *, rng=0) -> dict:
    """``{"D2": ..., "RGB": ...}`` of a mesh (``triangles`` given) or a point cloud, as the
    real-scan benchmark defines them (module docstring); ``"RGB"`` is None without colours.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int, optional
        None or empty for a point cloud.
    colors : (n, 3) array_like of float, optional
    rng : int
        Seed of the samples.

    Returns
    -------
    dict
    """
    if triangles is not None and len(triangles):
        points, cols = surface_samples(vertices, triangles, RGB_SAMPLES, colors=colors, rng=rng)
    else:
        points = np.asarray(vertices, dtype=np.float64)
        cols = None if colors is None else np.asarray(colors, dtype=np.float64)
        if len(points) > RGB_SAMPLES:
            pick = np.sort(np.random.default_rng(rng).choice(len(points), RGB_SAMPLES,
                                                             replace=False))
            points, cols = points[pick], None if cols is None else cols[pick]
    return {"D2": d2_of_samples(points), "RGB": None if cols is None else _rgb(cols, RGB_BINS)}


def rgb_histogram(vertices, triangles, colors, *, samples: int = 100000, bins: int = 8,
                  rng=0) -> np.ndarray:
    """Joint RGB histogram ``(bins**3,)`` of the colours of ``samples`` surface points.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    colors : (n, 3) array_like of float
        Per-vertex colours in ``[0, 1]`` (clipped).
    samples : int
    bins : int
        Bins per channel.
    rng : int, numpy.random.Generator or None
        Seed or generator of the samples.

    Returns
    -------
    (bins**3,) float64
        Sums to 1; bin ``(r * bins + g) * bins + b``.
    """
    _, c = surface_samples(vertices, triangles, samples, colors=colors, rng=rng)
    return _rgb(c, bins)


def l1_matrix(H) -> np.ndarray:
    """``(N, N)`` L1 distances between the rows of ``H``.

    Parameters
    ----------
    H : (N, d) array_like of float

    Returns
    -------
    (N, N) float64
    """
    H = np.asarray(H, dtype=np.float64)
    return np.abs(H[:, None, :] - H[None, :, :]).sum(axis=2)
