"""``distance_histogram`` and ``rms_distance`` on inputs whose answers are computed by hand or by
brute force from the definitions in their docstrings."""

import itertools

import numpy as np
import pytest

from o3d_schrodinger.signature.histogram import distance_histogram, rms_distance


# --------------------------------------------------------------------------- distance_histogram
def test_rms_rule_bins_by_scale_on_zero_to_upper():
    # scale 2, [0, 3] in 6 bins of width 0.5: ratios 0, 0.5, 1, 1.5 open bins 0..3, one each
    hist, info = distance_histogram([0.0, 1.0, 2.0, 3.0], bins=6, scale=2.0, upper=3.0)
    np.testing.assert_array_equal(hist, [0.25, 0.25, 0.25, 0.25, 0, 0])
    assert hist.dtype == np.float64 and hist.shape == (6,)
    assert (info.rule, info.upper, info.scale, info.clipped) == ("rms", 3.0, 2.0, 0.0)
    assert info.as_dict()["range"] == [0.0, 3.0]


def test_bin_edges_are_closed_on_the_left():
    # width 1 on [0, 3]: an edge value starts the next bin, a value just below stays
    d = [0.0, np.nextafter(1.0, 0.0), 1.0, np.nextafter(2.0, 0.0), 2.0]
    hist, _ = distance_histogram(d, bins=3, scale=1.0, upper=3.0)
    np.testing.assert_array_equal(hist * 5, [2, 2, 1])


def test_values_beyond_upper_go_to_the_last_bin_and_are_counted():
    # [0, 3] in 3 bins; 3.0 is the upper edge itself (last bin, not clipped), 4 and 100 lie beyond
    d = [0.0, 0.5, 1.0, 1.5, 2.9, 3.0, 4.0, 100.0]
    hist, info = distance_histogram(d, bins=3, scale=1.0, upper=3.0)
    np.testing.assert_allclose(hist, np.array([2, 2, 4]) / 8, rtol=0, atol=1e-15)
    assert info.clipped == pytest.approx(2 / 8)
    assert hist.sum() == pytest.approx(1.0)            # none is dropped


def test_any_shape_is_flattened():
    d = np.array([[0.2, 1.2], [2.2, 5.0]])
    a, _ = distance_histogram(d, bins=3, scale=1.0)
    b, _ = distance_histogram(d.ravel(), bins=3, scale=1.0)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a * 4, [1, 1, 2])


def test_max_rule_divides_by_the_largest_value():
    # ratios 1/8, 1/4, 1/2, 1 in 4 bins of [0, 1]: 0.125 -> 0, 0.25 -> 1, 0.5 -> 2, 1 -> last bin
    hist, info = distance_histogram([1.0, 2.0, 4.0, 8.0], bins=4, rule="max", scale=123.0, upper=9.0)
    np.testing.assert_array_equal(hist, [0.25, 0.25, 0.25, 0.25])
    assert (info.rule, info.upper, info.scale, info.clipped) == ("max", 1.0, 8.0, 0.0)
    hist, _ = distance_histogram([0.0, 3.0, 6.0], bins=2, rule="max")
    np.testing.assert_allclose(hist, [1 / 3, 2 / 3])   # the maximum itself is in the last bin


def test_max_rule_is_scale_invariant():
    d = np.array([0.3, 0.7, 1.1, 2.9, 3.3])
    a, _ = distance_histogram(d, bins=5, rule="max")
    b, _ = distance_histogram(1e6 * d, bins=5, rule="max")
    np.testing.assert_array_equal(a, b)


def test_weights_target_areas_times_source_areas():
    # 2 sources x 3 targets; [0, 3] in 3 bins; 10 lies beyond the range
    d = [[0.0, 1.0, 2.5],
         [0.5, 2.0, 10.0]]
    # weight of entry (s, t): source_weights[s] * weights[t] -> [1, 2, 1, 3, 6, 3]
    hist, info = distance_histogram(d, bins=3, scale=1.0, weights=[1, 2, 1], source_weights=[1, 3])
    np.testing.assert_allclose(hist, np.array([1 + 3, 2, 1 + 6 + 3]) / 16)
    assert info.clipped == pytest.approx(3 / 16)
    # equal source weights when omitted -> [1, 2, 1, 1, 2, 1]
    hist, info = distance_histogram(d, bins=3, scale=1.0, weights=[1, 2, 1])
    np.testing.assert_allclose(hist, np.array([1 + 1, 2, 1 + 2 + 1]) / 8)
    assert info.clipped == pytest.approx(1 / 8)


def test_weights_make_the_histogram_independent_of_vertex_splitting():
    """Splitting a target vertex into two with half its area each changes nothing: the histogram is
    the distribution over the surface, not over the vertex list."""
    rng = np.random.default_rng(3)
    d = 3.5 * rng.random((4, 6))
    a = rng.random(6) + 0.1
    split_d = np.c_[d, d[:, 2]]
    split_a = np.r_[a[:2], a[2] / 2, a[3:], a[2] / 2]
    one, _ = distance_histogram(d, bins=7, scale=1.0, weights=a)
    two, _ = distance_histogram(split_d, bins=7, scale=1.0, weights=split_a)
    np.testing.assert_allclose(one, two, rtol=1e-12, atol=1e-15)
    # and without weights the duplicate counts twice, which a brute-force count confirms
    raw, _ = distance_histogram(split_d, bins=7, scale=1.0)
    counts = np.zeros(7)
    width = 3.0 / 7
    for x in split_d.ravel():
        counts[min(int(np.floor(x / width)), 6)] += 1
    np.testing.assert_allclose(raw, counts / counts.sum())


