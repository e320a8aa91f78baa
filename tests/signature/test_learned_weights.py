"""Part weights learned from labels (signature/learning.py) and the scores evaluate reports for
them: leave-one-out, never in-sample."""

from __future__ import annotations

import json

import numpy as np
import pytest

from o3d_schrodinger.retrieval.measuring.evaluation import score_signatures
from o3d_schrodinger.retrieval.measuring.metrics import retrieval_metrics
from o3d_schrodinger.signature.kinds import kind_of
from o3d_schrodinger.signature.learning import (fit_weights, learning_prior, loo_weights,
                                                weighted_matrix)
from o3d_schrodinger.signature.parts import PART_SCALES, WEIGHTS, part_slices, parts_length

PARTS = kind_of("parts")
K = 3   # eigenpairs of the planted signatures: short parts, the same layout as real ones


def _layout():
    length = sum(parts_length(K).values())
    return length, part_slices(length)


def planted(seed=0, members=5):
    """Three classes whose regular members agree in the spectrum part. In each class one member
    (the odd one) has a spectrum of random noise, and a part of its own (colour, survival,
    potential) that only it and one class mate share. Fitted on all labels, a large weight of
    that part finds every odd member its mate (in-sample: every nearest in class); held out,
    the odd member's own part carries no signal in the other shapes, so nothing can raise its
    weight, and the odd member's nearest is whatever its noise is nearest to."""
    rng = np.random.default_rng(seed)
    length, sl = _layout()
    dedicated = ("colour", "survival", "potential")
    d = sl["spectrum"].stop - sl["spectrum"].start
    centres = rng.normal(size=(len(dedicated), d)) * 3 * PART_SCALES["spectrum"]
    S = np.zeros((len(dedicated) * members, length))
    labels, odd = [], []
    for c, part in enumerate(dedicated):
        for m in range(members):
            i = c * members + m
            labels.append(f"class{c}")
            if m == members - 1:
                odd.append(i)
                S[i, sl["spectrum"]] = rng.normal(size=d) * 3 * PART_SCALES["spectrum"]
            else:
                S[i, sl["spectrum"]] = centres[c] + rng.normal(size=d) * 0.1 * \
                    PART_SCALES["spectrum"]
        for i in (c * members, c * members + members - 1):
            S[i, sl[part]] = PART_SCALES[part]
    return S, labels, odd


def _nearest_correct_rows(D, labels):
    D = np.array(D, dtype=float)
    np.fill_diagonal(D, np.inf)
    return [labels[int(np.argmin(row))] == labels[i] for i, row in enumerate(D)]


def test_reported_score_is_leave_one_out_not_in_sample():
    S, labels, odd = planted()
    N = len(labels)
    mats = PARTS.part_matrices(S)
    prior, starts = learning_prior(PARTS)
    # the plant: fitted on every label, the weights find every shape a class mate ...
    in_sample = fit_weights(mats, labels, prior, starts=starts)
    assert retrieval_metrics(weighted_matrix(mats, in_sample), labels)["nearest_correct"] == N
    # ... and each query ranked by the weights fitted without it cannot
    by_hand = np.empty((N, N))
    for i in range(N):
        rest = [j for j in range(N) if j != i]
        w = fit_weights({p: M[np.ix_(rest, rest)] for p, M in mats.items()},
                        [labels[j] for j in rest], prior, starts=starts)
        by_hand[i] = sum(w[p] * mats[p][i] for p in mats)
    np.fill_diagonal(by_hand, 0.0)
    loo = retrieval_metrics(by_hand, labels)
    assert loo["nearest_correct"] < N
    assert not all(_nearest_correct_rows(by_hand, labels)[i] for i in odd)

    reported = score_signatures(S, labels, kind="parts", weights="learn")
    assert reported["scores"] == "leave-one-out" and reported["weights_mode"] == "learn"
    for key in ("nearest_correct", "second_nearest_correct", "first_tier", "map"):
        assert reported[key] == pytest.approx(loo[key]), key
    assert reported["nearest_correct"] < N
    np.testing.assert_allclose(reported["distance_matrix"], by_hand, rtol=1e-9, atol=1e-12)
    # the weights it hands back are the fit on every label (for an index or a user to use)
    for p, w in in_sample.items():
        assert reported["weights"][p] == pytest.approx(w, rel=1e-6, abs=1e-9)


