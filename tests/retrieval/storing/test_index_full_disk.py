"""An index on a full disk: SQLite says "disk I/O error" when it cannot grow the WAL index of an
existing file; the message is the full disk, not a damaged database, and the index is kept."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from o3d_schrodinger.retrieval.storing import index as index_module
from o3d_schrodinger.retrieval.storing.index import IndexFileError, SignatureIndex

PARAMS = dict(k=4, signature="spectrum")


def _io_error(*args, **kwargs):
    exc = sqlite3.OperationalError("disk I/O error")
    exc.sqlite_errorcode = 4874            # SQLITE_IOERR_SHMSIZE: what a full tmpfs gives
    exc.sqlite_errorname = "SQLITE_IOERR_SHMSIZE"
    raise exc


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "i.sqlite"
    with SignatureIndex(path, PARAMS) as idx:
        idx.add({"file": "a", "digest": "a", "signature": np.arange(4.0)})
    return path


def test_an_existing_index_on_a_full_disk_says_so(db, monkeypatch):
    monkeypatch.setattr(index_module, "_retry_busy", _io_error)    # PRAGMA journal_mode=WAL
    monkeypatch.setattr(index_module, "disk_full", lambda folder: True)
    with pytest.raises(IndexFileError, match=r"i\.sqlite: cannot write the index \(no space left "
                                             r"on device\)") as info:
        SignatureIndex(db, PARAMS)
    assert "not a usable SQLite database" not in str(info.value)
    monkeypatch.undo()
    with SignatureIndex(db) as idx:                                 # kept as it was
        assert idx.load()[0] == ["a"]


def test_a_disk_io_error_with_space_left_is_not_called_a_bad_database(db, monkeypatch):
    monkeypatch.setattr(index_module, "_retry_busy", _io_error)
    monkeypatch.setattr(index_module, "disk_full", lambda folder: False)
    with pytest.raises(IndexFileError, match=r"SQLite cannot write beside the index \(disk I/O "
                                             r"error: its -wal or -shm file\)") as info:
        SignatureIndex(db, PARAMS)
    assert "not a usable SQLite database" not in str(info.value)


def test_the_index_command_prints_one_line(db, monkeypatch, cli, tmp_path):
    from shape_folders import write_folder

    folder = tmp_path / "f"
    write_folder(folder, 2)
    monkeypatch.setattr(index_module, "_retry_busy", _io_error)
    monkeypatch.setattr(index_module, "disk_full", lambda folder: True)
    code, out, err = cli("index", folder, "--db", db, "--k", "4", "--signature", "spectrum",
                         "--workers", "1")
    assert code == 1 and err.strip() == f"error: {db}: cannot write the index (no space left " \
                                         "on device)"
