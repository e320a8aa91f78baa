"""Parameter checks shared by :func:`~o3d_schrodinger.describe` and the command line, made
before any work: each names the parameter, what was expected and what arrived."""

from __future__ import annotations

import math
import numbers

__all__ = ["check_bandwidth", "check_histogram_upper", "BANDWIDTH_LIMITS"]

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
    :data:`BANDWIDTH_LIMITS`; returns the value to use."""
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
    """A positive finite float (the histogram's range ``[0, upper]``)."""
    u = _real(upper, "histogram_upper")
    if u is None:
        raise TypeError(f"histogram_upper must be a number, got {type(upper).__name__} {upper!r}")
    if not u > 0:
        raise ValueError(f"histogram_upper must be positive (the histogram covers [0, upper]), "
                         f"got {u!r}")
    return u
