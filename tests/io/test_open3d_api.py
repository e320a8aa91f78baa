"""Both Open3D APIs in (legacy and tensor geometry), Open3D geometry out (Description.to_open3d)."""

from __future__ import annotations

import warnings

import numpy as np
import open3d as o3d
import pytest

import o3d_schrodinger as o3s
from conftest import icosphere, striped_colors
from o3d_schrodinger.export import MARKER_COLOR, field_values, source_vertex, to_open3d
from o3d_schrodinger.io.mesh import as_mesh
from o3d_schrodinger.io.o3d_tensor import class_path
from o3d_schrodinger.io.cloud import as_points, is_point_cloud
from textured import uv_sphere, write_obj  # noqa: E402

SMALL = dict(k=12, samples=8, signature="histogram")


def legacy_mesh(subdivisions=2):
    v, f = icosphere(subdivisions)
    v = v.astype(np.float32).astype(np.float64)      # what a float32 tensor holds exactly
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    m.vertex_colors = o3d.utility.Vector3dVector(striped_colors(v))
    return m


def legacy_cloud(n=400, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    p = p.astype(np.float32).astype(np.float64)
    c = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    c.colors = o3d.utility.Vector3dVector(striped_colors(p))
    return c


@pytest.fixture(scope="module")
def mesh_description():
    return o3s.describe(legacy_mesh(), **SMALL)


# --------------------------------------------------------------------------- tensor API in
def test_tensor_mesh_gives_the_same_arrays_and_signature():
    legacy = legacy_mesh()
    tensor = o3d.t.geometry.TriangleMesh.from_legacy(legacy)
    a, b = as_mesh(legacy), as_mesh(tensor)
    np.testing.assert_array_equal(b.vertices, a.vertices)
    np.testing.assert_array_equal(b.triangles, a.triangles)
    np.testing.assert_allclose(b.colors, a.colors, atol=1e-6)
    assert b.source == "<t.geometry.TriangleMesh>"
    da, db = o3s.describe(legacy, **SMALL), o3s.describe(tensor, **SMALL)
    np.testing.assert_allclose(db.eigenvalues, da.eigenvalues, rtol=1e-6)
    np.testing.assert_array_equal(db.samples, da.samples)
    assert o3s.emd(da.signature, db.signature) < 0.05


def test_tensor_mesh_uint8_colours_and_no_colours():
    legacy = legacy_mesh(1)
    tensor = o3d.t.geometry.TriangleMesh.from_legacy(legacy)
    c8 = (np.asarray(legacy.vertex_colors) * 255).round().astype(np.uint8)
    tensor.vertex.colors = o3d.core.Tensor(c8)
    np.testing.assert_allclose(as_mesh(tensor).colors, c8 / 255.0)
    del tensor.vertex.colors
    assert as_mesh(tensor).colors is None
    with pytest.raises(o3s.InvalidTextureError, match="t.geometry.TriangleMesh.*no vertex colours"):
        o3s.describe(tensor, **SMALL)


def test_tensor_mesh_is_not_modified():
    tensor = o3d.t.geometry.TriangleMesh.from_legacy(legacy_mesh(1))
    before = tensor.vertex.positions.numpy().copy()
    md = as_mesh(tensor)
    md.vertices[:] = 0.0
    np.testing.assert_array_equal(tensor.vertex.positions.numpy(), before)


def test_tensor_mesh_uv_texture_from_the_material(tmp_path):
    V, F, UV = uv_sphere(12, 24)
    rows = np.r_[np.ones(32), np.zeros(32)]                  # top half of the image white
    path = write_obj(tmp_path, V, F, UV, rows)
    tensor = o3d.t.io.read_triangle_mesh(str(path))
    assert "colors" not in tensor.vertex and "texture_uvs" in tensor.triangle
    with warnings.catch_warnings():
        warnings.simplefilter("error", o3s.RepairWarning)   # UV seams are normal: no warning
        md = as_mesh(tensor)                                # the reader splits some seams too
    assert any("UV texture's seams" in r for r in md.repairs)   # but they are recorded
    v = np.arccos(np.clip(-md.vertices[:, 2], -1, 1)) / np.pi     # 0 south .. 1 north
    assert np.all(md.colors[v > 0.6] > 0.99) and np.all(md.colors[v < 0.4] < 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error", o3s.RepairWarning)
        legacy = as_mesh(path)                               # legacy splits the seams
    assert any("UV texture's seams" in r for r in legacy.repairs)
    # the same colour at the same position, whichever API read the file
    key = {tuple(np.round(p, 5)): c for p, c in zip(legacy.vertices, legacy.colors)}
    ours = np.array([key[tuple(np.round(p, 5))] for p in md.vertices])
    np.testing.assert_allclose(md.colors, ours, atol=1e-6)


def test_tensor_point_cloud_is_a_point_cloud():
    legacy = legacy_cloud()
    tensor = o3d.t.geometry.PointCloud.from_legacy(legacy)
    assert is_point_cloud(tensor) and is_point_cloud(legacy)
    a, b = as_points(legacy), as_points(tensor)
    np.testing.assert_allclose(b.vertices, a.vertices, atol=1e-6)
    np.testing.assert_allclose(b.colors, a.colors, atol=1e-6)
    assert b.source == "<t.geometry.PointCloud>"
    da, db = o3s.describe(legacy, **SMALL), o3s.describe(tensor, **SMALL)
    assert db.mesh.triangles.shape == (0, 3)
    np.testing.assert_allclose(db.eigenvalues, da.eigenvalues, rtol=1e-4)


def test_wrong_types_name_the_full_class_path():
    tensor_cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(np.zeros((5, 3))))
    with pytest.raises(TypeError, match=r"got open3d\.[a-z.]*t\.geometry\.PointCloud$"):
        as_mesh(tensor_cloud)
    with pytest.raises(TypeError, match=r"got open3d\.[a-z.]*\bgeometry\.TriangleMesh$") as info:
        as_points(legacy_mesh(1))
    assert ".t.geometry" not in str(info.value).split("got ")[-1]
    with pytest.raises(TypeError, match=r"got builtins\.dict|got dict"):
        as_mesh({})
    assert class_path(o3d.t.geometry.TriangleMesh()).endswith("t.geometry.TriangleMesh")


def test_empty_tensor_point_cloud_is_a_clear_error():
    with pytest.raises(o3s.InvalidMeshError, match="t.geometry.PointCloud.*0 distinct points"):
        as_points(o3d.t.geometry.PointCloud())


# --------------------------------------------------------------------------- Open3D out
@pytest.mark.parametrize("field", ["texture", "potential", "kernel", "distance", "sources"])
def test_to_open3d_legacy_fields(mesh_description, field):
    d = mesh_description
    plain = d.to_open3d(field)                       # by default the described mesh, no more
    assert isinstance(plain, o3d.geometry.TriangleMesh)
    assert len(plain.vertices) == d.mesh.n and len(plain.triangles) == len(d.mesh.triangles)
    np.testing.assert_array_equal(np.asarray(plain.triangles), d.mesh.triangles)
    m = d.to_open3d(field, markers="auto")           # markers merged only when asked
    n = d.mesh.n
    assert len(m.vertices) >= n and m.has_vertex_colors() and m.has_vertex_normals()
    np.testing.assert_allclose(np.asarray(m.vertices)[:n], d.mesh.vertices)
    c = np.asarray(m.vertex_colors)
    assert c.min() >= 0 and c.max() <= 1
    spheres = d.markers(field)
    assert len(m.vertices) == n + sum(len(s.vertices) for s in spheres)
    if field == "texture":
        assert len(m.vertices) == n
        np.testing.assert_allclose(c, d.mesh.colors)
    if field in ("kernel", "distance"):              # one cyan sphere at the source
        extra = np.asarray(m.vertices)[n:]
        assert len(extra) > 0 and np.allclose(c[n:], MARKER_COLOR)
        src = d.mesh.vertices[d.samples[0]]
        assert np.linalg.norm(extra.mean(axis=0) - src) < 1e-6
    if field == "sources":
        assert len(m.vertices) > n + len(d.samples)


def test_kernel_colours_follow_the_kernel(mesh_description):
    d = mesh_description
    values, info = field_values(d, "kernel", t0=0.005)
    assert info["source"] == d.samples[0] and values.max() == pytest.approx(1.0)
    assert np.argmax(values) == d.samples[0]
    m = d.to_open3d("kernel", t0=0.005, markers="none")
    lum = np.asarray(m.vertex_colors) @ [0.299, 0.587, 0.114]
    hot, cold = np.argsort(values)[-10:], np.argsort(values)[:10]
    assert lum[hot].mean() > lum[cold].mean() + 0.3   # inferno: bright where the heat is
    dist, info = field_values(d, "distance")
    assert dist[d.samples[0]] == 0 and "RMS" in info["label"]


def test_to_open3d_write_and_read_back(mesh_description, tmp_path):
    d = mesh_description
    m = d.to_open3d("potential")
    path = str(tmp_path / "potential.ply")
    assert o3d.io.write_triangle_mesh(path, m)
    back = o3d.io.read_triangle_mesh(path)
    assert len(back.vertices) == len(m.vertices) and len(back.triangles) == len(m.triangles)
    np.testing.assert_allclose(np.asarray(back.vertex_colors), np.asarray(m.vertex_colors),
                               atol=1 / 255 + 1e-9)
    # what came back can be described again (the texture is the potential's colours)
    assert o3s.describe(path, **SMALL).signature.shape == (120,)


def test_to_open3d_tensor_mesh_and_write(mesh_description, tmp_path):
    d = mesh_description
    t = d.to_open3d("distance", tensor=True)
    assert isinstance(t, o3d.t.geometry.TriangleMesh)
    raw = t.vertex["distance"].numpy()[:, 0]
    n = d.mesh.n
    np.testing.assert_allclose(raw[:n], field_values(d, "distance")[0], rtol=1e-5, atol=1e-6)
    assert np.all(np.isnan(raw[n:]))
    path = str(tmp_path / "distance.ply")
    assert o3d.t.io.write_triangle_mesh(path, t)
    back = o3d.t.io.read_triangle_mesh(path)
    assert back.vertex.positions.shape[0] == t.vertex.positions.shape[0]


def test_to_open3d_point_cloud(tmp_path):
    d = o3s.describe(legacy_cloud(), **SMALL)
    assert len(d.to_open3d("kernel").points) == d.mesh.n   # the described cloud by default
    pc = d.to_open3d("kernel", markers="auto")
    assert isinstance(pc, o3d.geometry.PointCloud) and len(pc.points) > d.mesh.n
    path = str(tmp_path / "kernel.ply")
    assert o3d.io.write_point_cloud(path, pc)
    assert len(o3d.io.read_point_cloud(path).points) == len(pc.points)
    tpc = d.to_open3d("potential", tensor=True, markers="none")
    assert isinstance(tpc, o3d.t.geometry.PointCloud)
    assert tpc.point["potential"].shape[0] == d.mesh.n


def test_to_open3d_source_is_a_described_vertex(mesh_description):
    d = mesh_description
    assert source_vertex(d, 5) == 5 and source_vertex(d) == d.samples[0]
    _, info = field_values(d, "kernel", source=5)
    assert info["source"] == 5


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(field="colour"), ValueError, "field must be one of"),
    (dict(field="kernel", markers="all"), ValueError, "markers must be"),
    (dict(field="kernel", source=10 ** 6), ValueError, r"source must be a vertex index in \[0, "),
    (dict(field="kernel", source=1.5), TypeError, "integer vertex index, got float"),
    (dict(field="kernel", t=-1.0), ValueError, "t must be positive"),
])
def test_to_open3d_errors(mesh_description, kwargs, error, match):
    with pytest.raises(error, match=match):
        to_open3d(mesh_description, **kwargs)


def test_to_open3d_needs_eigenvectors_and_colours():
    d = o3s.describe(legacy_mesh(1), keep_eigenvectors=False, **SMALL)
    with pytest.raises(ValueError, match="keep_eigenvectors=True"):
        d.to_open3d("kernel")
    v, f = icosphere(1)
    plain = o3s.describe((v, f), potential="none", **SMALL)
    with pytest.raises(ValueError, match="no colours"):
        plain.to_open3d("texture")
    grey = plain.to_open3d("sources")
    assert np.allclose(np.asarray(grey.vertex_colors)[:plain.mesh.n], 0.7)
