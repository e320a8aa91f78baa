"""Eigenpairs: the sphere's analytic spectrum through every solver, the iterative solvers against a
dense reference, determinism and the solver's guards.

The icosphere has 642 vertices, so ``method="auto"`` takes the dense LAPACK path; every test
that checks a solver's answer therefore names the method, and the block Krylov-Schur solver and
ARPACK (``method="scipy"``) are judged by facts from outside the code: the unit sphere's
Laplace-Beltrami spectrum ``l(l+1)`` with multiplicity ``2l+1``, the definition
``S phi = lambda M phi`` (residual and ``M``-orthonormality), and a dense reference computed here
with LAPACK on the full matrix.
"""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from o3d_schrodinger.errors import SpectrumError
from o3d_schrodinger.discretization.operators import (bandwidth, cotangent_operator, laplacian,
                                                      natural_scale)
from o3d_schrodinger.spectral.spectrum import eigenpairs

from conftest import icosphere

METHODS = ["dense", "block", "scipy"]
ITERATIVE = ["block", "scipy"]


@pytest.fixture(scope="module")
def sphere_operator():
    v, f = icosphere(3)
    L = laplacian(v, f, bandwidth(v, f), backend="numpy")
    return v, f, L


@pytest.fixture(scope="module")
def cotangent_sphere():
    """Cotangent stiffness and lumped mass of the unit icosphere: ``S phi = lambda M phi``."""
    v, f = icosphere(3)
    S, M = cotangent_operator(v, f, backend="numpy")
    return S, M.diagonal()


@pytest.fixture(scope="module")
def dense_reference(sphere_operator, cotangent_sphere):
    """LAPACK on the full matrices, outside ``eigenpairs``: the standard and the generalised problem."""
    _, _, L = sphere_operator
    S, mass = cotangent_sphere
    std_vals, std_vecs = np.linalg.eigh(L.toarray())
    gen_vals, gen_vecs = scipy.linalg.eigh(S.toarray(), np.diag(mass))
    return {"standard": (std_vals, std_vecs), "generalised": (gen_vals, gen_vecs)}


def groups(vals, rel=1e-6):
    """Consecutive runs of equal eigenvalues (within ``rel`` of the largest one) as index lists."""
    out = [[0]]
    for i in range(1, len(vals)):
        if vals[i] - vals[i - 1] <= rel * abs(vals[-1]):
            out[-1].append(i)
        else:
            out.append([i])
    return out


@pytest.mark.parametrize("method", METHODS)
def test_sphere_multiplicities_and_ratio(sphere_operator, method):
    v, f, L = sphere_operator
    vals, vecs = eigenpairs(L, 16, method=method)
    assert vals[0] == pytest.approx(0, abs=1e-10 * vals[-1])
    # Laplace-Beltrami on the sphere: l(l+1) with multiplicity 2l+1 -> 0 | 2 x3 | 6 x5; the
    # icosahedral symmetry keeps the l = 1 and l = 2 groups exactly degenerate
    l1, l2 = vals[1:4], vals[4:9]
    assert np.ptp(l1) < 1e-6 * l1.mean() and np.ptp(l2) < 1e-6 * l2.mean()
    assert vals[4] - vals[3] > 0.5 * l1.mean()           # a real gap between the groups
    assert vals[9] - vals[8] > 0.5 * l1.mean()
    assert l2.mean() / l1.mean() == pytest.approx(6 / 2, rel=0.02)
    # and in the natural unit kappa / area, Weyl's constant: lambda = l(l+1) * 4 pi on the unit sphere
    unit = natural_scale(L, v, f)
    assert l1.mean() / unit == pytest.approx(2 * 4 * np.pi, rel=0.02)
    np.testing.assert_allclose(vecs.T @ vecs, np.eye(16), atol=1e-8)
    residual = np.linalg.norm(L @ vecs - vecs * vals, axis=0)
    assert residual.max() < 1e-8 * vals[-1]


