"""Large inputs: the memory estimate and refusal, progress on stderr, stage logs with -v, and the
eigen-solve of large meshes against scipy's eigsh."""

import io
import logging
import subprocess
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from o3d_schrodinger import memory, progress
from o3d_schrodinger.errors import InsufficientMemoryError
from o3d_schrodinger.pipeline import describe

from conftest import IN_CI, icosphere, require_module, striped_colors
from shape_folders import cli_command, cli_env

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def ply(tmp_path):
    v, f = icosphere(3)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    m.vertex_colors = o3d.utility.Vector3dVector(striped_colors(v))
    path = tmp_path / "shape.ply"
    o3d.io.write_triangle_mesh(str(path), m)
    return path


# ------------------------------------------------------------------------------- memory
def test_the_estimate_grows_linearly_and_counts_the_basis():
    """The Krylov basis is n (basis + block) doubles (2.4 k rounded to blocks, plus a block):
    248 columns for k = 100; the rest is linear in n up to the factor's log."""
    e = memory.estimate(1_000_000, 100)
    assert e["basis"] == 8 * 1_000_000 * 248
    # (between 250k and 1M rows one order, one factorisation and two copies of its factor)
    small, large = memory.estimate(300_000, 100)["total"], memory.estimate(900_000, 100)["total"]
    assert 2.9 < (large - memory.BASE) / (small - memory.BASE) < 3.6
    assert memory.estimate(1_000_000, 20)["total"] < memory.estimate(1_000_000, 100)["total"]


def test_the_memory_model_follows_the_solver_sizes():
    """memory.py sits below the stages: the solver sizes it models are its own copies."""
    from o3d_schrodinger.spectral import factorization, krylov, spectrum

    assert memory.VALUES_MIN == spectrum.VALUES_MIN == krylov.WINDOW_LARGE_MIN
    assert memory.WINDOW_LARGE == krylov.default_window(memory.VALUES_MIN, 100)
    assert memory.ONE_COPY_MIN == factorization.ONE_COPY_MIN
    assert memory.QDLDL_MAX == factorization.QDLDL_MAX and memory.ND_MIN == factorization.ND_MIN


def test_a_mesh_too_large_for_the_memory_is_refused_before_the_solve(ply, monkeypatch):
    monkeypatch.setenv(memory.MEMORY_ENV, "0.01")  # a machine with 10 MiB to spare
    calls = []
    import o3d_schrodinger.pipeline as pipeline

    real = pipeline.heat_smooth
    monkeypatch.setattr(pipeline, "heat_smooth", lambda *a, **k: calls.append(1))
    # 10 MiB is less than the interpreter itself takes: no decimation would help, and the
    # refusal says so (test_memory_hints.py checks that every target it suggests fits)
    with pytest.raises(InsufficientMemoryError, match=r"642 vertices with k=20 need about .* "
                                                      r"MiB .* available; .*no mesh fits") as info:
        describe(str(ply), k=20)
    assert isinstance(info.value, MemoryError) and not calls  # refused before the smoothing
    monkeypatch.setenv(memory.MEMORY_ENV, "64")
    monkeypatch.setattr(pipeline, "heat_smooth", real)
    assert describe(str(ply), k=20).eigenvalues.shape == (20,)


def test_the_refusal_hints_a_smaller_k_when_one_fits(monkeypatch):
    need = memory.estimate(500_000, 100)["total"]
    fits20 = memory.estimate(500_000, 20)["total"]
    monkeypatch.setenv(memory.MEMORY_ENV, str((need + fits20) / 2 / memory.HEADROOM / 2 ** 30))
    with pytest.raises(InsufficientMemoryError, match="use --k (50|30|20)"):
        memory.check(500_000, 100)
    monkeypatch.setenv(memory.MEMORY_ENV, "nonsense")
    with pytest.raises(ValueError, match="O3DS_MEMORY"):
        memory.available()


