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

from typing import Any

import numpy as np

from o3d_schrodinger.description import described, is_description
from o3d_schrodinger.errors import ParameterMismatchError
from o3d_schrodinger.parameters import check_comparable, options_of
from o3d_schrodinger.signature.kinds import SIGNATURES, kind_of
from o3d_schrodinger.types import EmdMethod, SignatureName, Weights

__all__ = ["compare", "signature_distance_matrix", "signature_distances_to", "distance_matrix",
           "check_distance_matrix", "check_comparable", "is_description", "described",
           "ParameterMismatchError",
           "ranking",
           "nearest", "retrieval_metrics", "METRIC_KEYS"]

#: Keys of :func:`retrieval_metrics`, in table order.
METRIC_KEYS = ("n", "queries", "nearest_correct", "second_nearest_correct", "mean_within",
               "mean_between", "first_tier", "second_tier", "dcg", "map")

EMD_METHODS = ("closed-form", "pyemd")


def _collection(signatures, kind, bins, allow_mismatch):
    """``(H, kind, bins)`` of Descriptions (kind and bins read, parameters checked) or of an
    array (``kind`` required)."""
    items = list(signatures) if not isinstance(signatures, np.ndarray) else None
    if items and all(is_description(d) for d in items):
        items = [described(d) for d in items]
        first = items[0].params
        if not allow_mismatch:
            for i, d in enumerate(items[1:], 1):
                check_comparable(first, d.params, what=("first", f"{i}-th"))
        own_kind, own_bins = first.get("signature"), first.get("bins")
        if kind is not None and kind != own_kind:
            raise ParameterMismatchError(f"kind={kind!r} was asked for signatures of kind "
                                         f"{own_kind!r}")
        H = np.stack([np.asarray(d.signature, dtype=np.float64) for d in items])
        return H, kind_of(own_kind), own_bins
    if items and any(is_description(d) for d in items):
        raise TypeError("signatures must be all Descriptions or one array of signatures")
    if kind is None:
        raise TypeError(f"kind= is required for bare signature arrays (one of {SIGNATURES}: "
                        "the kind decides the distance); or pass the Descriptions, whose kind "
                        "is read")
    H = np.asarray(signatures, dtype=np.float64)
    if H.ndim == 1 and H.size == 0:   # no signatures at all (``[]``), not one empty signature
        H = H.reshape(0, 0)
    return H, kind_of(kind), bins


def signature_distance_matrix(signatures, *, kind: SignatureName | None = None,
                              bins: int | None = None, method: EmdMethod = "closed-form",
                              allow_mismatch: bool = False, weights: Weights = None) -> np.ndarray:
    """``(N, N)`` distances between signatures, by their kind's distance.

    Parameters
    ----------
    signatures : sequence of Description, or (N, d) array_like of float
        Descriptions: their kind and bins are read from ``params`` and their parameters must
        agree (:func:`check_comparable`). An array needs ``kind``.
    kind : {"histogram", "spectrum", "both", "parts"}, optional
        Required for an array: ``"histogram"``: EMD in bins (each row must sum to 1);
        ``"spectrum"``: Euclidean distance of the ShapeDNA vectors (as ShapeDNA compares them);
        ``"both"``: the histogram's EMD over its bins plus the spectra's RMS difference, each
        in a fixed unit (:mod:`o3d_schrodinger.signature.both`), so a pair's distance does
        not depend on the rest of the collection.
    bins : int
        Histogram bins (the split of a ``"both"`` array).
    method : {"closed-form", "pyemd"}
        How the EMD of the histogram parts is computed.
    allow_mismatch : bool
        Compare Descriptions made with other parameters all the same.
    weights : str or dict, optional
        ``"parts"`` only: the task (``"category"``, ``"articulated"``, ``"texture"``) or
        ``{part: weight}``
        (:func:`~o3d_schrodinger.signature.parts.part_weights`); default the category task's.

    Returns
    -------
    (N, N) float64
        Symmetric, zero diagonal; the same matrix ``evaluate`` scores (``(0, 0)`` for no
        signatures).

    Raises
    ------
    TypeError
        An array without ``kind``.
    ParameterMismatchError
        Descriptions of other parameters (a ``ValueError``).
    ValueError
        ``"both"`` without ``bins``, an unknown ``kind`` or ``method``.
    """
    if method not in EMD_METHODS:
        raise ValueError(f"method must be one of {EMD_METHODS}, got {method!r}")
    H, k, bins = _collection(signatures, kind, bins, allow_mismatch)
    if H.shape[0] == 0:
        return np.zeros((0, 0))
    return k.matrix(H, bins=bins, method=method, weights=weights)


def distance_matrix(signatures, *, kind: SignatureName | None = None, bins: int | None = None,
                    method: EmdMethod = "closed-form", allow_mismatch: bool = False,
                    weights: Weights = None) -> np.ndarray:
    """The same as :func:`signature_distance_matrix`: the distance follows the signature kind
    (read from Descriptions; ``kind=`` required for an array).

    Parameters
    ----------
    signatures, kind, bins, method, allow_mismatch, weights
        As :func:`signature_distance_matrix`.

    Returns
    -------
    (N, N) float64

    Examples
    --------
    >>> H = np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5]])
    >>> distance_matrix(H, kind="histogram").tolist()
    [[0.0, 1.0], [1.0, 0.0]]
    >>> float(distance_matrix(np.array([[0.0, 3.0], [4.0, 0.0]]), kind="spectrum")[0, 1])
    5.0
    """
    return signature_distance_matrix(signatures, kind=kind, bins=bins, method=method,
                                     allow_mismatch=allow_mismatch, weights=weights)


