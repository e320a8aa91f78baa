"""Every row of the bad-input catalogue gets the behaviour it names: a clear error (E), a repair
on a copy with one warning (R), or acceptance with a report (A)."""

from __future__ import annotations

import logging
import math
import subprocess
import sys

import numpy as np
import open3d as o3d
import pytest

from o3d_schrodinger import compare, describe
from o3d_schrodinger.discretization import opencl
from o3d_schrodinger.signature.emd import check_histogram, emd, pairwise_emd
from o3d_schrodinger.errors import (BackendFallbackWarning, DisconnectedOperatorWarning,
                                    InvalidHistogramError, InvalidMeshError, InvalidTextureError,
                                    OpenCLUnavailableError, RepairWarning)
from o3d_schrodinger.io.mesh import as_mesh
from o3d_schrodinger.discretization.operators import laplacian, vertex_gradient_norm
from o3d_schrodinger.pipeline import describe_points
from o3d_schrodinger.io.cloud import as_points

from conftest import icosphere, striped_colors

FAST = dict(k=10, samples=10, bins=40, backend="numpy")
TETRA_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
TETRA_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def trimesh(v, f, c=None):
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(v, dtype=float)),
                                  o3d.utility.Vector3iVector(np.asarray(f, dtype=np.int32)))
    if c is not None:
        m.vertex_colors = o3d.utility.Vector3dVector(np.asarray(c, dtype=float))
    return m


def bumpy_sphere(subdivisions, seed=7):
    """A slightly irregular sphere: no symmetry, so no repeated eigenvalues."""
    v, f = icosphere(subdivisions)
    v = v * (1 + 0.04 * np.random.default_rng(seed).standard_normal((len(v), 1)))
    return v, f


@pytest.fixture(scope="module")
def small():
    v, f = bumpy_sphere(2)       # 162 vertices
    return v, f, striped_colors(v)


# --------------------------------------------------------------------------- shapes and indices
@pytest.mark.parametrize("v, f, shown", [
    (np.zeros((4, 2)), TETRA_F, "(4, 2)"),
    (TETRA_V, np.zeros((1, 4), dtype=int), "(1, 4)"),
    (TETRA_V, TETRA_F.astype(float), "float64"),
])
def test_wrong_shapes_and_dtypes_show_what_arrived(v, f, shown):
    with pytest.raises(ValueError, match=r"must be an \((n|m), 3\) array") as exc:
        laplacian(v, f, 1.0, backend="numpy")
    assert shown in str(exc.value)
    with pytest.raises(InvalidMeshError, match=r"\(") as exc:
        as_mesh((v, f))
    assert shown in str(exc.value)


def test_not_a_mesh_is_a_type_error():
    with pytest.raises(TypeError, match="ndarray"):
        as_mesh(np.zeros(3))
    with pytest.raises(TypeError, match="int"):
        describe(42, **FAST)


@pytest.mark.parametrize("bad", [[0, 1, 7], [0, -1, 2]])
def test_index_out_of_range_lists_first_bad_triangles(bad):
    f = np.vstack([TETRA_F, [bad]])
    for given in ((TETRA_V, f), trimesh(TETRA_V, f)):
        with pytest.raises(InvalidMeshError, match=r"1 triangles index outside \[0, 4\)") as exc:
            as_mesh(given)
        assert f"4:{bad}" in str(exc.value)
    with pytest.raises(InvalidMeshError, match="outside"):
        laplacian(TETRA_V, f, 1.0, backend="numpy")


def test_empty_mesh_no_triangles_and_too_few_vertices():
    with pytest.raises(InvalidMeshError, match="no triangles.*at least one triangle"):
        as_mesh(o3d.geometry.TriangleMesh())
    with pytest.raises(InvalidMeshError, match="no triangles"):
        as_mesh((TETRA_V, np.zeros((0, 3), dtype=int)))
    with pytest.raises(InvalidMeshError, match="4 usable vertices, at least 12"):
        describe((TETRA_V, TETRA_F), potential="none", k=10, backend="numpy")


def test_nan_and_inf_coordinates_are_counted():
    v = TETRA_V.copy()
    v[1, 0] = np.nan
    v[3, 2] = np.inf
    with pytest.raises(InvalidMeshError, match=r"2 vertices have NaN or infinite.*\[1, 3\]"):
        as_mesh((v, TETRA_F))