def test_the_cli_prints_the_refusal_as_one_error_line(ply, tmp_path):
    env = dict(cli_env(), O3DS_MEMORY="0.01")
    r = subprocess.run(cli_command("describe", ply, "-o", tmp_path / "o.npz", "--k", "20"),
                       capture_output=True, text=True, timeout=180, env=env, cwd=str(ROOT))
    # (a machine without OpenCL adds its one fallback warning: not part of this contract)
    lines = [ln for ln in r.stderr.splitlines()
             if ln.strip() and not ln.startswith("warning: OpenCL unusable")]
    assert r.returncode == 1 and len(lines) == 1, r.stderr
    assert lines[0].startswith("error: ") and "MiB" in lines[0]
    assert "need about" in lines[0] and "O3DS_MEMORY=0.01 allows only that" in lines[0]
    assert not (tmp_path / "o.npz").exists()


# ----------------------------------------------------------------------------- progress
class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_a_task_prints_a_line_every_interval_with_an_eta(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", clock)
    out = io.StringIO()
    task = progress.Task("files", 10, enabled=True, bar=False, stream=out, interval=5.0,
                         min_seconds=2.0, unit="files")
    task.step()                      # 0 s: too early
    clock.now = 1.0
    task.step()
    assert out.getvalue() == ""
    clock.now = 6.0                  # 3 of 10 after 6 s: 14 s to go
    task.step()
    assert out.getvalue() == "files: 3/10 files, 6 s elapsed, ETA 14 s\n"
    clock.now = 8.0                  # within the interval: no line
    task.step()
    assert out.getvalue().count("\n") == 1
    clock.now = 12.0
    task.update(5, fraction=0.75)    # the ETA from the fraction: 12 s for 0.75, 4 s to go
    assert out.getvalue().splitlines()[-1] == "files: 5/10 files, 12 s elapsed, ETA 4 s"
    task.close()
    assert out.getvalue().count("\n") == 3


def test_a_short_task_and_a_quiet_library_print_nothing(capsys):
    task = progress.Task("eigen-solve", 5, bar=False)  # reporting is off outside the CLI
    for i in range(5):
        task.update(i + 1)
    task.close()
    assert capsys.readouterr().err == ""
    with progress.reporting():
        quick = progress.Task("eigen-solve", 5, bar=False)  # on, but done within 2 s
        quick.update(5)
        quick.close()
    assert capsys.readouterr().err == ""


def test_a_bar_is_redrawn_in_place():
    out = io.StringIO()
    task = progress.Task("signatures", 4, enabled=True, bar=True, stream=out, min_seconds=0)
    task.step(extra="1 cached")
    task.step()
    task.close()
    text = out.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and "signatures [" in text
    assert "2/4" in text and "ETA" in text


def test_stages_are_logged_as_they_start(ply, caplog):
    with caplog.at_level(logging.INFO, logger="o3d_schrodinger"):
        describe(str(ply), k=20)
    started = [r.getMessage() for r in caplog.records if r.getMessage().startswith("stage ")]
    assert [m.split(":")[0] for m in started] == ["stage mesh", "stage gradient", "stage eigen"]


def test_cli_verbose_logs_each_stage(ply, tmp_path):
    r = subprocess.run(cli_command("-v", "describe", ply, "-o", tmp_path / "o.npz", "--k", "20"),
                       capture_output=True, text=True, timeout=180, env=cli_env(), cwd=str(ROOT))
    assert r.returncode == 0, r.stderr
    for name in ("mesh", "gradient", "eigen"):
        assert f"o3d_schrodinger: stage {name}" in r.stderr


def test_the_eigen_solve_reports_its_progress(ply, monkeypatch):
    """describe gives the eigen-solve a Task: pairs converged, solves, and the end."""
    seen = []
    real = progress.Task.update

    def spy(self, done, extra="", fraction=None):
        seen.append((self.label, done, extra, fraction))
        return real(self, done, extra, fraction)

    monkeypatch.setattr(progress.Task, "update", spy)
    v, f = icosphere(4)  # 2562 vertices: the block solver
    colors = striped_colors(v)
    describe((v, f, colors), k=20)
    assert seen and all(label == "eigen-solve" for label, *_ in seen)
    assert seen[-1][1] == 20 and seen[-1][3] == 1.0 and "solves" in seen[-1][2]
    assert all(fr is None or 0 <= fr <= 1 for *_, fr in seen)  # None: paced by the pairs


# -------------------------------------------------------------------- large eigen-solves
def subdivided_scan(times):
    path = ROOT.parent / "shared" / "data" / "real_dev" / "ycb16k_pitcher_base.ply"
    if not path.exists():
        if IN_CI:
            pytest.fail("the real scans are not beside the checkout (CI must have "
                        "../shared/data/real_dev)", pytrace=False)
        pytest.skip("the real scans are not beside the checkout")
    mesh = o3d.io.read_triangle_mesh(str(path))
    return mesh.subdivide_loop(number_of_iterations=times)


@pytest.fixture(scope="module")
def scan_131k():
    """A real scan subdivided twice (131k vertices): ``K``, ``M`` and scipy's eigsh's 100 lowest
    eigenvalues of ``K phi = lambda M phi``."""
    from o3d_schrodinger.discretization.operators import cotangent_assembly

    mesh = subdivided_scan(2)
    K, mass = cotangent_assembly(np.asarray(mesh.vertices), np.asarray(mesh.triangles),
                                 backend="numpy")
    assert K.shape[0] == 131072
    ref = np.sort(sla.eigsh(K.tocsc(), k=100, M=sp.diags(mass, format="csc"), sigma=-1e-8,
                            which="LM")[0])
    return K, mass, ref


@pytest.mark.slow
@pytest.mark.parametrize("factor, vectors, window", [
    ("qdldl", True, None), ("qdldl", False, "large"),
    ("cvxopt", True, None), ("cvxopt", False, "large"), ("cvxopt", False, "least")])
def test_a_subdivided_scan_of_131k_vertices_matches_eigsh(scan_131k, factor, vectors, window):
    """The 100 lowest eigenvalues of K phi = lambda M phi on a real scan subdivided twice (131k
    vertices), through QDLDL's interior shift and through cvxopt's CHOLMOD (the factorisation
    auto takes above 250k), with the eigenvectors and without them (the Krylov window and the
    float32 locked vectors describe's default spectrum runs on from 1M rows, and the smallest
    window it falls back to where memory is short, with one copy of the factor), against
    scipy's eigsh to 1e-8 relative (the smallest window once, through the factorisation of
    large meshes)."""
    from o3d_schrodinger.spectral import krylov
    from o3d_schrodinger.spectral.spectrum import eigenpairs

    if factor == "cvxopt":
        require_module("cvxopt", "cvxopt is not installed")
    K, mass, ref = scan_131k
    window = {"large": krylov.WINDOW_LARGE, "least": memory.WINDOWS[-1], None: None}[window]
    vals, vecs = eigenpairs(K, 100, mass, factor=factor, threads=2, vectors=vectors,
                            window=window)
    assert (vecs is None) == (not vectors)
    np.testing.assert_allclose(vals[1:], ref[1:], rtol=1e-8)
    assert abs(vals[0]) < 1e-8 * ref[-1]


def test_the_spectrum_without_eigenvectors_is_the_spectrum_with_them(ply):
    """describe computes no eigenvectors where neither the signature nor keep_eigenvectors needs
    them, and gets the same eigenvalues and signature; a kind that reads them still gets them."""
    v, f = icosphere(4)  # 2562 vertices: the block solver
    shape = (v, f, striped_colors(v))
    full = describe(shape, k=30)
    values = describe(shape, k=30, keep_eigenvectors=False)
    assert full.eigenvectors is not None and values.eigenvectors is None
    np.testing.assert_allclose(values.eigenvalues, full.eigenvalues, rtol=1e-10,
                               atol=1e-12 * full.eigenvalues[-1])
    np.testing.assert_allclose(values.signature, full.signature, rtol=1e-9, atol=1e-12)
    hist = describe(shape, k=30, signature="histogram", keep_eigenvectors=False, samples=20)
    assert hist.eigenvectors is None and np.isfinite(hist.signature).all()


def test_short_memory_shrinks_the_window_and_keeps_the_eigenvalues(monkeypatch):
    """Where the default eigen-solve does not fit the available memory, the eigenvalues-only
    describe runs in the largest window that fits (memory.plan, one copy of the factor) and gets
    the default's eigenvalues; a describe that needs the eigenvectors is refused instead."""
    import o3d_schrodinger.pipeline as pipeline

    v, f = icosphere(4)  # 2562 vertices: the block solver
    shape = (v, f, striped_colors(v))
    full = describe(shape, k=30, keep_eigenvectors=False)
    n, k = len(v), 30
    default = memory.estimate(n, k, vectors=False)["total"]
    least = memory.estimate(n, k, vectors=False, window=memory.WINDOWS[-1])["total"]
    assert least < default
    gib = (least + default) / 2 / memory.HEADROOM / 2 ** 30
    monkeypatch.setenv(memory.MEMORY_ENV, f"{gib:.6f}")
    fit = memory.check(n, k, vectors=False)
    assert fit["window"] in memory.WINDOWS and fit["total"] <= memory.HEADROOM * gib * 2 ** 30
    asked = []
    real = pipeline.eigenpairs

    def spy(*args, **kwargs):
        asked.append(kwargs.get("window"))
        return real(*args, **kwargs)
    monkeypatch.setattr(pipeline, "eigenpairs", spy)
    small = describe(shape, k=k, keep_eigenvectors=False)
    assert asked == [fit["window"]]
    np.testing.assert_allclose(small.eigenvalues, full.eigenvalues, rtol=1e-10,
                               atol=1e-12 * full.eigenvalues[-1])
    with pytest.raises(InsufficientMemoryError, match="with the eigenvectors"):
        describe(shape, k=k, keep_eigenvectors=True)


def test_the_cli_describe_computes_no_eigenvectors(ply, tmp_path, monkeypatch):
    """The CLI writes no eigenvectors, so its describe asks the eigen-solve for none."""
    import o3d_schrodinger.pipeline as pipeline
    from o3d_schrodinger.cli.main import main

    asked = []
    real = pipeline.eigenpairs

    def spy(*args, **kwargs):
        asked.append(kwargs.get("vectors", True))
        return real(*args, **kwargs)
    monkeypatch.setattr(pipeline, "eigenpairs", spy)
    assert main(["describe", str(ply), "-o", str(tmp_path / "o.npz"), "--k", "20"]) == 0
    assert asked == [False]
    assert main(["describe", str(ply), "-o", str(tmp_path / "h.npz"), "--k", "20",
                 "--signature", "histogram"]) == 0
    assert asked == [False, True]


def test_every_kind_at_2m_vertices_fits_or_is_refused_with_its_estimate(monkeypatch):
    """With the memory between the two estimates of 2.1M vertices, the eigenvalues-only
    describe (the default spectrum, the CLI) is accepted and every kind that reads the
    eigenvectors is refused up front, naming its larger estimate; the default spectrum with
    keep_eigenvectors=True is told that the eigenvalues alone would fit."""
    n, k = 2_097_152, 100
    values = memory.estimate(n, k, vectors=False)["total"]
    vectors = {kind: memory.estimate(n, k, vectors=True, signature=kind)["total"]
               for kind in ("histogram", "both", "parts", "spectrum")}
    assert vectors["parts"] >= vectors["histogram"] > values
    gib = 1.05 * values / memory.HEADROOM / 2 ** 30
    assert min(vectors.values()) > memory.HEADROOM * gib * 2 ** 30
    monkeypatch.setenv(memory.MEMORY_ENV, f"{gib:.3f}")
    memory.check(n, k, vectors=False, signature="spectrum")
    for kind in ("histogram", "both", "parts"):
        with pytest.raises(InsufficientMemoryError, match="with the eigenvectors") as info:
            memory.check(n, k, vectors=True, signature=kind, source="scan.ply")
        assert f"need about {vectors[kind] / 2 ** 30:.1f} GiB" in str(info.value)
        assert "keep_eigenvectors" not in str(info.value)
    with pytest.raises(InsufficientMemoryError, match="keep_eigenvectors=False"):
        memory.check(n, k, vectors=True, signature="spectrum")


def test_a_stage_prints_its_time_only_when_long_and_never_when_it_fails(monkeypatch, capsys):
    clock = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", clock)
    with progress.reporting():
        with progress.stage("mesh"):
            clock.now += progress.INTERVAL - 1   # not a terminal: below the interval
        with progress.stage("gradient"):
            clock.now += progress.INTERVAL + 1
        with pytest.raises(ValueError):
            with progress.stage("eigen"):
                clock.now += 100
                raise ValueError("bad input")
    assert capsys.readouterr().err == "gradient: done in 6.0 s\n"
