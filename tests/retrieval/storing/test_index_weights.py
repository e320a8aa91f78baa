"""Weights stored with an index (issue 34, item 2): ``index --labels CSV --weights learn`` fits
them to the index's labels and stores them, ``query`` uses them, ``query --weights`` and
``Index.query(weights=)`` choose at query time; schema 4 and the upgrade of older files."""

from __future__ import annotations

import json
import shutil
import sqlite3
import warnings

import numpy as np
import pytest

import o3d_schrodinger as o3s
from o3d_schrodinger.retrieval.storing.index import (SCHEMA_VERSION, IndexFileError,
                                                     IndexWeightsError)
from o3d_schrodinger.signature.kinds import kind_of
from o3d_schrodinger.signature.parts import WEIGHTS
from shape_folders import write_folder

PARAMS = dict(k=20, samples=20, signature="parts")
PARTS = kind_of("parts")


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """8 labelled shapes (4 classes) in a ``parts`` index with learned weights."""
    root = tmp_path_factory.mktemp("learned")
    write_folder(root / "scans", 8)
    db = root / "idx.sqlite"
    summary = o3s.index_folder(root / "scans", db, PARAMS, workers=1, weights="learn")
    return root, db, summary


def _distances(results):
    return {r["key"]: r["distance"] for r in results}


def test_index_stores_learned_weights_and_query_uses_them(learned):
    root, db, summary = learned
    assert summary.weights["mode"] == "learn" and summary.weights["fitted_on"] == 8
    with o3s.open_index(db) as index:
        stored = index.weights
        assert stored == summary.weights
        w = stored["weights"]
        assert set(w) == set(WEIGHTS["category"]) and all(v >= 0 for v in w.values())
        assert w != WEIGHTS["category"]
        files, classes, H = index.load()
        q = root / "scans" / "shape03.ply"
        by_default = index.query(q, k=8)
        assert by_default == index.query(q, k=8, weights="learn")
        # the ranking is the parts distance with the stored weights, not the category preset's
        i = [f.endswith("shape03.ply") for f in files].index(True)
        want = PARTS.to_many(H[i], H, weights=w)
        got = _distances(by_default)
        np.testing.assert_allclose([got[f] for f in files], want, rtol=1e-12, atol=1e-15)
        category = _distances(index.query(q, k=8, weights="category"))
        assert not np.allclose([category[f] for f in files], want)


def test_query_weights_choose_at_query_time(learned, cli):
    root, db, _ = learned
    q = root / "scans" / "shape05.ply"
    seen = {}
    for task in ("category", "articulated", "texture", "learn"):
        code, out, err = cli("query", q, "--db", db, "-k", "8", "--weights", task, "--json")
        assert code == 0, err
        seen[task] = _distances(json.loads(out)["results"])
    code, out, _ = cli("query", q, "--db", db, "-k", "8", "--json")
    assert code == 0 and _distances(json.loads(out)["results"]) == seen["learn"]
    with o3s.open_index(db) as index:
        assert _distances(index.query(q, k=8, weights="texture")) == seen["texture"]
    assert len({tuple(sorted(d.items())) for d in seen.values()}) == 4


def test_learn_without_labels_is_a_clear_error_before_any_work(tmp_path, cli):
    write_folder(tmp_path / "scans", 4, labels=False)
    db = tmp_path / "idx.sqlite"
    code, _, err = cli("index", tmp_path / "scans", "--db", db, "--weights", "learn",
                       "--signature", "parts", "--k", "20", "--samples", "20", "--workers", "1")
    assert code != 0 and "labels" in err and "--labels CSV" in err
    assert "Traceback" not in err and not db.exists()
    with pytest.raises(IndexWeightsError, match="fits the part weights of a 'parts' index"):
        o3s.index_folder(tmp_path / "scans", db, dict(PARAMS, signature="spectrum"),
                         labels={"shape00.ply": "a"}, weights="learn", workers=1)
    assert not db.exists()


def test_learn_at_query_time_needs_learned_weights(learned, tmp_path, cli):
    root, _, _ = learned
    db = tmp_path / "plain.sqlite"
    o3s.index_folder(root / "scans", db, PARAMS, workers=1)
    with o3s.open_index(db) as index:
        assert index.weights is None
        with pytest.raises(IndexWeightsError, match="--weights learn"):
            index.query(root / "scans" / "shape00.ply", k=2, weights="learn")
    code, _, err = cli("query", root / "scans" / "shape00.ply", "--db", db, "--weights", "learn")
    assert code != 0 and "holds no learned weights" in err and "Traceback" not in err
    # a task stored with the index is the queries' default
    o3s.index_folder(root / "scans", db, workers=1, weights="texture")
    with o3s.open_index(db) as index:
        q = root / "scans" / "shape00.ply"
        assert index.weights == {"mode": "preset", "weights": "texture"}
        assert index.query(q, k=8) == index.query(q, k=8, weights="texture")


def test_learned_weights_are_refitted_when_the_classes_change(learned, tmp_path):
    root, db0, _ = learned
    db = root / "relabelled.sqlite"       # beside the original: the same keys
    shutil.copy(db0, db)
    with o3s.open_index(db) as index:
        before = index.weights
    # relabel two shapes: a query warns that the weights are stale ...
    con = sqlite3.connect(db)
    con.execute("UPDATE shapes SET class = 'other' WHERE file LIKE '%shape0_.ply' AND "
                "(file LIKE '%0.ply' OR file LIKE '%1.ply')")
    con.commit()
    con.close()
    with o3s.open_index(db) as index, pytest.warns(UserWarning, match="refit"):
        index.query(root / "scans" / "shape02.ply", k=2)
    # ... and a run that relabels refits them (the folder's labels are the original ones)
    summary = o3s.index_folder(root / "scans", db, workers=1)
    assert summary.relabelled == 2 and summary.weights["mode"] == "learn"
    assert summary.weights["labels_digest"] == before["labels_digest"]
    with o3s.open_index(db) as index, warnings.catch_warnings():
        warnings.simplefilter("error")
        index.query(root / "scans" / "shape02.ply", k=2)


def test_schema_3_is_read_and_upgraded_and_a_newer_one_refused(learned, tmp_path):
    root, db0, _ = learned
    db = root / "v3.sqlite"
    shutil.copy(db0, db)
    con = sqlite3.connect(db)
    con.execute("DELETE FROM meta WHERE key = 'weights_json'")
    con.execute("UPDATE meta SET value = '3' WHERE key = 'schema_version'")
    con.commit()
    con.close()
    with o3s.open_index(db) as index:                  # read as it is: no stored weights
        assert index.weights is None
        q = root / "scans" / "shape01.ply"
        assert index.query(q, k=8) == index.query(q, k=8, weights="category")
    o3s.index_folder(root / "scans", db, workers=1, weights="learn")   # upgraded
    con = sqlite3.connect(db)
    meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
    con.execute("UPDATE meta SET value = '5' WHERE key = 'schema_version'")
    con.commit()
    con.close()
    assert SCHEMA_VERSION == 4 and meta["schema_version"] == "4"
    assert json.loads(meta["weights_json"])["mode"] == "learn"
    with pytest.raises(IndexFileError, match="schema version"):
        o3s.open_index(db)
