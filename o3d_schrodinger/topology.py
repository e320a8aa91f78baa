"""Sparsity pattern and incidence tables computed once from a mesh's triangles.

Both backends use the same tables, so OpenCL and NumPy sum the same terms in the same order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Topology", "build_topology"]


@dataclass(frozen=True)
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
        contain the edge ``(i, indices[k])``; the diagonal entry holds the single value ``-1``.
    diag_pos : (n,) int64
        Position of each row's diagonal entry in ``indices``.
    vt_ptr, vt_tri, vt_corner : (n + 1,), (3m,), (3m,) int32
        Vertex -> incident triangles, with the corner (0, 1, 2) the vertex occupies.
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

    @property
    def nnz(self) -> int:
        return int(self.indices.size)


def build_topology(triangles: np.ndarray, n: int) -> Topology:
    """Build the :class:`Topology` of ``n`` vertices and ``(m, 3)`` int ``triangles``."""
    tri = np.asarray(triangles, dtype=np.int64)
    m = tri.shape[0]
    t_ids = np.arange(m, dtype=np.int64)
    # directed edges (i, j) of every triangle, 6 per triangle, tagged with the triangle id
    pairs = [(0, 1), (1, 0), (1, 2), (2, 1), (2, 0), (0, 2)]
    rows = np.concatenate([tri[:, a] for a, _ in pairs] + [np.arange(n, dtype=np.int64)])
    cols = np.concatenate([tri[:, b] for _, b in pairs] + [np.arange(n, dtype=np.int64)])
    tags = np.concatenate([t_ids] * 6 + [np.full(n, -1, dtype=np.int64)])
    keys = rows * n + cols
    order = np.lexsort((tags, keys))  # by key, then by triangle id: a fixed summation order
    keys = keys[order]
    entry_tris = tags[order].astype(np.int32)
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    unique_keys = keys[starts]
    entry_ptr = np.r_[starts, keys.size].astype(np.int32)
    ent_rows = unique_keys // n
    indices = (unique_keys % n).astype(np.int32)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, ent_rows + 1, 1)
    indptr = np.cumsum(indptr).astype(np.int32)
    diag_pos = np.flatnonzero(ent_rows == indices)
    # vertex -> triangle incidence, sorted by vertex then triangle
    vt_v = tri.reshape(-1)
    vt_t = np.repeat(t_ids, 3)
    vt_c = np.tile(np.arange(3, dtype=np.int64), m)
    order = np.lexsort((vt_t, vt_v))
    counts = np.bincount(vt_v, minlength=n)
    vt_ptr = np.r_[0, np.cumsum(counts)].astype(np.int32)
    return Topology(n=n, indptr=indptr, indices=indices, entry_ptr=entry_ptr,
                    entry_tris=entry_tris, diag_pos=diag_pos, vt_ptr=vt_ptr,
                    vt_tri=vt_t[order].astype(np.int32), vt_corner=vt_c[order].astype(np.int32))
