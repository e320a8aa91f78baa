"""The perturbed copies of the scans-as-they-come protocol: each does what its name says, with
the magnitude asked, and the same seed draws the same copy."""

from __future__ import annotations

import numpy as np
import pytest

from o3d_schrodinger.retrieval.measuring.perturb import (MAGNITUDES, PERTURBATIONS, Magnitudes,
                                                         bounding_diagonal, cut, decimate,
                                                         normal_noise, noisy_cloud,
                                                         perturbed_copy, relight,
                                                         vertex_normals)

from conftest import icosphere


def areas(v, t):
    return 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)


@pytest.fixture(scope="module")
def sphere_mesh():
    v, f = icosphere(5)
    c = 0.5 + 0.4 * np.column_stack([v[:, 0], v[:, 1] ** 2, -v[:, 2]])
    return v, f, np.clip(c, 0, 1)


def test_defaults_are_the_protocols():
    m = MAGNITUDES
    assert (m.cut, m.noise, m.relight, m.decimate, m.points, m.cloud_noise) == \
        (0.35, 0.004, (0.8, 1.25, 0.03), 0.08, 3000, 0.002)
    assert PERTURBATIONS == ("cut", "noise", "relit", "decimated", "cloud", "cut+noise+relit")


@pytest.mark.parametrize("fraction", [0.2, 0.35, 0.5])
def test_a_cut_removes_that_much_of_the_area_from_one_side(sphere_mesh, fraction):
    v, f, c = sphere_mesh
    vc, fc, cc = cut(v, f, c, fraction=fraction, rng=np.random.default_rng(4))
    kept = areas(vc, fc).sum() / areas(v, f).sum()
    assert kept == pytest.approx(1 - fraction, abs=0.002)       # within a triangle or two
    # one side: the kept points project below every removed centroid's height on some
    # direction, which the cap's axis reveals: the kept centroid of a sphere cap lies opposite
    centroid = np.average(vc[fc].mean(axis=1), axis=0, weights=areas(vc, fc))
    d = -centroid / np.linalg.norm(centroid)
    assert np.max(vc @ d) < np.max(v @ d) - 0.1
    where = {tuple(x): i for i, x in enumerate(v)}          # kept vertices keep their colours
    np.testing.assert_array_equal(cc, c[[where[tuple(x)] for x in vc]])
    assert len(vc) == len(np.unique(fc))      # no unused vertices


def test_the_largest_piece_is_kept():
    v, f = icosphere(3)
    a = np.vstack([v, v + [10.0, 0, 0]])       # two spheres far apart, the second smaller
    a[len(v):] = 0.5 * v + [10.0, 0, 0]
    ff = np.vstack([f, f + len(v)])
    vc, fc, _ = cut(a, ff, None, fraction=0.0)
    assert len(vc) == len(v) and np.allclose(vc, v)


def test_noise_moves_along_the_normals_by_its_sigma(sphere_mesh):
    v, f, _ = sphere_mesh
    out = normal_noise(v, f, sigma=0.004, rng=0)
    step = out - v
    n = vertex_normals(v, f)
    along = np.sum(step * n, axis=1)
    np.testing.assert_allclose(step, along[:, None] * n, atol=1e-12)   # along the normal only
    assert np.std(along) == pytest.approx(0.004 * bounding_diagonal(v), rel=0.05)
    assert abs(np.mean(along)) < 0.1 * np.std(along)


def test_relight_is_the_tone_curve():
    c = np.array([[0.0, 0.25, 1.0]])
    np.testing.assert_allclose(relight(c), 0.8 * c ** 1.25 + 0.03)
    assert relight([[1.0, 1.0, 1.0]], gain=1.2, offset=0.1).max() == 1.0   # clipped


def test_decimation_keeps_that_fraction_of_the_triangles(sphere_mesh):
    v, f, c = sphere_mesh
    vd, fd, cd = decimate(v, f, c, fraction=0.08)
    assert len(fd) == pytest.approx(0.08 * len(f), rel=0.02)
    assert cd.shape == vd.shape and cd.min() >= 0 and cd.max() <= 1


def test_the_cloud_has_its_points_and_noise_and_no_normals(sphere_mesh):
    v, f, c = sphere_mesh
    p, pc = noisy_cloud(v, f, c, points=3000, sigma=0.002, rng=1)
    assert p.shape == (3000, 3) and pc.shape == (3000, 3)
    r = np.linalg.norm(p, axis=1)        # the unit sphere: the radial noise is the noise
    assert np.std(r - 1) == pytest.approx(0.002 * bounding_diagonal(v), rel=0.15)
    copy = perturbed_copy(v, f, c, "cloud", name="s.ply")
    assert len(copy) == 2                # points and colours: no normals


def test_copies_are_seeded_by_file_and_perturbation(sphere_mesh):
    v, f, c = sphere_mesh
    for name in PERTURBATIONS:
        a = perturbed_copy(v, f, c, name, name="a.ply", seed=3)
        b = perturbed_copy(v, f, c, name, name="a.ply", seed=3)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
    a = perturbed_copy(v, f, c, "cut", name="a.ply")
    b = perturbed_copy(v, f, c, "cut", name="b.ply")
    assert len(a[0]) != len(b[0]) or not np.array_equal(a[0], b[0])
    both = perturbed_copy(v, f, c, "cut+noise+relit", name="a.ply")
    assert areas(both[0], both[1]).sum() > 0.5 * areas(v, f).sum()
    np.testing.assert_allclose(both[2].max(), relight(c).max(), atol=0.05)


@pytest.mark.parametrize("bad, match", [(dict(cut=1.0), "cut fraction"),
                                        (dict(noise=-1.0), "noise"),
                                        (dict(decimate=0.0), "decimation"),
                                        (dict(points=10), "at least 100"),
                                        (dict(relight=(0.8, -1.0, 0.0)), "relight")])
def test_bad_magnitudes_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        Magnitudes(**bad)
