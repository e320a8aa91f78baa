"""Options that cannot work are refused before any work, naming the option: a parts signature
of k = 1, strengths so large the eigen-solve drowns, seeds Open3D's sampler refuses, a bad
O3DS_MEMORY, benchmark options without --baselines."""

from __future__ import annotations

import numpy as np
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.retrieval.measuring import realbench
from o3d_schrodinger.retrieval.running import collection
from o3d_schrodinger.retrieval.running.collection import compute_signatures

from conftest import icosphere, striped_colors
from shape_folders import write_folder


def _never(*args, **kwargs):
    raise AssertionError("work started before the options were checked")


@pytest.fixture
def folder(tmp_path):
    write_folder(tmp_path / "f", 3)
    return tmp_path / "f"


@pytest.mark.parametrize("option, value, message", [
    ("k", 1, "k must be at least 2 for signature 'parts'"),
    ("alpha0", 1e300, "alpha0 must be at most 1e\\+06"),
    ("beta0", 1e15, "beta0 must be at most 1e\\+06"),
    ("texture_scale", 1e300, "texture_scale must be at most 10"),
])
def test_describe_refuses_before_reading_the_input(option, value, message):
    v, f = icosphere(2)
    opts = {"signature": "parts", option: value}
    with pytest.raises(ValueError, match=message):
        describe("no-such-file.ply", **opts)             # the options first, the file never
    if option != "k":                                  # the largest allowed value works
        limit = 10.0 if option == "texture_scale" else 1e6
        d = describe((v, f, striped_colors(v)), k=10, backend="numpy", **{option: limit})
        assert np.isfinite(d.signature).all()


def test_index_of_parts_with_k_1_is_a_usage_error_and_writes_nothing(folder, tmp_path, cli):
    db = tmp_path / "i.sqlite"
    with pytest.raises(SystemExit) as info:
        cli("index", folder, "--db", db, "--signature", "parts", "--k", "1")
    assert info.value.code == 2 and not db.exists()


@pytest.mark.parametrize("seed", ["-1", str(2 ** 40)])
def test_a_seed_open3d_refuses_is_named_before_any_file(folder, cli, monkeypatch, seed):
    monkeypatch.setattr(realbench, "benchmark_task", _never)
    code, out, err = cli("evaluate", folder, "--baselines", "--seed", seed, "--workers", "1")
    assert code == 1
    assert err.strip() == (f"error: --seed must lie in [0, 2147483647] (Open3D's sampler takes "
                           f"a 32-bit signed seed), got {seed}")
    with pytest.raises(ValueError, match="seed must be an integer in"):
        realbench.run_benchmark(sorted(folder.glob("*.ply")), ["a", "b", "c"], seed=int(seed),
                                workers=1)


def test_a_bad_memory_setting_is_one_error_before_any_work(folder, tmp_path, cli, monkeypatch):
    monkeypatch.setenv("O3DS_MEMORY", "abc")
    monkeypatch.setattr(collection, "signature_task", _never)
    with pytest.raises(SystemExit) as info:
        cli("index", folder, "--db", tmp_path / "i.sqlite", "--k", "10", "--workers", "1")
    assert info.value.code == 2
    with pytest.raises(ValueError, match="O3DS_MEMORY must be a positive number of GiB, got 'abc'"):
        compute_signatures(sorted(folder.glob("*.ply")), {"k": 10}, workers=1, cache_dir=False)
    from o3d_schrodinger.retrieval.running.indexing import index_folder

    with pytest.raises(ValueError, match="O3DS_MEMORY"):
        index_folder(folder, tmp_path / "j.sqlite", {"k": 10}, workers=1)
    assert not (tmp_path / "j.sqlite").exists()


@pytest.mark.parametrize("flags, named", [(["--decimate", "0.5"], "--decimate only shapes"),
                                          (["--cloud-points", "500", "--seed", "3"],
                                           "--cloud-points and --seed only shape")])
def test_benchmark_options_without_baselines_are_not_ignored(folder, cli, monkeypatch, flags,
                                                             named):
    monkeypatch.setattr(collection, "signature_task", _never)
    code, out, err = cli("evaluate", folder, "--workers", "1", *flags)
    assert code == 1 and named in err and "add --baselines" in err


@pytest.mark.parametrize("flags, named", [(["--perturb-cut", "0.2"], "--cut only shapes"),
                                          (["--noise", "0.01", "--sparse-points", "500"],
                                           "--noise and --sparse-points only shape")])
def test_perturbation_magnitudes_without_perturb_are_not_ignored(folder, cli, monkeypatch, flags,
                                                                 named):
    monkeypatch.setattr(realbench, "benchmark_task", _never)
    monkeypatch.setattr(collection, "signature_task", _never)
    for extra in ([], ["--baselines"]):
        code, out, err = cli("evaluate", folder, "--workers", "1", *extra, *flags)
        assert code == 1 and named in err, (extra, err)
        assert ("add --baselines" in err) if not extra else ("add --perturb" in err)
