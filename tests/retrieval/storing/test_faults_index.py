"""Index, cache, pool and CLI faults (issue 9): no lost entry, no orphan, one error line."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import warnings

import numpy as np
import pytest

from conftest import ROOT
from o3d_schrodinger.retrieval.running.collection import compute_signatures, read_labels
from o3d_schrodinger.retrieval.storing.keys import params_key
from o3d_schrodinger.errors import CacheWarning, WorkerCrashError
from o3d_schrodinger.retrieval.running.executor import WorkerPool
from pool_probe import probe as _probe
from o3d_schrodinger.retrieval.storing.index import IndexFileError, SignatureIndex
from shape_folders import FAST, cli_command, cli_env, write_folder, write_shape

sys.path.insert(0, str(ROOT / "benchmarks"))
PARAMS = {"k": 20, "samples": 20}


@pytest.fixture(autouse=True)
def private_cache_home(monkeypatch, tmp_path_factory):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg")))


def keys(db):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return sorted(r[0] for r in con.execute("SELECT file FROM shapes"))
    finally:
        con.close()


# ---------------------------------------------------------------- 2. a worker crash
def test_a_worker_crash_costs_only_its_own_task(probe_importable):
    tasks = [(("value", i), {}) for i in range(6)]
    tasks[2] = (("crash",), {})
    with WorkerPool(2) as pool:
        got = dict(pool.run(_probe, tasks, [f"file{i}" for i in range(6)]))
        assert sorted(got) == list(range(6))
        assert isinstance(got[2], WorkerCrashError) and "file2" in str(got[2]) and "SIGSEGV" in str(got[2])
        assert [got[i] for i in (0, 1, 3, 4, 5)] == [0, 1, 3, 4, 5]
        again = dict(pool.run(_probe, [(("value", 9), {})]))  # the pool goes on after a crash
        assert again == {0: 9}


@pytest.mark.slow
def test_a_failing_file_never_removes_another_files_entry(tmp_path, cli):
    folder, db = tmp_path / "m", tmp_path / "i.sqlite"
    write_folder(folder, 4)
    code, out, _ = cli("index", folder, "--db", db, "--workers", "2", *FAST)
    assert code == 0 and len(keys(db)) == 4
    for i in (0, 1):  # two changed files; one of them is now broken
        write_shape(folder / f"shape{i:02d}.ply", i + 5)
    broken = folder / "shape01.ply"
    broken.write_bytes(broken.read_bytes()[:500])
    code, out, err = cli("index", folder, "--db", db, "--workers", "2", *FAST)
    assert code == 1 and "failed: shape01.ply" in err
    assert keys(db) == ["m/shape00.ply", "m/shape02.ply", "m/shape03.ply"]


# ---------------------------------------------------------------- 3. damaged / foreign SQLite
def test_damaged_or_foreign_index_is_refused_with_one_line(tmp_path, cli):
    folder, db = tmp_path / "m", tmp_path / "i.sqlite"
    write_folder(folder, 3)
    assert cli("index", folder, "--db", db, "--workers", "1", *FAST)[0] == 0
    con = sqlite3.connect(db)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    data = bytearray(db.read_bytes())
    page = 4096
    assert len(data) >= 3 * page
    data[page + 100: 2 * page] = np.random.default_rng(0).integers(0, 256, page - 100, dtype=np.uint8).tobytes()
    db.write_bytes(bytes(data))
    before = db.read_bytes()
    for args in (("index", folder, "--db", db, "--workers", "1", *FAST),
                 ("query", folder / "shape00.ply", "--db", db, *FAST[:0])):
        code, _, err = cli(*args)
        assert code == 1 and err.startswith("error: ") and err.count("\n") == 1, err
        assert "i.sqlite" in err
    assert db.read_bytes() == before  # nothing written into the damaged file
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE meta (k TEXT, v TEXT)")
    con.execute("CREATE TABLE shapes (name TEXT)")
    con.commit()
    con.close()
    with pytest.raises(IndexFileError, match="not a signature index"):
        SignatureIndex(other)
    with pytest.raises(IndexFileError, match="not a signature index"):
        SignatureIndex(other, PARAMS)


# ---------------------------------------------------------------- 4. corrupt cache entries
@pytest.mark.parametrize("damage", ["empty", "truncated"])
def test_corrupt_cache_entry_is_a_miss_with_one_warning(tmp_path, damage):
    folder = tmp_path / "m"
    paths = write_folder(folder, 1, labels=False)
    cache = tmp_path / "cache"
    first = compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)
    (entry,) = cache.rglob("*.npz")
    entry.write_bytes(b"" if damage == "empty" else entry.read_bytes()[:200])
    with pytest.warns(CacheWarning) as rec:
        again = compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)
    assert len(rec) == 1 and not again[0]["cached"]
    np.testing.assert_array_equal(first[0]["signature"], again[0]["signature"])
    third = compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)  # rewritten whole
    assert third[0]["cached"]


# ---------------------------------------------------------------- 5. kills, small
def test_three_kills_lose_nothing_and_leave_no_orphan(tmp_path):
    from kill_index import kill_loop

    rep = kill_loop(3, 12, seed=1, folder=tmp_path)
    assert rep["kills"] == 3
    assert rep["lost"] == rep["duplicated"] == rep["wrong"] == rep["orphans"] == 0, rep
    assert rep["final_matches_reference"] and rep["final_exit_code"] == 0
    assert all(code == 143 for code in rep["sigterm_exit_codes"])


# ---------------------------------------------------------------- 8, 9. keys and prune
def test_same_names_in_two_folders_and_prune(tmp_path, cli):
    a, b, db = tmp_path / "a", tmp_path / "b", tmp_path / "i.sqlite"
    write_shape(a.joinpath("s.ply") if a.mkdir() is None else a, 1)
    b.mkdir()
    write_shape(b / "s.ply", 2)
    assert cli("index", a, "--db", db, "--workers", "1", *FAST)[0] == 0
    assert cli("index", b, "--db", db, "--workers", "1", *FAST)[0] == 0
    assert keys(db) == ["a/s.ply", "b/s.ply"]
    (a / "s.ply").rename(a / "t.ply")
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # main() prints them on stderr
        code, _, err = cli("index", a, "--db", db, "--workers", "1", *FAST)
    assert code == 0 and "warning: " in err and "1 indexed shapes have no file any more (a/s.ply)" in err
    assert "--prune" in err
    code, out, _ = cli("index", a, "--db", db, "--prune", "--workers", "1", *FAST)
    assert code == 0 and "1 pruned" in out and keys(db) == ["a/t.ply", "b/s.ply"]


# ---------------------------------------------------------------- 15. concurrency, read-only
@pytest.mark.slow
def test_concurrent_creation_of_one_new_index(tmp_path):
    db = tmp_path / "new.sqlite"
    code = ("import sys; from o3d_schrodinger.retrieval.storing.index import SignatureIndex; "
            f"SignatureIndex(sys.argv[1], {PARAMS!r}).close()")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(db)], env=cli_env(),
                              stderr=subprocess.PIPE, text=True) for _ in range(6)]
    results = [(p.wait(timeout=120), p.communicate()[1]) for p in procs]  # communicate closes
    assert all(rc == 0 for rc, _ in results), results


def test_query_side_opens_read_only(tmp_path, monkeypatch):
    db = tmp_path / "i.sqlite"
    SignatureIndex(db, PARAMS).close()
    seen = []
    real = sqlite3.connect
    monkeypatch.setattr(sqlite3, "connect", lambda target, *a, **k: seen.append(target) or real(target, *a, **k))
    with SignatureIndex(db) as idx:
        assert len(idx) == 0
    assert seen and all("mode=ro" in str(t) for t in seen)


def test_unwritable_pocl_cache_falls_back_with_a_warning(tmp_path, monkeypatch):
    from o3d_schrodinger.discretization import opencl

    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setattr(opencl, "_POCL", {"dir": None, "lock": None})
    monkeypatch.setenv("POCL_CACHE_DIR", str(blocker / "pocl"))
    with pytest.warns(RuntimeWarning, match="POCL_CACHE_DIR=.*not a writable folder"):
        opencl.ensure_pocl_cache()
    import os

    assert os.environ["POCL_CACHE_DIR"] != str(blocker / "pocl")


# ---------------------------------------------------------------- 14, 17. CLI
@pytest.mark.slow
def test_usage_errors_exit_2_before_any_work(tmp_path):
    mesh = tmp_path / "absent.ply"  # never read: the usage check comes first
    for args in (["describe", mesh, "-o", tmp_path / "x.npz", "--k", "0"],
                 ["describe", mesh, "-o", tmp_path / "x.npz", "--bandwidth", "1e-300"],
                 ["describe", mesh, "-o", tmp_path / "no" / "x.npz"],
                 ["evaluate", tmp_path, "--json", tmp_path / "no" / "x.json"],
                 ["evaluate", tmp_path, "--figure", tmp_path],
                 ["index", tmp_path, "--db", tmp_path / "d.sqlite", "--workers", "0"]):
        r = subprocess.run(cli_command(*args), capture_output=True, text=True, timeout=120,
                           env=cli_env(), cwd=str(ROOT))
        assert r.returncode == 2 and "Traceback" not in r.stderr, (args, r.stderr)


def test_output_name_without_suffix_and_folder(tmp_path, cli):
    mesh = write_shape(tmp_path / "ball.ply", 1)
    code, out, _ = cli("describe", mesh, "-o", tmp_path / "result", *FAST)
    assert code == 0 and (tmp_path / "result.npz").is_file() and "result.npz" in out
    outdir = tmp_path / "outdir"
    outdir.mkdir()
    code, out, _ = cli("describe", mesh, "-o", outdir, *FAST)
    assert code == 0 and (outdir / "ball.npz").is_file()


def test_small_defects(tmp_path, cli, monkeypatch):
    bad = tmp_path / "labels.csv"
    bad.write_bytes(b"file,class\ncat\xe9.ply,cat\n")
    with pytest.raises(ValueError, match=r"labels\.csv: not UTF-8"):
        read_labels(bad)
    assert params_key({"backend": "numpy"}) == params_key({"backend": "opencl"})
    from o3d_schrodinger.cli.commands import evaluate

    monkeypatch.setattr(evaluate, "compare_and_report", lambda *a, **k: None)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        code, _, err = cli("evaluate", tmp_path, "--bins", "1", "--signature", "histogram")
        assert code == 0 and err.startswith("warning: --bins 1") and "mean nothing" in err
        code, _, err = cli("evaluate", tmp_path, "--bins", "1")  # a spectrum has no bins
        assert code == 0 and "--bins" not in err
    from o3d_schrodinger.cli.commands.index import add_parser as index_parser
    import argparse

    sub = argparse.ArgumentParser().add_subparsers()
    index_parser(sub)
    ev = argparse.ArgumentParser()
    evaluate.add_run_options(ev)
    assert sub.choices["index"].get_default("workers") == ev.get_default("workers") is None
