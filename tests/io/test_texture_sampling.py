"""Open3D's texture gap (issue 31, item 10): ``o3s.vertex_colors`` bakes a UV texture into
vertex colours as ``describe`` does, and ``o3s.sample_points`` draws coloured points from a
textured mesh (Open3D's own samplers drop the texture)."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

import o3d_schrodinger as o3s
from o3d_schrodinger.errors import InvalidTextureError
from textured import latitude_v, stripe, uv_sphere, write_obj  # noqa: E402


@pytest.fixture(scope="module")
def striped_obj(tmp_path_factory):
    """A lat-long sphere whose image holds the grey level stripe(v), as OBJ + MTL + PNG."""
    V, F, UV = uv_sphere()
    H = 512
    rows = stripe((np.arange(H) + 0.5)[::-1] / H)            # row 0 (top) holds v ~ 1
    return write_obj(tmp_path_factory.mktemp("tex"), V, F, UV, rows)


def _grey_at(points):
    """The texture's grey level at points on (or near) the unit sphere: stripe(latitude)."""
    return stripe(latitude_v(points / np.linalg.norm(points, axis=1, keepdims=True)))


def test_open3d_drops_the_texture_and_the_sampler_keeps_it(striped_obj):
    mesh = o3d.io.read_triangle_mesh(str(striped_obj))
    assert mesh.has_triangle_uvs() and not mesh.has_vertex_colors()
    assert not mesh.sample_points_uniformly(500).has_colors()   # the gap
    cloud = o3s.sample_points(mesh, 500)
    assert isinstance(cloud, o3d.geometry.PointCloud) and cloud.has_colors()


def test_vertex_colors_are_describes_colours(striped_obj):
    mesh = o3d.io.read_triangle_mesh(str(striped_obj))
    colours = o3s.vertex_colors(mesh)
    assert colours.shape == (len(mesh.vertices), 3)
    d = o3s.describe(str(striped_obj), k=12, samples=8)
    np.testing.assert_allclose(colours[d.vertex_map], d.mesh.colors, atol=1e-12)
    v = np.asarray(mesh.vertices)
    away = np.abs(latitude_v(v) - 0.5) < 0.45                # poles: one-sided Voronoi cells
    np.testing.assert_allclose(colours[away, 0], _grey_at(v[away]), atol=0.02)
    tensor = o3d.t.io.read_triangle_mesh(str(striped_obj))
    np.testing.assert_allclose(o3s.vertex_colors(tensor), colours, atol=1e-12)
    np.testing.assert_allclose(o3s.vertex_colors(striped_obj), colours, atol=1e-12)


def test_vertex_colors_choose_like_describe():
    mesh = o3d.geometry.TriangleMesh.create_sphere(1.0, 10)
    with pytest.raises(InvalidTextureError, match="no UV texture"):
        o3s.vertex_colors(mesh)
    mesh.paint_uniform_color([0.2, 0.4, 0.6])
    np.testing.assert_allclose(o3s.vertex_colors(mesh), np.tile([0.2, 0.4, 0.6], (len(mesh.vertices), 1)))
    with pytest.raises(InvalidTextureError, match="vertex colours"):
        o3s.vertex_colors(mesh, from_texture=True)
    with pytest.raises(TypeError, match="TriangleMesh"):
        o3s.vertex_colors(np.zeros((3, 3)))


@pytest.mark.parametrize("method", ["uniform", "poisson"])
def test_sampled_points_carry_the_texture_at_their_place(striped_obj, method):
    mesh = o3d.io.read_triangle_mesh(str(striped_obj))
    cloud = o3s.sample_points(mesh, 3000, method=method)
    p, c, nrm = (np.asarray(x) for x in (cloud.points, cloud.colors, cloud.normals))
    assert p.shape == c.shape == nrm.shape == (3000, 3)
    r = np.linalg.norm(p, axis=1)
    assert r.max() <= 1 + 1e-9 and r.min() > np.cos(np.pi / 24) - 1e-9   # on the triangles
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", nrm, p) > 0)                      # outward
    err = np.abs(c[:, 0] - _grey_at(p))
    assert np.median(err) < 0.003 and err.max() < 0.02    # the image's value there
    np.testing.assert_array_equal(c[:, 0], c[:, 1])


def test_poisson_disk_samples_are_spread_evenly(striped_obj):
    mesh = o3d.io.read_triangle_mesh(str(striped_obj))
    nearest = {}
    for method in ("uniform", "poisson"):
        p = np.asarray(o3s.sample_points(mesh, 2000, method=method).points)
        nearest[method] = cKDTree(p).query(p, 2)[0][:, 1]
    spacing = np.sqrt(4 * np.pi / 2000)
    assert nearest["poisson"].min() > 0.4 * spacing > 10 * nearest["uniform"].min()
    assert nearest["poisson"].std() < 0.5 * nearest["uniform"].std()


def test_uniform_samples_are_area_weighted():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 0, 0], [8, 0, 0], [5, 2, 0]], float)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v),
                                     o3d.utility.Vector3iVector([[0, 1, 2], [3, 4, 5]]))
    mesh.vertex_colors = o3d.utility.Vector3dVector(np.column_stack([v[:, 0] / 8, v[:, 1] / 2,
                                                                     np.zeros(6)]))
    p = np.asarray(o3s.sample_points(mesh, 20000, seed=3).points)
    share = np.mean(p[:, 0] < 2)                          # areas 0.5 and 3
    assert abs(share - 0.5 / 3.5) < 4 * np.sqrt(share * (1 - share) / 20000)
    first = p[p[:, 0] < 2]                                # uniform inside a triangle too:
    corner = np.mean(first[:, 0] + first[:, 1] < 0.5)     # the corner at 0, a quarter of it
    assert abs(corner - 0.25) < 4 * np.sqrt(0.25 * 0.75 / len(first))
    cloud = o3s.sample_points(mesh, 500, seed=3)
    q, c = np.asarray(cloud.points), np.asarray(cloud.colors)
    np.testing.assert_allclose(c[:, 0], q[:, 0] / 8, atol=1e-12)   # linear colours, linear field
    np.testing.assert_allclose(c[:, 1], q[:, 1] / 2, atol=1e-12)


def test_samples_are_reproducible_and_options_checked(striped_obj):
    mesh = o3d.io.read_triangle_mesh(str(striped_obj))
    a, b = o3s.sample_points(mesh, 300, seed=7), o3s.sample_points(mesh, 300, seed=7)
    np.testing.assert_array_equal(np.asarray(a.points), np.asarray(b.points))
    assert not np.array_equal(np.asarray(a.points),
                              np.asarray(o3s.sample_points(mesh, 300, seed=8).points))
    tensor = o3s.sample_points(o3d.t.io.read_triangle_mesh(str(striped_obj)), 300, seed=7,
                               tensor=True)
    assert isinstance(tensor, o3d.t.geometry.PointCloud)
    np.testing.assert_allclose(tensor.point.colors.numpy(), np.asarray(a.colors), atol=1e-6)
    assert not o3s.sample_points(mesh, 10, normals=False).has_normals()
    for bad in (dict(n=0), dict(n=1.5), dict(n=10, method="grid"), dict(n=10, init_factor=0.5)):
        with pytest.raises(ValueError):
            o3s.sample_points(mesh, **bad)
