"""Sparsity pattern and incidence tables computed once from a mesh's triangles.

Both backends use the same tables, so OpenCL and NumPy sum the same terms in the same order.
:func:`build_topology` builds them in one of two ways, to the same bits:

* ``backend="numpy"``: two integer sorts of packed keys (row, column, triangle) rather than
  lexicographic sorts;
* ``backend="opencl"`` (``kernels/topology.cl``): a gather per vertex over its incident
  triangles, on the device that then assembles the operator, whose buffers of the tables are
  kept with them. At 524k vertices it takes a fraction of the sorts' time
  (docs/benchmarks.md, "Operators through the public API"). It needs triangles without a
  repeated index and at most :data:`MAX_CORNERS` triangles at a vertex (a fan of thousands
  is rare); otherwise the NumPy twin builds the tables.

The tables are read-only, so the OpenCL backend can keep device copies of them for as long as
the :class:`Topology` lives.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

__all__ = ["Topology", "build_topology", "repeated_triangles", "MAX_CORNERS", "ROW_GROUP"]

_INT64_MAX = np.iinfo(np.int64).max
#: Most triangles at one vertex for the OpenCL tables (their per-vertex loops are quadratic in
#: it); a mesh with more at some vertex gets the NumPy twin's.
MAX_CORNERS = 64
#: Work-group size of the per-row passes of ``kernels/topology.cl`` and ``kernels/direct.cl``:
#: each row keeps a few kB of private arrays, which PoCL lays out per work-group on a worker
#: thread's stack; its own choice of group size for half a million rows overflows it.
ROW_GROUP = 64


@dataclass(frozen=True, eq=False)
class Topology:
    """CSR pattern of the operator (diagonal included) and the tables the kernels gather from.

    The tables a builder does not store (an OpenCL build of a mesh whose edges have at most two
    triangles stores neither the entry lists nor the corners at each vertex) are derived from
    those it does when first read, to the same values.

    Attributes
    ----------
    n : int
        Number of vertices.
    indptr, indices : (n + 1,), (nnz,) int32
        CSR pattern with sorted columns; every row holds its diagonal entry.
    entry_ptr, entry_tris : (nnz + 1,), (p,) int32
        For CSR entry ``k``, ``entry_tris[entry_ptr[k]:entry_ptr[k + 1]]`` are the triangles that
        contain the edge ``(i, indices[k])``, ascending; the diagonal entry holds the single
        value ``-1``.
    entry_corner : (p,) int32
        Beside ``entry_tris``: the flat index ``3 t + c`` of the corner ``c`` of triangle ``t``
        opposite the edge (``-1`` on the diagonal), so the cotangent kernel reads the weight of
        an edge without looking up its triangles.
    diag_pos : (n,) int64
        Position of each row's diagonal entry in ``indices``.
    vt_ptr, vt_tri, vt_corner : (n + 1,), (3m,), (3m,) int32
        Vertex -> incident triangles (ascending), with the corner (0, 1, 2) the vertex occupies.
    triangles : (m, 3) int32
        The triangles the tables were built from.
    entry_pairs : (nnz, 2) int32 or None
        For CSR entry ``k``, its opposite corners ``3 t + c`` in ``entry_corner``'s order, padded
        with the corner ``3 m`` (which the cotangent kernel sets to 0) for a boundary edge and
        on the diagonal; None when an edge has more than two triangles (the kernel then reads
        ``entry_corner``).
    lists : (entry_ptr, entry_corner) or None
        The entry lists as the builder stored them; None where they follow from
        ``entry_pairs``.
    repeated : int or None
        Triangles on the vertex set of an earlier one, when the builder counted them (the
        OpenCL tables do; :func:`repeated_triangles` counts them otherwise).
    device : dict
        Cache of device buffers of the tables (filled by the OpenCL backend).
    """

    n: int
    indptr: np.ndarray
    indices: np.ndarray
    diag_pos: np.ndarray
    vt_ptr: np.ndarray
    vt_tri: np.ndarray
    triangles: np.ndarray
    entry_pairs: np.ndarray | None = None
    lists: tuple | None = None
    repeated: int | None = None
    device: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        if self.lists is None and self.entry_pairs is None:
            raise ValueError("a Topology needs its entry lists or its entry pairs")

    @property
    def nnz(self) -> int:
        return int(self.indices.size)

    @cached_property
    def entry_ptr(self) -> np.ndarray:
        return self._lists()[0]

    @cached_property
    def entry_corner(self) -> np.ndarray:
        return self._lists()[1]

    @cached_property
    def entry_tris(self) -> np.ndarray:
        c = self.entry_corner
        return _readonly(np.where(c >= 0, c // 3, -1).astype(np.int32))[0]

    @cached_property
    def vt_corner(self) -> np.ndarray:
        rows = np.repeat(np.arange(self.n, dtype=np.int32), np.diff(self.vt_ptr))
        corner = np.argmax(self.triangles[self.vt_tri] == rows[:, None], axis=1)
        return _readonly(corner.astype(np.int32))[0]

    @cached_property
    def boundary_vertices(self) -> np.ndarray:
        """``(n,)`` bool: the vertices of an edge of one triangle (a hole's rim, a cut)."""
        ptr, tris = self.entry_ptr, self.entry_corner
        one = (np.diff(ptr) == 1) & (tris[ptr[:-1]] >= 0)
        rows = np.repeat(np.arange(self.n), np.diff(self.indptr))
        out = np.zeros(self.n, dtype=bool)
        out[rows[one]] = True
        return _readonly(out)[0]

    def _lists(self) -> tuple:
        """``(entry_ptr, entry_corner)``: stored, or from the pairs (one or two corners an
        off-diagonal entry, ``-1`` alone on the diagonal)."""
        if self.lists is not None:
            return self.lists
        pairs = self.entry_pairs
        if pairs is None:  # a builder stores one of the two
            raise RuntimeError("a Topology without its entry lists must have its entry pairs")
        pad = 3 * len(self.triangles)
        first, second = pairs[:, 0], pairs[:, 1]
        two = second != pad
        ptr = np.zeros(self.nnz + 1, dtype=np.int32)
        np.cumsum(1 + two, out=ptr[1:])
        corner = np.empty(int(ptr[-1]), dtype=np.int32)
        corner[ptr[:-1]] = np.where(first == pad, -1, first)
        corner[ptr[:-1][two] + 1] = second[two]
        return _readonly(ptr, corner)

    def __getstate__(self):  # device buffers do not travel (pickling for worker processes)
        return {**self.__dict__, "device": {}}

    def __setstate__(self, state):
        self.__dict__.update(state)


def _sorted_entries(tri, n, m):
    """Keys ``row * n + col`` of the 6 directed edges of each triangle and of the diagonal, with
    the flat index ``3 t + c`` of the corner opposite the edge (``-1`` on the diagonal), sorted
    by key, then by corner (hence by triangle: a triangle has one corner opposite an edge)."""
    ar = np.arange(n, dtype=np.int64)
    pair = (tri[:, [0, 1, 1, 2, 2, 0]] * n + tri[:, [1, 0, 2, 1, 0, 2]]).reshape(-1)
    # edges 01 and 10 face corner 2, edges 12 and 21 corner 0, edges 20 and 02 corner 1
    opposite = (3 * np.arange(m, dtype=np.int64)[:, None] + np.array([2, 2, 0, 0, 1, 1])).reshape(-1)
    span = 3 * m + 1  # corner + 1 in [0, 3 m]
    if n * n <= _INT64_MAX // max(span, 1):
        key = np.concatenate([pair * span + opposite + 1, ar * (n + 1) * span])
        key.sort()
        pair = key // span
        return pair, key - pair * span - 1
    # packed keys would overflow: lexicographic sort (same order)
    pair = np.concatenate([pair, ar * (n + 1)])
    tags = np.concatenate([opposite, np.full(n, -1, np.int64)])
    order = np.lexsort((tags, pair))
    return pair[order], tags[order]


#: The six tables every builder stores, in the order of :class:`Topology`'s fields after ``n``.
_SixTables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _readonly(*arrays):
    for a in arrays:
        a.setflags(write=False)
    return arrays


def build_topology(triangles: np.ndarray, n: int, *, backend: str = "numpy") -> Topology:
    """Build the :class:`Topology` of ``n`` vertices and ``(m, 3)`` int ``triangles``.

    Parameters
    ----------
    triangles : (m, 3) array_like of int
        Vertex indices in ``[0, n)`` (not checked here).
    n : int
        Number of vertices.
    backend : {"numpy", "opencl", "auto"}
        Who builds the tables (module docstring): the same tables either way. ``"opencl"``
        builds them on the device where it can (no triangle with a repeated index, at most
        :data:`MAX_CORNERS` at a vertex) and keeps its buffers with them, else NumPy does;
        ``"auto"`` is ``"opencl"`` when a device builds the kernels.

    Returns
    -------
    Topology
        Read-only tables; ``triangles`` holds an int32 copy of the input.
    """
    if backend != "numpy":
        from o3d_schrodinger.discretization.opencl import resolve_backend

        if resolve_backend(backend) == "opencl":
            topo = _build_opencl(triangles, n)
            if topo is not None:
                return topo
    return _build_numpy(triangles, n)


def _build_numpy(triangles, n: int) -> Topology:
    """The tables by sorts of packed keys (:func:`build_topology`'s NumPy twin)."""
    tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    m = tri.shape[0]
    pair, corner_of = _sorted_entries(tri, n, m)
    new = np.empty(pair.size, dtype=bool)
    new[:1] = True
    np.not_equal(pair[1:], pair[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    unique = pair[starts]
    ent_rows = unique // n
    indices = (unique - ent_rows * n).astype(np.int32)
    entry_ptr = np.empty(starts.size + 1, dtype=np.int32)
    entry_ptr[:-1] = starts
    entry_ptr[-1] = pair.size
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(ent_rows, minlength=n), out=indptr[1:])
    diag_pos = np.flatnonzero(ent_rows == indices)
    # vertex -> triangle incidence, sorted by vertex then triangle: one sort of packed keys
    flat = tri.reshape(-1)
    corners = 3 * m
    if n <= _INT64_MAX // max(corners, 1):
        key = flat * corners + np.arange(corners, dtype=np.int64)
        key.sort()
        pos = key - (key // corners) * corners if corners else key
    else:  # pragma: no cover - meshes beyond 10^9 vertices
        pos = np.argsort(flat, kind="stable")
    vt_ptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(flat, minlength=n), out=vt_ptr[1:])
    entry_corner = corner_of.astype(np.int32)
    pairs = _entry_pairs(entry_corner, entry_ptr, m)
    arrays: _SixTables = _readonly(indptr, indices, diag_pos, vt_ptr, (pos // 3).astype(np.int32),
                                   np.ascontiguousarray(tri, dtype=np.int32))
    if pairs is not None:
        _readonly(pairs)
    topo = Topology(n, *arrays, entry_pairs=pairs, lists=_readonly(entry_ptr, entry_corner))
    topo.__dict__["vt_corner"] = _readonly((pos % 3).astype(np.int32))[0]   # known here
    return topo


def _entry_pairs(corner_of, entry_ptr, m):
    """The ``(nnz, 2)`` table of :attr:`Topology.entry_pairs`, or None when an off-diagonal entry
    has more than two opposite corners (a diagonal entry's list starts with -1)."""
    starts = entry_ptr[:-1]
    counts = np.diff(entry_ptr)
    first = corner_of[starts]
    off = first >= 0
    if np.any((counts > 2) & off):
        return None
    pad = 3 * m
    pairs = np.empty((counts.size, 2), dtype=np.int32)
    pairs[:, 0] = np.where(off, first, pad)
    second = np.minimum(starts + 1, corner_of.size - 1)  # read only where counts == 2
    pairs[:, 1] = np.where(off & (counts == 2), corner_of[second], pad)
    return pairs


def _opencl_counts(tri: np.ndarray, n: int) -> np.ndarray | None:
    """The vertices' triangle counts when the device can build the tables of ``tri`` (int32,
    ``(m, 3)``), else None: at most :data:`MAX_CORNERS` at a vertex and every list index an
    int32 (a triangle with a repeated index is found by the kernels)."""
    m = tri.shape[0]
    if m == 0 or n == 0 or 6 * m + n >= 2 ** 31 - 1:
        return None
    counts = np.bincount(tri.reshape(-1), minlength=n)
    return counts if counts.max() <= MAX_CORNERS else None


@dataclass(eq=False)
class _DeviceRows:
    """The first two passes of ``kernels/topology.cl`` on a device (:func:`_device_rows`).

    Attributes
    ----------
    ctx, queue : pyopencl.Context, pyopencl.CommandQueue
    triangles : (m, 3) int32
        The triangles (a copy the buffers read).
    indptr : (n + 1,) int32
        The CSR row pointers.
    vt_ptr, vt_tri : (n + 1,), (3 m,) int32
        Vertex -> triangles.
    paired : bool
        No edge has more than two triangles.
    buffers : dict of str to pyopencl.Buffer
        ``t``, ``vt_ptr``, ``vt_tri``, ``items`` (each vertex's corners with the triangle's
        other two vertices), ``indptr``, ``flags`` (the kernels' findings: ``[1]`` six times
        the repeated triangles).
    flags : (2,) int32
        Host side of ``buffers["flags"]``.
    """

    ctx: Any  # a pyopencl Context and its CommandQueue (pyopencl is imported lazily)
    queue: Any
    triangles: np.ndarray
    indptr: np.ndarray
    vt_ptr: np.ndarray
    vt_tri: np.ndarray
    paired: bool
    buffers: dict
    flags: np.ndarray

    @property
    def nnz(self) -> int:
        return int(self.indptr[-1])

    def buffer(self, host, read_only: bool = False):
        """A device buffer over the host array ``host`` (zero-copy on a CPU device)."""
        import pyopencl as cl

        mf = cl.mem_flags
        return cl.Buffer(self.ctx, (mf.READ_ONLY if read_only else mf.READ_WRITE)
                         | mf.USE_HOST_PTR, hostbuf=host)


def _device_rows(triangles, n: int) -> _DeviceRows | None:
    """Each vertex's corners and each row's length, on the OpenCL device (the module
    docstring); None where the device cannot build them (more than :data:`MAX_CORNERS`
    triangles at a vertex, a triangle with a repeated index, no triangle)."""
    import pyopencl as cl

    from o3d_schrodinger.discretization.opencl import get_context, launch

    tri = np.array(triangles, dtype=np.int32, order="C", copy=True).reshape(-1, 3)
    counts = _opencl_counts(tri, n)
    if counts is None:
        return None
    ctx, queue = get_context()
    m = tri.shape[0]
    vt_ptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(counts, out=vt_ptr[1:])
    vt_tri = np.empty(3 * m, dtype=np.int32)
    row_len = np.empty(n, dtype=np.int32)
    flags = np.zeros(2, dtype=np.int32)
    rows = _DeviceRows(ctx, queue, tri, row_len, vt_ptr, vt_tri, True, {}, flags)
    b = rows.buffers
    b.update(t=rows.buffer(tri, True), vt_ptr=rows.buffer(vt_ptr, True), vt_tri=rows.buffer(vt_tri),
             row_len=rows.buffer(row_len), flags=rows.buffer(flags),
             items=cl.Buffer(ctx, cl.mem_flags.READ_WRITE, size=16 * 3 * m))
    cursor = cl.Buffer(ctx, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                       hostbuf=np.zeros(n, np.int32))
    launch("topology", "vertex_corners", queue, (m,), None, b["t"], np.int32(m), b["vt_ptr"],
           cursor, b["items"])
    launch("topology", "row_lengths", queue, _row_range(n), (ROW_GROUP,), b["vt_ptr"], np.int32(n),
           b["items"], b["vt_tri"], b["row_len"], b["flags"])
    cl.enqueue_copy(queue, row_len, b["row_len"])
    cl.enqueue_copy(queue, flags, b["flags"])
    if flags[0] & 1:          # a triangle with a repeated index: the twin's tables
        return None
    rows.paired = not flags[0] & 2
    rows.indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(row_len, out=rows.indptr[1:])
    b["indptr"] = rows.buffer(rows.indptr, True)
    return rows


def _row_range(n: int) -> tuple[int]:
    """The global size of a per-row pass: whole groups of :data:`ROW_GROUP` rows."""
    return (-(-n // ROW_GROUP) * ROW_GROUP,)


def _build_opencl(triangles, n: int) -> Topology | None:
    """The tables built by ``kernels/topology.cl`` (module docstring), their device buffers
    kept in :attr:`Topology.device`; None where the device cannot build them."""
    import pyopencl as cl

    from o3d_schrodinger.discretization.opencl import launch

    rows = _device_rows(triangles, n)
    if rows is None:
        return None
    b, paired, nnz, m = rows.buffers, rows.paired, rows.nnz, len(rows.triangles)
    indices = np.empty(nnz, dtype=np.int32)
    pairs = np.empty((nnz, 2), dtype=np.int32)
    diag_pos = np.empty(n, dtype=np.int64)
    boundary = np.empty(n, dtype=np.int8)
    entry_ptr = np.empty(1 if paired else nnz + 1, dtype=np.int32)
    entry_corner = np.empty(1 if paired else 6 * m + n, dtype=np.int32)
    b.update(indices=rows.buffer(indices), eptr=rows.buffer(entry_ptr),
             ecorner=rows.buffer(entry_corner), pairs=rows.buffer(pairs),
             diag_pos=rows.buffer(diag_pos), boundary=rows.buffer(boundary))
    launch("topology", "row_entries", rows.queue, _row_range(n), (ROW_GROUP,), b["vt_ptr"], b["items"],
           b["indptr"], np.int32(n), np.int32(3 * m), np.int32(not paired), b["indices"],
           b["eptr"], b["ecorner"], b["pairs"], b["diag_pos"], b["boundary"], b["flags"])
    for name, host in (("vt_tri", rows.vt_tri), ("indices", indices), ("eptr", entry_ptr),
                       ("ecorner", entry_corner), ("pairs", pairs), ("diag_pos", diag_pos),
                       ("boundary", boundary), ("flags", rows.flags)):
        cl.enqueue_copy(rows.queue, host, b[name])   # synchronises USE_HOST_PTR memory
    arrays: _SixTables = _readonly(rows.indptr, indices, diag_pos, rows.vt_ptr, rows.vt_tri,
                                   rows.triangles)
    topo = Topology(n, *arrays, entry_pairs=_readonly(pairs)[0] if paired else None,
                    lists=None if paired else _readonly(entry_ptr, entry_corner),
                    repeated=int(rows.flags[1]) // 6)
    topo.__dict__["boundary_vertices"] = _readonly(boundary.view(bool))[0]   # known here
    kept = {key: b[key] for key in ("t", "indptr", "indices", "vt_ptr", "vt_tri", "diag_pos")}
    kept.update({"pairs": b["pairs"]} if paired else {"eptr": b["eptr"], "ecorner": b["ecorner"]})
    topo.device[id(rows.ctx)] = (rows.ctx, kept)
    return topo


def repeated_triangles(topology: Topology) -> int:
    """How many of the topology's triangles repeat an earlier one's vertex set.

    Where no edge has more than two triangles (``entry_pairs``), two triangles on one vertex set
    are the two on each of its edges with the same opposite vertex: one gather over the pattern.
    Otherwise the triangles' sorted rows are compared.

    Parameters
    ----------
    topology : Topology

    Returns
    -------
    int
    """
    if topology.repeated is not None:      # counted by the kernels that built the tables
        return topology.repeated
    tri = topology.triangles
    if tri is None or len(tri) == 0:
        return 0
    if topology.entry_pairs is not None:
        flat = np.append(tri.reshape(-1), -1)          # the pad corner 3 m reads -1
        a = flat[topology.entry_pairs[:, 0]]
        b = flat[topology.entry_pairs[:, 1]]
        # each repeated pair shows on its 3 edges, in both rows: 6 entries
        return int(np.count_nonzero((b >= 0) & (a == b))) // 6
    rows = np.sort(np.asarray(tri, dtype=np.int64), axis=1)
    return int(len(rows) - np.unique(rows, axis=0).shape[0])
