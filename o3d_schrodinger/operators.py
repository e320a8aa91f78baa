"""Belkin's one-ring Laplacian, the texture gradient norm, potentials, and ``S = -Delta_s + diag(V)``.

Two implementations of each heavy stage sit side by side: the OpenCL kernels in ``kernels/``
(the default) and a NumPy reference that sums the same terms in the same order.

References
----------
R. Iglesias, R. Kimmel, "Schrodinger Diffusion for Shape Analysis with Texture", ECCV 2012
workshops. M. Belkin, J. Sun, Y. Wang, "Discrete Laplace operator on meshed surfaces", SoCG 2008.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from .opencl import get_context, get_kernel, resolve_backend
from .topology import Topology, build_topology

__all__ = [
    "POTENTIALS", "BANDWIDTH_RULES", "edge_lengths", "bandwidth", "triangle_areas",
    "laplacian", "schrodinger_operator", "vertex_gradient_norm", "potential",
    "diffusivity", "natural_scale",
]

POTENTIALS = ("none", "log-gradient", "gradient", "intensity", "log-intensity")
BANDWIDTH_RULES = ("robust", "paper")
#: Largest exponent |v_i - w|^2 / (4 s) the ``robust`` rule allows on any edge: the Gaussian may
#: reweight an edge by e^-4 ~ 2 % at most, never cut the operator apart.
MAX_EXPONENT = 4.0


def edge_lengths(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Lengths of the unique undirected edges."""
    tri = np.asarray(triangles, dtype=np.int64)
    n = len(vertices)
    a, b = tri.reshape(-1), tri[:, [1, 2, 0]].reshape(-1)
    # one packed key per edge (lexicographic order of (min, max)), much faster than unique(axis=0)
    key = np.unique(np.minimum(a, b) * n + np.maximum(a, b))
    i = key // n
    return np.linalg.norm(vertices[i] - vertices[key - i * n], axis=1)


def bandwidth(vertices: np.ndarray, triangles: np.ndarray, rule="robust", *,
              lengths: np.ndarray | None = None) -> float:
    """The Gaussian bandwidth ``s`` of the one-ring Laplacian (units of length squared).

    Parameters
    ----------
    rule : {"robust", "paper"} or float
        ``"paper"``: ``s = h / 5`` with ``h`` the median edge length, as in Iglesias & Kimmel.
        It is not scale-aware (``s`` is a length where the exponent needs a squared length) and on
        real meshes the weights of long edges vanish, so the operator falls apart.
        ``"robust"`` (default): ``s = max(h^2, l_max^2 / 16)``: the median edge keeps a Gaussian
        factor of at least ``exp(-1/4)`` and no edge one below ``exp(-4)`` (2 %), so long edges
        are down-weighted but never cut, and ``s`` scales with the square of the mesh size.
        A float is used as given.
    lengths : array_like, optional
        The unique edges' lengths (:func:`edge_lengths`), when the caller has them already.
    """
    if isinstance(rule, (int, float)) and not isinstance(rule, bool):
        s = float(rule)
        if not (s > 0 and math.isfinite(s)):
            raise ValueError(f"bandwidth must be a positive finite number, got {rule!r}")
        return s
    if lengths is None:
        lengths = edge_lengths(vertices, triangles)
    h = float(np.median(lengths))
    if rule == "paper":
        return h / 5.0
    if rule == "robust":
        return max(h * h, float(lengths.max()) ** 2 / (4.0 * MAX_EXPONENT))
    raise ValueError(f"bandwidth rule must be one of {BANDWIDTH_RULES} or a number, got {rule!r}")


