"""Mesh folders, labels, cache keys and the cached, parallel signature driver."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import icosphere, striped_colors
from o3d_schrodinger.retrieval.running import collection
from o3d_schrodinger.discretization import opencl
from o3d_schrodinger.files import file_digest
from o3d_schrodinger.retrieval.running.collection import (compute_signature_sets, compute_signatures,
                                                  default_cache_dir,
                                                  labels_from_names, largest_first, list_meshes,
                                                  read_labels, signature_set_task,
                                                  signature_task)
from o3d_schrodinger.retrieval.storing.keys import params_key
from o3d_schrodinger.errors import InvalidTextureError, MeshFileError, RepairWarning

PARAMS = {"k": 10, "samples": 10, "bins": 16, "backend": "numpy", "signature": "histogram"}


@pytest.fixture(autouse=True)
def private_cache_home(monkeypatch, tmp_path_factory):
    """Keep the default signature cache and PoCL slots out of the user's home."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg")))


def write_mesh(path, frequency=3.0, subdivisions=2):
    import open3d as o3d

    v, f = icosphere(subdivisions)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    m.vertex_colors = o3d.utility.Vector3dVector(striped_colors(v, frequency))
    assert o3d.io.write_triangle_mesh(str(path), m)
    return Path(path)


@pytest.fixture
def folder(tmp_path):
    d = tmp_path / "meshes"
    d.mkdir()
    for i, freq in enumerate((2.0, 3.0, 5.0)):
        write_mesh(d / f"ball{i}.ply", freq)
    return d


@pytest.fixture
def counting(monkeypatch):
    """Count the calls of describe() made by signature_task in this process."""
    calls = []
    real = collection.describe

    def spy(path, **kw):
        calls.append(Path(path).name)
        return real(path, **kw)

    monkeypatch.setattr(collection, "describe", spy)
    return calls


# --------------------------------------------------------------------------- folders and labels
def test_list_meshes_sorted_and_filtered(tmp_path):
    for name in ("b.ply", "a.OBJ", "c.off", "notes.txt", "d.stl", "e.glb", "f.gltf"):
        (tmp_path / name).write_text("x")
    (tmp_path / "sub.ply").mkdir()
    assert [p.name for p in list_meshes(tmp_path)] == ["a.OBJ", "b.ply", "c.off", "d.stl", "e.glb",
                                                       "f.gltf"]


def test_list_meshes_errors(tmp_path):
    with pytest.raises(NotADirectoryError, match="not a directory"):
        list_meshes(tmp_path / "missing")
    (tmp_path / "readme.md").write_text("x")
    with pytest.raises(FileNotFoundError, match="no mesh files"):
        list_meshes(tmp_path)


def test_read_labels_ignores_other_columns(tmp_path):
    p = tmp_path / "labels.csv"
    p.write_text("\ufefffile, class ,vertices\ncat0.ply,cat,10\n\n dog1.ply , dog ,20\n", encoding="utf-8")
    assert read_labels(p) == {"cat0.ply": "cat", "dog1.ply": "dog"}


@pytest.mark.parametrize("text, match", [
    ("name,class\na.ply,x\n", "must name the columns 'file' and 'class'"),
    ("", "must name the columns"),
    ("file,class\na.ply,x\nb.ply,\n", "line 3: empty 'file' or 'class'"),
    ("file,class\na.ply,x\na.ply,y\n", "line 3: 'a.ply' is listed twice"),
    ("file,class\n", "no label rows"),
])
def test_read_labels_errors_name_file_and_line(tmp_path, text, match):
    p = tmp_path / "labels.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=match) as err:
        read_labels(p)
    assert "labels.csv" in str(err.value)


def test_read_labels_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such labels file"):
        read_labels(tmp_path / "labels.csv")


def test_labels_from_names():
    assert labels_from_names(["cat10.ply", "x/horse_3.obj", "wolf.off", "42.ply"]) == \
        ["cat", "horse", "wolf", "42"]


# --------------------------------------------------------------------------- keys
def test_file_digest_is_sha256_of_the_bytes(folder):
    p = folder / "ball0.ply"
    assert file_digest(p) == hashlib.sha256(p.read_bytes()).hexdigest()
    assert file_digest(p) != file_digest(folder / "ball1.ply")


