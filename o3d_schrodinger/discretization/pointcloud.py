"""Coloured point clouds as a :class:`~o3d_schrodinger.discretization.base.Discretization`.

A point cloud has no triangles, so :func:`point_discretization` builds its operator from the
points' neighbourhoods; every later stage (intensity, smoothing, gradient, potential,
eigenpairs, distances, signature) is the one :func:`~o3d_schrodinger.pipeline.describe` runs for
meshes. The default operator is the cotangent operator of the points' local Delaunay
triangulations (:func:`cloud_operator`); ``operator="belkin"`` is the Gaussian operator below.

Operator (Belkin & Niyogi's Gaussian Laplacian with local areas)
-----------------------------------------------------------------
Each point ``i`` gets a local area ``a_i = pi r_i^2 / K`` from the distance ``r_i`` to its
``K``-th neighbour (the disc that holds ``K`` points), and a spacing ``h_i = sqrt(2 a_i / sqrt 3)``,
the edge length of a regular triangulation of the same density. On the symmetrised ``K``-NN
graph (``i ~ j`` when either is among the other's ``K`` nearest) the weights are

    ``w_ij = (a_i + a_j) / 2 * exp(-|p_i - p_j|^2 / (4 s))``, ``L = diag(W 1) - W``,

symmetric and positive semi-definite, the analogue of the mesh operator's
``sum_tau A(tau) / 3 exp(-|v_i - v_j|^2 / (4 s))``. The bandwidth is the rule of
:func:`~o3d_schrodinger.discretization.belkin.gaussian_bandwidth` with ``h`` the median spacing (the
median edge on a mesh) and no edge floor: ``"robust"`` is ``s = h^2``, ``"paper"`` is ``h / 5``.
The eigenvalue unit is ``kappa / area`` (``kappa`` measured by
:func:`~o3d_schrodinger.discretization.operators.diffusivity`, ``area = sum a_i``), ``beta = beta0 * h``: the
same dimensionless defaults serve meshes and point clouds, and uniform scaling changes nothing.

Texture gradient: in each point's tangent plane (normal by PCA of its neighbourhood), the
intensity differences to the ``K`` neighbours are fitted by a plane, weighted by the same
Gaussian; ``|grad I|`` is the norm of the fitted slope (intensity per unit length).

References
----------
M. Belkin, P. Niyogi, "Towards a theoretical foundation for Laplacian-based manifold methods",
COLT 2005. M. Belkin, J. Sun, Y. Wang, "Constructing Laplace operator from point clouds in R^d",
SODA 2009.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from o3d_schrodinger.discretization.base import (Discretization, bandwidth_rule_name,
                                                 require_record)
from o3d_schrodinger.discretization.belkin import gaussian_bandwidth
from o3d_schrodinger.errors import DisconnectedOperatorWarning, InvalidMeshError, user_stacklevel
from o3d_schrodinger.io.mesh import MIN_COMPONENT, components_to_keep
from o3d_schrodinger.io.meshfile import native_output_captured
from o3d_schrodinger.discretization.opencl import resolve_backend
from o3d_schrodinger.discretization.operators import OPERATORS, cotangent_assembly
from o3d_schrodinger.discretization.topology import build_topology
from o3d_schrodinger.discretization.triangle_mesh import TriangleGradient

__all__ = ["point_laplacian", "point_gradient_norm", "local_triangulation", "cloud_operator",
           "point_discretization", "cloud_options", "PointGradient", "NEIGHBORS",
           "BELKIN_NEIGHBORS", "NORMAL_COS", "NORMAL_MODES", "estimate_normals",
           "flipped_fraction", "point_normals", "normal_neighbours"]

log = logging.getLogger(__name__)
#: Default number of neighbours ``K`` of the cotangent operator's local triangulations: fewer
#: miss Delaunay neighbours of unevenly sampled points (uniform random points on the unit
#: sphere: 16 neighbours recover 93 % of its area, 30 recover 100.01 %, as robust-laplacian's
#: default).
NEIGHBORS = 30
#: Default ``K`` of the Gaussian ``operator="belkin"`` (its k-NN graph).
BELKIN_NEIGHBORS = 12
#: Normal-aware neighbourhoods: a candidate neighbour is kept when its normal is within
#: ``arccos(NORMAL_COS)`` (72.5 degrees) of the point's. The two sheets of a thin wall (a cup,
#: a bowl, a plate) and two parts that touch face opposite ways, so the local triangulations
#: no longer join them; a surface that turns by more than that within one neighbourhood is not
#: resolved by the cloud anyway. Chosen among {-0.5, 0, 0.3, 0.5} on Poisson-disk clouds of real
#: scans and TOSCA (README, "Point clouds").
NORMAL_COS = 0.3
#: Candidates per point for the normal-aware neighbourhoods, in multiples of ``K``: the first
#: ``K`` that pass the normal test are kept, none farther than :data:`NORMAL_REACH` times the
#: distance of the plain ``K``-th neighbour (where half the candidates lie on the other sheet of
#: a wall, ``K`` of one sheet lie within about ``sqrt(2)`` times that distance).
NORMAL_POOL = 2
NORMAL_REACH = 1.5
#: Largest fraction of near pairs (8 nearest neighbours) whose normals may disagree in
#: orientation (opposite normals on one smooth sheet) before the normals count as unoriented.
MAX_FLIPPED = 0.03
#: How point normals are used: ``"auto"`` (the input's normals when they pass the orientation
#: check, else Open3D's estimate, oriented and checked; unused when neither passes), ``"input"``
#: (the input's only), ``"estimate"`` (Open3D's only), ``"off"`` (plain ``K`` nearest).
NORMAL_MODES = ("auto", "input", "estimate", "off")


# --------------------------------------------------------------------------- operator and gradient
def _neighbours(points, neighbors):
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(points).query(points, k=neighbors + 1)
    return dist[:, 1:], idx[:, 1:]               # no duplicates: column 0 is the point itself


# --------------------------------------------------------------------------- normals
def estimate_normals(points, *, neighbors: int = NEIGHBORS) -> np.ndarray:
    """Open3D's normals of a point cloud: PCA over ``neighbors`` nearest points, oriented
    consistently over a minimum spanning tree of the neighbour graph
    (``orient_normals_consistent_tangent_plane``).

    Parameters
    ----------
    points : (n, 3) array_like of float
    neighbors : int

    Returns
    -------
    (n, 3) float64
        Unit normals.
    """
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    k = int(min(neighbors, len(pc.points) - 1))
    with native_output_captured():
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(k))
        pc.orient_normals_consistent_tangent_plane(k)
    return np.asarray(pc.normals, dtype=np.float64).copy()


def _unit(normals):
    n = np.asarray(normals, dtype=np.float64)
    norm = np.linalg.norm(n, axis=1)
    ok = np.isfinite(norm) & (norm > 0)
    out = np.zeros_like(n)
    out[ok] = n[ok] / norm[ok, None]
    return out, ok


def flipped_fraction(points, normals, *, knn=None) -> float:
    """The fraction of near pairs whose normals are flipped against each other on one sheet.

    For each point and each of its 8 nearest neighbours with an opposite normal
    (``n_i . n_j < 0``), the offsets ``(p_j - p_i) . n_i`` and ``(p_i - p_j) . n_j`` have the
    same sign when the pair is two sheets back to back (a thin wall, outward normals) or face
    to face (two parts that touch); opposite signs mean one normal is flipped on a smooth
    sheet. That is the orientation check: a consistently oriented cloud has almost none.

    Parameters
    ----------
    points : (n, 3) array_like of float
    normals : (n, 3) array_like of float
        Unit normals (zero rows count as flipped).
    knn : (dist, idx), optional
        Neighbour distances and indices; the first 8 columns are used.

    Returns
    -------
    float
        In ``[0, 1]``.
    """
    p = np.asarray(points, dtype=np.float64)
    n, ok = _unit(normals)
    _, idx = knn if knn is not None else _neighbours(p, min(8, len(p) - 1))
    idx = idx[:, :8]
    d = p[idx] - p[:, None, :]
    a = np.einsum("nki,ni->nk", d, n)
    b = -np.einsum("nki,nki->nk", d, n[idx])
    opposite = np.einsum("ni,nki->nk", n, n[idx]) < 0
    flipped = opposite & (np.sign(a) != np.sign(b))
    flipped |= ~ok[:, None] | ~ok[idx]
    return float(flipped.mean())


def point_normals(points, given=None, *, mode: str = "auto", neighbors: int = NEIGHBORS, knn=None):
    """The normals that shape the neighbourhoods of a cloud, and where they came from.

    ``"auto"``: the ``given`` normals when they pass the orientation check
    (:func:`flipped_fraction` at most :data:`MAX_FLIPPED`), else Open3D's estimate
    (:func:`estimate_normals`) when that passes; else none.

    Parameters
    ----------
    points : (n, 3) array_like of float
    given : (n, 3) array_like of float, optional
        The input's normals.
    mode : {"auto", "input", "estimate", "off"}
    neighbors : int
        ``K`` of the estimate.
    knn : (dist, idx), optional
        Neighbour distances and indices, for the check.

    Returns
    -------
    normals : (n, 3) float64 or None
    record : dict
        ``{"normals": "input" | "estimated" | "none", "flipped_fraction": float or None,
        "reason": str}``.
    """
    if mode not in NORMAL_MODES:
        raise ValueError(f"normals must be one of {NORMAL_MODES}, got {mode!r}")
    if mode == "off":
        return None, {"normals": "none", "flipped_fraction": None, "reason": "normals='off'"}
    tried = []
    if given is not None and mode in ("auto", "input"):
        n, _ = _unit(given)
        f = flipped_fraction(points, n, knn=knn)
        if f <= MAX_FLIPPED:
            return n, {"normals": "input", "flipped_fraction": f, "reason": "oriented"}
        tried.append(f"the input's normals fail the orientation check ({100 * f:.1f} % of near "
                     "pairs flipped)")
    elif mode == "input":
        tried.append("the input has no normals")
    if mode in ("auto", "estimate"):
        n = estimate_normals(points, neighbors=neighbors)
        f = flipped_fraction(points, n, knn=knn)
        if f <= MAX_FLIPPED:
            return n, {"normals": "estimated", "flipped_fraction": f,
                       "reason": "; ".join(tried + ["Open3D's estimate, oriented"])}
        tried.append(f"Open3D's oriented estimate fails it ({100 * f:.1f} %)")
    return None, {"normals": "none", "flipped_fraction": None,
                  "reason": "; ".join(tried) + ": plain nearest neighbours"}


def normal_neighbours(points, normals, *, neighbors: int = NEIGHBORS, min_cos: float = NORMAL_COS):
    """Each point's ``neighbors`` nearest points whose normals agree with its own.

    Among the ``NORMAL_POOL * neighbors`` nearest candidates, those with
    ``n_i . n_j > min_cos`` and no farther than ``NORMAL_REACH`` times the plain
    ``neighbors``-th distance are kept, nearest first, at most ``neighbors``; a point with fewer
    than 3 such candidates keeps its plain ``neighbors`` nearest.

    Parameters
    ----------
    points : (n, 3) array_like of float, distinct
    normals : (n, 3) array_like of float
        Unit normals, consistently oriented.
    neighbors : int
    min_cos : float

    Returns
    -------
    dist, idx : (n, P) float64 and int64
        The candidates (the point itself excluded), nearest first.
    keep : (n, P) bool
        Which candidates are the point's neighbours.
    """
    p = np.asarray(points, dtype=np.float64)
    n, _ = _unit(normals)
    pool = int(min(NORMAL_POOL * neighbors, len(p) - 1))
    dist, idx = _neighbours(p, pool)
    k = int(min(neighbors, pool))
    reach = NORMAL_REACH * dist[:, k - 1]
    agree = (np.einsum("ni,nki->nk", n, n[idx]) > min_cos) & (dist <= reach[:, None])
    keep = agree & (np.cumsum(agree, axis=1) <= neighbors)
    few = keep.sum(axis=1) < 3
    plain = np.zeros_like(keep)
    plain[:, :k] = True
    keep[few] = plain[few]
    return dist, idx, keep


def point_laplacian(points, *, neighbors: int = BELKIN_NEIGHBORS, bandwidth="robust", knn=None):
    """The symmetric PSD Gaussian Laplacian of a point cloud (module docstring).

    Parameters
    ----------
    points : (n, 3) array_like of float, distinct
    neighbors : int
        ``K``.
    bandwidth : {"robust", "paper"} or float
    knn : (dist, idx), optional
        ``(n, K)`` neighbour distances and indices, when already computed.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix
    areas : (n,) float64
        Local areas ``a_i``.
    spacing : float
        Median ``h_i``.
    s : float
        The bandwidth used (squared length).
    """
    p = np.asarray(points, dtype=np.float64)
    n = p.shape[0]
    dist, idx = knn if knn is not None else _neighbours(p, neighbors)
    areas = math.pi * dist[:, -1] ** 2 / dist.shape[1]
    spacing = float(np.median(np.sqrt(2.0 * areas / math.sqrt(3.0))))
    s = gaussian_bandwidth(bandwidth, spacing)
    rows = np.repeat(np.arange(n), dist.shape[1])
    cols = idx.reshape(-1)
    A = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n)).tocsr()
    # symmetrised K-NN graph (scipy-stubs leave out a sparse matrix > a number; SciPy has it)
    A = ((A + A.T) > 0).tocoo()  # type: ignore[operator]
    i, j = A.row, A.col
    d2 = np.sum((p[i] - p[j]) ** 2, axis=1)
    w = 0.5 * (areas[i] + areas[j]) * np.exp(-d2 / (4.0 * s))
    W = sp.csr_matrix((w, (i, j)), shape=(n, n))
    L = (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()
    L.sort_indices()
    return L, areas, spacing, s


def local_triangulation(points, *, neighbors: int = NEIGHBORS, knn=None, keep=None) -> np.ndarray:
    """Triangles of every point's local Delaunay one-ring (Sharp & Crane's point-cloud Laplacian).

    Each point's neighbours are projected to its tangent plane (normal by PCA of the
    neighbours); the 2-D Delaunay triangles of the point and its neighbours that contain the
    point are kept. The union over all points covers the surface about three times (each
    triangle is found from each of its corners, where the local triangulations agree), so an
    operator built on it is three times the surface's: :func:`cloud_operator` divides by 3.

    Parameters
    ----------
    points : (n, 3) array_like of float
    neighbors : int
        ``K``, the neighbours of each point (ignored when ``knn`` is given).
    knn : (dist, idx), optional
        ``(n, P)`` candidate distances and indices (the point itself excluded), when already
        computed.
    keep : (n, P) bool, optional
        Which candidates are neighbours (:func:`normal_neighbours`); all of them when omitted.

    Returns
    -------
    (m, 3) int64
        Point indices; no triangle is dropped for appearing more than once. ``(0, 3)`` when no
        point's neighbours span a plane.
    """
    from scipy.spatial import Delaunay, QhullError

    p = np.asarray(points, dtype=np.float64)
    dist, idx = knn if knn is not None else _neighbours(p, neighbors)
    keep = np.ones(idx.shape, dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
    d = p[idx] - p[:, None, :]                    # (n, P, 3)
    w = keep.astype(np.float64)
    _, vecs = np.linalg.eigh(np.einsum("nk,nki,nkj->nij", w, d, d))
    uv = np.einsum("nki,nij->nkj", d, vecs[:, :, 1:])
    out = []
    for i in range(len(p)):
        cols = np.flatnonzero(keep[i])
        local = np.vstack([np.zeros((1, 2)), uv[i, cols]])
        try:
            simplices = Delaunay(local).simplices
        except QhullError:                        # neighbours on a line: no triangle here
            continue
        ring = simplices[(simplices == 0).any(axis=1)]
        ids = np.concatenate([[i], idx[i, cols]])
        out.append(ids[ring])
    return np.concatenate(out).astype(np.int64) if out else np.zeros((0, 3), dtype=np.int64)


def cloud_operator(points, *, neighbors: int = NEIGHBORS, backend="auto", knn=None, normals=None):
    """Cotangent stiffness and lumped mass of a point cloud, on its local triangulations.

    Parameters
    ----------
    points : (n, 3) array_like of float, distinct
    neighbors : int
        ``K`` of the local triangulations.
    backend : {"auto", "opencl", "numpy"}
    knn : (dist, idx), optional
        ``(n, K)`` neighbour distances and indices, when already computed (not used with
        ``normals``).
    normals : (n, 3) array_like of float, optional
        Consistently oriented unit normals: the neighbourhoods are then normal-aware
        (:func:`normal_neighbours`), so the sheets of a thin wall are not joined.

    Returns
    -------
    K : (n, n) scipy.sparse.csr_matrix
    mass : (n,) float64
        Local areas (sum: the surface area).
    triangles : (m, 3) int64
        :func:`local_triangulation`, from which ``K`` and ``mass`` are built.
    topology : Topology
    """
    if normals is not None:
        dist, idx, keep = normal_neighbours(points, normals, neighbors=neighbors)
        tri = local_triangulation(points, knn=(dist, idx), keep=keep)
    else:
        tri = local_triangulation(points, neighbors=neighbors, knn=knn)
    topo = build_topology(tri, len(points))
    K, mass = cotangent_assembly(np.asarray(points, dtype=np.float64), tri, backend=backend,
                                 topology=topo)
    return K / 3.0, mass / 3.0, tri, topo


def point_gradient_norm(points, intensity, *, neighbors: int = BELKIN_NEIGHBORS, s=None, knn=None):
    """``|grad I|`` per point by weighted least squares in the PCA tangent plane.

    Returns ``(n,)`` float64 in intensity per unit length; a point whose neighbours do not span
    a plane gets 0.

    Parameters
    ----------
    points : (n, 3) array_like of float
    intensity : (n,) array_like of float
    neighbors : int
        ``K``, the neighbours of each point (ignored when ``knn`` is given).
    s : float, optional
        Bandwidth of the Gaussian weights (squared length); the squared median distance to the
        nearest neighbour when omitted.
    knn : (dist, idx), optional
        ``(n, K)`` neighbour distances and indices (the point itself excluded), when already
        computed.

    Returns
    -------
    (n,) float64
    """
    p = np.asarray(points, dtype=np.float64)
    inten = np.asarray(intensity, dtype=np.float64)
    dist, idx = knn if knn is not None else _neighbours(p, neighbors)
    if s is None:
        s = float(np.median(dist[:, 0])) ** 2
    d = p[idx] - p[:, None, :]                   # (n, K, 3)
    C = np.einsum("nki,nkj->nij", d, d)
    _, vecs = np.linalg.eigh(C)                  # ascending: vecs[..., 0] is the normal
    u = np.einsum("nki,nij->nkj", d, vecs[:, :, 1:])   # tangent coordinates (n, K, 2)
    w = np.exp(-dist ** 2 / (4.0 * s))
    dI = inten[idx] - inten[:, None]
    M = np.einsum("nk,nki,nkj->nij", w, u, u)
    b = np.einsum("nk,nki,nk->ni", w, u, dI)
    det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0]
    scale = np.einsum("nii->n", M) ** 2
    ok = det > 1e-10 * np.maximum(scale, 1e-300)
    safe = np.where(ok, det, 1.0)
    g0 = (M[:, 1, 1] * b[:, 0] - M[:, 0, 1] * b[:, 1]) / safe
    g1 = (M[:, 0, 0] * b[:, 1] - M[:, 1, 0] * b[:, 0]) / safe
    return np.where(ok, np.hypot(g0, g1), 0.0)


# --------------------------------------------------------------------------- discretisation
@dataclass(frozen=True, eq=False)
class PointGradient:
    """``|grad I|`` of Belkin's point-cloud operator (:func:`point_gradient_norm`).

    Attributes
    ----------
    points : (n, 3) float64
    s : float
        Bandwidth of the Gaussian weights.
    knn : (dist, idx)
        ``(n, K)`` neighbour distances and indices.
    """

    points: np.ndarray
    s: float
    knn: tuple

    def __call__(self, intensity: np.ndarray) -> np.ndarray:
        """``(n,)`` intensity -> ``(n,)`` float64 gradient norm (intensity per unit length)."""
        return point_gradient_norm(self.points, intensity, s=self.s, knn=self.knn)


def cloud_options(operator: str = "cotangent", neighbors: int | None = None,
                  normals: str = "auto") -> tuple[int, str]:
    """``(K, normals)`` of a point cloud's discretisation, checked: ``K`` defaults to
    :data:`NEIGHBORS` for the cotangent operator and :data:`BELKIN_NEIGHBORS` for Belkin's (the
    record's reader needs ``K + 1`` points, so this comes first).

    Parameters
    ----------
    operator : {"cotangent", "belkin"}
    neighbors : int, optional
    normals : {"auto", "input", "estimate", "off"}

    Returns
    -------
    (int, str)

    Raises
    ------
    ValueError
        An unknown operator or normals mode, or ``neighbors`` not an integer of at least 3.
    """
    if operator not in OPERATORS:
        raise ValueError(f"operator must be one of {OPERATORS}, got {operator!r}")
    if neighbors is None:
        neighbors = NEIGHBORS if operator == "cotangent" else BELKIN_NEIGHBORS
    if not isinstance(neighbors, (int, np.integer)) or isinstance(neighbors, bool) or neighbors < 1:
        raise ValueError(f"neighbors must be a positive integer, got {neighbors!r}")
    if neighbors < 3:
        raise ValueError(f"neighbors must be at least 3 (a tangent plane needs them), got {neighbors}")
    if normals not in NORMAL_MODES:
        raise ValueError(f"normals must be one of {NORMAL_MODES}, got {normals!r}")
    return int(neighbors), normals


def point_discretization(record, *, operator: str = "cotangent", bandwidth="robust",
                         backend: str = "auto", min_vertices: int = 3,
                         keep_largest: bool = False, min_component: float = MIN_COMPONENT,
                         neighbors: int | None = None, normals: str = "auto",
                         clock=None) -> Discretization:
    """The discretisation of a coloured point cloud's record.

    ``operator="cotangent"`` (default) builds the cotangent operator and mass of the points'
    local Delaunay triangulations (:func:`cloud_operator`), the same operator family as a
    mesh's, so a cloud sampled from a surface gets that surface's spectrum; ``"belkin"`` the
    Gaussian ``K``-NN Laplacian of the module docstring (NumPy only). Components of the
    neighbour graph are dropped or kept as the checks do with a mesh's
    (:meth:`~o3d_schrodinger.io.record.InputRecord.subset`, one repair line).

    Parameters
    ----------
    record : InputRecord
        Of kind ``"cloud"``, from :func:`~o3d_schrodinger.io.read.read_input` (or
        :func:`~o3d_schrodinger.io.cloud.as_points`).
    operator : {"cotangent", "belkin"}
    bandwidth : {"robust", "paper"} or float
        Of ``operator="belkin"`` (:func:`~o3d_schrodinger.discretization.belkin.gaussian_bandwidth`
        with the median spacing).
    backend : {"auto", "opencl", "numpy"}
        Of the cotangent operator and its gradient (Belkin's is NumPy only).
    min_vertices : int
        Fewest points left when only the largest component is kept.
    keep_largest : bool
        Keep only the largest component of the neighbour graph.
    min_component : float
        Drop components under this fraction of the area.
    neighbors : int, optional
        ``K``; default :data:`NEIGHBORS` for the cotangent operator, :data:`BELKIN_NEIGHBORS`
        for Belkin's.
    normals : {"auto", "input", "estimate", "off"}
        Normal-aware neighbourhoods of the cotangent operator (:func:`point_normals`,
        :func:`normal_neighbours`): ``"auto"`` uses the record's normals (the input's) when they
        are consistently oriented, else Open3D's oriented estimate when that is; ``"off"``
        takes the plain ``K`` nearest points. Belkin's operator ignores it.
    clock : StageClock, optional
        Accepted for the builders' common signature (the input stages are lapped at the door).

    Returns
    -------
    Discretization
        ``n`` points: ``stiffness`` ``(n, n)``; ``mass`` ``(n,)`` (None for Belkin's operator);
        ``data.triangles`` is empty; ``record`` holds ``neighbors``, ``input`` and, for the
        cotangent operator, ``normals`` (``"input"``, ``"estimated"`` or ``"none"``) with the
        ``normals_check`` behind it.

    Raises
    ------
    TypeError
        ``record`` is not a checked point cloud's record.
    """
    md = require_record(record, "cloud", "point_discretization")
    neighbors, normals = cloud_options(operator, neighbors, normals)
    which = resolve_backend(backend) if operator == "cotangent" else "numpy"
    if md.n < neighbors + 1:
        raise InvalidMeshError(f"{md.source}: point cloud has {md.n} distinct points, at least "
                               f"{neighbors + 1} are needed ({neighbors} neighbours each)")
    given = md.normals if operator == "cotangent" and normals in ("auto", "input") else None
    record = {"neighbors": int(neighbors), "input": "point cloud"}

    def build(md):
        knn = _neighbours(md.vertices, neighbors)
        if operator == "cotangent":
            mine = md.normals if given is not None else None
            nrm, how = point_normals(md.vertices, mine, mode=normals, neighbors=neighbors,
                                     knn=knn)
            record.update(normals=how["normals"], normals_check=how)
            K, mass, tri, topo = cloud_operator(md.vertices, neighbors=neighbors, backend=which,
                                                knn=knn, normals=nrm)
            spacing = float(np.median(np.sqrt(2.0 * mass / math.sqrt(3.0))))
            return K, mass, spacing, None, TriangleGradient(md.vertices, tri, which, topo)
        L, areas, h, s = point_laplacian(md.vertices, neighbors=neighbors, bandwidth=bandwidth,
                                         knn=knn)
        return L, areas, h, s, PointGradient(md.vertices, s, knn)

    L, areas, h, s, gradient = build(md)
    ncomp, labels = connected_components(L, directed=False)
    if ncomp > 1 and (keep_largest or min_component > 0):
        comp_area = np.bincount(labels, weights=areas, minlength=ncomp)
        keep_comp = components_to_keep(comp_area, keep_largest=keep_largest,
                                       min_component=min_component)
        if not keep_comp.all():
            keep = np.flatnonzero(keep_comp[labels])
            if keep_largest:
                line = (f"kept the largest of {ncomp} neighbour-graph components "
                        f"({keep.size} of {labels.size} points)")
            else:
                line = (f"dropped {int((~keep_comp).sum())} floating fragment(s) of {ncomp} "
                        f"neighbour-graph components ({keep.size} of {labels.size} points kept)")
            md = md.subset(keep, line)
            if keep_largest and md.n < max(min_vertices, neighbors + 1):
                raise InvalidMeshError(f"{md.source}: the largest component has {md.n} points, at "
                                       f"least {max(min_vertices, neighbors + 1)} are needed")
            L, areas, h, s, gradient = build(md)
            ncomp = int(keep_comp.sum())
    if ncomp > 1 and not keep_largest:
        warnings.warn(f"{md.source}: the neighbour graph of the point cloud has {ncomp} connected "
                      "components; each adds a zero eigenvalue (use keep_largest=True / "
                      "--keep-largest to keep the largest)", DisconnectedOperatorWarning, stacklevel=user_stacklevel())
    if operator == "cotangent" and np.any(areas <= 0):
        lone = int(np.sum(areas <= 0))
        areas = np.where(areas > 0, areas, areas[areas > 0].min())
        log.info("%s: %d points lie in no local triangle; given the smallest local area", md.source, lone)
    return Discretization(
        data=md, stiffness=L, mass=areas if operator == "cotangent" else None, vertex_area=areas,
        gradient_norm=gradient, area=float(areas.sum()), spacing=h, operator=operator,
        backend=which, components=int(ncomp), operator_components=int(ncomp), bandwidth=s,
        bandwidth_rule=bandwidth_rule_name(bandwidth) if operator == "belkin" else None,
        n_triangles=0, record=record)