def compare(a, b, *, allow_mismatch: bool = False, weights: Weights = None) -> float:
    """Distance between two :class:`~o3d_schrodinger.pipeline.Description` of one parameter
    set: Euclidean for spectra, EMD in bins for histograms, the two parts in their fixed units
    for ``"both"``: the number :func:`signature_distance_matrix` gives for the pair.

    Parameters
    ----------
    a, b : Description
        Made with the same options where they shape the signature (kind, operator,
        potential, k, its strengths, ...: :func:`o3d_schrodinger.parameters.signature_options`).
    allow_mismatch : bool
        Compare descriptions of other parameters all the same (their kind and length must
        still agree).
    weights : str or dict, optional
        ``"parts"`` only: the task whose part weights the distance uses
        (:func:`~o3d_schrodinger.signature.parts.part_weights`).

    Returns
    -------
    float

    Raises
    ------
    ParameterMismatchError
        Other parameters (a ``ValueError``); the message lists each.
    ValueError
        Other signature kinds, bins or lengths (even with ``allow_mismatch``).
    InvalidHistogramError
        A histogram part the EMD cannot use.
    """
    if not (is_description(a) and is_description(b)):
        raise TypeError("compare() takes two Descriptions (from describe); for arrays use "
                        "o3d_schrodinger.signature.kinds.kind_of(kind).pair(a, b)")
    a, b = described(a), described(b)
    kind, bins = a.params.get("signature"), a.params.get("bins")
    layout = kind in SIGNATURES and (kind_of(kind).parts(options_of(a.params))
                                     != kind_of(kind).parts(options_of(b.params)))
    if kind != b.params.get("signature"):
        raise ValueError(f"signatures of other kinds cannot be compared: {kind!r} ({np.size(a.signature)} "
                         f"values) against {b.params.get('signature')!r} ({np.size(b.signature)})")
    # of one kind: the options that differ (k, bins, ...) say why they cannot be compared
    if not allow_mismatch:
        check_comparable(a.params, b.params)
    if layout or np.shape(a.signature) != np.shape(b.signature):
        raise ValueError(f"two {kind!r} signatures of {np.size(a.signature)} and "
                         f"{np.size(b.signature)} values cannot be compared, even with "
                         f"allow_mismatch (k {a.params.get('k')} and {b.params.get('k')}, bins "
                         f"{bins} and {b.params.get('bins')}): describe both with the same k"
                         + (" and bins" if kind == "both" else ""))
    return kind_of(kind).pair(a.signature, b.signature, bins=bins, weights=weights)


def signature_distances_to(query, signatures, *, kind: SignatureName | None = None,
                           bins: int | None = None, allow_mismatch: bool = False,
                           weights: Weights = None) -> np.ndarray:
    """``(N,)`` distances from one signature to each of ``signatures``, by their kind's distance
    (see :func:`signature_distance_matrix`): the row of the pair's distances, each what
    :func:`compare` gives.

    Parameters
    ----------
    query : Description or (L,) array_like of float
    signatures : sequence of Description, or (N, L) or (L,) array_like of float
    kind : {"histogram", "spectrum", "both", "parts"}, optional
        Required for arrays; must match Descriptions'.
    bins : int, optional
        Length of the histogram part of a ``"both"`` signature.
    allow_mismatch : bool
        Compare Descriptions made with other parameters all the same.
    weights : str or dict, optional
        ``"parts"`` only: part weights (:func:`signature_distance_matrix`).

    Returns
    -------
    (N,) float64

    Raises
    ------
    TypeError
        Arrays without ``kind``.
    ParameterMismatchError
        Descriptions of other parameters.
    ValueError
        An unknown ``kind``.
    InvalidHistogramError
        A histogram query the EMD cannot use, or rows of another length.
    """
    if is_description(query):
        if isinstance(signatures, np.ndarray) or not all(is_description(d) for d in signatures):
            raise TypeError("a Description query needs Descriptions to compare with")
        query = described(query)
        items = [described(d) for d in signatures]
        if not allow_mismatch:
            for i, d in enumerate(items):
                check_comparable(query.params, d.params, what=("query", f"{i}-th"))
        H, k, bins = _collection(items, kind, bins, True)
        if k.name != query.params.get("signature"):
            raise ParameterMismatchError("the query and the signatures are of other kinds")
        return k.to_many(query.signature, H, bins=bins, weights=weights)
    H, k, bins = _collection(np.atleast_2d(np.asarray(signatures, dtype=np.float64)), kind,
                             bins, allow_mismatch)
    return k.to_many(query, H, bins=bins, weights=weights)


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
    out: dict[str, Any] = {"n": int(N)}
    per: dict[str, list[float]] = {"nearest": [], "second": [], "ft": [], "st": [], "dcg": [], "ap": []}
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
