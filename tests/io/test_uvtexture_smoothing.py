"""Texture images become vertex colours (Voronoi means); noisy colours are denoised by a short
heat diffusion before the gradient."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from o3d_schrodinger import describe
from o3d_schrodinger.io.mesh import as_mesh
from o3d_schrodinger.spectral.smoothing import heat_smooth, smoothing_time
from o3d_schrodinger.io.uvtexture import barycentric_grid, sample_image

from conftest import IN_CI, icosphere
from textured import latitude_v, stripe, uv_sphere, write_obj  # noqa: E402

KW = dict(k=20, samples=20, bins=60, backend="numpy")


def test_barycentric_grid_and_bilinear_lookup():
    for n in (1, 3, 5):
        b = barycentric_grid(n)
        assert b.shape == (n * n, 3) and np.all(b > 0)
        np.testing.assert_allclose(b.sum(axis=1), 1)
        np.testing.assert_allclose(b.mean(axis=0), 1 / 3)     # centroids of a congruent tiling
    img = np.zeros((2, 2, 3))
    img[1, 1] = 1.0                                          # row 1 = upper half in v
    # pixel centres at 1/4 and 3/4; halfway between them bilinear gives the mean
    np.testing.assert_allclose(sample_image(img, np.array([[0.75, 0.75], [0.5, 0.5], [0.25, 0.25]]))[:, 0],
                               [1.0, 0.25, 0.0])


def test_texture_orientation_follows_the_obj_convention(tmp_path):
    V, F, UV = uv_sphere(12, 24)
    rows = np.r_[np.ones(32), np.zeros(32)]                  # top half of the image white
    md = as_mesh(write_obj(tmp_path, V, F, UV, rows))       # Open3D splits UV seams: no warning
    assert any("UV texture's seams" in r for r in md.repairs)
    v = latitude_v(md.vertices)
    assert np.all(md.colors[v > 0.6] > 0.99) and np.all(md.colors[v < 0.4] < 0.01)


def test_uv_texture_gives_nearly_the_per_vertex_potential(tmp_path):
    V, F, UV = uv_sphere()
    H = 512
    rows = stripe((np.arange(H) + 0.5)[::-1] / H)            # row 0 (top) holds v ~ 1
    path = write_obj(tmp_path, V, F, UV, rows)
    tex = describe(path, **KW)
    assert any("UV texture's seams" in r for r in tex.params["repairs"])
    assert tex.params["n_vertices"] == len(V)
    order = np.argsort(tex.mesh.vertex_map)                  # back to the order of V
    ref_colors = np.repeat(stripe(latitude_v(V))[:, None], 3, axis=1)
    ref = describe((V, F, ref_colors), **KW)
    away = np.abs(latitude_v(V) - 0.5) < 0.45                # the poles' Voronoi cells are one-sided
    np.testing.assert_allclose(tex.mesh.colors[order][away, 0], ref_colors[away, 0], atol=0.02)
    rel = np.linalg.norm(tex.potential[order] - ref.potential) / np.linalg.norm(ref.potential)
    shifted = describe((V, F, np.repeat(stripe(latitude_v(V) + 0.05)[:, None], 3, axis=1)), **KW)
    rel_shift = np.linalg.norm(shifted.potential - ref.potential) / np.linalg.norm(ref.potential)
    assert rel < 0.1 and rel < 0.3 * rel_shift


# --------------------------------------------------------------------------- smoothing
def test_heat_smooth_keeps_constants_mean_and_range():
    v, f = icosphere(2)
    from o3d_schrodinger.discretization.operators import laplacian

    L = laplacian(v, f, 0.05, backend="numpy")
    rng = np.random.default_rng(0)
    x = rng.random(len(v))
    y = heat_smooth(L, x, 0.5 / abs(L.diagonal()).mean())
    np.testing.assert_allclose(heat_smooth(L, np.full(len(v), 0.7), 1.0), 0.7)
    assert abs(y.sum() - x.sum()) < 1e-8 * x.sum()
    assert x.min() <= y.min() and y.max() <= x.max() and y.std() < 0.8 * x.std()
    np.testing.assert_allclose((sp.identity(len(v)) + 0.5 / abs(L.diagonal()).mean() * L) @ y, x,
                               atol=1e-8)
    with pytest.raises(ValueError, match="smoothing"):
        smoothing_time(-1.0, kappa=1.0, length=1.0)


def test_smoothing_brings_the_noisy_potential_closer_to_the_clean_one():
    rng = np.random.default_rng(4)
    v, f = icosphere(3)
    v = v * (1 + 0.03 * rng.standard_normal((len(v), 1)))
    z = v[:, 2] / np.abs(v[:, 2]).max()
    clean = np.repeat((0.5 + 0.45 * np.sign(np.sin(np.pi * 3 * z)))[:, None], 3, axis=1)
    noisy = np.clip(clean + rng.normal(0, 0.08, clean.shape), 0, 1)
    # the same pipeline (same options) on clean and on noisy colours
    ref = describe((v, f, clean), smoothing=0.0, **KW).potential
    raw = describe((v, f, noisy), smoothing=0.0, **KW).potential
    ref_s = describe((v, f, clean), smoothing=2.0, **KW).potential
    smooth = describe((v, f, noisy), smoothing=2.0, **KW)
    assert smooth.params["smoothing"] == 2.0 and smooth.params["smoothing_tau"] > 0
    err_raw = np.linalg.norm(raw - ref) / np.linalg.norm(ref)
    err_smooth = np.linalg.norm(smooth.potential - ref_s) / np.linalg.norm(ref_s)
    assert err_smooth < 0.6 * err_raw


@pytest.fixture
def qdldl_takes(monkeypatch):
    """A textured icosphere(4) (2562 vertices: the block solver, not the dense one) and the list
    that records, for each QDLDL factorisation, whether it reused an ordering held in the
    describe's FactorCache; skipped where the eigen-solve does not use QDLDL."""
    from o3d_schrodinger.spectral import factor_cache, factorization

    if factorization.factor_choice("auto", 2562) != "qdldl":
        why = "the eigen-solve does not use QDLDL here (scikit-sparse or no OpenCL device)"
        if IN_CI:  # CI installs neither: there the reuse must be checked, not skipped
            pytest.fail(why + " (must run in CI)", pytrace=False)
        pytest.skip(why)
    V, F = icosphere(4)
    colors = np.repeat(stripe(latitude_v(V))[:, None], 3, axis=1)
    taken = []
    original = factor_cache.FactorCache.take

    def spy(self, kind, pattern):
        solver = original(self, kind, pattern)
        if kind == "qdldl":
            taken.append(solver is not None)
        return solver

    monkeypatch.setattr(factor_cache.FactorCache, "take", spy)
    return (V, F, colors), taken


