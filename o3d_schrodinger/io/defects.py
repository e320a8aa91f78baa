"""Topological defects a mesh may have and the method accepts: counted, reported, not repaired.

The one-ring operator and the texture gradient are defined triangle by triangle, so none of
these defects stops the pipeline; they are counted so that a user can see why a signature looks
odd. :func:`mesh_defects` returns plain integers (JSON-able), which
:func:`~o3d_schrodinger.io.mesh.check_mesh` stores in ``InputRecord.defects`` and logs, and
:func:`~o3d_schrodinger.pipeline.describe` copies into ``params["defects"]``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["mesh_defects"]


def _edge_slots(t):
    """The ``3 m`` directed edge slots of ``t`` grouped by undirected edge, with one sort.

    Slot ``s = 3 tri + j`` is the edge from ``t[tri, j]`` to ``t[tri, (j + 1) % 3]``.

    Returns
    -------
    directed : (3 m, 2) int64
        Each slot's start and end vertex.
    order : (3 m,) int64
        The slots sorted by undirected edge.
    first : (e,) int64
        Where each undirected edge's run starts in ``order``.
    counts : (e,) int64
        Triangles on each undirected edge.
    keys : (e, 2) int64
        Each undirected edge's vertices, smaller first.
    """
    directed = np.stack([t, t[:, [1, 2, 0]]], axis=2).reshape(-1, 2)
    lo = np.minimum(directed[:, 0], directed[:, 1])
    hi = np.maximum(directed[:, 0], directed[:, 1])
    n = int(t.max()) + 1
    key = lo * n + hi
    order = np.argsort(key)
    sk = key[order]
    starts = np.flatnonzero(np.r_[True, sk[1:] != sk[:-1]])
    counts = np.diff(np.r_[starts, sk.size])
    edge = sk[starts]
    return directed, order, starts, counts, np.stack([edge // n, edge % n], axis=1)


def _neighbour_slots(order, starts, counts):
    """Pairs of slots on one edge that follow each other in ``order`` (a chain per edge)."""
    same = np.ones(order.size, dtype=bool)
    same[starts] = False
    nxt = np.flatnonzero(same)
    return order[nxt - 1], order[nxt]


def _non_manifold_vertices(t, directed, sa, sb):
    """Vertices whose incident triangles form more than one fan (e.g. two cones tip to tip).

    Triangles that share an edge link their corners at each of its two vertices; a vertex has
    as many fans as its corners form components.
    """
    m = t.shape[0]
    n = int(t.max()) + 1
    # slot s = 3 tri + j starts at corner s and ends at corner 3 tri + (j + 1) % 3
    def end(s):
        return s - s % 3 + (s % 3 + 1) % 3
    aligned = directed[sa, 0] == directed[sb, 0]
    a = np.concatenate([sa, end(sa)])
    b = np.concatenate([np.where(aligned, sb, end(sb)), np.where(aligned, end(sb), sb)])
    g = sp.coo_matrix((np.ones(a.size), (a, b)), shape=(3 * m, 3 * m))
    nfan, fan = connected_components(g, directed=False)
    vertex_of_fan = np.empty(nfan, dtype=np.int64)
    vertex_of_fan[fan] = t.reshape(-1)             # the corners of one fan share their vertex
    return int(np.sum(np.bincount(vertex_of_fan, minlength=n) > 1))


def _orientation(m, directed, order, starts, counts):
    """Triangles to flip for a consistent orientation (per component, the smaller side) and the
    number of components no flipping can orient (Moebius-like).

    Uses the orientation double cover: node ``(tri, s)`` is triangle ``tri`` kept (``s = 0``) or
    flipped (``s = 1``); neighbours that agree link ``(a, s)-(b, s)``, neighbours that disagree
    link ``(a, s)-(b, 1 - s)``. A component is orientable iff ``(tri, 0)`` and ``(tri, 1)`` fall
    in different components of the cover. Only manifold edges (two triangles) link.
    """
    two = starts[counts == 2]
    sa, sb = order[two], order[two + 1]
    ta, tb = sa // 3, sb // 3
    # consistent neighbours traverse the shared edge in opposite directions
    disagree = (directed[sa, 0] == directed[sb, 0]).astype(np.int64)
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
    directed, order, starts, counts, keys = _edge_slots(t)
    boundary = keys[counts == 1]
    loops = 0
    if boundary.size:
        g = sp.coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(n, n))
        ncomp, label = connected_components(g, directed=False)
        loops = int(np.unique(label[boundary[:, 0]]).size)
    flipped, non_orientable = _orientation(t.shape[0], directed, order, starts, counts)
    sa, sb = _neighbour_slots(order, starts, counts)
    return dict(non_manifold_edges=int(np.sum(counts > 2)),
                non_manifold_vertices=_non_manifold_vertices(t, directed, sa, sb),
                boundary_edges=int(boundary.shape[0]), boundary_loops=loops,
                flipped_triangles=flipped, non_orientable_components=non_orientable)
