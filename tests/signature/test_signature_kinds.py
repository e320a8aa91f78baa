"""signature="spectrum" and "both" through describe, index, query and evaluate."""

from __future__ import annotations

import json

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


def test_both_distance_gives_each_part_its_median():
    rng = np.random.default_rng(0)
    H = rng.random((6, 10))
    H[:, :4] /= H[:, :4].sum(axis=1, keepdims=True)
    D = signature_distance_matrix(H, kind="both", bins=4)
    emd = signature_distance_matrix(H[:, :4], kind="histogram")
    l2 = np.linalg.norm(H[:, None, 4:] - H[None, :, 4:], axis=2)
    off = ~np.eye(6, dtype=bool)
    np.testing.assert_allclose(D, emd / np.median(emd[off]) + l2 / np.median(l2[off]))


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
    assert compare(a, b) == pytest.approx(emd(ha, hb) + np.linalg.norm(sa - sb))
    spec = describe((v, t), signature="spectrum", **kw)
    with pytest.raises(ValueError, match="other kinds"):
        compare(a, spec)
