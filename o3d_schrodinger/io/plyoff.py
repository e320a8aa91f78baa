"""PLY and OFF files read here, not by Open3D: every count, type and index is checked first.

Open3D's reader crashes (SIGSEGV) on a polygon face with an out-of-range index, divides every
colour by 255 whatever its stored type (float colours in [0, 1] become almost black, 16-bit
ones come out up to 257) and rejects quads. This reader takes ASCII and binary (little and big
endian) PLY and ASCII OFF/COFF, and returns plain arrays:

* colours scaled by their stored type: ``uchar`` / 255, ``ushort`` / 65535 (any integer type by
  its maximum), ``float`` / ``double`` as stored (the caller refuses values outside [0, 1]);
  OFF colours are integers 0-255 or floats in [0, 1], as the format says;
* polygons (quads and larger) triangulated as fans ``(v0, vi, vi+1)``, with their count;
* every face index checked against the vertex count before any triangle is made.
"""

from __future__ import annotations

import struct
from typing import Any
from pathlib import Path

import numpy as np

from o3d_schrodinger.errors import MeshFileError

__all__ = ["ply_header", "read_ply", "read_off", "triangulate", "MAX_HEADER_BYTES", "PLY_TYPES"]

#: A PLY header longer than this is refused (comments of a few MiB are still fine).
MAX_HEADER_BYTES = 16 << 20

#: NumPy type code of each PLY scalar type name.
PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
             "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
             "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_COLOR_NAMES = (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue"))
_FACE_LISTS = ("vertex_indices", "vertex_index")


