"""Distance matrices, ranking and retrieval metrics.

Conventions
-----------
* ``D`` is an ``(N, N)`` matrix of finite, non-negative distances; row ``i`` ranks every other
  shape for the query ``i``. The diagonal is ignored: **a query never retrieves itself**.
* Ranking is ascending distance; exact ties are broken by index (stable sort), so results are
  deterministic.
* For a query of class ``c`` with ``C`` members, the ``R = C - 1`` other members are relevant.
  **Queries from a class of size 1** have nothing to retrieve: they are left out of every
  per-query metric (``queries`` counts the queries that are kept), but they still take part as
  distractors in the other queries' rankings and in ``mean_between``.
* Per-query metrics are averaged over the kept queries; ``nearest_correct`` and
  ``second_nearest_correct`` are counts over them (the rows of Table 1 of Iglesias & Kimmel).

References
----------
P. Shilane, P. Min, M. Kazhdan, T. Funkhouser, "The Princeton Shape Benchmark", SMI 2004
(first tier, second tier, DCG). R. Iglesias, R. Kimmel, "Schrodinger Diffusion for Shape
Analysis with Texture" (Table 1: nearest / second nearest in class, normalised mean distances).
"""

from __future__ import annotations

import numpy as np

from o3d_schrodinger.signature.emd import pairwise_emd

__all__ = ["compare", "signature_distance_matrix", "signature_distances_to", "distance_matrix", "check_distance_matrix", "ranking", "nearest", "retrieval_metrics",
           "METRIC_KEYS"]

#: Keys of :func:`retrieval_metrics`, in table order.
METRIC_KEYS = ("n", "queries", "nearest_correct", "second_nearest_correct", "mean_within",
               "mean_between", "first_tier", "second_tier", "dcg", "map")

EMD_METHODS = ("closed-form", "pyemd")


def distance_matrix(signatures, *, method: str = "closed-form") -> np.ndarray:
    """Symmetric ``(N, N)`` EMD matrix of ``(N, bins)`` histogram signatures.

    Parameters
    ----------
    signatures : (N, bins) array_like of float
        One histogram per row (normalised here; see :func:`o3d_schrodinger.signature.emd.check_histogram`).
    method : {"closed-form", "pyemd"}
        ``"closed-form"``: the exact 1-D EMD for the ground distance ``|i - j|`` (L1 distance of
        cumulative histograms, vectorised); ``"pyemd"``: Pele & Werman's FastEMD, the same
        number by a general solver (slow: ``N (N - 1) / 2`` calls).

    Returns
    -------
    (N, N) ndarray of float64
        Zero diagonal, in units of bins.
    """
    if method not in EMD_METHODS:
        raise ValueError(f"method must be one of {EMD_METHODS}, got {method!r}")
    return pairwise_emd(signatures, method=method)


def signature_distance_matrix(signatures, *, kind: str = "histogram", bins: int | None = None,
                              method: str = "closed-form") -> np.ndarray:
    """``(N, N)`` distances between signatures of ``kind`` (``params["signature"]``).

    Parameters
    ----------
    signatures : (N, d) array_like of float
    kind : {"histogram", "spectrum", "both"}
        ``"histogram"``: EMD in bins (:func:`distance_matrix`); ``"spectrum"``: Euclidean
        distance of the ShapeDNA vectors (as ShapeDNA compares them); ``"both"``: each of the
        two divided by its median over the pairs of the collection, then added, so neither part
        dominates by its units.
    bins : int
        Histogram bins (the split of a ``"both"`` signature).
    method : {"closed-form", "pyemd"}
        How the EMD of the histogram parts is computed.

    Returns
    -------
    (N, N) float64
        Symmetric, zero diagonal.

    Raises
    ------
    ValueError
        ``"both"`` without ``bins``, or an unknown ``kind``.
    """
    from o3d_schrodinger.signature.descriptors import split_signature

    H = np.asarray(signatures, dtype=np.float64)
    if kind == "histogram":
        return distance_matrix(H, method=method)
    if kind == "both" and bins is None:
        raise ValueError("bins is needed to split 'both' signatures")
    hist, spec = split_signature(H, kind, bins or 0)
    Ds = np.sqrt(np.maximum(np.sum((spec[:, None, :] - spec[None, :, :]) ** 2, axis=2), 0.0))
    if kind == "spectrum":
        return Ds
    return _median_normalised(distance_matrix(hist, method=method)) + _median_normalised(Ds)


