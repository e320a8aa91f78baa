"""Earth Mover's Distance between histogram signatures; the only module that imports pyemd.

Inputs must be histograms: non-negative masses summing to 1 (within :data:`HISTOGRAM_TOL`).
Anything else is refused, so that a spectrum or a scaled copy of a histogram is never compared
as if it were one (``emd(s, 7 * s)`` would be 0); ``normalize=True`` divides masses by their sum
first, for callers who mean it.

Ground distance: the bin-index distance ``|i - j|`` (EMD in units of bins). For it the 1-D EMD
has the exact closed form ``sum_b |A_b - B_b|`` with ``A, B`` the cumulative histograms
(normalised histograms of equal mass), used by default. Pele & Werman's FastEMD (pyemd,
``backend='cpp'``) computes the same number, and also serves the thresholded ground distance
``min(|i - j|, T)`` that Pele and Werman recommend.
"""

from __future__ import annotations

import numpy as np

from o3d_schrodinger.errors import InvalidHistogramError
from o3d_schrodinger.types import EmdMethod

__all__ = ["check_histogram", "emd", "emd_closed_form", "emd_pyemd", "pairwise_emd",
           "emd_to_many", "ground_distance", "quantize", "PYEMD_RESOLUTION", "HISTOGRAM_TOL"]

#: How far from 1 the sum of a histogram may be (rounding of float32 or of a long sum).
HISTOGRAM_TOL = 1e-6


def check_histogram(h, name="histogram", length=None, *, normalize: bool = False) -> np.ndarray:
    """A float64 C-contiguous copy of ``h`` summing to 1; :class:`InvalidHistogramError` when it
    is not a histogram.

    Parameters
    ----------
    h : (bins,) array_like of float
        Non-negative masses summing to 1 (within :data:`HISTOGRAM_TOL`).
    name : str
        Named in the messages.
    length : int, optional
        The length ``h`` must have (that of the histogram it is compared with).
    normalize : bool
        Accept any non-negative masses, not all zero, and divide them by their sum.

    Returns
    -------
    (bins,) float64
        Sums to 1.

    Raises
    ------
    InvalidHistogramError
        Not one-dimensional, empty, not numeric, NaN or infinite bins, negative mass, zero total
        mass, a sum other than 1 (without ``normalize``), or a length other than ``length``.

    Examples
    --------
    >>> check_histogram([0.25, 0.75]).tolist()
    [0.25, 0.75]
    >>> check_histogram([1, 3], normalize=True).tolist()
    [0.25, 0.75]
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
    if length is not None and a.size != length:
        raise InvalidHistogramError(f"histograms differ in length: {length} and {a.size}")
    if not normalize:
        with np.errstate(over="ignore"):
            total = a.sum()
        if not abs(total - 1.0) <= HISTOGRAM_TOL:
            raise InvalidHistogramError(
                f"{name} sums to {total:.6g}, not 1: it is not a histogram (a spectrum "
                "signature is compared by Euclidean distance; pass normalize=True to divide "
                "masses by their sum)")
        return a / total
    a = a / peak                # huge masses (near 1e308) would overflow their sum to inf
    return a / a.sum()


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


def emd_closed_form(a, b, *, normalize: bool = False) -> float:
    """Exact 1-D EMD for ground distance ``|i - j|``: L1 distance of the cumulative histograms.

    Parameters
    ----------
    a, b : (bins,) array_like of float
        Histograms of equal length, each summing to 1.
    normalize : bool
        Divide masses by their sums first (:func:`check_histogram`).

    Returns
    -------
    float
        In units of bins.

    Raises
    ------
    InvalidHistogramError
        A histogram :func:`check_histogram` refuses, or lengths that differ.
    """
    a = check_histogram(a, "first histogram", normalize=normalize)
    b = check_histogram(b, "second histogram", length=a.size, normalize=normalize)
    return float(np.abs(np.cumsum(a - b)).sum())


#: FastEMD's own resolution: it turns masses and costs into integers scaled to 10^6.
PYEMD_RESOLUTION = 1_000_000


def quantize(h, total: int = PYEMD_RESOLUTION, *, normalize: bool = False) -> np.ndarray:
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
    y = check_histogram(h, normalize=normalize) * total
    q = np.floor(y)
    short = int(round(total - q.sum()))
    if short > 0:
        q[np.argsort(-(y - q), kind="stable")[:short]] += 1
    return q


def emd_pyemd(a, b, *, threshold: float | None = None, normalize: bool = False) -> float:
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
        Histograms of equal length, each summing to 1.
    threshold : float, optional
        Saturation of the ground distance (none when omitted).
    normalize : bool
        Divide masses by their sums first (:func:`check_histogram`).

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

    a = check_histogram(a, "first histogram", normalize=normalize)
    b = check_histogram(b, "second histogram", length=a.size, normalize=normalize)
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


def emd(a, b, *, method: EmdMethod = "closed-form", threshold: float | None = None,
        normalize: bool = False) -> float:
    """EMD between two histograms; ``method`` is ``"closed-form"`` (default) or ``"pyemd"``.

    Parameters
    ----------
    a, b : (bins,) array_like of float
        Histograms of equal length, each summing to 1 (anything else is refused).
    method : {"closed-form", "pyemd"}
    threshold : float, optional
        Saturation of the ground distance; ``"pyemd"`` only.
    normalize : bool
        Accept any non-negative masses and divide them by their sums first.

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
        return emd_closed_form(a, b, normalize=normalize)
    if method == "pyemd":
        return emd_pyemd(a, b, threshold=threshold, normalize=normalize)
    raise ValueError(f"method must be 'closed-form' or 'pyemd', got {method!r}")


