"""The ``"both"`` signature: the distance histogram and the spectrum side by side (histogram
first), each compared by its own distance, the two added in fixed units.

Distance
--------
``d_hist / u_hist + d_spec / u_spec`` for two signatures, with

* ``d_hist``: the EMD of the histogram parts (ground distance ``|i - j|`` in bins) divided by
  the number of bins, so in fractions of the histogram's range (the same for any ``bins``);
* ``d_spec``: the root mean square difference of the spectrum parts (the Euclidean distance
  divided by ``sqrt(k)``, the same scale for any ``k``);
* ``u_hist``, ``u_spec``: the units of :data:`PART_UNITS`, fixed numbers.

The units are *measured*, not tuned: the median of each part's distance over the pairs of the
17 real scans of the development set (``real_dev``, the default options, texture potential),
rounded to one significant digit (``python benchmarks/kind_units.py`` measures them again). They
make a typical difference between two objects count about 1 in each part, so neither part
outweighs the other by its units; no label was looked at. The same number comes out for a
pair (:meth:`BothKind.pair`, :func:`~o3d_schrodinger.compare`), a row of a matrix
(:meth:`BothKind.matrix`) and a query of an index (:meth:`BothKind.to_many`): a distance never
depends on what else is in a collection. (Before, each part was divided by its median over the
collection's pairs, which made every distance of two shapes exactly 2.)
"""

from __future__ import annotations

import numpy as np

from o3d_schrodinger.signature.base import Kind
from o3d_schrodinger.signature.histogram import HISTOGRAM
from o3d_schrodinger.signature.spectrum import SPECTRUM

__all__ = ["PART_UNITS", "part_distances", "BothKind", "BOTH"]

#: Unit of each part's distance in a ``both`` distance (module docstring): the median over the
#: pairs of the 17 real_dev scans (default options), one significant digit. ``histogram``: EMD
#: in fractions of the histogram's range; ``spectrum``: RMS difference of the ShapeDNA entries.
PART_UNITS = {"histogram": 0.005, "spectrum": 1.0}


def _split(S: np.ndarray, bins: int | None) -> tuple[np.ndarray, np.ndarray]:
    if bins is None:
        raise ValueError("bins is needed to split 'both' signatures")
    bins = int(bins)
    if not 0 < bins < S.shape[-1]:
        raise ValueError(f"a 'both' signature of {S.shape[-1]} values cannot hold a histogram of "
                         f"{bins} bins and a spectrum")
    return S[..., :bins], S[..., bins:]


def part_distances(A, B, *, bins: int | None) -> dict[str, np.ndarray]:
    """``{part: (NA, NB) distances}`` between the rows of two stacks of ``both`` signatures, in
    the parts' own scales (before the units of :data:`PART_UNITS`).

    Parameters
    ----------
    A : (NA, L) array_like of float
    B : (NB, L) array_like of float
    bins : int
        Length of the histogram part.

    Returns
    -------
    dict of (NA, NB) float64
        ``"histogram"``: EMD in bins divided by ``bins``; ``"spectrum"``: the root mean square
        difference of the spectrum parts.
    """
    A, B = Kind.stack(A), Kind.stack(B)
    if A.shape[1] != B.shape[1]:
        raise ValueError(f"signatures of {A.shape[1]} and {B.shape[1]} values cannot be compared")
    (ha, sa), (hb, sb) = _split(A, bins), _split(B, bins)
    hist = np.stack([HISTOGRAM.to_many(h, hb) for h in ha]) / ha.shape[1]
    spec = np.stack([np.sqrt(np.mean((sb - s) ** 2, axis=1)) for s in sa])
    return {"histogram": hist, "spectrum": spec}


class BothKind(Kind):
    """The histogram and the spectrum concatenated; its parts are those two kinds' signatures,
    their distances added in the fixed units of :data:`PART_UNITS` (module docstring)."""

    name = "both"
    distance = "EMD / bins + RMS spectrum difference, in fixed units"
    column = "EMD+RMS"
    description = "'both'"
    options = HISTOGRAM.options
    record_keys = HISTOGRAM.record_keys
    made_of = (HISTOGRAM.name, SPECTRUM.name)

    def reads(self, options):
        return HISTOGRAM.reads(options) | SPECTRUM.reads(options)

    def length(self, options):
        return HISTOGRAM.length(options) + SPECTRUM.length(options)

    def parts(self, options):
        bins = HISTOGRAM.length(options)
        return {"histogram": slice(0, bins), "spectrum": slice(bins, None)}

    def compute(self, ctx):
        hist, record = HISTOGRAM.compute(ctx)
        spec, _ = SPECTRUM.compute(ctx)
        return np.concatenate([hist, spec]), record

    def _distance(self, A, B, bins, weights) -> np.ndarray:
        self.check_weights(weights)
        parts = part_distances(A, B, bins=bins)
        return np.asarray(sum(parts[name] / unit for name, unit in PART_UNITS.items()))

    def matrix(self, signatures, *, bins=None, method="closed-form", weights=None):
        H = self.stack(signatures)
        if method != "closed-form":   # the histogram part by another EMD method
            self.check_weights(weights)
            hist, spec = _split(H, bins)
            D = (HISTOGRAM.matrix(hist, method=method) / hist.shape[1] / PART_UNITS["histogram"]
                 + part_distances(H, H, bins=bins)["spectrum"] / PART_UNITS["spectrum"])
        else:
            D = self._distance(H, H, bins, weights)
        np.fill_diagonal(D, 0.0)
        return 0.5 * (D + D.T)

    def to_many(self, query, signatures, *, bins=None, weights=None):
        q, H = self.query_and_stack(query, signatures)
        return self._distance(q[None, :], H, bins, weights)[0]

    def pair(self, a, b, *, bins=None, weights=None):
        a, b = self.two(a, b)
        return float(self._distance(a[None, :], b[None, :], bins, weights)[0, 0])


#: The ``"both"`` kind.
BOTH = BothKind()
