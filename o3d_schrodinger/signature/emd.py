"""Earth Mover's Distance between histogram signatures; the only module that imports pyemd.

Ground distance: the bin-index distance ``|i - j|`` (EMD in units of bins). For it the 1-D EMD
has the exact closed form ``sum_b |A_b - B_b|`` with ``A, B`` the cumulative histograms
(normalised histograms of equal mass), used by default. Pele & Werman's FastEMD (pyemd,
``backend='cpp'``) computes the same number, and also serves the thresholded ground distance
``min(|i - j|, T)`` that Pele and Werman recommend.
"""

from __future__ import annotations

import numpy as np

from o3d_schrodinger.errors import InvalidHistogramError

__all__ = ["check_histogram", "emd", "emd_closed_form", "emd_pyemd", "pairwise_emd",
           "emd_to_many", "ground_distance", "quantize", "PYEMD_RESOLUTION"]


def check_histogram(h, name="histogram", length=None) -> np.ndarray:
    """A normalised float64 C-contiguous copy of ``h``; :class:`InvalidHistogramError` when it
    cannot be used.

    Parameters
    ----------
    h : (bins,) array_like of float
        Non-negative masses, not all zero.
    name : str
        Named in the messages.
    length : int, optional
        The length ``h`` must have (that of the histogram it is compared with).

    Returns
    -------
    (bins,) float64
        Sums to 1.

    Raises
    ------
    InvalidHistogramError
        Not one-dimensional, empty, not numeric, NaN or infinite bins, negative mass, zero total
        mass, or a length other than ``length``.
    """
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
    peak = a.max()
    if not peak > 0:
        raise InvalidHistogramError(f"{name} has zero total mass")
    a = a / peak                # huge masses (near 1e308) would overflow their sum to inf
    total = a.sum()
    if length is not None and a.size != length:
        raise InvalidHistogramError(f"histograms differ in length: {length} and {a.size}")
    return a / total


def ground_distance(bins: int, threshold: float | None = None) -> np.ndarray:
    """``|i - j|`` (or ``min(|i - j|, threshold)``) as a ``(bins, bins)`` float64 matrix.

    Parameters
    ----------
    bins : int
    threshold : float, optional
        Saturation of the distance (none when omitted).

    Returns
    -------
    (bins, bins) float64
    """
    i = np.arange(bins, dtype=np.float64)
    d = np.abs(i[:, None] - i[None, :])
    return d if threshold is None else np.minimum(d, float(threshold))


def emd_closed_form(a, b) -> float:
    """Exact 1-D EMD for ground distance ``|i - j|``: L1 distance of the cumulative histograms.

    Parameters
    ----------
    a, b : (bins,) array_like of float
        Histograms of equal length (normalised here).

    Returns
    -------
    float
        In units of bins.

    Raises
    ------
    InvalidHistogramError
        A histogram :func:`check_histogram` refuses, or lengths that differ.
    """
    a = check_histogram(a, "first histogram")
    b = check_histogram(b, "second histogram", length=a.size)
    return float(np.abs(np.cumsum(a - b)).sum())


#: FastEMD's own resolution: it turns masses and costs into integers scaled to 10^6.
PYEMD_RESOLUTION = 1_000_000


def quantize(h, total: int = PYEMD_RESOLUTION) -> np.ndarray:
    """``h`` (normalised) as integer masses summing exactly to ``total`` (largest remainder).

    Parameters
    ----------
    h : (bins,) array_like of float
    total : int
        The integer total mass (default :data:`PYEMD_RESOLUTION`).

    Returns
    -------
    (bins,) float64
        Whole numbers summing to ``total``.

    Raises
    ------
    InvalidHistogramError
        A histogram :func:`check_histogram` refuses.
    """
    y = check_histogram(h) * total
    q = np.floor(y)
    short = int(round(total - q.sum()))
    if short > 0:
        q[np.argsort(-(y - q), kind="stable")[:short]] += 1
    return q


def emd_pyemd(a, b, *, threshold: float | None = None) -> float:
    """EMD by Pele & Werman's FastEMD (pyemd ``backend='cpp'``), ground distance ``|i - j|``
    or ``min(|i - j|, threshold)``.

    FastEMD computes in integers: it scales masses and costs so that the largest is ``10^6``
    and rounds. We hand it masses that already are integers summing to ``10^6`` (largest-remainder
    rounding, an error of at most ``bins * 1e-6`` bins of EMD) and costs that stay integers (an
    extra zero-mass bin at a distance dividing ``10^6``), so FastEMD's answer is the exact EMD of
    the quantised histograms: it agrees with :func:`emd_closed_form` to round-off on histograms
    on the ``1e-6`` grid.

    Parameters
    ----------
    a, b : (bins,) array_like of float
        Histograms of equal length (normalised here).
    threshold : float, optional
        Saturation of the ground distance (none when omitted).

    Returns
    -------
    float
        In units of bins.

    Raises
    ------
    InvalidHistogramError
        A histogram :func:`check_histogram` refuses, or lengths that differ.
    """
    import pyemd

    a = check_histogram(a, "first histogram")
    b = check_histogram(b, "second histogram", length=a.size)
    n = a.size
    cost = ground_distance(n, threshold)
    top = float(cost.max()) if n > 1 else 1.0
    pad = next((float(d) for d in _DIVISORS if d >= top), top)
    C = np.full((n + 1, n + 1), pad, dtype=np.float64)
    C[:n, :n] = cost
    C[n, n] = 0.0
    A = np.r_[quantize(a), 0.0]
    B = np.r_[quantize(b), 0.0]
    return float(pyemd.emd(A, B, C, backend="cpp")) / PYEMD_RESOLUTION


