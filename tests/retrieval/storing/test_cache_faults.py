"""Bad luck around the caches (signature entries, an unwritable folder, PyOpenCL's cache): a miss or
one warning, and the run finishes."""

from __future__ import annotations

import errno
import subprocess
import sys
import warnings

import numpy as np
import pytest

from o3d_schrodinger.errors import CacheWarning

from shape_folders import cli_env, write_folder  # noqa: E402  (tests dir is on sys.path)

FAST = dict(k=10, samples=10, bins=30, backend="numpy")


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
