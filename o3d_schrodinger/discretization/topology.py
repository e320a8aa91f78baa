"""Sparsity pattern and incidence tables computed once from a mesh's triangles.

Both backends use the same tables, so OpenCL and NumPy sum the same terms in the same order.
The tables are built with two integer sorts of packed keys (row, column, triangle) rather than
lexicographic sorts, and are read-only, so the OpenCL backend can keep device copies of them
for as long as the :class:`Topology` lives.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Topology", "build_topology"]

_INT64_MAX = np.iinfo(np.int64).max


@dataclass(frozen=True, eq=False)
class Topology:
    """CSR pattern of the operator (diagonal included) and the tables the kernels gather from.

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
    device : dict
        Cache of device buffers of the tables (filled by the OpenCL backend).
    """

    n: int
    indptr: np.ndarray
    indices: np.ndarray
    entry_ptr: np.ndarray
    entry_tris: np.ndarray
    diag_pos: np.ndarray
    vt_ptr: np.ndarray
    vt_tri: np.ndarray
    vt_corner: np.ndarray
    entry_corner: np.ndarray
    triangles: np.ndarray | None = None
    entry_pairs: np.ndarray | None = None
    device: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def nnz(self) -> int:
        return int(self.indices.size)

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


def _readonly(*arrays):
    for a in arrays:
        a.setflags(write=False)
    return arrays


def build_topology(triangles: np.ndarray, n: int) -> Topology:
    """Build the :class:`Topology` of ``n`` vertices and ``(m, 3)`` int ``triangles``.

    Parameters
    ----------
    triangles : (m, 3) array_like of int
        Vertex indices in ``[0, n)`` (not checked here).
    n : int
        Number of vertices.

    Returns
    -------
    Topology
        Read-only tables; ``triangles`` holds an int32 copy of the input.
    """
    tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    m = tri.shape[0]
    pair, corner_of = _sorted_entries(tri, n, m)
    tags = np.where(corner_of >= 0, corner_of // 3, -1)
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
    entry_tris, vt_tri, vt_corner = (tags.astype(np.int32), (pos // 3).astype(np.int32),
                                     (pos % 3).astype(np.int32))
    tri32 = np.ascontiguousarray(tri, dtype=np.int32)
    _readonly(indptr, indices, entry_ptr, entry_tris, diag_pos, vt_ptr, vt_tri, vt_corner,
              entry_corner, tri32)
    if pairs is not None:
        _readonly(pairs)
    return Topology(n, indptr, indices, entry_ptr, entry_tris, diag_pos, vt_ptr, vt_tri,
                    vt_corner, entry_corner, tri32, entry_pairs=pairs)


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