#: Divisors of 10^6 = 2^6 5^6: a pad distance among them keeps every scaled cost an integer.
_DIVISORS = sorted(2 ** i * 5 ** j for i in range(7) for j in range(7))


def emd(a, b, *, method: str = "closed-form", threshold: float | None = None) -> float:
    """EMD between two histograms; ``method`` is ``"closed-form"`` (default) or ``"pyemd"``.

    Parameters
    ----------
    a, b : (bins,) array_like of float
        Histograms of equal length (normalised here).
    method : {"closed-form", "pyemd"}
    threshold : float, optional
        Saturation of the ground distance; ``"pyemd"`` only.

    Returns
    -------
    float
        In units of bins.

    Raises
    ------
    ValueError
        An unknown ``method``, or a ``threshold`` with ``"closed-form"``.
    InvalidHistogramError
        A histogram :func:`check_histogram` refuses, or lengths that differ.
    """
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
                 chunk: int = 16) -> np.ndarray:
    """Symmetric ``(N, N)`` EMD matrix of the signatures ``H`` (``(N, bins)``).

    The closed form computes the upper triangle only, ``chunk`` rows at a time in one reused
    ``(chunk, N, bins)`` buffer, and mirrors it: ``|a - b| = |b - a|`` exactly, so the matrix is
    the same, bit for bit, as computing both halves.

    Parameters
    ----------
    H : (N, bins) array_like of float
        One histogram per row (each normalised here), ``N >= 1``.
    method : {"closed-form", "pyemd"}
    threshold : float, optional
        Saturation of the ground distance; ``"pyemd"`` only.
    chunk : int
        Rows per block of the closed form.

    Returns
    -------
    (N, N) float64
        Zero diagonal.

    Raises
    ------
    InvalidHistogramError
        ``H`` not a non-empty 2-D array, or a row :func:`check_histogram` refuses.
    ValueError
        As :func:`emd`, for an unknown ``method`` or a ``threshold`` with ``"closed-form"``
        (when ``N >= 2``).
    """
    H = _check_stack(H)
    N = H.shape[0]
    if method == "closed-form" and threshold is None:
        C = np.cumsum(H, axis=1)
        D = np.empty((N, N))
        buf = np.empty((min(chunk, N), N, C.shape[1]))
        for s in range(0, N, chunk):
            e = min(s + chunk, N)
            t = buf[:e - s, :N - s]
            np.subtract(C[s:e, None, :], C[None, s:, :], out=t)
            np.abs(t, out=t)
            t.sum(axis=2, out=D[s:e, s:])
        lower = np.tril_indices(N, -1)
        D[lower] = D.T[lower]
        np.fill_diagonal(D, 0.0)
        return D
    D = np.zeros((N, N))
    for i in range(N):
        for j in range(i + 1, N):
            D[i, j] = D[j, i] = emd(H[i], H[j], method=method, threshold=threshold)
    return D


def emd_to_many(q, H, *, chunk: int = 2048) -> np.ndarray:
    """Closed-form EMD of one signature ``q`` against every row of ``H``, vectorised.

    ``chunk`` rows at a time in one reused, cache-sized buffer, every step in place.

    Parameters
    ----------
    q : (bins,) array_like of float
        The query histogram (checked and normalised).
    H : (N, bins) array_like of float
        One histogram per row (each normalised here by its sum, not otherwise checked).
    chunk : int
        Rows per block.

    Returns
    -------
    (N,) float64
        In units of bins.

    Raises
    ------
    InvalidHistogramError
        A query :func:`check_histogram` refuses, or ``H`` not of shape ``(N, bins)``.
    """
    q = check_histogram(q, "query")
    H = np.asarray(H, dtype=np.float64)
    if H.ndim != 2 or H.shape[1] != q.size:
        raise InvalidHistogramError(f"signatures must be (N, {q.size}), got shape {H.shape}")
    cq = np.cumsum(q)
    n = H.shape[0]
    out = np.empty(n)
    buf = np.empty((min(chunk, n), q.size))
    for s in range(0, n, chunk):
        e = min(s + chunk, n)
        block = buf[:e - s]
        np.cumsum(H[s:e], axis=1, out=block)
        np.divide(block, block[:, -1:], out=block)
        np.subtract(block, cq, out=block)
        np.abs(block, out=block)
        block.sum(axis=1, out=out[s:e])
    return out
