"""``o3s.laplacian`` and ``o3s.schrodinger_operator`` are describe's operator, from any input;
Belkin's one-ring operator keeps its own names."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
import scipy.sparse.linalg as sla

import o3d_schrodinger as o3s

from conftest import icosphere, striped_colors


def _lowest(S, M, k):
    return np.sort(sla.eigsh(S, k, M, sigma=-1e-3, which="LM")[0])


def test_laplacian_has_the_spheres_spectrum_and_robust_laplacians_matrices():
    import robust_laplacian

    v, f = icosphere(3)
    K, M = o3s.laplacian(v, f, backend="numpy")
    vals = _lowest(K, M, 9)
    np.testing.assert_allclose(vals[1:4], 2.0, rtol=0.02)     # l = 1: l (l + 1) = 2
    np.testing.assert_allclose(vals[4:9], 6.0, rtol=0.03)     # l = 2: 6
    L, Mr = robust_laplacian.mesh_laplacian(v, f, mollify_factor=0.0)
    assert abs(K - L).max() <= 1e-12 * abs(L).max()
    np.testing.assert_allclose(M.diagonal(), Mr.diagonal(), rtol=1e-12)


def test_schrodinger_operator_is_describes(textured_sphere):
    v, f, c = textured_sphere
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    mesh.vertex_colors = o3d.utility.Vector3dVector(c)
    # (the tensor mesh stores its colours as float32: its own describe is the reference)
    for given in (mesh, o3d.t.geometry.TriangleMesh.from_legacy(mesh), (v, f, c)):
        d = o3s.describe(given, k=12, samples=10, backend="numpy")
        S, M = o3s.schrodinger_operator(*(given if isinstance(given, tuple) else (given,)),
                                        backend="numpy")
        np.testing.assert_allclose(_lowest(S, M, 12), d.eigenvalues, rtol=1e-10, atol=1e-12)
    K, M = o3s.laplacian(mesh, backend="numpy")
    plain = o3s.describe(mesh, potential="none", k=12, samples=10, backend="numpy")
    np.testing.assert_allclose(_lowest(K, M, 12)[1:], plain.eigenvalues[1:], rtol=1e-9)


def test_a_point_cloud_gets_describes_cloud_operator():
    v, f = icosphere(3)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(v))
    K, M = o3s.laplacian(cloud, backend="numpy")
    d = o3s.describe(cloud, potential="none", k=10, samples=10, backend="numpy")
    np.testing.assert_allclose(_lowest(K, M, 10)[1:], d.eigenvalues[1:], rtol=1e-9)


def test_a_bandwidth_argument_points_to_belkins_operator():
    v, f = icosphere(2)
    with pytest.raises(TypeError, match="belkin_laplacian"):
        o3s.laplacian(v, f, 0.01)
    L = o3s.belkin_laplacian(v, f, o3s.belkin_bandwidth(v, f), backend="numpy")
    assert L.shape == (len(v), len(v)) and o3s.bandwidth is o3s.belkin_bandwidth
    S = o3s.belkin_operator(v, f, o3s.belkin_bandwidth(v, f), np.ones(len(v)), backend="numpy")
    np.testing.assert_allclose((S - L).diagonal(), 1.0)
    np.testing.assert_allclose(striped_colors(v).shape, (len(v), 3))