def test_params_key_stable_and_normalised():
    from o3d_schrodinger.pipeline import T0

    assert params_key({"k": 10, "bins": 16}) == params_key({"bins": 16, "k": 10})
    assert params_key({}) == params_key({"k": 100}) == params_key({"t0": None})
    assert params_key({}) == params_key({"t0": T0, "threads": 4})   # threads change no signature
    assert params_key({"k": 10}) != params_key({"k": 11})
    assert params_key({"potential": "none"}) != params_key({})
    assert params_key({"k": np.int64(10)}) == params_key({"k": 10})
    assert len(params_key({})) == 16 and int(params_key({}), 16) >= 0


def test_params_key_rejects_unknown_names():
    with pytest.raises(TypeError, match="'kk'"):
        params_key({"kk": 3})
    with pytest.raises(TypeError, match="must be a dict"):
        params_key([("k", 3)])


def test_default_cache_dir_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_cache_dir() == tmp_path / "o3d_schrodinger"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_cache_dir() == Path.home() / ".cache" / "o3d_schrodinger"


# --------------------------------------------------------------------------- one task
def test_signature_task(folder, monkeypatch, tmp_path):
    monkeypatch.setattr(opencl, "_POCL", {"dir": None, "lock": None})
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("POCL_CACHE_DIR", raising=False)
    res = signature_task(str(folder / "ball1.ply"), PARAMS)
    assert set(res) >= {"file", "digest", "signature", "params", "timings"}
    assert res["file"] == "ball1.ply" and res["digest"] == file_digest(folder / "ball1.ply")
    assert res["signature"].shape == (16,) and res["signature"].sum() == pytest.approx(1.0)
    assert res["params"]["k"] == 10 and res["timings"]["total"] > 0
    own = Path(os.environ["POCL_CACHE_DIR"])
    assert own.is_dir() and own.parent == tmp_path / "xdg" / "o3d_schrodinger" / "pocl"
    opencl._POCL["lock"].close()
    monkeypatch.setenv("POCL_CACHE_DIR", "/nonexistent-but-kept")
    signature_task(str(folder / "ball1.ply"), {**PARAMS, "potential": "none"})
    assert os.environ["POCL_CACHE_DIR"] == "/nonexistent-but-kept"


def test_pocl_slots_are_exclusive(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(opencl, "_POCL", {"dir": None, "lock": None})
    first = opencl._locked_slot()
    held = opencl._POCL["lock"]
    second = opencl._locked_slot()                      # slot 0 is locked: the next one
    assert first.endswith("slot0") and second.endswith("slot1")
    held.close()
    opencl._POCL["lock"].close()


def test_signature_task_is_picklable():
    import pickle

    assert pickle.loads(pickle.dumps(signature_task)) is signature_task


# --------------------------------------------------------------------------- the driver and its cache
def test_second_run_hits_the_cache(folder, tmp_path, counting):
    paths = list_meshes(folder)
    cache = tmp_path / "cache"
    first = compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)
    assert sorted(counting) == ["ball0.ply", "ball1.ply", "ball2.ply"]
    assert [r["cached"] for r in first] == [False] * 3
    assert [r["file"] for r in first] == ["ball0.ply", "ball1.ply", "ball2.ply"]
    counting.clear()
    second = compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)
    assert counting == [] and all(r["cached"] for r in second)
    for a, b in zip(first, second):
        assert np.array_equal(a["signature"], b["signature"])
        assert a["digest"] == b["digest"] and a["params"] == b["params"]
    assert not list(cache.rglob(".tmp-*"))                   # atomic writes leave no temp file


def test_changing_one_parameter_or_one_file_recomputes_only_that(folder, tmp_path, counting):
    paths = list_meshes(folder)
    cache = tmp_path / "cache"
    compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)
    counting.clear()
    compute_signatures(paths, {**PARAMS, "bins": 20}, workers=1, cache_dir=cache)
    assert len(counting) == 3                                # a new parameter set: all new
    counting.clear()
    write_mesh(folder / "ball1.ply", frequency=7.0)          # one file changes
    res = compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)
    assert counting == ["ball1.ply"]
    assert [r["cached"] for r in res] == [True, False, True]
    counting.clear()
    os.replace(folder / "ball2.ply", folder / "renamed.ply")  # same bytes, new name: reused
    res = compute_signatures(list_meshes(folder), PARAMS, workers=1, cache_dir=cache)
    assert counting == [] and res[-1]["file"] == "renamed.ply"


