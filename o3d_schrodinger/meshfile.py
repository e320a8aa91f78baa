"""Mesh files: read with Open3D, but only after checking the file against its own header.

Open3D reads a binary PLY cut in half without complaint, prints its warnings on the C-level
stderr and accepts counts that would exhaust memory; this module checks size against the
declared element counts (PLY, OFF), captures the native output, and raises
:class:`~o3d_schrodinger.errors.MeshFileError` naming the file.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import sys
import tempfile
from pathlib import Path

from .errors import MeshFileError

__all__ = ["read_mesh_file", "native_output_captured"]

log = logging.getLogger(__name__)


def read_mesh_file(path) -> "object":
    """Read a mesh file with Open3D, checking that what comes back is a real mesh.

    Raises :class:`MeshFileError` naming the file when it is missing, empty, unreadable,
    truncated (fewer elements than its PLY header declares) or holds no triangles.
    """
    import open3d as o3d

    p = Path(os.fspath(path))
    if not p.is_file():
        raise MeshFileError(f"{p}: no such file")
    size = p.stat().st_size
    if size == 0:
        raise MeshFileError(f"{p}: file is empty")
    declared = _ply_declared_counts(p) if p.suffix.lower() == ".ply" else None
    if declared is not None:
        _check_ply_size(p, size, declared)
    elif p.suffix.lower() == ".off":
        _check_off_size(p, size)
    with native_output_captured() as native:
        try:
            mesh = o3d.io.read_triangle_mesh(str(p))
        except Exception as exc:  # Open3D raises RuntimeError for unknown formats
            raise MeshFileError(f"{p}: cannot be read as a mesh ({exc})") from exc
    reader_said = _first_line(native.text)
    if len(mesh.vertices) == 0 or len(mesh.triangles) == 0:
        raise MeshFileError(f"{p}: not a triangle mesh, or unreadable (Open3D read "
                            f"{len(mesh.vertices)} vertices and {len(mesh.triangles)} triangles"
                            + (f"; reader: {reader_said}" if reader_said else "") + ")")
    if declared is not None:
        nv, nf = declared.get("vertex"), declared.get("face")
        if (nv is not None and len(mesh.vertices) != nv) or (nf is not None and len(mesh.triangles) != nf):
            raise MeshFileError(f"{p}: truncated or corrupt (header declares {nv} vertices and {nf} "
                                f"faces, file holds {len(mesh.vertices)} and {len(mesh.triangles)})")
    return mesh


_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
              "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
              "double": 8, "float64": 8}


def _ply_declared_counts(path: Path):
    """Element counts and layout from a PLY header; None when the header is not PLY."""
    with open(path, "rb") as fh:
        head = fh.read(65536)
    if not head.startswith(b"ply"):
        raise MeshFileError(f"{path}: not a PLY file (no 'ply' magic)")
    end = head.find(b"end_header")
    if end < 0:
        raise MeshFileError(f"{path}: truncated or corrupt PLY header (no end_header)")
    header_len = head.find(b"\n", end) + 1
    info = {"_header_len": header_len, "_elements": []}
    for line in head[:end].decode("ascii", "replace").splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "format":
            info["_format"] = parts[1] if len(parts) > 1 else "?"
        elif parts[0] == "element" and len(parts) >= 3:
            try:
                count = int(parts[2])
            except ValueError:
                raise MeshFileError(f"{path}: corrupt PLY header line {line!r}") from None
            if count < 0:
                raise MeshFileError(f"{path}: corrupt PLY header line {line!r}")
            info[parts[1]] = count
            info["_elements"].append([parts[1], count, []])
        elif parts[0] == "property" and info["_elements"]:
            info["_elements"][-1][2].append(parts[1:])
    return info


class _Captured:
    text = ""


@contextlib.contextmanager
def native_output_captured(*, open3d: bool = True):
    """Silence the C-level stderr (RPly, OpenCL compilers print there) and, with ``open3d``,
    Open3D's logger inside the block.

    What was written is kept in ``.text`` of the yielded object (and logged at debug level), so
    a bad file gives one clear error instead of native chatter.
    """
    got = _Captured()
    if open3d:
        import open3d as o3d

        quiet = o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error)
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


def _check_off_size(path: Path, size: int) -> None:
    """An OFF header must not declare more elements than the file can hold (hostile counts
    would make the reader allocate gigabytes): a vertex line takes at least 6 bytes, a face 8."""
    with open(path, "rb") as fh:
        head = fh.read(4096).decode("ascii", "replace")
    tokens = [tok for line in head.splitlines() for tok in line.split("#", 1)[0].split()]
    if not tokens or not tokens[0].upper().endswith("OFF"):
        return  # not our business: Open3D reports a bad OFF file itself
    try:
        nv, nf = int(tokens[1]), int(tokens[2])
    except (IndexError, ValueError):
        raise MeshFileError(f"{path}: corrupt OFF header (expected vertex and face counts after "
                            f"{tokens[0]!r})") from None
    if nv < 0 or nf < 0:
        raise MeshFileError(f"{path}: corrupt OFF header (negative counts {nv}, {nf})")
    if 6 * nv + 8 * nf > size:
        raise MeshFileError(f"{path}: truncated or corrupt ({size} bytes cannot hold the {nv} "
                            f"vertices and {nf} faces its header declares)")


def _check_ply_size(path: Path, size: int, info: dict) -> None:
    """The file must be long enough for the element counts its header declares: exactly so for
    binary PLY with fixed-size records and triangle faces, at least 2 bytes a value for ASCII."""
    if not info.get("_format", "").startswith("binary"):
        need = info["_header_len"] + sum(2 * max(len(props), 1) * count
                                         for _, count, props in info["_elements"])
        if size < need:
            raise MeshFileError(f"{path}: truncated or corrupt ({size} bytes cannot hold the "
                                "elements its ASCII header declares)")
        return
    need = info["_header_len"]
    for name, count, props in info["_elements"]:
        rec = 0
        for prop in props:
            if prop[0] == "list":
                if len(prop) < 3 or prop[1] not in _PLY_SIZES or prop[2] not in _PLY_SIZES:
                    return
                rec += _PLY_SIZES[prop[1]] + 3 * _PLY_SIZES[prop[2]]  # assume triangles
            elif prop[0] in _PLY_SIZES:
                rec += _PLY_SIZES[prop[0]]
            else:
                return
        need += rec * count
    if size < need:
        raise MeshFileError(f"{path}: truncated ({size} bytes, its header needs at least {need})")


