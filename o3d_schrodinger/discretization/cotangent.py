"""The cotangent (linear finite-element) Laplace-Beltrami operator: stiffness ``K`` and lumped
mass ``M`` (``kernels/cotangent.cl`` and its NumPy twin, which sums the same terms in the same
order).

The eigenproblem is the generalised ``(K + M diag(V)) phi = lambda M phi``: eigenvalues in
1 / length^2, consistent under refinement of any triangulation (Weyl's law, the unit sphere's
``l(l+1)``), eigenvectors ``M``-orthonormal, ``V`` a function on the surface. ``K`` is a sum of
positive semi-definite element matrices on any triangle, obtuse or not; obtuse triangles give
negative weights (no maximum principle), never a wrong sign of the spectrum. Non-manifold edges
sum every incident triangle.

References
----------
U. Pinkall, K. Polthier, "Computing discrete minimal surfaces and their conjugates", 1993.
M. Reuter, F.-E. Wolter, N. Peinecke, "Laplace-Beltrami spectra as Shape-DNA", CAD 2006.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from o3d_schrodinger.discretization.assembly import (output_buffer, prepare_arrays, read_back,
                                                     segment_sums, device_buffers,
                                                     topology_buffers)
from o3d_schrodinger.discretization.mass import mass_matrix
from o3d_schrodinger.discretization.opencl import get_context, launch, resolve_backend
from o3d_schrodinger.discretization.topology import MAX_CORNERS, ROW_GROUP, Topology

__all__ = ["cotangent_assembly", "cotangent_operator", "cotangent_laplacian", "cotangent_direct",
           "DirectRows", "DEGENERATE"]


#: A triangle with ``2 A <= DEGENERATE * (longest edge)^2`` (an angle below ~1e-12 rad) adds
#: nothing to the cotangent stiffness or the mass: its cotangents would be meaningless.
DEGENERATE = 1e-12


def _triangle_cotangents_numpy(vertices, triangles):
    """``(m, 3)`` half-cotangents per corner and ``(m,)`` areas, the kernel's formulas."""
    tri = np.asarray(triangles, dtype=np.int64)
    a, b, c = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
    ab, ac, bc = b - a, c - a, c - b
    nx = ab[:, 1] * ac[:, 2] - ab[:, 2] * ac[:, 1]
    ny = ab[:, 2] * ac[:, 0] - ab[:, 0] * ac[:, 2]
    nz = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    twice = np.sqrt(nx * nx + ny * ny + nz * nz)

    def dot(x, y):
        return x[:, 0] * y[:, 0] + x[:, 1] * y[:, 1] + x[:, 2] * y[:, 2]

    longest = np.maximum(dot(ab, ab), np.maximum(dot(ac, ac), dot(bc, bc)))
    ok = twice > DEGENERATE * longest
    inv = 1.0 / (2.0 * np.where(ok, twice, 1.0))
    half = np.stack([dot(ab, ac) * inv, -dot(ab, bc) * inv, dot(ac, bc) * inv], axis=1)
    half[~ok] = 0.0
    return half, np.where(ok, 0.5 * twice, 0.0)


def _cotangent_data_numpy(vertices, triangles, topo: Topology, potential):
    half, areas = _triangle_cotangents_numpy(vertices, triangles)
    corner = topo.entry_corner.astype(np.int64)
    valid = corner >= 0
    contrib = np.where(valid, half.reshape(-1)[np.where(valid, corner, 0)] if len(half) else 0.0,
                       0.0)
    w = segment_sums(contrib, topo.entry_ptr)
    w[topo.diag_pos] = 0.0
    data = -w
    acc = segment_sums(areas[topo.vt_tri], topo.vt_ptr) if len(half) else np.zeros(topo.n)
    mass = acc / 3.0
    data[topo.diag_pos] = segment_sums(w, topo.indptr) + mass * potential
    return data, mass