# --------------------------------------------------------------------------- repairs
def test_zero_area_triangles_are_dropped_with_one_warning():
    v = np.vstack([TETRA_V, [[2, 0, 0], [3, 0, 0], [5, 0, 0]]])    # three collinear vertices
    f = np.vstack([TETRA_F, [[0, 1, 1]], [[4, 5, 6]]])
    with pytest.warns(RepairWarning) as rec:
        md = as_mesh((v, f))
    degenerate = [str(w.message) for w in rec if "degenerate" in str(w.message)]
    assert degenerate == ["dropped 2 degenerate triangles (1 with a repeated index, 1 of zero area)"]
    assert sorted(map(tuple, np.sort(md.triangles, axis=1))) == sorted(map(tuple, np.sort(TETRA_F, axis=1)))


def test_duplicated_vertices_merge_and_average_colours():
    # a unit quad stored as two triangles with their own three vertices each (a texture seam)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    c = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0], [1, 1, 1], [.5, .5, .5]])
    with pytest.warns(RepairWarning, match="merged 2 duplicated vertices") as rec:
        md = as_mesh((v, [[0, 1, 2], [3, 4, 5]], c))
    assert len(rec) == 1 and md.n == 4
    np.testing.assert_allclose(md.colors, [[.5, 0, 0], [0, 1, 0], [.5, .5, 1], [.5, .5, .5]])
    # per-vertex results map back: both copies of a merged vertex receive its value
    np.testing.assert_array_equal(md.to_input(np.arange(4.0)), [0, 1, 2, 0, 2, 3])


def test_unreferenced_vertices_are_dropped_and_map_back():
    v = np.vstack([TETRA_V[:2], [[100, 100, 100]], TETRA_V[2:]])   # vertex 2 is unused
    f = np.where(TETRA_F >= 2, TETRA_F + 1, TETRA_F)
    with pytest.warns(RepairWarning, match="dropped 1 unreferenced vertices"):
        md = as_mesh((v, f))
    np.testing.assert_array_equal(md.vertex_map, [0, 1, 3, 4])
    back = md.to_input(np.array([10.0, 11.0, 12.0, 13.0]))
    assert np.isnan(back[2])
    np.testing.assert_array_equal(back[[0, 1, 3, 4]], [10, 11, 12, 13])


def test_duplicate_triangles_keep_one():
    f = np.vstack([TETRA_F, TETRA_F[:1], TETRA_F[1:2, [1, 2, 0]]])
    with pytest.warns(RepairWarning, match="dropped 2 duplicate triangles"):
        md = as_mesh((TETRA_V, f))
    assert md.triangles.shape == (4, 3)


# --------------------------------------------------------------------------- accepted defects
def test_non_manifold_holes_and_flips_are_accepted_and_reported(small, caplog):
    v, f, c = small
    f = f.copy()
    f[:3] = f[:3, ::-1]                         # three flipped triangles
    f = np.delete(f, 3, axis=0)                 # and a hole where triangle 3 was
    # a fin: a triangle hanging from an edge of the sphere -> one non-manifold edge
    apex = v[f[10]].mean(axis=0) * 1.5
    v2 = np.vstack([v, apex])
    f2 = np.vstack([f, [[f[10, 0], f[10, 1], len(v)]]])
    c2 = np.vstack([c, c[:1]])
    with caplog.at_level(logging.INFO, logger="o3d_schrodinger.io.mesh"):
        d = describe((v2, f2, c2), **FAST)
    defects = d.params["defects"]
    assert defects["non_manifold_edges"] == 1
    assert defects["boundary_edges"] == 3 + 2        # the hole's rim + the fin's two free edges
    assert defects["boundary_loops"] == 2
    assert defects["flipped_triangles"] == 3
    assert d.mesh.defects == defects
    assert any("accepted with defects" in r.getMessage() for r in caplog.records)
    assert np.all(np.isfinite(d.signature)) and np.all(d.potential >= 0)


def test_non_manifold_vertex_two_tetrahedra_tip_to_tip():
    v = np.vstack([TETRA_V, -TETRA_V[1:]])           # vertex 0 shared
    f = np.vstack([TETRA_F, np.where(TETRA_F == 0, 0, TETRA_F + 3)])
    md = as_mesh((v, f))
    assert md.defects["non_manifold_vertices"] == 1
    assert md.defects["non_manifold_edges"] == 0
    assert md.components == 1


