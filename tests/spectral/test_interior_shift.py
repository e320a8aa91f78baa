"""The block solver's shift inside the wanted spectrum, against LAPACK on the same problem."""

import logging

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from o3d_schrodinger.discretization.operators import cotangent_assembly
from o3d_schrodinger.spectral import factorization
from o3d_schrodinger.spectral import spectrum
from o3d_schrodinger.spectral.factorization import interior_shift_invert, qdldl_available
from o3d_schrodinger.spectral.spectrum import eigenpairs

from conftest import cluster_angles, icosphere

pytestmark = pytest.mark.skipif(not qdldl_available(), reason="qdldl is not installed")
K_WANTED = 100


@pytest.fixture(scope="module")
def problem():
    """A bumpy sphere (no symmetry, no multiplicity) with a random potential: ``K + M diag(V)``,
    its lumped mass, and LAPACK's generalised eigenpairs of it."""
    v, f = icosphere(3)
    rng = np.random.default_rng(7)
    v = v * (1.0 + 0.04 * rng.standard_normal(len(v)))[:, None]
    K, mass = cotangent_assembly(v, f, backend="numpy")
    V = 3.0 * rng.random(len(v))
    S = (K + sp.diags(mass * V)).tocsr()
    vals, vecs = la.eigh(S.toarray(), np.diag(mass))
    return S, mass, vals, vecs, float(V.min()) - 1e-3


def scaled(S, mass):
    d = sp.diags(mass ** -0.5)
    return sp.csc_matrix(d @ S @ d)


def space_error(vals, X, Y, mass, rel=1e-6):
    """Largest sine between matching eigenspaces (M inner product), last cluster excluded."""
    w = np.sqrt(mass)[:, None]
    return cluster_angles(vals, X * w, Y * w, rel)


def spy_solves(monkeypatch):
    """The shifts the block solver ran from, in order."""
    shifts = []
    real = spectrum._block_attempts

    def spy(*args, **kwargs):
        shifts.append(kwargs.get("centre"))
        return real(*args, **kwargs)
    monkeypatch.setattr(spectrum, "_block_attempts", spy)
    return shifts


def test_the_shift_lands_inside_with_the_inertia_of_lapack(problem):
    S, mass, vals, _, lower = problem
    A = scaled(S, mass)
    solve, sigma = interior_shift_invert(A, K_WANTED, lower, float(mass.sum()))
    try:
        below = int(np.sum(vals < sigma))
        assert solve.negative == below
        lo, hi = (f * K_WANTED for f in factorization.INTERIOR_RANGE)
        assert lo <= below <= hi
        b = np.random.default_rng(0).standard_normal(A.shape[0])
        x = solve(b[:, None])[:, 0]
        np.testing.assert_allclose((A - sigma * sp.eye(A.shape[0])) @ x, b, atol=1e-9)
        with pytest.raises(ValueError, match="pattern"):
            solve.refactor(sp.csc_matrix(sp.eye(A.shape[0])))
    finally:
        solve.release()


def test_interior_eigenpairs_match_lapack(problem, monkeypatch):
    S, mass, vals, vecs, lower = problem
    shifts = spy_solves(monkeypatch)
    got, X = eigenpairs(S, K_WANTED, mass, shift=lower, method="block", factor="qdldl")
    assert len(shifts) == 1 and shifts[0] is not None and shifts[0] > vals[0]  # from inside
    np.testing.assert_allclose(got, vals[:K_WANTED], rtol=1e-10)
    assert space_error(vals[:K_WANTED], X, vecs[:, :K_WANTED], mass) < 1e-8
    old, Y = eigenpairs(S, K_WANTED, mass, shift=lower, method="block", factor="qdldl",
                        interior=False)
    assert shifts[1:] == [None]  # from below the spectrum
    np.testing.assert_allclose(old, vals[:K_WANTED], rtol=1e-10)


