"""Signature-cache entries are checked against their own content: a signature replaced inside
an entry (its other fields intact), a NaN or a short signature is a miss with one warning naming
the entry, computed again; a ``--cache`` that is a dangling link says so."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from o3d_schrodinger.errors import CacheWarning
from o3d_schrodinger.retrieval.running.collection import compute_signatures, file_digest, params_key

from shape_folders import write_folder

FAST = dict(k=10, samples=10, bins=30, backend="numpy")


def _rewrite(entry, signature):
    """The entry with its signature replaced and every other field as it was."""
    with np.load(entry, allow_pickle=False) as z:
        fields = {k: z[k] for k in z.files}
    fields["signature"] = signature
    with open(entry, "wb") as fh:
        np.savez(fh, **fields)


@pytest.fixture
def cached(tmp_path):
    folder = tmp_path / "f"
    paths = write_folder(folder, 3)
    cache = tmp_path / "cache"
    first = compute_signatures(paths, FAST, workers=1, cache_dir=cache)
    entries = [cache / params_key(FAST) / f"{file_digest(p)}.npz" for p in paths]
    return paths, cache, first, entries


@pytest.mark.parametrize("damage, message", [
    ("another shape's", "its content does not match its digest"),
    ("NaN", "10 of its 10 signature values are NaN"),
    ("short", "its signature has 4 values, a 'spectrum' signature of k=10 has 10"),
])
def test_a_damaged_signature_inside_an_entry_is_recomputed(cached, damage, message):
    paths, cache, first, entries = cached
    other = first[0]["signature"]
    _rewrite(entries[1], {"another shape's": other, "NaN": np.full_like(other, np.nan),
                          "short": other[:4]}[damage])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = compute_signatures(paths, FAST, workers=1, cache_dir=cache)
    said = [str(w.message) for w in caught if issubclass(w.category, CacheWarning)]
    assert len(said) == 1 and str(entries[1]) in said[0] and message in said[0]
    assert [r["cached"] for r in again] == [True, False, True]
    np.testing.assert_array_equal(again[1]["signature"], first[1]["signature"])
    third = compute_signatures(paths, FAST, workers=1, cache_dir=cache)   # written anew
    assert all(r["cached"] for r in third)


def test_evaluate_names_the_damaged_entry_and_finishes(cached, cli):
    paths, cache, first, entries = cached
    _rewrite(entries[2], np.full_like(first[2]["signature"], np.nan))
    with warnings.catch_warnings():
        warnings.simplefilter("always")            # printed by the command as warning: lines
        code, out, err = cli("evaluate", paths[0].parent, "--workers", "1", "--cache", cache,
                             *[f"--{k}={v}" for k, v in FAST.items()])
    assert code == 0, err
    assert err.count("warning: signature cache entry") == 1 and entries[2].name in err
    assert "mAP" in out


def test_a_dangling_cache_link_is_called_one(tmp_path):
    paths = write_folder(tmp_path / "f", 1)
    link = tmp_path / "cache"
    link.symlink_to(tmp_path / "elsewhere")
    with pytest.warns(CacheWarning, match=r"symbolic link to .*elsewhere, which does not exist"):
        compute_signatures(paths, FAST, workers=1, cache_dir=link)
