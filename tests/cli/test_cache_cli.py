"""The cache folder: its size limit (``O3DS_CACHE_MAX_MB``), ``cache info`` and ``cache clear``."""

from __future__ import annotations

import json
import logging
import os
import time
import warnings

import numpy as np
import pytest

from o3d_schrodinger.retrieval.storing.cache import (DEFAULT_MAX_MB, ENV_MAX_MB, SignatureCache,
                                             cache_entries, cache_info, clear_cache, evict,
                                             max_cache_bytes)
from o3d_schrodinger.retrieval.running.collection import compute_signatures, list_meshes
from o3d_schrodinger.errors import CacheWarning
from shape_folders import write_folder

PARAMS = {"k": 20, "samples": 20}


@pytest.fixture(autouse=True)
def private_cache_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv(ENV_MAX_MB, raising=False)


def fake_entry(cache: SignatureCache, i: int, age_s: float, size: int = 4000):
    """A signature entry ``age_s`` seconds old whose file is about ``size`` bytes."""
    digest = f"{i:064x}"
    path = cache.store("0123456789abcdef", digest,
                       {"signature": np.zeros(size // 8), "params": {}, "timings": {}})
    stamp = time.time() - age_s
    os.utime(path, (stamp, stamp))
    return path


def test_limit_from_the_environment(monkeypatch):
    assert max_cache_bytes() == DEFAULT_MAX_MB * 2 ** 20
    monkeypatch.setenv(ENV_MAX_MB, "0.5")
    assert max_cache_bytes() == 2 ** 19
    monkeypatch.setenv(ENV_MAX_MB, "0")
    assert max_cache_bytes() is None                       # no limit
    monkeypatch.setenv(ENV_MAX_MB, "lots")
    with pytest.warns(CacheWarning, match="O3DS_CACHE_MAX_MB='lots'"):
        assert max_cache_bytes() == DEFAULT_MAX_MB * 2 ** 20


def test_evict_removes_the_least_recently_used_first(tmp_path):
    cache = SignatureCache(tmp_path / "c")
    paths = [fake_entry(cache, i, age_s=1000 - 100 * i) for i in range(5)]   # 0 is the oldest
    size = paths[0].stat().st_size
    assert cache.load("0123456789abcdef", f"{0:064x}") is not None           # a hit: 0 is the newest now
    removed = evict(cache.root, max_bytes=3 * size)
    assert removed == [paths[1], paths[2]]
    assert [p.exists() for p in paths] == [True, False, False, True, True]
    assert evict(cache.root, max_bytes=3 * size) == []                       # fits: nothing more
    other = tmp_path / "c" / "notes.txt"                                     # not the cache's own
    other.write_text("keep me")
    assert evict(cache.root, max_bytes=0) and other.is_file()
    assert not list((tmp_path / "c").rglob("*.npz"))


def test_compute_signatures_keeps_the_folder_under_the_limit(tmp_path, monkeypatch):
    folder = tmp_path / "m"
    write_folder(folder, 3)
    cache = tmp_path / "c"
    compute_signatures(list_meshes(folder), PARAMS, workers=1, cache_dir=cache)
    sizes = [e.bytes for e in cache_entries(cache)]
    assert len(sizes) == 3
    monkeypatch.setenv(ENV_MAX_MB, str((max(sizes) + min(sizes)) / 2 ** 20 * 1.01))
    res = compute_signatures(list_meshes(folder), {**PARAMS, "bins": 30}, workers=1, cache_dir=cache)
    assert not any(r["cached"] for r in res)
    left = cache_entries(cache)
    assert len(left) <= 2 and sum(e.bytes for e in left) <= max_cache_bytes()


def test_cache_info_and_clear_commands(tmp_path, cli):
    cache = SignatureCache(tmp_path / "c")
    for i in range(3):
        fake_entry(cache, i, age_s=10)
    slot = tmp_path / "c" / "pocl" / "slot0"
    slot.mkdir(parents=True)
    (slot / "kernel.bin").write_bytes(b"x" * 1000)
    code, out, err = cli("cache", "info", "--cache", tmp_path / "c", "--json")
    assert code == 0 and err == ""
    info = json.loads(out)
    assert info["signature"]["entries"] == 3 and info["pocl"] == {"entries": 1, "bytes": 1000,
                                                                  "in_use": 0}
    assert info["bytes"] == info["signature"]["bytes"] + 1000
    code, out, _ = cli("cache", "info", "--cache", tmp_path / "c")
    assert code == 0 and "3 entries" in out and "1 slots" in out and ENV_MAX_MB in out
    code, out, _ = cli("cache", "clear", "--cache", tmp_path / "c")
    assert code == 0 and "removed 4 entries" in out
    assert cache_info(tmp_path / "c")["bytes"] == 0 and not slot.exists()
    code, out, _ = cli("cache", "info")                    # the default folder, which is empty
    assert code == 0 and str(tmp_path / "xdg" / "o3d_schrodinger") in out


def test_clear_keeps_a_pocl_slot_a_process_holds(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    root = tmp_path / "c"
    slot = root / "pocl" / "slot3"
    slot.mkdir(parents=True)
    (slot / "k.bin").write_bytes(b"k")
    with open(root / "pocl" / "slot3.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert cache_info(root)["pocl"]["in_use"] == 1
        assert clear_cache(root) == {"removed": 0, "bytes": 0, "kept": 1}
        assert evict(root, max_bytes=0) == [] and slot.is_dir()
    assert clear_cache(root)["removed"] == 1 and not slot.exists()


def test_main_leaves_no_process_wide_state(tmp_path, capsys, monkeypatch):
    from o3d_schrodinger.cli.main import main

    monkeypatch.setattr(logging.getLogger(), "handlers", [])  # as in a fresh interpreter
    before = (warnings.showwarning, list(warnings.filters), list(logging.getLogger().handlers),
              logging.getLogger().level)
    assert main(["cache", "info", "--cache", str(tmp_path)]) == 0
    assert main(["-v", "cache", "clear", "--cache", str(tmp_path)]) == 0
    after = (warnings.showwarning, list(warnings.filters), list(logging.getLogger().handlers),
             logging.getLogger().level)
    assert after == before
    capsys.readouterr()
