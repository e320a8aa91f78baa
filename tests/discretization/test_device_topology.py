"""The operator's tables built on the OpenCL device (``kernels/topology.cl``) and the operator
built straight from the triangles (``kernels/direct.cl``, what ``o3s.laplacian`` runs) give the
NumPy twin's tables and operator bit for bit; where the device cannot build them (a triangle
with a repeated index, a fan of more than ``MAX_CORNERS`` triangles) the twin does.

The counts the kernels report (repeated triangles, boundary vertices) are checked against brute
force over the triangles.
"""

from __future__ import annotations

import numpy as np
import pytest

from o3d_schrodinger.discretization.cotangent import cotangent_assembly, cotangent_direct
from o3d_schrodinger.discretization.topology import (MAX_CORNERS, build_topology,
                                                     repeated_triangles)

from surfaces import graded_sphere

TABLES = ("indptr", "indices", "diag_pos", "vt_ptr", "vt_tri", "vt_corner", "entry_ptr",
          "entry_corner", "entry_tris", "boundary_vertices")


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _open_sphere():
    v, t = graded_sphere(2, 4.0)
    return v, t[: len(t) - 7]                  # a hole: a boundary


def _fan():
    """Three triangles on the edge 0-1 (non-manifold), a boundary strip, a repeated triangle
    (the vertex set of triangle 0 again, in another order) and a vertex of no triangle."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1],
                  [2.0, 0.1, 0], [3.5, 0.3, 0.2], [1.5, 1.5, 0.1], [9.0, 9, 9]], dtype=float)
    t = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 5, 2], [5, 6, 7], [2, 5, 7], [2, 0, 1]])
    return v, t


def _repeated_on_a_sphere():
    v, t = graded_sphere(2, 4.0)
    return v, np.vstack([t, t[[4, 9]][:, ::-1]])      # two triangles again, reversed


def _brute_repeated(t) -> int:
    rows = np.sort(np.asarray(t), axis=1)
    return len(rows) - len({tuple(r) for r in rows})


def _brute_boundary(t, n) -> np.ndarray:
    """Vertices of an edge that one triangle has."""
    count = {}
    for tri in np.asarray(t):
        for c in range(3):
            edge = tuple(sorted((int(tri[c]), int(tri[(c + 1) % 3]))))
            count[edge] = count.get(edge, 0) + 1
    out = np.zeros(n, dtype=bool)
    for (a, b), k in count.items():
        if k == 1:
            out[[a, b]] = True
    return out


SURFACES = {"sphere": lambda: graded_sphere(2, 4.0), "open sphere": _open_sphere, "fan": _fan,
            "repeated": _repeated_on_a_sphere}


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_device_tables_are_the_twins(name, opencl_required):
    v, t = SURFACES[name]()
    ref = build_topology(t, len(v), backend="numpy")
    got = build_topology(t, len(v), backend="opencl")
    assert got.device, "the device built these tables"          # not the twin's fallback
    for table in TABLES:
        np.testing.assert_array_equal(getattr(got, table), getattr(ref, table), err_msg=table)
    assert (got.entry_pairs is None) == (ref.entry_pairs is None)
    if ref.entry_pairs is not None:
        np.testing.assert_array_equal(got.entry_pairs, ref.entry_pairs)
    assert repeated_triangles(got) == repeated_triangles(ref) == _brute_repeated(t)
    np.testing.assert_array_equal(ref.boundary_vertices, _brute_boundary(t, len(v)))


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_direct_rows_are_the_tables_assembly(name, opencl_required):
    v, t = SURFACES[name]()
    V = np.random.default_rng(2).uniform(0.0, 2.0, len(v))
    direct = cotangent_direct(v, t.astype(np.int32), V)
    assert direct is not None
    S, mass = cotangent_assembly(v, t, V, backend="numpy")
    np.testing.assert_array_equal(direct.S.indptr, S.indptr)
    np.testing.assert_array_equal(direct.S.indices, S.indices)
    np.testing.assert_array_equal(_bits(direct.S.data), _bits(S.data))
    np.testing.assert_array_equal(_bits(direct.mass), _bits(mass))
    np.testing.assert_array_equal(direct.boundary, _brute_boundary(t, len(v)))
    assert direct.repeated == _brute_repeated(t)


def test_what_the_device_cannot_build_the_twin_does(opencl_required):
    v, t = graded_sphere(2, 4.0)
    bad = np.vstack([t, [[0, 0, 1]]])                    # a repeated index
    assert not build_topology(bad, len(v), backend="opencl").device
    assert cotangent_direct(v, bad.astype(np.int32)) is None
    # a fan of MAX_CORNERS + 1 triangles around vertex 0
    k = MAX_CORNERS + 1
    angle = 2 * np.pi * np.arange(k) / k
    fan_v = np.vstack([[0.0, 0, 0], np.column_stack([np.cos(angle), np.sin(angle), 0 * angle])])
    fan_t = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
    topo = build_topology(fan_t, len(fan_v), backend="opencl")
    ref = build_topology(fan_t, len(fan_v), backend="numpy")
    assert not topo.device
    np.testing.assert_array_equal(topo.indices, ref.indices)
    assert cotangent_direct(fan_v, fan_t.astype(np.int32)) is None
