"""The cotangent assembly's two row kernels: the branch-free one over ``entry_pairs`` (no edge
with more than two triangles) and the general one over the ``entry_corner`` lists.

The tables are checked against corners found by brute force from the triangles, and both kernels
against the NumPy twin bit for bit, signed zeros included (``np.array_equal`` takes ``-0.0`` for
``0.0``, so the bits are compared as integers)."""

from __future__ import annotations

import numpy as np
import pytest

from o3d_schrodinger.discretization.operators import (cotangent_assembly, cotangent_operator,
                                                      vertex_gradient_norm)
from o3d_schrodinger.discretization.topology import build_topology

from surfaces import graded_sphere


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _opposite_corners(triangles, n):
    """``{(i, j): sorted corners 3 t + c opposite the edge ij}`` by looping over the triangles."""
    found = {}
    for t, tri in enumerate(np.asarray(triangles)):
        for c in range(3):
            a, b = int(tri[(c + 1) % 3]), int(tri[(c + 2) % 3])
            for edge in ((a, b), (b, a)):
                found.setdefault(edge, []).append(3 * t + c)
    return {edge: sorted(corners) for edge, corners in found.items()}


def _square_grid(k=4):
    """A planar k x k grid of unit squares, each split along its diagonal so that both right
    angles sit at a triangle's second corner: the kernel's cotangent there is ``-(+0) = -0``, and
    the diagonal's weight is the sum of two negative zeros (``0 + -0 + -0 = +0`` in the loop's
    order, ``-0`` in another), so a changed order shows in the sign bit."""
    ij = np.stack(np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij"), -1).reshape(-1, 2)
    v = np.column_stack([ij.astype(float), np.zeros(len(ij))])
    idx = lambda i, j: i * (k + 1) + j  # noqa: E731
    t = []
    for i in range(k):
        for j in range(k):
            p0, p1, p2, p3 = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            t += [[p0, p1, p2], [p2, p3, p0]]
    return v, np.array(t)


def _fan():
    """Three triangles on the edge 0-1 (non-manifold) and a boundary strip."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1],
                  [2.0, 0.1, 0], [3.5, 0.3, 0.2], [1.5, 1.5, 0.1]], dtype=float)
    t = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 5, 2], [5, 6, 7], [2, 5, 7]])
    return v, t


@pytest.mark.parametrize("make", [_square_grid, lambda: graded_sphere(2, 4.0)])
def test_entry_pairs_hold_the_corners_opposite_each_edge(make):
    v, t = make()
    topo = build_topology(t, len(v))
    assert topo.entry_pairs is not None and topo.entry_pairs.shape == (topo.nnz, 2)
    pad = 3 * len(t)
    truth = _opposite_corners(t, len(v))
    rows = np.repeat(np.arange(topo.n), np.diff(topo.indptr))
    for k, (i, j) in enumerate(zip(rows, topo.indices)):
        expected = [pad, pad] if i == j else (truth[(i, j)] + [pad])[:2]
        assert list(topo.entry_pairs[k]) == expected, (i, j)


def test_an_edge_with_three_triangles_leaves_the_general_rows():
    v, t = _fan()
    assert build_topology(t, len(v)).entry_pairs is None


def test_the_grid_has_the_negative_zeros_the_parity_test_needs():
    v, t = _square_grid()
    S, _ = cotangent_operator(v, t, None, backend="numpy")
    row = slice(S.indptr[0], S.indptr[1])
    diagonal_edge = S.data[row][list(S.indices[row]).index(6)]  # (0, 0)-(1, 1); S[0, 6] loses the sign
    assert diagonal_edge == 0.0 and np.signbit(diagonal_edge)   # -(0 + -0 + -0) = -0


@pytest.mark.parametrize("make,pairs", [(_square_grid, True), (lambda: graded_sphere(2, 4.0), True),
                                        (_fan, False)])
def test_both_row_kernels_give_the_numpy_bits(make, pairs, opencl_required):
    v, t = make()
    # and a triangle of zero area (three points on a line), apart from the rest
    far = v.max(axis=0) + 1.0
    v = np.vstack([v, far, far + [1.0, 0, 0], far + [2.0, 0, 0]])
    t = np.vstack([t, [[len(v) - 3, len(v) - 1, len(v) - 2]]])
    topo = build_topology(t, len(v))
    assert (topo.entry_pairs is not None) == pairs
    rng = np.random.default_rng(3)
    V = rng.uniform(0.0, 2.0, len(v))
    intensity = np.where(rng.random(len(v)) < 0.3, 0.5, rng.random(len(v)))  # flat patches too
    ref = cotangent_assembly(v, t, V, backend="numpy", topology=topo)
    got = cotangent_assembly(v, t, V, backend="opencl", topology=topo)
    assert np.array_equal(_bits(got[0].data), _bits(ref[0].data))
    assert np.array_equal(_bits(got[1]), _bits(ref[1]))
    assert np.array_equal(_bits(vertex_gradient_norm(v, t, intensity, backend="opencl",
                                                     topology=topo)),
                          _bits(vertex_gradient_norm(v, t, intensity, backend="numpy")))



@pytest.mark.parametrize("drop", [0, 1, 2, 3])
def test_every_tail_of_the_four_triangle_lanes(drop, opencl_required):
    """The triangle pass takes four triangles per work-item; a count that is not a multiple of 4
    leaves a tail of 1-3 that must be stored alone."""
    v, t = graded_sphere(2, 4.0)
    t = t[: len(t) - 4 - drop]   # an open sphere, m = 4 q + (4 - drop) % 4
    ref = cotangent_assembly(v, t, None, backend="numpy")
    got = cotangent_assembly(v, t, None, backend="opencl")
    assert np.array_equal(_bits(got[0].data), _bits(ref[0].data))
    assert np.array_equal(_bits(got[1]), _bits(ref[1]))


# --------------------------------------------------------------------- Belkin's edge pass
@pytest.mark.parametrize("make", [_square_grid, _fan, lambda: graded_sphere(2, 4.0)])
def test_belkin_edge_pass_gives_the_numpy_bits(make, opencl_required):
    """One exponential per undirected edge, written to both entries: the row-by-row NumPy twin
    evaluates it from both ends and gets the same bits (the differences change sign, their
    squares do not)."""
    from o3d_schrodinger.discretization.operators import schrodinger_operator

    v, t = make()
    V = np.linspace(0.0, 2.0, len(v))
    for s in (0.02, 0.3, 5.0, 2e-4):  # exponents from -2e-4 to -1400: exp's cut-off at -708 too
        a = schrodinger_operator(v, t, s, V, backend="opencl")
        b = schrodinger_operator(v, t, s, V, backend="numpy")
        assert np.array_equal(_bits(a.data), _bits(b.data)), s
        assert abs(a - a.T).max() == 0
