"""A depth camera's cloud: 3,000 points, 0.2 % position noise, no normals. The outside fact is
the unit sphere's spectrum ``l(l+1)`` (and robust-laplacian's point-cloud operator on the same
points, a second opinion); ``benchmarks/bench_cloud_spectrum.py`` measures real scans the same
way."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.pipeline import Points

from conftest import icosphere, require_module


def sparse_noisy_sphere(points=3000, noise=0.002, seed=0):
    """Poisson-disk points of the unit sphere, each coordinate moved by N(0, noise * diagonal)."""
    v, f = icosphere(5)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    o3d.utility.random.seed(seed)
    p = np.asarray(m.sample_points_poisson_disk(points).points, dtype=np.float64)
    diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    return p + np.random.default_rng(seed).normal(0.0, noise * diag, p.shape)


def sphere_times_area(k=100):
    """``lambda_j * area`` of the unit sphere: ``4 pi l (l + 1)``, ``l`` repeated ``2 l + 1``
    times."""
    l = np.floor(np.sqrt(np.arange(k)))
    return 4.0 * np.pi * l * (l + 1.0)


def median_error(vals, ref):
    return float(np.median(np.abs(vals[1:] - ref[1:]) / ref[1:]))


@pytest.mark.slow
def test_sparse_noisy_cloud_without_normals_has_the_sphere_spectrum():
    """Scale-normalised (each spectrum times its own area) ``lambda_2..lambda_100`` of the cloud
    operator within 2.5 % of ``4 pi l(l+1)`` (measured 1.6-1.8 %; a 3,000-vertex mesh of the
    sphere is 1.6 % off), its area within 3 % of ``4 pi`` (the noise adds about 2 %), and nearer
    the sphere than robust-laplacian's point-cloud Laplacian of the same points (3.1-3.2 %)."""
    rl = require_module("robust_laplacian", "robust-laplacian is the second opinion here")
    from o3d_schrodinger.spectral.spectrum import eigenpairs

    p = sparse_noisy_sphere()
    ref = sphere_times_area()
    d = describe(Points((p,)), potential="none", keep_eigenvectors=False, backend="numpy")
    area = d.params["area"]
    assert abs(area / (4.0 * np.pi) - 1.0) < 0.03
    ours = median_error(d.eigenvalues * area, ref)
    assert ours < 0.025
    L, M = rl.point_cloud_laplacian(p)
    m = M.diagonal()
    theirs = median_error(eigenpairs(L.tocsr(), 100, m, shift=-0.1 / m.sum())[0] * m.sum(),
                          ref)
    assert ours < theirs