@pytest.mark.parametrize("method", METHODS)
def test_unit_sphere_cotangent_spectrum_is_l_l_plus_1(cotangent_sphere, method):
    """With the mass matrix the eigenvalues are in 1 / length^2: l(l+1) itself on the unit sphere."""
    S, mass = cotangent_sphere
    k = 16
    vals, vecs = eigenpairs(S, k, mass, method=method)
    assert vals[0] == pytest.approx(0, abs=1e-9)
    expected = np.repeat([0.0, 2.0, 6.0, 12.0], [1, 3, 5, 7])
    np.testing.assert_allclose(vals[1:], expected[1:], rtol=0.02)
    # l = 1 and l = 2 stay exactly degenerate; l = 3 splits 3 + 4 under the icosahedral group
    sizes = [len(g) for g in groups(vals)]
    assert sizes == [1, 3, 5, 3, 4]
    # the definition itself: S phi = lambda M phi with phi^T M phi = I
    np.testing.assert_allclose(vecs.T @ (mass[:, None] * vecs), np.eye(k), atol=1e-10)
    residual = np.linalg.norm(S @ vecs - (mass[:, None] * vecs) * vals, axis=0)
    assert residual.max() < 1e-8 * vals[-1] * np.sqrt(mass.max())


def subspace_sine(A, B):
    """Sine of the largest principal angle between span(A) and span(B) (orthonormal columns)."""
    return float(np.linalg.norm(A - B @ (B.T @ A), 2))


@pytest.mark.parametrize("method", ITERATIVE)
def test_iterative_matches_dense_reference(sphere_operator, dense_reference, method):
    _, _, L = sphere_operator
    k = 12
    dvals, dvecs = dense_reference["standard"]
    vals, vecs = eigenpairs(L, k, method=method)
    np.testing.assert_allclose(vals[1:], dvals[1:k], rtol=1e-9)
    assert vals[0] == pytest.approx(0, abs=1e-10 * dvals[k])
    # eigenvectors of a repeated eigenvalue are only defined up to a rotation in their group:
    # compare the spans of the complete groups 0 | 2 x3 | 6 x5
    for g in groups(dvals[:k])[:-1]:
        assert subspace_sine(vecs[:, g], dvecs[:, g]) < 1e-7


@pytest.mark.parametrize("method", ITERATIVE)
def test_iterative_matches_dense_generalised(cotangent_sphere, dense_reference, method):
    S, mass = cotangent_sphere
    k = 12
    dvals, dvecs = dense_reference["generalised"]
    vals, vecs = eigenpairs(S, k, mass, method=method)
    np.testing.assert_allclose(vals[1:], dvals[1:k], rtol=1e-9)
    root = np.sqrt(mass)[:, None]                          # M^1/2 phi: orthonormal columns
    for g in groups(dvals[:k])[:-1]:
        assert subspace_sine(root * vecs[:, g], root * dvecs[:, g]) < 1e-7


@pytest.mark.parametrize("method", ITERATIVE)
def test_iterative_solvers_agree_on_a_bumpy_sphere(method):
    """No symmetry and a random potential: simple eigenvalues, so the vectors are unique up to sign
    and the documented sign rule (largest-magnitude entry positive) fixes them."""
    rng = np.random.default_rng(7)
    v, f = icosphere(3)
    v = v * (1.0 + 0.05 * rng.standard_normal(len(v)))[:, None]
    L = laplacian(v, f, bandwidth(v, f), backend="numpy")
    S = (L + sp.diags(5.0 * natural_scale(L, v, f) * rng.random(len(v)))).tocsr()
    k = 10
    dvals, dvecs = np.linalg.eigh(S.toarray())
    dvecs = dvecs[:, :k] * np.sign(dvecs[np.abs(dvecs[:, :k]).argmax(axis=0), np.arange(k)])
    vals, vecs = eigenpairs(S, k, method=method)
    np.testing.assert_allclose(vals, dvals[:k], rtol=1e-9)
    np.testing.assert_allclose(vecs, dvecs, atol=1e-7)


@pytest.mark.parametrize("method", METHODS)
def test_deterministic_for_repeated_eigenvalues(sphere_operator, method):
    _, _, L = sphere_operator
    a = eigenpairs(L, 9, method=method)
    b = eigenpairs(L, 9, method=method)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