def compare(a, b) -> float:
    """Distance between two :class:`~o3d_schrodinger.pipeline.Description` of one parameter
    set: Euclidean for spectra, EMD in bins for histograms, the sum of both for ``"both"``
    (not median-normalised: for a collection use :func:`signature_distance_matrix`).

    Raises ``ValueError`` when the two were described with other signature kinds or lengths.

    Parameters
    ----------
    a, b : Description
        Their ``params["signature"]``, ``params["bins"]`` and signature shapes must agree.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        Other signature kinds, bins or lengths.
    InvalidHistogramError
        A histogram part the EMD cannot use.
    """
    from o3d_schrodinger.signature.emd import emd
    from o3d_schrodinger.signature.descriptors import split_signature

    kind, bins = a.params.get("signature"), a.params.get("bins")
    if (kind, bins) != (b.params.get("signature"), b.params.get("bins")) or \
            np.shape(a.signature) != np.shape(b.signature):
        raise ValueError(f"signatures of other kinds cannot be compared: {kind!r} ({np.size(a.signature)} "
                         f"values) against {b.params.get('signature')!r} ({np.size(b.signature)})")
    ha, sa = split_signature(a.signature, kind, bins)
    hb, sb = split_signature(b.signature, kind, bins)
    d = 0.0
    if ha is not None:
        d += emd(ha, hb)
    if sa is not None:
        d += float(np.linalg.norm(np.asarray(sa) - np.asarray(sb)))
    return d


def signature_distances_to(query, signatures, *, kind: str = "histogram", bins: int | None = None):
    """``(N,)`` distances from one signature to each row of ``signatures`` (see
    :func:`signature_distance_matrix`; for ``"both"`` each part is divided by its median over
    the ``N`` distances).

    Parameters
    ----------
    query : (L,) array_like of float
    signatures : (N, L) or (L,) array_like of float
        One signature per row.
    kind : {"histogram", "spectrum", "both"}
    bins : int, optional
        Length of the histogram part of a ``"both"`` signature.

    Returns
    -------
    (N,) float64

    Raises
    ------
    ValueError
        An unknown ``kind``.
    InvalidHistogramError
        A histogram query the EMD cannot use, or rows of another length.
    """
    from o3d_schrodinger.signature.emd import emd_to_many
    from o3d_schrodinger.signature.descriptors import split_signature

    q = np.asarray(query, dtype=np.float64)
    H = np.atleast_2d(np.asarray(signatures, dtype=np.float64))
    if kind == "histogram":
        return emd_to_many(q, H)
    qh, qs = split_signature(q, kind, bins or 0)
    hh, hs = split_signature(H, kind, bins or 0)
    ds = np.linalg.norm(hs - qs[None, :], axis=1)
    if kind == "spectrum":
        return ds
    de = emd_to_many(qh, hh)
    return _median_scaled(de) + _median_scaled(ds)


def _median_scaled(d):
    med = float(np.median(d)) if d.size else 0.0
    return d / med if med > 0 else d


def _median_normalised(D):
    off = D[~np.eye(len(D), dtype=bool)]
    med = float(np.median(off)) if off.size else 0.0
    return D / med if med > 0 else D


def check_distance_matrix(D, name: str = "D") -> np.ndarray:
    """``D`` as a float64 array; ``ValueError`` unless square, finite and ``>= 0``.

    Parameters
    ----------
    D : (N, N) array_like of float
    name : str
        Named in the messages.

    Returns
    -------
    (N, N) float64

    Raises
    ------
    ValueError
        Empty, not square, NaN or infinite entries, or negative entries.
    """
    A = np.asarray(D, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty square (N, N) matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name} has {int((~np.isfinite(A)).sum())} NaN or infinite entries")
    if np.any(A < 0):
        raise ValueError(f"{name} has {int((A < 0).sum())} negative entries; distances must be >= 0")
    return A


def _check_index(i, N):
    if not isinstance(i, (int, np.integer)) or isinstance(i, bool) or not 0 <= i < N:
        raise IndexError(f"query index must be an integer in [0, {N}), got {i!r}")
    return int(i)


def ranking(D, i) -> np.ndarray:
    """Every index but ``i``, by ascending ``D[i]`` (ties by index): shape ``(N - 1,)``.

    Parameters
    ----------
    D : (N, N) array_like of float
        A distance matrix (:func:`check_distance_matrix`).
    i : int
        The query, in ``[0, N)``.

    Returns
    -------
    (N - 1,) int

    Raises
    ------
    ValueError
        A bad ``D`` (:func:`check_distance_matrix`).
    IndexError
        ``i`` not an integer in ``[0, N)``.
    """
    D = check_distance_matrix(D)
    i = _check_index(i, D.shape[0])
    return _ranking(D, i)


def _ranking(D, i):
    order = np.argsort(D[i], kind="stable")
    return order[order != i]