# --------------------------------------------------------------------------- NumPy reference
def triangle_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Areas of the ``(m, 3)`` triangles."""
    v = vertices
    t = np.asarray(triangles)
    e1 = v[t[:, 1]] - v[t[:, 0]]
    e2 = v[t[:, 2]] - v[t[:, 0]]
    return 0.5 * np.sqrt(np.sum(np.cross(e1, e2) ** 2, axis=1))


def _laplacian_data_numpy(vertices, triangles, topo: Topology, s, potential):
    areas = triangle_areas(vertices, triangles)
    tri_of = topo.entry_tris.astype(np.int64)
    valid = tri_of >= 0
    contrib = np.where(valid, areas[np.where(valid, tri_of, 0)], 0.0)
    # sequential sums per entry, in the order of entry_tris (the kernel's order)
    area = np.add.reduceat(contrib, topo.entry_ptr[:-1])
    rows = np.repeat(np.arange(topo.n), np.diff(topo.indptr))
    cols = topo.indices.astype(np.int64)
    d = vertices[cols] - vertices[rows]
    d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
    w = area * (1.0 / (4.0 * math.pi * s * s) / 3.0) * np.exp(-d2 * (1.0 / (4.0 * s)))
    w[topo.diag_pos] = 0.0
    data = -w
    data[topo.diag_pos] = np.add.reduceat(w, topo.indptr[:-1]) + potential
    return data


def _triangle_gradient_numpy(vertices, triangles, intensity):
    """Per-triangle gradient norm at the first corner (the kernel's formula); -1 when invalid."""
    tri = np.asarray(triangles, dtype=np.int64)
    v, u, w = tri[:, 0], tri[:, 1], tri[:, 2]
    eu = vertices[u] - vertices[v]
    ew = vertices[w] - vertices[v]
    lu = np.sqrt(eu[:, 0] * eu[:, 0] + eu[:, 1] * eu[:, 1] + eu[:, 2] * eu[:, 2])
    lw = np.sqrt(ew[:, 0] * ew[:, 0] + ew[:, 1] * ew[:, 1] + ew[:, 2] * ew[:, 2])
    with np.errstate(divide="ignore", invalid="ignore"):
        ru = eu / lu[:, None]
        rw = ew / lw[:, None]
        c = ru[:, 0] * rw[:, 0] + ru[:, 1] * rw[:, 1] + ru[:, 2] * rw[:, 2]
        cr = np.cross(ru, rw)
        s2 = cr[:, 0] * cr[:, 0] + cr[:, 1] * cr[:, 1] + cr[:, 2] * cr[:, 2]
        g1 = (intensity[u] - intensity[v]) / lu
        g2 = (intensity[w] - intensity[v]) / lw
        q = (g1 * g1 - 2.0 * c * g1 * g2 + g2 * g2) / s2
    ok = (lu > 0) & (lw > 0) & (s2 > 0)
    return np.where(ok, np.sqrt(np.maximum(np.where(ok, q, 0.0), 0.0)), -1.0)


def _vertex_gradient_numpy(vertices, triangles, intensity, topo: Topology):
    norm = _triangle_gradient_numpy(vertices, triangles, intensity)
    out = np.zeros(topo.n)
    if norm.size == 0:
        return out
    g = norm[topo.vt_tri]
    ok = g >= 0
    starts = topo.vt_ptr[:-1]
    # sequential sums in the kernel's order; reduceat repeats a value for empty groups
    counts = np.add.reduceat(ok.astype(np.int64), starts)
    sums = np.add.reduceat(np.where(ok, g, 0.0), starts)
    empty = np.diff(topo.vt_ptr) == 0
    counts = np.where(empty, 0, counts)
    sums = np.where(empty, 0.0, sums)
    return np.where(counts > 0, sums / np.maximum(counts, 1), 0.0)


# --------------------------------------------------------------------------- OpenCL
def _buffers(ctx, **arrays):
    """Read-only device copies of host arrays."""
    import pyopencl as cl

    mf = cl.mem_flags
    return {k: cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a)
            for k, a in arrays.items()}


def _topology_buffers(ctx, topo: Topology, triangles):
    """Device copies of the (read-only) topology tables, made once per topology and context."""
    cache = topo.device.get(id(ctx))
    if cache is None or cache[0] is not ctx:
        tri = topo.triangles if topo.triangles is not None else triangles
        bufs = _buffers(ctx, t=np.ascontiguousarray(tri, dtype=np.int32), indptr=topo.indptr,
                        indices=topo.indices, eptr=topo.entry_ptr, etri=topo.entry_tris,
                        vt_ptr=topo.vt_ptr, vt_tri=topo.vt_tri)
        topo.device.clear()  # one context at a time (opencl.reset() makes a new one)
        cache = topo.device[id(ctx)] = (ctx, bufs)
    return cache[1]


