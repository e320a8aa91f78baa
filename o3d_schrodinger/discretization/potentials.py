"""The potentials ``V >= 0`` made from the texture."""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["POTENTIALS", "potential"]


POTENTIALS = ("none", "log-gradient", "gradient", "intensity", "log-intensity")


def potential(name: str, *, gradient=None, intensity=None, alpha: float | None = None,
              beta: float | None = None):
    """The potential ``V >= 0`` named ``name``.

    ``none``: 0; ``log-gradient``: ``alpha log(1 + beta |grad I|)`` (the paper's);
    ``gradient``: ``alpha beta |grad I|``; ``intensity``: ``alpha I``;
    ``log-intensity``: ``alpha log(1 + I)``. ``beta`` turns the gradient (1/length) into a
    dimensionless number so that ``alpha`` has the units of the operator's eigenvalues in
    every case.

    ``alpha`` and ``beta`` have no defaults: they are lengths and eigenvalues of one surface.
    :func:`~o3d_schrodinger.describe` uses ``alpha = alpha0 * kappa / area`` (``alpha0 = 100``;
    ``kappa = 1`` for the cotangent operator, so ``alpha = 100 / area``) and
    ``beta = beta0 * ell`` (``beta0 = 1``; ``ell`` the texture length
    ``max(0.05 sqrt(area), median edge)``,
    :func:`~o3d_schrodinger.spectral.smoothing.texture_length`), with ``|grad I|`` of the
    intensity smoothed over ``2 ell``; ``Description.params`` records both (``alpha``, ``beta``).

    Parameters
    ----------
    name : {"none", "log-gradient", "gradient", "intensity", "log-intensity"}
    gradient : (n,) array_like of float, optional
        ``|grad I|`` per vertex; needed by ``log-gradient`` and ``gradient``.
    intensity : (n,) array_like of float, optional
        ``I`` per vertex; needed by ``intensity`` and ``log-intensity``.
    alpha : float
        Strength of the potential, finite and >= 0, in the operator's eigenvalue units;
        required unless ``name`` is ``"none"``.
    beta : float
        Scale of the gradient (a length), finite and >= 0; required by ``log-gradient`` and
        ``gradient``.

    Returns
    -------
    (n,) float64
        ``V`` per vertex (zeros for ``none``, sized by whichever of ``gradient`` and ``intensity``
        is given).

    Raises
    ------
    TypeError
        ``alpha`` (or, for the gradient potentials, ``beta``) not given or not a number; no
        ``gradient`` or ``intensity`` to size the zeros of ``none``.
    ValueError
        An unknown ``name``; ``alpha`` / ``beta`` negative or not finite; a ``gradient`` or
        ``intensity`` with negative, NaN or infinite values (``V >= 0`` is promised).

    Examples
    --------
    >>> potential("log-gradient", gradient=[0.0, 1.0], alpha=2.0, beta=np.e - 1).tolist()
    [0.0, 2.0]
    """
    if not isinstance(name, str) or name not in POTENTIALS:
        raise ValueError(f"potential must be one of {POTENTIALS}, got {name!r}")
    if name == "none":
        given = gradient if gradient is not None else intensity
        if given is None:
            raise TypeError("potential('none') is zero on every vertex: give gradient= or "
                            "intensity= (one value per vertex) to size it")
        return np.zeros(len(_field(given, "gradient" if gradient is not None else "intensity")))
    uses_beta = name in ("log-gradient", "gradient")
    if alpha is None or (uses_beta and beta is None):
        raise TypeError(f"potential({name!r}) needs alpha" + (" and beta" if uses_beta else "")
                        + ": describe uses alpha = alpha0 * kappa / area (alpha0 = 100, kappa = 1 "
                        "for the cotangent operator)" + (" and beta = beta0 * texture length "
                        "(beta0 = 1; smoothing.texture_length(area, median edge))" if uses_beta
                        else "") + "; Description.params holds both")
    beta = 0.0 if beta is None else beta
    for what, value in (("alpha", alpha), ("beta", beta)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"{what} must be a number, got {type(value).__name__} {value!r}")
    if not (alpha >= 0 and math.isfinite(alpha)) or not (beta >= 0 and math.isfinite(beta)):
        raise ValueError(f"alpha and beta must be finite and >= 0, got alpha={alpha!r}, beta={beta!r}")
    if name in ("log-gradient", "gradient"):
        if gradient is None:
            raise TypeError(f"potential({name!r}) needs gradient= (|grad I| per vertex)")
        g = _field(gradient, "gradient")
        return alpha * (np.log1p(beta * g) if name == "log-gradient" else beta * g)
    if intensity is None:
        raise TypeError(f"potential({name!r}) needs intensity= (I per vertex)")
    i = _field(intensity, "intensity")
    return alpha * (i if name == "intensity" else np.log1p(i))


def _field(values, name):
    """A per-vertex field as float64, finite and >= 0 (what keeps ``V >= 0``), or an error
    counting and locating the bad values."""
    a = np.asarray(values)
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.number) and a.ndim == 1):
        raise TypeError(f"{name} must be a 1-D array of numbers (one per vertex), got shape "
                        f"{a.shape} and dtype {a.dtype}")
    a = a.astype(np.float64)
    bad = ~(a >= 0) | ~np.isfinite(a)            # NaN fails a >= 0
    if bad.any():
        first = np.flatnonzero(bad)[:5].tolist()
        raise ValueError(f"{name} must be finite and >= 0 (V >= 0 is promised): "
                         f"{int(np.sum(a < 0))} negative, {int(np.sum(np.isnan(a)))} NaN, "
                         f"{int(np.sum(np.isinf(a)))} infinite values; first at {first}")
    return a
