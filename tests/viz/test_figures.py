"""PNG figures (figures.py) and the ``render`` command."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import icosphere, striped_colors
from o3d_schrodinger.cli.main import main
from o3d_schrodinger.viz.figures import (choose_view, class_order, colormap,
                                         distance_matrix_figure, field_figure, lambert_shade)

from pictures import assert_not_blank, read_png  # noqa: E402


# --------------------------------------------------------------------------- distance matrices
def test_class_order_hand_case():
    order, classes, bounds = class_order(["b", "a", "b", "a", "c"])
    assert order.tolist() == [1, 3, 0, 2, 4]
    assert classes == ["a", "b", "c"]
    assert bounds.tolist() == [0, 2, 4, 5]


def test_distance_matrix_figure_writes_png(tmp_path):
    rng = np.random.default_rng(1)
    labels = ["horse", "cat", "dog"] * 4
    x = rng.normal(size=(12, 3))
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    out = distance_matrix_figure({"V = 0": d, "log-gradient": 5.0 * d ** 2}, labels,
                                 tmp_path / "dm.png", title="three classes", dpi=60)
    assert out == tmp_path / "dm.png"
    img = read_png(out)
    assert img.shape[1] > img.shape[0] > 100          # two panels side by side
    assert_not_blank(img)


@pytest.mark.parametrize("matrices, match", [
    ({}, "non-empty"),
    ({"a": np.zeros((3, 2))}, r"\(4, 4\)"),
    ({"a": np.full((4, 4), np.nan)}, "NaN"),
])
def test_distance_matrix_figure_rejects_bad_input(tmp_path, matrices, match):
    with pytest.raises(ValueError, match=match):
        distance_matrix_figure(matrices, list("aabb"), tmp_path / "x.png")


def test_figures_need_png_path(tmp_path):
    with pytest.raises(ValueError, match=r"\.png"):
        distance_matrix_figure({"a": np.ones((2, 2))}, ["x", "y"], tmp_path / "x.jpg")
    with pytest.raises(OSError, match="no such directory"):
        distance_matrix_figure({"a": np.ones((2, 2))}, ["x", "y"], tmp_path / "nope" / "x.png")


# --------------------------------------------------------------------------- views and shading
def test_choose_view_looks_along_thinnest_axis():
    v, _ = icosphere(2)
    for scale, thin in (((0.3, 2.0, 1.0), 0), ((2.0, 0.3, 1.0), 1)):
        elev, azim, vertical = choose_view(v * np.array(scale), tilt=(0.0, 0.0))
        assert vertical == "z"
        assert abs(elev) < 1e-6
        eye = np.array([math.cos(math.radians(azim)), math.sin(math.radians(azim)), 0.0])
        assert abs(abs(eye[thin]) - 1.0) < 1e-6
    # thin along z: z cannot stay vertical, y is used and the camera looks along z
    elev, azim, vertical = choose_view(v * np.array([2.0, 1.0, 0.3]), tilt=(0.0, 0.0))
    assert vertical == "y"
    assert abs(abs(math.cos(math.radians(elev)) * math.cos(math.radians(azim))) - 1) < 1e-6


def test_choose_view_faces_the_focus_point():
    v, _ = icosphere(2)
    v = v * np.array([0.3, 2.0, 1.0])
    for point in (v[np.argmax(v[:, 0])], v[np.argmin(v[:, 0])]):
        elev, azim, vertical = choose_view(v, toward=point)
        eye = np.array([math.cos(math.radians(elev)) * math.cos(math.radians(azim)),
                        math.cos(math.radians(elev)) * math.sin(math.radians(azim)),
                        math.sin(math.radians(elev))])
        assert eye @ point > 0


def test_lambert_shade_range_and_order():
    # two triangles: one facing the camera, one almost edge-on
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0], [1, 0, 0], [0, 0.02, 1.0]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    s = lambert_shade(v, f, eye=(0, 0, 1), up=(0, 1, 0), ambient=0.3)
    assert np.all((s >= 0.3) & (s <= 1.0))
    assert s[0] > s[1]
    flipped = lambert_shade(v, f[:, ::-1], eye=(0, 0, 1), up=(0, 1, 0), ambient=0.3)
    np.testing.assert_allclose(flipped, s)                 # two-sided


def test_colormap_floor_drops_black():
    assert np.allclose(colormap("inferno")(0.0)[:3], colormap("inferno", floor=0.18)(0.0)[:3])
    assert sum(colormap("inferno", floor=0.0)(0.0)[:3]) < 0.05       # the original starts black
    assert sum(colormap("inferno")(0.0)[:3]) > 0.2
    with pytest.raises(ValueError, match="floor"):
        colormap("viridis", floor=1.0)
    with pytest.raises(ValueError, match="unknown colormap"):
        colormap("no-such-map")


# --------------------------------------------------------------------------- field figures
def _red_over_blue():
    """A small red triangle at z = 1 above a large blue one at z = 0."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0],
                  [-0.2, -0.2, 1], [0.2, -0.2, 1], [0, 0.2, 1]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    c = np.array([[0, 0, 1]] * 3 + [[1, 0, 0]] * 3, float)
    return v, f, c


