"""The "local" signature: its geometry against the sphere's closed form, the exposure
invariance of its colours, what its partial transport tolerates, its invariances, and its
distance (kinds.py)."""

from __future__ import annotations

import numpy as np
import pytest

from o3d_schrodinger import compare, describe
from o3d_schrodinger.retrieval.measuring.metrics import (ParameterMismatchError,
                                                         signature_distance_matrix,
                                                         signature_distances_to)
from o3d_schrodinger.retrieval.measuring.perturb import cut, relight
from o3d_schrodinger.signature import local as L
from o3d_schrodinger.signature.kinds import kind_of

from conftest import icosphere, striped_colors
from surfaces import graded_sphere

KW = dict(k=30, samples=40, backend="numpy", signature="local")


def ellipsoid(axes, subdivisions=4):
    v, f = icosphere(subdivisions)
    return v * np.asarray(axes, dtype=float), f


def sphere_features(t):
    """On the unit sphere the coordinates are l = 1 harmonics (eigenvalue 2) and their products
    l = 0 and l = 2 ones (eigenvalue 6), so the heat semigroup diffuses them in closed form:
    m_t(x) = e^{-2t} x and int k_t(x, y) y y^T dy = I / 3 + e^{-6t} (x x^T - I / 3). The
    covariance has the tangential eigenvalue (1 - e^{-6t}) / 3 twice and the radial one that
    plus e^{-6t} - e^{-4t}; the drift is 1 - e^{-2t}."""
    tang = (1.0 - np.exp(-6 * t)) / 3.0
    rad = tang + np.exp(-6 * t) - np.exp(-4 * t)
    drift = 1.0 - np.exp(-2 * t)
    return np.column_stack([np.ones_like(t), rad / tang, drift / np.sqrt(2 * tang + rad)])


def test_geometry_of_the_sphere_is_the_closed_form():
    v, f = graded_sphere(5, 3.0)          # an irregular mesh of the unit sphere (10k vertices)
    d = describe((v, f), potential="none", **KW)
    w, geo, col = L.split_local(d.signature)
    T = d.params["local"]["time_unit"]
    assert T == pytest.approx(4 * np.log(10) / (d.eigenvalues[-1] - d.eigenvalues[0]))
    t = T * 2.0 ** np.asarray(L.LOG2_TIMES)
    expected = sphere_features(t)
    assert w.sum() == pytest.approx(1.0) and np.all(col == 0)     # V = 0: geometry only
    for cell in geo:        # every point of a sphere reads the same
        np.testing.assert_allclose(cell, expected, rtol=0.02, atol=2e-3)


def test_pooled_ranks_do_not_move_with_exposure_and_keep_the_channel_order():
    rng = np.random.default_rng(1)
    c = rng.random((500, 3)) ** 2
    m = rng.random(500) + 0.5
    r = L.pooled_ranks(c, m)
    np.testing.assert_allclose(L.pooled_ranks(relight(c), m), r, atol=1e-15)
    np.testing.assert_allclose(L.pooled_ranks(0.3 * c ** 0.7 + 0.1, m), r, atol=1e-15)
    assert np.array_equal(np.argsort(r, axis=1), np.argsort(c, axis=1))
    # the area-weighted mean rank of a continuous distribution is 1/2
    assert np.sum(m[:, None] * r) / (3 * m.sum()) == pytest.approx(0.5, abs=1e-12)


def test_the_signature_of_a_relit_copy_barely_moves_a_repainted_one_does():
    v, f = ellipsoid([1.0, 0.8, 0.6])
    c = striped_colors(v, frequency=2.0)
    a = describe((v, f, c), **KW)
    relit = describe((v, f, relight(c)), **KW)
    other = describe((v, f, striped_colors(v[:, [1, 2, 0]], frequency=3.0)), **KW)
    assert compare(a, relit) < 0.2 * compare(a, other)


