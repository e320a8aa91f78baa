"""What a signature kind is: one object that computes its signatures, compares them, and says
what it reads.

Every kind is an instance of a :class:`Kind` subclass in a module of its own
(:mod:`~o3d_schrodinger.signature.histogram`, :mod:`~o3d_schrodinger.signature.spectrum`,
:mod:`~o3d_schrodinger.signature.both`, :mod:`~o3d_schrodinger.signature.parts`,
:mod:`~o3d_schrodinger.signature.local`), registered
once in :mod:`~o3d_schrodinger.signature.kinds`. The pipeline, the options table, the cache
key, the distances, the index, the evaluation and the command line read everything about a
kind from that object, so a new kind is one new module and one registration line.

The pipeline computes a signature from a :class:`SignatureContext`: the discretisation, the
options, the eigenpairs (of the operator with the potential :attr:`Kind.eigen_potential`
names), the texture state, the farthest-point sources, the diffusion time and the factor cache.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from o3d_schrodinger.discretization.base import Discretization

__all__ = ["Kind", "SignatureContext", "euclidean_matrix"]


@dataclass(frozen=True)
class SignatureContext:
    """What the pipeline hands :meth:`Kind.compute`.

    Attributes
    ----------
    disc : Discretization
        The discretised surface (:class:`~o3d_schrodinger.discretization.base.Discretization`):
        ``stiffness``, ``mass``, ``vertex_area``, ``points``, ``area``, ``diffusivity``, the
        record ``data`` (its ``colors``).
    options : Options
        The checked options of the call (:class:`~o3d_schrodinger.parameters.Options`).
    eigenvalues : (k,) float64
        Of the operator with the potential the kind's :attr:`Kind.eigen_potential` names.
    eigenvectors : (n, k) float64, or None
        ``M``-orthonormal; None when the kind does not need them
        (:attr:`Kind.needs_eigenvectors`).
    texture : TextureState
        The intensity, its gradient, the potential ``V`` and their lengths and strengths
        (:class:`~o3d_schrodinger.discretization.potentials.TextureState`).
    samples : (s,) int
        Farthest-point sources.
    t : float
        The diffusion time ``t0 / lambda_u``.
    factors : FactorCache, optional
        The call's factorisation orderings (for kinds that solve with the operator).
    lap : callable
        ``lap(stage)`` ends a stage of the call's timings.
    """

    disc: Discretization
    options: Any  # parameters.Options, a layer above the signatures
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray | None
    texture: object
    samples: np.ndarray
    t: float
    factors: object = None
    lap: Callable = lambda stage: None

    @property
    def kappa(self) -> float:
        """The operator's diffusivity (1 for the cotangent operator)."""
        return self.disc.diffusivity


