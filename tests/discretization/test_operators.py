"""Exact tiny cases and invariants of the one-ring Laplacian and the texture gradient norm."""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from o3d_schrodinger.discretization.operators import (bandwidth, diffusivity, laplacian,
                                                      potential, schrodinger_operator,
                                                      vertex_gradient_norm)

from conftest import icosphere



def belkin_weight(area, d2, s):
    """The seed formula's weight of one triangle for one pair: A/3 exp(-d^2/(4s)) / (4 pi s^2)."""
    return area / 3.0 * math.exp(-d2 / (4.0 * s)) / (4.0 * math.pi * s * s)


def test_single_triangle_exact(backend):
    v = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2]])
    s = 0.7
    L = laplacian(v, f, s, backend=backend).toarray()
    area = 1.0
    w01 = belkin_weight(area, 4.0, s)
    w02 = belkin_weight(area, 1.0, s)
    w12 = belkin_weight(area, 5.0, s)
    expected = np.array([[w01 + w02, -w01, -w02], [-w01, w01 + w12, -w12], [-w02, -w12, w02 + w12]])
    np.testing.assert_allclose(L, expected, rtol=1e-14, atol=0)


def test_tetrahedron_exact(backend):
    v = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    s = 0.5
    L = laplacian(v, f, s, backend=backend).toarray()
    right = 0.5                          # the three right triangles at the origin
    equi = math.sqrt(3) / 4 * 2.0        # the face (1, 2, 3), edge sqrt(2)
    # an edge from the origin lies in two right triangles; an edge of face (1,2,3) in one right
    # triangle and the equilateral one
    w_origin = 2 * belkin_weight(right, 1.0, s)
    w_far = belkin_weight(right, 2.0, s) + belkin_weight(equi, 2.0, s)
    W = np.array([[0, w_origin, w_origin, w_origin], [w_origin, 0, w_far, w_far],
                  [w_origin, w_far, 0, w_far], [w_origin, w_far, w_far, 0]])
    expected = np.diag(W.sum(axis=1)) - W
    np.testing.assert_allclose(L, expected, rtol=1e-14, atol=0)


def test_gradient_of_linear_field_on_one_triangle(backend):
    # I = 0.3 x - 0.2 y is linear: the paper's formula gives |grad I| exactly at every corner
    v = np.array([[0.0, 0.0, 0.0], [1.5, 0.2, 0.0], [0.3, 1.1, 0.0]])
    f = np.array([[0, 1, 2]])
    intensity = 0.3 * v[:, 0] - 0.2 * v[:, 1]
    g = vertex_gradient_norm(v, f, intensity, backend=backend)
    np.testing.assert_allclose(g, math.hypot(0.3, 0.2), rtol=1e-13)


def test_gradient_on_tetrahedron_is_area_weighted_mean_of_tangential_norms(backend):
    v = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    a = np.array([0.2, -0.5, 0.4])
    intensity = v @ a
    # per face: the norm of a's component in the face plane (the linear interpolant's gradient)
    norms, areas = [], []
    for tri in f:
        n = np.cross(v[tri[1]] - v[tri[0]], v[tri[2]] - v[tri[0]])
        areas.append(np.linalg.norm(n) / 2)
        n /= np.linalg.norm(n)
        norms.append(np.linalg.norm(a - (a @ n) * n))
    norms, areas = np.array(norms), np.array(areas)
    expected = []
    for k in range(4):   # the one-ring's triangles, each weighted by its area
        ring = [i for i, tri in enumerate(f) if k in tri]
        expected.append(np.sum(norms[ring] * areas[ring]) / np.sum(areas[ring]))
    g = vertex_gradient_norm(v, f, intensity, backend=backend)
    np.testing.assert_allclose(g, expected, rtol=1e-13)


def test_needle_triangle_gradient_finite():
    v = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.5, 1e-9, 0]])
    f = np.array([[0, 1, 2]])
    g = vertex_gradient_norm(v, f, np.array([0.0, 1.0, 0.5]), backend="numpy")
    V = potential("log-gradient", gradient=g, alpha=1.0, beta=1.0)
    assert np.all(np.isfinite(g)) and np.all(V >= 0) and np.all(np.isfinite(V))