def _check_stack(H, name="signatures", normalize=False):
    H = np.asarray(H)
    if H.ndim != 2 or H.shape[0] == 0:
        raise InvalidHistogramError(f"{name} must be a non-empty (N, bins) array, got shape {H.shape}")
    return np.stack([check_histogram(h, f"{name}[{i}]", normalize=normalize)
                     for i, h in enumerate(H)])


def pairwise_emd(H, *, method: EmdMethod = "closed-form", threshold: float | None = None,
                 chunk: int = 16, normalize: bool = False) -> np.ndarray:
    """Symmetric ``(N, N)`` EMD matrix of the signatures ``H`` (``(N, bins)``).

    The closed form computes the upper triangle only, ``chunk`` rows at a time in one reused
    ``(chunk, N, bins)`` buffer, and mirrors it: ``|a - b| = |b - a|`` exactly, so the matrix is
    the same, bit for bit, as computing both halves.

    Parameters
    ----------
    H : (N, bins) array_like of float
        One histogram per row (each summing to 1), ``N >= 1``.
    method : {"closed-form", "pyemd"}
    threshold : float, optional
        Saturation of the ground distance; ``"pyemd"`` only.
    chunk : int
        Rows per block of the closed form.
    normalize : bool
        Divide each row by its sum first (:func:`check_histogram`).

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
    H = _check_stack(H, normalize=normalize)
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


def emd_to_many(q, H, *, chunk: int = 2048, normalize: bool = False) -> np.ndarray:
    """Closed-form EMD of one signature ``q`` against every row of ``H``, vectorised.

    ``chunk`` rows at a time in one reused, cache-sized buffer, every step in place.

    Parameters
    ----------
    q : (bins,) array_like of float
        The query histogram (checked: it must sum to 1).
    H : (N, bins) array_like of float
        One histogram per row; each row's sum must be 1 within :data:`HISTOGRAM_TOL` (rows
        are divided by their sums, not otherwise checked).
    chunk : int
        Rows per block.
    normalize : bool
        Accept any positive sums (the query and the rows are divided by them).

    Returns
    -------
    (N,) float64
        In units of bins.

    Raises
    ------
    InvalidHistogramError
        A query :func:`check_histogram` refuses, ``H`` not of shape ``(N, bins)``, or a row
        whose sum is not 1 (without ``normalize``).
    """
    q = check_histogram(q, "query", normalize=normalize)
    H = np.asarray(H, dtype=np.float64)
    if H.ndim != 2 or H.shape[1] != q.size:
        raise InvalidHistogramError(f"signatures must be (N, {q.size}), got shape {H.shape}")
    if not normalize and H.size:
        sums = H.sum(axis=1)
        bad = np.flatnonzero(~(np.abs(sums - 1.0) <= HISTOGRAM_TOL))
        if bad.size:
            raise InvalidHistogramError(f"signatures[{int(bad[0])}] sums to {sums[bad[0]]:.6g}, "
                                        f"not 1 ({bad.size} rows): they are not histograms")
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