# --------------------------------------------------------------------------- PLY header
def ply_header(path) -> dict:
    """Format, elements and header length of a PLY file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict
        ``_format`` (``ascii``, ``binary_little_endian`` or ``binary_big_endian``),
        ``_header_len`` (bytes), ``_elements`` (``[name, count, props]`` with each prop
        ``["scalar", name, type]`` or ``["list", name, count_type, item_type]``) and, for each
        element, its count under its name (``info["vertex"]``, ``info["face"]``).

    Raises
    ------
    MeshFileError
        No ``ply`` magic, no ``end_header`` within :data:`MAX_HEADER_BYTES`, an unknown format,
        type or line, or a negative count.
    """
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(65536)
        if not head.startswith(b"ply"):
            raise MeshFileError(f"{path}: not a PLY file (no 'ply' magic)")
        while b"end_header" not in head and len(head) < MAX_HEADER_BYTES:
            more = fh.read(1 << 20)
            if not more:
                break
            head += more
    end = head.find(b"end_header")
    if end < 0:
        raise MeshFileError(f"{path}: truncated or corrupt PLY header (no end_header within "
                            f"{min(len(head), MAX_HEADER_BYTES)} bytes)")
    nl = head.find(b"\n", end)
    header_len = nl + 1 if nl >= 0 else len(head)
    info: dict[str, Any] = {"_header_len": header_len, "_elements": [], "_format": None}
    for number, raw in enumerate(head[:end].split(b"\n")[1:], 2):
        line = raw.decode("ascii", "replace").strip()
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        bad = MeshFileError(f"{path}: corrupt PLY header, line {number}: {line[:80]!r}")
        if parts[0] == "format":
            if len(parts) < 2 or parts[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise bad
            info["_format"] = parts[1]
        elif parts[0] == "element":
            if len(parts) != 3:
                raise bad
            try:
                count = int(parts[2])
            except ValueError:
                raise bad from None
            if count < 0:
                raise bad
            info[parts[1]] = count
            info["_elements"].append([parts[1], count, []])
        elif parts[0] == "property":
            if not info["_elements"]:
                raise bad
            if len(parts) == 5 and parts[1] == "list" and parts[2] in PLY_TYPES and parts[3] in PLY_TYPES:
                if PLY_TYPES[parts[2]][0] == "f":
                    raise bad
                info["_elements"][-1][2].append(["list", parts[4], parts[2], parts[3]])
            elif len(parts) == 3 and parts[1] in PLY_TYPES:
                info["_elements"][-1][2].append(["scalar", parts[2], parts[1]])
            else:
                raise bad
        else:
            raise bad
    if info["_format"] is None:
        raise MeshFileError(f"{path}: corrupt PLY header (no format line)")
    return info


# --------------------------------------------------------------------------- PLY body
def _scalar_dtype(props, endian):
    return np.dtype([(f"p{i}", endian + PLY_TYPES[p[2]]) for i, p in enumerate(props)])


def _read_binary_element(path, data, offset, count, props, endian):
    """One element's records: ``({prop name: array or list of arrays}, new offset)``."""
    left = len(data) - offset
    if all(p[0] == "scalar" for p in props):
        dt = _scalar_dtype(props, endian)
        if dt.itemsize * count > left:
            raise MeshFileError(f"{path}: truncated ({count} records of {dt.itemsize} bytes "
                                f"declared, {left} bytes left)")
        arr = np.frombuffer(data, dtype=dt, count=count, offset=offset) if count else np.zeros(0, dt)
        return {p[1]: arr[f"p{i}"] for i, p in enumerate(props)}, offset + dt.itemsize * count
    # the smallest a record can be (every list empty) bounds a hostile count
    least = sum(np.dtype(PLY_TYPES[p[2]]).itemsize for p in props)
    if least * count > left:
        raise MeshFileError(f"{path}: truncated ({count} records declared, {left} bytes left)")
    fields = _fixed_layout(data, offset, props, endian)
    if fields is not None:
        dt = np.dtype(fields)
        if dt.itemsize * count <= left:
            arr = np.frombuffer(data, dtype=dt, count=count, offset=offset) if count else np.zeros(0, dt)
            lists = [(i, p) for i, p in enumerate(props) if p[0] == "list"]
            if all(np.all(arr[f"n{i}"] == arr[f"n{i}"][0]) for i, _ in lists) if count else True:
                out = {p[1]: arr[f"p{i}"] for i, p in enumerate(props)}
                return out, offset + dt.itemsize * count
    return _read_binary_loop(path, data, offset, count, props, endian)


def _fixed_layout(data, offset, props, endian):
    """The structured dtype of a record whose lists all have the first record's lengths."""
    fields, pos = [], offset
    for i, p in enumerate(props):
        if p[0] == "scalar":
            code = endian + PLY_TYPES[p[2]]
            fields.append((f"p{i}", code))
            pos += np.dtype(code).itemsize
            continue
        ccode, icode = endian + PLY_TYPES[p[2]], endian + PLY_TYPES[p[3]]
        csize = np.dtype(ccode).itemsize
        if pos + csize > len(data):
            return None
        n = int(np.frombuffer(data, dtype=ccode, count=1, offset=pos)[0])
        if n < 0 or n > 1024:
            return None
        fields.append((f"n{i}", ccode))
        fields.append((f"p{i}", icode, (n,)))
        pos += csize + n * np.dtype(icode).itemsize
    return fields


def _read_binary_loop(path, data, offset, count, props, endian):
    """Record by record (lists of different lengths, as in mixed polygons)."""
    out = {p[1]: [] for p in props}
    fmt = {k: endian + struct_code for k, struct_code in (("i1", "b"), ("u1", "B"), ("i2", "h"), ("u2", "H"), ("i4", "i"),
                                  ("u4", "I"), ("f4", "f"), ("f8", "d"))}
    size = len(data)
    for _ in range(count):
        for p in props:
            code = PLY_TYPES[p[2]]
            width = np.dtype(code).itemsize
            if offset + width > size:
                raise MeshFileError(f"{path}: truncated inside element records")
            value = struct.unpack_from(fmt[code], data, offset)[0]
            offset += width
            if p[0] == "scalar":
                out[p[1]].append(value)
                continue
            icode = PLY_TYPES[p[3]]
            iw = np.dtype(icode).itemsize
            if value < 0 or offset + value * iw > size:
                raise MeshFileError(f"{path}: corrupt list length {value} in element records")
            out[p[1]].append(np.frombuffer(data, dtype=endian + icode, count=value, offset=offset))
            offset += value * iw
    return {k: (np.asarray(v) if props[j][0] == "scalar" else v)
            for j, (k, v) in enumerate(out.items())}, offset


def _read_ascii_element(path, tokens, pos, count, props):
    """One element's records from whitespace tokens: ``({name: values}, new position)``."""
    def num(chunk, kind):
        try:
            a = np.asarray(chunk).astype(np.float64)
        except ValueError:
            raise MeshFileError(f"{path}: corrupt ASCII PLY (a value that is not a number)") from None
        if kind != "f" and np.any(a != np.round(a)):
            raise MeshFileError(f"{path}: corrupt ASCII PLY (a fraction where an integer belongs)")
        if kind != "f" and np.any(np.abs(a) >= 2.0 ** 53):   # no exact int64 for it: say so
            big = next(t for t, x in zip(chunk, a) if abs(x) >= 2.0 ** 53)
            raise MeshFileError(f"{path}: corrupt ASCII PLY (the integer "
                                f"{big.decode('ascii', 'replace')} is out of range for a count "
                                "or an index)")
        return a

    if all(p[0] == "scalar" for p in props):
        k = len(props) * count
        if pos + k > len(tokens):
            raise MeshFileError(f"{path}: truncated ({count} records declared, fewer values left)")
        a = num(tokens[pos:pos + k], "f").reshape(count, len(props))
        return {p[1]: a[:, i] for i, p in enumerate(props)}, pos + k
    if len(props) == 1 and count and pos < len(tokens):      # faces only: equal lengths?
        try:
            c0 = int(tokens[pos])
        except ValueError:
            c0 = -1
        k = (c0 + 1) * count
        if 0 <= c0 <= 1024 and pos + k <= len(tokens):
            a = num(tokens[pos:pos + k], "i").reshape(count, c0 + 1)
            if np.all(a[:, 0] == c0):
                return {props[0][1]: a[:, 1:].astype(np.int64)}, pos + k
    out = {p[1]: [] for p in props}
    for _ in range(count):
        for p in props:
            if pos >= len(tokens):
                raise MeshFileError(f"{path}: truncated ({count} records declared, fewer values left)")
            value = num(tokens[pos:pos + 1], "i" if p[0] == "list" else PLY_TYPES[p[2]][0])[0]
            pos += 1
            if p[0] == "scalar":
                out[p[1]].append(value)
                continue
            n = int(value)
            if n < 0 or pos + n > len(tokens):
                raise MeshFileError(f"{path}: corrupt list length {n} in ASCII PLY")
            out[p[1]].append(num(tokens[pos:pos + n], "i"))
            pos += n
    return {k: (np.asarray(v) if props[j][0] == "scalar" else v)
            for j, (k, v) in enumerate(out.items())}, pos


def triangulate(path, faces, n_vertices):
    """``(m, 3)`` int64 triangles from a list of index arrays, or an ``(f, c)`` array.

    Every index must lie in ``[0, n_vertices)`` and every face have at least 3 indices; faces
    with ``c > 3`` indices become ``c - 2`` fan triangles. Returns ``(triangles, n_polygons)``.

    Parameters
    ----------
    path : str or os.PathLike
        The file the faces come from, named in the messages.
    faces : sequence of (c_i,) array_like of int, or (f, c) ndarray of int
        One index list per face.
    n_vertices : int

    Returns
    -------
    triangles : (m, 3) int64
        ``(0, 3)`` when there are no faces.
    n_polygons : int
        How many faces had more than 3 indices.

    Raises
    ------
    MeshFileError
        A face with fewer than 3 indices, or an index outside ``[0, n_vertices)``.
    """
    if isinstance(faces, np.ndarray) and faces.ndim == 2:
        lengths = np.full(faces.shape[0], faces.shape[1])
        flat = faces.astype(np.int64).reshape(-1)
    else:
        lengths = np.array([len(f) for f in faces], dtype=np.int64)
        flat = (np.concatenate([np.asarray(f, dtype=np.int64) for f in faces])
                if len(faces) else np.zeros(0, np.int64))
    if lengths.size and lengths.min() < 3:
        i = int(np.argmin(lengths))
        raise MeshFileError(f"{path}: face {i} has {int(lengths[i])} indices (a face needs 3 or more)")
    bad = np.flatnonzero((flat < 0) | (flat >= n_vertices))
    if bad.size:
        face_of = np.searchsorted(np.cumsum(lengths), bad, side="right")
        raise MeshFileError(f"{path}: {bad.size} face indices outside [0, {n_vertices}) vertices; "
                            f"first in face {int(face_of[0])}: {int(flat[bad[0]])}")
    if lengths.size == 0:
        return np.zeros((0, 3), np.int64), 0
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    if np.all(lengths == 3):
        return flat.reshape(-1, 3), 0
    ntri = lengths - 2
    owner = np.repeat(np.arange(lengths.size), ntri)
    j = np.arange(owner.size) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    base = starts[owner]
    tri = np.column_stack([flat[base], flat[base + 1 + j], flat[base + 2 + j]])
    return tri, int(np.count_nonzero(lengths > 3))


def _colors(path, values: dict, types: dict):
    for names in _COLOR_NAMES:
        if all(n in values for n in names):
            cols = []
            for n in names:
                code = PLY_TYPES[types[n]]
                a = np.asarray(values[n], dtype=np.float64)
                if code[0] in "iu":
                    a = a / float(np.iinfo(np.dtype(code)).max)
                cols.append(a)
            return np.column_stack(cols), types[names[0]]
    return None, None


def read_ply(path) -> dict:
    """Vertices, triangles and colours of a PLY file (see the module notes).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict
        ``vertices`` ``(n, 3)`` float64, ``triangles`` ``(m, 3)`` int64 (``(0, 3)`` for a point
        cloud), ``colors`` ``(n, 3)`` float64 or None, ``color_type`` (the stored type),
        ``polygons`` (faces with more than 3 indices, triangulated).

    Raises
    ------
    MeshFileError
        A bad header (:func:`ply_header`), truncated or corrupt data, no vertex element, vertices
        without ``x``, ``y`` or ``z``, faces without an index list, bad colours or face indices.
    """
    path = Path(path)
    info = ply_header(path)
    data = path.read_bytes()
    offset = info["_header_len"]
    fmt = info["_format"]
    tokens = data[offset:].split() if fmt == "ascii" else None
    pos = 0
    endian = "<" if fmt == "binary_little_endian" else ">"
    got = {}
    for name, count, props in info["_elements"]:
        if fmt == "ascii":
            values, pos = _read_ascii_element(path, tokens, pos, count, props)
        else:
            values, offset = _read_binary_element(path, data, offset, count, props, endian)
        if name not in got:
            got[name] = (values, {p[1]: p[2] for p in props if p[0] == "scalar"}, props)
    if "vertex" not in got:
        raise MeshFileError(f"{path}: PLY file has no vertex element")
    values, types, _ = got["vertex"]
    if not all(a in values for a in "xyz"):
        raise MeshFileError(f"{path}: PLY vertices lack x, y or z")
    vertices = np.column_stack([np.asarray(values[a], dtype=np.float64) for a in "xyz"])
    colors, ctype = _colors(path, values, types)
    triangles, polygons = np.zeros((0, 3), np.int64), 0
    if "face" in got:
        fvalues, _, fprops = got["face"]
        lists = [p[1] for p in fprops if p[0] == "list"]
        key = next((k for k in _FACE_LISTS if k in lists), lists[0] if lists else None)
        if key is None:
            raise MeshFileError(f"{path}: PLY faces have no index list")
        triangles, polygons = triangulate(path, fvalues[key], vertices.shape[0])
    return {"vertices": vertices, "triangles": triangles, "colors": colors, "color_type": ctype,
            "polygons": polygons}


# --------------------------------------------------------------------------- OFF
def read_off(path) -> dict:
    """Vertices, triangles and colours of an ASCII OFF / COFF / NOFF file (keys as
    :func:`read_ply`).

    Colour components that are all integers are read as 0-255, otherwise as floats in [0, 1]
    (as the format says).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict
        ``vertices`` ``(n, 3)`` float64, ``triangles`` ``(m, 3)`` int64, ``colors`` ``(n, 3)``
        float64 in ``[0, 1]`` or None, ``color_type`` (``"uchar"``, ``"float"`` or None),
        ``polygons`` (faces with more than 3 indices, triangulated).

    Raises
    ------
    MeshFileError
        An empty file, no ``OFF`` keyword, 4-D or binary OFF, a corrupt or truncated header,
        vertex, colour or face line, or a face index outside the vertices.
    """
    path = Path(path)
    raw = path.read_bytes()
    lines = []
    for ln in raw.split(b"\n"):
        ln = ln.split(b"#", 1)[0].strip()
        if ln:
            lines.append(ln)
    if not lines:
        raise MeshFileError(f"{path}: empty OFF file")
    first = lines[0].split()
    kw = first[0].decode("ascii", "replace")
    if not kw.upper().endswith("OFF"):
        raise MeshFileError(f"{path}: not an OFF file (first word {kw[:20]!r})")
    prefix = kw[:-3].upper()
    if "4" in prefix:
        raise MeshFileError(f"{path}: 4-D OFF is not supported")
    if b"BINARY" in lines[0].upper():
        raise MeshFileError(f"{path}: binary OFF is not supported (convert it to ASCII or PLY)")
    counts = first[1:]
    body = 1
    if len(counts) < 2:
        if len(lines) < 2:
            raise MeshFileError(f"{path}: corrupt OFF header (no vertex and face counts)")
        counts, body = lines[1].split(), 2
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (IndexError, ValueError):
        raise MeshFileError(f"{path}: corrupt OFF header (expected vertex and face counts)") from None
    if nv < 0 or nf < 0 or body + nv + nf > len(lines):
        raise MeshFileError(f"{path}: truncated or corrupt (header declares {nv} vertices and "
                            f"{nf} faces, the file has {len(lines) - body} data lines)")
    vlines = lines[body:body + nv]
    try:
        rows = [np.asarray(ln.split()).astype(np.float64) for ln in vlines]  # none is empty
        if any(r.size < 3 for r in rows):
            raise ValueError
    except ValueError:
        raise MeshFileError(f"{path}: corrupt OFF vertex line (fewer than 3 numbers, or not numbers)") from None
    vertices = np.array([r[:3] for r in rows]) if rows else np.zeros((0, 3))
    colors, ctype = None, None
    if "C" in prefix:
        at = 3 + (3 if "N" in prefix else 0)
        tok = [ln.split()[at:at + 3] for ln in vlines]
        if any(len(t) < 3 for t in tok):
            raise MeshFileError(f"{path}: COFF vertex line without its three colour values")
        colors = np.array([r[at:at + 3] for r in rows])
        integral = all(b"." not in x and b"e" not in x.lower() for t in tok for x in t)
        ctype = "uchar" if integral else "float"
        if integral:
            colors = colors / 255.0
    faces = []
    for ln in lines[body + nv:body + nv + nf]:
        parts = ln.split()
        try:
            n = int(parts[0])
            if n < 0 or len(parts) < 1 + n:
                raise ValueError
            faces.append(np.asarray(parts[1:1 + n]).astype(np.int64))
        except (ValueError, IndexError, OverflowError):
            raise MeshFileError(f"{path}: corrupt OFF face line {ln[:60].decode('ascii', 'replace')!r}") from None
    triangles, polygons = triangulate(path, faces, nv)
    return {"vertices": vertices, "triangles": triangles, "colors": colors, "color_type": ctype,
            "polygons": polygons}
