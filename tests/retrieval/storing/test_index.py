"""The SQLite signature index and the ``index`` / ``query`` commands.

Expected values come from outside the code under test: sha256 from hashlib, classes from the
CSV read with the csv module, rows read with raw sqlite3, EMDs of delta histograms by hand
(``|i - j|``) and of real signatures by pyemd, and signatures from an in-process describe().
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
import warnings
import signal
import sqlite3
import subprocess
import time

import numpy as np
from pathlib import Path
import pytest

from o3d_schrodinger import progress
from o3d_schrodinger.errors import InvalidHistogramError
from o3d_schrodinger.retrieval.storing.index import (IndexFileError, IndexParameterError, SignatureIndex,
                                             query)

from shape_folders import (FAST, cli_command, cli_env, rankings, run_cli, write_folder,
                           write_shape)

SUMMARY = re.compile(r"(\d+) added, (\d+) replaced, (\d+) skipped(?:, (\d+) relabelled)?, "
                     r"(\d+) failed; (\d+) shapes indexed")


def summary(text):
    m = SUMMARY.search(text)
    if m is None:
        raise AssertionError(f"no summary line in {text!r}")
    added, replaced, skipped, relabelled, failed, total = m.groups()
    return dict(added=int(added), replaced=int(replaced), skipped=int(skipped),
                relabelled=int(relabelled or 0), failed=int(failed), total=int(total))


def rows(db):
    """Every shape row as read by plain sqlite3: {file: (digest, class, signature, added)}."""
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        out = {}
        for f, dg, c, bins, blob, added in con.execute(
                "SELECT file, digest, class, bins, signature, added FROM shapes"):
            out[Path(f).name] = (dg, c, np.frombuffer(blob, dtype="<f8").copy(), added)  # key: path
        return out
    finally:
        con.close()


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def csv_labels(path):
    with open(path, newline="") as fh:
        return {r["file"]: r["class"] for r in csv.DictReader(fh)}


@pytest.fixture(scope="module")
def folder8(tmp_path_factory):
    folder = tmp_path_factory.mktemp("shapes8")
    write_folder(folder, 8)
    return folder


@pytest.fixture(scope="module")
def serial_db(folder8, tmp_path_factory):
    """A fresh serial index of ``folder8``, built by the CLI in its own interpreter."""
    db = tmp_path_factory.mktemp("serial") / "serial.sqlite"
    res = run_cli("index", folder8, "--db", db, *FAST)
    assert res.returncode == 0, res.stderr
    assert summary(res.stdout)["added"] == 8
    return db


def test_index_holds_what_describe_computes(folder8, serial_db):
    from o3d_schrodinger import describe

    got = rows(serial_db)
    labels = csv_labels(folder8 / "labels.csv")
    assert sorted(got) == sorted(labels)
    for name, (digest, cls, sig, _) in got.items():
        assert digest == sha256(folder8 / name)
        assert cls == labels[name]
        assert sig.shape == (120,) and np.isclose(sig.sum(), 1.0)
    for name in ("shape00.ply", "shape05.ply"):
        ref = describe(str(folder8 / name), k=20, samples=20, signature="histogram").signature
        np.testing.assert_allclose(got[name][2], ref, rtol=0, atol=1e-12)
    con = sqlite3.connect(serial_db)
    try:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        meta = dict(con.execute("SELECT key, value FROM meta"))
    finally:
        con.close()
    stored = json.loads(meta["params_json"])
    assert (stored["k"], stored["samples"], stored["potential"]) == (20, 20, "log-gradient")


def test_adds_are_incremental_and_idempotent(tmp_path, cli):
    folder, db = tmp_path / "m", tmp_path / "i.sqlite"
    write_folder(folder, 3)
    code, out, _ = cli("index", folder, "--db", db, *FAST)
    assert code == 0 and summary(out) == dict(added=3, replaced=0, skipped=0, relabelled=0,
                                              failed=0, total=3)
    before = rows(db)
    for i in (3, 4):
        write_shape(folder / f"shape{i:02d}.ply", i)
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # main() prints them on stderr
        code, out, err = cli("index", folder, "--db", db, *FAST)   # not in labels.csv
    assert code == 0 and summary(out)["added"] == 2 and summary(out)["skipped"] == 3
    assert "5 shapes indexed, 2 of them without a class" in out
    assert re.search(r"warning: .*2 indexed file\(s\) .* no class .*shape03.ply", err)
    assert "without a class: shape03.ply, shape04.ply" in err
    after = rows(db)
    assert sorted(after) == [f"shape{i:02d}.ply" for i in range(5)]
    for name, row in before.items():  # untouched: same write time
        assert after[name][3] == row[3]
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        code, out, err = cli("index", folder, "--db", db, *FAST)
    assert code == 0 and summary(out)["added"] == 0 and summary(out)["skipped"] == 5
    assert {f: r[3] for f, r in rows(db).items()} == {f: r[3] for f, r in after.items()}


def test_changed_file_is_replaced(tmp_path, cli, serial_db):
    folder, db = tmp_path / "m", tmp_path / "i.sqlite"
    write_folder(folder, 3)
    assert cli("index", folder, "--db", db, *FAST)[0] == 0
    write_shape(folder / "shape01.ply", 6)  # now the bytes of the serial index's shape06.ply
    code, out, _ = cli("index", folder, "--db", db, *FAST)
    assert code == 0
    s = summary(out)
    assert (s["replaced"], s["skipped"], s["added"], s["total"]) == (1, 2, 0, 3)
    got = rows(db)["shape01.ply"]
    assert got[0] == sha256(folder / "shape01.ply")
    np.testing.assert_array_equal(got[2], rows(serial_db)["shape06.ply"][2])


def test_labels_default_explicit_and_updated(tmp_path, cli):
    folder, db = tmp_path / "m", tmp_path / "i.sqlite"
    write_folder(folder, 3)
    (folder / "labels.csv").rename(tmp_path / "classes.csv")
    assert cli("index", folder, "--db", db, *FAST)[0] == 0
    assert {r[1] for r in rows(db).values()} == {None}
    code, out, _ = cli("index", folder, "--db", db, "--labels", tmp_path / "classes.csv", *FAST)
    assert code == 0 and summary(out)["relabelled"] == 3 and summary(out)["skipped"] == 3
    labels = csv_labels(tmp_path / "classes.csv")
    assert {f: r[1] for f, r in rows(db).items()} == labels


def test_other_parameters_are_refused(tmp_path, cli):
    folder, db = tmp_path / "m", tmp_path / "i.sqlite"
    write_folder(folder, 2)
    assert cli("index", folder, "--db", db, *FAST)[0] == 0
    before = rows(db)
    code, out, err = cli("index", folder, "--db", db, "--k", "21", "--samples", "20")
    assert code == 1 and out == ""
    assert err.startswith("error: ") and err.count("\n") == 1 and "k: index 20, asked 21" in err
    unchanged = rows(db)
    assert sorted(unchanged) == sorted(before)
    assert all(np.array_equal(before[f][2], r[2]) and before[f][3] == r[3] for f, r in unchanged.items())
    code, out, _ = cli("index", folder, "--db", db, "--k", "21", "--samples", "20", "--new")
    assert code == 0 and summary(out)["added"] == 2
    with SignatureIndex(db) as idx:
        assert idx.params["k"] == 21
        params = dict(idx.params)
    for key, value in (("k", 20), ("potential", "none"), ("bins", 60), ("bandwidth", 0.1)):
        with pytest.raises(IndexParameterError, match=key) as info:
            SignatureIndex(db, {**params, key: value})
        assert isinstance(info.value, ValueError)


def test_kill_and_resume(folder8, serial_db, tmp_path):
    db = tmp_path / "killed.sqlite"
    log = tmp_path / "stderr.txt"
    with open(log, "wb") as err:
        proc = subprocess.Popen(cli_command("index", folder8, "--db", db, *FAST), env=cli_env(),
                                stdout=subprocess.DEVNULL, stderr=err)
    deadline, n = time.monotonic() + 60, 0
    try:
        while n < 1 and proc.poll() is None and time.monotonic() < deadline:
            try:
                con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
                try:
                    n = con.execute("SELECT count(*) FROM shapes").fetchone()[0]
                finally:
                    con.close()
            except sqlite3.Error:  # not created yet
                pass
            if n < 1:
                time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert n >= 1, f"no shape committed before the deadline: {log.read_text()!r}"
    assert proc.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    kept = rows(db)
    assert 1 <= len(kept) < 8, "the kill came too late to interrupt the run"
    con = sqlite3.connect(db)
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    finally:
        con.close()
    for name, (digest, _, sig, _) in kept.items():  # each row complete and right
        assert digest == sha256(folder8 / name)
        assert sig.shape == (120,) and np.all(np.isfinite(sig)) and np.isclose(sig.sum(), 1.0)
    res = run_cli("index", folder8, "--db", db, *FAST)
    assert res.returncode == 0, res.stderr
    s = summary(res.stdout)
    assert (s["added"], s["skipped"], s["total"]) == (8 - len(kept), len(kept), 8)
    con = sqlite3.connect(db)
    try:
        names = [Path(r[0]).name for r in con.execute("SELECT file FROM shapes")]
    finally:
        con.close()
    assert sorted(names) == [f"shape{i:02d}.ply" for i in range(8)]
    assert rankings(db) == rankings(serial_db)


def test_query_json_contract(folder8, serial_db, cli):
    code, out, _ = cli("query", folder8 / "shape03.ply", "--db", serial_db, "-k", "3", "--json")
    assert code == 0
    res = [{**r, "file": Path(r["file"]).name} for r in json.loads(out)["results"]]
    assert len(res) == 3 and all(set(r) >= {"file", "class", "distance"} for r in res)
    assert res[0]["file"] == "shape03.ply" and abs(res[0]["distance"]) < 1e-12
    from scipy.stats import wasserstein_distance

    stored = {f: r[2] for f, r in rows(serial_db).items()}
    labels = csv_labels(folder8 / "labels.csv")
    bins = np.arange(120.0)  # EMD with ground distance |i - j| = 1-D Wasserstein on bin indices
    ref = {f: wasserstein_distance(bins, bins, stored["shape03.ply"], h) for f, h in stored.items()}
    ranked = sorted(ref, key=lambda f: (ref[f], f))
    assert [r["file"] for r in res] == ranked[:3]
    for r in res:
        assert r["class"] == labels[r["file"]]
        assert r["distance"] == pytest.approx(ref[r["file"]], abs=1e-9)
    code, out, _ = cli("query", folder8 / "shape03.ply", "--db", serial_db, "-k", "50", "--json")
    everything = json.loads(out)["results"]
    assert code == 0 and sorted(Path(r["file"]).name for r in everything) == sorted(stored)
    d = [r["distance"] for r in everything]
    assert d == sorted(d)
    code, out, _ = cli("query", folder8 / "shape03.ply", "--db", serial_db, "-k", "2")
    lines = out.strip().splitlines()
    assert code == 0 and len(lines) == 3 and "shape03.ply" in lines[1] and ranked[1] in lines[2]


def _delta(bins, i):
    h = np.zeros(bins)
    h[i] = 1.0
    return h


def test_query_ranks_by_exact_emd(tmp_path):
    params = {"bins": 6, "k": 20, "signature": "histogram"}
    with SignatureIndex(tmp_path / "d.sqlite", params) as idx:
        for name, b in (("a", 0), ("b", 4), ("c", 1), ("d", 5)):
            assert idx.add({"file": name, "digest": name, "signature": _delta(6, b)},
                           label=name.upper()) == "added"
        assert idx.add({"file": "c", "digest": "c2", "signature": _delta(6, 2)}) == "replaced"
        with pytest.raises(TypeError, match="bare array carries no parameters"):
            query(idx, _delta(6, 1), 10)
        got = query(idx, _delta(6, 1), 10, allow_mismatch=True)  # k > N: all four
        # EMD between deltas at bins i and j is |i - j|
        assert [(r["file"], r["distance"]) for r in got] == [("a", 1.0), ("c", 1.0), ("b", 3.0),
                                                             ("d", 4.0)]
        assert [r["class"] for r in got] == ["A", None, "B", "D"]
        assert [r["file"] for r in query(idx, _delta(6, 5), 2, allow_mismatch=True)] == ["d", "b"]
        for bad in (0, -1, 1.5, True):
            with pytest.raises(ValueError, match="k must be a positive integer"):
                query(idx, _delta(6, 1), bad, allow_mismatch=True)
        with pytest.raises(ValueError, match=r"shape \(5,\)"):
            query(idx, np.ones(5) / 5, 3, allow_mismatch=True)
        with pytest.raises(InvalidHistogramError, match="not 1"):
            query(idx, np.ones(6), 3, allow_mismatch=True)  # masses, not a histogram
        with pytest.raises(ValueError, match="6 finite values"):
            idx.add({"file": "e", "digest": "e", "signature": np.ones(7)})
        with pytest.raises(ValueError, match="6 finite values"):
            idx.add({"file": "e", "digest": "e", "signature": np.full(6, np.nan)})
        assert len(idx) == 4
    files, classes, H = SignatureIndex(tmp_path / "d.sqlite").load()
    assert files == ["a", "b", "c", "d"] and H.shape == (4, 6) and H[2, 2] == 1.0


def test_bad_mesh_is_reported_and_skipped(tmp_path, cli, monkeypatch):
    # the failure is the only line on stderr: no progress lines, however slow the machine is
    monkeypatch.setattr(progress, "MIN_SECONDS", float("inf"))
    monkeypatch.setattr(progress, "INTERVAL", float("inf"))
    folder, db = tmp_path / "m", tmp_path / "i.sqlite"
    write_folder(folder, 2)
    whole = write_shape(tmp_path / "whole.ply", 5).read_bytes()
    (folder / "broken.ply").write_bytes(whole[: len(whole) // 2])
    for _ in range(2):  # the rerun skips the good ones and fails on the bad one again
        code, out, err = cli("index", folder, "--db", db, *FAST)
        assert code == 1
        # (a run over 5 s, on a busy machine, adds progress lines: not part of this contract)
        lines = [ln for ln in err.splitlines() if not ln.startswith("signatures: ")]
        assert len(lines) == 1 and lines[0].startswith("failed: broken.ply: ")
        assert summary(out)["failed"] == 1 and summary(out)["total"] == 2
    assert sorted(rows(db)) == ["shape00.ply", "shape01.ply"]
    good = folder / "shape01.ply"
    good.write_bytes(good.read_bytes()[:1000])  # an indexed file goes bad: its entry goes too
    code, _, err = cli("index", folder, "--db", db, *FAST)
    assert code == 1 and "failed: shape01.ply: " in err and "previous entry is removed" in err
    assert sorted(rows(db)) == ["shape00.ply"]


def test_query_refuses_an_index_of_other_defaults(folder8, serial_db, tmp_path, cli):
    db = tmp_path / "old.sqlite"
    _copy_sqlite(serial_db, db)
    con = sqlite3.connect(db)
    con.execute("UPDATE meta SET value = 'feedfacefeedface' WHERE key = 'params_key'")
    con.commit()
    con.close()
    code, out, err = cli("query", folder8 / "shape00.ply", "--db", db)
    assert code == 1 and out == "" and "rebuild" in err and "feedfacefeedface" in err


def _copy_sqlite(src, dst):
    a, b = sqlite3.connect(src), sqlite3.connect(dst)
    try:
        a.backup(b)
    finally:
        a.close()
        b.close()


def test_not_an_index(tmp_path, cli):
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database\n" * 100)
    for path in (text, tmp_path / "missing.sqlite"):
        with pytest.raises(IndexFileError, match=path.name):
            SignatureIndex(path)
        with pytest.raises(ValueError):
            query(path, np.ones(120), 3)
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE t (x)")
    con.close()
    with pytest.raises(IndexFileError, match="not a signature index"):
        SignatureIndex(other, {"bins": 120})
    write_folder(tmp_path / "m", 1)
    code, _, err = cli("query", tmp_path / "m" / "shape00.ply", "--db", text)
    assert code == 1 and err.startswith("error: ") and "notes.sqlite" in err
    assert not (tmp_path / "missing.sqlite").exists()
