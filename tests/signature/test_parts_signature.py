"""The "parts" signature: each part against a fact nobody here computed, its invariances, and
its distance (kinds.py)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from o3d_schrodinger import compare, describe
from o3d_schrodinger.retrieval.measuring.metrics import (ParameterMismatchError, signature_distance_matrix,
                                               signature_distances_to)
from o3d_schrodinger.signature.kinds import kind_of
from o3d_schrodinger.signature.parts import (PART_SCALES, WEIGHTS, part_distances,
                                             part_weights)
from o3d_schrodinger.signature.parts import (LEVELS, PART_NAMES, TEXTURE_TIMES, parts_length,
                                             potential_part, split_parts, texture_parts,
                                             weighted_quantiles)

from conftest import icosphere, striped_colors
from surfaces import graded_sphere

KW = dict(k=30, backend="numpy", signature="parts")


def ellipsoid(axes, subdivisions=4):
    v, f = icosphere(subdivisions)
    return v * np.asarray(axes, dtype=float), f


def surface_moments(v, f):
    """Second moments ``int (x - xbar)(x - xbar)^T dA`` of a triangulated surface, exactly for
    the piecewise-linear surface (the quadrature of linear functions' products on triangles)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    centroid = (a + b + c) / 3.0
    mean = (area[:, None] * centroid).sum(axis=0) / area.sum()
    a, b, c = a - mean, b - mean, c - mean
    # int_T x x^T dA = A/12 (sum_i p_i p_i^T + (sum p)(sum p)^T)
    s = a + b + c
    G = np.zeros((3, 3))
    for p in (a, b, c):
        G += np.einsum("t,ti,tj->ij", area, p, p)
    G += np.einsum("t,ti,tj->ij", area, s, s)
    return G / 12.0, area.sum()


def test_spectrum_part_of_the_sphere_is_l_l_plus_1_over_j():
    v, f = graded_sphere(4, 3.0)
    d = describe((v, f), potential="none", **dict(KW, k=16))
    part = split_parts(d.signature)["spectrum"]
    j = np.arange(2, 17)
    ll = np.repeat([2.0, 6.0, 12.0], [3, 5, 7])
    # lambda_j area / (4 pi j) = l (l + 1) / j on the unit sphere (area 4 pi)
    np.testing.assert_allclose(np.exp(part), ll / j, rtol=0.03)
    assert d.params["eigen_potential"] == "none" and d.params["parts"]["spectrum"] == 15


def test_shape_part_is_the_surface_s_second_moments():
    v, f = ellipsoid([1.0, 0.7, 0.4])
    d = describe((v, f), potential="none", **KW)
    G, area = surface_moments(v, f)
    expected = np.sort(np.linalg.eigvalsh(G / area ** 2))[::-1]
    got = np.exp(split_parts(d.signature)["shape"][:3])   # t = 0: all k modes
    np.testing.assert_allclose(got, expected, rtol=0.01)
    # later times keep less of the coordinates' energy, never more
    shape = np.exp(split_parts(d.signature)["shape"].reshape(-1, 3))
    assert np.all(np.diff(shape, axis=0) <= 1e-12)


def test_texture_parts_of_a_constant_potential_are_closed_form():
    """With V = alpha everywhere, (M + tau (K + alpha M))^-1 M 1 = 1 / (1 + tau alpha) and a
    constant colour c diffuses to c / (1 + tau alpha)."""
    from o3d_schrodinger.discretization.operators import cotangent_laplacian

    v, f = icosphere(3)
    K, m = cotangent_laplacian(v, f, backend="numpy")
    area, ell, alpha = m.sum(), 0.3, 2.5
    c = np.array([0.2, 0.5, 0.9])
    colour, survival = texture_parts(K, m, np.full(len(v), alpha), np.tile(c, (len(v), 1)),
                                     area, ell)
    s = 1.0 / (1.0 + np.asarray(TEXTURE_TIMES) * ell ** 2 * alpha)
    np.testing.assert_allclose(survival.reshape(len(TEXTURE_TIMES), -1),
                               np.repeat(s[:, None], len(LEVELS), axis=1), rtol=1e-9)
    iu = np.triu_indices(3)
    expected = np.concatenate([np.outer(c, c)[iu] * x for x in s])
    np.testing.assert_allclose(colour, expected, rtol=1e-9)


def test_potential_part_is_the_shift_of_the_spectrum():
    """A constant V = alpha shifts every eigenvalue by alpha (exactly, K + alpha M); a potential
    on part of the sphere shifts lambda_1 by its mean (first order: int V phi_1^2 dA) and keeps
    the Rayleigh-Ritz values above the true ones."""
    from o3d_schrodinger.discretization.operators import cotangent_laplacian
    from o3d_schrodinger.spectral.spectrum import eigenpairs

    v, f = icosphere(3)
    K, m = cotangent_laplacian(v, f, backend="numpy")
    area = m.sum()
    lam, phi = eigenpairs(K, 20, mass=m, shift=-0.1 / area)
    np.testing.assert_allclose(potential_part(lam, phi, m, np.full(len(v), 0.7), area),
                               0.7 * area, rtol=1e-8)
    V = np.where(v[:, 2] > 0.3, 0.05, 0.0)
    part = potential_part(lam, phi, m, V, area)
    true, _ = eigenpairs((K + sp.diags(m * V)).tocsr(), 20, mass=m, shift=-0.1 / area)
    assert np.all(lam[1:] + part / area >= true[1:] - 1e-9)
    mean = float(m @ V / area)
    assert np.all(np.abs(part / area) <= V.max()) and mean > 0
    # the first shift above the constant mode is of the order of the mean potential
    assert 0.2 * mean < part[0] / area < 5 * mean


def test_weighted_quantiles_match_numpy_on_equal_weights():
    x = np.random.default_rng(0).random(1001)
    q = weighted_quantiles(x, np.ones_like(x), [0.1, 0.5, 0.9])
    np.testing.assert_allclose(q, np.quantile(x, [0.1, 0.5, 0.9]), atol=2e-3)


def test_texture_parts_are_zero_without_potential_and_follow_the_texture():
    v, f = ellipsoid([1.0, 0.8, 0.6])
    c = striped_colors(v, frequency=3.0)
    geo = describe((v, f, c), potential="none", **KW)
    tex = describe((v, f, c), **KW)
    pg, pt = split_parts(geo.signature), split_parts(tex.signature)
    assert np.all(pg["colour"] == 0) and np.all(pg["survival"] == 0)
    assert np.all(pg["potential"] == 0) and np.all(pt["potential"] > 0)
    np.testing.assert_array_equal(pg["spectrum"], pt["spectrum"])   # one V = 0 eigen-solve
    np.testing.assert_array_equal(pg["shape"], pt["shape"])
    assert np.all(pt["survival"] < 1) and np.all(pt["survival"] > 0)
    # a stronger potential absorbs more (Feynman-Kac survival falls)
    strong = split_parts(describe((v, f, c), alpha0=1000.0, **KW).signature)
    assert np.all(strong["survival"] < pt["survival"])


def test_parts_are_invariant_to_rotation_scale_and_vertex_order():
    v, f = ellipsoid([1.0, 0.75, 0.5])
    c = striped_colors(v, frequency=2.0)
    ref = describe((v, f, c), **KW)
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    perm = rng.permutation(len(v))
    inv = np.argsort(perm)
    moved = describe(((1000.0 * v @ q.T)[perm], inv[f], c[perm]), **KW)
    np.testing.assert_allclose(moved.signature, ref.signature, rtol=1e-6, atol=1e-8)


def test_parts_distance_is_the_weighted_rms_of_the_parts():
    rng = np.random.default_rng(0)
    L = sum(parts_length(20).values())
    S = rng.standard_normal((5, L))
    D = signature_distance_matrix(S, kind="parts")
    P = {name: np.asarray(part) for name, part in split_parts(S).items()}
    w = WEIGHTS["category"]
    expected = sum(w[p] / PART_SCALES[p] *
                   np.sqrt(np.mean((P[p][:, None, :] - P[p][None, :, :]) ** 2, axis=2))
                   for p in PART_NAMES)
    np.testing.assert_allclose(D, expected, rtol=1e-9, atol=1e-12)
    # the same number for a pair, a row of the matrix and a query, and other weights change it
    k = kind_of("parts")
    assert k.pair(S[0], S[3]) == pytest.approx(D[0, 3], rel=1e-9)
    np.testing.assert_allclose(k.to_many(S[1], S), D[1], rtol=1e-9, atol=1e-12)
    Di = signature_distance_matrix(S, kind="parts", weights="texture")
    assert not np.allclose(Di, D)
    only = signature_distance_matrix(S, kind="parts", weights={"survival": 1.0})
    np.testing.assert_allclose(only, part_distances(S, S)["survival"] / PART_SCALES["survival"],
                               atol=1e-12)


def test_weights_are_checked():
    S = np.zeros((2, sum(parts_length(10).values())))
    with pytest.raises(ValueError, match="weights must be one of"):
        signature_distance_matrix(S, kind="parts", weights="colourful")
    with pytest.raises(ValueError, match="unknown part"):
        part_weights({"texture": 1.0})
    with pytest.raises(ValueError, match="finite number >= 0"):
        part_weights({"shape": -1.0})
    with pytest.raises(ValueError, match="weights are for 'parts'"):
        signature_distance_matrix(np.eye(3), kind="spectrum", weights="texture")


def test_parts_descriptions_compare_and_refuse_other_kinds():
    v, f = ellipsoid([1.0, 0.8, 0.6])
    c = striped_colors(v)
    a = describe((v, f, c), **KW)
    b = describe((v * [1.0, 1.3, 0.8], f, c), **KW)
    D = signature_distance_matrix([a, b])
    assert compare(a, b) == pytest.approx(D[0, 1], rel=1e-12) and D[0, 1] > 0
    assert signature_distances_to(a, [a, b])[1] == pytest.approx(D[0, 1], rel=1e-12)
    spec = describe((v, f, c), **dict(KW, signature="spectrum"))
    with pytest.raises(ValueError, match="other kinds"):
        compare(a, spec)
    geo = describe((v, f, c), **dict(KW, potential="none"))
    with pytest.raises(ParameterMismatchError, match="potential"):
        compare(a, geo)


def test_parts_needs_a_mass_matrix():
    v, f = ellipsoid([1.0, 0.8, 0.6])
    with pytest.raises(ValueError, match="needs an operator with a mass matrix"):
        describe((v, f), potential="none", operator="belkin", **KW)
