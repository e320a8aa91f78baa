"""mesh -> operator -> spectrum -> distances -> signature: :func:`describe`.

Defaults, chosen once for every data set and invariant to uniform scaling
-------------------------------------------------------------------------
All three free constants of the method are fixed *dimensionless* numbers times a unit the
mesh itself provides, so scaling a mesh (say by 1000) changes no signature:

* the eigenvalue unit ``lambda_u = kappa / area``: ``kappa`` is the one-ring operator's measured
  diffusivity (:func:`~o3d_schrodinger.operators.diffusivity`), so by Weyl's law
  ``lambda_j ~ 4 pi j lambda_u`` on any surface;
* time ``t = T0 / lambda_u``. ``T0`` is chosen so that the k-th mode, at Weyl's estimate, keeps
  a weight ``exp(-2 lambda_k t) = 1e-3`` for the default ``k = 100``: the k-term expansion is then
  accurate and all k modes are used;
* ``alpha = ALPHA0 * lambda_u``: the potential is measured in the same unit as the spectrum;
  ``ALPHA0 * T0`` is the attenuation ``exp(-V t)`` a walk suffers in a region with
  ``log(1 + beta |grad I|) = 1``;
* ``beta = BETA0 * h`` with ``h`` the median edge length: ``beta |grad I|`` is the intensity
  change across one typical edge.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .diffusion import diffusion_distances, farthest_point_sampling
from .errors import DisconnectedOperatorWarning, SpectrumError
from .mesh import MeshData, as_mesh
from .opencl import resolve_backend
from .operators import (POTENTIALS, bandwidth as bandwidth_of, edge_lengths, laplacian, potential as
                        potential_of, triangle_areas, vertex_gradient_norm, diffusivity)
from .signatures import distance_histogram, rms_distance
from .spectrum import eigenpairs
from .topology import build_topology

__all__ = ["describe", "Description", "DEFAULTS", "resolve_parameters"]

#: Weyl's law estimate lambda_k ~ 4 pi k lambda_u; T0 makes exp(-2 lambda_100 t) = 1e-3.
T0 = math.log(1e3) / (2.0 * 4.0 * math.pi * 100)
ALPHA0 = 2.0 / T0
BETA0 = 1.0

DEFAULTS = dict(potential="log-gradient", k=100, samples=100, bins=120, backend="auto",
                bandwidth="robust", histogram="rms", histogram_upper=3.0, t0=T0, alpha0=ALPHA0,
                beta0=BETA0)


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
             keep_eigenvectors: bool = True) -> Description:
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

    Returns
    -------
    Description
    """
    timings = {}
    clock = time.perf_counter()

    def lap(name):
        nonlocal clock
        now = time.perf_counter()
        timings[name] = timings.get(name, 0.0) + now - clock
        clock = now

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
    s = bandwidth_of(v, tri, bandwidth)
    area = float(triangle_areas(v, tri).sum())
    lap("topology")
    intensity = md.intensity if md.colors is not None else np.zeros(md.n)
    if potential in ("log-gradient", "gradient"):
        grad = vertex_gradient_norm(v, tri, intensity, backend=which, topology=topo)
    else:
        grad = np.zeros(md.n)
    lap("gradient")
    L = laplacian(v, tri, s, backend=which, topology=topo)
    kappa = diffusivity(L, v)
    if not (kappa > 0 and math.isfinite(kappa)):
        raise SpectrumError(
            f"{md.source}: the operator is zero everywhere (all Gaussian weights underflow); "
            "use bandwidth='robust'")
    unit = kappa / area
    alpha = alpha0 * unit
    beta = beta0 * h
    V = potential_of(potential, gradient=grad, intensity=intensity, alpha=alpha, beta=beta)
    S = L.copy()
    S.data[topo.diag_pos] += V
    op_components = _numerical_components(L, topo)
    lap("operator")
    vals, vecs = eigenpairs(S, k, threads=threads)
    lap("eigen")
    t = t0 / unit
    near_zero = int(np.sum((vals - vals[0]) / unit < 1e-3))  # Weyl: lambda_2 / unit is O(10)
    if near_zero > md.components:
        import warnings
        warnings.warn(f"{md.source}: the operator has {near_zero} near-zero eigenvalues but the mesh "
                      f"has {md.components} connected component(s): the Gaussian weights of long "
                      f"edges vanish with bandwidth={bandwidth!r}; use bandwidth='robust'",
                      DisconnectedOperatorWarning, stacklevel=2)
    src = farthest_point_sampling(v, samples)
    D = diffusion_distances(vals, vecs, src, t)
    lap("distances")
    scale = rms_distance(vals, vecs, t)
    hist, info = distance_histogram(D, bins=bins, rule=histogram, scale=scale, upper=histogram_upper)
    lap("histogram")
    params = {
        "potential": potential, "k": int(k), "samples": int(len(src)), "bins": int(bins),
        "backend": which, "bandwidth": s,
        "bandwidth_rule": bandwidth if isinstance(bandwidth, str) else "explicit",
        "alpha": alpha, "beta": beta, "t": t, "alpha0": alpha0, "beta0": beta0, "t0": t0,
        "eigenvalue_unit": unit, "diffusivity": kappa, "area": area, "median_edge": h,
        "histogram": info.as_dict(), "n_vertices": md.n, "n_triangles": int(len(tri)),
        "n_input_vertices": md.n_input_vertices, "mesh_components": int(md.components),
        "operator_components": int(op_components), "near_zero_eigenvalues": near_zero,
        "repairs": list(md.repairs), "source": md.source, "ground_distance": "|i - j| in bins",
        "intensity_rule": "BT.601 luma 0.299 r + 0.587 g + 0.114 b",
    }
    return Description(signature=hist, eigenvalues=vals, eigenvectors=vecs if keep_eigenvectors else None,
                       samples=src, potential=V, intensity=intensity, gradient=grad, params=params,
                       timings=timings, mesh=md)


def _numerical_components(L, topo, rel=1e-12):
    """Components of the graph of off-diagonal weights above ``rel`` times the largest."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    W = L.copy()
    W.data = -W.data
    W.data[topo.diag_pos] = 0.0
    top = W.data.max() if W.nnz else 0.0
    W.data[W.data <= rel * top] = 0.0
    W.eliminate_zeros()
    return connected_components(sp.csr_matrix(W), directed=False)[0]
