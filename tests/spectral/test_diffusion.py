"""Diffusion distances and heat kernels: the paper's Proposition 2, Feynman-Kac, robustness."""

import numpy as np
import pytest

from o3d_schrodinger.spectral.diffusion import (diffusion_distances, farthest_point_sampling,
                                                heat_kernel, spectral_weights)
from o3d_schrodinger.discretization.operators import bandwidth, laplacian, natural_scale
from o3d_schrodinger.spectral.spectrum import eigenpairs

from conftest import icosphere


@pytest.fixture(scope="module")
def sphere_L():
    v, f = icosphere(3)
    L = laplacian(v, f, bandwidth(v, f), backend="numpy")
    return v, f, L, natural_scale(L, v, f)


def spectrum_with(L, V, k=40):
    import scipy.sparse as sp

    return eigenpairs(L + sp.diags(V), k)


def test_distances_match_definition(sphere_L):
    v, f, L, unit = sphere_L
    vals, vecs = eigenpairs(L, 20)
    t = 0.01 / unit
    src = np.array([0, 5, 17])
    D = diffusion_distances(vals, vecs, src, t, shifted=False)
    w = np.exp(-2 * vals * t)
    brute = np.sqrt([[np.sum(w * (vecs[s] - vecs[x]) ** 2) for x in range(len(v))] for s in src])
    np.testing.assert_allclose(D, brute, rtol=1e-9, atol=1e-12)
    H = heat_kernel(vals, vecs, src, t)
    np.testing.assert_allclose(H, (vecs[src] * np.exp(-vals * t)) @ vecs.T, rtol=1e-12)
    # d_t^2(x, y) = h_2t(x, x) + h_2t(y, y) - 2 h_2t(x, y)
    H2 = heat_kernel(vals, vecs, np.arange(len(v)), 2 * t)
    d2 = np.diag(H2)[src][:, None] + np.diag(H2)[None, :] - 2 * H2[src]
    np.testing.assert_allclose(D ** 2, np.maximum(d2, 0), atol=1e-12)


def test_proposition_2_perturbed_potential_converges(sphere_L):
    """Iglesias & Kimmel, Prop. 2: distances for V + eps N tend to those for V as eps -> 0."""
    v, f, L, unit = sphere_L
    rng = np.random.default_rng(3)
    V = 30 * unit * (v[:, 2] > 0.3)
    N = 30 * unit * rng.random(len(v))
    t = 0.01 / unit
    src = farthest_point_sampling(v, 10)
    vals, vecs = spectrum_with(L, V)
    D0 = diffusion_distances(vals, vecs, src, t)
    errors = []
    for eps in (1e-1, 1e-2, 1e-3):
        vals_e, vecs_e = spectrum_with(L, V + eps * N)
        errors.append(np.abs(diffusion_distances(vals_e, vecs_e, src, t) - D0).max())
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-2 * errors[0]          # roughly linear in eps
    assert errors[2] < 1e-3 * D0.max()


def test_feynman_kac_band_blocks_heat(sphere_L):
    """A potential band around the equator kills the walks that cross it."""
    v, f, L, unit = sphere_L
    north = int(np.argmax(v[:, 2]))
    band = np.abs(v[:, 2]) < 0.15
    t = 0.05 / unit
    def hemisphere_ratio(V):
        vals, vecs = spectrum_with(L, V, k=60)
        h = heat_kernel(vals, vecs, [north], t)[0]
        return h[v[:, 2] < -0.2].sum() / h[v[:, 2] > 0.2].sum()
    free = hemisphere_ratio(np.zeros(len(v)))
    blocked = hemisphere_ratio(400 * unit * band)
    stronger = hemisphere_ratio(4000 * unit * band)
    uniform = hemisphere_ratio(np.full(len(v), 400 * unit * band.mean()))
    assert free > 0.05                     # at this time heat has reached the south
    assert blocked < 0.5 * free            # the band cuts what crosses it,
    assert stronger < 0.5 * blocked        # the more the stronger it is...
    assert uniform == pytest.approx(free, rel=1e-6)  # ...a constant potential changes no ratio


def test_strong_constant_potential_gives_finite_distances(sphere_L):
    v, f, L, unit = sphere_L
    V = np.full(len(v), 1e6 * unit)
    vals, vecs = spectrum_with(L, V, k=20)
    t = 0.05 / unit
    assert np.exp(-vals[0] * t) == 0.0     # the naive weights underflow ...
    D = diffusion_distances(vals, vecs, [0, 1], t)
    assert np.all(np.isfinite(D)) and D.max() > 0   # ... the shifted ones do not
    vals0, vecs0 = eigenpairs(L, 20)
    D0 = diffusion_distances(vals0, vecs0, [0, 1], t)
    np.testing.assert_allclose(D / D.max(), D0 / D0.max(), atol=1e-4)


def test_spectral_weights_and_errors():
    w = spectral_weights([2.0, 3.0], 0.5)
    np.testing.assert_allclose(w, [1.0, np.exp(-1.0)])
    with pytest.raises(ValueError):
        spectral_weights([np.nan], 1.0)
    with pytest.raises(ValueError):
        spectral_weights([1.0], -1.0)
    with pytest.raises(IndexError):
        diffusion_distances(np.ones(2), np.ones((3, 2)), [5], 1.0)


def test_farthest_point_sampling():
    rng = np.random.default_rng(0)
    p = rng.standard_normal((500, 3))
    s = farthest_point_sampling(p, 20)
    assert len(set(s.tolist())) == 20
    assert s[0] == np.argmax(np.linalg.norm(p - p.mean(0), axis=1))
    # each new sample is the farthest from those before it
    for i in range(1, 20):
        d = np.min(np.linalg.norm(p[:, None] - p[s[:i]][None], axis=2), axis=1)
        assert d[s[i]] == pytest.approx(d.max())
    # rigid motion and re-ordering give the same points
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    perm = rng.permutation(500)
    s2 = farthest_point_sampling(p[perm] @ q.T + 5.0, 20)
    np.testing.assert_array_equal(np.sort(perm[s2]), np.sort(s))
    assert len(farthest_point_sampling(p[:5], 10)) == 5