def _output(ctx, n_items):
    """A host array and a device buffer over it (zero-copy on CPU devices)."""
    import pyopencl as cl

    host = np.empty(max(n_items, 1), dtype=np.float64)
    buf = cl.Buffer(ctx, cl.mem_flags.WRITE_ONLY | cl.mem_flags.USE_HOST_PTR, hostbuf=host)
    return host, buf


def _read_back(queue, host, buf, n_items):
    import pyopencl as cl

    cl.enqueue_copy(queue, host, buf)  # synchronises USE_HOST_PTR memory with the host
    return host[:n_items]


def _laplacian_data_opencl(vertices, triangles, topo: Topology, s, potential):
    import pyopencl as cl

    ctx, queue = get_context()
    n, m = topo.n, len(triangles)
    tb = _topology_buffers(ctx, topo, triangles)
    b = _buffers(ctx, v=np.ascontiguousarray(vertices, dtype=np.float64),
                 pot=np.ascontiguousarray(potential, dtype=np.float64))
    areas = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, size=8 * max(m, 1))
    data, out = _output(ctx, topo.nnz)
    if m:
        get_kernel("laplacian", "triangle_areas")(queue, (m,), None, b["v"], tb["t"], np.int32(m),
                                                  areas)
    get_kernel("laplacian", "laplacian_rows")(
        queue, (n,), None, b["v"], areas, tb["indptr"], tb["indices"], tb["eptr"], tb["etri"],
        b["pot"], np.int32(n), np.float64(1.0 / (4.0 * s)),
        np.float64(1.0 / (4.0 * math.pi * s * s) / 3.0), out)
    return _read_back(queue, data, out, topo.nnz)


def _vertex_gradient_opencl(vertices, triangles, intensity, topo: Topology):
    import pyopencl as cl

    ctx, queue = get_context()
    n, m = topo.n, len(triangles)
    tb = _topology_buffers(ctx, topo, triangles)
    b = _buffers(ctx, v=np.ascontiguousarray(vertices, dtype=np.float64),
                 i=np.ascontiguousarray(intensity, dtype=np.float64))
    tri_norm = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, size=8 * max(m, 1))
    out_host, out = _output(ctx, n)
    get_kernel("gradient", "triangle_gradient_norm")(
        queue, (max(m, 1),), None, b["v"], tb["t"], b["i"], np.int32(m), tri_norm)
    get_kernel("gradient", "vertex_mean_norm")(
        queue, (n,), None, tb["vt_ptr"], tb["vt_tri"], tri_norm, np.int32(n), out)
    return _read_back(queue, out_host, out, n)


# --------------------------------------------------------------------------- public stages
def _prepare(vertices, triangles, topology):
    """Arrays ready for the kernels. Raw arrays are checked (shapes, dtypes, index range,
    finiteness: clear errors); a caller passing a ``Topology`` has built it from arrays that
    were checked already (as :func:`~o3d_schrodinger.describe` does), so the O(n) checks are not
    repeated on that hot path, only the sizes are compared."""
    if topology is None:
        from .mesh import validate_arrays

        vertices, triangles = validate_arrays(vertices, triangles)
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    t = np.ascontiguousarray(triangles, dtype=np.int32)
    if topology is None:
        return v, t, build_topology(t, len(v))
    if v.ndim != 2 or v.shape != (topology.n, 3) or t.ndim != 2 or t.shape[1] != 3:
        raise ValueError(f"vertices {v.shape} and triangles {t.shape} do not match the topology "
                         f"of {topology.n} vertices")
    return v, t, topology


def schrodinger_operator(vertices, triangles, s, potential=None, *, backend="auto",
                         topology: Topology | None = None) -> sp.csr_matrix:
    """``S = -Delta_s + diag(V)`` as a symmetric CSR matrix.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    s : float
        Gaussian bandwidth (squared length), see :func:`bandwidth`.
    potential : (n,) array_like of float, optional
        ``V >= 0``; zero (plain heat diffusion) when omitted.
    backend : {"auto", "opencl", "numpy"}

    Returns
    -------
    scipy.sparse.csr_matrix
        Off-diagonal ``S_ij = -1/(4 pi s^2) sum_{tau ∋ i,j} A(tau)/3 exp(-|v_i - v_j|^2/(4 s))``,
        diagonal ``S_ii = -sum_j S_ij + V_i``. Symmetric, rows of ``S - diag(V)`` sum to zero.
    """
    v, t, topo = _prepare(vertices, triangles, topology)
    pot = np.zeros(len(v)) if potential is None else np.ascontiguousarray(potential, dtype=np.float64)
    which = resolve_backend(backend)
    fn = _laplacian_data_opencl if which == "opencl" else _laplacian_data_numpy
    data = fn(v, t, topo, float(s), pot)
    return sp.csr_matrix((data, topo.indices, topo.indptr), shape=(topo.n, topo.n))


