"""Each signature kind and the one distance that compares it.

A signature's kind (``params["signature"]``) decides its distance, everywhere: ``compare``,
the distance matrices of :mod:`~o3d_schrodinger.retrieval.measuring.metrics`, ``evaluate``, ``query``
and the labels of tables and figures all read it here, so two spectra are never compared by
the EMD of a histogram, nor a histogram by a Euclidean distance.

* ``histogram``: EMD with ground distance ``|i - j|``, in bins
  (:mod:`~o3d_schrodinger.signature.emd`; the histograms must sum to 1);
* ``spectrum``: Euclidean distance of the ShapeDNA vectors;
* ``both``: over a collection, each part's distance divided by its median over the pairs (the
  index: over the query's distances), then added, so neither part dominates by its units; for a
  single pair (:meth:`Kind.pair`) the plain sum;
* ``parts`` (:mod:`~o3d_schrodinger.signature.parts`): ``sum_p w_p rms_p / s_p`` over the five
  parts, ``rms_p`` the root mean square difference of part ``p``'s values, ``s_p`` its unit
  (:data:`PART_SCALES`: the median distance between two objects of the real-scan development
  set, rounded) and ``w_p`` the weight of the task (:data:`WEIGHTS`). The same number for a
  pair, a matrix and a query: nothing depends on the collection;
* ``local`` (:mod:`~o3d_schrodinger.signature.local`): the partial optimal transport of half of
  each surface between the two distributions of cells, at the best shift in log time, with the
  ground distance of its task (:data:`~o3d_schrodinger.signature.local.WEIGHTS`:
  ``"identity"`` by default, ``"category"``). Also the same number for a pair, a matrix and a
  query.

Weights of the parts signature, per task
----------------------------------------
Each part is first divided by its unit (:data:`PART_SCALES`), so a weight of 1 makes a typical
difference between two objects count 1. Two choices remain, and they depend on the task:

* whether the **shape** part (the coordinates' moments: how the surface sits in space) counts.
  It tells a plate from a bowl and a mug from a can, which the intrinsic spectrum cannot, but it
  changes with the pose of an articulated shape;
* how much the **texture** parts (colour, survival, potential) count against the geometry.

``"category"`` (the default): kinds of rigid objects (real scans): shape 1, texture 0.1, enough
to break ties without letting a paint job outweigh a shape; it also finds a decimated copy or a
sampled cloud of a scan among the others. ``"articulated"``: kinds of shapes in other poses
(TOSCA, the Sumner-Popovic poses): shape 0, texture 0.1. ``"texture"``: classes that only the
paint separates (one geometry painted in two ways): shape 0, texture 2. The texture weight of
``"category"`` was chosen on the real-scan development set (leave-one-out), the others on the
procedural fair sets (README, "Signatures").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from o3d_schrodinger.signature.descriptors import SIGNATURES, split_signature
from o3d_schrodinger.signature import local as _local
from o3d_schrodinger.signature.emd import emd, emd_to_many, pairwise_emd
from o3d_schrodinger.signature.parts import PART_NAMES, split_parts

__all__ = ["Kind", "KINDS", "kind_of", "PART_SCALES", "WEIGHTS", "DEFAULT_WEIGHTS", "part_weights",
           "part_distances"]

#: Unit of each part of a ``parts`` signature in its distance: the median RMS difference
#: between two of the 17 real scans of the development set (the default texture potential),
#: rounded to one significant digit.
PART_SCALES = {"spectrum": 0.09, "shape": 0.9, "colour": 0.2, "survival": 0.02, "potential": 0.8}
#: Weights of the parts per task (module docstring).
WEIGHTS = {
    "category": {"spectrum": 1.0, "shape": 1.0, "colour": 0.1, "survival": 0.1, "potential": 0.1},
    "articulated": {"spectrum": 1.0, "shape": 0.0, "colour": 0.1, "survival": 0.1,
                    "potential": 0.1},
    "texture": {"spectrum": 1.0, "shape": 0.0, "colour": 2.0, "survival": 2.0, "potential": 2.0},
}
#: The task whose weights a ``parts`` distance uses unless told otherwise.
DEFAULT_WEIGHTS = "category"


def part_weights(weights=None) -> dict:
    """``{part: weight / unit}`` of a ``parts`` distance.

    Parameters
    ----------
    weights : str, dict or None
        A task of :data:`WEIGHTS`, ``{part: weight}`` (missing parts weigh 0), or None for
        :data:`DEFAULT_WEIGHTS`.

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        An unknown task or part, or a weight that is negative or not finite.
    """
    if weights is None:
        weights = DEFAULT_WEIGHTS
    if isinstance(weights, str):
        if weights not in WEIGHTS:
            raise ValueError(f"weights must be one of {tuple(WEIGHTS)} or a dict of part "
                             f"weights, got {weights!r}")
        weights = WEIGHTS[weights]
    if not isinstance(weights, dict):
        raise ValueError(f"weights must be one of {tuple(WEIGHTS)} or a dict of part weights, "
                         f"got {type(weights).__name__}")
    unknown = sorted(set(weights) - set(PART_NAMES))
    if unknown:
        raise ValueError(f"unknown part(s) {unknown}; the parts are {PART_NAMES}")
    out = {}
    for name in PART_NAMES:
        w = weights.get(name, 0.0)
        if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(w) and w >= 0):
            raise ValueError(f"the weight of part {name!r} must be a finite number >= 0, "
                             f"got {w!r}")
        out[name] = float(w) / PART_SCALES[name]
    return out


def part_distances(A, B) -> dict:
    """``{part: (NA, NB) RMS differences}`` between the rows of two stacks of ``parts``
    signatures.

    Parameters
    ----------
    A : (NA, L) array_like of float
    B : (NB, L) array_like of float

    Returns
    -------
    dict of (NA, NB) float64
    """
    pa, pb = split_parts(np.atleast_2d(A)), split_parts(np.atleast_2d(B))
    out = {}
    for name in PART_NAMES:
        x, y = pa[name], pb[name]
        D = np.empty((x.shape[0], y.shape[0]))
        for i in range(x.shape[0]):    # differences, not the Gram trick: d(a, a) is exactly 0
            D[i] = np.sqrt(np.mean((y - x[i]) ** 2, axis=1)) if x.shape[1] else 0.0
        out[name] = D
    return out


def _parts_distance(A, B, weights):
    w = part_weights(weights)
    D = part_distances(A, B)
    return sum(w[name] * D[name] for name in PART_NAMES)


def _euclidean_matrix(S):
    S = np.asarray(S, dtype=np.float64)
    sq = np.sum((S[:, None, :] - S[None, :, :]) ** 2, axis=2)
    return np.sqrt(np.maximum(sq, 0.0))


def _median_normalised(D):
    off = D[~np.eye(len(D), dtype=bool)]
    med = float(np.median(off)) if off.size else 0.0
    return D / med if med > 0 else D


def _median_scaled(d):
    med = float(np.median(d)) if d.size else 0.0
    return d / med if med > 0 else d


@dataclass(frozen=True)
class Kind:
    """A signature kind and its distance.

    Attributes
    ----------
    name : str
        ``"histogram"``, ``"spectrum"``, ``"both"``, ``"parts"`` or ``"local"``.
    distance : str
        What the distance is, for titles (``"EMD (bins)"``, ...).
    column : str
        A short column header.
    """

    name: str
    distance: str
    column: str

    def _parts(self, S, bins):
        if self.name == "both" and bins is None:
            raise ValueError("bins is needed to split 'both' signatures")
        return split_signature(S, self.name, bins or 0)

    def _weights(self, weights):
        if weights is not None and self.name not in ("parts", "local"):
            raise ValueError(f"weights are for 'parts' and 'local' signatures, not "
                             f"{self.name!r} ones")
        return weights

    def matrix(self, signatures, *, bins: int | None = None, method: str = "closed-form",
               weights=None):
        """``(N, N)`` distances between the rows of ``signatures`` (zero diagonal);
        ``weights`` (``parts`` only): a task of :data:`WEIGHTS` or a dict of part weights."""
        H = np.atleast_2d(np.asarray(signatures, dtype=np.float64))
        if self.name == "local":
            return _local.local_matrix(H, weights)
        if self._weights(weights) is not None or self.name == "parts":
            D = _parts_distance(H, H, weights)
            np.fill_diagonal(D, 0.0)
            return 0.5 * (D + D.T)
        hist, spec = self._parts(H, bins)
        if self.name == "histogram":
            return pairwise_emd(hist, method=method)
        Ds = _euclidean_matrix(spec)
        if self.name == "spectrum":
            return Ds
        return _median_normalised(pairwise_emd(hist, method=method)) + _median_normalised(Ds)

    def to_many(self, query, signatures, *, bins: int | None = None, weights=None):
        """``(N,)`` distances from ``query`` to each row of ``signatures``."""
        q = np.asarray(query, dtype=np.float64)
        H = np.atleast_2d(np.asarray(signatures, dtype=np.float64))
        if H.shape[1] != q.size:
            raise ValueError(f"the query has {q.size} values, the signatures {H.shape[1]}")
        if self.name == "local":
            return _local.local_to_many(q, H, weights)
        if self._weights(weights) is not None or self.name == "parts":
            return _parts_distance(q[None, :], H, weights)[0]
        qh, qs = self._parts(q, bins)
        hh, hs = self._parts(H, bins)
        if self.name == "histogram":
            return emd_to_many(qh, hh)
        ds = np.linalg.norm(hs - qs[None, :], axis=1)
        if self.name == "spectrum":
            return ds
        return _median_scaled(emd_to_many(qh, hh)) + _median_scaled(ds)

    def pair(self, a, b, *, bins: int | None = None, weights=None) -> float:
        """The distance of two signatures (for ``both`` the plain sum of the two parts)."""
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        if a.shape != b.shape:
            raise ValueError(f"signatures of {a.size} and {b.size} values cannot be compared")
        if self.name == "local":
            return _local.local_distance(a, b, weights)
        if self._weights(weights) is not None or self.name == "parts":
            return float(_parts_distance(a[None, :], b[None, :], weights)[0, 0])
        ha, sa = self._parts(a, bins)
        hb, sb = self._parts(b, bins)
        d = 0.0
        if ha is not None:
            d += emd(ha, hb)
        if sa is not None:
            d += float(np.linalg.norm(sa - sb))
        return d


KINDS = {
    "histogram": Kind("histogram", "EMD (bins)", "EMD (bins)"),
    "spectrum": Kind("spectrum", "Euclidean distance of spectra", "Euclidean"),
    "both": Kind("both", "median-normalised EMD + Euclidean", "EMD+Eucl."),
    "parts": Kind("parts", "weighted RMS distance of the parts", "parts"),
    "local": Kind("local", "partial transport of the local features", "partial OT"),
}
assert set(KINDS) == set(SIGNATURES)


def kind_of(name: str) -> Kind:
    """The :class:`Kind` called ``name``.

    Parameters
    ----------
    name : {"histogram", "spectrum", "both", "parts", "local"}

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