def test_components_are_counted_and_keep_largest_keeps_the_largest(small):
    v, f, c = small
    big_v, big_f = bumpy_sphere(3)              # 642 vertices
    V = np.vstack([v, big_v + [3, 0, 0]])
    F = np.vstack([f, big_f + len(v)])
    C = np.vstack([c, striped_colors(big_v)])
    with pytest.warns(DisconnectedOperatorWarning, match="2 connected components"):
        d = describe((V, F, C), **FAST)
    assert d.params["mesh_components"] == 2
    with pytest.warns(RepairWarning, match="kept the largest of 2"):
        d = describe((V, F, C), keep_largest=True, **FAST)
    assert d.params["n_vertices"] == 642
    assert d.mesh.vertex_map.min() == len(v)    # the kept vertices are the big sphere's


@pytest.mark.parametrize("factor", [1e6, 1e-6])
def test_extreme_scale_leaves_signature_unchanged(small, factor):
    v, f, c = small
    rng = np.random.default_rng(3)
    v = v * np.array([1.0, 0.9, 1.2]) * (1 + 0.03 * rng.standard_normal((len(v), 1)))
    ref = describe((v, f, c), **FAST)
    got = describe((v * factor, f, c), **FAST)
    np.testing.assert_allclose(got.eigenvalues * factor ** 2, ref.eigenvalues, rtol=1e-6)
    # the product's own distance (Euclidean for spectra): the area normalisation undoes scale
    assert compare(got, ref) < 1e-6 * np.linalg.norm(ref.signature)


# --------------------------------------------------------------------------- colours
def test_missing_or_miscounted_colours(small):
    v, f, _ = small
    with pytest.raises(InvalidTextureError, match="no vertex colours.*potential='none'"):
        describe(trimesh(v, f), **FAST)
    with pytest.raises(InvalidTextureError, match="10 colours for 162 vertices"):
        describe((v, f, np.zeros((10, 3))), **FAST)
    d = describe(trimesh(v, f), potential="none", signature="histogram", **FAST)  # geometry only
    assert np.all(d.potential == 0) and math.isclose(d.signature.sum(), 1.0)


def test_out_of_range_nan_and_8bit_colours(small):
    v, f, c = small
    with pytest.raises(InvalidTextureError, match=r"divide by 255"):
        as_mesh((v, f, 255 * c), need_colors=True)
    bad = c.copy()
    bad[0] = [2, -1, 0.5]
    with pytest.raises(InvalidTextureError, match=r"range \[-1, 2\]") as exc:
        as_mesh((v, f, bad), need_colors=True)
    assert "255" not in str(exc.value)
    bad = c.copy()
    bad[[4, 7], 1] = np.nan
    with pytest.raises(InvalidTextureError, match=r"2 colours are NaN.*\[4, 7\]"):
        as_mesh((v, f, bad), need_colors=True)


def test_constant_colour_gives_zero_potential_and_geometry_signature(small):
    v, f, _ = small
    m = trimesh(v, f)
    m.paint_uniform_color([0.3, 0.6, 0.2])
    d = describe(m, **FAST)
    ref = describe(trimesh(v, f), potential="none", **FAST)
    assert np.all(d.potential == 0)
    np.testing.assert_array_equal(d.signature, ref.signature)


def test_needle_triangles_keep_the_potential_finite():
    # a unit square fanned around a point 1e-9 above its bottom edge: one needle triangle
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 1e-9, 0]])
    f = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    c = np.repeat(np.array([0.1, 0.9, 0.5, 0.3, 0.7])[:, None], 3, axis=1)
    g = vertex_gradient_norm(v, f, c[:, 0], backend="numpy")
    assert np.all(np.isfinite(g)) and np.all(g >= 0)
    d = describe((v, f, c), k=2, samples=5, bins=10, backend="numpy")
    assert np.all(np.isfinite(d.potential)) and np.all(d.potential >= 0)
    assert np.all(np.isfinite(d.signature))


