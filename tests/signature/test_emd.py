"""EMD: pyemd (Pele-Werman FastEMD) against the closed form and against a linear program."""

import numpy as np
import pytest
from scipy.optimize import linprog

from o3d_schrodinger.signature.emd import (emd, emd_closed_form, emd_pyemd, emd_to_many,
                                           ground_distance, pairwise_emd, quantize)
from o3d_schrodinger.errors import InvalidHistogramError


def lp_emd(a, b, D):
    """Transport problem solved by scipy's LP solver: an implementation nobody here wrote."""
    n = a.size
    A_eq = np.zeros((2 * n, n * n))
    for i in range(n):
        A_eq[i, i * n:(i + 1) * n] = 1
        A_eq[n + i, i::n] = 1
    res = linprog(D.ravel(), A_eq=A_eq, b_eq=np.r_[a, b], bounds=(0, None), method="highs")
    return res.fun


@pytest.fixture
def hists():
    rng = np.random.default_rng(7)
    H = rng.random((6, 120)) ** 3
    return H / H.sum(axis=1, keepdims=True)


def test_pyemd_equals_closed_form(hists):
    # FastEMD computes in integers at a resolution of 1e-6 of the mass: on histograms on that grid
    # the two agree to round-off; on any other histogram within the quantisation bound.
    for a in hists:
        for b in hists:
            qa, qb = quantize(a) / 1e6, quantize(b) / 1e6
            assert emd_pyemd(qa, qb) == pytest.approx(emd_closed_form(qa, qb), abs=1e-9)
            # triangle inequality of the EMD metric bounds the quantisation's effect
            bound = emd_closed_form(a, qa) + emd_closed_form(b, qb)
            assert abs(emd_pyemd(a, b) - emd_closed_form(a, b)) <= bound + 1e-12
            assert bound < 1e-3


def test_closed_form_equals_linear_program():
    rng = np.random.default_rng(2)
    a, b = rng.random(15), rng.random(15)
    a, b = a / a.sum(), b / b.sum()
    assert emd_closed_form(a, b) == pytest.approx(lp_emd(a, b, ground_distance(15)), abs=1e-8)


def test_thresholded_ground_distance_matches_linear_program():
    rng = np.random.default_rng(4)
    a, b = rng.random(12) ** 4, rng.random(12) ** 4
    a, b = a / a.sum(), b / b.sum()
    D = ground_distance(12, threshold=3)
    qa, qb = quantize(a) / 1e6, quantize(b) / 1e6
    assert emd_pyemd(qa, qb, threshold=3) == pytest.approx(lp_emd(qa, qb, D), abs=1e-9)
    assert emd_pyemd(a, b, threshold=3) <= emd_closed_form(a, b) + 1e-12


def test_pairwise_and_to_many(hists):
    D = pairwise_emd(hists)
    assert D.shape == (6, 6) and np.allclose(D, D.T) and np.all(np.diag(D) == 0)
    for i in range(6):
        for j in range(6):
            assert D[i, j] == pytest.approx(emd_closed_form(hists[i], hists[j]), abs=1e-12)
    np.testing.assert_allclose(emd_to_many(hists[2], hists), D[2], atol=1e-12)
    q = np.stack([quantize(h) / 1e6 for h in hists[:3]])
    np.testing.assert_allclose(pairwise_emd(q, method="pyemd"), pairwise_emd(q), atol=1e-9)


def test_shifted_delta_histograms():
    a = np.zeros(10); a[2] = 1
    b = np.zeros(10); b[7] = 1
    assert emd_closed_form(a, b) == pytest.approx(5.0)
    assert emd_pyemd(a, b) == pytest.approx(5.0)
    assert emd_pyemd(a, b, threshold=2) == pytest.approx(2.0)


@pytest.mark.parametrize("a,b,match", [
    (np.zeros(0), np.zeros(0), "empty"),
    (np.array([np.nan, 1.0]), np.array([0.5, 0.5]), "NaN"),
    (np.array([-1.0, 2.0]), np.array([0.5, 0.5]), "negative"),
    (np.zeros(3), np.ones(3), "zero total mass"),
    (np.ones(3) / 3, np.ones(4) / 4, "differ in length"),
    (np.array([1.0, 2.0, 3.0]), np.array([7.0, 14.0, 21.0]), "sums to 6, not 1"),
])
def test_bad_histograms(a, b, match):
    for fn in (emd_closed_form, emd_pyemd):
        with pytest.raises(InvalidHistogramError, match=match):
            fn(a, b)


def test_dtype_and_contiguity_coerced():
    a = np.arange(1, 21, dtype=np.float32)[::2]
    b = np.ones(10, dtype=np.int64)
    assert emd_pyemd(a, b, normalize=True) == pytest.approx(
        emd_closed_form(a, b, normalize=True), abs=a.size * 1e-6)
    assert emd_closed_form(a.astype(float) / a.sum(), b / 10) == pytest.approx(
        emd_closed_form(a, b, normalize=True), rel=1e-12)
    with pytest.raises(ValueError):
        emd(a, b, method="closed-form", threshold=2)


def test_scaled_copies_are_not_histograms():
    """A spectrum, or a histogram times 7, is refused instead of compared as equal (EMD 0)."""
    s = np.array([1.0, 2.0, 3.0])
    for fn in (emd, emd_closed_form, emd_pyemd):
        with pytest.raises(InvalidHistogramError, match="not a histogram"):
            fn(s, 7 * s)
    assert emd(s, 7 * s, normalize=True) == 0.0  # what the caller asked for
    with pytest.raises(InvalidHistogramError, match=r"signatures\[1\] sums to 7"):
        emd_to_many(s / 6, np.stack([s / 6, 7 * s / 6]))
    with pytest.raises(InvalidHistogramError, match="not 1"):
        pairwise_emd(np.stack([s, s]))
