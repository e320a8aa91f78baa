"""``evaluate`` and ``demo`` end to end on the embedded data set (small k to stay fast)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from o3d_schrodinger.cli.main import main
from o3d_schrodinger.retrieval.measuring.datasets import write_dataset

from conftest import ROOT

FAST = ["--k", "30", "--samples", "30", "--workers", "1"]
KEYS = {"n", "nearest_correct", "second_nearest_correct", "mean_within", "mean_between",
        "first_tier", "second_tier", "dcg", "map", "files", "labels", "distance_matrix"}


@pytest.fixture(autouse=True)
def private_cache_home(monkeypatch, tmp_path_factory):
    """Keep the default signature cache and PoCL slots out of the user's home."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg")))


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    root = tmp_path_factory.mktemp("evaluate")
    data = write_dataset(root / "data")
    out = root / "result.json"
    fig = root / "matrices.png"
    argv = ["evaluate", str(data), "--compare", "--json", str(out), "--figure", str(fig),
            "--cache", str(root / "cache"), *FAST]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(root / "xdg"))
        rc = main(argv)
    return root, argv, rc, json.loads(out.read_text()), fig


def nearest_labels(D, labels):
    D = np.array(D, dtype=float)
    np.fill_diagonal(D, np.inf)
    return [labels[j] for j in np.argmin(D, axis=1)]


def horse_zebra_confusions(D, labels):
    return sum(1 for mine, got in zip(labels, nearest_labels(D, labels))
               if {mine, got} == {"horse", "zebra"})


@pytest.mark.slow
def test_json_has_every_key_for_both_runs(evaluated):
    _, _, rc, doc, _ = evaluated
    assert rc == 0
    assert KEYS <= set(doc) and KEYS <= set(doc["compare"]["none"])
    assert doc["potential"] != "none" and doc["compare"]["none"]["potential"] == "none"
    n = doc["n"]
    assert n == len(doc["files"]) == len(doc["labels"]) == 24
    assert doc["files"] == sorted(doc["files"])
    for res in (doc, doc["compare"]["none"]):
        D = np.array(res["distance_matrix"])
        assert D.shape == (n, n) and np.allclose(D, D.T) and np.all(np.diag(D) == 0)
        for key in ("mean_within", "mean_between", "first_tier", "second_tier", "dcg", "map"):
            assert 0.0 <= res[key] <= 1.0, key
        assert 0 <= res["second_nearest_correct"] <= n
        # the count agrees with a plain argmin over the matrix
        own = sum(a == b for a, b in zip(res["labels"], nearest_labels(D, res["labels"])))
        assert res["nearest_correct"] == own
        assert res["mean_within"] < res["mean_between"]


@pytest.mark.slow
def test_texture_separates_horse_from_zebra_where_v0_cannot(evaluated):
    _, _, _, doc, _ = evaluated
    labels = doc["labels"]
    D0 = np.array(doc["compare"]["none"]["distance_matrix"])
    D1 = np.array(doc["distance_matrix"])
    files = doc["files"]
    # same geometry: with V = 0 each horse is at distance 0 from its zebra
    for p in range(4):
        i, j = files.index(f"horse{p}.ply"), files.index(f"zebra{p}.ply")
        assert D0[i, j] == 0.0 and D1[i, j] > 0.0
    c0, c1 = horse_zebra_confusions(D0, labels), horse_zebra_confusions(D1, labels)
    assert c0 == 8                                      # every horse and zebra query is fooled
    assert c1 < c0
    assert doc["nearest_correct"] > doc["compare"]["none"]["nearest_correct"]


@pytest.mark.slow
def test_table_and_figure(evaluated, capsys):
    root, argv, _, doc, fig = evaluated
    assert fig.is_file() and fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(argv) == 0                              # the second run reads the cache
    out = capsys.readouterr().out
    for row in ("nearest in class", "second nearest in class", "normalised mean distance within",
                "between classes", "first tier", "second tier", "DCG", "mAP", "wall time"):
        assert row in out
    assert "none" in out and doc["potential"] in out
    assert "(24 cached)" in out
    assert "joint (24 cached)" in out                   # both potentials' signatures, one time
    again = json.loads((root / "result.json").read_text())
    assert again["distance_matrix"] == doc["distance_matrix"]


def test_labels_that_miss_a_mesh_are_an_error(tmp_path, capsys):
    data = write_dataset(tmp_path / "data", poses=1)
    (tmp_path / "labels.csv").write_text("file,class\nhorse0.ply,horse\n")
    rc = main(["evaluate", str(data), "--labels", str(tmp_path / "labels.csv"), "--no-cache", *FAST])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith("error:") and "no row for 5 of the 6 meshes" in err


def test_compare_needs_a_texture_potential(tmp_path, capsys):
    data = write_dataset(tmp_path / "data", poses=1)
    rc = main(["evaluate", str(data), "--compare", "--potential", "none", "--no-cache", *FAST])
    assert rc == 1 and "choose a --potential other than 'none'" in capsys.readouterr().err


def test_demo_writes_results_and_figures(tmp_path, monkeypatch, capsys):
    import o3d_schrodinger.viz.figures as figures

    seen = {}
    real = figures.field_figure

    def spy(vertices, triangles, fields, path, *, colors=None, title=None):
        seen.update(n=len(vertices), fields=fields, colors=colors)
        return real(vertices, triangles, fields, path, colors=colors, title=title)

    monkeypatch.setattr(figures, "field_figure", spy)
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--k", "20", "--samples", "20", "--workers", "1",
               "--cache", str(tmp_path / "cache")])
    assert rc == 0
    assert (out / "data" / "labels.csv").is_file() and len(list((out / "data").glob("*.ply"))) == 24
    doc = json.loads((out / "results.json").read_text())
    assert KEYS <= set(doc) and KEYS <= set(doc["compare"]["none"])
    for name in ("distance_matrices.png", "zebra_fields.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert seen["colors"] is not None and seen["colors"].shape == (seen["n"], 3)
    titles = [t for t, _ in seen["fields"]]
    assert any("potential" in t for t in titles) and sum("heat" in t for t in titles) >= 2
    assert all(np.shape(v) == (seen["n"],) for _, v in seen["fields"])
    assert "nearest in class" in capsys.readouterr().out


def load_example():
    import importlib.util

    path = ROOT / "examples" / "tosca_table1.py"
    spec = importlib.util.spec_from_file_location("tosca_table1", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_tosca_example_without_data(tmp_path, capsys):
    example = load_example()
    assert example.DEFAULT_DATA.parts[-3:] == ("shared", "data", "tosca_textured")
    assert example.main(["--data", str(tmp_path)]) == 1
    assert "textured TOSCA not found" in capsys.readouterr().err


@pytest.mark.tosca
def test_tosca_example_on_three_wolves(tosca_dir, tmp_path, capsys):
    folder = tmp_path / "wolves"
    folder.mkdir()
    rows = ["file,class"]
    for name, cls in (("wolf0.ply", "wolf"), ("wolf1.ply", "wolf"), ("wolf2.ply", "wolf")):
        (folder / name).symlink_to(tosca_dir / name)
        rows.append(f"{name},{cls}")
    (folder / "labels.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "t.json"
    rc = load_example().main(["--data", str(folder), "--k", "20", "--samples", "20", "--workers", "1",
                              "--no-cache", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "52/73" in text and "65/73" in text and "3/3" in text
    doc = json.loads(out.read_text())
    assert doc["n"] == 3 and doc["nearest_correct"] == 3 and doc["mean_between"] is None