def test_invariants_on_irregular_sphere(backend):
    rng = np.random.default_rng(1)
    v, f = icosphere(2)
    v = v * (1 + 0.1 * rng.standard_normal((len(v), 1)))
    s = bandwidth(v, f)
    L = laplacian(v, f, s, backend=backend)
    dense = L.toarray()
    np.testing.assert_allclose(dense, dense.T, rtol=0, atol=1e-15 * np.abs(dense).max())
    np.testing.assert_allclose(dense.sum(axis=1), 0, atol=1e-13 * np.abs(dense).max())
    off = dense - np.diag(np.diag(dense))
    assert off.max() <= 0                      # non-negative weights
    # one-ring pattern: an entry for every edge and nothing else
    edges = {tuple(sorted((int(a), int(b)))) for t in f for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    assert (off < 0).sum() == 2 * len(edges)
    V = 0.3 * rng.random(len(v))
    S = schrodinger_operator(v, f, s, V, backend=backend).toarray()
    np.testing.assert_allclose(np.diag(S) - np.diag(dense), V, rtol=1e-12, atol=1e-15)
    assert np.linalg.eigvalsh(S).min() >= -1e-12 * np.abs(S).max()
    assert np.linalg.eigvalsh(dense).min() >= -1e-12 * np.abs(dense).max()


def test_bandwidth_rules_on_a_hand_computed_mesh():
    """Two triangles with edges 1, 1, sqrt 2 and two of sqrt 181: h = median = sqrt 2, l_max^2 = 181.

    ``paper``: h / 5; ``robust``: max(h^2, l_max^2 / 16), here the long edges' term."""
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [10, 10, 0]])
    f = np.array([[0, 1, 2], [1, 3, 2]])
    assert bandwidth(v, f, "paper") == pytest.approx(np.sqrt(2) / 5, rel=1e-12)
    assert bandwidth(v, f) == pytest.approx(181 / 16, rel=1e-12)
    # a regular patch (all edges equal): the median term wins, h^2
    tri = np.array([[0.0, 0, 0], [2, 0, 0], [1, np.sqrt(3), 0]])
    assert bandwidth(tri, np.array([[0, 1, 2]])) == pytest.approx(4.0, rel=1e-12)
    assert bandwidth(tri, np.array([[0, 1, 2]]), "paper") == pytest.approx(0.4, rel=1e-12)


def test_bandwidth_rules_and_scale():
    v, f = icosphere(2)
    h = np.median([np.linalg.norm(v[a] - v[b]) for a, b in f[:, :2]])
    assert bandwidth(v * 1000, f) == pytest.approx(1e6 * bandwidth(v, f), rel=1e-12)
    assert bandwidth(v * 1000, f, "paper") == pytest.approx(1000 * bandwidth(v, f, "paper"), rel=1e-12)
    assert bandwidth(v, f) >= h * h * 0.5
    assert bandwidth(v, f, 0.25) == 0.25
    with pytest.raises(ValueError):
        bandwidth(v, f, "nope")
    with pytest.raises(ValueError):
        bandwidth(v, f, -1.0)


def test_diffusivity_scale_invariant_and_positive():
    v, f = icosphere(2)
    L1 = laplacian(v, f, bandwidth(v, f), backend="numpy")
    L2 = laplacian(7.5 * v, f, bandwidth(7.5 * v, f), backend="numpy")
    assert diffusivity(L1, v) > 0
    assert diffusivity(L2, 7.5 * v) == pytest.approx(diffusivity(L1, v), rel=1e-10)
    assert sp.issparse(L1)


def test_potentials():
    g = np.array([0.0, 1.0, 3.0])
    i = np.array([0.0, 0.5, 1.0])
    np.testing.assert_allclose(potential("none", gradient=g), 0)
    np.testing.assert_allclose(potential("log-gradient", gradient=g, alpha=2, beta=3), 2 * np.log1p(3 * g))
    np.testing.assert_allclose(potential("gradient", gradient=g, alpha=2, beta=3), 6 * g)
    np.testing.assert_allclose(potential("intensity", intensity=i, alpha=2), 2 * i)
    np.testing.assert_allclose(potential("log-intensity", intensity=i, alpha=2), 2 * np.log1p(i))
    with pytest.raises(ValueError):
        potential("bogus", gradient=g)
    with pytest.raises(ValueError):
        potential("gradient", gradient=g, alpha=-1, beta=1)
    # no silent zeros: the strengths are the surface's, so they must be given
    with pytest.raises(TypeError, match="needs alpha and beta.*alpha0 \\* kappa / area"):
        potential("log-gradient", gradient=g)
    with pytest.raises(TypeError, match="needs alpha:"):
        potential("intensity", intensity=i)


def test_potential_with_describes_values_is_describes_potential(textured_sphere):
    from o3d_schrodinger import describe

    v, f, c = textured_sphere
    for name in ("log-gradient", "gradient", "intensity", "log-intensity"):
        d = describe((v, f, c), potential=name, k=10, samples=10, backend="numpy")
        V = potential(name, gradient=d.gradient, intensity=d.intensity, alpha=d.params["alpha"],
                      beta=d.params["beta"])
        np.testing.assert_array_equal(V, d.potential)
        assert d.params["alpha"] == pytest.approx(100.0 / d.params["area"], rel=1e-12)


def test_intensity_is_bt601_luma():
    """ITU-R BT.601: Y = 0.299 R + 0.587 G + 0.114 B (the weights of the standard, not ours)."""
    from o3d_schrodinger import describe, intensity_from_colors

    np.testing.assert_allclose(intensity_from_colors(np.eye(3)), [0.299, 0.587, 0.114], rtol=0,
                               atol=1e-15)
    v, f = icosphere(2)
    c = np.random.default_rng(5).random((len(v), 3))
    d = describe((v, f, c), k=10, samples=10, backend="numpy")
    np.testing.assert_allclose(d.intensity, c @ [0.299, 0.587, 0.114], rtol=1e-14)