def nearest(D, i, k: int = 1) -> np.ndarray:
    """The ``k`` nearest other shapes of query ``i`` (indices, nearest first).

    ``k`` larger than ``N - 1`` returns all ``N - 1`` others.

    Parameters
    ----------
    D : (N, N) array_like of float
        A distance matrix (:func:`check_distance_matrix`).
    i : int
        The query, in ``[0, N)``.
    k : int
        >= 1.

    Returns
    -------
    (min(k, N - 1),) int

    Raises
    ------
    ValueError
        ``k`` not a positive integer, or a bad ``D``.
    IndexError
        ``i`` not an integer in ``[0, N)``.
    """
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
        raise ValueError(f"k must be a positive integer, got {k!r}")
    return ranking(D, i)[:int(k)]


def retrieval_metrics(D, labels) -> dict:
    """Retrieval scores of the distance matrix ``D`` for the classes ``labels``.

    Parameters
    ----------
    D : (N, N) array_like of float
        Distances (see the module's conventions; the diagonal is ignored).
    labels : sequence of N hashable
        Class of each shape.

    Returns
    -------
    dict
        ``n``
            Number of shapes ``N``.
        ``queries``
            Number of queries scored (shapes whose class has another member).
        ``nearest_correct``
            Count of queries whose nearest other shape is in the query's class.
        ``second_nearest_correct``
            Count of queries whose second nearest other shape is in the query's class
            (independently of the first).
        ``mean_within``, ``mean_between``
            Mean of ``D / max(D)`` over the ordered pairs ``i != j`` of the same / of different
            classes (``max`` over all off-diagonal entries): the paper's normalised mean
            distance. NaN when there is no such pair or every distance is zero.
        ``first_tier``, ``second_tier``
            Recall of the query's ``R = C - 1`` class mates among its ``R`` / ``2 R`` nearest
            other shapes (Princeton Shape Benchmark), averaged over queries.
        ``dcg``
            Normalised discounted cumulative gain: with gain ``G_i = 1`` when the ``i``-th nearest
            is a class mate, ``DCG = G_1 + sum_{i >= 2} G_i / log2(i)``, divided by the ideal
            ``1 + sum_{i=2}^{R} 1 / log2(i)``; averaged over queries.
        ``map``
            Mean over queries of the average precision ``(1 / R) sum_{r: G_r = 1} P@r``, with
            ``P@r`` the fraction of class mates among the ``r`` nearest.

        Counts are ``int``, the rest ``float`` (per-query averages are NaN when no query is
        kept).

    Examples
    --------
    >>> D = [[0, 1, 4, 5], [1, 0, 3, 6], [4, 3, 0, 2], [5, 6, 2, 0]]
    >>> m = retrieval_metrics(D, ["a", "a", "b", "b"])
    >>> m["nearest_correct"], m["first_tier"], m["map"]
    (4, 1.0, 1.0)
    """
    D = check_distance_matrix(D)
    N = D.shape[0]
    labels = list(labels)
    if len(labels) != N:
        raise ValueError(f"labels must have one entry per row of D ({N}), got {len(labels)}")
    _, lab = np.unique(np.asarray([str(x) for x in labels]), return_inverse=True)
    lab = lab.reshape(-1)
    same = lab[:, None] == lab[None, :]
    off = ~np.eye(N, dtype=bool)

    top = D[off].max() if N > 1 else 0.0
    Dn = D / top if top > 0 else np.full_like(D, np.nan)
    within = Dn[same & off]
    between = Dn[~same]
    out = {"n": int(N)}
    per = {"nearest": [], "second": [], "ft": [], "st": [], "dcg": [], "ap": []}
    for i in range(N):
        rel = same[i, _ranking(D, i)]            # (N - 1,) gains in rank order
        R = int(rel.sum())
        if R == 0:
            continue
        per["nearest"].append(bool(rel[0]))
        per["second"].append(bool(rel[1]) if rel.size > 1 else False)
        per["ft"].append(rel[:R].sum() / R)
        per["st"].append(rel[:2 * R].sum() / R)
        ranks = np.arange(1, rel.size + 1)
        disc = np.ones(rel.size)
        disc[1:] = 1.0 / np.log2(ranks[1:])
        per["dcg"].append(float((rel * disc).sum() / disc[:R].sum()))
        hits = np.cumsum(rel)
        per["ap"].append(float((hits[rel] / ranks[rel]).sum() / R))

    def mean(values):
        return float(np.mean(values)) if len(values) else float("nan")

    out["queries"] = len(per["nearest"])
    out["nearest_correct"] = int(sum(per["nearest"]))
    out["second_nearest_correct"] = int(sum(per["second"]))
    out["mean_within"] = mean(within) if within.size and top > 0 else float("nan")
    out["mean_between"] = mean(between) if between.size and top > 0 else float("nan")
    out["first_tier"] = mean(per["ft"])
    out["second_tier"] = mean(per["st"])
    out["dcg"] = mean(per["dcg"])
    out["map"] = mean(per["ap"])
    return out
