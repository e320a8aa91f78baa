"""The real-scan benchmark (``evaluate DIR --baselines``) and its baselines."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from o3d_schrodinger.retrieval.measuring.baselines import (D2_BINS, baseline_descriptors, d2_histogram,
                                                 d2_of_points, rgb_of_colors)

from conftest import icosphere


def sphere_d2_expected(bins=D2_BINS, upper=3.0):
    """D2 of uniform points on a sphere: ``d`` has density ``d / (2 R^2)`` on ``[0, 2R]`` and mean
    ``4R/3``, so ``r = d / mean`` has density ``8 r / 9`` on ``[0, 3/2]``."""
    edges = np.linspace(0.0, upper, bins + 1)
    cdf = np.clip((4.0 / 9.0) * np.minimum(edges, 1.5) ** 2, 0.0, 1.0)
    return np.diff(cdf)


def test_d2_of_a_sphere_is_the_analytic_distribution():
    rng = np.random.default_rng(0)
    p = rng.standard_normal((20000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    expected = sphere_d2_expected()
    assert np.abs(d2_of_points(p) - expected).sum() < 0.06
    v, f = icosphere(4)
    assert np.abs(d2_histogram(v, f, pairs=20000) - expected).sum() < 0.06
    # a cloud and a mesh of the same surface give the same baseline
    mesh = baseline_descriptors(v, f, np.full((len(v), 3), 0.45))
    cloud = baseline_descriptors(p, None, np.full((len(p), 3), 0.45))
    assert np.abs(mesh["D2"] - cloud["D2"]).sum() < 0.08
    assert mesh["RGB"].max() == 1.0 and np.array_equal(mesh["RGB"], cloud["RGB"])


def test_rgb_of_colors_bins_6_per_channel():
    h = rgb_of_colors(np.array([[0.0, 0.0, 0.0], [0.99, 0.99, 0.99]]), samples=1000)
    assert h.shape == (216,) and h[0] + h[215] == pytest.approx(1.0)
    assert 0.4 < h[0] < 0.6


def write_bench_folder(folder, n_per_class=2):
    """Two classes of ellipsoids (long, flat), each mesh in its own two colours."""
    import open3d as o3d

    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(7)
    rows = []
    v0, f = icosphere(4)
    for cls, axes in (("long", [2.6, 1.0, 0.9]), ("flat", [1.6, 1.5, 0.35])):
        for i in range(n_per_class):
            v = v0 * (np.asarray(axes) * (1.0 + 0.06 * i * np.array([1.0, -1.0, 0.5])))
            base, other = rng.random(3), rng.random(3)
            c = np.where((v[:, 0] > 0)[:, None], base, other)
            m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v),
                                          o3d.utility.Vector3iVector(f))
            m.vertex_colors = o3d.utility.Vector3dVector(c)
            name = f"{cls}{i}.ply"
            o3d.io.write_triangle_mesh(str(folder / name), m)
            rows.append((name, cls))
    with open(folder / "labels.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "class"])
        w.writerows(rows)
    return rows


@pytest.mark.slow
def test_evaluate_baselines_runs_every_protocol(tmp_path, cli):
    rows = write_bench_folder(tmp_path / "shapes")
    out = tmp_path / "bench.json"
    code, text, err = cli("evaluate", tmp_path / "shapes", "--baselines", "--k", "20",
                          "--cloud-points", "2000", "--workers", "1", "--json", out)
    assert code == 0, err
    doc = json.loads(out.read_text())
    n = len(rows)
    assert doc["files"] == sorted(r[0] for r in rows) and doc["setup"]["cloud_points"] == 2000
    protocols = doc["protocols"]
    assert set(protocols) == {"category", "decimated", "cloud"}
    methods = set(protocols["category"])
    for name in ("D2", "RGB", "D2+RGB", "ShapeDNA (V=0 spectrum of the same operator)",
                 "parts (category weights), texture", "parts (texture weights), V=0",
                 "histogram, texture", "both, V=0"):
        assert name in methods
    for copy in ("decimated", "cloud"):
        for name, res in protocols[copy].items():
            assert 0 <= res["hits"] <= res["class_hits"] <= n or res["hits"] <= n
            assert len(res["nearest"]) == n
    # facts of the construction: every mesh has colours of its own, and the classes differ
    # far more in shape than their members do
    assert protocols["decimated"]["RGB"]["hits"] == n and protocols["cloud"]["RGB"]["hits"] == n
    assert protocols["category"]["D2"]["nearest_correct"] == n
    assert protocols["decimated"]["parts (category weights), texture"]["hits"] == n
    assert protocols["cloud"]["parts (category weights), texture"]["hits"] == n
    assert protocols["category"]["parts (category weights), texture"]["nearest_correct"] == n
    # the ShapeDNA row is the V = 0 spectrum of the same operator
    assert protocols["category"]["ShapeDNA (V=0 spectrum of the same operator)"] == \
        protocols["category"]["spectrum, V=0"]
    assert "decimated copy finds its original" in text


def test_evaluate_baselines_refuses_bad_options(tmp_path, cli):
    write_bench_folder(tmp_path / "shapes", 1)
    code, _, err = cli("evaluate", tmp_path / "shapes", "--baselines", "--decimate", "1.5")
    assert code == 1 and "--decimate must lie in (0, 1]" in err
    code, _, err = cli("evaluate", tmp_path / "shapes", "--baselines", "--compare")
    assert code == 1 and "--compare" in err
    code, _, err = cli("evaluate", tmp_path / "shapes", "--weights", "texture")
    assert code == 1 and "--weights is for --signature parts" in err


def test_score_benchmark_counts_hits_and_classes():
    """Decimated copies equal to their originals up to noise find them all; clouds that are
    the next file's original find none, and their class only where the next file shares it."""
    from o3d_schrodinger.retrieval.measuring.realbench import score_benchmark
    from o3d_schrodinger.signature.parts import parts_length

    rng = np.random.default_rng(4)
    n, bins, k = 6, 8, 5
    labels = ["a", "a", "b", "b", "b", "c"]
    length = sum(parts_length(k).values())

    def hist():
        h = rng.random(bins)
        return h / h.sum()

    originals = []
    for _ in range(n):
        sig = {}
        for pot in ("none", "log-gradient"):
            sig[("both", pot)] = np.concatenate([hist(), 10 * rng.random(k)])
            sig[("parts", pot)] = rng.standard_normal(length)
        originals.append((sig, {"D2": hist(), "RGB": hist()}))

    def noisy(sig):
        out = {}
        for key, v in sig.items():
            w = v.copy()
            if key[0] == "both":
                w[bins:] += 1e-6
            else:
                w += 1e-6
            out[key] = w
        return out

    results = []
    for i, (sig, base) in enumerate(originals):
        nxt_sig, nxt_base = originals[(i + 1) % n]
        results.append({"file": f"f{i}.ply", "bins": bins,
                        "signatures": {"original": sig, "decimated": noisy(sig), "cloud": nxt_sig},
                        "baselines": {"original": base, "decimated": base, "cloud": nxt_base}})
    doc = score_benchmark(results, labels)["protocols"]
    same_class_next = sum(labels[i] == labels[(i + 1) % n] for i in range(n))
    for name, res in doc["decimated"].items():
        assert res["hits"] == n and res["class_hits"] == n, name
    for name, res in doc["cloud"].items():
        assert res["hits"] == 0 and res["class_hits"] == same_class_next, name
        assert res["nearest"] == [f"f{(i + 1) % n}.ply" for i in range(n)]
    assert set(doc["category"]) == set(doc["cloud"])