# --------------------------------------------------------------------------- point clouds
def test_point_cloud_nan_duplicates_and_too_few_points():
    rng = np.random.default_rng(0)
    p = rng.random((40, 3))
    bad = p.copy()
    bad[5, 1] = np.nan
    with pytest.raises(InvalidMeshError, match=r"1 points have NaN.*\[5\]"):
        as_points((bad,))
    c = rng.random((41, 3))
    with pytest.warns(RepairWarning, match="merged 1 duplicated points") as rec:
        md = as_points((np.vstack([p, p[3]]), c), neighbors=10)
    assert len(rec) == 1 and md.n == 40
    np.testing.assert_allclose(md.colors[3], (c[3] + c[40]) / 2)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rng.random((10, 3))))
    with pytest.raises(InvalidMeshError, match="10 distinct points, at least 31.*30 neighbours"):
        describe_points(cloud, potential="none", k=3, samples=3, neighbors=30)
    with pytest.raises(InvalidMeshError, match="10 distinct points, at least 31"):
        describe(cloud, potential="none", k=3, samples=3)      # default: 30 neighbours
    with pytest.raises(InvalidMeshError, match="10 distinct points, at least 13"):
        describe(cloud, potential="none", k=3, samples=3, operator="belkin")  # Belkin's: 12


# --------------------------------------------------------------------------- histograms
@pytest.mark.parametrize("a, b, message", [
    (np.zeros(0), np.zeros(0), "empty"),
    (np.array([0.5, np.nan]), np.array([0.5, 0.5]), "NaN"),
    (np.array([1.5, -0.5]), np.array([0.5, 0.5]), "negative"),
    (np.zeros(3), np.ones(3), "zero total mass"),
    (np.ones(3) / 3, np.ones(4) / 4, "differ in length"),
    (np.ones((2, 2)), np.ones((2, 2)), "one-dimensional"),
    (np.array([1.0, 2.0, 3.0]), np.array([7.0, 14.0, 21.0]), "sums to 6, not 1"),
    (np.array([0.2, 0.3, 0.5]), np.array([0.2, 0.3, 0.4]), "sums to 0.9, not 1"),
])
@pytest.mark.parametrize("method", ["closed-form", "pyemd"])
def test_bad_histograms_are_errors(a, b, message, method):
    with pytest.raises(InvalidHistogramError, match=message):
        emd(a, b, method=method)


def test_histogram_dtype_and_contiguity_are_coerced():
    a32 = np.array([1, 0, 0, 0], dtype=np.float32)
    b = np.arange(8.0)[::2]                          # non-contiguous view: [0, 2, 4, 6]
    assert not b.flags["C_CONTIGUOUS"]
    expected = sum(abs(x) for x in np.cumsum(np.array([1, 0, 0, 0]) - b / b.sum()))
    assert math.isclose(emd(a32, b, normalize=True), expected, rel_tol=1e-12)
    assert math.isclose(emd(a32, b / b.sum()), expected, rel_tol=1e-12)
    assert math.isclose(emd(a32, b, method="pyemd", normalize=True), expected, rel_tol=1e-5)
    with pytest.raises(InvalidHistogramError, match="sums to 12, not 1"):
        emd(a32, b)                                          # masses, not a histogram
    assert check_histogram([2, 2], normalize=True).tolist() == [0.5, 0.5]  # ints and lists
    assert check_histogram([0.5, 0.5]).tolist() == [0.5, 0.5]
    with pytest.raises(InvalidHistogramError, match="numeric"):
        check_histogram(np.array(["a", "b"]))
    with pytest.raises(InvalidHistogramError, match=r"signatures\[1\] has zero total mass"):
        pairwise_emd([[1.0, 0.0], [0.0, 0.0]])


# --------------------------------------------------------------------------- OpenCL
@pytest.fixture
def fresh_opencl():
    opencl.reset()
    yield
    opencl.reset()


