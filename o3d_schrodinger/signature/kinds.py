"""The signature kinds, registered in one place, and the one distance that compares each.

A signature's kind (``params["signature"]``) decides its distance, everywhere: ``compare``,
the distance matrices of :mod:`~o3d_schrodinger.retrieval.measuring.metrics`, ``evaluate``,
``query`` and the labels of tables and figures all read it here, so two spectra are never
compared by the EMD of a histogram, nor a histogram by a Euclidean distance. The options table
(:mod:`~o3d_schrodinger.parameters`: which options a kind reads, the ``signature`` option's
choices and help), the cache key, the index (a signature's length) and the pipeline (its
eigen-solve, its computation, its ``params`` entries) read the same objects.

Each kind is one object in a module of its own (:class:`~o3d_schrodinger.signature.base.Kind`):

* ``histogram`` (:mod:`~o3d_schrodinger.signature.histogram`): the paper's histogram of diffusion
  distances, EMD with ground distance ``|i - j|`` in bins;
* ``spectrum`` (:mod:`~o3d_schrodinger.signature.spectrum`, the default): ShapeDNA of the
  Schrodinger operator, Euclidean distance;
* ``both`` (:mod:`~o3d_schrodinger.signature.both`): the two side by side, each part's distance
  in a fixed unit (measured once on the real-scan development set);
* ``parts`` (:mod:`~o3d_schrodinger.signature.parts`): geometry and texture kept apart, their
  distance weighted per task;
* ``local`` (:mod:`~o3d_schrodinger.signature.local`): the distribution of local features over
  the surface, compared by partial optimal transport (scans that show part of an object).

A new kind is a module with a :class:`~o3d_schrodinger.signature.base.Kind` subclass and one
line in :data:`KINDS` below.
"""

from __future__ import annotations

from o3d_schrodinger.signature.base import Kind
from o3d_schrodinger.signature.both import BOTH
from o3d_schrodinger.signature.histogram import HISTOGRAM
from o3d_schrodinger.signature.local import LOCAL
from o3d_schrodinger.signature.parts import PARTS
from o3d_schrodinger.signature.spectrum import SPECTRUM

__all__ = ["Kind", "KINDS", "SIGNATURES", "DEFAULT_SIGNATURE", "kind_of", "record_keys"]

#: Every signature kind by name, in the order the ``signature`` option lists them.
KINDS: dict[str, Kind] = {kind.name: kind for kind in (
    HISTOGRAM,
    SPECTRUM,
    BOTH,
    PARTS,
    LOCAL,
)}
#: The kinds' names.
SIGNATURES = tuple(KINDS)
#: The default kind: the spectrum retrieved at least as well as the histogram on every fair
#: benchmark (docs/benchmarks.md, "Fair benchmarks").
DEFAULT_SIGNATURE = SPECTRUM.name


def kind_of(name: str) -> Kind:
    """The :class:`~o3d_schrodinger.signature.base.Kind` called ``name``.

    Parameters
    ----------
    name : str
        One of :data:`SIGNATURES`.

    Returns
    -------
    Kind

    Raises
    ------
    ValueError
        Another name (the message names the kinds).

    Examples
    --------
    >>> kind_of("spectrum").distance
    'Euclidean distance of spectra'
    """
    try:
        return KINDS[name]
    except (KeyError, TypeError):
        raise ValueError(f"signature kind must be one of {tuple(KINDS)}, got {name!r}") from None


def record_keys() -> tuple:
    """The ``params`` entries some kind fills (each None in the other kinds' descriptions), in
    the order of :data:`KINDS`."""
    return tuple(dict.fromkeys(key for kind in KINDS.values() for key in kind.record_keys))
