"""Point clouds at the door: a stray point far from the rest is a floating fragment, dropped with
one repair warning before any neighbourhood, normal or operator sees it (as a mesh's fragment);
empty clouds and clouds of extreme extent."""

from __future__ import annotations

import warnings

import numpy as np
import open3d as o3d
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.errors import InvalidMeshError, RepairWarning
from o3d_schrodinger.io.cloud import as_points

from conftest import icosphere, striped_colors
from shape_folders import run_cli

FAST = dict(k=10, samples=10, bins=30, backend="numpy")


def _cloud(points, colors=None):
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if colors is not None:
        pc.colors = o3d.utility.Vector3dVector(np.asarray(colors, dtype=np.float64))
    return pc


@pytest.fixture(scope="module")
def sphere_cloud():
    v, _ = icosphere(3)
    c = striped_colors(v)
    with warnings.catch_warnings():
        warnings.simplefilter("error")             # the clean cloud needs no repair
        ref = describe(_cloud(v, c), **FAST)
    return v, c, ref


@pytest.mark.parametrize("x", [1e10, 1e12, 1e15, 1e50, 1e100, 1e245, -1e245])
def test_a_stray_far_point_is_dropped_with_one_warning(sphere_cloud, x):
    v, c, ref = sphere_cloud
    p = np.vstack([v[:300], [[x, 0.5, 0.0]], v[300:]])        # anywhere in the order
    col = np.vstack([c[:300], [[0.2, 0.3, 0.4]], c[300:]])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = describe(_cloud(p, col), **FAST)
    repairs = [w for w in caught if issubclass(w.category, RepairWarning)]
    assert len(repairs) == 1 and "dropped 1 stray point far from the rest" in str(repairs[0].message)
    assert f"{abs(x):.2g}" in str(repairs[0].message)           # how far, in the input's units
    assert len(caught) == 1
    assert d.params["n_vertices"] == len(v)
    np.testing.assert_array_equal(d.signature, ref.signature)    # as if it had never been there
    np.testing.assert_array_equal(d.mesh.vertex_map, np.r_[np.arange(300), np.arange(301, len(v) + 1)])
    assert np.isnan(d.mesh.to_input(d.potential)[300])


def test_min_component_0_keeps_it_and_says_why_it_cannot_work(sphere_cloud):
    v, c, _ = sphere_cloud
    p = np.vstack([v, [[1e15, 0, 0]]])
    with pytest.raises(InvalidMeshError, match=r"1 point\(s\) lie in 1 group.*far from the rest.*"
                                               r"min_component > 0"):
        describe(_cloud(p), potential="none", min_component=0.0, **FAST)
    with pytest.warns(RepairWarning, match="kept the largest of 2 groups"):
        d = describe(_cloud(p), potential="none", min_component=0.0, keep_largest=True, **FAST)
    assert d.params["n_vertices"] == len(v)


def test_a_dense_patch_beside_the_surface_is_no_stray(sphere_cloud):
    v, _, _ = sphere_cloud
    rng = np.random.default_rng(1)
    patch = np.array([1.08, 0.0, 0.0]) + 0.002 * rng.normal(size=(12, 3))  # 12 points, 2 % of them
    rec = as_points((np.vstack([v, patch]),), warn=False)
    assert rec.n == len(v) + 12 and not rec.repairs


def test_a_stray_point_in_a_cloud_file_through_the_command_line(tmp_path):
    v, _ = icosphere(3)
    p = np.vstack([v, [[1e200, 0, 0]]])
    c = np.vstack([striped_colors(v), [[1, 1, 1]]])
    path = tmp_path / "scan.xyzrgb"
    np.savetxt(path, np.hstack([p, c]), fmt="%.17g")
    r = run_cli("describe", path, "-o", tmp_path / "out.npz", "--k", "10")
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert len(lines) == 1 and "dropped 1 stray point" in lines[0] and "scan.xyzrgb" in lines[0]


def test_a_cloud_of_extreme_extent_is_rescaled_as_a_mesh_is(sphere_cloud):
    v, c, ref = sphere_cloud
    with pytest.warns(RepairWarning, match="rescaled the point cloud by 1/2e\\+200"):
        d = describe(_cloud(v * 1e200, c), **FAST)
    np.testing.assert_allclose(d.signature, ref.signature, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("cloud", [o3d.geometry.PointCloud(), o3d.t.geometry.PointCloud()],
                         ids=["legacy", "tensor"])
def test_an_empty_cloud_is_called_empty_not_colourless(cloud):
    with pytest.raises(InvalidMeshError, match="0 distinct points \\(it is empty\\)") as info:
        describe(cloud, **FAST)                     # the texture potential wants colours
    assert "colour" not in str(info.value)
