"""The potentials ``V >= 0`` made from the texture: one table, one entry per potential.

Each :class:`Potential` says what it reads of the texture (the smoothed intensity's gradient
norm ``|grad I|``, the intensity ``I``, or nothing), its formula, and the options of
:func:`~o3d_schrodinger.describe` it uses. The pipeline (which stages run: the smoothing and
the gradient only for a potential that reads the gradient), the options table (which options
are read, so which shape a signature and its cache key) and the command line read this table,
so a new potential is one entry in :data:`TABLE`.

``alpha`` has the units of the operator's eigenvalues in every case; ``beta`` turns the gradient
(1 / length) into a dimensionless number.
"""

from __future__ import annotations

import math
import math
import numbers
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Potential", "TABLE", "POTENTIALS", "potential_entry", "potential", "TextureState"]

#: The options a potential that reads the gradient uses: its strength, its scale, the smoothing
#: before the gradient and the texture length both are measured in.
_GRADIENT_OPTIONS = ("alpha0", "beta0", "smoothing", "texture_scale")


@dataclass(frozen=True)
class Potential:
    """One potential of :data:`TABLE`.

    Attributes
    ----------
    name : str
        The ``potential`` option's value.
    reads : frozenset of {"gradient", "intensity"}
        What of the texture the formula reads (empty: no texture, no colours needed).
    formula : str
        ``V`` in words, for the docs and ``--help``.
    options : tuple of str
        The describe options it uses.
    values : callable
        ``values(gradient, intensity, alpha, beta) -> (n,) V`` (the arrays as float64; an array
        the potential does not read may be None).
    """

    name: str
    reads: frozenset
    formula: str
    options: tuple
    values: Callable

    @property
    def reads_gradient(self) -> bool:
        """Whether ``V`` reads ``|grad I|`` (then the smoothing and gradient stages run)."""
        return "gradient" in self.reads

    @property
    def needs_colors(self) -> bool:
        """Whether the input must have colours."""
        return bool(self.reads)

    @property
    def uses_beta(self) -> bool:
        """Whether ``V`` has a gradient scale ``beta``."""
        return "beta0" in self.options


def _none(gradient, intensity, alpha, beta):
    return np.zeros(len(gradient) if gradient is not None else len(intensity))


#: Every potential, in the order the ``potential`` option lists them.
TABLE: dict[str, Potential] = {p.name: p for p in (
    Potential("none", frozenset(), "0 (plain heat diffusion)", (), _none),
    Potential("log-gradient", frozenset({"gradient"}), "alpha log(1 + beta |grad I|) (the paper's)",
              _GRADIENT_OPTIONS, lambda g, i, alpha, beta: alpha * np.log1p(beta * g)),
    Potential("gradient", frozenset({"gradient"}), "alpha beta |grad I|", _GRADIENT_OPTIONS,
              lambda g, i, alpha, beta: alpha * (beta * g)),
    Potential("intensity", frozenset({"intensity"}), "alpha I", ("alpha0",),
              lambda g, i, alpha, beta: alpha * i),
    Potential("log-intensity", frozenset({"intensity"}), "alpha log(1 + I)", ("alpha0",),
              lambda g, i, alpha, beta: alpha * np.log1p(i)),
)}
#: The potentials' names.
POTENTIALS = tuple(TABLE)


def potential_entry(name: str) -> Potential:
    """The :class:`Potential` called ``name``; ``ValueError`` naming the potentials otherwise.

    Parameters
    ----------
    name : str

    Returns
    -------
    Potential
    """
    try:
        return TABLE[name]
    except (KeyError, TypeError):
        raise ValueError(f"potential must be one of {POTENTIALS}, got {name!r}") from None


def potential(name: str, *, gradient=None, intensity=None, alpha: float | None = None,
              beta: float | None = None):
    """The potential ``V >= 0`` named ``name`` (:data:`TABLE`).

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
    entry = potential_entry(name)
    if not entry.reads:
        if gradient is None and intensity is None:
            raise TypeError(f"potential({name!r}) is zero on every vertex: give gradient= or "
                            "intensity= (one value per vertex) to size it")
        return entry.values(gradient, intensity, alpha, beta)
    uses_beta = entry.uses_beta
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
    for field, given in (("gradient", gradient), ("intensity", intensity)):
        if field in entry.reads and given is None:
            raise TypeError(f"potential({name!r}) needs {field}= "
                            f"({'|grad I|' if field == 'gradient' else 'I'} per vertex)")
    g = _field(gradient, "gradient") if entry.reads_gradient else None
    i = _field(intensity, "intensity") if "intensity" in entry.reads else None
    return entry.values(g, i, alpha, beta)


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


@dataclass(frozen=True)
class TextureState:
    """The texture stage of one description: what the potential was made from, and ``V``.

    Attributes
    ----------
    intensity : (n,) float64
        The per-vertex intensity (zeros without colours).
    gradient : (n,) float64
        ``|grad I|`` of the smoothed intensity (zeros unless the potential reads it).
    potential : (n,) float64
        ``V``.
    texture_length : float
        ``ell``, the length the texture is smoothed and measured in.
    smoothing_tau : float
        The heat-diffusion time of the smoothing.
    alpha, beta : float
        The potential's strength and gradient scale.
    """

    intensity: np.ndarray
    gradient: np.ndarray
    potential: np.ndarray
    texture_length: float
    smoothing_tau: float
    alpha: float
    beta: float
