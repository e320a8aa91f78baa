"""signature="spectrum" and "both" through describe, index, query and evaluate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.retrieval.measuring.metrics import signature_distance_matrix

from shape_folders import write_folder

FAST = ["--k", "20", "--samples", "20"]   # the signature kind is what these tests vary
from surfaces import graded_sphere


def test_sphere_spectrum_signature_is_weyl_normalised_l_l_plus_1():
    """On the unit sphere (area 4 pi) ShapeDNA's entries are l(l+1) 4 pi / j."""
    v, t = graded_sphere(4, 3.0)
    d = describe((v, t), potential="none", k=16, samples=10, signature="spectrum", backend="numpy")
    j = np.arange(1, 17)
    ll = np.repeat([0.0, 2.0, 6.0, 12.0], [1, 3, 5, 7])
    assert d.signature.shape == (16,)
    np.testing.assert_allclose(d.signature[1:], ll[1:] * 4 * np.pi / j[1:], rtol=0.03)
    assert d.params["signature"] == "spectrum" and d.params["histogram"] is None


def test_both_is_histogram_then_spectrum():
    v, t = graded_sphere(2, 3.0)
    kw = dict(potential="none", k=12, samples=10, backend="numpy")
    both = describe((v, t), signature="both", **kw).signature
    hist = describe((v, t), signature="histogram", **kw).signature
    spec = describe((v, t), signature="spectrum", **kw).signature
    np.testing.assert_array_equal(both, np.concatenate([hist, spec]))


def _both_by_hand(a, b, bins):
    """The ``both`` distance as documented, from the two kinds' own distances: the EMD (in
    bins) over the bins, plus the RMS difference of the spectra, each in its fixed unit."""
    from o3d_schrodinger import emd
    from o3d_schrodinger.signature.both import PART_UNITS

    hist = emd(a[:bins], b[:bins]) / bins
    spec = np.linalg.norm(a[bins:] - b[bins:]) / np.sqrt(a.size - bins)
    return hist / PART_UNITS["histogram"] + spec / PART_UNITS["spectrum"]


def _both_stack(rng, n, bins=4, k=6):
    H = rng.random((n, bins + k))
    H[:, :bins] /= H[:, :bins].sum(axis=1, keepdims=True)
    H[:, bins:] *= 30.0
    return H


def test_both_distance_is_each_part_in_its_fixed_unit():
    rng = np.random.default_rng(0)
    H = _both_stack(rng, 6)
    D = signature_distance_matrix(H, kind="both", bins=4)
    expected = np.array([[_both_by_hand(a, b, 4) for b in H] for a in H])
    np.testing.assert_allclose(D, expected, rtol=1e-12, atol=1e-12)
    # neither part is normalised by the collection: two shapes are not always 2 apart
    assert signature_distance_matrix(H[:2], kind="both", bins=4)[0, 1] != pytest.approx(2.0)


def test_both_units_are_the_measured_medians_of_real_dev():
    """The units are the documented measurement (benchmarks/kind_units.py on real_dev: median
    EMD / bins 0.0052, median RMS spectrum difference 1.02), rounded to one digit."""
    from o3d_schrodinger.signature.both import PART_UNITS

    assert PART_UNITS == {"histogram": 0.005, "spectrum": 1.0}


def test_a_both_distance_does_not_depend_on_the_collection():
    """Adding shapes to a collection changes no pair's distance, in a matrix or a query."""
    from o3d_schrodinger.retrieval.measuring.metrics import signature_distances_to

    rng = np.random.default_rng(1)
    H = _both_stack(rng, 8)
    small = signature_distance_matrix(H[:3], kind="both", bins=4)
    large = signature_distance_matrix(H, kind="both", bins=4)
    np.testing.assert_allclose(large[:3, :3], small, rtol=1e-12, atol=0)
    row = signature_distances_to(H[0], H[:3], kind="both", bins=4)
    np.testing.assert_allclose(signature_distances_to(H[0], H, kind="both", bins=4)[:3], row,
                               rtol=1e-12)
    np.testing.assert_allclose(row, small[0], rtol=1e-12, atol=1e-15)


