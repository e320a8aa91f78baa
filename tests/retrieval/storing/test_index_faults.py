"""Hostile files and bad luck around the signature index: each case gives a clear error, never a traceback,
lost data or a silent wrong answer."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys

import numpy as np
import pytest

from o3d_schrodinger.retrieval.storing.index import (IndexFileError, IndexResetError, SignatureIndex)

from shape_folders import cli_env, write_folder  # noqa: E402  (tests dir is on sys.path)


def _sig(n, i):
    s = np.zeros(n)
    s[i] = 1.0
    return s


def test_a_writer_stops_when_another_process_resets_the_index(tmp_path):
    db = tmp_path / "i.sqlite"
    old = dict(k=5, signature="spectrum")
    writer = SignatureIndex(db, old)
    writer.add({"file": "a", "digest": "a", "signature": _sig(5, 0)})
    with SignatureIndex(db, dict(k=6, signature="spectrum"), new=True) as other:
        other.add({"file": "b", "digest": "b", "signature": _sig(6, 1)})
    with pytest.raises(IndexResetError, match="reset by another process"):
        writer.add({"file": "c", "digest": "c", "signature": _sig(5, 2)})
    with pytest.raises(IndexResetError):
        writer.remove("b")
    writer.close()
    with SignatureIndex(db) as idx:                 # only the new index's rows
        files, _, H = idx.load()
    assert files == ["b"] and H.shape == (1, 6)
    # a --new with the same parameters is a new index too: the old writer stops
    writer = SignatureIndex(db, dict(k=6, signature="spectrum"))
    SignatureIndex(db, dict(k=6, signature="spectrum"), new=True).close()
    with pytest.raises(IndexResetError):
        writer.add({"file": "d", "digest": "d", "signature": _sig(6, 3)})
    writer.close()


def test_a_nan_signature_in_the_index_is_named_and_left_out(tmp_path):
    db = tmp_path / "i.sqlite"
    with SignatureIndex(db, dict(k=4, signature="spectrum")) as idx:
        for name, i in (("a", 0), ("b", 1), ("c", 2)):
            idx.add({"file": name, "digest": name, "signature": _sig(4, i)})
    con = sqlite3.connect(db)
    con.execute("UPDATE shapes SET signature = ? WHERE file = 'b'",
                (np.full(4, np.nan).astype("<f8").tobytes(),))
    con.commit()
    con.close()
    with SignatureIndex(db) as idx:
        with pytest.warns(RuntimeWarning, match=r"1 indexed signature.*NaN.*\bb\b"):
            got = idx.query(_sig(4, 0), 3, allow_mismatch=True)
    assert [r["file"] for r in got] == ["a", "c"]


@pytest.mark.parametrize("damage, message", [
    (("UPDATE meta SET value = 'not json{' WHERE key = 'params_json'",), "params_json is not JSON"),
    (("UPDATE meta SET value = '7' WHERE key = 'bins'",), "it says signatures have 7 values"),
    (("UPDATE meta SET value = 'x' WHERE key = 'bins'",), "bins is 'x'"),
])
def test_damaged_index_metadata_is_named_and_refused(tmp_path, damage, message, cli):
    db = tmp_path / "i.sqlite"
    params = dict(k=5, signature="spectrum")
    with SignatureIndex(db, params) as idx:
        idx.add({"file": "a", "digest": "a", "signature": _sig(5, 0)})
    con = sqlite3.connect(db)
    for sql in damage:
        con.execute(sql)
    con.commit()
    con.close()
    with pytest.raises(IndexFileError, match=rf"i\.sqlite: the index metadata is damaged \({message}"):
        SignatureIndex(db)
    with pytest.raises(IndexFileError, match="metadata is damaged"):
        SignatureIndex(db, params)
    folder = tmp_path / "f"
    write_folder(folder, 1)
    code, _, err = cli("index", folder, "--db", db, "--k", "5", "--workers", "1")
    assert code == 1 and "metadata is damaged" in err and "i.sqlite" in err


def test_an_entry_of_the_wrong_length_is_named(tmp_path):
    db = tmp_path / "i.sqlite"
    with SignatureIndex(db, dict(k=5)) as idx:
        idx.add({"file": "a", "digest": "a", "signature": _sig(5, 0)})
    con = sqlite3.connect(db)
    con.execute("DROP TABLE shapes")
    con.execute("CREATE TABLE shapes (file TEXT PRIMARY KEY, digest TEXT NOT NULL, class TEXT, "
                "bins INTEGER NOT NULL, signature BLOB NOT NULL, params_json TEXT NOT NULL, "
                "timings_json TEXT NOT NULL, added REAL NOT NULL)")
    con.execute("INSERT INTO shapes VALUES ('a', 'a', NULL, 5, ?, '{}', '{}', 0)", (b"\0" * 24,))
    con.commit()
    con.close()
    with pytest.raises(IndexFileError, match="entry 'a' holds 24 bytes where 40"):
        SignatureIndex(db)


def test_query_of_an_indexed_file_is_at_distance_zero(tmp_path):
    """Indexed by two workers (one thread each), queried in-process (two threads)."""
    folder = tmp_path / "f"
    write_folder(folder, 3)
    db = tmp_path / "i.sqlite"
    env = cli_env()
    r = subprocess.run([sys.executable, "-m", "o3d_schrodinger", "index", str(folder), "--db",
                        str(db), "--workers", "2", "--k", "20"], env=env, capture_output=True,
                       text=True, timeout=600, cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "o3d_schrodinger", "query",
                        str(folder / "shape01.ply"), "--db", str(db), "--json"],
                       env={**env, "O3DS_THREADS": "2"}, capture_output=True, text=True,
                       timeout=600, cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    first = json.loads(r.stdout)["results"][0]
    assert first["file"].endswith("shape01.ply") and first["distance"] == 0.0