def test_no_opencl_platform_auto_warns_once_forced_raises(monkeypatch, fresh_opencl, small):
    import pyopencl

    def no_platform():
        raise RuntimeError("clGetPlatformIDs failed: PLATFORM_NOT_FOUND_KHR")

    monkeypatch.setattr(pyopencl, "get_platforms", no_platform)
    monkeypatch.delenv("O3DS_DISABLE_OPENCL", raising=False)
    with pytest.warns(BackendFallbackWarning, match="PLATFORM_NOT_FOUND_KHR") as rec:
        assert opencl.resolve_backend("auto") == "numpy"
        assert opencl.resolve_backend("auto") == "numpy"
        d = describe(small, k=10, samples=10, bins=40, backend="auto")
    assert len(rec) == 1 and d.params["backend"] == "numpy"
    with pytest.raises(OpenCLUnavailableError, match="pocl-binary-distribution.*backend='numpy'"):
        opencl.resolve_backend("opencl")
    with pytest.raises(OpenCLUnavailableError):
        describe(small, k=10, samples=10, backend="opencl")


# --------------------------------------------------------------------------- files
def _write_bad_files(folder, small):
    v, f, c = small
    good = folder / "good.ply"
    o3d.io.write_triangle_mesh(str(good), trimesh(v, f, c))
    o3d.io.write_triangle_mesh(str(folder / "ascii.ply"), trimesh(v, f, c), write_ascii=True)
    data = good.read_bytes()
    files = {"truncated.ply": data[:len(data) // 2],
             "truncated_ascii.ply": (folder / "ascii.ply").read_bytes()[:5000],
             "empty.ply": b"",
             "text.ply": b"this is a text file, not a mesh\n",
             "image.obj": b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(64),
             "huge.ply": (b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\n"
                          b"property float x\nproperty float y\nproperty float z\n"
                          b"element face 4000000000\nproperty list uchar int vertex_indices\n"
                          b"end_header\n" + bytes(100)),
             "huge_ascii.ply": (b"ply\nformat ascii 1.0\nelement vertex 900000000\nproperty float x\n"
                                b"property float y\nproperty float z\nend_header\n0 0 0\n"),
             "huge.off": b"OFF\n2000000000 2000000000 0\n0 0 0\n",
             "huge.pts": b"2000000000\n0 0 0\n",
             "huge.pcd": (b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                          b"WIDTH 900000000\nHEIGHT 1\nPOINTS 900000000\nDATA ascii\n0 0 0\n"),
             "garbage.ply": b"ply\n" + bytes(range(256)) * 4}
    for name, content in files.items():
        (folder / name).write_bytes(content)
    return list(files)


def _limit_memory():  # a regression that trusts a hostile count must fail, not swap the machine
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))


def _cli(path, out):
    return ["describe", str(path), "-o", str(out), "--backend", "numpy", "--k", "10", "--samples", "10"]


#: Run as real subprocesses (a crash must not take the test run down); the rest run in-process.
SUBPROCESS = ("truncated.ply", "image.obj", "huge.pcd")


@pytest.mark.slow
def test_bad_files_give_one_line_error_naming_the_file(tmp_path, small, capfd):
    from o3d_schrodinger.cli.main import main

    names = _write_bad_files(tmp_path, small)
    procs = {name: subprocess.Popen(
        [sys.executable, "-m", "o3d_schrodinger", *_cli(tmp_path / name, tmp_path / f"{name}.npz")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_limit_memory if sys.platform.startswith("linux") else None) for name in SUBPROCESS}
    results = {}
    for name in names:
        if name not in SUBPROCESS:
            code = main(_cli(tmp_path / name, tmp_path / f"{name}.npz"))
            results[name] = (code, capfd.readouterr().err)   # fd-level: native chatter shows too
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=120)
        results[name] = (proc.returncode, err)
    assert set(results) == set(names)
    for name, (code, err) in results.items():
        assert code == 1, (name, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (name, err)
        assert name in lines[0], (name, err)
        assert not (tmp_path / f"{name}.npz").exists()
    assert main(_cli(tmp_path / "good.ply", tmp_path / "good.npz")) == 0
    assert (tmp_path / "good.npz").exists()


def test_truncated_binary_ply_is_caught_before_open3d_returns_a_partial_mesh(tmp_path, small):
    names = _write_bad_files(tmp_path, small)
    assert "truncated.ply" in names
    # what Open3D alone returns for the file cut in half: vertices, but no triangles, no error
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        raw = o3d.io.read_triangle_mesh(str(tmp_path / "truncated.ply"))
    assert len(raw.triangles) < len(small[1])
    with pytest.raises(ValueError, match=r"truncated\.ply: truncated"):
        as_mesh(tmp_path / "truncated.ply")
