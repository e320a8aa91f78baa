"""Triangle meshes as a :class:`~o3d_schrodinger.discretization.base.Discretization`.

:func:`mesh_discretization` takes the checked record of a mesh
(:func:`~o3d_schrodinger.io.read.read_input`), builds its topology and the operator of
:func:`triangle_operator`: the cotangent stiffness with
its lumped mass (default), or Belkin's Gaussian one-ring operator (a standard eigenproblem,
to reproduce the paper; see :mod:`~o3d_schrodinger.discretization.operators`). The texture gradient is the
paper's per-triangle formula averaged over each one-ring (:class:`TriangleGradient`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from o3d_schrodinger.discretization.base import (Discretization, bandwidth_rule_name,
                                                 require_record)
from o3d_schrodinger.discretization.belkin import gaussian_bandwidth
from o3d_schrodinger.io.mesh import MIN_COMPONENT
from o3d_schrodinger.discretization.opencl import resolve_backend
from o3d_schrodinger.discretization.cotangent import cotangent_direct
from o3d_schrodinger.discretization.operators import (OPERATORS, cotangent_assembly,
                                                      edge_lengths, laplacian, triangle_areas,
                                                      vertex_gradient_norm)
from o3d_schrodinger.discretization.belkin import schrodinger_operator as belkin_operator
from o3d_schrodinger.discretization.topology import Topology, build_topology, repeated_triangles

__all__ = ["mesh_discretization", "triangle_operator", "given_mesh_operator", "GivenOperator",
           "lumped_areas", "numerical_components", "TriangleGradient"]


@dataclass(frozen=True, eq=False)
class TriangleGradient:
    """``|grad I|`` on triangles (:func:`~o3d_schrodinger.discretization.operators.vertex_gradient_norm`).

    Attributes
    ----------
    vertices : (n, 3) float64
    triangles : (m, 3) int
    backend : {"opencl", "numpy"}
    topology : Topology or None
        Of ``triangles`` on ``n`` vertices; None after :meth:`release` (built again by the next
        call).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    backend: str
    topology: Topology | None

    def __call__(self, intensity: np.ndarray) -> np.ndarray:
        """``(n,)`` intensity -> ``(n,)`` float64 gradient norm (intensity per unit length)."""
        if self.topology is None:
            object.__setattr__(self, "topology", build_topology(self.triangles,
                                                                len(self.vertices)))
        return vertex_gradient_norm(self.vertices, self.triangles, intensity, backend=self.backend,
                                    topology=self.topology)

    def release(self) -> None:
        """Drop the topology tables and their device buffers (about 300 bytes a vertex): the
        owner of a describe does so after its gradient stage, before the eigen-solve. A later
        call builds them again (the same tables)."""
        object.__setattr__(self, "topology", None)


def mesh_discretization(record, *, operator: str = "cotangent", bandwidth="robust",
                        backend: str = "auto", min_component: float = MIN_COMPONENT,
                        clock=None) -> Discretization:
    """The discretisation of a triangle mesh's record.

    Parameters
    ----------
    record : InputRecord
        Of kind ``"mesh"``, from :func:`~o3d_schrodinger.io.read.read_input` (or
        :func:`~o3d_schrodinger.io.mesh.as_mesh`).
    operator : {"cotangent", "belkin"}
    bandwidth : {"robust", "paper"} or float
        Of ``operator="belkin"`` (:func:`~o3d_schrodinger.discretization.belkin.gaussian_bandwidth`).
    backend : {"auto", "opencl", "numpy"}
    min_component : float
        The fraction the door dropped components under, recorded in ``record``.
    clock : StageClock, optional
        Laps ``"topology"``.

    Returns
    -------
    Discretization
        ``n`` vertices: ``stiffness`` ``(n, n)``; ``mass`` ``(n,)`` (None for Belkin's
        operator); ``record`` holds ``min_component`` and ``defects``.

    Raises
    ------
    TypeError
        ``record`` is not a checked mesh's record.
    """
    if operator not in OPERATORS:
        raise ValueError(f"operator must be one of {OPERATORS}, got {operator!r}")
    md = require_record(record, "mesh", "mesh_discretization")
    which = resolve_backend(backend)
    v, tri = md.vertices, md.triangles
    topo = build_topology(tri, md.n, backend=which)
    lengths = edge_lengths(v, tri, topo)
    h = float(np.median(lengths))
    area = float(triangle_areas(v, tri).sum())
    if clock is not None:
        clock.lap("topology")
    K, mass, s = triangle_operator(v, tri, operator=operator, bandwidth=bandwidth, backend=which,
                                   topology=topo, lengths=lengths)
    return Discretization(
        data=md, stiffness=K, mass=mass,
        vertex_area=mass if mass is not None else lumped_areas(v, tri, md.n),
        gradient_norm=TriangleGradient(v, tri, which, topo), area=area, spacing=h,
        operator=operator, backend=which, components=int(md.components),
        operator_components=int(numerical_components(K, topo.diag_pos)), bandwidth=s,
        bandwidth_rule=bandwidth_rule_name(bandwidth) if operator == "belkin" else None,
        n_triangles=int(len(tri)),
        record={"min_component": float(min_component), "defects": dict(md.defects or {})})