@pytest.mark.parametrize("method", METHODS)
def test_constant_potential_shifts_spectrum(sphere_operator, method):
    _, _, L = sphere_operator
    c = 1e3 * float(L.diagonal().mean())
    vals0, _ = eigenpairs(L, 9, method=method)
    vals1, _ = eigenpairs(L + c * sp.eye(L.shape[0]), 9, method=method)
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
    with pytest.raises(ValueError):
        eigenpairs(L, 5, method="nope")
    with pytest.raises(ValueError):
        eigenpairs(L, 5, method="block", block=0)


@pytest.mark.parametrize("method", ITERATIVE)
def test_not_psd_is_refused_by_iterative_solvers(sphere_operator, method):
    """An operator with a clearly negative eigenvalue: the iterative solvers must say so too."""
    _, _, L = sphere_operator
    n = L.shape[0]
    with pytest.raises(SpectrumError, match="positive semi-definite"):
        eigenpairs(L - 0.5 * float(L.diagonal().mean()) * sp.eye(n), 5, method=method,
                   shift=-float(L.diagonal().max()) * 3)


def test_block_refuses_a_basis_that_does_not_fit(sphere_operator):
    _, _, L = sphere_operator
    with pytest.raises(SpectrumError, match="method='block'"):
        eigenpairs(L, 300, method="block", block=8)


@pytest.mark.parametrize("method", METHODS)
def test_bad_mass_is_refused(cotangent_sphere, method):
    S, mass = cotangent_sphere
    for bad in (mass[:-1], np.where(np.arange(mass.size) == 5, 0.0, mass),
                np.where(np.arange(mass.size) == 5, np.nan, mass)):
        with pytest.raises(SpectrumError, match="mass"):
            eigenpairs(S, 5, bad, method=method)


# ------------------------------------------------------------------ a shift that is not below
@pytest.mark.parametrize("method", METHODS)
def test_a_shift_inside_the_spectrum_is_moved_below_it(cotangent_sphere, dense_reference, method,
                                                       caplog):
    """shift=60 on the unit sphere lies above 64 eigenvalues (l(l+1) < 60 for l <= 7): the pairs
    returned are still the 20 lowest of LAPACK's generalised problem (before, the 20 nearest 60:
    errors up to 57), and the log says why the shift moved."""
    S, mass = cotangent_sphere
    ref = dense_reference["generalised"][0][:20]
    with caplog.at_level("INFO", logger="o3d_schrodinger.spectral.spectrum"):
        vals, vecs = eigenpairs(S, 20, mass, shift=60.0, method=method, verify=True)
    np.testing.assert_allclose(vals[1:], ref[1:], rtol=1e-8)
    assert abs(vals[0]) < 1e-8 * ref[-1]
    np.testing.assert_allclose(vecs.T @ (mass[:, None] * vecs), np.eye(20), atol=1e-8)
    if method != "dense":
        assert "lies above 64 eigenvalue(s)" in caplog.text


@pytest.mark.parametrize("method", ITERATIVE)
def test_a_singular_shift_is_reported_and_moved(sphere_operator, dense_reference, method, caplog):
    """shift=0 on a Laplacian is its lowest eigenvalue (S - 0 I is singular): before, "no
    convergence after 12 restarts"; now the log names the singular shift and the pairs are
    LAPACK's."""
    _, _, L = sphere_operator
    ref = dense_reference["standard"][0][:16]
    with caplog.at_level("INFO", logger="o3d_schrodinger.spectral.spectrum"):
        vals, _ = eigenpairs(L, 16, shift=0.0, method=method, verify=True)
    np.testing.assert_allclose(vals[1:], ref[1:], rtol=1e-8)
    assert "is an eigenvalue of the operator" in caplog.text and "singular" in caplog.text


def test_a_shift_below_the_spectrum_is_kept(cotangent_sphere, caplog):
    S, mass = cotangent_sphere
    with caplog.at_level("INFO", logger="o3d_schrodinger.spectral.spectrum"):
        eigenpairs(S, 10, mass, shift=-0.5, method="scipy")
    assert "must lie below" not in caplog.text
    with pytest.raises(ValueError, match="finite"):
        eigenpairs(S, 10, mass, shift=float("nan"), method="block")
