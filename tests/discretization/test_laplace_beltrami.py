"""The default operator against facts nobody here wrote: the unit sphere's spectrum on irregular
triangulations, its spherical harmonics, Weyl's law, an independent library's matrices."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from o3d_schrodinger import describe
from o3d_schrodinger.discretization.operators import (cotangent_assembly, cotangent_laplacian,
                                                      cotangent_operator, vertex_gradient_norm)
from o3d_schrodinger.spectral.spectrum import eigenpairs

from surfaces import edge_ratio, graded_sphere, harmonics, icosphere, latlong_sphere, principal_angles_deg

#: l(l+1) with multiplicity 2l+1, l = 0..3
SPHERE = np.repeat([0.0, 2.0, 6.0, 12.0], [1, 3, 5, 7])

SPHERES = {
    "latlong": lambda: latlong_sphere(24, 48),      # 1106 vertices, slivers at the poles
    "graded": lambda: graded_sphere(4, 4.0),        # 2562 vertices, edges 22:1
}


@pytest.fixture(params=sorted(SPHERES), scope="module")
def sphere_pairs(request):
    v, t = SPHERES[request.param]()
    K, mass = cotangent_assembly(v, t, backend="numpy")
    vals, vecs = eigenpairs(K, 17, mass, method="block")
    return request.param, v, t, K, mass, vals, vecs


def test_spheres_are_irregular():
    v, t = latlong_sphere(24, 48)
    assert len(v) == 1106 and edge_ratio(v, t) > 10
    v, t = graded_sphere(4, 4.0)
    assert len(v) == 2562 and edge_ratio(v, t) > 20


def test_unit_sphere_eigenvalues_are_l_l_plus_1(sphere_pairs):
    name, *_, vals, _ = sphere_pairs
    assert abs(vals[0]) < 1e-9
    rel = np.abs(vals[1:16] / SPHERE[1:16] - 1.0)
    assert rel.max() < 0.03, (name, vals[:16].round(4).tolist())


def test_unit_sphere_eigenspaces_are_spherical_harmonics(sphere_pairs):
    name, v, _, _, mass, _, vecs = sphere_pairs
    assert principal_angles_deg(vecs[:, 1:4], harmonics(v, 1), mass).max() < 5.0, name
    assert principal_angles_deg(vecs[:, 4:9], harmonics(v, 2), mass).max() < 5.0, name


def test_eigenvectors_are_mass_orthonormal_with_small_residual(sphere_pairs):
    _, _, _, K, mass, vals, vecs = sphere_pairs
    gram = vecs.T @ (mass[:, None] * vecs)
    np.testing.assert_allclose(gram, np.eye(len(vals)), atol=1e-10)
    residual = K @ vecs - (mass[:, None] * vecs) * vals
    assert np.abs(residual).max() < 1e-8 * np.abs(K.diagonal()).max()


def test_block_solver_matches_dense_generalised_lapack():
    """The block Krylov path (not the dense one) against scipy's dense generalised solver."""
    import scipy.linalg as sla

    v, t = latlong_sphere(24, 48)
    rng = np.random.default_rng(3)
    V = 20.0 * rng.random(len(v))
    S, mass = cotangent_assembly(v, t, V, backend="numpy")
    vals, vecs = eigenpairs(S, 20, mass, method="block", shift=float(V.min()) - 0.1)
    ref = sla.eigh(S.toarray(), np.diag(mass), eigvals_only=True, subset_by_index=[0, 19])
    np.testing.assert_allclose(vals, ref, rtol=1e-10)


def test_matrices_equal_robust_laplacian_on_a_delaunay_mesh(backend):
    """robust-laplacian (geometry-central) with no mollification builds the cotangent matrix of the
    intrinsic Delaunay triangulation; an icosphere is Delaunay already, so the two must agree.
    Both backends (the ``backend`` fixture: OpenCL must run in CI, skips with its reason
    elsewhere)."""
    import robust_laplacian  # the test extra installs it
    for v, t in (icosphere(3), latlong_sphere(12, 24)):
        L, M = robust_laplacian.mesh_laplacian(v, t, mollify_factor=0.0)
        K, ours = cotangent_laplacian(v, t, backend=backend)
        assert abs(K - L).max() <= 1e-12 * abs(L).max()
        np.testing.assert_allclose(ours.diagonal(), M.diagonal(), rtol=1e-12)