class Kind:
    """A signature kind: its name, what it reads, its computation and its distance.

    Subclasses set the attributes and implement :meth:`length` and :meth:`compute`, and the
    distances :meth:`pair`, :meth:`to_many` and :meth:`matrix` (every kind compares its
    signatures by its own distance, never by another kind's).

    Attributes
    ----------
    name : str
        ``params["signature"]``, the ``signature`` option's value.
    distance : str
        What the distance is, for titles (``"EMD (bins)"``, ...).
    column : str
        A short column header.
    description : str
        The kind in a few words, for the ``signature`` option's help.
    options : tuple of str
        The describe options its computation reads (besides those every description reads);
        :meth:`reads` refines it per option set.
    eigen_potential : {"texture", "none"}
        The potential of its eigen-solve: the texture potential, or ``"none"`` (``V = 0``).
    needs_eigenvectors : bool
        Whether :meth:`compute` reads the eigenvectors.
    tasks : Mapping
        Named part weights of its distance (``{task: {part: weight}}``), empty when its
        distance takes no weights.
    default_task : str or None
        The task whose weights the distance uses unless told otherwise.
    record_keys : tuple of str
        The ``params`` entries :meth:`compute` fills (None in other kinds' descriptions).
    made_of : tuple of str
        The kinds whose signatures this one's concatenates, in order (its :meth:`parts` of the
        same names are those signatures); empty for a kind of its own.
    min_k : int
        The fewest eigenpairs it can be made of (checked with the options, before any work).
    learnable : bool
        Whether its distance is ``sum_p w_p D_p`` over named parts, so that its weights can be
        fitted to labels (:meth:`part_matrices`, :mod:`~o3d_schrodinger.signature.learning`).
    """

    name: str = ""
    distance: str = ""
    column: str = ""
    description: str = ""
    options: tuple = ()
    eigen_potential: str = "texture"
    needs_eigenvectors: bool = True
    tasks: Mapping = {}
    default_task: str | None = None
    record_keys: tuple = ()
    made_of: tuple = ()
    min_k: int = 1
    learnable: bool = False

    def __repr__(self) -> str:
        return f"<signature kind {self.name!r}>"

    # -- what it reads and how long it is -------------------------------------------------
    def reads(self, options: Mapping) -> frozenset:
        """The describe options the computation reads for these (resolved) ``options``."""
        return frozenset(self.options)

    def length(self, options: Mapping) -> int:
        """The signature's length for these (resolved) ``options``."""
        raise NotImplementedError

    def parts(self, options: Mapping) -> dict | None:
        """``{part: slice}`` of a signature made with these (resolved) ``options``, in storage
        order, or None for a kind without named parts."""
        return None

    def eigen_potential_of(self, potential: str) -> str:
        """The potential of the eigen-solve when ``potential`` is asked for."""
        return potential if self.eigen_potential == "texture" else "none"

    # -- computing ------------------------------------------------------------------------
    def check(self, disc) -> None:
        """Raise before the eigen-solve when this kind cannot be computed on ``disc``."""

    def compute(self, ctx: SignatureContext) -> tuple[np.ndarray, dict]:
        """``(signature, record)``: the ``(length,)`` signature and the ``params`` entries of
        :attr:`record_keys` it fills."""
        raise NotImplementedError

    # -- comparing ------------------------------------------------------------------------
    def check_weights(self, weights):
        """``weights`` when this kind's distance takes them (None always passes)."""
        if weights is not None and not self.tasks:
            raise ValueError(f"weights are for 'parts' signatures, not {self.name!r} ones")
        return weights

    def matrix(self, signatures, *, bins: int | None = None, method: str = "closed-form",
               weights=None) -> np.ndarray:
        """``(N, N)`` distances between the rows of ``signatures`` (zero diagonal)."""
        raise NotImplementedError

    def to_many(self, query, signatures, *, bins: int | None = None, weights=None) -> np.ndarray:
        """``(N,)`` distances from ``query`` to each row of ``signatures``."""
        raise NotImplementedError

    def pair(self, a, b, *, bins: int | None = None, weights=None) -> float:
        """The distance of two signatures."""
        raise NotImplementedError

    def part_matrices(self, signatures) -> dict:
        """``{part: (N, N) matrix}`` with ``matrix(signatures, weights=w) = sum_p w[p] D_p``
        for every weight dict ``w`` (a :attr:`learnable` kind only)."""
        raise ValueError(f"the distance of {self.name!r} signatures is not a weighted sum of "
                         "part distances: its weights cannot be learned")

    # -- shared checks of the distances ---------------------------------------------------
    @staticmethod
    def stack(signatures) -> np.ndarray:
        """``signatures`` as an ``(N, L)`` float64 array."""
        return np.atleast_2d(np.asarray(signatures, dtype=np.float64))

    @staticmethod
    def query_and_stack(query, signatures):
        """``(q, H)``: the query and the stack, ``ValueError`` when their lengths differ."""
        q = np.asarray(query, dtype=np.float64)
        H = Kind.stack(signatures)
        if H.shape[1] != q.size:
            raise ValueError(f"the query has {q.size} values, the signatures {H.shape[1]}")
        return q, H

    @staticmethod
    def finite(S, name: str = "signatures"):
        """``S`` when every value is finite; else ``ValueError`` naming the first bad row (as
        the EMD does for a histogram), never a NaN distance."""
        S = np.asarray(S, dtype=np.float64)
        bad = ~np.isfinite(S)
        if bad.any():
            rows = np.atleast_2d(bad)
            i = int(np.flatnonzero(rows.any(axis=1))[0])
            where = f"{name}[{i}]" if S.ndim == 2 else name
            raise ValueError(f"{where} has {int(rows[i].sum())} NaN or infinite values: a "
                             "distance to it would be NaN")
        return S

    @staticmethod
    def two(a, b):
        """``(a, b)`` as float64 arrays, ``ValueError`` when their shapes differ."""
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        if a.shape != b.shape:
            raise ValueError(f"signatures of {a.size} and {b.size} values cannot be compared")
        return a, b


def euclidean_matrix(S) -> np.ndarray:
    """``(N, N)`` Euclidean distances between the rows of ``S``.

    Parameters
    ----------
    S : (N, L) array_like of float

    Returns
    -------
    (N, N) float64
    """
    S = np.asarray(S, dtype=np.float64)
    sq = np.sum((S[:, None, :] - S[None, :, :]) ** 2, axis=2)
    return np.sqrt(np.maximum(sq, 0.0))