def test_no_cache_and_corrupt_entries(folder, tmp_path, counting, caplog):
    paths = list_meshes(folder)[:1]
    compute_signatures(paths, PARAMS, workers=1, cache_dir=False)
    compute_signatures(paths, PARAMS, workers=1, cache_dir=False)
    assert len(counting) == 2
    cache = tmp_path / "cache"
    compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)
    (entry,) = cache.rglob("*.npz")
    entry.write_bytes(b"not a zip file")
    counting.clear()
    from o3d_schrodinger.errors import CacheWarning

    with pytest.warns(CacheWarning, match="unreadable signature cache entry") as rec:
        res = compute_signatures(paths, PARAMS, workers=1, cache_dir=cache)
    assert len(rec) == 1  # one warning, a miss, and the entry written anew
    assert counting == ["ball0.ply"] and not res[0]["cached"]


def test_worker_processes_match_in_process(folder, tmp_path):
    paths = list_meshes(folder)[:2]
    here = compute_signatures(paths, PARAMS, workers=1, cache_dir=False)
    spawned = compute_signatures(paths, PARAMS, workers=2, cache_dir=False)
    for a, b in zip(here, spawned):
        assert a["file"] == b["file"]
        assert np.allclose(a["signature"], b["signature"], atol=1e-12)


def test_repair_warnings_come_back_on_every_run(tmp_path):
    import open3d as o3d

    v, f = icosphere(2)
    v2 = np.concatenate([v, v[:1]])                          # vertex 0 stored twice
    f2 = f.copy()
    i = int(np.flatnonzero((f == 0).any(axis=1))[0])
    f2[i][f2[i] == 0] = len(v)                               # one triangle uses the copy
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v2), o3d.utility.Vector3iVector(f2))
    m.vertex_colors = o3d.utility.Vector3dVector(striped_colors(v2))
    path = tmp_path / "seam.ply"
    o3d.io.write_triangle_mesh(str(path), m)
    for _ in range(2):                                       # computed, then from the cache
        with pytest.warns(RepairWarning, match="seam.ply.*merged 1 duplicated"):
            compute_signatures([path], PARAMS, workers=1, cache_dir=tmp_path / "cache")


def test_progress_bar_only_when_asked(folder, capsys):
    paths = list_meshes(folder)[:1]
    compute_signatures(paths, PARAMS, workers=1, cache_dir=False, progress=None)
    assert capsys.readouterr().err == ""                     # stderr is not a terminal here
    compute_signatures(paths, PARAMS, workers=1, cache_dir=False, progress=True)
    err = capsys.readouterr().err
    assert "signatures [" in err and "1/1" in err


