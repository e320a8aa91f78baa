"""The readers of mesh files, one per format: PLY and OFF read by
:mod:`~o3d_schrodinger.io.plyoff`, other formats by Open3D after a check of the file against
itself. Which reader reads which suffix is :mod:`~o3d_schrodinger.io.formats`'s table.

Open3D crashes on PLY/OFF polygon faces with out-of-range indices, divides float colours by
255, reads a binary PLY cut in half without complaint and prints its warnings on the C-level
stderr. So PLY and OFF never reach Open3D's reader; OBJ face, texture-coordinate and normal
indices are checked before it reads the file; STL sizes are checked against their triangle
count; glTF/GLB (whose reader has no such check) is read in a child process, so a crash there
is an error for that file and not for this process. Every failure is a
:class:`~o3d_schrodinger.errors.MeshFileError` naming the file.

Texture images (OBJ + MTL) are found as Open3D's OBJ reader (tinyobjloader) finds them: the
file name is the rest of the ``map_Kd`` line after its options, spaces included. Before Open3D
reads the OBJ, every image must exist, be a PNG/JPEG/BMP/GIF/TIFF file and hold at most
:data:`MAX_TEXTURE_PIXELS` pixels by its header (a larger one is refused up front: Open3D's
reader alone needs about three times the image's 8-bit size); after it, every image is checked
whole without a copy of its pixels (a PNG's compressed stream inflated and counted, a JPEG
decoded at 1/8 scale), and an image Pillow decodes but Open3D does not (a CMYK JPEG) is named
with the fix.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import subprocess
import sys
import tempfile
import threading
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from o3d_schrodinger.errors import MeshFileError, RepairWarning, user_stacklevel
from o3d_schrodinger.io.plyoff import PLY_TYPES, read_off, read_ply

__all__ = ["read_ply_mesh", "read_off_mesh", "read_obj", "read_stl", "read_gltf",
           "read_with_open3d", "existing_file", "native_output_captured", "mesh_from_arrays",
           "check_ply_size", "MAX_TEXTURE_PIXELS"]

log = logging.getLogger(__name__)


#: The largest texture image read, in pixels (16384 x 16384, the largest texture most GPUs
#: take): Open3D's OBJ reader needs about 9 bytes a pixel at its peak (2.4 GB for this size),
#: the checks here add no copy of the pixels. A larger image is refused by its header's size,
#: before anything is decoded.
MAX_TEXTURE_PIXELS = 16384 * 16384


def existing_file(path) -> Path:
    """``path`` as a ``Path``; :class:`MeshFileError` when it is missing or empty.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    pathlib.Path
    """
    p = Path(os.fspath(path))
    if not p.is_file():
        raise MeshFileError(f"{p}: no such file")
    if p.stat().st_size == 0:
        raise MeshFileError(f"{p}: file is empty")
    return p


def _native_arrays(p: Path, data: dict) -> tuple:
    if data["triangles"].shape[0] == 0:
        raise MeshFileError(f"{p}: not a triangle mesh ({data['vertices'].shape[0]} vertices "
                            "and no faces)")
    _note_polygons(p, data["polygons"])
    return data["vertices"], data["triangles"], data["colors"]


def read_ply_mesh(path) -> tuple:
    """A PLY mesh read into arrays by our own reader (:func:`~o3d_schrodinger.io.plyoff.read_ply`;
    Open3D is not imported): ``(vertices, triangles, colors or None)``, polygons triangulated as
    fans with one :class:`~o3d_schrodinger.errors.RepairWarning`; :class:`MeshFileError`
    naming the file when it is missing, empty, truncated, indexes outside its vertices or has no
    triangles.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    vertices, triangles, colors : arrays (colors may be None)
    """
    p = existing_file(path)
    return _native_arrays(p, read_ply(p))


def read_off_mesh(path) -> tuple:
    """An OFF mesh read into arrays by our own reader (as :func:`read_ply_mesh`).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    vertices, triangles, colors : arrays (colors may be None)
    """
    p = existing_file(path)
    return _native_arrays(p, read_off(p))


def read_obj(path):
    """An OBJ mesh, its face, texture-coordinate and normal indices checked first: the arrays of
    a polygon OBJ without material (polygons as fans), else Open3D's ``TriangleMesh`` (its
    texture images checked whole; a textured polygon OBJ is refused with the hint to
    triangulate it).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    tuple or open3d.geometry.TriangleMesh
    """
    p = existing_file(path)
    obj = _check_obj(p)
    if obj["polygons"] and not obj["mtllib"]:
        _note_polygons(p, obj["polygons"])
        return mesh_from_arrays(obj["vertices"], obj["triangles"], obj["colors"])
    images = []
    if obj["mtllib"] and obj["colors"] is None:
        images = _texture_files(p, obj["mtllib"])      # before Open3D reads them
        _check_texture_coordinates(p, obj, images)
    mesh = _open3d_read(p)
    if images and not len(mesh.vertex_colors):
        _check_textures(p, images, mesh)
    if obj["polygons"]:
        raise MeshFileError(f"{p}: {obj['polygons']} faces have 4 or more vertices, which the "
                            "textured-OBJ reader skips; triangulate the OBJ (e.g. in Blender or "
                            "with trimesh) and read it again")
    return mesh


def read_stl(path):
    """An STL mesh by Open3D, its size checked against its triangle count first.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.TriangleMesh
    """
    p = existing_file(path)
    _check_stl(p, p.stat().st_size)
    return _open3d_read(p)


def read_gltf(path):
    """A glTF/GLB mesh read by Open3D in a child process (its reader has no checks: a crash
    there is an error for the file, not for this process).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.TriangleMesh
    """
    return _read_isolated(existing_file(path))


def read_with_open3d(path):
    """Any other mesh file Open3D reads.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.TriangleMesh
    """
    return _open3d_read(existing_file(path))


def _note_polygons(p, polygons):
    if polygons:
        warnings.warn(f"{p}: triangulated {polygons} polygon faces (4 or more vertices) as fans",
                      RepairWarning, stacklevel=user_stacklevel())


def mesh_from_arrays(vertices, triangles, colors=None):
    """An ``open3d.geometry.TriangleMesh`` from checked arrays (colours stored as given).

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
        Stored as int32.
    colors : (n, 3) array_like of float, optional

    Returns
    -------
    open3d.geometry.TriangleMesh
    """
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh()
    mesh.vertices = o3d.utility.Vector3dVector(np.ascontiguousarray(vertices, dtype=np.float64))
    mesh.triangles = o3d.utility.Vector3iVector(np.ascontiguousarray(triangles, dtype=np.int32))
    if colors is not None:
        mesh.vertex_colors = o3d.utility.Vector3dVector(np.ascontiguousarray(colors, dtype=np.float64))
    return mesh


def _open3d_read(p: Path):
    import open3d as o3d

    with native_output_captured() as native:
        try:
            # Open3D's stubs name os.PathLike; its readers take a str as well
            mesh = o3d.io.read_triangle_mesh(str(p))  # type: ignore[arg-type]
        except Exception as exc:  # Open3D raises RuntimeError for unknown formats
            raise MeshFileError(f"{p}: cannot be read as a mesh ({exc})") from exc
    reader_said = _first_line(native.text)
    if len(mesh.vertices) == 0 or len(mesh.triangles) == 0:
        raise MeshFileError(f"{p}: not a triangle mesh, or unreadable (Open3D read "
                            f"{len(mesh.vertices)} vertices and {len(mesh.triangles)} triangles"
                            + (f"; reader: {reader_said}" if reader_said else "") + ")")
    n = len(mesh.vertices)
    t = np.asarray(mesh.triangles)
    if t.size and (t.min() < 0 or t.max() >= n):
        raise MeshFileError(f"{p}: the reader returned triangles with indices outside [0, {n})")
    return mesh


# --------------------------------------------------------------------------- OBJ
def _obj_index(tok: bytes, count: int, what: str, p: Path, line: int) -> int:
    try:
        i = int(tok)
    except ValueError:
        raise MeshFileError(f"{p}, line {line}: {what} index {tok[:20]!r} is not an integer") from None
    j = i - 1 if i > 0 else count + i
    if i == 0 or not 0 <= j < count:
        raise MeshFileError(f"{p}, line {line}: {what} index {i} outside the {count} "
                            f"{_PLURAL[what]} defined so far")
    return j


_PLURAL = {"vertex": "vertices", "texture coordinate": "texture coordinates", "normal": "normals"}


def _check_obj(p: Path) -> dict:
    """Check every OBJ face's vertex, texture-coordinate and normal index (Open3D reads them
    unchecked), count polygons, and refuse colours on only some vertices.

    Returns the vertices, fan triangles and colours too (used when the OBJ has polygons and no
    material library, so Open3D's reader, which drops polygons, is not needed)."""
    counts = {b"v": 0, b"vt": 0, b"vn": 0}
    verts, cols, faces = [], [], []
    coloured = polygons = 0
    mtllib: list[str] = []
    uv_faces: list[Any] = [0, 0, None]  # faces with texture coordinates, faces without, first line without
    with open(p, "rb") as fh:
        for number, raw in enumerate(fh, 1):
            parts = raw.split(b"#", 1)[0].split()
            if not parts:
                continue
            key = parts[0]
            if key in counts:
                counts[key] += 1
                if key == b"v":
                    try:
                        vals = [float(x) for x in parts[1:7]]
                    except ValueError:
                        raise MeshFileError(f"{p}, line {number}: vertex with a value that is not "
                                            "a number") from None
                    if len(vals) < 3:
                        raise MeshFileError(f"{p}, line {number}: vertex with fewer than 3 coordinates")
                    verts.append(vals[:3])
                    if len(vals) >= 6:
                        coloured += 1
                        cols.append(vals[3:6])
                    else:
                        cols.append([0.0, 0.0, 0.0])
            elif key == b"f":
                if len(parts) < 4:
                    raise MeshFileError(f"{p}, line {number}: face with fewer than 3 vertices")
                face = []
                corners_uv = 0
                for tok in parts[1:]:
                    fields = tok.split(b"/")
                    if len(fields) > 3:
                        raise MeshFileError(f"{p}, line {number}: corrupt face corner {tok[:20]!r}")
                    face.append(_obj_index(fields[0], counts[b"v"], "vertex", p, number))
                    corners_uv += len(fields) > 1 and bool(fields[1])
                    for f, what, kind in zip(fields[1:], ("texture coordinate", "normal"), (b"vt", b"vn")):
                        if f:
                            _obj_index(f, counts[kind], what, p, number)
                polygons += len(face) > 3
                faces.append(face)
                if corners_uv == len(face):
                    uv_faces[0] += 1
                else:
                    uv_faces[1] += 1
                    uv_faces[2] = uv_faces[2] or number
            elif key == b"mtllib":
                mtllib = mtllib or []
                mtllib.append(raw.split(b"#", 1)[0].strip()[6:].strip().decode("utf-8", "replace"))
    if coloured and coloured != counts[b"v"]:
        raise MeshFileError(f"{p}: {coloured} of {counts[b'v']} vertices have colours; give every "
                            "vertex a colour (v x y z r g b) or none")
    from o3d_schrodinger.io.plyoff import triangulate

    triangles, _ = (triangulate(p, faces, len(verts)) if polygons else (None, 0))
    return {"polygons": polygons, "mtllib": mtllib, "vertices": np.asarray(verts, dtype=np.float64),
            "triangles": triangles, "colors": np.asarray(cols) if coloured else None,
            "uv_faces": uv_faces}


_IMAGE_MAGIC = (b"\x89PNG\r\n\x1a\n", b"\xff\xd8\xff", b"BM", b"GIF8", b"II*\x00", b"MM\x00*")
#: Options of a texture map statement and how many values each takes (tinyobjloader's list,
#: the reader behind Open3D's OBJ reader); the file name is the rest of the line.
_MAP_OPTIONS = {"-blendu": 1, "-blendv": 1, "-clamp": 1, "-boost": 1, "-bm": 1, "-texres": 1,
                "-imfchan": 1, "-type": 1, "-colorspace": 1, "-mm": 2, "-o": 3, "-s": 3, "-t": 3}
#: Images up to this many pixels that are neither PNG nor JPEG are decoded whole by Pillow to
#: check them (PNG and JPEG are checked without a copy of their pixels at any size).
_FULL_DECODE_PIXELS = 1 << 26


def _map_file(rest: str) -> str:
    """The image file a ``map_Kd`` statement names: what follows its options, as tinyobjloader
    reads it (the rest of the line, so ``map_Kd my tex.png`` names ``my tex.png``)."""
    def split(text):
        head, *tail = re.split(r"[ \t]+", text, maxsplit=1)
        return head, (tail[0] if tail else "")

    text = rest.strip()
    while True:
        head, tail = split(text)
        values = _MAP_OPTIONS.get(head.lower())
        if values is None:
            return text
        text = tail
        for _ in range(values):
            value, after = split(text)
            try:
                float(value)
            except ValueError:
                if values == 3 or head.lower() == "-mm":  # numbers only, up to their count
                    break
            text = after


@contextlib.contextmanager
def _pillow_unlimited():
    """Pillow without its own pixel limit (a warning above 89 million pixels, an error above
    twice that, neither naming the file): the limit here is :data:`MAX_TEXTURE_PIXELS`."""
    from PIL import Image

    with _PILLOW_LOCK:
        old = Image.MAX_IMAGE_PIXELS
        Image.MAX_IMAGE_PIXELS = None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                yield Image
        finally:
            Image.MAX_IMAGE_PIXELS = old


_PILLOW_LOCK = threading.Lock()


def _square(n: int) -> str:
    r = int(round(n ** 0.5))
    return f" ({r} x {r})" if r * r == n else ""


def _texture_files(p: Path, mtllibs) -> list:
    """``[(image, mtl)]`` of every texture map the OBJ's material libraries name, each
    checked before Open3D reads it: the MTL and the image exist and can be read, the image is a
    PNG/JPEG/BMP/GIF/TIFF file, and its header declares at most :data:`MAX_TEXTURE_PIXELS`."""
    out = []
    for name in mtllibs:
        mtl = p.parent / name
        if not mtl.is_file():
            raise MeshFileError(f"{p}: its material library {mtl} is missing, so the texture "
                                "image cannot be found")
        try:
            lines = mtl.read_bytes().decode("utf-8", "replace").splitlines()
        except OSError as exc:
            raise MeshFileError(f"{p}: material library {mtl} is unreadable ({exc})") from exc
        for line in lines:
            text = line.split("#", 1)[0]
            parts = text.split()
            if not parts or parts[0].lower() not in ("map_kd", "map_ka"):
                continue
            img = mtl.parent / _map_file(text.strip()[len(parts[0]):])
            named = f"texture image {img} (named by {mtl})"
            if not img.is_file():
                raise MeshFileError(f"{p}: {named} is missing")
            try:
                with open(img, "rb") as fh:
                    head = fh.read(8)
            except OSError as exc:
                raise MeshFileError(f"{p}: {named} is unreadable ({exc.strerror})") from exc
            if not head.startswith(_IMAGE_MAGIC):
                raise MeshFileError(f"{p}: {named} is not a PNG/JPEG/BMP image or is corrupt")
            try:
                with _pillow_unlimited() as Image, Image.open(img) as im:
                    width, height = im.size
            except Exception as exc:  # noqa: BLE001 - an unreadable header is the file's fault
                why = " ".join(str(exc).split())[:160] or type(exc).__name__
                raise MeshFileError(f"{p}: {named} is truncated or corrupt ({why})") from None
            if width * height > MAX_TEXTURE_PIXELS:
                raise MeshFileError(
                    f"{p}: {named} has {width} x {height} = {width * height:,} pixels, more than "
                    f"the {MAX_TEXTURE_PIXELS:,}{_square(MAX_TEXTURE_PIXELS)} read here; "
                    "downscale it (each vertex takes the image's mean over its own region, so "
                    "a smaller image of the same texture gives the same colours)")
            out.append((img, mtl))
    return out


def _check_texture_coordinates(p: Path, obj: dict, images) -> None:
    """A textured OBJ needs texture coordinates on every face or on none: Open3D's reader gives
    a face without them coordinates read from outside the list (the image's corner, or
    garbage), or drops every face's coordinates when their count no longer matches (then the
    mesh seems to have no colours), without a word."""
    with_uv, without, first = obj["uv_faces"]
    if images and with_uv and without:
        raise MeshFileError(f"{p}: {without} of {with_uv + without} faces have no texture "
                            f"coordinates (the first on line {first}), the others have: Open3D's "
                            "reader cannot map such a texture; give every face its vt indices "
                            "(f v/vt ...), or split the untextured faces into another file")


def _png_stream_problem(img: Path) -> str | None:
    """Why a PNG's pixel data is unusable, or None: its compressed stream is inflated in pieces
    and counted against the size its header declares (no copy of the pixels is made)."""
    import struct
    import zlib

    channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
    with open(img, "rb") as fh:
        fh.read(8)
        head = fh.read(25)
        if len(head) < 25 or head[4:8] != b"IHDR":
            return "no IHDR chunk"
        width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", head[8:21])
        if colour not in channels:
            return f"colour type {colour}"
        bits = depth * channels[colour]

        def size(w, h):
            return h * (1 + (w * bits + 7) // 8) if w and h else 0

        if interlace:  # Adam7: seven reduced images
            passes = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4),
                      (1, 0, 2, 2), (0, 1, 1, 2))
            want = sum(size(-(-(width - x) // dx), -(-(height - y) // dy))
                       for x, y, dx, dy in passes)
        else:
            want = size(width, height)
        inflate, got = zlib.decompressobj(), 0
        try:
            while not inflate.eof:
                tag = fh.read(8)
                if len(tag) < 8:
                    break
                length, kind = struct.unpack(">I4s", tag)
                left = length
                while left:
                    piece = fh.read(min(left, 1 << 20))
                    if not piece:
                        break
                    left -= len(piece)
                    if kind == b"IDAT":
                        data = inflate.decompress(piece, 1 << 22)
                        got += len(data)
                        while inflate.unconsumed_tail:
                            got += len(inflate.decompress(inflate.unconsumed_tail, 1 << 22))
                fh.read(4)  # CRC (Pillow's verify checked it)
                if kind == b"IEND":
                    break
        except zlib.error as exc:
            return f"corrupt pixel data ({exc})"
    if got < want:
        return f"pixel data cut short ({got:,} of {want:,} bytes)"
    return None


def _verify_image(img: Path):
    """``(why the image is unusable or None, (format, mode))``: truncated, bad checksum,
    undecodable.

    Open3D's reader returns a partly decoded image for a PNG cut short mid-stream (the rest
    black, V = 0 there) without a word; Pillow's ``verify`` reads every chunk to its end and
    checks the checksums, then the pixel data are decoded without a copy of the image: a PNG's
    stream inflated and counted (:func:`_png_stream_problem`), a JPEG at 1/8 scale."""
    try:
        from PIL import Image  # noqa: F401 - Pillow comes with matplotlib
    except ImportError:  # pragma: no cover
        return None, (None, None)
    info: tuple[str | None, str | None] = (None, None)
    try:
        with _pillow_unlimited() as Image:
            with Image.open(img) as im:
                info = (im.format, im.mode)
                width, height = im.size
                im.verify()
            if info[0] == "PNG":
                return _png_stream_problem(img), info
            if info[0] not in ("JPEG", "MPO") and width * height > _FULL_DECODE_PIXELS:
                return None, info  # a large BMP/GIF/TIFF: Open3D's reader is the judge
            with Image.open(img) as im:
                if info[0] in ("JPEG", "MPO"):
                    im.draft(None, (max(1, width // 8), max(1, height // 8)))
                im.load()
    except Exception as exc:  # noqa: BLE001 - any decoder error is the file's fault
        return " ".join(str(exc).split())[:160] or type(exc).__name__, info
    return None, info


def _check_textures(p: Path, images, mesh) -> None:
    """Every texture image the OBJ's material libraries name must be whole and decodable, and
    Open3D must have loaded one: name the image and the MTL (truncated or corrupt, or a valid
    image Open3D's reader does not decode) instead of "no vertex colours" or a silently black
    texture."""
    # is_empty(): no copy of the pixels (np.asarray of an Open3D image copies them)
    loaded = any(not img.is_empty() if hasattr(img, "is_empty") else np.asarray(img).size
                 for img in getattr(mesh, "textures", []))
    for img, mtl in images:
        named = f"texture image {img} (named by {mtl})"
        broken, (fmt, mode) = _verify_image(img)
        if broken is not None:
            raise MeshFileError(f"{p}: {named} is truncated or corrupt ({broken})")
        if not loaded:
            if fmt in ("PNG", "JPEG") and mode in ("RGB", "RGBA", "L", "LA", "P", "I;16"):
                raise MeshFileError(f"{p}: {named} could not be decoded (corrupt or truncated)")
            kind = f"a {mode} {fmt}" if fmt else "an image"
            raise MeshFileError(f"{p}: {named} is {kind} image, which Open3D's image reader "
                                "does not decode (it reads 8- and 16-bit grey, RGB and RGBA PNG "
                                "and JPEG); save it as an RGB PNG or JPEG, e.g. "
                                "PIL.Image.open(path).convert('RGB').save('texture.png')")


# --------------------------------------------------------------------------- STL, glTF
def _check_stl(p: Path, size: int) -> None:
    with open(p, "rb") as fh:
        head = fh.read(84)
    if head[:5].lower() == b"solid" and b"facet" in p.read_bytes()[:4096]:
        return  # ASCII STL
    if len(head) < 84:
        raise MeshFileError(f"{p}: truncated STL ({size} bytes, a binary STL needs at least 84)")
    n = int.from_bytes(head[80:84], "little")
    if n == 0 or 84 + 50 * n > size:
        raise MeshFileError(f"{p}: truncated or corrupt binary STL ({size} bytes cannot hold the "
                            f"{n} triangles its header declares)")


_CHILD = r"""
import sys, numpy as np, open3d as o3d
o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
m = o3d.io.read_triangle_mesh(sys.argv[1])
out = dict(vertices=np.asarray(m.vertices), triangles=np.asarray(m.triangles))
if m.has_vertex_colors():
    out["colors"] = np.asarray(m.vertex_colors)
if m.has_triangle_uvs() and len(m.textures):
    out["uvs"] = np.asarray(m.triangle_uvs)
    out["ids"] = np.asarray(m.triangle_material_ids)
    for i, img in enumerate(m.textures):
        out[f"texture{i}"] = np.asarray(img)
np.savez(sys.argv[2], **out)
"""


def _read_isolated(p: Path):
    """Read with Open3D in a child process: a reader crash becomes a :class:`MeshFileError`."""
    import open3d as o3d

    with tempfile.TemporaryDirectory(prefix="o3ds-read-") as tmp:
        out = Path(tmp) / "mesh.npz"
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(p), str(out)],
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, timeout=600)
        if proc.returncode != 0 or not out.is_file():
            why = (f"the reader crashed (signal {-proc.returncode})" if proc.returncode < 0
                   else "the reader failed")
            said = _first_line(proc.stderr.decode("utf-8", "replace").splitlines()[-1]
                               if proc.stderr.strip() else "")
            raise MeshFileError(f"{p}: cannot be read as a mesh ({why}{': ' + said if said else ''})")
        with np.load(out) as z:
            got = {k: z[k] for k in z.files}
    v, t = got["vertices"], got["triangles"]
    if len(v) == 0 or len(t) == 0:
        raise MeshFileError(f"{p}: not a triangle mesh, or unreadable (read {len(v)} vertices and "
                            f"{len(t)} triangles)")
    if t.min() < 0 or t.max() >= len(v):
        raise MeshFileError(f"{p}: the reader returned triangles with indices outside [0, {len(v)})")
    mesh = mesh_from_arrays(v, t, got.get("colors"))
    if "uvs" in got:
        mesh.triangle_uvs = o3d.utility.Vector2dVector(got["uvs"])
        mesh.triangle_material_ids = o3d.utility.IntVector(got["ids"].astype(np.int32))
        # an ndarray is a buffer (NumPy's stubs say so from Python 3.12 on)
        mesh.textures = [o3d.geometry.Image(np.ascontiguousarray(got[k]))  # type: ignore[call-overload]
                         for k in sorted((k for k in got if k.startswith("texture")),
                                         key=lambda k: int(k[7:]))]
    return mesh


def check_ply_size(path: Path, size: int, info: dict) -> None:
    """Refuse a PLY file too short for the element counts its header declares.

    Each record needs at least its scalar sizes in binary, 2 bytes a value in ASCII, so a
    hostile count cannot make a reader allocate gigabytes.

    Parameters
    ----------
    path : pathlib.Path
        The file, named in the error.
    size : int
        Its length in bytes.
    info : dict
        Its header, from :func:`~o3d_schrodinger.io.plyoff.ply_header`.

    Raises
    ------
    MeshFileError
        The file is shorter than its header needs.
    """
    need = info["_header_len"]
    for _, count, props in info["_elements"]:
        if info.get("_format") == "ascii":
            need += 2 * max(len(props), 1) * count
        else:
            need += count * sum(np.dtype(PLY_TYPES[prop[2]]).itemsize for prop in props)
    if size < need:
        raise MeshFileError(f"{path}: truncated ({size} bytes, its header needs at least {need})")


class _Captured:
    text = ""


@contextlib.contextmanager
def native_output_captured(*, open3d: bool = True):
    """Silence the C-level stderr (RPly, OpenCL compilers print there) and, with ``open3d``,
    Open3D's logger inside the block.

    What was written is kept in ``.text`` of the yielded object (and logged at debug level), so
    a bad file gives one clear error instead of native chatter.

    Parameters
    ----------
    open3d : bool
        Also lower Open3D's verbosity to errors inside the block.

    Yields
    ------
    object
        Its ``.text`` (str) holds up to 64 KiB of what was written to the C-level stderr, set when
        the block exits (empty when file descriptor 2 is unusable and nothing is captured).
    """
    got = _Captured()
    if open3d:
        import open3d as o3d

        quiet: contextlib.AbstractContextManager[Any] = o3d.utility.VerbosityContextManager(
            o3d.utility.VerbosityLevel.Error)
    else:
        quiet = contextlib.nullcontext()
    with quiet, tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError):  # no usable fd 2 (embedded interpreters)
            yield got
            return
        os.dup2(tmp.fileno(), 2)
        try:
            yield got
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            got.text = tmp.read(65536).decode("utf-8", "replace")
            if got.text.strip():
                log.debug("reader output: %s", got.text.strip())


def _first_line(text: str) -> str:
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", ln).strip() for ln in text.splitlines()]
    return next((ln for ln in lines if ln), "")