def test_half_of_a_surface_matches_at_no_cost_less_than_half_does_not():
    """The partial transport moves SHARED (half) of each surface: a copy that keeps at least
    that much of the cells, unchanged, is at distance 0, one that keeps less is not."""
    rng = np.random.default_rng(0)
    m = 60
    w = rng.random(m) + 0.5
    w /= w.sum()
    geo = np.repeat(rng.random((m, 1, 3)), len(L.LOG2_TIMES), axis=1)   # the same at every time
    col = rng.random((m, 3))
    full = np.column_stack([w, geo.reshape(m, -1), col]).ravel()

    def keep(cells):
        s = np.column_stack([w, geo.reshape(m, -1), col])[cells].copy()
        s[:, 0] /= s[:, 0].sum()
        pad = np.zeros((m - len(cells), s.shape[1]))
        return np.vstack([s, pad]).ravel()

    order = np.argsort(rng.random(m))
    cum = np.cumsum(w[order])
    most = order[:np.searchsorted(cum, 0.6) + 1]       # 60 % of the area
    few = order[:np.searchsorted(cum, 0.4)]            # under 40 %
    assert L.local_distance(full, keep(most)) == pytest.approx(0.0, abs=1e-12)
    assert L.local_distance(keep(few), full) > 0.01
    assert L.local_distance(full, full) == 0.0


def test_a_change_of_scale_is_a_shift_in_log_time():
    """Features that read the same surface at other times (a copy whose time unit is two
    quarter-octaves off, as a cut's is) match at distance 0 at the best shift."""
    rng = np.random.default_rng(2)
    m, nt = 50, len(L.LOG2_TIMES)
    w = np.full(m, 1.0 / m)
    base = rng.random((m, 1, 3))
    slope = rng.random((m, 1, 3))

    def sig(offset):
        u = (np.arange(nt) + offset)[None, :, None]
        geo = base + slope * np.sin(0.4 * u)
        return np.column_stack([w, geo.reshape(m, -1), np.zeros((m, 3))]).ravel()

    a, b = sig(0), sig(2)
    assert L.local_distance(a, b) == pytest.approx(0.0, abs=1e-12)
    assert L.local_distance(b, a) == pytest.approx(0.0, abs=1e-12)
    assert L.local_distance(a, sig(2.5)) > 0          # between the columns: not exact
    # the quartiles choose the shift: b's column i is a's column i + 2
    k = int(np.argmin(L.shift_costs(L._Prepared(a).q, L._Prepared(b).q)))
    p, q = L._columns(k - L.MAX_SHIFT)
    assert p - q == 2


