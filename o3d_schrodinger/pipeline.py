"""mesh -> operator -> spectrum -> distances -> signature: :func:`describe`.

Defaults, chosen once for every data set and invariant to uniform scaling
-------------------------------------------------------------------------
All three free constants of the method are fixed *dimensionless* numbers times a unit the
mesh itself provides, so scaling a mesh (say by 1000) changes no signature:

* the eigenvalue unit ``lambda_u = kappa / area``: ``kappa`` is the one-ring operator's measured
  diffusivity (:func:`~o3d_schrodinger.operators.diffusivity`), so ``lambda_j / lambda_u`` is the
  spectrum of a surface of unit area and unit diffusivity (on a sphere exactly ``4 pi l(l+1)``);
* time ``t = T0 / lambda_u`` with ``T0 = 0.01``: the time at which the expansion with k = 100
  terms has converged. On real shapes ``lambda_100`` is 300-1300 units (measured on TOSCA; Weyl's
  law gives ``4 pi 100 ~ 1257`` on uniform meshes), so the last mode's weight
  ``exp(-2 lambda_100 t)`` is between ``e^-6`` and ``e^-25``, while the first modes
  (``lambda_2`` ~ 3-25 units) keep weights above 0.6: every computed mode is used and the
  truncation is negligible;
* ``alpha = ALPHA0 * lambda_u`` with ``ALPHA0 = 10 / T0``: over the time ``t`` a walk that stays
  in a region where ``log(1 + beta |grad I|) = 1`` is attenuated by ``exp(-V t) = e^-10``, so
  textured edges act as barriers to the heat while smoothly coloured regions (``V ~ 0``) let
  it pass (the Feynman-Kac reading of the paper's Section 3);
* ``beta = BETA0 * h`` with ``BETA0 = 1`` and ``h`` the median edge length: ``beta |grad I|`` is
  the intensity change across one typical edge, so the logarithm compresses jumps larger than
  about one grey level range per edge and is linear below.

These values were fixed from the principles above and then checked, once, on TOSCA decimated
to 5k vertices (every ``t0`` from 0.003 to 0.1 with ``alpha0`` 1000 or 3000 gives the texture
potential more correct nearest neighbours than ``V = 0``); the same values serve every data set.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from .diffusion import diffusion_distances, farthest_point_sampling
from .errors import DisconnectedOperatorWarning, SpectrumError
from .mesh import MeshData, as_mesh
from .opencl import resolve_backend
from .operators import (POTENTIALS, bandwidth as bandwidth_of, edge_lengths, laplacian, potential as
                        potential_of, triangle_areas, vertex_gradient_norm, diffusivity)
from .signatures import distance_histogram, rms_distance
from .smoothing import heat_smooth, smoothing_time
from .spectrum import eigenpairs
from .timing import StageClock
from .topology import build_topology

__all__ = ["describe", "Description", "DEFAULTS", "resolve_parameters", "signature_from_operator"]

#: Dimensionless defaults (module docstring): time, potential strength, gradient scale.
T0 = 0.01
ALPHA0 = 10.0 / T0
BETA0 = 1.0
#: Eigenvalues (above the smallest) below this many units count as "near zero".
NEAR_ZERO = 1e-2
#: Heat-diffusion time, in squared median edges, that denoises the intensity (smoothing.py):
#: 0.5 diffuses over one edge (sqrt(2 * 0.5) = 1), the scale of per-vertex colour noise.
SMOOTHING0 = 0.5

DEFAULTS = dict(potential="log-gradient", k=100, samples=100, bins=120, backend="auto",
                bandwidth="robust", histogram="rms", histogram_upper=3.0, t0=T0, alpha0=ALPHA0,
                beta0=BETA0, smoothing=SMOOTHING0)


@dataclass
class Description:
    """Everything :func:`describe` computed for one shape."""

    signature: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    samples: np.ndarray
    potential: np.ndarray
    intensity: np.ndarray
    gradient: np.ndarray
    params: dict
    timings: dict = field(default_factory=dict)
    mesh: MeshData | None = None

    def to_open3d(self, field: str = "texture", **options):
        """An Open3D mesh or point cloud coloured by ``field`` ("texture", "potential",
        "kernel", "distance", "sources"); see :func:`o3d_schrodinger.export.to_open3d`."""
        from .export import to_open3d

        return to_open3d(self, field, **options)

    def params_json(self) -> str:
        return json.dumps(self.params, sort_keys=True)

    def save(self, path) -> None:
        """Write the ``.npz`` the CLI writes (``signature``, ``eigenvalues``, ``samples``,
        ``potential``, ``intensity``, ``params`` and more)."""
        np.savez_compressed(
            path, signature=self.signature, eigenvalues=self.eigenvalues, samples=self.samples,
            potential=self.potential, intensity=self.intensity, gradient=self.gradient,
            vertex_map=self.mesh.vertex_map if self.mesh is not None else np.arange(len(self.potential)),
            params=np.array(self.params_json()), timings=np.array(json.dumps(self.timings)))


def resolve_parameters(*, potential, t0=None, alpha0=None, beta0=None):
    if potential not in POTENTIALS:
        raise ValueError(f"potential must be one of {POTENTIALS}, got {potential!r}")
    return (T0 if t0 is None else float(t0), ALPHA0 if alpha0 is None else float(alpha0),
            BETA0 if beta0 is None else float(beta0))


def describe(mesh, *, potential: str = "log-gradient", k: int = 100, samples: int = 100,
             bins: int = 120, backend: str = "auto", bandwidth="robust", t0: float | None = None,
             alpha0: float | None = None, beta0: float | None = None, histogram: str = "rms",
             histogram_upper: float = 3.0, keep_largest: bool = False, threads: int | None = 1,
             keep_eigenvectors: bool = True, smoothing: float = SMOOTHING0) -> Description:
    """Schrodinger diffusion signature of a textured mesh.

    Parameters
    ----------
    mesh : open3d.geometry.TriangleMesh, path, (vertices, triangles[, colors]) or MeshData
        Vertex colours in ``[0, 1]`` are needed for every potential except ``"none"``.
    potential : {"none", "log-gradient", "gradient", "intensity", "log-intensity"}
    k : int
        Number of eigenpairs (the mesh needs ``k + 2`` vertices).
    samples : int
        Farthest-point sources whose distance maps make the histogram.
    bins : int
    backend : {"auto", "opencl", "numpy"}
        Implementation of the Laplacian and gradient stages.
    bandwidth : {"robust", "paper"} or float
        See :func:`~o3d_schrodinger.operators.bandwidth`.
    t0, alpha0, beta0 : float, optional
        Dimensionless time, potential strength and gradient scale (module docstring).
    histogram : {"rms", "max"}
        Binning rule, see :mod:`~o3d_schrodinger.signatures`.
    smoothing : float
        Dimensionless heat-diffusion time (in squared median edges) that denoises the intensity
        before its gradient, see :mod:`~o3d_schrodinger.smoothing`; 0 turns it off.

    Returns
    -------
    Description

    Notes
    -----
    An ``open3d.geometry.PointCloud``, or a file that holds points and no faces, goes to
    :func:`~o3d_schrodinger.pointcloud.describe_points` with the same options.
    """
    from .pointcloud import describe_points, is_point_cloud

    if is_point_cloud(mesh):
        options = {name: value for name, value in locals().items()
                   if name not in ("mesh", "describe_points", "is_point_cloud")}
        return describe_points(mesh, **options)
    clock = StageClock()
    timings, lap = clock.timings, clock.lap

    t0, alpha0, beta0 = resolve_parameters(potential=potential, t0=t0, alpha0=alpha0, beta0=beta0)
    for name, val in (("k", k), ("samples", samples), ("bins", bins)):
        if not isinstance(val, (int, np.integer)) or isinstance(val, bool) or val < 1:
            raise ValueError(f"{name} must be a positive integer, got {val!r}")
    md = as_mesh(mesh, need_colors=potential != "none", min_vertices=k + 2, keep_largest=keep_largest)
    which = resolve_backend(backend)
    lap("mesh")
    v, tri = md.vertices, md.triangles
    topo = build_topology(tri, md.n)
    lengths = edge_lengths(v, tri)
    h = float(np.median(lengths))
    s = bandwidth_of(v, tri, bandwidth, lengths=lengths)
    area = float(triangle_areas(v, tri).sum())
    lap("topology")
    L = laplacian(v, tri, s, backend=which, topology=topo)
    kappa = diffusivity(L, v)
    if not (kappa > 0 and math.isfinite(kappa)):
        raise SpectrumError(
            f"{md.source}: the operator is zero everywhere (all Gaussian weights underflow); "
            "use bandwidth='robust'")
    unit = kappa / area
    op_components = _numerical_components(L, topo.diag_pos)
    lap("operator")
    # gradient stage: the intensity, denoised by a short heat diffusion with L (smoothing.py)
    intensity = md.intensity if md.colors is not None else np.zeros(md.n)
    tau = smoothing_time(smoothing, kappa=kappa, length=h)
    if potential in ("log-gradient", "gradient"):
        grad = vertex_gradient_norm(v, tri, heat_smooth(L, intensity, tau), backend=which,
                                    topology=topo)
    else:
        grad = np.zeros(md.n)
    lap("gradient")
    base = {"bandwidth": s, "bandwidth_rule": bandwidth if isinstance(bandwidth, str) else "explicit",
            "diffusivity": kappa, "area": area, "median_edge": h, "n_vertices": md.n,
            "n_triangles": int(len(tri)), "n_input_vertices": md.n_input_vertices,
            "mesh_components": int(md.components), "operator_components": int(op_components),
            "repairs": list(md.repairs), "source": md.source,
            "intensity_rule": "BT.601 luma 0.299 r + 0.587 g + 0.114 b", "backend": which,
            "smoothing": float(smoothing), "smoothing_tau": tau,
            "defects": dict(md.extra.get("defects", {}))}
    return signature_from_operator(
        L, v, intensity, grad, unit=unit, length=h, potential=potential, k=k, samples=samples,
        bins=bins, t0=t0, alpha0=alpha0, beta0=beta0, histogram=histogram,
        histogram_upper=histogram_upper, threads=threads, keep_eigenvectors=keep_eigenvectors,
        base_params=base, timings=timings, mesh=md, components=md.components)


def signature_from_operator(L, points, intensity, gradient, *, unit: float, length: float,
                            potential: str, k: int, samples: int, bins: int, t0: float,
                            alpha0: float, beta0: float, histogram: str = "rms",
                            histogram_upper: float = 3.0, threads: int | None = 1,
                            keep_eigenvectors: bool = True, base_params: dict | None = None,
                            timings: dict | None = None, mesh=None, components: int = 1) -> Description:
    """The stages after the Laplacian, shared by meshes and point clouds.

    Parameters
    ----------
    L : (n, n) sparse, symmetric positive semi-definite ``-Delta`` (any discretisation)
    points : (n, 3) positions, for farthest-point sampling
    intensity, gradient : (n,) texture and its gradient norm (1 / length)
    unit : float
        Eigenvalue unit ``kappa / area`` of ``L`` (1 / squared length).
    length : float
        Typical spacing ``h`` (median edge length or neighbour distance): ``beta = beta0 * h``.
    """
    import warnings

    import scipy.sparse as sp

    clock = StageClock(timings)
    timings, lap = clock.timings, clock.lap

    alpha = alpha0 * unit
    beta = beta0 * length
    V = potential_of(potential, gradient=gradient, intensity=intensity, alpha=alpha, beta=beta)
    S = (sp.csr_matrix(L) + sp.diags(V, format="csr")).tocsr() if np.any(V) else sp.csr_matrix(L)
    lap("potential")
    vals, vecs = eigenpairs(S, k, threads=threads)
    lap("eigen")
    t = t0 / unit
    # lambda_2 / unit is 0.4-3.5 on TOSCA (a tube of length/radius 300 still has ~0.2); an
    # operator that falls apart shows extra eigenvalues below 0.01 units (TOSCA, paper's rule).
    # With a potential, a symmetric shape may have a repeated lowest eigenvalue, so there the
    # graph of the weights (operator_components) is the evidence, not the count.
    near_zero = int(np.sum((vals - vals[0]) / unit < NEAR_ZERO))
    op_components = int((base_params or {}).get("operator_components", components))
    pieces = max(op_components, near_zero if potential == "none" else 0)
    if pieces > components:
        warnings.warn(f"{(base_params or {}).get('source', '<input>')}: the operator falls apart "
                      f"({near_zero} near-zero eigenvalues, {op_components} numerical components) "
                      f"but the input has {components} connected component(s): the Gaussian "
                      "weights of long edges vanish with this bandwidth; use bandwidth='robust'",
                      DisconnectedOperatorWarning, stacklevel=3)
    src = farthest_point_sampling(points, samples)
    D = diffusion_distances(vals, vecs, src, t)
    lap("distances")
    scale = rms_distance(vals, vecs, t)
    hist, info = distance_histogram(D, bins=bins, rule=histogram, scale=scale, upper=histogram_upper)
    lap("histogram")
    params = dict(base_params or {})
    params.update({
        "potential": potential, "k": int(k), "samples": int(len(src)), "bins": int(bins),
        "alpha": alpha, "beta": beta, "t": t, "alpha0": alpha0, "beta0": beta0, "t0": t0,
        "eigenvalue_unit": unit, "histogram": info.as_dict(), "near_zero_eigenvalues": near_zero,
        "ground_distance": "|i - j| in bins",
    })
    return Description(signature=hist, eigenvalues=vals, eigenvectors=vecs if keep_eigenvectors else None,
                       samples=src, potential=V, intensity=np.asarray(intensity, dtype=np.float64),
                       gradient=np.asarray(gradient, dtype=np.float64), params=params, timings=timings,
                       mesh=mesh)


def _numerical_components(L, diag_pos, rel=1e-12):
    """Components of the graph of off-diagonal weights above ``rel`` times the largest."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    W = L.copy()
    W.data = -W.data
    W.data[diag_pos] = 0.0
    top = W.data.max() if W.nnz else 0.0
    W.data[W.data <= rel * top] = 0.0
    W.eliminate_zeros()
    return connected_components(sp.csr_matrix(W), directed=False)[0]
