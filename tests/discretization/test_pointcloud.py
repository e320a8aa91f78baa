"""Point clouds through the same pipeline: operator invariants and agreement with the mesh."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
import scipy.sparse as sp

from o3d_schrodinger import compare, describe
from o3d_schrodinger.errors import DisconnectedOperatorWarning, MeshFileError, RepairWarning
from o3d_schrodinger.pipeline import describe_points
from o3d_schrodinger.discretization.pointcloud import point_gradient_norm, point_laplacian
from o3d_schrodinger.io.cloud import is_point_cloud

from conftest import icosphere

KW = dict(k=20, samples=20, bins=60, backend="numpy")


def bumpy(axes, *, subdivisions=3, seed=11):
    """An irregular ellipsoid (no symmetry: simple eigenvalues) with smooth grey stripes."""
    rng = np.random.default_rng(seed)
    v, f = icosphere(subdivisions)
    v = v * np.array(axes) * (1 + 0.05 * rng.standard_normal((len(v), 1)))
    z = v[:, 2] / np.abs(v[:, 2]).max()
    return v, f, np.repeat((0.5 + 0.4 * np.sin(3 * np.pi * z))[:, None], 3, axis=1)


def cloud_of(v, c=None):
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(v, dtype=float)))
    if c is not None:
        pc.colors = o3d.utility.Vector3dVector(np.asarray(c, dtype=float))
    return pc


def test_operator_is_symmetric_psd_with_zero_row_sums():
    rng = np.random.default_rng(1)
    p = rng.standard_normal((300, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    L, areas, h, s = point_laplacian(p, neighbors=10)
    assert abs(L - L.T).max() == 0
    np.testing.assert_allclose(np.asarray(L.sum(axis=1)).ravel(), 0, atol=1e-12 * abs(L).max())
    off = L - sp.diags(L.diagonal())
    assert off.max() <= 0
    assert np.linalg.eigvalsh(L.toarray()).min() > -1e-10 * abs(L).max()
    # local areas add up to about the sphere's area (4 pi) and the spacing is positive
    assert 0.7 * 4 * np.pi < areas.sum() < 1.3 * 4 * np.pi and h > 0 and s == h * h


def test_gradient_of_a_linear_texture_is_its_slope():
    # on a plane z = 0, I = 0.3 x + 0.4 y has |grad I| = 0.5 everywhere (least squares is exact)
    rng = np.random.default_rng(2)
    p = np.column_stack([rng.random((400, 2)), np.zeros(400)])
    g = point_gradient_norm(p, 0.3 * p[:, 0] + 0.4 * p[:, 1], neighbors=10)
    np.testing.assert_allclose(g, 0.5, rtol=1e-8)


@pytest.mark.parametrize("potential", ["none", "log-gradient"])
def test_point_cloud_signature_is_close_to_its_mesh(potential):
    v, f, c = bumpy([1.0, 0.8, 1.3])
    # no denoising: these stripes are clean, and smoothing weakens what tells the classes apart
    opts = dict(KW, potential=potential, smoothing=0.0)
    mesh = describe((v, f, c), **opts)
    cloud = describe(cloud_of(v, c), **opts)
    other = describe(bumpy([1.0, 0.8, 3.0], seed=12), **opts)
    assert cloud.params["input"] == "point cloud" and cloud.params["n_vertices"] == len(v)
    # the product's distance: Euclidean for these spectra, with their scale (area normalisation)
    d_same = compare(mesh, cloud)
    d_other = compare(mesh, other)
    assert d_same < 0.6 * d_other


def test_sphere_eigenvalues_follow_the_harmonics():
    # on the round sphere lambda_l is proportional to l (l + 1): the mean of the three l = 1
    # eigenvalues over the mean of the five l = 2 ones is 2 / 6
    v, _ = icosphere(3)
    d = describe(cloud_of(v), potential="none", k=10, samples=10, backend="numpy")
    ratio = d.eigenvalues[1:4].mean() / d.eigenvalues[4:9].mean()
    assert abs(ratio - 1 / 3) < 0.02
    # and the values themselves on the unit sphere: l (l + 1) = 2 and 6, the operator measured
    # as the Laplace-Beltrami operator (diffusivity 1), not up to a factor
    assert np.allclose(d.eigenvalues[1:4], 2.0, rtol=0.02)
    assert np.allclose(d.eigenvalues[4:9], 6.0, rtol=0.02)
    assert abs(d.params["diffusivity"] - 1.0) < 0.02


def test_uniformly_sampled_cloud_is_closer_to_its_mesh_than_another_class():
    v, f, c = bumpy([1.0, 0.8, 1.3])
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    m.vertex_colors = o3d.utility.Vector3dVector(c)
    o3d.utility.random.seed(0)
    pc = m.sample_points_uniformly(number_of_points=len(v))   # same density as the mesh
    mesh = describe((v, f, c), **KW)
    cloud = describe(pc, **KW)
    other = describe(bumpy([1.0, 0.8, 3.0], seed=12), **KW)
    assert compare(mesh, cloud) < compare(mesh, other)


def test_scale_invariance_and_files(tmp_path):
    v, _, c = bumpy([1.0, 0.8, 1.3], subdivisions=2)
    ref = describe(cloud_of(v, c), **KW)
    big = describe(cloud_of(v * 1e5, c), **KW)
    assert compare(ref, big) < 1e-6 * np.linalg.norm(ref.signature)
    for name in ("cloud.ply", "cloud.pcd", "cloud.xyzrgb"):
        path = tmp_path / name
        o3d.io.write_point_cloud(str(path), cloud_of(v, c))
        assert is_point_cloud(path)
        d = describe(path, **KW)
        assert d.params["source"] == str(path)
        # float32 storage in some formats: the spectra agree to float32 rounding
        assert compare(d, ref) < 1e-4 * np.linalg.norm(ref.signature)
    mesh_file = tmp_path / "mesh.ply"
    o3d.io.write_triangle_mesh(str(mesh_file), o3d.geometry.TriangleMesh.create_tetrahedron())
    assert not is_point_cloud(mesh_file)
    (tmp_path / "half.ply").write_bytes((tmp_path / "cloud.ply").read_bytes()[:1500])
    with pytest.raises(MeshFileError, match="half.ply: truncated"):
        describe(tmp_path / "half.ply", **KW)


def test_two_clusters_warn_and_keep_largest():
    v, _ = icosphere(2)
    small_v, _ = icosphere(1)
    p = np.vstack([v, small_v * 0.5 + [5, 0, 0]])
    with pytest.warns(DisconnectedOperatorWarning, match="2 connected components"):
        d = describe_points(cloud_of(p), potential="none", **KW)
    assert d.params["mesh_components"] == 2
    with pytest.warns(RepairWarning, match="kept the largest of 2"):
        d = describe_points(cloud_of(p), potential="none", keep_largest=True, **KW)
    assert d.params["n_vertices"] == len(v)
    np.testing.assert_array_equal(d.mesh.vertex_map, np.arange(len(v)))


def test_describe_each_on_a_point_cloud_equals_describe_points():
    """One point discretisation (neighbours, operator) for V = 0 and the texture potential: each
    description is describe_points', bit for bit."""
    from o3d_schrodinger.pipeline import Points, describe_each

    v, _, c = bumpy([1.0, 0.8, 1.3])
    sets = [dict(KW, potential="none"), dict(KW)]
    out = describe_each(Points(cloud_of(v, c), neighbors=12), sets)
    for opts, (desc, _) in zip(sets, out):
        ref = describe_points(cloud_of(v, c), neighbors=12, **opts)
        assert desc.params["input"] == "point cloud"
        assert np.array_equal(desc.signature, ref.signature)
        assert np.array_equal(desc.eigenvalues, ref.eigenvalues)
