"""A triangle index of 2**64 - 1 is an error at every entry, showing the value given where it
still exists (Open3D's legacy TriangleMesh stores int32 and has wrapped it to -1 by then);
never accepted, never a repair, never a NumPy cast warning."""

from __future__ import annotations

import warnings

import numpy as np
import open3d as o3d
import pytest

import o3d_schrodinger as o3s
from o3d_schrodinger.errors import InvalidMeshError, MeshFileError
from o3d_schrodinger.io.record import InputRecord

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 2 ** 64 - 1]]
BIG = "18446744073709551615"
KW = dict(potential="none", k=1, samples=1, backend="numpy")


def _tensor():
    m = o3d.t.geometry.TriangleMesh()
    m.vertex.positions = o3d.core.Tensor(V)
    m.triangle.indices = o3d.core.Tensor(np.array(F, dtype=np.uint64))
    return m


def _files(tmp_path):
    ply = tmp_path / "t.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                   "property float z\nelement face 4\nproperty list uchar int vertex_indices\n"
                   "end_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n"
                   f"3 1 2 {BIG}\n")
    obj = tmp_path / "t.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n"
                   f"f 2 3 {BIG}\n")
    off = tmp_path / "t.off"
    off.write_text(f"OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 {BIG}\n")
    return ply, obj, off


@pytest.mark.parametrize("entry", ["arrays", "tensor", "record", "laplacian", "ply", "obj", "off"])
def test_2_64_minus_1_is_an_error_showing_the_value(tmp_path, entry):
    ply, obj, off = _files(tmp_path)
    inputs = {"arrays": (V, np.array(F, dtype=np.uint64)), "tensor": _tensor(),
              "record": InputRecord(vertices=V, triangles=np.array(F, dtype=np.uint64), colors=None,
                                 vertex_map=np.arange(4), n_input_vertices=4),
              "ply": ply, "obj": obj, "off": off}
    with warnings.catch_warnings():
        warnings.simplefilter("error")                  # no repair, no cast warning
        with pytest.raises((InvalidMeshError, MeshFileError)) as info:
            if entry == "laplacian":
                o3s.laplacian(V, np.array(F, dtype=np.uint64), backend="numpy")
            else:
                o3s.describe(inputs[entry], **KW)
    text = str(info.value)
    assert BIG in text or (entry == "obj" and "18446744073709551616" in text) or \
        (entry == "off" and "corrupt OFF face line" in text and BIG in text)


def test_a_legacy_mesh_shows_what_open3d_kept():
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V),
                                  o3d.utility.Vector3iVector(np.array(F, dtype=np.uint64)))
    with pytest.raises(InvalidMeshError, match=r"outside \[0, 4\).*\[1, 2, -1\]"):
        o3s.describe(m, **KW)