def laplacian(vertices, triangles, s, *, backend="auto", topology=None) -> sp.csr_matrix:
    """The positive semi-definite ``L = -Delta_s`` (``S`` with ``V = 0``)."""
    return schrodinger_operator(vertices, triangles, s, None, backend=backend, topology=topology)


def vertex_gradient_norm(vertices, triangles, intensity, *, backend="auto", topology=None):
    """Per-vertex texture gradient norm ``|grad I|``: the paper's per-triangle formula
    ``g^T (P P^T)^{-1} g``, averaged (plain mean) over the vertex's one-ring.

    The formula is the norm of the gradient of the linear interpolant of ``I`` on the triangle,
    the same at each of its corners, so it is evaluated once per triangle (at its first corner).
    Degenerate triangles (zero edge or zero angle) are skipped; a vertex with no valid triangle
    gets 0. Units: intensity per unit length.
    """
    v, t, topo = _prepare(vertices, triangles, topology)
    inten = np.ascontiguousarray(intensity, dtype=np.float64)
    which = resolve_backend(backend)
    fn = _vertex_gradient_opencl if which == "opencl" else _vertex_gradient_numpy
    return fn(v, t, inten, topo)


def diffusivity(L: sp.spmatrix, vertices: np.ndarray) -> float:
    """Effective diffusivity ``kappa`` of the one-ring operator: ``L ~ kappa * (-Laplace-Beltrami)``.

    Measured from the coordinate functions, whose Dirichlet energy on any surface is twice its
    area: ``kappa = sum_c x_c^T L x_c / (2 n)`` (exact for the sphere's first harmonics).
    Dimensionless and invariant to rigid motions and to uniform scaling.
    """
    x = np.asarray(vertices, dtype=np.float64)
    x = x - x.mean(axis=0)
    energy = float(np.einsum("ij,ij->", x, L @ x))
    return energy / (2.0 * x.shape[0])


def natural_scale(L: sp.spmatrix, vertices, triangles) -> float:
    """Eigenvalue unit ``kappa / area`` (1 / squared length): Weyl's law gives ``lambda_j ~ 4 pi j`` in it."""
    area = float(triangle_areas(np.asarray(vertices, dtype=np.float64), triangles).sum())
    return diffusivity(L, vertices) / area


def potential(name: str, *, gradient=None, intensity=None, alpha: float = 0.0, beta: float = 1.0):
    """The potential ``V >= 0`` named ``name``.

    ``none``: 0; ``log-gradient``: ``alpha log(1 + beta |grad I|)`` (the paper's);
    ``gradient``: ``alpha beta |grad I|``; ``intensity``: ``alpha I``;
    ``log-intensity``: ``alpha log(1 + I)``. ``beta`` turns the gradient (1/length) into a
    dimensionless number so that ``alpha`` has the units of the operator's eigenvalues in
    every case.
    """
    if name not in POTENTIALS:
        raise ValueError(f"potential must be one of {POTENTIALS}, got {name!r}")
    if name == "none":
        n = len(gradient) if gradient is not None else len(intensity)
        return np.zeros(n)
    if not (alpha >= 0 and math.isfinite(alpha)) or not (beta >= 0 and math.isfinite(beta)):
        raise ValueError(f"alpha and beta must be finite and >= 0, got alpha={alpha!r}, beta={beta!r}")
    if name in ("log-gradient", "gradient"):
        g = np.asarray(gradient, dtype=np.float64)
        return alpha * (np.log1p(beta * g) if name == "log-gradient" else beta * g)
    i = np.asarray(intensity, dtype=np.float64)
    return alpha * (i if name == "intensity" else np.log1p(i))
