"""Eigenpairs: the sphere's analytic spectrum, determinism and the solver's guards."""

import numpy as np
import pytest
import scipy.sparse as sp

from o3d_schrodinger.errors import SpectrumError
from o3d_schrodinger.operators import bandwidth, laplacian, natural_scale
from o3d_schrodinger.spectrum import eigenpairs

from conftest import icosphere


@pytest.fixture(scope="module")
def sphere_operator():
    v, f = icosphere(3)
    L = laplacian(v, f, bandwidth(v, f), backend="numpy")
    return v, f, L


def test_sphere_multiplicities_and_ratio(sphere_operator):
    v, f, L = sphere_operator
    vals, vecs = eigenpairs(L, 16)
    assert vals[0] == pytest.approx(0, abs=1e-10 * vals[-1])
    # Laplace-Beltrami on the sphere: l(l+1) with multiplicity 2l+1 -> 0 | 2 x3 | 6 x5
    l1, l2 = vals[1:4], vals[4:9]
    assert np.ptp(l1) < 1e-6 * l1.mean() and np.ptp(l2) < 1e-6 * l2.mean()
    assert vals[4] - vals[3] > 0.5 * l1.mean()           # a real gap between the groups
    assert l2.mean() / l1.mean() == pytest.approx(6 / 2, rel=0.02)
    # and in the natural unit kappa / area, Weyl's constant: lambda = l(l+1) * 4 pi on the unit sphere
    unit = natural_scale(L, v, f)
    assert l1.mean() / unit == pytest.approx(2 * 4 * np.pi, rel=0.02)
    np.testing.assert_allclose(vecs.T @ vecs, np.eye(16), atol=1e-8)


def test_matches_dense_solver(sphere_operator):
    _, _, L = sphere_operator
    vals, _ = eigenpairs(L, 12)
    dense = np.linalg.eigvalsh(L.toarray())[:12]
    np.testing.assert_allclose(vals, np.maximum(dense, 0), rtol=1e-8, atol=1e-12 * dense[-1])


def test_deterministic_for_repeated_eigenvalues(sphere_operator):
    _, _, L = sphere_operator
    a = eigenpairs(L, 9)
    b = eigenpairs(L, 9)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_constant_potential_shifts_spectrum(sphere_operator):
    _, _, L = sphere_operator
    c = 1e3 * float(L.diagonal().mean())
    vals0, _ = eigenpairs(L, 9)
    vals1, _ = eigenpairs(L + c * sp.eye(L.shape[0]), 9)
    np.testing.assert_allclose(vals1 - c, vals0, atol=1e-7 * c)


def test_guards(sphere_operator):
    _, _, L = sphere_operator
    n = L.shape[0]
    with pytest.raises(SpectrumError, match="k \\+ 2"):
        eigenpairs(L, n - 1)
    asym = L.tocoo(copy=True)
    first_off = np.flatnonzero(asym.row != asym.col)[0]
    asym.data[first_off] *= 2
    with pytest.raises(SpectrumError, match="symmetric"):
        eigenpairs(asym.tocsr(), 5)
    bad = L.copy()
    bad.data[3] = np.nan
    with pytest.raises(SpectrumError, match="NaN"):
        eigenpairs(bad, 5)
    with pytest.raises(SpectrumError, match="positive semi-definite"):
        eigenpairs(L - 0.5 * float(L.diagonal().mean()) * sp.eye(n), 5, shift=-float(L.diagonal().max()) * 3)
    with pytest.raises(ValueError):
        eigenpairs(L, 0)