@pytest.mark.parametrize("kwargs, match", [
    ({"distances": [1.0], "bins": 0, "scale": 1.0}, "bins"),
    ({"distances": [1.0], "bins": 2.5, "scale": 1.0}, "bins"),
    ({"distances": [], "scale": 1.0}, "no distances"),
    ({"distances": [1.0, np.nan], "scale": 1.0}, "NaN"),
    ({"distances": [1.0, np.inf], "scale": 1.0}, "NaN"),
    ({"distances": [1.0]}, "scale"),
    ({"distances": [1.0], "scale": 0.0}, "scale"),
    ({"distances": [1.0], "scale": np.inf}, "scale"),
    ({"distances": [0.0, 0.0], "rule": "max"}, "zero"),
    ({"distances": [1.0], "rule": "median", "scale": 1.0}, "rule"),
    ({"distances": [[1.0, 2.0]], "scale": 1.0, "weights": [1.0]}, "weights"),
    ({"distances": [1.0, 2.0], "scale": 1.0, "weights": [1.0, 1.0]}, "weights"),
    ({"distances": [[1.0, 2.0]], "scale": 1.0, "weights": [0.0, 0.0]}, "weights"),
    ({"distances": [[1.0, 2.0]], "scale": 1.0, "weights": [1.0, -1.0]}, "weights"),
    ({"distances": [[1.0, 2.0]], "scale": 1.0, "weights": [1.0, 1.0], "source_weights": [1, 2]},
     "source_weights"),
])
def test_bad_inputs_are_refused(kwargs, match):
    kwargs = dict(kwargs)
    d = kwargs.pop("distances")
    with pytest.raises(ValueError, match=match):
        distance_histogram(d, **kwargs)


# --------------------------------------------------------------------------- rms_distance
def brute_force_rms(lam, phi, t, weights=None, shifted=True):
    """sqrt of the (area-weighted) mean of d_t(x, y)^2 over all ordered pairs (x, y), with
    d_t^2 = sum_j exp(-2 (lambda_j - lambda_1) t) (phi_j(x) - phi_j(y))^2 straight from the
    definition (lambda_1 = 0 when not ``shifted``)."""
    n, k = phi.shape
    a = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    ref = min(lam) if shifted else 0.0
    total = 0.0
    for x, y in itertools.product(range(n), range(n)):
        d2 = sum(np.exp(-2.0 * (lam[j] - ref) * t) * (phi[x, j] - phi[y, j]) ** 2 for j in range(k))
        total += a[x] * a[y] * d2
    return np.sqrt(total / a.sum() ** 2)


@pytest.fixture(scope="module")
def spectrum():
    rng = np.random.default_rng(11)
    lam = np.sort(rng.random(5) * 3.0) + 0.2
    phi = rng.standard_normal((9, 5))
    return lam, phi


@pytest.mark.parametrize("t", [0.0, 0.1, 1.5])
def test_rms_distance_equals_the_brute_force_pair_mean(spectrum, t):
    lam, phi = spectrum
    assert rms_distance(lam, phi, t) == pytest.approx(brute_force_rms(lam, phi, t), rel=1e-12)
    assert rms_distance(lam, phi, t, shifted=False) == pytest.approx(
        brute_force_rms(lam, phi, t, shifted=False), rel=1e-12)


@pytest.mark.parametrize("t", [0.0, 0.4])
def test_rms_distance_with_area_weights(spectrum, t):
    lam, phi = spectrum
    a = np.random.default_rng(5).random(phi.shape[0]) + 0.05
    got = rms_distance(lam, phi, t, weights=a)
    assert got == pytest.approx(brute_force_rms(lam, phi, t, weights=a), rel=1e-12)
    # only relative areas matter, and unequal areas really change the answer
    assert rms_distance(lam, phi, t, weights=7.0 * a) == pytest.approx(got, rel=1e-12)
    assert abs(got - rms_distance(lam, phi, t)) > 1e-3 * got
    # equal areas are the unweighted mean
    assert rms_distance(lam, phi, t, weights=np.full(phi.shape[0], 2.5)) == pytest.approx(
        rms_distance(lam, phi, t), rel=1e-12)


def test_rms_distance_matches_a_pair_mean_of_diffusion_distances_on_a_mesh():
    """On a real spectrum, the mean over all vertex pairs of the squared distances the library's
    ``diffusion_distances`` gives (an independent formula: |Psi_s|^2 + |Psi_x|^2 - 2 Psi_s . Psi_x)."""
    from o3d_schrodinger.spectral.diffusion import diffusion_distances
    from o3d_schrodinger.discretization.operators import cotangent_operator
    from o3d_schrodinger.spectral.spectrum import eigenpairs

    from conftest import icosphere

    v, f = icosphere(1)
    S, mass = cotangent_operator(v, f, backend="numpy")
    lam, phi = eigenpairs(S, 10, mass=mass, method="dense")
    t = 0.2
    D = diffusion_distances(lam, phi, np.arange(len(v)), t)
    assert rms_distance(lam, phi, t) == pytest.approx(np.sqrt(np.mean(D ** 2)), rel=1e-9)
    a = mass / mass.sum()
    assert rms_distance(lam, phi, t, weights=mass) == pytest.approx(np.sqrt(a @ D ** 2 @ a), rel=1e-9)
