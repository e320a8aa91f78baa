"""A distance follows its signature's kind, and signatures of other parameters are not compared
without a word (issue contract: the numbers a user computes are those ``evaluate`` prints)."""

from __future__ import annotations

import numpy as np
import pytest

from o3d_schrodinger import compare, describe, distance_matrix, signature_distance_matrix
from o3d_schrodinger.parameters import mismatches
from o3d_schrodinger.retrieval.measuring.metrics import (ParameterMismatchError, retrieval_metrics,
                                               signature_distances_to)
from o3d_schrodinger.retrieval.measuring.datasets import embedded_dataset

FAST = dict(k=20, samples=20, bins=40, backend="numpy")


@pytest.fixture(scope="module")
def shapes():
    return [s for s in embedded_dataset(poses=2) if s.label in ("horse", "zebra", "snake")]


@pytest.fixture(scope="module")
def spectra(shapes):
    return [describe((s.vertices, s.triangles, s.colors), **FAST) for s in shapes]


def test_descriptions_carry_their_kind_into_the_distance(spectra):
    a, b = spectra[0], spectra[2]
    assert a.params["signature"] == "spectrum"
    euclid = float(np.linalg.norm(a.signature - b.signature))
    assert compare(a, b) == pytest.approx(euclid, rel=1e-12)
    D = signature_distance_matrix(spectra)
    assert D[0, 2] == pytest.approx(euclid, rel=1e-12)
    assert np.array_equal(distance_matrix(spectra), D)
    d = signature_distances_to(a, spectra)
    np.testing.assert_allclose(d, D[0], rtol=1e-12, atol=0)
    with pytest.raises(TypeError, match="kind= is required"):
        signature_distance_matrix(np.stack([s.signature for s in spectra]))
    with pytest.raises(ParameterMismatchError, match="kind='histogram' was asked"):
        signature_distance_matrix(spectra, kind="histogram")


def test_a_users_table_equals_evaluates(shapes, spectra, tmp_path):
    """Within/between means from the user's own matrix equal ``evaluate``'s on the same files."""
    from o3d_schrodinger.retrieval.measuring.datasets import write_dataset
    from o3d_schrodinger.retrieval.measuring.evaluation import evaluate_folder

    folder = write_dataset(tmp_path / "data", poses=2)
    results, _ = evaluate_folder(folder, dict(FAST, potential="log-gradient"), compare=False,
                                 workers=1, cache_dir=False)
    res = results["log-gradient"]
    descs = [describe(folder / f, **FAST) for f in res["files"]]
    D = signature_distance_matrix(descs)
    np.testing.assert_allclose(D, res["distance_matrix"], rtol=1e-12, atol=1e-12)
    mine = retrieval_metrics(D, res["labels"])
    for key in ("mean_within", "mean_between", "nearest_correct", "map"):
        assert mine[key] == pytest.approx(res[key], rel=1e-12), key


def test_histograms_are_compared_by_emd(shapes):
    s = shapes[0]
    h = [describe((x.vertices, x.triangles, x.colors), signature="histogram", **FAST)
         for x in (s, shapes[2])]
    from o3d_schrodinger.signature.emd import emd

    assert compare(*h) == pytest.approx(emd(h[0].signature, h[1].signature), rel=1e-12)
    assert signature_distance_matrix(h)[0, 1] == pytest.approx(compare(*h), rel=1e-12)


def test_other_parameters_are_refused_with_the_list(shapes, spectra):
    s = shapes[0]
    plain = describe((s.vertices, s.triangles, s.colors), potential="none", **FAST)
    with pytest.raises(ParameterMismatchError, match="potential: 'log-gradient' against 'none'"):
        compare(spectra[0], plain)
    assert compare(spectra[0], plain, allow_mismatch=True) > 0
    strong = describe((s.vertices, s.triangles, s.colors), **dict(FAST, alpha0=1000.0))
    with pytest.raises(ParameterMismatchError, match="alpha0: 100.0 against 1000.0"):
        signature_distance_matrix([spectra[0], strong])
    more = describe((s.vertices, s.triangles, s.colors), **dict(FAST, k=21))
    with pytest.raises(ValueError):
        compare(spectra[0], more)        # other lengths: never comparable
    # options a spectrum does not read do not block a comparison
    other_bins = describe((s.vertices, s.triangles, s.colors), **dict(FAST, bins=7, samples=5))
    assert compare(spectra[0], other_bins) == 0.0


def test_mismatches_read_only_what_is_used():
    assert mismatches({"signature": "spectrum", "bins": 10}, {"signature": "spectrum"}) == []
    assert mismatches({"signature": "histogram", "bins": 10}, {"signature": "histogram"}) == \
        ["bins: 10 against 120"]
    assert mismatches({"potential": "none", "alpha0": 5.0}, {"potential": "none"}) == []
    assert mismatches({"operator": "cotangent", "bandwidth": 0.1}, {}) == []
    assert mismatches({"backend": "numpy"}, {"backend": "opencl"}) == []


def test_index_query_checks_the_parameters(shapes, tmp_path):
    from o3d_schrodinger.retrieval.storing.index import SignatureIndex

    params = dict(FAST, potential="log-gradient")
    descs = [describe((s.vertices, s.triangles, s.colors), **params) for s in shapes]
    with SignatureIndex(tmp_path / "i.sqlite", params) as idx:
        for i, d in enumerate(descs):
            idx.add({"file": f"s{i}.ply", "digest": str(i), "signature": d.signature})
        got = idx.query(descs[1], 3)
        assert got[0]["file"] == "s1.ply" and got[0]["distance"] == 0.0
        s = shapes[1]
        plain = describe((s.vertices, s.triangles, s.colors), **dict(params, potential="none"))
        with pytest.raises(ParameterMismatchError, match="potential"):
            idx.query(plain, 3)
        with pytest.raises(TypeError, match="bare array"):
            idx.query(descs[1].signature, 3)
        assert idx.query(descs[1].signature, 3, allow_mismatch=True) == got