def _no_reuse(monkeypatch):
    from o3d_schrodinger.spectral import factor_cache

    monkeypatch.setattr(factor_cache.FactorCache, "take", lambda self, kind, pattern: None)


def test_no_factor_outlives_describe(qdldl_takes, monkeypatch):
    """The orderings live in one FactorCache per describe, emptied when it returns: the module
    holds no factor pool, and a second describe starts from a fresh factorisation."""
    from o3d_schrodinger.spectral import factor_cache, krylov

    caches = []
    original = factor_cache.FactorCache.__init__

    def record(self):
        original(self)
        caches.append(self)

    monkeypatch.setattr(factor_cache.FactorCache, "__init__", record)
    mesh, taken = qdldl_takes
    describe(mesh, **KW)
    describe(mesh, **KW)
    assert taken == [False, True, False, True]  # each describe: fresh, then reused
    assert len(caches) == 2 and all(len(c) == 0 for c in caches)
    assert not [name for name, value in vars(krylov).items()
                if isinstance(value, (list, dict)) and not name.startswith("__")]


def test_describe_reuses_the_smoothing_ordering_for_its_eigen_solve(qdldl_takes, monkeypatch):
    """The smoothing step's QDLDL factor is handed to the eigen-solve (same pattern): the same
    eigenpairs, to the bit, as with two fresh factorisations."""
    mesh, taken = qdldl_takes
    shared = describe(mesh, **KW)
    assert taken == [False, True]  # the smoothing's fresh factor, then the eigen-solve's reuse
    _no_reuse(monkeypatch)
    fresh = describe(mesh, **KW)
    assert np.array_equal(shared.eigenvalues, fresh.eigenvalues)
    assert np.array_equal(shared.eigenvectors, fresh.eigenvectors)


def test_two_potentials_of_one_mesh_share_one_ordering(qdldl_takes, monkeypatch):
    """describe_each with V = 0 and the texture potential: the V = 0 eigen-solve's factor goes
    to the smoothing step and then to the second eigen-solve through the one FactorCache of the
    call (one AMD ordering for three factorisations); every eigenpair is the same, to the bit,
    as with fresh factorisations."""
    from o3d_schrodinger.pipeline import describe_each

    mesh, taken = qdldl_takes
    (plain, _), (textured, _) = describe_each(mesh, [dict(KW, potential="none"), KW])
    assert taken == [False, True, True]
    _no_reuse(monkeypatch)
    for desc, pot in ((plain, "none"), (textured, "log-gradient")):
        fresh = describe(mesh, potential=pot, **KW)
        assert np.array_equal(desc.eigenvalues, fresh.eigenvalues)
        assert np.array_equal(desc.eigenvectors, fresh.eigenvectors)