@dataclass(frozen=True, eq=False)
class GivenOperator:
    """The operator of a triangulation as given (:func:`given_mesh_operator`).

    Attributes
    ----------
    S : (n, n) scipy.sparse.csr_matrix
        ``K + M diag(V)`` (cotangent) or ``-Delta_s + diag(V)`` (Belkin's), over every vertex.
    mass : (n,) float64, or None
        The lumped mass's diagonal (zero at a vertex of no triangle); None for Belkin's
        (pointwise) operator.
    boundary : (n,) bool
        The vertices of an edge of one triangle.
    degenerate : int
        Triangles with a repeated index, which add nothing and are left out of the pattern.
    repeated : int
        Triangles on the vertex set of an earlier one (each adds its terms again).
    bandwidth : float, or None
        Belkin's ``s``.
    """

    S: sp.csr_matrix
    mass: np.ndarray | None
    boundary: np.ndarray
    degenerate: int
    repeated: int
    bandwidth: float | None = None


def given_mesh_operator(vertices, triangles, potential=None, *, operator: str = "cotangent",
                        bandwidth="robust", backend: str = "auto") -> GivenOperator:
    """The operator of checked arrays over every vertex given, with no repair.

    The finite-element assembly of the triangles as they are: a vertex of no triangle keeps a
    zero row, column and mass; a triangle with a repeated index or zero area adds nothing (it
    is left out of the sparsity pattern); vertices at one position stay apart (the surface is
    cut there); a repeated triangle adds its terms twice (counted in ``repeated``, for the
    caller to refuse). The cotangent operator on the OpenCL device is built straight from the
    triangles (:func:`~o3d_schrodinger.discretization.cotangent.cotangent_direct`); otherwise
    from the topology's tables; the same bits either way.

    Parameters
    ----------
    vertices : (n, 3) float64
        Checked (:func:`~o3d_schrodinger.io.checks.validate_arrays`).
    triangles : (m, 3) int32
        Checked indices in ``[0, n)``.
    potential : (n,) array_like of float, optional
        ``V`` (zero when omitted).
    operator : {"cotangent", "belkin"}
    bandwidth : {"robust", "paper"} or float
        Of ``"belkin"``.
    backend : {"auto", "opencl", "numpy"}
        Of the topology and the operator.

    Returns
    -------
    GivenOperator
    """
    if operator not in OPERATORS:
        raise ValueError(f"operator must be one of {OPERATORS}, got {operator!r}")
    v, t, n = vertices, triangles, vertices.shape[0]
    which = resolve_backend(backend)
    if operator == "cotangent" and which == "opencl":
        direct = cotangent_direct(v, t, potential)   # None for a repeated index, a huge fan
        if direct is not None:
            return GivenOperator(direct.S, direct.mass, direct.boundary, 0, direct.repeated)
    same = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])
    degenerate = int(np.count_nonzero(same))
    if degenerate:
        t = t[~same]
    topo = build_topology(t, n, backend=which)
    repeated = repeated_triangles(topo)
    if operator == "cotangent":
        S, mass = cotangent_assembly(v, t, potential, backend=which, topology=topo)
        return GivenOperator(S, mass, topo.boundary_vertices, degenerate, repeated)
    s = gaussian_bandwidth(bandwidth, *_median_and_longest(v, t, topo))
    S = belkin_operator(v, t, s, potential, backend=which, topology=topo)
    return GivenOperator(S, None, topo.boundary_vertices, degenerate, repeated, s)


