"""The ``"both"`` signature: the distance histogram and the spectrum side by side (histogram
first), each compared by its own distance.

Over a collection each part's distance is divided by its median over the pairs (the index: over
the query's distances), then the two are added, so neither part dominates by its units; for a
single pair (:meth:`BothKind.pair`) the plain sum.
"""

from __future__ import annotations

import numpy as np

from o3d_schrodinger.signature.base import Kind, median_normalised, median_scaled
from o3d_schrodinger.signature.histogram import HISTOGRAM
from o3d_schrodinger.signature.spectrum import SPECTRUM

__all__ = ["BothKind", "BOTH"]


class BothKind(Kind):
    """The histogram and the spectrum concatenated; its parts are those two kinds' signatures."""

    name = "both"
    distance = "median-normalised EMD + Euclidean"
    column = "EMD+Eucl."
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

    @staticmethod
    def _split(S, bins):
        if bins is None:
            raise ValueError("bins is needed to split 'both' signatures")
        return S[..., :bins], S[..., bins:]

    def matrix(self, signatures, *, bins=None, method="closed-form", weights=None):
        self.check_weights(weights)
        hist, spec = self._split(self.stack(signatures), bins)
        return (median_normalised(HISTOGRAM.matrix(hist, method=method))
                + median_normalised(SPECTRUM.matrix(spec)))

    def to_many(self, query, signatures, *, bins=None, weights=None):
        self.check_weights(weights)
        q, H = self.query_and_stack(query, signatures)
        (qh, qs), (hh, hs) = self._split(q, bins), self._split(H, bins)
        return median_scaled(HISTOGRAM.to_many(qh, hh)) + median_scaled(SPECTRUM.to_many(qs, hs))

    def pair(self, a, b, *, bins=None, weights=None):
        self.check_weights(weights)
        a, b = self.two(a, b)
        (ha, sa), (hb, sb) = self._split(a, bins), self._split(b, bins)
        return HISTOGRAM.pair(ha, hb) + SPECTRUM.pair(sa, sb)


#: The ``"both"`` kind.
BOTH = BothKind()
