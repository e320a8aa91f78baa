"""mesh -> operator -> spectrum -> distances -> signature: :func:`describe`.

Defaults, chosen once for every data set and invariant to uniform scaling
-------------------------------------------------------------------------
All free constants of the method are fixed *dimensionless* numbers times a unit the surface
itself provides, so scaling a mesh (say by 1000), remeshing it or sampling it as a point cloud
changes no signature beyond discretisation error:

* the eigenvalue unit ``lambda_u = kappa / area``. For the cotangent operator ``kappa = 1``
  exactly (the eigenvalues are in 1 / length^2) and ``lambda_j / lambda_u = lambda_j area``
  follows Weyl's law ``~ 4 pi j`` (on the unit sphere exactly ``4 pi l(l+1)``); for Belkin's
  operator ``kappa`` is its measured diffusivity (:func:`~o3d_schrodinger.operators.diffusivity`);
* time ``t = T0 / lambda_u`` with ``T0 = 0.01``: the expansion with k = 100 terms has converged
  (``lambda_100`` is about 1250 units, so the last mode's weight ``exp(-2 lambda_100 t)`` is
  about ``e^-25``) while the first modes keep weights above 0.6;
* ``alpha = ALPHA0 * lambda_u`` with ``ALPHA0 = 1 / T0 = 100``: over the time ``t`` a walk that
  stays where ``log(1 + beta |grad I|) = 1`` is attenuated by ``exp(-V t) = e^-1``. The texture
  then reshapes the diffusion without drowning the geometry: with ``ALPHA0 = 1000`` (``e^-10``,
  the earlier default) a fresh paint instance of the same pattern kind moved a signature more
  than a change of class did (fair benchmarks in the README);
* ``beta = BETA0 * ell`` with ``BETA0 = 1`` and ``ell`` the texture length
  (:func:`~o3d_schrodinger.smoothing.texture_length`, ``max(0.05 sqrt(area), median edge)``):
  ``beta |grad I|`` is the intensity change over ``ell``, whatever the resolution;
* smoothing ``SMOOTHING0 = 2``: before its gradient the intensity is diffused over ``2 ell``
  (``0.1 sqrt(area)``), a length every mesh of 2k vertices or more resolves, so a mesh, its
  decimation and a point cloud drawn from it read the same texture.

``ALPHA0``, ``TEXTURE_SCALE`` and ``SMOOTHING0`` were chosen on the procedural fair benchmarks
(fresh pattern instances and pattern twins, TOSCA at 5k vertices: ``alpha0`` in
{30, 100, 300, 1000}, texture length and smoothing in {(0.025, 0.5), (0.05, 2)}); one set of
values serves every data set.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from .diffusion import diffusion_distances, farthest_point_sampling, source_areas
from .errors import DisconnectedOperatorWarning, SpectrumError
from .mesh import MIN_COMPONENT, MeshData, as_mesh
from .opencl import resolve_backend
from .operators import (OPERATORS, POTENTIALS, bandwidth as bandwidth_of, cotangent_laplacian,
                        diffusivity, edge_lengths, laplacian, potential as potential_of,
                        triangle_areas, vertex_gradient_norm)
from .signatures import (DEFAULT_SIGNATURE, SIGNATURES, distance_histogram, rms_distance,
                         spectrum_signature)
from .smoothing import TEXTURE_SCALE, heat_smooth, smoothing_time, texture_length
from .spectrum import eigenpairs
from .timing import StageClock
from .topology import build_topology

__all__ = ["describe", "Description", "DEFAULTS", "resolve_parameters", "signature_from_operator"]

#: Dimensionless defaults (module docstring): time, potential strength, gradient scale.
T0 = 0.01
ALPHA0 = 1.0 / T0
BETA0 = 1.0
#: Eigenvalues (above the smallest) below this many units count as "near zero".
NEAR_ZERO = 1e-2
#: Heat-diffusion time, in squared texture lengths, that denoises the intensity (smoothing.py):
#: 2 diffuses over two texture lengths (sqrt(2 * 2) = 2).
SMOOTHING0 = 2.0

DEFAULTS = dict(potential="log-gradient", k=100, samples=100, bins=120, backend="auto",
                operator="cotangent", signature=DEFAULT_SIGNATURE, bandwidth="robust",
                histogram="rms", histogram_upper=3.0, t0=T0, alpha0=ALPHA0, beta0=BETA0,
                smoothing=SMOOTHING0, texture_scale=TEXTURE_SCALE, min_component=MIN_COMPONENT)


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


def check_fraction(name, value) -> float:
    """``value`` as a float in ``[0, 1]``, or ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number in [0, 1], got {type(value).__name__}")
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name} must lie in [0, 1], got {value!r}")
    return float(value)


