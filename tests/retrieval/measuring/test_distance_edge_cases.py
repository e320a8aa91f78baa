"""Distance matrices and comparisons at their edges: no signatures, signatures of one kind but
another k, NaN values in a spectrum."""

from __future__ import annotations

import numpy as np
import pytest

from o3d_schrodinger import compare, describe
from o3d_schrodinger.retrieval.measuring.metrics import (ParameterMismatchError,
                                                         signature_distance_matrix,
                                                         signature_distances_to)
from o3d_schrodinger.signature.kinds import kind_of

from conftest import icosphere, striped_colors


@pytest.mark.parametrize("kind", ["spectrum", "histogram", "both", "parts"])
@pytest.mark.parametrize("empty", [[], np.zeros((0, 7))], ids=["list", "array"])
def test_no_signatures_give_an_empty_matrix(kind, empty):
    D = signature_distance_matrix(empty, kind=kind, bins=3)
    assert D.shape == (0, 0)


def test_one_signature_gives_a_one_by_one_matrix():
    np.testing.assert_array_equal(signature_distance_matrix([[1.0, 2.0]], kind="spectrum"), [[0.0]])


def test_spectra_of_another_k_say_k_not_kind():
    v, f = icosphere(2)
    a = describe((v, f, striped_colors(v)), k=10, backend="numpy")
    b = describe((v, f, striped_colors(v)), k=12, backend="numpy")
    with pytest.raises(ParameterMismatchError, match="k: 10 against 12") as info:
        compare(a, b)
    assert "other kinds" not in str(info.value)
    with pytest.raises(ValueError, match="two 'spectrum' signatures of 10 and 12 values .*k 10 "
                                         "and 12") as info:
        compare(a, b, allow_mismatch=True)
    assert "other kinds" not in str(info.value)


@pytest.mark.parametrize("kind", ["spectrum", "parts"])
def test_a_nan_value_is_an_error_as_in_a_histogram_not_a_nan_distance(kind):
    n = 62 if kind == "parts" else 4                 # a parts signature of k = 4 has 62 values
    S = np.random.default_rng(0).random((3, n))
    S[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"signatures\[1\] has 1 NaN or infinite values"):
        signature_distance_matrix(S, kind=kind)
    with pytest.raises(ValueError, match="NaN or infinite"):
        signature_distances_to(S[0], S, kind=kind)
    with pytest.raises(ValueError, match="NaN or infinite"):
        kind_of(kind).pair(S[0], S[1])
