"""The index from Python (issue 31, item 8): ``o3s.index_folder`` and ``o3s.open_index`` at the
top level; a query takes a mesh file, an indexed key or a Description, with ``weights=``;
results name files as the user gave them; the package version is stored and checked;
unlabelled files are reported; the command line takes ``-k`` and ``--k`` alike."""

from __future__ import annotations

import json
import sqlite3
import warnings
from pathlib import Path

import numpy as np
import pytest

import o3d_schrodinger as o3s
from o3d_schrodinger.retrieval.measuring.metrics import ParameterMismatchError
from o3d_schrodinger.retrieval.storing.index import IndexParameterError, SCHEMA_VERSION
from shape_folders import write_folder, write_shape

PARAMS = dict(k=20, samples=20, signature="histogram")


@pytest.fixture(scope="module")
def indexed(tmp_path_factory):
    """``root/scans`` (6 labelled shapes) indexed from ``root`` as the relative folder "scans"
    into ``root/out/idx.sqlite`` (another folder than the meshes')."""
    root = tmp_path_factory.mktemp("indexed")
    write_folder(root / "scans", 6)
    (root / "out").mkdir()
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(root)
        summary = o3s.index_folder("scans", "out/idx.sqlite", PARAMS, workers=1)
    return root, summary


def test_index_folder_and_open_index_are_at_the_top_level():
    from o3d_schrodinger.retrieval.running.indexing import index_folder
    from o3d_schrodinger.retrieval.storing.index import open_index

    assert o3s.index_folder is index_folder and o3s.open_index is open_index
    assert {"index_folder", "open_index", "IndexSummary", "SignatureIndex"} <= set(o3s.__all__)


def test_results_name_files_as_the_user_gave_them(indexed, monkeypatch):
    root, summary = indexed
    assert summary.total == 6 and summary.unlabelled == []
    monkeypatch.chdir(root)
    with o3s.open_index("out/idx.sqlite") as index:
        got = index.query("scans/shape02.ply", k=3)
    assert got[0]["file"] == "scans/shape02.ply" and got[0]["distance"] < 1e-12
    assert all(r["file"].startswith("scans/") and Path(r["file"]).is_file() for r in got)
    assert got[0]["key"] == "../scans/shape02.ply"            # the index's own name
    absolute = root / "abs.sqlite"
    o3s.index_folder(root / "scans", absolute, PARAMS, workers=1)
    with o3s.open_index(absolute) as index:
        assert index.query(root / "scans" / "shape02.ply", k=1)[0]["file"] == \
            str(root / "scans" / "shape02.ply")


def test_a_query_takes_a_file_a_key_or_a_description(indexed, monkeypatch, tmp_path):
    root, _ = indexed
    monkeypatch.chdir(root)
    new = write_shape(tmp_path / "new.ply", 9)                # not indexed: described
    d = o3s.describe(str(new), **PARAMS)
    with o3s.open_index("out/idx.sqlite") as index:
        by_file = index.query(new, k=6)
        by_description = index.query(d, k=6)
        assert by_file == by_description
        by_key = index.query("../scans/shape04.ply", k=6)    # an indexed key: stored
        by_name = index.query("scans/shape04.ply", k=6)      # the file as a result names it
        assert by_key == by_name and by_key[0]["key"] == "../scans/shape04.ply"
        monkeypatch.chdir(tmp_path)                           # the key is no file from here
        assert index.query("../scans/shape04.ply", k=6) == by_key
        with pytest.raises(FileNotFoundError, match="neither a mesh file nor a shape"):
            index.query("no/such.ply")
        with pytest.raises(TypeError, match="bare array"):
            index.query(d.signature)
        assert index.query(d.signature, k=6, allow_mismatch=True) == by_description
        other = o3s.describe(str(new), **dict(PARAMS, k=21))
        with pytest.raises(ParameterMismatchError, match="k"):
            index.query(other)


def test_weights_reach_the_parts_distance(tmp_path):
    folder = tmp_path / "m"
    write_folder(folder, 5)
    params = dict(k=20, samples=10, signature="parts")
    o3s.index_folder(folder, tmp_path / "p.sqlite", params, workers=1)
    d = o3s.describe(str(folder / "shape01.ply"), **params)
    with o3s.open_index(tmp_path / "p.sqlite") as index:
        default = index.query(d, k=5)
        texture = index.query(d, k=5, weights="texture")
        geometry = index.query(d, k=5, weights={"spectrum": 1.0})
    by_name = {r["key"]: r["distance"] for r in default}
    assert by_name != {r["key"]: r["distance"] for r in texture}
    others = [o3s.describe(r["file"], **params) for r in texture]
    for r, o in zip(texture, others):
        assert r["distance"] == pytest.approx(o3s.compare(d, o, weights="texture"), abs=1e-12)
    for r in geometry:
        o = o3s.describe(r["file"], **params)
        assert r["distance"] == pytest.approx(o3s.compare(d, o, weights={"spectrum": 1.0}),
                                              abs=1e-12)
    with o3s.open_index(tmp_path / "p.sqlite") as index, pytest.raises(ValueError, match="weights"):
        index.query(d, weights="nonsense")


def test_weights_are_refused_for_other_kinds(indexed, monkeypatch):
    root, _ = indexed
    monkeypatch.chdir(root)
    with o3s.open_index("out/idx.sqlite") as index, \
            pytest.raises(ValueError, match="weights are for 'parts'"):
        index.query("scans/shape01.ply", weights="texture")