def test_both_pair_matrix_and_index_query_agree(tmp_path):
    """compare(a, b), the row of distance_matrix and an index query give the same number for
    each pair, and indexing more shapes changes none of them."""
    from o3d_schrodinger import compare, distance_matrix
    from o3d_schrodinger.retrieval.running.indexing import index_folder
    from o3d_schrodinger.retrieval.storing.index import open_index

    params = dict(signature="both", k=20, samples=20, bins=16, backend="numpy")
    folder = tmp_path / "shapes"
    write_folder(folder, 5)
    files = sorted(folder.glob("*.ply"))
    d = [describe(f, **params) for f in files]
    D = distance_matrix(d)
    for i in range(len(d)):
        for j in range(len(d)):
            assert compare(d[i], d[j]) == pytest.approx(D[i, j], rel=1e-12, abs=1e-12)
    results = {}
    for count in (3, 5):
        sub = tmp_path / f"first{count}"
        sub.mkdir()
        for f in files[:count]:
            (sub / f.name).write_bytes(f.read_bytes())
        db = tmp_path / f"idx{count}.sqlite"
        index_folder(sub, db, params, workers=1)
        with open_index(db) as index:
            hits = index.query(d[0], k=count)
        results[count] = {Path(h["file"]).name: h["distance"] for h in hits}
        for name, dist in results[count].items():
            j = [f.name for f in files].index(name)
            assert dist == pytest.approx(D[0, j], rel=1e-12, abs=1e-12), (count, name)
    for name, dist in results[3].items():
        assert results[5][name] == dist


@pytest.mark.parametrize("kind", ["spectrum", "both"])
def test_index_and_query_with_signature_kind(tmp_path, cli, kind):
    folder = tmp_path / "shapes"
    write_folder(folder, 6)
    db = tmp_path / "idx.sqlite"
    code, out, err = cli("index", folder, "--db", db, "--signature", kind, "--workers", "1", *FAST)
    assert code == 0, err
    code, out, err = cli("query", folder / "shape02.ply", "--db", db, "-k", "6", "--json")
    assert code == 0, err
    res = json.loads(out)["results"]
    assert res[0]["file"].endswith("shape02.ply") and res[0]["distance"] == pytest.approx(0, abs=1e-9)
    assert len(res) == 6
    if kind == "spectrum":   # Euclidean distance of ShapeDNA vectors, recomputed here
        sig = {r["file"]: describe(folder / r["file"].split("/")[-1], signature="spectrum", k=20,
                                   samples=20).signature for r in res}
        q = sig[res[0]["file"]]
        for r in res:
            assert r["distance"] == pytest.approx(np.linalg.norm(sig[r["file"]] - q), rel=1e-9, abs=1e-9)
    # an index of another signature kind is refused, not mixed
    code, _, err = cli("index", folder, "--db", db, "--signature", "histogram", "--workers", "1", *FAST)
    assert code == 1 and "signature" in err


def test_evaluate_json_with_spectrum(tmp_path, cli):
    folder = tmp_path / "shapes"
    write_folder(folder, 8)
    out_json = tmp_path / "r.json"
    code, out, err = cli("evaluate", folder, "--signature", "spectrum", "--json", out_json,
                         "--no-cache", "--workers", "1", *FAST)
    assert code == 0, err
    doc = json.loads(out_json.read_text())
    D = np.array(doc["distance_matrix"])
    assert D.shape == (8, 8) and np.allclose(D, D.T) and np.all(np.diag(D) == 0)


def test_compare_uses_the_kinds_distance():
    from o3d_schrodinger import compare
    from o3d_schrodinger import emd

    v, t = graded_sphere(2, 3.0)
    kw = dict(potential="none", k=12, samples=10, backend="numpy")
    a = describe((v, t), signature="both", **kw)
    b = describe((v * [1.0, 1.2, 0.9], t), signature="both", **kw)
    ha, hb = a.signature[:a.params["bins"]], b.signature[:b.params["bins"]]
    sa, sb = a.signature[a.params["bins"]:], b.signature[b.params["bins"]:]
    bins = a.params["bins"]
    assert compare(a, b) == pytest.approx(emd(ha, hb) / bins / 0.005
                                          + np.linalg.norm(sa - sb) / np.sqrt(sa.size))
    spec = describe((v, t), signature="spectrum", **kw)
    with pytest.raises(ValueError, match="other kinds"):
        compare(a, spec)
