"""Checks made before any work, shared by :func:`~o3d_schrodinger.describe`, the input readers
and the command line: each names the parameter (or array), what was expected and what arrived."""

from __future__ import annotations

import math
import numbers

import numpy as np

from o3d_schrodinger.errors import InvalidMeshError

__all__ = ["check_bandwidth", "check_histogram_upper", "validate_arrays", "BANDWIDTH_LIMITS"]

#: An explicit bandwidth ``s`` (a squared length) must keep ``s`` and ``s**2`` normal floats.
BANDWIDTH_LIMITS = (1e-150, 1e150)


def _real(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return value


def check_bandwidth(bandwidth):
    """``"robust"``, ``"paper"`` or a float (any real type, ``np.float32`` included) in
    :data:`BANDWIDTH_LIMITS`; returns the value to use.

    Parameters
    ----------
    bandwidth : str or real number
        A rule name (passed through unchecked) or an explicit bandwidth (a squared length).

    Returns
    -------
    str or float
        The string as given, or the number as a Python float.

    Raises
    ------
    TypeError
        Neither a string nor a real number (a bool included).
    ValueError
        A number that is not finite or lies outside :data:`BANDWIDTH_LIMITS`.
    """
    if isinstance(bandwidth, str):
        return bandwidth
    s = _real(bandwidth, "bandwidth")
    if s is None:
        raise TypeError(f"bandwidth must be 'robust', 'paper' or a number, got "
                        f"{type(bandwidth).__name__} {bandwidth!r}")
    lo, hi = BANDWIDTH_LIMITS
    if not lo <= s <= hi:
        raise ValueError(f"bandwidth must lie in [{lo:g}, {hi:g}] (a squared length whose square "
                         f"is still a normal float), got {s!r}; use 'robust', or rescale the mesh")
    return s


def check_histogram_upper(upper):
    """A positive finite float (the histogram's range ``[0, upper]``).

    Parameters
    ----------
    upper : real number

    Returns
    -------
    float

    Raises
    ------
    TypeError
        Not a real number (a bool included).
    ValueError
        Not finite, or not positive.
    """
    u = _real(upper, "histogram_upper")
    if u is None:
        raise TypeError(f"histogram_upper must be a number, got {type(upper).__name__} {upper!r}")
    if not u > 0:
        raise ValueError(f"histogram_upper must be positive (the histogram covers [0, upper]), "
                         f"got {u!r}")
    return u


def _shape_error(name, arr, expected):
    return InvalidMeshError(f"{name} must be {expected}, got an array of shape {np.shape(arr)} "
                            f"and dtype {getattr(arr, 'dtype', type(arr).__name__)}")


def validate_arrays(vertices, triangles, *, source: str = "<array>", copy: bool = True,
                    index_dtype=np.int64):
    """Float64 vertices and integer triangles, or an error; nothing is repaired.

    Parameters
    ----------
    vertices : (n, 3) array_like of numbers
    triangles : (m, 3) array_like of int
    source : str
        File name or description of the input, named in the messages.
    copy : bool
        Return copies (the default). False returns the arrays themselves where they are
        already of the returned type and C-contiguous (the caller then must not change them).
    index_dtype : numpy integer type
        Of the returned triangles (``np.int32`` for the OpenCL kernels; the indices must then
        fit, which holds for any mesh of fewer than 2**31 vertices).

    Returns
    -------
    vertices : (n, 3) float64
    triangles : (m, 3) of ``index_dtype``

    Raises
    ------
    InvalidMeshError
        (a ``ValueError``) for wrong shapes or dtypes (the message shows what arrived), no
        vertices or no triangles, indices outside ``[0, n)`` (the first listed) and NaN/inf
        coordinates (count and first indices).

    Notes
    -----
    The checks are whole-array reductions (the smallest and largest index, one finiteness
    test); the offending rows are looked for only when one fails.
    """
    tag = f"{source}: " if source != "<array>" else ""
    v = np.asarray(vertices)
    if v.ndim != 2 or v.shape[1] != 3 or not np.issubdtype(v.dtype, np.number) or v.dtype == bool:
        raise _shape_error(f"{tag}vertices", v, "an (n, 3) array of float")
    t = np.asarray(triangles)
    if t.size == 0 and t.ndim <= 2:
        raise InvalidMeshError(f"{tag}mesh has no triangles ({v.shape[0]} vertices): a triangle mesh "
                               "with at least one triangle is needed")
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise _shape_error(f"{tag}triangles", t, "an (m, 3) array of int")
    n0 = v.shape[0]
    if n0 == 0:
        raise InvalidMeshError(f"{tag}mesh is empty (0 vertices)")
    # the range is checked in the indices' own type, before a cast could wrap a uint64 of
    # 2**64 - 1 to -1 (or an int64 to int32), so the message shows the values given
    if t.min() < 0 or t.max() >= n0:
        bad = np.flatnonzero((t < 0).any(axis=1) | (t >= n0).any(axis=1))
        first = ", ".join(f"{i}:{t[i].tolist()}" for i in bad[:5])
        raise InvalidMeshError(f"{tag}{bad.size} triangles index outside [0, {n0}) vertices; "
                               f"first: {first}")
    v = np.array(v, dtype=np.float64, order="C", copy=True if copy else None)
    if not np.isfinite(v).all():
        nonfinite = np.flatnonzero(~np.isfinite(v).all(axis=1))
        raise InvalidMeshError(f"{tag}{nonfinite.size} vertices have NaN or infinite coordinates; "
                               f"first indices: {nonfinite[:5].tolist()}")
    return v, np.array(t, dtype=index_dtype, order="C", copy=True if copy else None)
