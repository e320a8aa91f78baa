"""The texture gradient norm ``|grad I|`` per vertex: the gradient of the piecewise-linear
intensity on each triangle, averaged over each vertex's one-ring by area (``kernels/gradient.cl``
and its NumPy twin)."""

from __future__ import annotations

import numpy as np

from o3d_schrodinger.discretization.assembly import (output_buffer, prepare_arrays, read_back,
                                                     segment_sums, device_buffers,
                                                     topology_buffers)
from o3d_schrodinger.discretization.opencl import get_context, launch, resolve_backend
from o3d_schrodinger.discretization.topology import Topology

__all__ = ["vertex_gradient_norm"]


def _triangle_gradient_numpy(vertices, triangles, intensity):
    """Per-triangle gradient norm (the kernels' formula; -1 when invalid) and the triangle's
    area (0 when invalid)."""
    tri = np.asarray(triangles, dtype=np.int64)
    v, u, w = tri[:, 0], tri[:, 1], tri[:, 2]
    eu = vertices[u] - vertices[v]
    ew = vertices[w] - vertices[v]
    luu = eu[:, 0] * eu[:, 0] + eu[:, 1] * eu[:, 1] + eu[:, 2] * eu[:, 2]
    lww = ew[:, 0] * ew[:, 0] + ew[:, 1] * ew[:, 1] + ew[:, 2] * ew[:, 2]
    dot = eu[:, 0] * ew[:, 0] + eu[:, 1] * ew[:, 1] + eu[:, 2] * ew[:, 2]
    nx = eu[:, 1] * ew[:, 2] - eu[:, 2] * ew[:, 1]
    ny = eu[:, 2] * ew[:, 0] - eu[:, 0] * ew[:, 2]
    nz = eu[:, 0] * ew[:, 1] - eu[:, 1] * ew[:, 0]
    cross2 = nx * nx + ny * ny + nz * nz
    du = intensity[u] - intensity[v]
    dw = intensity[w] - intensity[v]
    ok = cross2 > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        q = (du * du * lww - 2.0 * du * dw * dot + dw * dw * luu) / cross2
    norm = np.where(ok, np.sqrt(np.maximum(np.where(ok, q, 0.0), 0.0)), -1.0)
    area = np.where(ok, 0.5 * np.sqrt(cross2), 0.0)
    return norm, area


def _vertex_gradient_numpy(vertices, triangles, intensity, topo: Topology):
    norm, area = _triangle_gradient_numpy(vertices, triangles, intensity)
    out = np.zeros(topo.n)
    if norm.size == 0:
        return out
    g = norm[topo.vt_tri]
    a = area[topo.vt_tri]
    ok = g >= 0
    # sequential sums in the kernel's order
    weights = segment_sums(np.where(ok, a, 0.0), topo.vt_ptr)
    sums = segment_sums(np.where(ok, g * a, 0.0), topo.vt_ptr)
    return np.where(weights > 0, sums / np.where(weights > 0, weights, 1.0), 0.0)


def _vertex_gradient_opencl(vertices, triangles, intensity, topo: Topology):
    import pyopencl as cl

    ctx, queue = get_context()
    n, m = topo.n, len(triangles)
    tb = topology_buffers(ctx, topo, triangles)
    b = device_buffers(ctx, v=np.ascontiguousarray(vertices, dtype=np.float64),
                 i=np.ascontiguousarray(intensity, dtype=np.float64))
    tri_norm = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, size=8 * max(m, 1))
    tri_area = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, size=8 * max(m, 1))
    out_host, out = output_buffer(ctx, n)
    launch("gradient", "triangle_gradient_norm", queue, (max(m, 1),), None, b["v"], tb["t"], b["i"], np.int32(m), tri_norm, tri_area)
    launch("gradient", "vertex_mean_norm", queue, (n,), None, tb["vt_ptr"], tb["vt_tri"], tri_norm, tri_area, np.int32(n), out)
    return read_back(queue, out_host, out, n)


def vertex_gradient_norm(vertices, triangles, intensity, *, backend="auto", topology=None):
    """Per-vertex texture gradient norm ``|grad I|``: the paper's per-triangle formula
    ``g^T (P P^T)^{-1} g``, averaged (plain mean) over the vertex's one-ring.

    The formula is the norm of the gradient of the linear interpolant of ``I`` on the triangle,
    the same at each of its corners, so it is evaluated once per triangle (at its first corner).
    Degenerate triangles (zero edge or zero angle) are skipped; a vertex with no valid triangle
    gets 0. Units: intensity per unit length.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    intensity : (n,) array_like of float
        The per-vertex intensity ``I``.
    backend : {"auto", "opencl", "numpy"}
    topology : Topology, optional
        The CSR pattern, when the caller has built it from checked arrays.

    Returns
    -------
    (n,) float64
        ``|grad I|`` per vertex, >= 0.

    Raises
    ------
    InvalidMeshError
        Arrays that fail :func:`~o3d_schrodinger.io.checks.validate_arrays` (without ``topology``).
    ValueError
        An unknown ``backend``, or arrays that do not match ``topology``.
    OpenCLUnavailableError
        ``backend="opencl"`` and no usable device.
    """
    v, t, topo = prepare_arrays(vertices, triangles, topology)
    inten = np.ascontiguousarray(intensity, dtype=np.float64)
    which = resolve_backend(backend)
    fn = _vertex_gradient_opencl if which == "opencl" else _vertex_gradient_numpy
    return fn(v, t, inten, topo)
