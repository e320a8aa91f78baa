"""Hostile and unusual mesh files and inputs (issue 9): no crash, no silent wrong colour."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import open3d as o3d
import pytest

from conftest import ROOT, icosphere
from o3d_schrodinger import compare, describe
from o3d_schrodinger.signature.emd import emd
from o3d_schrodinger.errors import (InvalidHistogramError, InvalidMeshError, InvalidTextureError,
                                    MeshFileError, RepairWarning)
from o3d_schrodinger.io.mesh import InputRecord, as_mesh, check_mesh
from o3d_schrodinger.io.formats import read_mesh_file

sys.path.insert(0, str(ROOT / "benchmarks"))
from shape_folders import cli_command, cli_env  # noqa: E402  (tests dir is on sys.path)

FAST = dict(k=8, samples=8, bins=16, backend="numpy")


def cube():
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return v, quads


def ply_ascii(path, v, faces, colors=None, ctype="uchar", comment_bytes=0):
    head = ["ply", "format ascii 1.0"] + [f"comment {'x' * 70}"] * (comment_bytes // 80)
    head += [f"element vertex {len(v)}", "property float x", "property float y", "property float z"]
    if colors is not None:
        head += [f"property {ctype} {c}" for c in ("red", "green", "blue")]
    head += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    rows = [" ".join(map(str, list(p) + (list(colors[i]) if colors is not None else [])))
            for i, p in enumerate(v)]
    rows += [" ".join(map(str, [len(f), *f])) for f in faces]
    path.write_text("\n".join(head + rows) + "\n")
    return path


def ply_binary(path, v, faces, colors=None, ctype="uchar"):
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(v)}",
            "property float x", "property float y", "property float z"]
    code = {"uchar": "u1", "ushort": "<u2", "float": "<f4", "double": "<f8"}[ctype]
    if colors is not None:
        head += [f"property {ctype} {c}" for c in ("red", "green", "blue")]
    head += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    data = b""
    for i, p in enumerate(v):
        data += np.asarray(p, "<f4").tobytes()
        if colors is not None:
            data += np.asarray(colors[i], code).tobytes()
    for f in faces:
        data += bytes([len(f)]) + np.asarray(f, "<i4").tobytes()
    path.write_bytes(("\n".join(head) + "\n").encode() + data)
    return path


def run_describe(path, tmp_path, *extra):
    return subprocess.run(cli_command("describe", path, "-o", tmp_path / "out.npz", "--k", "4",
                                      "--samples", "4", "--backend", "numpy", *extra),
                          capture_output=True, text=True, timeout=180, env=cli_env(), cwd=str(ROOT))


def one_error_line(r):
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    return r.returncode == 1 and len(lines) == 1 and lines[0].startswith("error: ")


# ---------------------------------------------------------------- 1. polygon faces, bad indices
@pytest.mark.parametrize("bad", [8, -1, 2 ** 31 - 1])
def test_polygon_face_with_bad_index_is_an_error_not_a_crash(tmp_path, bad):
    v, quads = cube()
    quads[2] = [0, 4, bad, 1]
    files = [ply_ascii(tmp_path / "a.ply", v, quads), ply_binary(tmp_path / "b.ply", v, quads)]
    off = tmp_path / "c.off"
    off.write_text("OFF\n8 6 0\n" + "\n".join(" ".join(map(str, p)) for p in v) + "\n"
                   + "\n".join("4 " + " ".join(map(str, q)) for q in quads) + "\n")
    files.append(off)
    for f in files:
        with pytest.raises(MeshFileError, match=rf"{f.name}.*outside \[0, 8\)"):
            read_mesh_file(f)
    r = run_describe(files[1], tmp_path, "--potential", "none")
    assert r.returncode == 1 and one_error_line(r) and "b.ply" in r.stderr, r.stderr


# ---------------------------------------------------------------- 6, 13. colour types
@pytest.mark.parametrize("ctype,scale", [("float", 1.0), ("double", 1.0), ("ushort", 65535.0),
                                         ("uchar", 255.0)])
def test_ply_colours_are_read_by_their_stored_type(tmp_path, ctype, scale):
    v, f = icosphere(1)
    rng = np.random.default_rng(0)
    c01 = rng.random((len(v), 3))
    stored = np.round(c01 * scale) if scale > 1 else c01.astype(np.float32)
    for writer in (ply_ascii, ply_binary):
        path = writer(tmp_path / f"{writer.__name__}.ply", v, f.tolist(),
                      stored.astype(int) if scale > 1 else stored, ctype)
        got = np.asarray(read_mesh_file(path).vertex_colors)
        np.testing.assert_allclose(got, stored / scale, atol=1e-6)


def test_float_colours_outside_unit_range_are_an_error(tmp_path):
    v, f = icosphere(1)
    c = np.full((len(v), 3), 0.5)
    c[3] = [1.5, 0.2, 0.2]
    path = ply_binary(tmp_path / "f.ply", v, f.tolist(), c, "float")
    with pytest.raises(InvalidTextureError, match=r"\[0, 1\].*1\.5"):
        as_mesh(path, need_colors=True)


def test_colour_hints_clipping_and_counts():
    v, f = icosphere(1)
    n = len(v)
    with pytest.raises(InvalidTextureError, match="16-bit: divide by 65535"):
        check_mesh(v, f, np.full((n, 3), 4000.0))
    with pytest.raises(InvalidTextureError, match="must be numbers.*bool"):
        check_mesh(v, f, np.ones((n, 3), dtype=bool))
    with pytest.raises(InvalidTextureError, match="must be numbers.*object"):
        check_mesh(v, f, np.array([["a"] * 3] * n, dtype=object))
    near = np.full((n, 3), 0.5)
    near[0, 0], near[1, 1] = 1 + 5e-7, -3e-7
    with pytest.warns(RepairWarning, match="clipped 2 colour values") as rec:
        md = check_mesh(v, f, near)
    assert len(rec) == 1 and md.colors.min() == 0.0 and md.colors.max() == 1.0
    tm = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    tm.vertex_colors = o3d.utility.Vector3dVector(np.full((n - 2, 3), 0.5))
    with pytest.raises(InvalidTextureError, match=f"{n - 2} colours for {n} vertices"):
        as_mesh(tm, need_colors=True)


# ---------------------------------------------------------------- 7. InputRecord is checked
def test_meshdata_input_is_validated_like_any_other():
    v, f = icosphere(2)
    bare = InputRecord(vertices=v, triangles=f.astype(np.int32), colors=None,
                    vertex_map=np.arange(len(v)), n_input_vertices=len(v))
    with pytest.raises(InvalidTextureError, match="no vertex colours"):
        describe(bare, **FAST)
    with pytest.raises(InvalidMeshError, match="at least 200"):
        as_mesh(bare, min_vertices=200)
    vv = np.vstack([v, v + 5.0])                       # two components, map composed back
    ff = np.vstack([f, f + len(v)]).astype(np.int32)
    two = InputRecord(vertices=vv, triangles=ff, colors=np.full((len(vv), 3), 0.5),
                   vertex_map=np.arange(len(vv)) + 3, n_input_vertices=len(vv) + 3)
    with pytest.warns(RepairWarning, match="kept the largest of 2"):
        md = as_mesh(two, keep_largest=True)
    assert md.n == len(v) and md.n_input_vertices == len(vv) + 3
    assert md.vertex_map.min() >= 3


# ---------------------------------------------------------------- 10, 11, 12. OBJ and polygons
def test_ply_quads_and_mixed_polygons_are_triangulated_once(tmp_path):
    v, quads = cube()
    mixed = quads[:4] + [[0, 2, 6], [0, 6, 4], [1, 5, 7, 3]]
    for name, faces, polys in (("q.ply", quads, 6), ("m.ply", mixed, 5)):
        with pytest.warns(RepairWarning, match=f"triangulated {polys} polygon faces") as rec:
            mesh = read_mesh_file(ply_binary(tmp_path / name, v, faces))
        assert len(rec) == 1 and len(mesh.triangles) == 12
        md = as_mesh(mesh)
        area = 0.5 * np.linalg.norm(np.cross(md.vertices[md.triangles[:, 1]] - md.vertices[md.triangles[:, 0]],
                                             md.vertices[md.triangles[:, 2]] - md.vertices[md.triangles[:, 0]]), axis=1)
        assert area.sum() == pytest.approx(6.0)


def test_quad_only_obj_is_triangulated(tmp_path):
    v, quads = cube()
    p = tmp_path / "cube.obj"
    p.write_text("\n".join(f"v {a} {b} {c}" for a, b, c in v) + "\n"
                 + "\n".join("f " + " ".join(str(i + 1) for i in q) for q in quads) + "\n")
    with pytest.warns(RepairWarning, match="triangulated 6 polygon faces"):
        mesh = read_mesh_file(p)
    assert len(mesh.triangles) == 12 and len(mesh.vertices) == 8


def test_obj_with_colours_on_some_vertices_or_bad_indices_is_refused(tmp_path):
    v, quads = cube()
    lines = [f"v {a} {b} {c}" + (" 1 0 0" if i < 5 else "") for i, (a, b, c) in enumerate(v)]
    tris = [[q[0], q[1], q[2]] for q in quads]
    p = tmp_path / "partial.obj"
    p.write_text("\n".join(lines) + "\n" + "\n".join("f " + " ".join(str(i + 1) for i in t) for t in tris))
    with pytest.raises(MeshFileError, match="5 of 8 vertices have colours"):
        read_mesh_file(p)
    q = tmp_path / "uv.obj"
    q.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/7 3/1\n")
    with pytest.raises(MeshFileError, match="texture coordinate index 7"):
        read_mesh_file(q)


@pytest.mark.parametrize("damage", ["missing", "corrupt"])
def test_missing_or_corrupt_texture_names_image_and_mtl(tmp_path, damage):
    (tmp_path / "m.mtl").write_text("newmtl skin\nmap_Kd skin.png\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
                                    "vt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nusemtl skin\n"
                                    "f 1/1 2/2 3/3\nf 2/2 4/4 3/3\n")
    if damage == "corrupt":
        (tmp_path / "skin.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(MeshFileError, match=r"skin\.png.*m\.mtl"):
            read_mesh_file(tmp_path / "m.obj")


# ---------------------------------------------------------------- 17. long PLY header
def test_ply_header_over_64_kib_is_read(tmp_path):
    v, f = icosphere(1)
    p = ply_ascii(tmp_path / "long.ply", v, f.tolist(), comment_bytes=80_000)
    assert p.read_bytes().find(b"end_header") > 65536
    assert len(read_mesh_file(p).triangles) == len(f)


# ---------------------------------------------------------------- 14. extreme parameters
def test_extreme_parameters_are_clear_errors_or_work(textured_sphere):
    v, f, c = textured_sphere
    with pytest.raises(ValueError, match="bandwidth must lie in"):
        describe((v, f, c), bandwidth=1e-300, **FAST)
    for upper in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="histogram_upper"):
            describe((v, f, c), histogram_upper=upper, **FAST)
    a = describe((v, f, c), bandwidth=np.float32(0.01), **FAST)
    b = describe((v, f, c), bandwidth=float(np.float32(0.01)), **FAST)
    np.testing.assert_array_equal(a.signature, b.signature)


@pytest.mark.parametrize("scale", [1e150, 1e-150, 1e300])
def test_extreme_coordinates_are_rescaled_with_a_warning(textured_sphere, scale):
    v, f, c = textured_sphere
    # no symmetry: farthest-point ties on the icosphere would make the samples depend on noise
    v = v * [1.0, 1.3, 1.7] + np.random.default_rng(0).normal(0, 0.01, v.shape)
    ref = describe((v, f, c), **FAST)
    with pytest.warns(RepairWarning, match="rescaled the mesh"):
        got = describe((v * scale, f, c), **FAST)
    # the product's distance (Euclidean for spectra), relative to the signature's size
    assert compare(ref, got) < 1e-6 * np.linalg.norm(ref.signature)


def test_emd_of_huge_masses():
    a = np.array([1e308, 1e308, 0.0])
    b = np.array([0.0, 1e308, 1e308])
    assert emd(a, b, normalize=True) == pytest.approx(emd([1, 1, 0], [0, 1, 1], normalize=True)) \
        == pytest.approx(1.0)
    with pytest.raises(InvalidHistogramError, match="not a histogram"):
        emd(a, b)  # masses, not histograms: refused without an overflow


# ---------------------------------------------------------------- 16. texture memory
def test_texture_is_sampled_from_the_8bit_image():
    from o3d_schrodinger.io.uvtexture import _as_float_image, _as_image, sample_image

    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (64, 48, 3), dtype=np.uint8)
    small, scale = _as_image(img)
    assert small.dtype == np.uint8 and small.nbytes == img.nbytes and scale == 255.0
    uv = rng.random((500, 2))
    np.testing.assert_allclose(sample_image(small, uv, scale), sample_image(_as_float_image(img), uv),
                               atol=1e-12)


# ---------------------------------------------------------------- fuzzing, small
@pytest.mark.slow
def test_fuzz_thirty_mutations_no_crash_no_traceback():
    from fuzz_files import fuzz

    res = fuzz(30, seed=7, jobs=2)
    assert res["bad"] == [], res["bad"]
    assert sum(res["total"].values()) == 30
