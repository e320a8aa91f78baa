"""Hostile inputs at the door (a texture cut short, UV seams, equal small components, colours a little
above one, huge indices) and options checked before any work: a clear error or a reported repair."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.errors import InvalidMeshError, InvalidTextureError, MeshFileError

from conftest import icosphere, striped_colors
from textured import uv_sphere, write_obj  # noqa: E402

FAST = dict(k=10, samples=10, bins=30, backend="numpy")


def test_a_png_cut_short_is_an_error_naming_the_image(tmp_path):
    V, F, UV = uv_sphere(12, 24)
    rows = 0.5 + 0.4 * np.sin(np.linspace(0, 12, 256))
    path = write_obj(tmp_path, V, F, UV, rows)
    png = tmp_path / "tex.png"
    data = png.read_bytes()
    png.write_bytes(data[:len(data) * 2 // 3])      # cut mid-stream: Open3D reads it part-black
    with pytest.raises(MeshFileError, match=r"tex\.png.*s\.mtl.*truncated or corrupt"):
        describe(path, **FAST)


def test_uv_seams_are_recorded_not_warned(tmp_path):
    V, F, UV = uv_sphere(12, 24)
    path = write_obj(tmp_path, V, F, UV, np.r_[np.ones(16), np.zeros(16)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")              # no RepairWarning for the seams
        d = describe(path, **FAST)
    assert any("UV texture's seams" in r for r in d.params["repairs"])


def test_a_mesh_of_equal_small_components_keeps_them_all():
    v0, f0 = icosphere(1)
    parts = [(v0 + [3.0 * (i % 10), 3.0 * (i // 10), 0.0], f0 + i * len(v0)) for i in range(100)]
    v = np.vstack([p[0] for p in parts])
    f = np.vstack([p[1] for p in parts])
    from o3d_schrodinger.io.mesh import as_mesh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        md = as_mesh((v, f), min_component=0.05, min_vertices=20)
    assert md.n == len(v) and md.components == 100
    # a real fragment beside them is still dropped
    frag_v = v0 * 0.05 + [100.0, 0, 0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        md = as_mesh((np.vstack([v, frag_v]), np.vstack([f, f0 + len(v)])), min_component=0.005)
    assert md.n == len(v)


def test_colours_a_little_above_one_get_no_8bit_hint():
    v, f = icosphere(2)
    c = striped_colors(v) * 1.53
    with pytest.raises(InvalidTextureError) as exc:
        describe((v, f, c), **FAST)
    assert "8-bit" not in str(exc.value) and "a little above 1" in str(exc.value)
    with pytest.raises(InvalidTextureError, match="look 8-bit"):
        describe((v, f, np.round(striped_colors(v) * 255)), **FAST)


@pytest.mark.parametrize("option, value, message", [
    ("histogram", "bogus", "histogram must be one of"),
    ("t0", float("nan"), "t0 must be a finite number"),
    ("alpha0", -1.0, "alpha0 must be a finite number >= 0"),
    ("bandwidth", "wide", "bandwidth must be 'robust', 'paper' or a number"),
    ("histogram_upper", 0.0, "histogram_upper must be positive"),
    ("samples", 0, "samples must be a positive integer"),
])
def test_every_option_is_checked_even_when_unused(option, value, message):
    v, f = icosphere(2)
    with pytest.raises((TypeError, ValueError), match=message):   # the spectrum does not use it
        describe((v, f, striped_colors(v)), **{**FAST, option: value})


def test_an_index_of_2_64_minus_1_is_shown_as_given():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 2 ** 64 - 1]], dtype=np.uint64)
    with pytest.raises(InvalidMeshError, match="outside \\[0, 4\\).*18446744073709551615"):
        describe((v, f), potential="none", k=1, samples=1)
