"""The eigenvalues without the eigenvectors (``eigenpairs(vectors=False)``): a Krylov window of a
few dozen float64 columns, the converged vectors kept in float32 for deflation only. Checked
against LAPACK, the sphere's spectrum, the inertia count, and the solver with its full basis."""

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from o3d_schrodinger.discretization.operators import cotangent_laplacian
from o3d_schrodinger.errors import SpectrumError
from o3d_schrodinger.spectral import krylov, spectrum
from o3d_schrodinger.spectral.factorization import count_below, qdldl_available
from o3d_schrodinger.spectral.krylov import block_krylov_schur_values
from o3d_schrodinger.spectral.spectrum import eigenpairs

from conftest import icosphere

from test_fast_eigen import FACTORS, bumpy_operator


@pytest.fixture(scope="module")
def bumpy():
    S = bumpy_operator()
    return S, np.linalg.eigvalsh(S.toarray())


@pytest.fixture(scope="module")
def generalised():
    """A bumpy sphere's ``K + M diag(V)``, its lumped mass and LAPACK's generalised eigenvalues."""
    v, f = icosphere(3)
    rng = np.random.default_rng(3)
    v = v * (1.0 + 0.04 * rng.standard_normal(len(v)))[:, None]
    K, mass = cotangent_laplacian(v, f, backend="numpy")
    S = (K + sp.diags(mass * 3.0 * rng.random(len(v)))).tocsr()
    return S, mass, la.eigh(S.toarray(), np.diag(mass), eigvals_only=True)


@pytest.mark.parametrize("factor", FACTORS)
def test_the_window_finds_what_lapack_finds(bumpy, factor):
    """k = 40 through a window of 24 columns: the pairs lock window after window."""
    S, dense = bumpy
    vals, vecs = eigenpairs(S, 40, method="block", factor=factor, vectors=False, window=24)
    assert vecs is None
    np.testing.assert_allclose(vals, dense[:40], rtol=1e-10)


def test_the_default_window_agrees_with_the_full_basis(bumpy):
    S, dense = bumpy
    full, _ = eigenpairs(S, 60, method="block")
    vals, _ = eigenpairs(S, 60, method="block", vectors=False)
    np.testing.assert_allclose(vals, full, rtol=1e-11)
    np.testing.assert_allclose(vals, dense[:60], rtol=1e-10)


@pytest.mark.skipif(not qdldl_available(), reason="qdldl is not installed")
@pytest.mark.parametrize("interior", [True, False])
def test_the_generalised_problem_from_inside_and_from_below(generalised, interior):
    S, mass, dense = generalised
    vals, _ = eigenpairs(S, 50, mass=mass, method="block", factor="qdldl", interior=interior,
                         vectors=False, window=32)
    np.testing.assert_allclose(vals, dense[:50], rtol=1e-10)


def test_the_sphere_spectrum_and_its_multiplicities():
    """The unit sphere's Laplace-Beltrami eigenvalues are l (l + 1) with multiplicity 2 l + 1:
    clusters of 3, 5, 7, 9 and 11 against a block of 4, so the count check must run."""
    v, f = icosphere(4)
    K, mass = cotangent_laplacian(v, f, backend="numpy")
    vals, _ = eigenpairs(K, 36, mass=mass, vectors=False, block=4, window=32)
    exact = np.concatenate([[l * (l + 1)] * (2 * l + 1) for l in range(6)])
    assert vals[0] == pytest.approx(0, abs=1e-9)
    np.testing.assert_allclose(vals[1:], exact[1:36], rtol=0.02)  # the mesh's discretisation
    full, _ = eigenpairs(K, 36, mass=mass, block=4)
    np.testing.assert_allclose(vals[1:], full[1:], rtol=1e-10)  # the same eigenvalues exactly
    below = count_below(sp.diags(mass ** -0.5) @ K @ sp.diags(mass ** -0.5),
                        0.5 * (vals[-1] + full[-1] * 1.001))
    assert below >= 36


def test_the_solver_alone_on_a_known_spectrum():
    """theta_i = 1 / (i + 1) on a diagonal operator: every value, in order, and the vectors the
    lock callback sees are the coordinate vectors, orthonormal, once each."""
    n, k = 600, 30
    d = 1.0 / np.arange(1, n + 1)
    seen = []
    theta, info = block_krylov_schur_values(lambda B: d[:, None] * B, n, k,
                                            lambda X, t: seen.append((X.copy(), t.copy())),
                                            block=4, window=16, tol=1e-12, reorth=2.0)
    np.testing.assert_allclose(np.sort(theta)[::-1], d[:k], rtol=1e-12)
    X = np.hstack([x for x, _ in seen])
    assert X.shape == (n, k) and info.converged == k and info.restarts >= 2
    np.testing.assert_allclose(X.T @ X, np.eye(k), atol=1e-10)
    np.testing.assert_allclose(np.sort(np.abs(X).argmax(axis=0)), np.arange(k))


def test_a_window_too_small_for_the_operator_is_refused():
    with pytest.raises(RuntimeError, match="do not fit"):
        block_krylov_schur_values(lambda B: B, 30, 20, lambda X, t: None, block=4, window=16)


def test_a_pair_that_fails_the_eigen_equation_is_refused(bumpy, monkeypatch):
    """The residual of every locked vector is checked against S itself, not the solver's
    estimate: a solve that is not S's inverse is caught."""
    S, _ = bumpy
    real = krylov.block_krylov_schur_values

    noise = np.random.default_rng(0).random(S.shape[0])[:, None]  # symmetric, not S's

    def wrong_operator(solve, n, k, lock, **kw):
        return real(lambda B: solve(B) + 1e-2 * noise * B, n, k, lock, **kw)
    monkeypatch.setattr(spectrum, "block_krylov_schur_values", wrong_operator)
    with pytest.raises(SpectrumError, match="eigen-equation"):
        eigenpairs(S, 20, method="block", vectors=False, window=24)


def test_the_memory_is_the_window_and_float32_vectors():
    """The reason for the mode: about 8 (window + block) + 4 k bytes a row, not 8 (2.4 k + block)."""
    from o3d_schrodinger import memory

    n, k = 2_000_000, 100
    with_vectors = memory.estimate(n, k)
    values = memory.estimate(n, k, vectors=False)
    assert values["basis"] == n * (8 * (krylov.default_window(n, k) + 8) + 4 * k)
    assert (memory.estimate(500_000, k, vectors=False)["total"]
            == memory.estimate(500_000, k)["total"])  # below VALUES_MIN: the full solve
    assert values["basis"] < 0.5 * with_vectors["basis"] and values["eigenvectors"] == 0
    assert values["total"] < with_vectors["total"]
