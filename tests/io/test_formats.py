"""The input formats' table (io/formats.py): every entry is read by the door as what it holds,
listed in folders, and honoured by every command."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from conftest import icosphere, striped_colors
from o3d_schrodinger.io.formats import FORMATS, format_of, holds_points, input_suffixes
from o3d_schrodinger.io.read import read_input
from o3d_schrodinger.retrieval.running.collection import list_meshes

FAST = ["--k", "10", "--samples", "10", "--bins", "16", "--potential", "none"]


def _mesh():
    import open3d as o3d

    v, t = icosphere(3)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t))
    mesh.vertex_colors = o3d.utility.Vector3dVector(striped_colors(v))
    return mesh


def _cloud(scale=1.0):
    import open3d as o3d

    v, _ = icosphere(3)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scale * v))
    cloud.colors = o3d.utility.Vector3dVector(striped_colors(v))
    cloud.normals = o3d.utility.Vector3dVector(v)     # the sphere's (the .xyzn writer needs them)
    return cloud


def _glb_from_gltf(gltf, glb):
    """Pack a glTF whose one buffer is a base64 data URI (what Open3D writes) into a GLB:
    Open3D's own GLB writer gives buffers its reader refuses."""
    import base64
    import struct

    doc = json.loads(gltf.read_text())
    (buffer,) = doc["buffers"]
    data = base64.b64decode(buffer.pop("uri").split(",", 1)[1])
    data += b"\0" * (-len(data) % 4)
    buffer["byteLength"] = len(data)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(data), 0x004E4942) + data
    glb.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks)
    return True


def _write(path, holds, scale=1.0):
    """A file of ``path``'s format holding a mesh or a cloud, written by Open3D."""
    import open3d as o3d

    if path.suffix == ".glb":
        return _glb_from_gltf(_write(path.with_suffix(".gltf"), holds, scale), path) and \
            path.with_suffix(".gltf").unlink() is None and path
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if holds == "cloud":
            ok = o3d.io.write_point_cloud(str(path), _cloud(scale))
        else:
            mesh = _mesh()
            mesh.scale(scale, center=(0, 0, 0))
            mesh.compute_triangle_normals()  # the STL writer needs them
            ok = o3d.io.write_triangle_mesh(str(path), mesh)
    assert ok, path
    return path


def _cases():
    """``(suffix, what the file holds)`` for every suffix of every format."""
    for fmt in FORMATS:
        for suffix in fmt.suffixes:
            for holds in ("mesh", "cloud"):
                if holds in fmt.holds:
                    yield suffix, holds


def test_the_table_names_each_suffix_once():
    suffixes = [s for fmt in FORMATS for s in fmt.suffixes]
    assert len(suffixes) == len(set(suffixes)) and tuple(suffixes) == input_suffixes()
    assert all(s == s.lower() and s.startswith(".") for s in suffixes)
    assert all((fmt.read_mesh is not None) == ("mesh" in fmt.holds)
               and (fmt.read_points is not None) == ("cloud" in fmt.holds) for fmt in FORMATS)


@pytest.mark.parametrize("suffix,holds", list(_cases()))
def test_every_format_is_read_at_the_door_as_what_it_holds(tmp_path, suffix, holds):
    path = _write(tmp_path / f"shape{suffix}", holds)
    assert format_of(path).suffixes and holds_points(path) == (holds == "cloud")
    assert format_of(f"SHAPE{suffix.upper()}") is format_of(path)      # suffixes in any case
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the writers' duplicated vertices are repaired
        record = read_input(path)
    assert record.kind == holds and record.n >= 600, (suffix, record.n)
    assert list_meshes(tmp_path) == [path]


def test_a_folder_of_clouds_and_a_mesh_is_evaluated_and_indexed_whole(tmp_path, cli):
    """a.pcd, b.xyz and c.ply: every command that takes a folder takes every format."""
    folder = tmp_path / "shapes"
    folder.mkdir()
    _write(folder / "a.pcd", "cloud")
    _write(folder / "b.xyz", "cloud", scale=1.5)
    _write(folder / "c.ply", "mesh", scale=0.5)
    (folder / "labels.csv").write_text("file,class\na.pcd,ball\nb.xyz,ball\nc.ply,ball\n")
    code, out, err = cli("evaluate", folder, "--workers", "1", "--no-cache", *FAST,
                         "--json", tmp_path / "scores.json")
    assert code == 0, err
    assert f"{folder}: 3 meshes, 1 classes" in out
    doc = json.loads((tmp_path / "scores.json").read_text())
    assert doc["files"] == ["a.pcd", "b.xyz", "c.ply"] and np.shape(doc["distance_matrix"]) == (3, 3)
    db = tmp_path / "index.sqlite"
    code, out, err = cli("index", folder, "--db", db, "--workers", "1", *FAST)
    assert code == 0, err
    assert "3 added, 0 replaced, 0 skipped, 0 failed; 3 shapes indexed" in out
    code, out, err = cli("query", folder / "b.xyz", "--db", db, "-k", "3", "--json")
    assert code == 0, err
    ranked = json.loads(out)["results"]
    assert ranked[0]["file"].endswith("b.xyz") and ranked[0]["distance"] == pytest.approx(0, abs=1e-9)


def test_the_records_old_name_announces_its_move():
    """``MeshData`` (version 0.1) is now ``InputRecord``: the old name still gives the class,
    with a FutureWarning that says so (as scikit-image announces its moves)."""
    import o3d_schrodinger
    import o3d_schrodinger.io.mesh as mesh
    from o3d_schrodinger.io.record import InputRecord

    for module in (o3d_schrodinger, mesh):
        with pytest.warns(FutureWarning, match="MeshData is now InputRecord"):
            assert module.MeshData is InputRecord
    with pytest.raises(AttributeError):
        mesh.NoSuchName
