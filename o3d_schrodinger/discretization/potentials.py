"""The potentials ``V >= 0`` made from the texture."""

from __future__ import annotations

import math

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
        ``alpha`` (or, for the gradient potentials, ``beta``) not given.
    ValueError
        An unknown ``name``, or ``alpha`` / ``beta`` negative or not finite.

    Examples
    --------
    >>> potential("log-gradient", gradient=[0.0, 1.0], alpha=2.0, beta=np.e - 1).tolist()
    [0.0, 2.0]
    """
    if name not in POTENTIALS:
        raise ValueError(f"potential must be one of {POTENTIALS}, got {name!r}")
    if name == "none":
        n = len(gradient) if gradient is not None else len(intensity)
        return np.zeros(n)
    uses_beta = name in ("log-gradient", "gradient")
    if alpha is None or (uses_beta and beta is None):
        raise TypeError(f"potential({name!r}) needs alpha" + (" and beta" if uses_beta else "")
                        + ": describe uses alpha = alpha0 * kappa / area (alpha0 = 100, kappa = 1 "
                        "for the cotangent operator)" + (" and beta = beta0 * texture length "
                        "(beta0 = 1; smoothing.texture_length(area, median edge))" if uses_beta
                        else "") + "; Description.params holds both")
    beta = 0.0 if beta is None else beta
    if not (alpha >= 0 and math.isfinite(alpha)) or not (beta >= 0 and math.isfinite(beta)):
        raise ValueError(f"alpha and beta must be finite and >= 0, got alpha={alpha!r}, beta={beta!r}")
    if name in ("log-gradient", "gradient"):
        g = np.asarray(gradient, dtype=np.float64)
        return alpha * (np.log1p(beta * g) if name == "log-gradient" else beta * g)
    i = np.asarray(intensity, dtype=np.float64)
    return alpha * (i if name == "intensity" else np.log1p(i))