@pytest.mark.slow
def test_evaluate_perturb_scores_each_copy(tmp_path, cli):
    rows = write_bench_folder(tmp_path / "shapes")
    out = tmp_path / "bench.json"
    code, text, err = cli("evaluate", tmp_path / "shapes", "--perturb", "cut", "relit", "cloud",
                          "--kinds", "local", "spectrum", "--k", "20", "--samples", "30",
                          "--cloud-points", "1500", "--sparse-points", "1500", "--cut", "0.3",
                          "--workers", "1", "--json", out)
    assert code == 0, err
    doc = json.loads(out.read_text())
    n = len(rows)
    assert set(doc["protocols"]) == {"category", "decimated", "cloud"}      # the old keys stay
    assert list(doc["perturbations"]) == ["cut", "relit", "cloud"]
    assert doc["setup"]["magnitudes"]["cut"] == 0.3 and doc["setup"]["kinds"] == ["local", "spectrum"]
    assert len(doc["setup"]["perturbed_sizes"]["cloud"]) == n
    methods = set(doc["perturbations"]["cut"])
    assert {"local (identity weights), texture", "local (category weights), V=0",
            "spectrum, texture", "D2", "RGB", "D2+RGB"} <= methods
    assert not any(m.startswith("parts") for m in methods)
    for name, per in doc["perturbations"].items():
        for method, res in per.items():
            assert res["n"] == n and 0 <= res["hits"] <= n and 0 < res["map"] <= 1
            assert res["hits"] / n <= res["map"] + 1e-12     # rank 1 counts 1, others less
    # each mesh has colours of its own and the relit copy has the same pooled ranks
    assert doc["perturbations"]["relit"]["local (identity weights), texture"]["hits"] == n
    assert "Scans as they come" in text and "| cut | relit | cloud |" in text


def test_evaluate_perturb_refuses_bad_magnitudes(tmp_path, cli):
    write_bench_folder(tmp_path / "shapes", 1)
    code, _, err = cli("evaluate", tmp_path / "shapes", "--perturb", "--cut", "1.2")
    assert code == 1 and "cut fraction" in err
    with pytest.raises(SystemExit):          # argparse's own refusal of an unknown choice
        cli("evaluate", tmp_path / "shapes", "--perturb", "--kinds", "nothing")