def test_the_package_version_is_stored_and_checked(indexed, tmp_path, monkeypatch):
    root, _ = indexed
    db = tmp_path / "old.sqlite"
    o3s.index_folder(root / "scans", db, PARAMS, workers=1)
    with o3s.open_index(db) as index:
        assert index.package_version == o3s.__version__
    con = sqlite3.connect(db)
    con.execute("UPDATE meta SET value = '0.0.1' WHERE key = 'package_version'")
    con.execute("UPDATE meta SET value = 'feedfacefeedface' WHERE key = 'params_key'")
    con.commit()
    con.close()
    with o3s.open_index(db) as index:
        with pytest.raises(IndexParameterError, match=r"0\.0\.1.*" + o3s.__version__):
            index.query(root / "scans" / "shape01.ply")
        assert len(index.query(root / "scans" / "shape01.ply", allow_mismatch=True)) == 6
    with pytest.raises(IndexParameterError, match=r"built by o3d-schrodinger 0\.0\.1"):
        o3s.index_folder(root / "scans", db, PARAMS, workers=1)


def test_unlabelled_files_are_reported_at_index_time(tmp_path):
    folder = tmp_path / "m"
    write_folder(folder, 4, labels=False)
    labels = {"shape00.ply": "a", "shape01.ply": "b", "shape03.ply": "a"}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary = o3s.index_folder(folder, tmp_path / "l.sqlite", PARAMS, labels=labels,
                                   workers=1)
    assert summary.unlabelled == ["shape02.ply"]
    texts = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    assert any("1 indexed file(s)" in t and "shape02.ply" in t for t in texts)
    assert all(w.filename == __file__ for w in caught)        # the caller's line
    with warnings.catch_warnings(record=True) as caught:      # no labels at all: counted only
        warnings.simplefilter("always")
        summary = o3s.index_folder(folder, tmp_path / "n.sqlite", PARAMS, workers=1)
    assert summary.unlabelled == [f"shape{i:02d}.ply" for i in range(4)]
    assert not [w for w in caught if "no class" in str(w.message)]


def test_index_folder_reuses_the_index_parameters(indexed, tmp_path):
    root, _ = indexed
    db = tmp_path / "again.sqlite"
    o3s.index_folder(root / "scans", db, dict(PARAMS, k=21), workers=1)
    write_shape(root / "scans" / "shape06.ply", 6)
    try:
        with pytest.warns(UserWarning, match="no class in the labels .shape06.ply"):
            summary = o3s.index_folder(root / "scans", db, workers=1)  # params from the index
    finally:
        (root / "scans" / "shape06.ply").unlink()
    assert summary.added == 1 and summary.skipped == 6
    with o3s.open_index(db) as index:
        assert index.params["k"] == 21


def test_an_index_of_schema_2_is_read_and_upgraded(indexed, tmp_path):
    root, _ = indexed
    db = tmp_path / "v2.sqlite"
    o3s.index_folder(root / "scans", db, PARAMS, workers=1)
    con = sqlite3.connect(db)
    con.execute("ALTER TABLE shapes DROP COLUMN path")
    con.execute("UPDATE meta SET value = '2' WHERE key = 'schema_version'")
    con.execute("DELETE FROM meta WHERE key = 'package_version'")
    con.commit()
    con.close()
    with o3s.open_index(db) as index:                         # read as it is
        got = index.query(root / "scans" / "shape01.ply", k=1)
    assert got[0]["file"] == str(root / "scans" / "shape01.ply") and got[0]["distance"] < 1e-12
    o3s.index_folder(root / "scans", db, PARAMS, workers=1)   # opened for writing: upgraded
    con = sqlite3.connect(db)
    meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
    columns = {r[1] for r in con.execute("PRAGMA table_info(shapes)").fetchall()}
    con.close()
    assert meta["schema_version"] == str(SCHEMA_VERSION) and "path" in columns
    assert meta["package_version"] == o3s.__version__


def test_query_takes_k_with_one_or_two_dashes(indexed, cli, monkeypatch):
    root, _ = indexed
    monkeypatch.chdir(root)
    one = cli("query", "scans/shape03.ply", "--db", "out/idx.sqlite", "-k", "2", "--json")
    two = cli("query", "scans/shape03.ply", "--db", "out/idx.sqlite", "--k", "2", "--json")
    assert one[0] == two[0] == 0 and one[1] == two[1]
    results = json.loads(one[1])["results"]
    assert [r["file"] for r in results][0] == "scans/shape03.ply" and len(results) == 2
    by_key = cli("query", "../scans/shape03.ply", "--db", "out/idx.sqlite", "-k", "2", "--json")
    assert by_key[0] == 0 and json.loads(by_key[1]) == json.loads(one[1])


def test_describe_takes_k_with_one_or_two_dashes(cli, tmp_path):
    mesh = write_shape(tmp_path / "s.ply", 1)
    assert cli("describe", mesh, "-k", "12", "--samples", "8", "-o", tmp_path / "a.npz")[0] == 0
    assert cli("describe", mesh, "--k", "12", "--samples", "8", "-o", tmp_path / "b.npz")[0] == 0
    a, b = o3s.load(tmp_path / "a.npz"), o3s.load(tmp_path / "b.npz")
    assert a.params["k"] == b.params["k"] == 12
    np.testing.assert_array_equal(a.signature, b.signature)
