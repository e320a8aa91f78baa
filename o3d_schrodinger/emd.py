"""Earth Mover's Distance between histogram signatures; the only module that imports pyemd.

Ground distance: the bin-index distance ``|i - j|`` (EMD in units of bins). For it the 1-D EMD
has the exact closed form ``sum_b |A_b - B_b|`` with ``A, B`` the cumulative histograms
(normalised histograms of equal mass), used by default. Pele & Werman's FastEMD (pyemd,
``backend='cpp'``) computes the same number, and also serves the thresholded ground distance
``min(|i - j|, T)`` that Pele and Werman recommend.
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidHistogramError

__all__ = ["check_histogram", "emd", "emd_closed_form", "emd_pyemd", "pairwise_emd",
           "emd_to_many", "ground_distance"]


def check_histogram(h, name="histogram", length=None) -> np.ndarray:
    """A normalised float64 C-contiguous copy of ``h``; :class:`InvalidHistogramError` when it cannot be used."""
    a = np.asarray(h)
    if a.ndim != 1:
        raise InvalidHistogramError(f"{name} must be one-dimensional, got shape {a.shape}")
    if a.size == 0:
        raise InvalidHistogramError(f"{name} is empty")
    if not np.issubdtype(a.dtype, np.number):
        raise InvalidHistogramError(f"{name} must be numeric, got dtype {a.dtype}")
    a = np.ascontiguousarray(a, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise InvalidHistogramError(f"{name} has {int((~np.isfinite(a)).sum())} NaN or infinite bins")
    if np.any(a < 0):
        raise InvalidHistogramError(f"{name} has negative mass in {int((a < 0).sum())} bins")
    total = a.sum()
    if not total > 0:
        raise InvalidHistogramError(f"{name} has zero total mass")
    if length is not None and a.size != length:
        raise InvalidHistogramError(f"histograms differ in length: {length} and {a.size}")
    return a / total


def ground_distance(bins: int, threshold: float | None = None) -> np.ndarray:
    """``|i - j|`` (or ``min(|i - j|, threshold)``) as a ``(bins, bins)`` float64 matrix."""
    i = np.arange(bins, dtype=np.float64)
    d = np.abs(i[:, None] - i[None, :])
    return d if threshold is None else np.minimum(d, float(threshold))


def emd_closed_form(a, b) -> float:
    """Exact 1-D EMD for ground distance ``|i - j|``: L1 distance of the cumulative histograms."""
    a = check_histogram(a, "first histogram")
    b = check_histogram(b, "second histogram", length=a.size)
    return float(np.abs(np.cumsum(a - b)).sum())


def emd_pyemd(a, b, *, threshold: float | None = None) -> float:
    """EMD by Pele & Werman's FastEMD (pyemd ``backend='cpp'``), ground distance ``|i - j|``
    or ``min(|i - j|, threshold)``."""
    import pyemd

    a = check_histogram(a, "first histogram")
    b = check_histogram(b, "second histogram", length=a.size)
    return float(pyemd.emd(a, b, ground_distance(a.size, threshold), backend="cpp"))


def emd(a, b, *, method: str = "closed-form", threshold: float | None = None) -> float:
    """EMD between two histograms; ``method`` is ``"closed-form"`` (default) or ``"pyemd"``."""
    if method == "closed-form":
        if threshold is not None:
            raise ValueError("the closed form serves the ground distance |i - j| only; "
                             "use method='pyemd' for a threshold")
        return emd_closed_form(a, b)
    if method == "pyemd":
        return emd_pyemd(a, b, threshold=threshold)
    raise ValueError(f"method must be 'closed-form' or 'pyemd', got {method!r}")


def _check_stack(H, name="signatures"):
    H = np.asarray(H)
    if H.ndim != 2 or H.shape[0] == 0:
        raise InvalidHistogramError(f"{name} must be a non-empty (N, bins) array, got shape {H.shape}")
    return np.stack([check_histogram(h, f"{name}[{i}]") for i, h in enumerate(H)])


def pairwise_emd(H, *, method: str = "closed-form", threshold: float | None = None,
                 chunk: int = 256) -> np.ndarray:
    """Symmetric ``(N, N)`` EMD matrix of the signatures ``H`` (``(N, bins)``)."""
    H = _check_stack(H)
    N = H.shape[0]
    if method == "closed-form" and threshold is None:
        C = np.cumsum(H, axis=1)
        D = np.empty((N, N))
        for s in range(0, N, chunk):
            D[s:s + chunk] = np.abs(C[s:s + chunk, None, :] - C[None, :, :]).sum(axis=2)
        np.fill_diagonal(D, 0.0)
        return 0.5 * (D + D.T)
    D = np.zeros((N, N))
    for i in range(N):
        for j in range(i + 1, N):
            D[i, j] = D[j, i] = emd(H[i], H[j], method=method, threshold=threshold)
    return D


def emd_to_many(q, H, *, chunk: int = 65536) -> np.ndarray:
    """Closed-form EMD of one signature ``q`` against every row of ``H``, vectorised."""
    q = check_histogram(q, "query")
    H = np.asarray(H, dtype=np.float64)
    if H.ndim != 2 or H.shape[1] != q.size:
        raise InvalidHistogramError(f"signatures must be (N, {q.size}), got shape {H.shape}")
    cq = np.cumsum(q)
    out = np.empty(H.shape[0])
    for s in range(0, H.shape[0], chunk):
        block = np.cumsum(H[s:s + chunk], axis=1)
        block /= block[:, -1:]
        out[s:s + chunk] = np.abs(block - cq).sum(axis=1)
    return out
