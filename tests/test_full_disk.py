"""A full disk: every output (an .npz, a JSON file, an index) says so and leaves no empty or partial
file."""

from __future__ import annotations

import errno
import sqlite3

import pytest

from o3d_schrodinger.retrieval.storing.index import IndexFileError, SignatureIndex

from shape_folders import write_folder  # noqa: E402  (tests dir is on sys.path)


def test_describe_on_a_full_disk_leaves_no_file_and_says_why(tmp_path, cli, monkeypatch):
    from o3d_schrodinger import files

    mesh = tmp_path / "m.ply"
    write_folder(tmp_path / "f", 1)
    (tmp_path / "f" / "shape00.ply").rename(mesh)
    out = tmp_path / "x.npz"
    out.write_bytes(b"an older result")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    code, _, err = cli("describe", mesh, "--k", "10", "-o", out)
    assert code == 1 and "x.npz" in err and "no space left on device" in err
    assert out.read_bytes() == b"an older result"                 # untouched
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".x.npz")] == []


def test_write_json_on_a_full_disk_leaves_no_empty_file(tmp_path, monkeypatch):
    from o3d_schrodinger import files
    from o3d_schrodinger.retrieval.measuring.evaluation import write_json

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    with pytest.raises(files.OutputFileError, match=r"r\.json.*no space left on device"):
        write_json({"a": 1}, tmp_path / "r.json")
    assert list(tmp_path.iterdir()) == []


def test_an_index_on_a_full_disk_says_so_and_leaves_no_empty_database(tmp_path, monkeypatch):
    real = sqlite3.connect

    class Full:
        def __init__(self, con):
            self.con = con

        def execute(self, sql, *a):
            if sql.lstrip().upper().startswith(("CREATE", "INSERT", "PRAGMA JOURNAL_MODE")):
                raise sqlite3.OperationalError("database or disk is full")
            return self.con.execute(sql, *a)

        def __getattr__(self, name):
            return getattr(self.con, name)

    monkeypatch.setattr(sqlite3, "connect", lambda *a, **k: Full(real(*a, **k)))
    db = tmp_path / "i.sqlite"
    with pytest.raises(IndexFileError, match=r"i\.sqlite: cannot write the index \(no space left"):
        SignatureIndex(db, dict(k=5))
    assert not db.exists()
