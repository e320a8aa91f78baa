"""The third round of hostile inputs and bad luck: each case gives a clear error or a reported
repair, never a traceback, a crash, lost data or a silent wrong answer."""

from __future__ import annotations

import errno
import json
import sqlite3
import subprocess
import sys
import warnings

import numpy as np
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.errors import CacheWarning, InvalidMeshError, InvalidTextureError, MeshFileError
from o3d_schrodinger.retrieval.storing.index import (IndexFileError, IndexResetError, SignatureIndex)

from conftest import icosphere, striped_colors
from shape_folders import cli_env, write_folder  # noqa: E402  (tests dir is on sys.path)
from textured import uv_sphere, write_obj  # noqa: E402

FAST = dict(k=10, samples=10, bins=30, backend="numpy")


def _sig(n, i):
    s = np.zeros(n)
    s[i] = 1.0
    return s


# ---------------------------------------------------------------- 1. two writers, one --new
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


# ---------------------------------------------------------------- 2. cache entries checked
def test_a_cache_entry_of_another_shape_is_recomputed_with_a_warning(tmp_path):
    from o3d_schrodinger.files import file_digest
    from o3d_schrodinger.retrieval.running.collection import compute_signatures
    from o3d_schrodinger.retrieval.storing.keys import params_key

    folder = tmp_path / "f"
    write_folder(folder, 3)
    paths = sorted(folder.glob("*.ply"))
    cache = tmp_path / "cache"
    first = compute_signatures(paths, FAST, workers=1, cache_dir=cache)
    key = params_key(FAST)
    a, b = (cache / key / f"{file_digest(p)}.npz" for p in paths[:2])
    b.write_bytes(a.read_bytes())                  # b's entry replaced by a's valid entry
    with pytest.warns(CacheWarning, match="computed from another file"):
        again = compute_signatures(paths, FAST, workers=1, cache_dir=cache)
    assert not again[1]["cached"] and again[0]["cached"]
    assert np.array_equal(again[1]["signature"], first[1]["signature"])
    other = cache / params_key(dict(FAST, k=11))
    other.mkdir()
    (other / a.name).write_bytes(a.read_bytes())   # a's entry under another parameter key
    with pytest.warns(CacheWarning, match="computed from other parameters"):
        got = compute_signatures(paths[:1], dict(FAST, k=11), workers=1, cache_dir=cache)
    assert not got[0]["cached"] and got[0]["signature"].shape == (11,)


