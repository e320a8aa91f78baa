"""Texture images of OBJ + MTL files: found as Open3D finds them (a name with a space), read by a
pixel limit of our own (not Pillow's, whose warning names no file), large ones checked without
a copy of their pixels, a valid image Open3D cannot decode named as such, and texture
coordinates on every face or on none."""

from __future__ import annotations

import struct
import warnings
import zlib

import numpy as np
import open3d as o3d
import pytest
from PIL import Image

from o3d_schrodinger import describe
from o3d_schrodinger.errors import MeshFileError
from o3d_schrodinger.io import meshfile

from textured import uv_sphere, write_obj

FAST = dict(k=10, samples=10, bins=30, backend="numpy")
ROWS = 0.5 + 0.4 * np.sin(np.linspace(0, 12, 256))


@pytest.fixture
def textured(tmp_path):
    V, F, UV = uv_sphere(12, 24)
    return write_obj(tmp_path, V, F, UV, ROWS)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def write_png(path, width, height, rgb=(128, 64, 32), *, pixels=True):
    """An RGB PNG of one colour, streamed row by row (no image in memory); ``pixels=False``
    writes the header and a token of pixel data only (for the header-size checks)."""
    row = b"\x00" + bytes(rgb) * width
    squeeze = zlib.compressobj(1)
    with open(path, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)))
        data = b"".join(squeeze.compress(row) for _ in range(height if pixels else 1)) + squeeze.flush()
        fh.write(_chunk(b"IDAT", data) + _chunk(b"IEND", b""))
    return path


def test_a_map_kd_name_with_a_space_is_read_as_open3d_reads_it(textured):
    ref = describe(textured, **FAST)
    (textured.parent / "tex.png").rename(textured.parent / "my tex.png")
    for line in ("map_Kd my tex.png", "map_Kd -s 1 1 1 -clamp on my tex.png"):
        (textured.parent / "s.mtl").write_text(f"newmtl m\nKd 1 1 1\n{line}\n")
        d = describe(textured, **FAST)
        np.testing.assert_array_equal(d.mesh.colors, ref.mesh.colors)


def test_pillows_own_pixel_limit_plays_no_part(textured, monkeypatch):
    """Pillow warns above its limit (naming no file) and refuses twice that; ours decides."""
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 100)   # the 8 x 256 texture is 20x over it
    ref_colors = None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ref_colors = describe(textured, **FAST).mesh.colors
    assert Image.MAX_IMAGE_PIXELS == 100 and ref_colors.max() > 0.8


def test_an_image_over_the_limit_is_refused_by_its_header_before_any_reading(textured,
                                                                              monkeypatch):
    write_png(textured.parent / "tex.png", 20000, 20000, pixels=False)  # 400 M pixels
    monkeypatch.setattr(o3d.io, "read_triangle_mesh",
                        lambda *a, **k: pytest.fail("Open3D read a texture over the limit"))
    with pytest.raises(MeshFileError, match=r"tex\.png \(named by .*s\.mtl\) has 20000 x 20000 = "
                                            r"400,000,000 pixels, more than the 268,435,456 "
                                            r"\(16384 x 16384\) read here; downscale it"):
        describe(textured, **FAST)
    monkeypatch.setattr(meshfile, "MAX_TEXTURE_PIXELS", 1000)   # the limit is ours to set
    write_png(textured.parent / "tex.png", 40, 40)
    with pytest.raises(MeshFileError, match=r"40 x 40 = 1,600 pixels, more than the 1,000 read"):
        describe(textured, **FAST)


def test_a_corrupt_compressed_stream_with_valid_checksums_is_named(textured):
    png = textured.parent / "tex.png"
    write_png(png, 8, 256)
    data = png.read_bytes()
    at = data.index(b"IDAT")
    length = struct.unpack(">I", data[at - 4:at])[0]
    body = bytearray(data[at + 4:at + 4 + length])
    body[len(body) // 2:] = b"\xff" * (len(body) - len(body) // 2)   # garbage, checksum redone
    png.write_bytes(data[:at - 4] + _chunk(b"IDAT", bytes(body)) + _chunk(b"IEND", b""))
    with pytest.raises(MeshFileError, match=r"tex\.png.*truncated or corrupt"):
        describe(textured, **FAST)


def test_a_cmyk_jpeg_is_named_as_such_with_the_fix(textured):
    folder = textured.parent
    Image.open(folder / "tex.png").convert("CMYK").save(folder / "tex.jpg", "JPEG")
    (folder / "s.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd tex.jpg\n")
    with pytest.raises(MeshFileError, match=r"tex\.jpg.*is a CMYK JPEG image, which Open3D's "
                                            r"image reader does not decode.*convert\('RGB'\)") as e:
        describe(textured, **FAST)
    assert "corrupt" not in str(e.value)
    Image.open(folder / "tex.png").convert("RGB").save(folder / "tex.jpg", "JPEG", quality=95)
    d = describe(textured, **FAST)                      # its RGB copy is read
    assert d.mesh.colors.max() > 0.8


@pytest.mark.parametrize("which", ["every other face", "the second half"])
def test_texture_coordinates_on_only_some_faces_are_an_error(textured, which):
    lines = textured.read_text().splitlines()
    faces = [i for i, ln in enumerate(lines) if ln.startswith("f ")]
    bare = faces[::2] if which == "every other face" else faces[len(faces) // 2:]
    for i in bare:
        lines[i] = "f " + " ".join(c.split("/")[0] for c in lines[i][2:].split())
    textured.write_text("\n".join(lines) + "\n")
    with pytest.raises(MeshFileError, match=rf"{len(bare)} of {len(faces)} faces have no texture "
                                            rf"coordinates \(the first on line {bare[0] + 1}\)"):
        describe(textured, **FAST)


def test_an_obj_index_error_counts_vertices(tmp_path):
    path = tmp_path / "t.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\n")
    with pytest.raises(MeshFileError, match="vertex index 9 outside the 4 vertices defined so far"):
        describe(path, potential="none", k=1, samples=1)


@pytest.mark.slow
def test_a_whole_16384_squared_png_is_read_within_the_readers_own_memory(textured):
    """268 M pixels, 805 MB as 8-bit RGB: read by Open3D (about 2.4 GB at its peak), checked
    and sampled here without a float copy or a second decode into memory (measured: the whole
    describe peaks at 2.46 GB, as Open3D's read alone)."""
    write_png(textured.parent / "tex.png", 16384, 16384, rgb=(128, 64, 32))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = describe(textured, **dict(FAST, potential="intensity"))
    np.testing.assert_allclose(d.mesh.colors, np.tile([128, 64, 32], (d.mesh.n, 1)) / 255,
                               atol=1e-12)