def _cotangent_data_opencl(vertices, triangles, topo: Topology, potential):
    import pyopencl as cl

    ctx, queue = get_context()
    n, m = topo.n, len(triangles)
    tb = topology_buffers(ctx, topo, triangles)
    b = device_buffers(ctx, in_place=True, v=np.ascontiguousarray(vertices, dtype=np.float64),
                 pot=np.ascontiguousarray(potential, dtype=np.float64))
    rw = cl.mem_flags.READ_WRITE
    half = cl.Buffer(ctx, rw, size=8 * (3 * m + 1))   # and the pad corner's 0
    areas = cl.Buffer(ctx, rw, size=8 * max(m, 1))
    data, out = output_buffer(ctx, topo.nnz)
    mass, mass_out = output_buffer(ctx, n)
    launch("cotangent", "triangle_cotangents", queue, ((m + 3) // 4 + 1,), None, b["v"], tb["t"],
           np.int32(m), np.float64(DEGENERATE), half, areas)
    # no edge with more than two triangles: the branch-free rows read the pairs, not the lists
    paired = topo.entry_pairs is not None
    pairs, eptr, ecorner = ((tb["pairs"],) * 3 if paired
                            else (tb["eptr"], tb["eptr"], tb["ecorner"]))   # unread stand-ins
    launch("cotangent", "cotangent_rows", queue, (n,), None, half, areas, tb["indptr"],
           tb["diag_pos"], np.int32(paired), pairs, eptr, ecorner, tb["vt_ptr"], tb["vt_tri"],
           b["pot"], np.int32(n), out, mass_out)
    return read_back(queue, data, out, topo.nnz), read_back(queue, mass, mass_out, n)


@dataclass(frozen=True, eq=False)
class DirectRows:
    """The cotangent operator of :func:`cotangent_direct`, with what its kernels found.

    Attributes
    ----------
    S : (n, n) scipy.sparse.csr_matrix
    mass : (n,) float64
    boundary : (n,) bool
        The vertices of an edge of one triangle.
    repeated : int
        Triangles on the vertex set of an earlier one.
    """

    S: sp.csr_matrix
    mass: np.ndarray
    boundary: np.ndarray
    repeated: int


def cotangent_direct(vertices, triangles, potential=None) -> DirectRows | None:
    """``S = K + M diag(V)`` and the mass straight from the triangles, on the OpenCL device,
    without the :class:`~o3d_schrodinger.discretization.topology.Topology` tables
    (``kernels/direct.cl``: one pass over the triangles that hands each vertex its corners, the
    half-cotangents and the areas, then two passes per row that read them in order); the rows
    sum the same terms in the same order as ``cotangent_rows``: the same bits as
    :func:`cotangent_assembly` and its NumPy twin. For an operator that is all the caller wants
    (``o3s.laplacian``); describe's later stages need the tables.

    Parameters
    ----------
    vertices : (n, 3) float64
        Checked.
    triangles : (m, 3) int32
        Checked indices in ``[0, n)``.
    potential : (n,) array_like of float, optional

    Returns
    -------
    DirectRows or None
        None where the device cannot build the rows (a triangle with a repeated index, more
        than :data:`~o3d_schrodinger.discretization.topology.MAX_CORNERS` triangles at a
        vertex, no triangle): :func:`cotangent_assembly` then does.
    """
    import pyopencl as cl

    n, m = len(vertices), len(triangles)
    tri = np.ascontiguousarray(triangles, dtype=np.int32)
    counts = np.bincount(tri.reshape(-1), minlength=n) if m else None
    if counts is None or counts.max() > MAX_CORNERS or 6 * m + n >= 2 ** 31 - 1:
        return None
    ctx, queue = get_context()
    mf = cl.mem_flags
    vt_ptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(counts, out=vt_ptr[1:])
    pot = np.zeros(n) if potential is None else np.ascontiguousarray(potential, dtype=np.float64)
    row_len, flags = np.empty(n, dtype=np.int32), np.zeros(2, dtype=np.int32)
    b = device_buffers(ctx, in_place=True, v=np.ascontiguousarray(vertices, np.float64), t=tri,
                       vt_ptr=vt_ptr, pot=pot)
    b.update({key: cl.Buffer(ctx, mf.READ_WRITE | mf.USE_HOST_PTR, hostbuf=host)
              for key, host in (("row_len", row_len), ("flags", flags))})
    b["items"] = cl.Buffer(ctx, mf.READ_WRITE, size=16 * 3 * m)
    b["weights"] = cl.Buffer(ctx, mf.READ_WRITE, size=16 * 3 * m)
    b["areas"] = cl.Buffer(ctx, mf.READ_WRITE, size=8 * m)
    cursor = cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=np.zeros(n, np.int32))
    launch("direct", "direct_corners", queue, (m,), None, b["v"], b["t"], np.int32(m),
           np.float64(DEGENERATE), b["vt_ptr"], cursor, b["items"], b["weights"], b["areas"])
    rows = (-(-n // ROW_GROUP) * ROW_GROUP,)   # whole groups of ROW_GROUP rows
    launch("direct", "direct_lengths", queue, rows, (ROW_GROUP,), b["vt_ptr"], np.int32(n),
           b["items"], b["row_len"], b["flags"])
    cl.enqueue_copy(queue, flags, b["flags"])
    if flags[0] & 1:     # a triangle with a repeated index: the tables' assembly handles it
        return None
    cl.enqueue_copy(queue, row_len, b["row_len"])
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(row_len, out=indptr[1:])
    nnz = int(indptr[-1])
    out: dict[str, np.ndarray] = {"indices": np.empty(nnz, dtype=np.int32), "data": np.empty(nnz),
           "mass": np.empty(n), "boundary": np.empty(n, dtype=np.int8)}
    b.update({key: cl.Buffer(ctx, mf.READ_WRITE | mf.USE_HOST_PTR, hostbuf=host)
              for key, host in out.items()})
    b.update(device_buffers(ctx, in_place=True, indptr=indptr))
    launch("direct", "direct_rows", queue, rows, (ROW_GROUP,), b["vt_ptr"], b["items"],
           b["weights"], b["areas"], b["indptr"], np.int32(n), b["pot"], b["indices"], b["data"], b["mass"],
           b["boundary"], b["flags"])
    for key, host in (*out.items(), ("flags", flags)):
        cl.enqueue_copy(queue, host, b[key])   # synchronises USE_HOST_PTR memory with the host
    S = sp.csr_matrix((out["data"], out["indices"], indptr), shape=(n, n))
    return DirectRows(S, out["mass"], out["boundary"].view(bool), int(flags[1]) // 6)


def cotangent_assembly(vertices, triangles, potential=None, *, backend="auto",
                       topology: Topology | None = None):
    """``S = K + M diag(V)`` and the vertex areas (the lumped mass's diagonal), as the layers
    below the public API keep them; :func:`cotangent_operator` gives ``M`` as a matrix.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    potential : (n,) array_like of float, optional
        ``V >= 0`` per vertex (zero when omitted).
    backend : {"auto", "opencl", "numpy"}
    topology : Topology, optional
        The CSR pattern, when the caller has built it from checked arrays.

    Returns
    -------
    S : (n, n) scipy.sparse.csr_matrix
        As :func:`cotangent_operator`.
    areas : (n,) float64
        ``M_ii = sum_{tau ∋ i} A(tau) / 3``: the area each vertex stands for.
    """
    v, t, topo = prepare_arrays(vertices, triangles, topology)
    pot = np.zeros(len(v)) if potential is None else np.ascontiguousarray(potential, dtype=np.float64)
    which = resolve_backend(backend)
    fn = _cotangent_data_opencl if which == "opencl" else _cotangent_data_numpy
    data, mass = fn(v, t, topo, pot)  # fresh host arrays: no copies
    S = sp.csr_matrix((data, topo.indices, topo.indptr), shape=(topo.n, topo.n))
    return S, mass


def cotangent_operator(vertices, triangles, potential=None, *, backend="auto",
                       topology: Topology | None = None):
    """``S = K + M diag(V)`` and the lumped mass ``M`` of the cotangent discretisation.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    potential : (n,) array_like of float, optional
        ``V >= 0`` per vertex (zero when omitted).
    backend : {"auto", "opencl", "numpy"}
    topology : Topology, optional
        The CSR pattern, when the caller has built it from checked arrays.

    Returns
    -------
    S : (n, n) scipy.sparse.csr_matrix
        ``K_ij = -sum_{tau ∋ i,j} cot(angle opposite ij) / 2`` (``j != i``), ``K_ii = -sum_j K_ij``,
        plus ``M_ii V_i`` on the diagonal. Symmetric; rows of ``K`` sum to zero.
    M : (n, n) scipy.sparse.csr_matrix
        Diagonal, ``M_ii = sum_{tau ∋ i} A(tau) / 3`` (barycentric lumping); sums to the
        surface area. A vertex of no triangle has a zero row in ``S`` and a zero mass.

    Notes
    -----
    Triangles with an angle below about 1e-12 rad add nothing (``DEGENERATE``). The
    generalised eigenproblem ``S phi = lambda M phi`` has eigenvalues in 1 / length^2.

    Examples
    --------
    >>> import numpy as np
    >>> S, M = cotangent_operator([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], backend="numpy")
    >>> S.toarray().round(3).tolist()
    [[1.0, -0.5, -0.5], [-0.5, 0.5, 0.0], [-0.5, 0.0, 0.5]]
    >>> M.diagonal().round(4).tolist()
    [0.1667, 0.1667, 0.1667]
    """
    S, areas = cotangent_assembly(vertices, triangles, potential, backend=backend,
                                  topology=topology)
    return S, mass_matrix(areas)


def cotangent_laplacian(vertices, triangles, *, backend="auto", topology=None):
    """The stiffness ``K`` (``S`` with ``V = 0``) and the lumped mass ``M``, see
    :func:`cotangent_operator`.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    backend : {"auto", "opencl", "numpy"}
    topology : Topology, optional
        The CSR pattern, when the caller has built it from checked arrays.

    Returns
    -------
    K : (n, n) scipy.sparse.csr_matrix
        The cotangent stiffness; symmetric, rows sum to zero.
    M : (n, n) scipy.sparse.csr_matrix
        The lumped (barycentric) mass, diagonal; sums to the surface area.

    Raises
    ------
    InvalidMeshError
        Arrays that fail :func:`~o3d_schrodinger.io.checks.validate_arrays` (without ``topology``).
    ValueError
        An unknown ``backend``, or arrays that do not match ``topology``.
    OpenCLUnavailableError
        ``backend="opencl"`` and no usable device.
    """
    return cotangent_operator(vertices, triangles, None, backend=backend, topology=topology)