def _count(img, channel):
    rgb = img[..., :3]
    other = [i for i in range(3) if i != channel]
    return int(np.sum((rgb[..., channel] > 0.25) & (rgb[..., other].max(axis=2) < 0.1)))


@pytest.mark.parametrize("swap", [False, True])
def test_field_figure_draws_near_faces_last(tmp_path, swap):
    v, f, c = _red_over_blue()
    if swap:
        f = f[::-1]
    above = read_png(field_figure(v, f, [], tmp_path / "a.png", colors=c, view=(89, -90), dpi=50))
    below = read_png(field_figure(v, f, [], tmp_path / "b.png", colors=c, view=(-89, -90), dpi=50))
    assert _count(above, 0) > 20 and _count(above, 2) > 20       # red seen on top of blue
    assert _count(below, 0) == 0 and _count(below, 2) > 20       # red hidden behind blue


def test_field_figure_panels_and_colour_range(tmp_path):
    v, f = icosphere(3)
    c = striped_colors(v)
    fields = [("height", v[:, 2]), ("x, clipped", v[:, 0], {"cmap": "magma", "vmax": 0.2}),
              ("constant", np.ones(len(v)), "cividis")]
    one = read_png(field_figure(v, f, fields[:1], tmp_path / "one.png", dpi=40, panel_size=3.0))
    four = read_png(field_figure(v, f, fields, tmp_path / "four.png", colors=c, title="t", dpi=40,
                                 panel_size=3.0))
    assert one.shape[1] == round(3.0 * 40)
    assert four.shape[1] == round(4 * 3.0 * 40)               # texture + 3 fields in one row
    assert_not_blank(one)
    assert_not_blank(four)
    six = read_png(field_figure(v, f, fields * 2, tmp_path / "six.png", colors=c, dpi=40,
                                panel_size=3.0))
    assert six.shape[1] == round(4 * 3.0 * 40)                # 7 panels: 2 rows of 4
    assert six.shape[0] > 1.8 * one.shape[0]


@pytest.mark.parametrize("kwargs, match", [
    (dict(fields=[("a", np.zeros(5))]), r"\(42,\)"),
    (dict(fields=[("a", np.full(42, np.nan))]), "NaN"),
    (dict(fields=[("a", np.zeros(42), {"colour": 1})]), "unknown options"),
    (dict(fields=[]), "nothing to draw"),
    (dict(fields=[], colors=np.full((42, 3), 2.0)), r"\[0, 1\]"),
    (dict(fields=[("a", np.zeros(42))], view=(1, 2, "w")), "vertical axis"),
    (dict(fields=[("a", np.zeros(42))], focus=42), "focus"),
])
def test_field_figure_rejects_bad_input(tmp_path, kwargs, match):
    v, f = icosphere(1)
    with pytest.raises(ValueError, match=match):
        field_figure(v, f, path=tmp_path / "x.png", **kwargs)


def test_field_figure_rejects_bad_triangles(tmp_path):
    v, f = icosphere(1)
    with pytest.raises(ValueError, match="range"):
        field_figure(v, f + 1, [("a", np.zeros(len(v)))], tmp_path / "x.png")
    with pytest.raises(ValueError, match=r"\(m, 3\)"):
        field_figure(v, f.astype(float), [("a", np.zeros(len(v)))], tmp_path / "x.png")


