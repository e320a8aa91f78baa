"""The paper's Gaussian one-ring operator ``Delta_s`` (Belkin, Sun & Wang) and its bandwidth
``s`` (``kernels/laplacian.cl`` and its NumPy twin); its eigenvalues are put in a surface's units
by :func:`~o3d_schrodinger.discretization.measures.diffusivity`.

A standard eigenproblem (no mass), kept to reproduce Iglesias & Kimmel; it is not a consistent
discretisation on irregular meshes (its spectrum follows the triangle sizes).

Bandwidth rule of the Gaussian operators
----------------------------------------
:func:`gaussian_bandwidth` is the one rule of the ``bandwidth`` option for meshes and point
clouds: ``"robust"`` is ``s = max(h^2, l^2 / (4 MAX_EXPONENT))`` with ``h`` the
discretisation's spacing (a mesh's median edge, a point cloud's median spacing) and ``l`` the
longest edge whose weight ``exp(-l^2 / (4 s))`` must stay above ``exp(-MAX_EXPONENT)`` (a
mesh's longest edge; a point cloud floors no edge, so there ``s = h^2``); ``"paper"`` is
``s = h / 5`` (Iglesias & Kimmel's rule, not scale-aware); a number is used as given.

References
----------
R. Iglesias, R. Kimmel, "Schrodinger Diffusion for Shape Analysis with Texture", ECCV 2012
workshops. M. Belkin, J. Sun, Y. Wang, "Discrete Laplace operator on meshed surfaces", SoCG 2008.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
import scipy.sparse as sp

from o3d_schrodinger.discretization.assembly import (output_buffer, prepare_arrays, read_back,
                                                     segment_sums, device_buffers,
                                                     topology_buffers)
from o3d_schrodinger.discretization.opencl import get_context, launch, resolve_backend
from o3d_schrodinger.discretization.measures import edge_lengths, triangle_areas
from o3d_schrodinger.discretization.topology import Topology

__all__ = ["BANDWIDTH_RULES", "MAX_EXPONENT", "gaussian_bandwidth", "bandwidth", "portable_exp",
           "laplacian", "schrodinger_operator"]


BANDWIDTH_RULES = ("robust", "paper")


#: Largest exponent ``|v_i - w|^2 / (4 s)`` the ``robust`` rule allows on any edge: the Gaussian may
#: reweight an edge by e^-4 ~ 2 % at most, never cut the operator apart.
MAX_EXPONENT = 4.0


def bandwidth(vertices: np.ndarray, triangles: np.ndarray, rule="robust", *,
              lengths: np.ndarray | None = None) -> float:
    """The Gaussian bandwidth ``s`` of the one-ring Laplacian (units of length squared).

    Parameters
    ----------
    vertices : (n, 3) ndarray of float
    triangles : (m, 3) array_like of int
    rule : {"robust", "paper"} or float
        ``"paper"``: ``s = h / 5`` with ``h`` the median edge length, as in Iglesias & Kimmel.
        It is not scale-aware (``s`` is a length where the exponent needs a squared length) and on
        real meshes the weights of long edges vanish, so the operator falls apart.
        ``"robust"`` (default): ``s = max(h^2, l_max^2 / 16)``: the median edge keeps a Gaussian
        factor of at least ``exp(-1/4)`` and no edge one below ``exp(-4)`` (2 %), so long edges
        are down-weighted but never cut, and ``s`` scales with the square of the mesh size.
        A float is used as given.
    lengths : (e,) ndarray of float, optional
        The unique edges' lengths (:func:`edge_lengths`), when the caller has them already.

    Returns
    -------
    float
        ``s``, a squared length (for ``"paper"``, a length; see above).

    Raises
    ------
    ValueError
        An unknown rule, or a number that is not positive and finite.
    """
    if rule in BANDWIDTH_RULES:
        if lengths is None:
            lengths = edge_lengths(vertices, triangles)
        return gaussian_bandwidth(rule, float(np.median(lengths)), float(lengths.max()))
    return gaussian_bandwidth(rule, 0.0)        # a number, used as given (or the error)


def gaussian_bandwidth(rule, spacing: float, longest: float = 0.0) -> float:
    """The bandwidth ``s`` of a Gaussian operator (a squared length), by the module's rule.

    Parameters
    ----------
    rule : {"robust", "paper"} or float
    spacing : float
        ``h``: the median edge of a mesh, the median spacing of a point cloud.
    longest : float
        ``l``: the longest edge whose Gaussian weight ``"robust"`` keeps above
        ``exp(-MAX_EXPONENT)`` (0: none).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        An unknown rule, or a number that is not positive and finite.

    Examples
    --------
    >>> gaussian_bandwidth("robust", 0.5), gaussian_bandwidth("paper", 0.5)
    (0.25, 0.1)
    >>> gaussian_bandwidth("robust", 0.5, longest=4.0)
    1.0
    """
    if isinstance(rule, numbers.Real) and not isinstance(rule, bool):
        s = float(rule)
        if not (s > 0 and math.isfinite(s)):
            raise ValueError(f"bandwidth must be a positive finite number, got {rule!r}")
        return s
    if rule == "robust":
        return max(spacing * spacing, longest ** 2 / (4.0 * MAX_EXPONENT))
    if rule == "paper":
        return spacing / 5.0
    raise ValueError(f"bandwidth rule must be one of {BANDWIDTH_RULES} or a number, got {rule!r}")


#: Taylor coefficients 1 / j! of :func:`portable_exp` (kernels/laplacian.cl holds the same).
_EXP_COEFFS = tuple(1.0 / math.factorial(j) for j in range(14))


def portable_exp(x: np.ndarray) -> np.ndarray:
    """``exp(x)`` for ``x <= 0`` by the same IEEE operations as the OpenCL kernel's.

    Parameters
    ----------
    x : (p,) float64, ``<= 0``

    Returns
    -------
    (p,) float64
        ``exp(x)`` to about one ulp (0 below -708, where it is subnormal); bit for bit the
        kernel's ``portable_exp``, which libm's and the device's ``exp`` are not.
    """
    x = np.asarray(x, dtype=np.float64)
    inside = x >= -708.0
    xs = np.where(inside, x, 0.0)  # the rest gives 0 (and no invalid operations on -inf)
    k = np.rint(xs * 1.4426950408889634)
    r = (xs - k * 6.93147180369123816490e-01) - k * 1.90821492927058770002e-10
    p = np.full_like(xs, _EXP_COEFFS[13])
    for c in _EXP_COEFFS[12::-1]:
        p = p * r + c
    return np.where(inside, np.ldexp(p, k.astype(np.int64)), 0.0)


def _laplacian_data_numpy(vertices, triangles, topo: Topology, s, potential):
    areas = triangle_areas(vertices, triangles)
    tri_of = topo.entry_tris.astype(np.int64)
    valid = tri_of >= 0
    contrib = np.where(valid, areas[np.where(valid, tri_of, 0)], 0.0)
    # sequential sums per entry, in the order of entry_tris (the kernel's order)
    area = segment_sums(contrib, topo.entry_ptr)
    rows = np.repeat(np.arange(topo.n), np.diff(topo.indptr))
    cols = topo.indices.astype(np.int64)
    d = vertices[cols] - vertices[rows]
    d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
    w = area * (1.0 / (4.0 * math.pi * s * s) / 3.0) * portable_exp(-d2 * (1.0 / (4.0 * s)))
    w[topo.diag_pos] = 0.0
    data = -w
    data[topo.diag_pos] = segment_sums(w, topo.indptr) + potential
    return data


def _laplacian_data_opencl(vertices, triangles, topo: Topology, s, potential):
    import pyopencl as cl

    ctx, queue = get_context()
    n, m = topo.n, len(triangles)
    tb = topology_buffers(ctx, topo, triangles)
    b = device_buffers(ctx, in_place=True, v=np.ascontiguousarray(vertices, dtype=np.float64),
                 pot=np.ascontiguousarray(potential, dtype=np.float64))
    areas = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, size=8 * max(m, 1))
    data, out = output_buffer(ctx, topo.nnz)
    if m:
        launch("laplacian", "triangle_areas", queue, (m,), None, b["v"], tb["t"], np.int32(m),
               areas)
    weights = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, size=8 * max(3 * m, 1))
    launch("laplacian", "belkin_edges", queue, (n,), None, b["v"], areas, tb["indptr"],
           tb["indices"], tb["diag_pos"], tb["eptr"], tb["etri"], tb["ecorner"], np.int32(n),
           np.float64(1.0 / (4.0 * s)), np.float64(1.0 / (4.0 * math.pi * s * s) / 3.0), weights)
    launch("laplacian", "belkin_rows", queue, (n,), None, tb["indptr"], tb["diag_pos"],
           tb["eptr"], tb["ecorner"], weights, b["pot"], np.int32(n), out)
    return read_back(queue, data, out, topo.nnz)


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
    v, t, topo = prepare_arrays(vertices, triangles, topology)
    pot = np.zeros(len(v)) if potential is None else np.ascontiguousarray(potential, dtype=np.float64)
    which = resolve_backend(backend)
    fn = _laplacian_data_opencl if which == "opencl" else _laplacian_data_numpy
    data = fn(v, t, topo, float(s), pot)
    return sp.csr_matrix((data, topo.indices, topo.indptr), shape=(topo.n, topo.n))


def laplacian(vertices, triangles, s, *, backend="auto", topology=None) -> sp.csr_matrix:
    """The positive semi-definite ``L = -Delta_s`` (``S`` with ``V = 0``).

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    s : float
        Gaussian bandwidth (squared length), see :func:`bandwidth`.
    backend : {"auto", "opencl", "numpy"}
    topology : Topology, optional
        The CSR pattern, when the caller has built it from checked arrays.

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix
        As :func:`schrodinger_operator` with a zero potential.

    Raises
    ------
    InvalidMeshError
        Arrays that fail :func:`~o3d_schrodinger.io.checks.validate_arrays` (without ``topology``).
    ValueError
        An unknown ``backend``, or arrays that do not match ``topology``.
    OpenCLUnavailableError
        ``backend="opencl"`` and no usable device.
    """
    return schrodinger_operator(vertices, triangles, s, None, backend=backend, topology=topology)