def test_weights_are_non_negative_and_follow_the_part_that_separates():
    """Classes that only the colour part separates, in a collection where the geometry parts are
    noise: the fit moves weight from the shape part to the colour part, and every weight stays
    >= 0 (the colour carries the task, as for twins painted two ways)."""
    rng = np.random.default_rng(1)
    length, sl = _layout()
    S = np.zeros((24, length))
    labels = [f"c{i % 4}" for i in range(24)]
    colours = rng.normal(size=(4, sl["colour"].stop - sl["colour"].start))
    for i in range(24):
        for part in ("spectrum", "shape", "survival", "potential"):
            S[i, sl[part]] = rng.normal(size=sl[part].stop - sl[part].start) * PART_SCALES[part]
        S[i, sl["colour"]] = (colours[i % 4] + 0.05 * rng.normal(size=colours.shape[1])) * \
            PART_SCALES["colour"]
    mats = PARTS.part_matrices(S)
    prior, starts = learning_prior(PARTS)
    w = fit_weights(mats, labels, prior, starts=starts)
    assert set(w) == set(mats) and all(v >= 0 for v in w.values())
    assert w["colour"] / w["shape"] > 10 * prior["colour"] / prior["shape"]
    preset = retrieval_metrics(PARTS.matrix(S, weights="category"), labels)["nearest_correct"]
    learned = score_signatures(S, labels, kind="parts", weights="learn")
    assert learned["nearest_correct"] == 24 > preset
    for fold in loo_weights(mats, labels, prior, starts=starts):
        assert all(v >= 0 for v in fold.values())


def test_fitting_reads_only_the_matrices_whatever_parts_exist():
    """The fit works on any ``{part: matrix}`` (a kind with other parts fits the same way)."""
    rng = np.random.default_rng(2)
    X = rng.normal(size=(12, 2))
    labels = [i % 3 for i in range(12)]
    X[:, 0] = np.array(labels) * 3.0 + 0.1 * rng.normal(size=12)      # "good" separates
    mats = {"good": np.abs(X[:, :1] - X[:, :1].T), "noise": np.abs(X[:, 1:] - X[:, 1:].T),
            "zero": np.zeros((12, 12))}
    w = fit_weights(mats, labels, {"good": 1.0, "noise": 1.0})
    assert list(w) == ["good", "noise", "zero"] and w["zero"] == 0.0
    assert w["good"] > w["noise"] >= 0


def test_learning_needs_labels_with_a_class_of_two():
    S, _, _ = planted()
    with pytest.raises(ValueError, match="no class has two members"):
        score_signatures(S, [f"c{i}" for i in range(len(S))], kind="parts", weights="learn")
    with pytest.raises(ValueError, match="needs a class"):
        fit_weights(PARTS.part_matrices(S), [None] * len(S), WEIGHTS["category"])


def test_learn_is_refused_for_kinds_without_part_weights():
    S = np.abs(np.random.default_rng(3).normal(size=(6, 5)))
    with pytest.raises(ValueError, match="learn"):
        score_signatures(S, list("aabbcc"), kind="spectrum", weights="learn")


@pytest.fixture(scope="module")
def small_folder(tmp_path_factory):
    from shape_folders import write_folder

    root = tmp_path_factory.mktemp("learn-cli")
    write_folder(root / "scans", 8)
    return root


def test_evaluate_learn_writes_today_s_keys_and_the_fitted_weights(small_folder, cli):
    root = small_folder
    out = root / "learn.json"
    code, text, err = cli("evaluate", root / "scans", "--signature", "parts", "--weights",
                          "learn", "--k", "20", "--samples", "20", "--workers", "1",
                          "--cache", root / "cache", "--json", out)
    assert code == 0, err
    assert "leave-one-out" in text
    doc = json.loads(out.read_text())
    assert {"n", "nearest_correct", "second_nearest_correct", "mean_within", "mean_between",
            "first_tier", "second_tier", "dcg", "map", "files", "labels",
            "distance_matrix"} <= set(doc)
    assert doc["weights_mode"] == "learn" and doc["scores"] == "leave-one-out"
    assert set(doc["weights"]) == set(WEIGHTS["category"])
    assert all(v >= 0 for v in doc["weights"].values())
    assert set(doc["weights_folds"]) == set(doc["weights"])
    code, _, err = cli("evaluate", root / "scans", "--signature", "parts", "--k", "20",
                       "--samples", "20", "--workers", "1", "--cache", root / "cache",
                       "--json", root / "preset.json")
    preset = json.loads((root / "preset.json").read_text())
    assert code == 0 and preset["weights"] == "category" and preset["weights_mode"] == "preset"


def test_evaluate_learn_errors_are_clear(small_folder, tmp_path, cli):
    from shape_folders import write_folder

    code, _, err = cli("evaluate", small_folder / "scans", "--weights", "learn", "--k", "20",
                       "--workers", "1")
    assert code != 0 and "--signature parts" in err and "Traceback" not in err
    write_folder(tmp_path / "unlabelled", 4, labels=False)
    code, _, err = cli("evaluate", tmp_path / "unlabelled", "--signature", "parts", "--weights",
                       "learn", "--k", "20", "--workers", "1")
    assert code != 0 and "--labels CSV" in err and "Traceback" not in err
