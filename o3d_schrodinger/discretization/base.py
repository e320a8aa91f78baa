"""The discretisation interface: what every surface representation hands the pipeline.

A :class:`Discretization` is one discretised surface, with the same fields whatever it was
built from: the stiffness ``K`` and lumped mass ``M`` of the Laplace-Beltrami operator, a
gradient-norm operator, the positions, the length scale, the area, and the checked input with
its repairs and defects. :func:`~o3d_schrodinger.pipeline.describe` reads only these fields
for every stage after the operator (intensity, smoothing, gradient, potential, spectrum,
distances, signature), so the stages are written once for every representation.

Builders
--------
* :func:`~o3d_schrodinger.discretization.triangle_mesh.mesh_discretization`: a triangle mesh (cotangent
  stiffness with lumped mass, or Belkin's Gaussian one-ring operator);
* :func:`~o3d_schrodinger.discretization.pointcloud.point_discretization`: a point cloud (the cotangent
  operator of its local Delaunay triangulations, or a Gaussian ``K``-NN operator).

Both take the checked record the door made (:func:`~o3d_schrodinger.io.read.read_input`,
:class:`~o3d_schrodinger.io.record.InputRecord`) and never read, check or repair an input
(:func:`require_record`). The operators themselves are one module each:
:mod:`~o3d_schrodinger.discretization.cotangent` (cotangent stiffness, lumped mass),
:mod:`~o3d_schrodinger.discretization.belkin` (the paper's Gaussian one-ring) and the point
cloud's local triangulations and Gaussian ``K``-NN operator in
:mod:`~o3d_schrodinger.discretization.pointcloud`.

A third representation (voxels, an implicit surface) is one new module: a builder that returns a
:class:`Discretization`, and, to take ``describe``'s options, an input type with a
``discretize(options, clock)`` method (:class:`Discretizable`). ``describe(that_input, ...)``
(or ``describe(that_discretization, ...)``) then runs every later stage unchanged and records
the same ``params``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping, Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

from o3d_schrodinger.errors import SpectrumError
from o3d_schrodinger.io.mesh import MIN_COMPONENT, InputRecord
from o3d_schrodinger.discretization.operators import diffusivity

__all__ = ["Discretization", "GradientNorm", "BuildOptions", "Discretizable", "require_record",
           "bandwidth_rule_name"]


class GradientNorm(Protocol):
    """``|grad I|`` per vertex of a per-vertex intensity, in intensity per unit length."""

    def __call__(self, intensity: np.ndarray) -> np.ndarray:
        """``(n,)`` intensity -> ``(n,)`` float64 gradient norm."""


@dataclass(frozen=True, eq=False)
class Discretization:
    """One discretised surface: the fields every later stage of the pipeline reads.

    Attributes
    ----------
    data : InputRecord
        The checked input: ``vertices`` (the positions), ``colors``, ``vertex_map`` and
        ``inverse`` back to the caller's input, ``repairs``, ``defects`` (None for a point
        cloud) and ``source``. ``data.triangles`` is empty for a point cloud.
    stiffness : (n, n) scipy.sparse.csr_matrix
        Symmetric positive semi-definite: ``K`` of a weak form (with ``mass``) or a pointwise
        ``-Delta`` (without).
    mass : (n,) float64, or None
        Lumped mass of a weak-form ``stiffness``: the eigenproblem is then the generalised
        ``(K + M diag(V)) phi = lambda M phi``; None gives the standard problem.
    vertex_area : (n,) float64
        The area each vertex stands for (``mass`` when there is one): weights of the histogram,
        its RMS scale and the farthest-point sources.
    gradient_norm : GradientNorm
        Callable ``(n,) intensity -> (n,) |grad I|``.
    area : float
        Surface area.
    spacing : float
        The length scale: a mesh's median edge, a point cloud's median spacing (recorded as
        ``params["median_edge"]``; the texture length is never below it).
    operator : str
        Name of the operator (``params["operator"]``).
    backend : str
        What assembled it and computes the gradient (``"opencl"`` or ``"numpy"``).
    components : int
        Connected components of the input that were kept.
    operator_components : int
        Components of the operator's graph of non-negligible weights.
    bandwidth : float, or None
        Bandwidth ``s`` of a Gaussian operator (squared length); None for the cotangent one.
    bandwidth_rule : str, or None
        ``"robust"``, ``"paper"`` or ``"explicit"`` for a Gaussian operator; None otherwise.
    n_triangles : int
        Triangles of the input (0 for a point cloud).
    record : Mapping
        JSON-able entries this discretisation adds to ``params`` (a mesh's ``defects`` and
        ``min_component``, a point cloud's ``neighbors`` and ``input``); the pipeline only
        copies them.
    """

    data: InputRecord
    stiffness: sp.csr_matrix
    mass: np.ndarray | None
    vertex_area: np.ndarray
    gradient_norm: GradientNorm
    area: float
    spacing: float
    operator: str
    backend: str
    components: int = 1
    operator_components: int = 1
    bandwidth: float | None = None
    bandwidth_rule: str | None = None
    n_triangles: int = 0
    record: Mapping = field(default_factory=dict)

    @property
    def points(self) -> np.ndarray:
        """``(n, 3)`` float64 positions."""
        return self.data.vertices

    @property
    def n(self) -> int:
        """Number of vertices (or points)."""
        return self.data.n

    @property
    def repairs(self) -> tuple:
        """One line per repair made on the copy of the input."""
        return self.data.repairs

    @property
    def defects(self) -> dict | None:
        """Accepted defect counts of a triangle mesh (None for a point cloud)."""
        return self.data.defects

    @property
    def source(self) -> str:
        """File name or description of the input."""
        return self.data.source

    @cached_property
    def diffusivity(self) -> float:
        """``kappa`` with ``stiffness ~ kappa (-Laplace-Beltrami)``
        (:func:`~o3d_schrodinger.discretization.operators.diffusivity`); :class:`SpectrumError` when the
        operator is zero everywhere."""
        kappa = diffusivity(self.stiffness, self.points, self.mass)
        if not (kappa > 0 and math.isfinite(kappa)):
            raise SpectrumError(f"{self.source}: the operator is zero everywhere (all its weights "
                                "underflow); use bandwidth='robust'")
        return kappa

    @property
    def eigenvalue_unit(self) -> float:
        """``kappa / area`` (1 / squared length): eigenvalues, the potential strength and the
        time are measured in it."""
        return self.diffusivity / self.area


@dataclass(frozen=True)
class BuildOptions:
    """The options of :func:`~o3d_schrodinger.pipeline.describe` a builder reads.

    Attributes
    ----------
    operator : str
        ``"cotangent"`` or ``"belkin"`` for the built-in builders.
    bandwidth : {"robust", "paper"} or float
        Of a Gaussian operator
        (:func:`~o3d_schrodinger.discretization.belkin.gaussian_bandwidth`).
    backend : {"auto", "opencl", "numpy"}
    need_colors : bool
        Raise when the input has no colours (every potential but ``"none"`` needs them).
    min_vertices : int
        Fewest vertices after the repairs (``k + 2`` for ``k`` eigenpairs).
    keep_largest : bool
        Keep only the largest connected component.
    min_component : float
        Drop components under this fraction of the total area.
    """

    operator: str = "cotangent"
    bandwidth: object = "robust"
    backend: str = "auto"
    need_colors: bool = False
    min_vertices: int = 3
    keep_largest: bool = False
    min_component: float = MIN_COMPONENT

    def as_dict(self) -> dict:
        """Every option, as keywords."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

    def reading(self) -> dict:
        """The options of the door (:func:`~o3d_schrodinger.io.read.read_input`)."""
        return {"need_colors": self.need_colors, "min_vertices": self.min_vertices,
                "keep_largest": self.keep_largest, "min_component": self.min_component}

    def building(self) -> dict:
        """The options of a builder (what a record does not settle)."""
        return {"operator": self.operator, "bandwidth": self.bandwidth, "backend": self.backend}


def require_record(record, kind: str, who: str) -> InputRecord:
    """``record`` when it is a checked input record of ``kind``; else a ``TypeError`` that says
    where records come from (a builder never reads or repairs an input itself).

    Parameters
    ----------
    record : InputRecord
    kind : {"mesh", "cloud"}
    who : str
        The builder's name, for the message.

    Returns
    -------
    InputRecord
    """
    if not isinstance(record, InputRecord) or not record.checked or record.kind != kind:
        what = (f"a {record.kind} record" if isinstance(record, InputRecord) and record.checked
                else "a record built by hand" if isinstance(record, InputRecord)
                else type(record).__name__)
        name = "mesh" if kind == "mesh" else "point cloud"
        raise TypeError(f"{who} takes the checked record of a {name} (o3d_schrodinger.io.read_input"
                        f" returns it), got {what}")
    return record


@runtime_checkable
class Discretizable(Protocol):
    """An input that builds its own :class:`Discretization` from ``describe``'s options."""

    def discretize(self, options: BuildOptions, clock=None) -> Discretization:
        """The discretisation, with ``clock.lap`` called after the input stages (optional)."""


def bandwidth_rule_name(rule) -> str:
    """``params["bandwidth_rule"]`` of a Gaussian operator: the rule's name, or
    ``"explicit"`` for a number.

    Parameters
    ----------
    rule : str or float
        The bandwidth rule (``"robust"``, ``"paper"``) or an explicit bandwidth.

    Returns
    -------
    str
    """
    return rule if isinstance(rule, str) else "explicit"