# --------------------------------------------------------------------------- render command
@pytest.fixture
def sphere_ply(tmp_path):
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh.create_icosahedron().subdivide_loop(3)
    v = np.asarray(mesh.vertices)
    mesh.vertex_colors = o3d.utility.Vector3dVector(striped_colors(v))
    path = tmp_path / "sphere.ply"
    assert o3d.io.write_triangle_mesh(str(path), mesh)
    return path


SMALL = ["--k", "20", "--samples", "10", "--backend", "numpy", "--dpi", "40"]


def test_render_end_to_end(sphere_ply, tmp_path, capsys):
    out = tmp_path / "all.png"
    assert main(["render", str(sphere_ply), *SMALL, "-o", str(out)]) == 0
    img = read_png(out)
    assert_not_blank(img)
    assert str(out) in capsys.readouterr().out


def test_render_several_fields_and_times(sphere_ply, tmp_path):
    out = tmp_path / "k.png"
    rc = main(["render", str(sphere_ply), *SMALL, "--field", "texture", "--field", "kernel",
               "distance", "--t", "0.001", "0.01", "--source", "5", "-o", str(out)])
    assert rc == 0
    img = read_png(out)
    # texture + distance, then 2 kernels with V and 2 with V = 0: 3 rows of 2 panels of
    # 3.4 inches at 40 dpi
    assert img.shape[1] == round(2 * 3.4 * 40) and img.shape[0] > 2 * img.shape[1]
    assert_not_blank(img)


def test_render_unknown_field_is_a_usage_error(sphere_ply, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["render", str(sphere_ply), "--field", "curvature", "-o", str(tmp_path / "x.png")])
    assert exc.value.code == 2


@pytest.mark.parametrize("extra, match", [
    (["--source", "100000"], "--source"),
    (["--dpi", "3"], "--dpi"),
    (["--t", "-1"], "--t"),
    (["--field", "texture", "--potential", "none"], None),
])
def test_render_bad_values_exit_1(sphere_ply, tmp_path, capsys, extra, match):
    if match is None:            # a mesh without colours cannot show its texture
        import open3d as o3d

        mesh = o3d.io.read_triangle_mesh(str(sphere_ply))
        mesh.vertex_colors = o3d.utility.Vector3dVector(np.zeros((0, 3)))
        o3d.io.write_triangle_mesh(str(sphere_ply), mesh)
        match = "no vertex colours"
    assert main(["render", str(sphere_ply), *SMALL, *extra, "-o", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and match in err
    assert not (tmp_path / "x.png").exists()


def test_render_needs_png_output(sphere_ply, tmp_path, capsys):
    assert main(["render", str(sphere_ply), *SMALL, "-o", str(tmp_path / "x.jpg")]) == 1
    assert ".png" in capsys.readouterr().err
    try:                          # bad input (1), or a usage error (2) when cli.py checks it
        rc = main(["render", str(sphere_ply), *SMALL, "-o", str(tmp_path / "no" / "x.png")])
    except SystemExit as exc:
        rc = exc.code
    assert rc in (1, 2)
    assert "does not exist" in capsys.readouterr().err


def test_render_missing_file_exit_1(tmp_path, capsys):
    assert main(["render", str(tmp_path / "missing.ply"), "-o", str(tmp_path / "x.png")]) == 1
    assert "error:" in capsys.readouterr().err


@pytest.mark.parametrize("scale, view", [((0.3, 2.0, 1.0), (0, 0)), ((2.0, 1.0, 0.3), (0, 0, "y"))])
def test_field_figure_keeps_equal_aspect(tmp_path, scale, view):
    """Seen along its thin axis, an ellipsoid with semi-axes 2 and 1 is twice as wide as high."""
    v, f = icosphere(3)
    v = v * np.array(scale)
    green = np.tile([0.1, 0.9, 0.1], (len(v), 1))
    img = read_png(field_figure(v, f, [], tmp_path / "e.png", colors=green, view=view, dpi=60))
    rgb = img[..., :3]
    rows, cols = np.nonzero(rgb[..., 1] > rgb[..., [0, 2]].max(axis=2) + 0.1)   # not the title
    ratio = (np.ptp(cols) + 1) / (np.ptp(rows) + 1)
    assert 1.85 < ratio < 2.15
