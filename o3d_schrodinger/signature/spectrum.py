"""The ``"spectrum"`` signature (the default): ShapeDNA of the Schrodinger operator, compared by
Euclidean distance.

The area-normalised, reweighted eigenvalues ``lambda_j area / j`` (:func:`spectrum_signature`):
with a texture potential the eigenvalues carry the texture too. It retrieved at least as well
as the histogram on every fair benchmark (docs/benchmarks.md), and needs no eigenvectors.
"""

from __future__ import annotations

import numpy as np

from o3d_schrodinger.signature.base import Kind, euclidean_matrix

__all__ = ["spectrum_signature", "SpectrumKind", "SPECTRUM"]


def spectrum_signature(eigenvalues, area: float) -> np.ndarray:
    """ShapeDNA of the operator: ``lambda_j * area / j`` for ``j = 1..k``.

    Area normalisation makes it scale-invariant and reweighting by ``1 / j`` keeps every entry
    near ``4 pi`` (Weyl's law), so the Euclidean distance between two signatures weighs all the
    modes alike (Reuter et al.; LaPy's ``normalize_ev`` with ``method="geometry"`` and
    ``reweight_ev``). With a potential the eigenvalues carry the texture too.

    Parameters
    ----------
    eigenvalues : (k,) array_like of float
        Ascending, the first one ``lambda_1``.
    area : float
        The surface area.

    Returns
    -------
    (k,) float64
    """
    lam = np.asarray(eigenvalues, dtype=np.float64)
    return lam * float(area) / np.arange(1, lam.size + 1)


class SpectrumKind(Kind):
    """ShapeDNA of the Schrodinger operator (:func:`spectrum_signature`), Euclidean distance."""

    name = "spectrum"
    distance = "Euclidean distance of spectra"
    column = "Euclidean"
    description = ("'spectrum' (the area-normalised reweighted eigenvalues, Euclidean)")
    needs_eigenvectors = False

    def length(self, options):
        return int(options["k"])

    def compute(self, ctx):
        return spectrum_signature(ctx.eigenvalues, ctx.disc.area / ctx.kappa), {}

    def matrix(self, signatures, *, bins=None, method="closed-form", weights=None):
        self.check_weights(weights)
        self.finite(self.stack(signatures))
        return euclidean_matrix(self.stack(signatures))

    def to_many(self, query, signatures, *, bins=None, weights=None):
        self.check_weights(weights)
        q, H = self.query_and_stack(query, signatures)
        return np.linalg.norm(self.finite(H) - self.finite(q, "the query")[None, :], axis=1)

    def pair(self, a, b, *, bins=None, weights=None):
        self.check_weights(weights)
        a, b = self.two(a, b)
        return float(np.linalg.norm(self.finite(a, "the first signature")
                                    - self.finite(b, "the second signature")))


#: The ``"spectrum"`` kind.
SPECTRUM = SpectrumKind()
