"""The input formats: one table, one entry per file format.

Each :class:`InputFormat` names its suffixes, says whether its files hold triangle meshes,
point clouds or either (a PLY whose header declares no faces is a point cloud), and names its
readers (:mod:`~o3d_schrodinger.io.meshfile`, :mod:`~o3d_schrodinger.io.pointfile`). The door
(:func:`~o3d_schrodinger.io.read.read_input`: what a file is and how it is read), the folders of
``evaluate`` and ``index`` (:func:`input_suffixes`) and the command line's help read this
table, so every command takes every format, and a new format is its reader in a module and one
entry in :data:`FORMATS`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from o3d_schrodinger.errors import MeshFileError
from o3d_schrodinger.io import meshfile, pointfile

__all__ = ["InputFormat", "FORMATS", "format_of", "input_suffixes", "format_names", "holds_points",
           "read_mesh", "read_mesh_file", "read_mesh_arrays", "read_point_cloud_file"]


@dataclass(frozen=True)
class InputFormat:
    """One file format of :data:`FORMATS`.

    Attributes
    ----------
    name : str
    suffixes : tuple of str
        Lower-case, with the dot; a file's suffix is compared in any case.
    holds : {"mesh", "cloud", "mesh or cloud"}
        What its files hold.
    read_mesh : callable or None
        ``path -> (vertices, triangles, colors)`` arrays, or an ``open3d.geometry.TriangleMesh``.
    read_points : callable or None
        ``path -> open3d.geometry.PointCloud``.
    is_cloud : callable or None
        For ``"mesh or cloud"``: ``path -> bool``, whether this file holds a point cloud.
    native : bool
        Read by our own reader into arrays (Open3D is not imported).
    """

    name: str
    suffixes: tuple
    holds: str
    read_mesh: Callable | None = None
    read_points: Callable | None = None
    is_cloud: Callable | None = None
    native: bool = False

    def holds_points(self, path) -> bool:
        """Whether the file ``path`` of this format holds a point cloud."""
        if self.holds == "mesh or cloud":
            if self.is_cloud is None:
                raise TypeError(f"format {self.name} holds a mesh or a cloud: it needs is_cloud")
            return bool(self.is_cloud(path))
        return self.holds == "cloud"


#: Every input format, in the order the help lists them.
FORMATS: tuple[InputFormat, ...] = (
    InputFormat("PLY", (".ply",), "mesh or cloud", meshfile.read_ply_mesh,
                pointfile.read_ply_points, pointfile.ply_holds_points, native=True),
    InputFormat("OBJ", (".obj",), "mesh", meshfile.read_obj),
    InputFormat("OFF", (".off",), "mesh", meshfile.read_off_mesh, native=True),
    InputFormat("STL", (".stl",), "mesh", meshfile.read_stl),
    InputFormat("glTF", (".gltf", ".glb"), "mesh", meshfile.read_gltf),
    InputFormat("PCD", (".pcd",), "cloud", read_points=pointfile.read_pcd),
    InputFormat("XYZ", (".xyz", ".xyzn", ".xyzrgb"), "cloud", read_points=pointfile.read_xyz),
    InputFormat("PTS", (".pts",), "cloud", read_points=pointfile.read_pts),
)
#: A suffix no entry names: a mesh, if Open3D reads it.
_OTHER = InputFormat("other", (), "mesh", meshfile.read_with_open3d)
_BY_SUFFIX = {suffix: fmt for fmt in FORMATS for suffix in fmt.suffixes}


def format_of(path) -> InputFormat:
    """The format of the file ``path`` by its suffix (any case); a suffix no entry names is a
    mesh file Open3D may read.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    InputFormat
    """
    return _BY_SUFFIX.get(Path(os.fspath(path)).suffix.lower(), _OTHER)


def input_suffixes() -> tuple:
    """Every suffix of :data:`FORMATS`, in its order (``(".ply", ".obj", ...)``)."""
    return tuple(_BY_SUFFIX)


def format_names() -> str:
    """``"PLY, OBJ, OFF, ..."``: the formats' names, for help texts."""
    return ", ".join(fmt.name for fmt in FORMATS)


def holds_points(path) -> bool:
    """Whether the file ``path`` holds a point cloud (its format's rule).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    bool
    """
    return format_of(path).holds_points(path)


def read_mesh(path):
    """A mesh file read by its format's reader: arrays for a native reader, else an
    ``open3d.geometry.TriangleMesh``; :class:`MeshFileError` naming the file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    tuple or open3d.geometry.TriangleMesh
        ``(vertices, triangles, colors)`` of a native reader, else Open3D's mesh.
    """
    fmt = format_of(path)
    if fmt.read_mesh is None:
        raise MeshFileError(f"{os.fspath(path)}: a {fmt.name} file holds points, not a mesh")
    return fmt.read_mesh(path)


def read_mesh_file(path):
    """Read a mesh file into an ``open3d.geometry.TriangleMesh``, checking it first.

    Parameters
    ----------
    path : str or os.PathLike
        A PLY, OFF, OBJ, STL, glTF/GLB or other Open3D-readable mesh file.

    Returns
    -------
    open3d.geometry.TriangleMesh

    Raises
    ------
    MeshFileError
        Naming the file: missing, empty, unreadable, truncated, an index outside the vertices,
        no triangles, colours on only some OBJ vertices, or a reader crash (glTF/GLB).

    Notes
    -----
    PLY/OFF polygons (quads and larger) are triangulated as fans with one
    :class:`~o3d_schrodinger.errors.RepairWarning`; so are OBJ polygons when the OBJ has no
    texture (with a texture, a polygon OBJ is refused with the hint to triangulate it).
    """
    mesh = read_mesh(path)
    return meshfile.mesh_from_arrays(*mesh) if isinstance(mesh, tuple) else mesh


def read_mesh_arrays(path) -> tuple:
    """Read a mesh file of a native format (PLY, OFF) into arrays with our own reader (Open3D is
    not imported).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    vertices : (n, 3) float64
    triangles : (m, 3) int
    colors : (n, 3) float64 in [0, 1], or None

    Raises
    ------
    MeshFileError
        As :func:`read_mesh_file`.
    ValueError
        A format our own reader does not read.
    """
    fmt = format_of(path)
    if not fmt.native or fmt.read_mesh is None:
        native = ", ".join(s for f in FORMATS if f.native for s in f.suffixes)
        raise ValueError(f"{os.fspath(path)}: read_mesh_arrays reads {native} files")
    return fmt.read_mesh(path)


def read_point_cloud_file(path):
    """Read a point-cloud file by its format's reader; :class:`MeshFileError` naming the file
    when it is missing, empty, unreadable, holds no points or fewer than its header declares.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.PointCloud
        The points, with their colours when the file has them.

    Raises
    ------
    MeshFileError
        As above, and for a header that declares more points than the file can hold.
    """
    read = format_of(path).read_points or pointfile.read_points_with_open3d
    return read(path)
