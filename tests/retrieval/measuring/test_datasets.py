"""The embedded data set: valid meshes, near-isometric poses, horse and zebra share geometry."""

from __future__ import annotations

import csv
from collections import Counter

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from o3d_schrodinger.retrieval.measuring.datasets import CLASSES, Shape, embedded_dataset, write_dataset
from o3d_schrodinger.io.mesh import as_mesh


@pytest.fixture(scope="module")
def shapes():
    return embedded_dataset()


def by_name(shapes):
    return {s.name: s for s in shapes}


def edge_graph(v, t):
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    return sp.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(len(v), len(v))).tocsr()


def test_classes_sizes_and_ranges(shapes):
    counts = Counter(s.label for s in shapes)
    assert len(counts) >= 5 and set(counts) == set(CLASSES)
    assert min(counts.values()) >= 4
    assert len({s.name for s in shapes}) == len(shapes)
    for s in shapes:
        assert isinstance(s, Shape)
        assert 1000 <= s.vertices.shape[0] <= 3000, s.name
        assert s.vertices.shape[1] == 3 and s.triangles.shape[1] == 3
        assert s.colors.shape == s.vertices.shape
        assert s.colors.min() >= 0.0 and s.colors.max() <= 1.0
        assert np.isfinite(s.vertices).all()


def test_meshes_are_clean_closed_single_components(shapes):
    # filterwarnings=error: any repair warning from as_mesh fails the test
    for s in shapes:
        md = as_mesh(s.to_open3d(), need_colors=True)
        assert md.repairs == () and md.components == 1 and md.n == len(s.vertices), s.name
        m = s.to_open3d()
        assert m.is_watertight() and m.is_orientable(), s.name
        # Euler characteristic of a sphere: the tubes are closed genus-0 surfaces
        t = s.triangles
        edges = np.unique(np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1),
                          axis=0)
        assert len(s.vertices) - len(edges) + len(t) == 2, s.name


@pytest.mark.parametrize("name", ["horse2", "snake3", "caterpillar1", "gourd1"])
def test_bent_poses_do_not_self_intersect(shapes, name):
    assert not by_name(shapes)[name].to_open3d().is_self_intersecting()


def test_outward_orientation(shapes):
    for s in shapes:
        v, t = s.vertices, s.triangles
        vol = np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6
        assert vol > 0, s.name


def test_horse_and_zebra_share_geometry_not_texture(shapes):
    named = by_name(shapes)
    poses = [s.name[len("horse"):] for s in shapes if s.label == "horse"]
    assert poses
    for p in poses:
        h, z = named[f"horse{p}"], named[f"zebra{p}"]
        assert np.array_equal(h.vertices, z.vertices) and np.array_equal(h.triangles, z.triangles)
        assert not np.allclose(h.colors, z.colors)
    # zebra: sharp black/white stripes; horse: a smooth colouring (small jumps across edges)
    h, z = named["horse0"], named["zebra0"]
    e = np.concatenate([h.triangles[:, [0, 1]], h.triangles[:, [1, 2]]])
    luma = np.array([0.299, 0.587, 0.114])
    jump_h = np.abs(np.diff((h.colors @ luma)[e], axis=1))
    jump_z = np.abs(np.diff((z.colors @ luma)[e], axis=1))
    assert np.ptp(z.colors @ luma) > 0.8
    assert jump_z.max() > 0.3 and jump_h.max() < 0.05
    assert jump_z.mean() > 5 * jump_h.mean()


def test_poses_are_near_isometric_but_really_bent(shapes):
    for label in CLASSES:
        members = [s for s in shapes if s.label == label]
        rest = members[0]
        src = np.linspace(0, len(rest.vertices) - 1, 6).astype(int)
        g0 = dijkstra(edge_graph(rest.vertices, rest.triangles), indices=src)
        e0 = np.linalg.norm(rest.vertices[src][:, None] - rest.vertices[None], axis=2)
        bent = 0.0
        for s in members[1:]:
            assert np.array_equal(s.triangles, rest.triangles)     # same connectivity, same order
            g = dijkstra(edge_graph(s.vertices, s.triangles), indices=src)
            rel = np.abs(g - g0)[g0 > 0] / g0[g0 > 0]
            # graph geodesics from 6 sources change by a few per cent (the inner side of a bend
            # shortens), edges by at most ~MAX_BEND
            assert np.median(rel) < 0.05 and np.percentile(rel, 95) < 0.10, s.name
            l0 = np.linalg.norm(np.diff(rest.vertices[rest.triangles[:, :2]], axis=1), axis=2)
            l1 = np.linalg.norm(np.diff(s.vertices[s.triangles[:, :2]], axis=1), axis=2)
            assert np.abs(l1 / l0 - 1).max() < 0.15, s.name
            e = np.linalg.norm(s.vertices[src][:, None] - s.vertices[None], axis=2)
            far = e0 > 0.25 * e0.max()
            bent = max(bent, (np.abs(e - e0)[far] / e0[far]).max())
        assert bent > 0.05, f"{label}: poses hardly differ from the rest pose"


def test_deterministic_and_seeded():
    a, b = embedded_dataset(seed=3), embedded_dataset(seed=3)
    for x, y in zip(a, b):
        assert x.name == y.name
        assert np.array_equal(x.vertices, y.vertices) and np.array_equal(x.colors, y.colors)
    c = embedded_dataset(seed=4)
    assert any(not np.array_equal(x.vertices, y.vertices) for x, y in zip(a, c))
    assert len(embedded_dataset(poses=5)) == 5 * len(CLASSES)


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_bad_pose_count(bad):
    with pytest.raises(ValueError, match="poses must be a positive integer"):
        embedded_dataset(poses=bad)


def test_to_open3d_is_a_fresh_copy(shapes):
    s = shapes[0]
    m = s.to_open3d()
    assert np.allclose(np.asarray(m.vertex_colors), s.colors)
    np.asarray(m.vertices)[:] = 0.0
    assert np.ptp(s.vertices) > 0 and np.ptp(np.asarray(s.to_open3d().vertices)) > 0


def test_write_dataset_round_trip(tmp_path, shapes):
    import open3d as o3d

    folder = write_dataset(tmp_path / "data")
    assert folder == tmp_path / "data"
    with open(folder / "labels.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["file"] for r in rows] == [f"{s.name}.ply" for s in shapes]
    assert [r["class"] for r in rows] == [s.label for s in shapes]
    for s in (shapes[0], shapes[-1]):
        m = o3d.io.read_triangle_mesh(str(folder / f"{s.name}.ply"))
        assert np.allclose(np.asarray(m.vertices), s.vertices)
        assert np.array_equal(np.asarray(m.triangles), s.triangles)
        assert np.abs(np.asarray(m.vertex_colors) - s.colors).max() <= 0.5 / 255 + 1e-9
