"""Topological defects a mesh may have and the method accepts: counted, reported, not repaired.

The one-ring operator and the texture gradient are defined triangle by triangle, so none of
these defects stops the pipeline; they are counted so that a user can see why a signature looks
odd. :func:`mesh_defects` returns plain integers (JSON-able), which
:func:`~o3d_schrodinger.io.mesh.check_mesh` stores in ``MeshData.defects`` and logs, and
:func:`~o3d_schrodinger.pipeline.describe` copies into ``params["defects"]``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["mesh_defects"]


def _undirected_edges(t):
    """Per-triangle directed edges ``(m, 3, 2)``, their unique undirected keys and inverse."""
    directed = np.stack([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]], axis=1)
    und = np.sort(directed.reshape(-1, 2), axis=1)
    n = int(t.max()) + 1
    flat, inv, counts = np.unique(und[:, 0] * n + und[:, 1], return_inverse=True, return_counts=True)
    keys = np.stack([flat // n, flat % n], axis=1)
    return directed, keys, inv.reshape(-1), counts


def _non_manifold_vertices(t, n):
    """Vertices whose incident triangles form more than one fan (e.g. two cones tip to tip)."""
    m = t.shape[0]
    corner_v = t.reshape(-1)                       # corner c = 3 * tri + j sits at vertex t[tri, j]
    nxt = t[:, [1, 2, 0]].reshape(-1)
    prv = t[:, [2, 0, 1]].reshape(-1)
    corners = np.arange(3 * m)
    # two corners at the same vertex are linked when their triangles share an edge at it
    key_v = np.concatenate([corner_v, corner_v])
    key_o = np.concatenate([nxt, prv])
    who = np.concatenate([corners, corners])
    key = key_v * n + key_o
    order = np.argsort(key, kind="stable")
    key, who = key[order], who[order]
    same = key[1:] == key[:-1]
    a, b = who[:-1][same], who[1:][same]
    g = sp.coo_matrix((np.ones(a.size), (a, b)), shape=(3 * m, 3 * m))
    _, fan = connected_components(g, directed=False)
    pairs = np.unique(corner_v * (3 * m) + fan)
    fans_per_vertex = np.bincount(pairs // (3 * m), minlength=n)
    return int(np.sum(fans_per_vertex > 1))


def _orientation(t, directed, inv, counts):
    """Triangles to flip for a consistent orientation (per component, the smaller side) and the
    number of components no flipping can orient (Moebius-like).

    Uses the orientation double cover: node ``(tri, s)`` is triangle ``tri`` kept (``s = 0``) or
    flipped (``s = 1``); neighbours that agree link ``(a, s)-(b, s)``, neighbours that disagree
    link ``(a, s)-(b, 1 - s)``. A component is orientable iff ``(tri, 0)`` and ``(tri, 1)`` fall
    in different components of the cover.
    """
    m = t.shape[0]
    slot = np.flatnonzero(counts[inv] == 2)        # triangle slots on manifold edges
    slot = slot[np.argsort(inv[slot], kind="stable")].reshape(-1, 2)
    ta, tb = slot[:, 0] // 3, slot[:, 1] // 3
    d = directed.reshape(-1, 2)
    # consistent neighbours traverse the shared edge in opposite directions
    disagree = (d[slot[:, 0], 0] == d[slot[:, 1], 0]).astype(np.int64)
    rows = np.concatenate([ta, ta + m])
    cols = np.concatenate([tb + m * disagree, tb + m * (1 - disagree)])
    cover = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(2 * m, 2 * m))
    _, cover_label = connected_components(cover, directed=False)
    base = sp.coo_matrix((np.ones(ta.size), (ta, tb)), shape=(m, m))
    ncomp, label = connected_components(base, directed=False)
    root = np.full(ncomp, -1)
    root[label[::-1]] = np.arange(m)[::-1]         # first triangle of each component
    orientable = cover_label[root] != cover_label[root + m]
    flipped_side = cover_label[np.arange(m)] != cover_label[root[label]]
    odd = np.bincount(label, weights=flipped_side.astype(float), minlength=ncomp)
    size = np.bincount(label, minlength=ncomp)
    flipped = int(np.sum(np.where(orientable, np.minimum(odd, size - odd), 0)))
    return flipped, int(np.sum(~orientable))


def mesh_defects(triangles, n: int) -> dict:
    """Count the defects of a triangle mesh that the method accepts.

    Parameters
    ----------
    triangles : (m, 3) array_like of int
        Valid indices into ``n`` vertices, no degenerate or duplicate triangles.
    n : int
        Number of vertices.

    Returns
    -------
    dict of int
        ``non_manifold_edges`` (edges shared by more than two triangles),
        ``non_manifold_vertices`` (vertices whose triangles form several fans),
        ``boundary_edges`` (edges of one triangle) and ``boundary_loops`` (components of the
        boundary edges: holes, or the rim of an open surface), ``flipped_triangles`` (the fewest
        triangles whose orientation disagrees with their neighbours', per component) and
        ``orientation_conflicts`` (edges no choice of orientations can make consistent: a
        non-orientable surface).

    Examples
    --------
    >>> mesh_defects([[0, 1, 2], [0, 2, 3]], 4)["boundary_edges"]
    4
    """
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if t.shape[0] == 0:
        return dict(non_manifold_edges=0, non_manifold_vertices=0, boundary_edges=0,
                    boundary_loops=0, flipped_triangles=0, non_orientable_components=0)
    directed, keys, inv, counts = _undirected_edges(t)
    boundary = keys[counts == 1]
    loops = 0
    if boundary.size:
        g = sp.coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(n, n))
        ncomp, label = connected_components(g, directed=False)
        loops = int(np.unique(label[boundary[:, 0]]).size)
    flipped, non_orientable = _orientation(t, directed, inv, counts)
    return dict(non_manifold_edges=int(np.sum(counts > 2)),
                non_manifold_vertices=_non_manifold_vertices(t, n),
                boundary_edges=int(boundary.shape[0]), boundary_loops=loops,
                flipped_triangles=flipped, non_orientable_components=non_orientable)