def _check_choice(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")


def describe(mesh, *, potential: str = "log-gradient", k: int = 100, samples: int = 100,
             bins: int = 120, backend: str = "auto", operator: str = "cotangent",
             signature: str = DEFAULT_SIGNATURE, bandwidth="robust", t0: float | None = None,
             alpha0: float | None = None, beta0: float | None = None, histogram: str = "rms",
             histogram_upper: float = 3.0, keep_largest: bool = False,
             min_component: float = MIN_COMPONENT, threads: int | None = 1,
             keep_eigenvectors: bool = True, smoothing: float = SMOOTHING0,
             texture_scale: float = TEXTURE_SCALE) -> Description:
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
        Implementation of the operator and gradient stages.
    operator : {"cotangent", "belkin"}
        ``"cotangent"`` (default): cotangent stiffness with lumped mass, the generalised problem
        ``(K + M diag(V)) phi = lambda M phi``. ``"belkin"``: the paper's Gaussian one-ring
        operator (standard problem), to reproduce it; see :mod:`~o3d_schrodinger.operators`.
    signature : {"spectrum", "histogram", "both"}
        ``"spectrum"`` (default): the area-normalised, reweighted eigenvalues of the
        Schrodinger operator (:func:`~o3d_schrodinger.signatures.spectrum_signature`), compared
        by Euclidean distance; ``"histogram"``: the paper's histogram of diffusion distances,
        compared by EMD; ``"both"``: the two concatenated (histogram first). The spectrum
        retrieved at least as well as the histogram on every fair benchmark (README).
    bandwidth : {"robust", "paper"} or float
        Gaussian bandwidth of ``operator="belkin"``, see
        :func:`~o3d_schrodinger.operators.bandwidth`; ignored by the cotangent operator.
    t0, alpha0, beta0 : float, optional
        Dimensionless time, potential strength and gradient scale (module docstring).
    histogram : {"rms", "max"}
        Binning rule, see :mod:`~o3d_schrodinger.signatures`.
    keep_largest : bool
        Keep only the largest connected component.
    min_component : float
        Drop connected components smaller than this fraction of the total area (floating
        fragments of a scan), with one repair warning; 0 keeps every component.
    smoothing : float
        Dimensionless heat-diffusion time, in squared texture lengths, that denoises the
        intensity before its gradient, see :mod:`~o3d_schrodinger.smoothing`; 0 turns it off.
    texture_scale : float
        The texture length ``ell = max(texture_scale * sqrt(area), median edge)`` over which
        colours are smoothed and with which ``beta = beta0 * ell``
        (:func:`~o3d_schrodinger.smoothing.texture_length`); 0 gives the median edge.

    Returns
    -------
    Description

    Notes
    -----
    An ``open3d.geometry.PointCloud``, or a file that holds points and no faces, goes to
    :func:`~o3d_schrodinger.pointcloud.describe_points` with the same options.
    """
    from .pointcloud import describe_points, is_point_cloud

    _check_choice("operator", operator, OPERATORS)
    _check_choice("signature", signature, SIGNATURES)
    from .checks import check_bandwidth, check_histogram_upper  # checked before any work
    bandwidth, histogram_upper = check_bandwidth(bandwidth), check_histogram_upper(histogram_upper)
    if is_point_cloud(mesh):
        return describe_points(
            mesh, potential=potential, k=k, samples=samples, bins=bins, backend=backend,
            operator=operator, signature=signature, bandwidth=bandwidth, t0=t0, alpha0=alpha0,
            beta0=beta0, histogram=histogram, histogram_upper=histogram_upper,
            keep_largest=keep_largest, min_component=min_component, threads=threads,
            keep_eigenvectors=keep_eigenvectors, smoothing=smoothing, texture_scale=texture_scale)
    clock = StageClock()
    timings, lap = clock.timings, clock.lap

    t0, alpha0, beta0 = resolve_parameters(potential=potential, t0=t0, alpha0=alpha0, beta0=beta0)
    for name, val in (("k", k), ("samples", samples), ("bins", bins)):
        if not isinstance(val, (int, np.integer)) or isinstance(val, bool) or val < 1:
            raise ValueError(f"{name} must be a positive integer, got {val!r}")
    md = as_mesh(mesh, need_colors=potential != "none", min_vertices=k + 2, keep_largest=keep_largest,
                 min_component=check_fraction("min_component", min_component))
    which = resolve_backend(backend)
    lap("mesh")
    v, tri = md.vertices, md.triangles
    topo = build_topology(tri, md.n)
    lengths = edge_lengths(v, tri)
    h = float(np.median(lengths))
    area = float(triangle_areas(v, tri).sum())
    lap("topology")
    L, mass, s = triangle_operator(v, tri, operator=operator, bandwidth=bandwidth, backend=which,
                                   topology=topo, lengths=lengths)
    kappa = diffusivity(L, v, mass)
    if not (kappa > 0 and math.isfinite(kappa)):
        raise SpectrumError(
            f"{md.source}: the operator is zero everywhere (all Gaussian weights underflow); "
            "use bandwidth='robust'")
    unit = kappa / area
    vertex_area = mass if mass is not None else lumped_areas(v, tri, md.n)
    op_components = _numerical_components(L, topo.diag_pos)
    lap("operator")
    # gradient stage: the intensity, denoised by a short heat diffusion with L (smoothing.py)
    intensity = md.intensity if md.colors is not None else np.zeros(md.n)
    ell = texture_length(area, h, texture_scale)
    tau = smoothing_time(smoothing, kappa=kappa, length=ell)
    if potential in ("log-gradient", "gradient"):
        grad = vertex_gradient_norm(v, tri, heat_smooth(L, intensity, tau, mass=mass),
                                    backend=which, topology=topo)
    else:
        grad = np.zeros(md.n)
    lap("gradient")
    base = {"operator": operator, "bandwidth": s,
            "bandwidth_rule": (bandwidth if isinstance(bandwidth, str) else "explicit")
            if operator == "belkin" else None,
            "diffusivity": kappa, "area": area, "median_edge": h, "n_vertices": md.n,
            "n_triangles": int(len(tri)), "n_input_vertices": md.n_input_vertices,
            "mesh_components": int(md.components), "operator_components": int(op_components),
            "repairs": list(md.repairs), "source": md.source,
            "intensity_rule": "BT.601 luma 0.299 r + 0.587 g + 0.114 b", "backend": which,
            "smoothing": float(smoothing), "smoothing_tau": tau,
            "texture_scale": float(texture_scale), "texture_length": ell,
            "min_component": float(min_component),
            "defects": dict(md.defects or {})}
    return signature_from_operator(
        L, v, intensity, grad, mass=mass, vertex_area=vertex_area, unit=unit, length=ell,
        potential=potential, k=k, samples=samples, bins=bins, signature=signature, t0=t0,
        alpha0=alpha0, beta0=beta0, histogram=histogram, histogram_upper=histogram_upper,
        threads=threads, keep_eigenvectors=keep_eigenvectors, base_params=base, timings=timings,
        mesh=md, components=md.components)


def triangle_operator(vertices, triangles, *, operator="cotangent", bandwidth="robust",
                      backend="auto", topology=None, lengths=None):
    """The operator of a triangulated surface: ``(L, mass, s)``.

    ``operator="cotangent"``: the stiffness ``K``, its lumped mass and ``s = None``;
    ``"belkin"``: the one-ring ``-Delta_s``, ``None`` (no mass: a standard eigenproblem) and the
    bandwidth ``s`` of the rule ``bandwidth``.
    """
    _check_choice("operator", operator, OPERATORS)
    if operator == "cotangent":
        K, mass = cotangent_laplacian(vertices, triangles, backend=backend, topology=topology)
        return K, mass, None
    s = bandwidth_of(vertices, triangles, bandwidth, lengths=lengths)
    return laplacian(vertices, triangles, s, backend=backend, topology=topology), None, s


def lumped_areas(vertices, triangles, n: int) -> np.ndarray:
    """``(n,)`` area each vertex stands for: a third of each incident triangle's area."""
    a = triangle_areas(vertices, triangles) / 3.0
    t = np.asarray(triangles, dtype=np.int64)
    return np.bincount(t.reshape(-1), weights=np.repeat(a, 3), minlength=n)


#: Shift of the shift-invert solve below ``min(V)``, in eigenvalue units (``lambda_2`` of a
#: closed surface is 0.2-30 units): far enough to keep the factorisation regular, near enough
#: to separate the lowest modes well.
SHIFT_UNITS = 0.1


def signature_from_operator(L, points, intensity, gradient, *, unit: float, length: float,
                            potential: str, k: int, samples: int, bins: int, t0: float,
                            alpha0: float, beta0: float, mass=None, vertex_area=None,
                            signature: str = "histogram", histogram: str = "rms",
                            histogram_upper: float = 3.0, threads: int | None = 1,
                            keep_eigenvectors: bool = True, base_params: dict | None = None,
                            timings: dict | None = None, mesh=None, components: int = 1) -> Description:
    """The stages after the operator, shared by meshes and point clouds.

    Parameters
    ----------
    L : (n, n) sparse, symmetric positive semi-definite
        ``K`` of a weak-form discretisation (with ``mass``) or a pointwise ``-Delta``.
    points : (n, 3) positions, for farthest-point sampling
    intensity, gradient : (n,) texture and its gradient norm (1 / length)
    unit : float
        Eigenvalue unit ``kappa / area`` of ``L`` (1 / squared length).
    length : float
        The texture length (:func:`~o3d_schrodinger.smoothing.texture_length`):
        ``beta = beta0 * length``.
    mass : (n,) array_like, optional
        Lumped mass of ``L``: the problem is then ``(L + M diag(V)) phi = lambda M phi``.
    vertex_area : (n,) array_like, optional
        The area each vertex stands for, weighting the histogram and the RMS scale (``mass``
        when omitted; equal weights when both are).
    signature : {"histogram", "spectrum", "both"}
    """
    import warnings

    import scipy.sparse as sp

    _check_choice("signature", signature, SIGNATURES)
    clock = StageClock(timings)
    timings, lap = clock.timings, clock.lap

    alpha = alpha0 * unit
    beta = beta0 * length
    V = potential_of(potential, gradient=gradient, intensity=intensity, alpha=alpha, beta=beta)
    weight = vertex_area if vertex_area is not None else mass
    if mass is None:
        S = (sp.csr_matrix(L) + sp.diags(V, format="csr")).tocsr() if np.any(V) else sp.csr_matrix(L)
        shift = None
    else:
        mass = np.asarray(mass, dtype=np.float64)
        S = (sp.csr_matrix(L) + sp.diags(mass * V, format="csr")).tocsr() if np.any(V) else sp.csr_matrix(L)
        shift = float(V.min()) - SHIFT_UNITS * unit
    lap("potential")
    vals, vecs = eigenpairs(S, k, mass=mass, shift=shift, threads=threads)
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
    area = float((base_params or {}).get("area", np.sum(weight) if weight is not None else 1.0))
    parts = []
    info = None
    src = farthest_point_sampling(points, samples)
    if signature in ("histogram", "both"):
        D = diffusion_distances(vals, vecs, src, t)
        lap("distances")
        scale = rms_distance(vals, vecs, t, weights=weight)
        cells = source_areas(points, src, weight) if weight is not None else None
        hist, info = distance_histogram(D, bins=bins, rule=histogram, scale=scale,
                                        upper=histogram_upper, weights=weight, source_weights=cells)
        parts.append(hist)
        lap("histogram")
    if signature in ("spectrum", "both"):
        parts.append(spectrum_signature(vals, area / kappa_of(base_params)))
    params = dict(base_params or {})
    params.update({
        "potential": potential, "k": int(k), "samples": int(len(src)), "bins": int(bins),
        "signature": signature,
        "alpha": alpha, "beta": beta, "t": t, "alpha0": alpha0, "beta0": beta0, "t0": t0,
        "eigenvalue_unit": unit, "histogram": info.as_dict() if info is not None else None,
        "near_zero_eigenvalues": near_zero, "generalized": mass is not None,
        "ground_distance": "|i - j| in bins" if info is not None else None,
    })
    return Description(signature=np.concatenate(parts), eigenvalues=vals,
                       eigenvectors=vecs if keep_eigenvectors else None,
                       samples=src, potential=V, intensity=np.asarray(intensity, dtype=np.float64),
                       gradient=np.asarray(gradient, dtype=np.float64), params=params, timings=timings,
                       mesh=mesh)


def kappa_of(base_params) -> float:
    """The operator's diffusivity recorded in ``base_params`` (1 when absent)."""
    return float((base_params or {}).get("diffusivity", 1.0))


def _numerical_components(L, diag_pos, rel=1e-12):
    """Components of the graph of off-diagonal weights above ``rel`` times the largest."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    W = L.copy()
    W.data = np.abs(W.data)  # cotangent weights of obtuse triangles are negative: still edges
    W.data[diag_pos] = 0.0
    top = W.data.max() if W.nnz else 0.0
    W.data[W.data <= rel * top] = 0.0
    W.eliminate_zeros()
    return connected_components(sp.csr_matrix(W), directed=False)[0]
