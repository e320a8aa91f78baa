"""The door: any input of :func:`~o3d_schrodinger.describe` read, checked and repaired once.

:func:`read_input` is the one entry of stage 1. It tells a point cloud from a triangle mesh
(:func:`~o3d_schrodinger.io.cloud.is_point_cloud`), reads files (every mesh format through
:mod:`~o3d_schrodinger.io.meshfile`, point files through :mod:`~o3d_schrodinger.io.cloud`),
takes Open3D's legacy and tensor geometries and plain arrays, samples UV textures into vertex
colours, checks everything, makes and reports the repairs, and returns one
:class:`~o3d_schrodinger.io.record.InputRecord` record. The stages below read only that record.
"""

from __future__ import annotations

import os

from o3d_schrodinger.io.cloud import as_points, is_point_cloud
from o3d_schrodinger.io.mesh import MIN_COMPONENT, InputRecord, as_mesh, check_colors

__all__ = ["read_input", "ACCEPTED"]

#: What :func:`read_input` (and so ``describe``, ``laplacian``, ...) takes, for error messages.
ACCEPTED = ("an open3d.geometry.TriangleMesh or PointCloud, their open3d.t.geometry twins, a "
            "mesh or point-cloud file path, (vertices, triangles[, colors]) arrays, "
            "o3d_schrodinger.Points((points[, colors])) for a cloud's arrays, or an "
            "InputRecord")


def _known_type(obj) -> bool:
    """Whether ``obj`` is of a type :func:`read_input` reads (its values are checked later)."""
    if isinstance(obj, (str, os.PathLike, tuple, list, InputRecord)):
        return True
    cls = type(obj)
    return cls.__module__.split(".")[0] == "open3d" and cls.__name__ in ("TriangleMesh",
                                                                          "PointCloud")


def read_input(obj, *, need_colors: bool = False, min_vertices: int = 3,
               keep_largest: bool = False, min_component: float = MIN_COMPONENT,
               neighbors: int | None = None, kind: str | None = None,
               warn: bool = True) -> InputRecord:
    """The checked, repaired record of a mesh or point cloud.

    Parameters
    ----------
    obj : path, open3d geometry (legacy or tensor ``TriangleMesh`` / ``PointCloud``), tuple or InputRecord
        A mesh file or a point file (a PLY without faces is a cloud), ``(vertices, triangles[,
        colors])`` or ``(points[, colors])`` arrays, or a record (a mesh's is checked again
        with these options; a cloud's is returned as it is).
    need_colors : bool
        Refuse an input without colours.
    min_vertices : int
        Fewest vertices (points) after the repairs.
    keep_largest, min_component
        A mesh's connected components kept (:func:`~o3d_schrodinger.io.mesh.as_mesh`); a point
        cloud's groups of stray points far from the rest are dropped here
        (:func:`~o3d_schrodinger.io.cloud.as_points`), the components of its neighbour graph by
        its discretisation.
    neighbors : int, optional
        A point cloud's ``K``: at least ``K + 1`` distinct points are needed.
    kind : {"mesh", "cloud"}, optional
        What the input is; by default a point cloud when
        :func:`~o3d_schrodinger.io.cloud.is_point_cloud` says so (an Open3D cloud, a point
        file), else a mesh. ``(points, colors)`` arrays are a cloud only when asked
        (``kind="cloud"``, as :class:`~o3d_schrodinger.io.cloud.Points` does).
    warn : bool
        Issue the repair warnings (they are logged either way).

    Returns
    -------
    InputRecord
        ``kind`` ``"mesh"`` or ``"cloud"``.

    Raises
    ------
    TypeError, MeshFileError, InvalidMeshError, InvalidTextureError
        As :func:`~o3d_schrodinger.io.mesh.as_mesh` and :func:`~o3d_schrodinger.io.cloud.as_points`.
    """
    if kind not in (None, "mesh", "cloud"):
        raise ValueError(f"kind must be 'mesh', 'cloud' or None, got {kind!r}")
    if not _known_type(obj):
        from o3d_schrodinger.io.o3d_tensor import class_path

        raise TypeError(f"expected {ACCEPTED}; got {class_path(obj)}")
    if isinstance(obj, InputRecord) and obj.kind == "cloud":
        check_colors(obj.colors, obj.n, f"{obj.source}: ", need_colors)  # the same error
        return obj
    if kind == "cloud" or (kind is None and not isinstance(obj, InputRecord) and is_point_cloud(obj)):
        return as_points(obj, need_colors=need_colors, min_points=min_vertices,
                         neighbors=neighbors, keep_largest=keep_largest,
                         min_component=min_component, warn=warn)
    return as_mesh(obj, need_colors=need_colors, min_vertices=min_vertices,
                   keep_largest=keep_largest, min_component=min_component, warn=warn)