def test_a_shift_too_high_is_caught_by_the_count(problem, monkeypatch, caplog):
    """Accepting 90 of 100 eigenvalues below the shift: the 100 nearest it are not the lowest,
    the pairs found miss some of the 90, and the solve runs again from below the spectrum."""
    S, mass, vals, _, lower = problem
    monkeypatch.setattr(factorization, "INTERIOR_FRACTION", 0.9)
    monkeypatch.setattr(factorization, "INTERIOR_RANGE", (0.0, 1.0))
    shifts = spy_solves(monkeypatch)
    with caplog.at_level(logging.INFO, logger=spectrum.__name__):
        got, _ = eigenpairs(S, K_WANTED, mass, shift=lower, method="block", factor="qdldl")
    assert len(shifts) == 2 and shifts[0] is not None and shifts[1] is None
    assert "solving from below the spectrum" in caplog.text
    np.testing.assert_allclose(got, vals[:K_WANTED], rtol=1e-10)


def test_a_count_out_of_range_moves_the_shift(problem, monkeypatch):
    S, mass, vals, _, lower = problem
    monkeypatch.setattr(factorization, "INTERIOR_FRACTION", 0.8)  # Weyl's first guess: ~80 below
    refactors = []
    real = factorization._QdldlSolve.refactor
    monkeypatch.setattr(factorization._QdldlSolve, "refactor",
                        lambda self, A: refactors.append(1) or real(self, A))
    shifts = spy_solves(monkeypatch)
    got, _ = eigenpairs(S, K_WANTED, mass, shift=lower, method="block", factor="qdldl")
    assert refactors and len(shifts) == 1 and shifts[0] is not None
    assert int(np.sum(vals < shifts[0])) <= factorization.INTERIOR_RANGE[1] * K_WANTED
    np.testing.assert_allclose(got, vals[:K_WANTED], rtol=1e-10)


def test_no_accepted_factorisation_solves_from_below(problem, monkeypatch):
    S, mass, vals, _, lower = problem
    monkeypatch.setattr(factorization, "INTERIOR_GROWTH", 0.0)  # no factorisation passes
    shifts = spy_solves(monkeypatch)
    assert interior_shift_invert(scaled(S, mass), K_WANTED, lower, float(mass.sum())) is None
    got, _ = eigenpairs(S, K_WANTED, mass, shift=lower, method="block", factor="qdldl")
    assert shifts == [None]
    np.testing.assert_allclose(got, vals[:K_WANTED], rtol=1e-10)


def test_without_a_mass_or_with_another_factor_the_shift_stays_below(problem, monkeypatch):
    S, mass, vals, _, lower = problem
    shifts = spy_solves(monkeypatch)
    eigenpairs(S, 20, mass, shift=lower, method="block", factor="superlu")
    eigenpairs(scaled(S, mass), 20, shift=lower, method="block", factor="qdldl")
    assert shifts == [None, None]


def test_rayleigh_quotients_are_second_order_in_the_vectors(problem):
    """Eigenvectors tilted by 1e-6 toward other low modes give eigenvalues off by about 1e-12 of
    the spectrum's width there (the quotient's error is quadratic), sorted, with the columns
    and S X in the same order."""
    S, mass, vals, vecs, _ = problem
    A = scaled(S, mass)
    modes = vecs[:, :50] * np.sqrt(mass)[:, None]  # orthonormal eigenvectors of A
    rng = np.random.default_rng(1)
    shuffle = rng.permutation(12)
    X = modes[:, shuffle] + modes[:, 12:] @ (1e-6 * rng.standard_normal((38, 12)))
    got, Y, AY = spectrum.rayleigh_quotients(A, X)
    assert np.abs(got - vals[:12]).max() < 1e-9 * vals[49]  # first order: ~1e-6 of it
    assert np.all(np.diff(got) >= 0)
    np.testing.assert_array_equal(Y, X[:, np.argsort(shuffle)])
    np.testing.assert_allclose(AY, A @ Y, rtol=0, atol=1e-12 * abs(A).max())