def _median_and_longest(v, t, topo) -> tuple[float, float]:
    """The median and the longest edge (zeros without an edge)."""
    if len(t) == 0:
        return 0.0, 0.0
    lengths = edge_lengths(v, t, topo)
    return float(np.median(lengths)), float(lengths.max())


def triangle_operator(vertices, triangles, *, operator="cotangent", bandwidth="robust",
                      backend="auto", topology=None, lengths=None):
    """The operator of a triangulated surface.

    Parameters
    ----------
    vertices : (n, 3) float64
    triangles : (m, 3) int
    operator : {"cotangent", "belkin"}
    bandwidth : {"robust", "paper"} or float
        Of ``"belkin"``, by :func:`~o3d_schrodinger.discretization.belkin.gaussian_bandwidth` with the
        median and the longest edge.
    backend : {"auto", "opencl", "numpy"}
    topology : Topology, optional
    lengths : (e,) float64, optional
        The unique edges' lengths (:func:`~o3d_schrodinger.discretization.operators.edge_lengths`).

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix
        ``"cotangent"``: the stiffness ``K``; ``"belkin"``: the one-ring ``-Delta_s``.
    mass : (n,) float64, or None
        The lumped mass of ``K``; None for ``"belkin"`` (a standard eigenproblem).
    s : float, or None
        The bandwidth of ``"belkin"``; None for ``"cotangent"``.
    """
    if operator not in OPERATORS:
        raise ValueError(f"operator must be one of {OPERATORS}, got {operator!r}")
    if operator == "cotangent":
        K, mass = cotangent_assembly(vertices, triangles, backend=backend, topology=topology)
        return K, mass, None
    if lengths is None:
        lengths = edge_lengths(vertices, triangles)
    s = gaussian_bandwidth(bandwidth, float(np.median(lengths)), float(lengths.max()))
    return laplacian(vertices, triangles, s, backend=backend, topology=topology), None, s


def lumped_areas(vertices, triangles, n: int) -> np.ndarray:
    """The area each vertex stands for: a third of each incident triangle's area.

    Parameters
    ----------
    vertices : (n, 3) float64
    triangles : (m, 3) int
    n : int

    Returns
    -------
    (n,) float64
    """
    a = triangle_areas(vertices, triangles) / 3.0
    t = np.asarray(triangles, dtype=np.int64)
    return np.bincount(t.reshape(-1), weights=np.repeat(a, 3), minlength=n)


def numerical_components(L, diag_pos, rel: float = 1e-12) -> int:
    """Components of the graph of off-diagonal weights above ``rel`` times the largest.

    Parameters
    ----------
    L : (n, n) scipy.sparse.csr_matrix
        With the sparsity pattern of a :class:`~o3d_schrodinger.discretization.topology.Topology`.
    diag_pos : (n,) int
        Positions of the diagonal entries in ``L.data`` (``Topology.diag_pos``).
    rel : float

    Returns
    -------
    int
    """
    W = L.copy()
    W.data = np.abs(W.data)  # cotangent weights of obtuse triangles are negative: still edges
    W.data[diag_pos] = 0.0
    top = W.data.max() if W.nnz else 0.0
    W.data[W.data <= rel * top] = 0.0
    W.eliminate_zeros()
    return int(connected_components(sp.csr_matrix(W), directed=False)[0])
