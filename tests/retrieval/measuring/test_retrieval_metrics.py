"""Retrieval metrics on small hand-made distance matrices, values worked out by hand below."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from o3d_schrodinger.retrieval.measuring.metrics import (METRIC_KEYS, distance_matrix, nearest, ranking,
                                               retrieval_metrics)


def sym(n, pairs):
    D = np.zeros((n, n))
    for (i, j), d in pairs.items():
        D[i, j] = D[j, i] = d
    return D


def test_perfect_two_classes():
    D = [[0, 1, 4, 5], [1, 0, 3, 6], [4, 3, 0, 2], [5, 6, 2, 0]]
    m = retrieval_metrics(D, ["a", "a", "b", "b"])
    assert set(METRIC_KEYS) <= set(m)
    assert (m["n"], m["queries"], m["nearest_correct"], m["second_nearest_correct"]) == (4, 4, 4, 0)
    for key in ("first_tier", "second_tier", "dcg", "map"):
        assert m[key] == pytest.approx(1.0)
    # max off-diagonal 6; within: 1, 1, 2, 2; between: 4, 5, 3, 6 (each twice)
    assert m["mean_within"] == pytest.approx(1.5 / 6)
    assert m["mean_between"] == pytest.approx(4.5 / 6)


# Five shapes, classes a a a b b. Rankings (nearest first) and gains:
#   q0 (a): 3 1 4 2 -> 0 1 0 1   R=2  FT 1/2  ST 1  DCG (1/log2 2 + 1/log2 4)/(1 + 1/log2 2) = 0.75
#                                     AP (1/2 + 2/4)/2 = 0.5
#   q1 (a): 0 2 3 4 -> 1 1 0 0   perfect
#   q2 (a): 1 0 3 4 -> 1 1 0 0   perfect
#   q3 (b): 0 1 2 4 -> 0 0 0 1   R=1  FT 0  ST 0  DCG 1/log2 4 = 0.5  AP 1/4
#   q4 (b): 0 1 2 3 -> 0 0 0 1   same as q3
MIXED = sym(5, {(0, 1): 2, (0, 2): 5, (0, 3): 1, (0, 4): 3, (1, 2): 4, (1, 3): 6, (1, 4): 7,
                (2, 3): 8, (2, 4): 9, (3, 4): 10})
MIXED_LABELS = ["a", "a", "a", "b", "b"]


def test_mixed_ranking_by_hand():
    assert ranking(MIXED, 0).tolist() == [3, 1, 4, 2]
    assert nearest(MIXED, 3, 2).tolist() == [0, 1]


def test_mixed_metrics_by_hand():
    m = retrieval_metrics(MIXED, MIXED_LABELS)
    assert m["n"] == m["queries"] == 5
    assert m["nearest_correct"] == 2                    # q1, q2
    assert m["second_nearest_correct"] == 3             # q0, q1, q2
    assert m["first_tier"] == pytest.approx((0.5 + 1 + 1 + 0 + 0) / 5)
    assert m["second_tier"] == pytest.approx((1 + 1 + 1 + 0 + 0) / 5)
    assert m["dcg"] == pytest.approx((0.75 + 1 + 1 + 0.5 + 0.5) / 5)
    assert m["map"] == pytest.approx((0.5 + 1 + 1 + 0.25 + 0.25) / 5)
    # max 10; within pairs 2, 5, 4 (a) and 10 (b); between 1, 3, 6, 7, 8, 9
    assert m["mean_within"] == pytest.approx((2 + 5 + 4 + 10) / 4 / 10)
    assert m["mean_between"] == pytest.approx((1 + 3 + 6 + 7 + 8 + 9) / 6 / 10)


def test_singleton_class_is_a_distractor_not_a_query():
    D = sym(3, {(0, 1): 1, (0, 2): 2, (1, 2): 3})
    m = retrieval_metrics(D, ["a", "a", "b"])
    assert (m["n"], m["queries"]) == (3, 2)
    assert m["nearest_correct"] == 2
    assert m["second_nearest_correct"] == 0             # the only other shape is the singleton
    assert m["first_tier"] == m["second_tier"] == m["map"] == m["dcg"] == pytest.approx(1.0)
    assert m["mean_within"] == pytest.approx(1 / 3)
    assert m["mean_between"] == pytest.approx(2.5 / 3)


def test_a_singleton_that_comes_first_costs_the_queries():
    D = sym(3, {(0, 1): 3, (0, 2): 1, (1, 2): 1})
    m = retrieval_metrics(D, ["a", "a", "b"])
    assert m["nearest_correct"] == 0 and m["second_nearest_correct"] == 2
    assert m["first_tier"] == 0.0 and m["second_tier"] == 1.0
    assert m["map"] == pytest.approx(0.5)               # relevant at rank 2: P@2 = 1/2
    assert m["dcg"] == pytest.approx(1.0)               # 1/log2(2) over ideal 1


def test_only_singletons_give_nan_averages():
    m = retrieval_metrics(sym(2, {(0, 1): 1}), ["a", "b"])
    assert m["queries"] == 0 and m["nearest_correct"] == 0
    assert math.isnan(m["first_tier"]) and math.isnan(m["mean_within"])
    assert m["mean_between"] == pytest.approx(1.0)


def test_all_zero_distances_give_nan_means():
    m = retrieval_metrics(np.zeros((4, 4)), ["a", "a", "b", "b"])
    assert math.isnan(m["mean_within"]) and math.isnan(m["mean_between"])


def test_ties_go_to_the_lower_index():
    D = sym(3, {(0, 1): 1, (0, 2): 1, (1, 2): 2})
    assert nearest(D, 0, 2).tolist() == [1, 2]
    assert retrieval_metrics(D, ["a", "b", "a"])["nearest_correct"] == 1   # q0 -> 1 (b); q2 -> 0


def test_nearest_clips_k_and_checks_arguments():
    assert nearest(MIXED, 0, 10).tolist() == [3, 1, 4, 2]
    with pytest.raises(ValueError, match="k must be"):
        nearest(MIXED, 0, 0)
    with pytest.raises(IndexError, match=r"\[0, 5\)"):
        nearest(MIXED, 5, 1)


@pytest.mark.parametrize("D, match", [
    (np.zeros((2, 3)), "square"),
    (np.array([[0, np.nan], [np.nan, 0]]), "NaN"),
    (np.array([[0, -1.0], [-1.0, 0]]), "negative"),
])
def test_bad_matrices(D, match):
    with pytest.raises(ValueError, match=match):
        retrieval_metrics(D, ["a", "b"][:len(D)])


def test_label_count_must_match():
    with pytest.raises(ValueError, match="one entry per row"):
        retrieval_metrics(MIXED, ["a", "b"])


@settings(max_examples=30, deadline=None)
@given(st.integers(min_value=0, max_value=2**32 - 1))
def test_metrics_do_not_depend_on_the_order_of_the_shapes(seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(9, 2))
    D = np.linalg.norm(X[:, None] - X[None], axis=2)     # no ties with probability 1
    labels = list("aaabbbccd")
    perm = rng.permutation(9)
    a = retrieval_metrics(D, labels)
    b = retrieval_metrics(D[np.ix_(perm, perm)], [labels[i] for i in perm])
    for key in METRIC_KEYS:
        assert a[key] == pytest.approx(b[key], nan_ok=True)


def test_distance_matrix_against_hand_values_and_scipy():
    from scipy.stats import wasserstein_distance

    H = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0.5, 0.5, 0, 0], [0, 0.25, 0.25, 0.5]])
    with pytest.raises(TypeError, match="kind= is required"):
        distance_matrix(H)                              # a bare array does not say its kind
    D = distance_matrix(H, kind="histogram")
    assert D[0, 1] == pytest.approx(2.0)                # all mass moves two bins
    assert D[0, 2] == pytest.approx(0.5)                # half the mass moves one bin
    bins = np.arange(4.0)
    for i in range(4):
        for j in range(4):
            assert D[i, j] == pytest.approx(wasserstein_distance(bins, bins, H[i], H[j]))
    assert np.allclose(distance_matrix(H, kind="histogram", method="pyemd"), D)


def test_distance_matrix_rejects_unknown_method():
    with pytest.raises(ValueError, match="method must be one of"):
        distance_matrix(np.ones((2, 3)) / 3, kind="histogram", method="sinkhorn")