def test_local_is_invariant_to_rotation_scale_and_vertex_order():
    v, f = ellipsoid([1.0, 0.75, 0.5])
    v = v + 0.05 * np.sin(3 * v[:, [1, 2, 0]])
    c = striped_colors(v, frequency=2.0)
    ref = describe((v, f, c), **KW)
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    perm = rng.permutation(len(v))
    inv = np.argsort(perm)
    moved = describe(((1000.0 * v @ q.T)[perm], inv[f], c[perm]), **KW)
    # the surface is centrally symmetric, so the farthest-point sources may come in another
    # order (a tie broken by rounding): the same cells, listed otherwise; the distance sees the
    # distributions, not the order
    wa, ga, ca = L.split_local(ref.signature)
    wb, gb, cb = L.split_local(moved.signature)
    np.testing.assert_allclose(np.sort(wa), np.sort(wb), rtol=1e-9)
    np.testing.assert_allclose(np.sort(ga.ravel()), np.sort(gb.ravel()), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(np.sort(ca.ravel()), np.sort(cb.ravel()), rtol=1e-4, atol=1e-6)
    other = describe((v * [1.0, 1.2, 0.9], f, c), **KW)
    assert compare(ref, moved) < 1e-4 * compare(ref, other)


def test_a_cut_and_relit_copy_is_nearer_its_original_than_other_shapes():
    """Three ellipsoids, each in two colours of its own: a one-sided, relit copy of each finds
    its original, by geometry alone too."""
    rng = np.random.default_rng(7)
    shapes = [ellipsoid(a) for a in ([1.0, 0.8, 0.6], [1.0, 0.5, 0.45], [1.0, 1.0, 0.3])]
    paints = [np.where((v[:, 0] > 0.2)[:, None], rng.random(3), rng.random(3))
              for v, _ in shapes]
    kw = dict(KW, k=60)
    descs = [describe((v, f, c), **kw) for (v, f), c in zip(shapes, paints)]
    for i, ((v, f), c) in enumerate(zip(shapes, paints)):
        vc, fc, cc = cut(v, f, c, fraction=0.35, rng=i)
        q = describe((vc, fc, relight(cc)), **kw)
        d = signature_distances_to(q, descs)
        assert int(np.argmin(d)) == i, d
        g = signature_distances_to(q, descs, weights="category")
        assert int(np.argmin(g)) == i, g


def test_local_distance_follows_the_kind_and_its_contract():
    v, f = ellipsoid([1.0, 0.8, 0.6])
    c = striped_colors(v)
    a = describe((v, f, c), **KW)
    b = describe((v * [1.0, 1.3, 0.8], f, c), **KW)
    D = signature_distance_matrix([a, b])
    k = kind_of("local")
    assert compare(a, b) == pytest.approx(D[0, 1], rel=1e-12) and D[0, 1] > 0
    assert k.pair(a.signature, b.signature) == pytest.approx(k.pair(b.signature, a.signature),
                                                             rel=1e-9)
    np.testing.assert_allclose(signature_distances_to(a, [a, b]), D[0], rtol=1e-12, atol=0)
    assert D[0, 0] == 0.0 and compare(a, a) == 0.0
    # the category task drops the colour: another distance
    Dc = signature_distance_matrix([a, b], weights="category")
    assert Dc[0, 1] != D[0, 1]
    with pytest.raises(ValueError, match="weights of a 'local' signature"):
        signature_distance_matrix([a, b], weights="articulated")
    spec = describe((v, f, c), **dict(KW, signature="spectrum"))
    with pytest.raises(ValueError, match="other kinds"):
        compare(a, spec)
    geo = describe((v, f, c), **dict(KW, potential="none"))
    with pytest.raises(ParameterMismatchError, match="potential"):
        compare(a, geo)
    fewer = describe((v, f, c), **dict(KW, samples=30))
    with pytest.raises(ValueError):
        compare(a, fewer)          # other cell counts: other lengths, never compared
    assert a.params["local"]["cells"] == 40 and a.signature.size == L.local_length(40)


def test_local_weights_are_checked():
    with pytest.raises(ValueError, match="unknown group"):
        L.local_weights({"shape": 1.0})
    with pytest.raises(ValueError, match="finite number >= 0"):
        L.local_weights({"colour": -1.0})
    with pytest.raises(ValueError, match="cannot both be 0"):
        L.local_weights({"geometry": 0.0, "colour": 0.0})
    assert L.local_weights() == L.WEIGHTS["identity"]


def test_symmetric_eigenvalues_match_numpy():
    rng = np.random.default_rng(5)
    A = rng.standard_normal((200, 3, 3))
    A = A @ A.transpose(0, 2, 1)
    A[:5] = np.eye(3)                 # a repeated eigenvalue
    got = L.symmetric_eigenvalues(A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 1, 1], A[:, 1, 2],
                                  A[:, 2, 2])
    np.testing.assert_allclose(got, np.linalg.eigvalsh(A)[:, ::-1], atol=1e-10)


def test_local_needs_a_mass_matrix():
    v, f = ellipsoid([1.0, 0.8, 0.6])
    with pytest.raises(ValueError, match="needs an operator with a mass matrix"):
        describe((v, f), potential="none", operator="belkin", **KW)
