"""Checks of written PNG pictures."""

from __future__ import annotations

import struct

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def read_png(path):
    """Check the PNG signature and header; return the pixels (h, w, channels) in [0, 1]."""
    import matplotlib.image as mpimg

    raw = path.read_bytes()
    assert raw[:8] == PNG_MAGIC
    assert raw[12:16] == b"IHDR"
    width, height = struct.unpack(">II", raw[16:24])
    img = mpimg.imread(path)
    assert img.shape[:2] == (height, width)
    return img


def assert_not_blank(img):
    rgb = img[..., :3]
    assert rgb.std() > 0.05, "image is (nearly) one colour"
    assert (rgb.sum(axis=2) < 2.0).mean() > 0.02, "almost nothing drawn on the white page"