# ---------------------------------------------------------------- 3. truncated texture
def test_a_png_cut_short_is_an_error_naming_the_image(tmp_path):
    V, F, UV = uv_sphere(12, 24)
    rows = 0.5 + 0.4 * np.sin(np.linspace(0, 12, 256))
    path = write_obj(tmp_path, V, F, UV, rows)
    png = tmp_path / "tex.png"
    data = png.read_bytes()
    png.write_bytes(data[:len(data) * 2 // 3])      # cut mid-stream: Open3D reads it part-black
    with pytest.raises(MeshFileError, match=r"tex\.png.*s\.mtl.*truncated or corrupt"):
        describe(path, **FAST)


def test_uv_seams_are_recorded_not_warned(tmp_path):
    V, F, UV = uv_sphere(12, 24)
    path = write_obj(tmp_path, V, F, UV, np.r_[np.ones(16), np.zeros(16)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")              # no RepairWarning for the seams
        d = describe(path, **FAST)
    assert any("UV texture's seams" in r for r in d.params["repairs"])


# ---------------------------------------------------------------- 4. NaN in the index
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


# ---------------------------------------------------------------- 5. unwritable caches
def test_an_unwritable_signature_cache_warns_once_and_the_run_finishes(tmp_path, monkeypatch):
    from o3d_schrodinger.retrieval.storing import cache as cache_mod
    from o3d_schrodinger.retrieval.running.collection import compute_signatures

    folder = tmp_path / "f"
    write_folder(folder, 3)
    paths = sorted(folder.glob("*.ply"))
    a_file = tmp_path / "not_a_folder"
    a_file.write_text("x")
    with pytest.warns(CacheWarning, match="not_a_folder cannot be written.*a file") as rec:
        got = compute_signatures(paths, FAST, workers=1, cache_dir=a_file)
    assert len([w for w in rec if issubclass(w.category, CacheWarning)]) == 1 and len(got) == 3

    def full(self, pkey, digest, result):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cache_mod.SignatureCache, "store", full)
    with pytest.warns(CacheWarning, match="no space left on device") as rec:
        got = compute_signatures(paths, FAST, workers=1, cache_dir=tmp_path / "c2")
    assert len([w for w in rec if issubclass(w.category, CacheWarning)]) == 1
    assert all(g["signature"].shape == (10,) for g in got)


def test_evaluate_with_a_cache_that_is_a_file_finishes(tmp_path, cli):
    folder = tmp_path / "f"
    write_folder(folder, 3)
    bad = tmp_path / "cachefile"
    bad.write_text("x")
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        code, out, err = cli("evaluate", folder, "--cache", bad, "--workers", "1", "--k", "10")
    assert code == 0 and "nearest" in out
    assert err.count("warning: signature cache") == 1 and "Traceback" not in err


def test_a_pyopencl_cache_that_cannot_be_written_warns_once(tmp_path):
    """XDG_CACHE_HOME a file: PyOpenCL's cache folder cannot be made (as when it is read-only)."""
    folder = tmp_path / "f"
    write_folder(folder, 2)
    xdg = tmp_path / "xdg_is_a_file"
    xdg.write_text("x")
    env = {**cli_env(), "XDG_CACHE_HOME": str(xdg)}
    env.pop("PYOPENCL_NO_CACHE", None)
    env.pop("POCL_CACHE_DIR", None)
    r = subprocess.run([sys.executable, "-m", "o3d_schrodinger", "describe",
                        str(folder / "shape00.ply"), "--k", "10", "-o", str(tmp_path / "x.npz")],
                       env=env, capture_output=True, text=True, timeout=300, cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr
    assert r.stderr.count("PyOpenCL's cache is off") <= 1


# ---------------------------------------------------------------- 6. a full disk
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


# ---------------------------------------------------------------- 7. every component small
def test_a_mesh_of_equal_small_components_keeps_them_all():
    v0, f0 = icosphere(1)
    parts = [(v0 + [3.0 * (i % 10), 3.0 * (i // 10), 0.0], f0 + i * len(v0)) for i in range(100)]
    v = np.vstack([p[0] for p in parts])
    f = np.vstack([p[1] for p in parts])
    from o3d_schrodinger.io.mesh import as_mesh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        md = as_mesh((v, f), min_component=0.05, min_vertices=20)
    assert md.n == len(v) and md.components == 100
    # a real fragment beside them is still dropped
    frag_v = v0 * 0.05 + [100.0, 0, 0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        md = as_mesh((np.vstack([v, frag_v]), np.vstack([f, f0 + len(v)])), min_component=0.005)
    assert md.n == len(v)


# ---------------------------------------------------------------- 8. damaged index metadata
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


# ---------------------------------------------------------------- 9. hints and options
def test_colours_a_little_above_one_get_no_8bit_hint():
    v, f = icosphere(2)
    c = striped_colors(v) * 1.53
    with pytest.raises(InvalidTextureError) as exc:
        describe((v, f, c), **FAST)
    assert "8-bit" not in str(exc.value) and "a little above 1" in str(exc.value)
    with pytest.raises(InvalidTextureError, match="look 8-bit"):
        describe((v, f, np.round(striped_colors(v) * 255)), **FAST)


@pytest.mark.parametrize("option, value, message", [
    ("histogram", "bogus", "histogram must be one of"),
    ("t0", float("nan"), "t0 must be a finite number"),
    ("alpha0", -1.0, "alpha0 must be a finite number >= 0"),
    ("bandwidth", "wide", "bandwidth must be 'robust', 'paper' or a number"),
    ("histogram_upper", 0.0, "histogram_upper must be positive"),
    ("samples", 0, "samples must be a positive integer"),
])
def test_every_option_is_checked_even_when_unused(option, value, message):
    v, f = icosphere(2)
    with pytest.raises((TypeError, ValueError), match=message):   # the spectrum does not use it
        describe((v, f, striped_colors(v)), **{**FAST, option: value})


def test_an_index_of_2_64_minus_1_is_shown_as_given():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 2 ** 64 - 1]], dtype=np.uint64)
    with pytest.raises(InvalidMeshError, match="outside \\[0, 4\\).*18446744073709551615"):
        describe((v, f), potential="none", k=1, samples=1)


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