def _nonmanifold_with_boundary():
    """A fan of three triangles on one edge (non-manifold), plus a boundary strip and an obtuse
    triangle."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1],
                  [2.0, 0.1, 0], [3.5, 0.3, 0.2], [1.5, 1.5, 0.1]], dtype=float)
    t = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 5, 2], [5, 6, 7], [2, 5, 7]])
    return v, t


@pytest.mark.parametrize("make", [_nonmanifold_with_boundary, lambda: latlong_sphere(8, 16),
                                  lambda: graded_sphere(2, 4.0)])
def test_opencl_and_numpy_agree(make, opencl_required):
    v, t = make()
    V = np.linspace(0.0, 3.0, len(v))
    S_np, m_np = cotangent_operator(v, t, V, backend="numpy")
    S_cl, m_cl = cotangent_operator(v, t, V, backend="opencl")
    # the same terms summed in the same order: bit for bit
    assert np.array_equal(S_np.indptr, S_cl.indptr) and np.array_equal(S_np.indices, S_cl.indices)
    assert np.array_equal(S_np.data, S_cl.data)
    assert np.array_equal(m_cl.diagonal(), m_np.diagonal())
    intensity = np.cos(3.0 * v[:, 0]) + v[:, 1] ** 2
    assert np.array_equal(vertex_gradient_norm(v, t, intensity, backend="opencl"),
                          vertex_gradient_norm(v, t, intensity, backend="numpy"))


def test_hand_computed_nonmanifold_fan():
    """Three triangles on edge 0-1 sum their three opposite half-cotangents; K stays PSD."""
    v, t = _nonmanifold_with_boundary()
    K, mass = cotangent_assembly(v, t, backend="numpy")

    def half_cot(a, b, c):      # at corner a
        e1, e2 = v[b] - v[a], v[c] - v[a]
        return 0.5 * np.dot(e1, e2) / np.linalg.norm(np.cross(e1, e2))

    expected = half_cot(2, 0, 1) + half_cot(3, 0, 1) + half_cot(4, 0, 1)
    assert K[0, 1] == pytest.approx(-expected, rel=1e-14)
    np.testing.assert_allclose(np.asarray(K.sum(axis=1)).ravel(), 0.0, atol=1e-14)
    assert np.linalg.eigvalsh(K.toarray()).min() > -1e-12
    assert abs(K - K.T).max() == 0
    areas = 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)
    assert mass.sum() == pytest.approx(areas.sum(), rel=1e-14)


def test_obtuse_triangles_give_negative_weights_but_a_psd_operator():
    v, t = latlong_sphere(10, 40)           # long thin pole triangles: obtuse angles
    K, _ = cotangent_laplacian(v, t, backend="numpy")
    off = sp.triu(K, 1).data
    assert (off > 0).any()                  # a positive off-diagonal = a negative weight
    assert np.linalg.eigvalsh(K.toarray()).min() > -1e-10


def test_degenerate_triangle_adds_nothing():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 1e-15, 0]], dtype=float)
    K1, m1 = cotangent_laplacian(v, [[0, 1, 2]], backend="numpy")
    K2, m2 = cotangent_laplacian(v, [[0, 1, 2], [0, 3, 1]], backend="numpy")
    np.testing.assert_allclose(K2.toarray(), K1.toarray(), atol=0)
    assert m2.diagonal()[3] == 0.0 and np.all(np.isfinite(K2.data))


def test_cotangent_diffusivity_is_exactly_one():
    from o3d_schrodinger.discretization.operators import diffusivity

    v, t = graded_sphere(3, 4.0)
    K, mass = cotangent_laplacian(3.7 * v, t, backend="numpy")
    assert diffusivity(K, 3.7 * v, mass) == pytest.approx(1.0, abs=1e-12)


def test_describe_spectrum_is_scale_invariant_and_sphere_like():
    v, t = graded_sphere(3, 3.0)
    a = describe((v, t), potential="none", k=20, samples=20, signature="both", backend="numpy")
    b = describe((1e3 * v, t), potential="none", k=20, samples=20, signature="both", backend="numpy")
    # the zero mode's eigenvalue is round-off of the operator's norm: absolute tolerance
    scale = float(np.abs(b.signature).max())
    np.testing.assert_allclose(a.signature, b.signature, rtol=1e-7, atol=1e-9 * scale)
    np.testing.assert_allclose(a.eigenvalues[1:4], 2.0, rtol=0.03)
    np.testing.assert_allclose(b.eigenvalues[1:4], 2e-6, rtol=0.03)
    assert a.params["operator"] == "cotangent" and a.params["signature"] == "both"


def _random_sphere_points(n=3000, seed=0):
    p = np.random.default_rng(seed).standard_normal((n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def test_point_cloud_operator_has_the_sphere_spectrum_and_area():
    """Uniform random points (no mesh): the local-triangulation operator recovers the unit
    sphere's area and its first eigenvalues, as robust-laplacian's point-cloud operator does."""
    from o3d_schrodinger.discretization.pointcloud import cloud_operator

    p = _random_sphere_points()
    K, mass, _, _ = cloud_operator(p, backend="numpy")
    assert mass.sum() == pytest.approx(4 * np.pi, rel=0.01)
    vals, _ = eigenpairs(K, 16, mass, method="block")
    np.testing.assert_allclose(vals[1:16], SPHERE[1:16], rtol=0.08)
    import robust_laplacian  # the test extra installs it
    import scipy.sparse.linalg as sla

    L, M = robust_laplacian.point_cloud_laplacian(p)
    ref = np.sort(sla.eigsh(L, 16, M, sigma=-0.01)[0])
    np.testing.assert_allclose(vals[1:16], ref[1:16], rtol=0.08)


def test_point_cloud_signature_matches_its_mesh():
    """A cloud drawn from a mesh gets nearly the mesh's spectrum and signature: nearer to it than
    the same surface with another texture pattern is."""
    import open3d as o3d

    from o3d_schrodinger.retrieval.measuring.fairsets import paint_pattern

    v, t = icosphere(5)                       # 10k vertices
    v = v * [1.0, 0.8, 0.6]
    c = paint_pattern(v, t, "stripes-x", rng=1)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t))
    mesh.vertex_colors = o3d.utility.Vector3dVector(c)
    o3d.utility.random.seed(0)
    cloud = mesh.sample_points_poisson_disk(4000)
    kw = dict(k=30, samples=50, backend="numpy")
    dm = describe(mesh, **kw)
    dc = describe(cloud, **kw)
    other = describe((v, t, paint_pattern(v, t, "spots", rng=2)), **kw)
    np.testing.assert_allclose(dc.eigenvalues[1:], dm.eigenvalues[1:], rtol=0.1)
    from o3d_schrodinger import compare

    assert compare(dc, dm) < 0.5 * compare(other, dm)