def test_driver_errors(folder, tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.ply"):
        compute_signatures([folder / "nope.ply"], PARAMS, cache_dir=False)
    with pytest.raises(ValueError, match="workers must be"):
        compute_signatures(list_meshes(folder), PARAMS, workers=0, cache_dir=False)
    with pytest.raises(TypeError, match="'kk'"):
        compute_signatures(list_meshes(folder), {"kk": 1}, cache_dir=False)
    bad = folder / "ball0.ply"
    data = bad.read_bytes()
    bad.write_bytes(data[: len(data) // 2])                  # truncated
    with pytest.raises(MeshFileError, match="ball0.ply"):
        compute_signatures([bad], PARAMS, workers=1, cache_dir=tmp_path / "cache")
    assert not list((tmp_path / "cache").rglob("*.npz"))      # no partial entry


# --------------------------------------------------------------------------- several parameter sets
SETS = [PARAMS, {**PARAMS, "potential": "none"}]


@pytest.mark.parametrize("workers", [1, 2])
def test_signature_sets_equal_one_set_at_a_time(folder, tmp_path, workers):
    """Every potential of a file in one task: the same signatures, bit for bit, as one
    compute_signatures per set, and a cache entry per set that a one-set run then reads."""
    paths = list_meshes(folder)
    both = compute_signature_sets(paths, SETS, workers=workers, cache_dir=tmp_path / "cache")
    for params, sigs in zip(SETS, both):
        alone = compute_signatures(paths, params, workers=1, cache_dir=False)
        assert [s["file"] for s in sigs] == [p.name for p in paths]
        assert not any(s["cached"] for s in sigs)
        for a, b in zip(sigs, alone):
            assert np.array_equal(a["signature"], b["signature"])
            assert a["params"]["potential"] == params.get("potential", "log-gradient")
        again = compute_signatures(paths, params, workers=1, cache_dir=tmp_path / "cache")
        assert all(s["cached"] for s in again)
        assert all(np.array_equal(a["signature"], b["signature"]) for a, b in zip(again, sigs))


def test_signature_sets_compute_only_what_the_cache_lacks(folder, tmp_path):
    paths = list_meshes(folder)[:2]
    compute_signatures(paths, SETS[0], workers=1, cache_dir=tmp_path / "cache")
    first, second = compute_signature_sets(paths, SETS, workers=1, cache_dir=tmp_path / "cache")
    assert all(s["cached"] for s in first) and not any(s["cached"] for s in second)
    with pytest.raises(ValueError, match="param_sets is empty"):
        compute_signature_sets(paths, [], cache_dir=False)
    with pytest.raises(TypeError, match="'kk'"):
        compute_signature_sets(paths, [PARAMS, {"kk": 1}], cache_dir=False)


def test_a_failing_set_keeps_the_other_sets_of_its_file(tmp_path):
    """A texture potential on a mesh without colours fails; V = 0 of the same file is kept (and
    cached), and the error is the one a one-set run raises."""
    import open3d as o3d

    v, f = icosphere(2)
    path = tmp_path / "plain.ply"
    o3d.io.write_triangle_mesh(str(path), o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f)))
    outcomes = signature_set_task(str(path), SETS)
    assert isinstance(outcomes[0], InvalidTextureError) and "colour" in str(outcomes[0])
    assert outcomes[1]["params"]["potential"] == "none"
    with pytest.raises(InvalidTextureError):
        compute_signature_sets([path], SETS, workers=1, cache_dir=tmp_path / "cache")
    kept = compute_signatures([path], SETS[1], workers=1, cache_dir=tmp_path / "cache")
    assert kept[0]["cached"] and np.array_equal(kept[0]["signature"], outcomes[1]["signature"])


def test_repair_warnings_reach_every_set(tmp_path):
    """A repair made once, in the shared input stage, is recorded for (and re-raised with) each
    set's signature."""
    import open3d as o3d

    v, f = icosphere(2)
    v2 = np.concatenate([v, v[:1]])                          # vertex 0 stored twice
    f2 = f.copy()
    i = int(np.flatnonzero((f == 0).any(axis=1))[0])
    f2[i][f2[i] == 0] = len(v)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v2), o3d.utility.Vector3iVector(f2))
    m.vertex_colors = o3d.utility.Vector3dVector(striped_colors(v2))
    path = tmp_path / "seam.ply"
    o3d.io.write_triangle_mesh(str(path), m)
    outcomes = signature_set_task(str(path), SETS)
    for one in outcomes:
        assert any(c is RepairWarning and "merged 1 duplicated" in msg for c, msg in one["warnings"])
    with pytest.warns(RepairWarning, match="seam.ply.*merged 1 duplicated") as record:
        compute_signature_sets([path], SETS, workers=1, cache_dir=False)
    assert sum(issubclass(w.category, RepairWarning) for w in record) == 2


def test_largest_files_go_first_to_several_workers(tmp_path):
    from types import SimpleNamespace

    paths = []
    for name, size in (("a.ply", 10), ("b.ply", 30), ("c.ply", 20), ("d.ply", 30)):
        (tmp_path / name).write_bytes(b"x" * size)
        paths.append(tmp_path / name)
    assert largest_first(paths, SimpleNamespace(workers=2)) == [1, 3, 2, 0]  # ties keep order
    assert largest_first(paths, SimpleNamespace(workers=1)) == [0, 1, 2, 3]
