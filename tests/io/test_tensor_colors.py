"""Colours of Open3D's tensor geometries by their dtype: UInt8 and UInt16 are scaled, float is
taken as it is, and an integer type without a colour scale (Int32, Int64: NumPy's default) is a
clear error, never a division by 2**63 - 1 that makes every colour black."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.errors import InvalidTextureError

from conftest import icosphere, striped_colors

FAST = dict(k=10, samples=10, bins=30, backend="numpy")


def _tensor_mesh(colors):
    v, f = icosphere(2)
    m = o3d.t.geometry.TriangleMesh()
    m.vertex.positions = o3d.core.Tensor(v)
    m.triangle.indices = o3d.core.Tensor(f)
    m.vertex.colors = o3d.core.Tensor(colors(striped_colors(v)))
    return m


def _tensor_cloud(colors):
    v, _ = icosphere(3)
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(v))
    pc.point.colors = o3d.core.Tensor(colors(striped_colors(v)))
    return pc


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.uint32, np.int16])
@pytest.mark.parametrize("make, attr", [(_tensor_mesh, "vertex.colors"),
                                        (_tensor_cloud, "point.colors")], ids=["mesh", "cloud"])
def test_integer_colours_without_a_scale_are_an_error_saying_how_to_store_them(dtype, make, attr):
    geometry = make(lambda c: np.round(255 * c).astype(dtype))
    with pytest.raises(InvalidTextureError, match=rf"{attr} of dtype {np.dtype(dtype).name}.*"
                                                  r"lie in \[13, 242\].*look 8-bit.*UInt8"):
        describe(geometry, **FAST)


@pytest.mark.parametrize("make", [_tensor_mesh, _tensor_cloud], ids=["mesh", "cloud"])
def test_8_bit_and_float_colours_give_the_same_potential(make):
    d8 = describe(make(lambda c: np.round(255 * c).astype(np.uint8)), **FAST)
    df = describe(make(lambda c: (np.round(255 * c) / 255).astype(np.float64)), **FAST)
    assert d8.potential.max() > 1.0                 # stripes: a real potential, not 1e-17
    np.testing.assert_allclose(d8.potential, df.potential, rtol=1e-9, atol=1e-12)
