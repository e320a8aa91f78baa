"""Point clouds at the door: files and Open3D clouds read, checked and repaired into a record.

:func:`as_points` turns a point cloud (a file of points, a legacy or tensor Open3D
``PointCloud``, or ``(points[, colors])`` arrays) into the one input record every stage below
reads, a :class:`~o3d_schrodinger.io.record.InputRecord` of kind ``"cloud"`` (no triangles), with
its colours, the input's normals (when it has them), the vertex map and the repairs made.
:func:`is_point_cloud` tells a cloud from a mesh; :class:`Points` wraps a cloud with the options
of its discretisation (``describe(Points(cloud, neighbors=8))``). The operator built on the
record is :mod:`~o3d_schrodinger.discretization.pointcloud`'s.
"""

from __future__ import annotations

import logging
import os
import warnings
from dataclasses import dataclass

import numpy as np

from o3d_schrodinger.errors import InvalidMeshError, MeshFileError, RepairWarning
from o3d_schrodinger.io.formats import holds_points, read_point_cloud_file
from o3d_schrodinger.io.mesh import InputRecord, check_colors, merge_duplicate_points

__all__ = ["is_point_cloud", "as_points", "input_normals", "Points"]

log = logging.getLogger(__name__)


def is_point_cloud(obj) -> bool:
    """True for an ``open3d.geometry.PointCloud`` or a file that holds points and no faces.

    Parameters
    ----------
    obj : str, os.PathLike or object
        A file name (of a point-cloud format, or a PLY whose header declares vertices and no
        faces: :func:`~o3d_schrodinger.io.formats.holds_points`), a legacy
        ``open3d.geometry.PointCloud`` or a tensor ``open3d.t.geometry.PointCloud``.

    Returns
    -------
    bool
        False for anything else, an unreadable PLY header included.
    """
    if isinstance(obj, (str, os.PathLike)):
        return holds_points(obj)
    try:
        import open3d as o3d
    except ImportError:  # pragma: no cover - open3d is a dependency
        return False
    from o3d_schrodinger.io.o3d_tensor import is_tensor_point_cloud

    return isinstance(obj, o3d.geometry.PointCloud) or is_tensor_point_cloud(obj)


def as_points(obj, *, need_colors: bool = False, min_points: int = 3, neighbors: int | None = None,
              warn: bool = True) -> InputRecord:
    """A checked point cloud as a :class:`~o3d_schrodinger.io.record.InputRecord` of kind ``"cloud"``.

    Errors (``ValueError`` subclasses): wrong shapes, NaN/inf points, bad colours, fewer points
    than ``neighbors + 1`` or ``min_points``. Repair (one :class:`RepairWarning`): exact duplicate
    points merged, colours averaged
    (:func:`~o3d_schrodinger.io.mesh.merge_duplicate_points`).

    Parameters
    ----------
    obj : open3d.geometry.PointCloud, open3d.t.geometry.PointCloud, path or (points[, colors])
        ``points`` ``(n, 3)``, ``colors`` ``(n, 3)`` in ``[0, 1]``.
    need_colors : bool
    min_points : int
        Fewest distinct points.
    neighbors : int, optional
        ``K`` of the discretisation that will be built: at least ``K + 1`` distinct points are
        needed.
    warn : bool
        Issue the repair warnings (they are logged either way).

    Returns
    -------
    InputRecord
        ``p`` distinct points: ``vertices`` ``(p, 3)``, ``triangles`` ``(0, 3)``, ``inverse``
        ``(n,)``, ``kind="cloud"``; ``normals`` ``(p, 3)`` when the input carries normals
        (an Open3D cloud's, or a non-PLY file's as Open3D reads it), else None.
    """
    source = "<array>"
    if isinstance(obj, (str, os.PathLike)):
        source = str(obj)
        obj = read_point_cloud_file(obj)
    import open3d as o3d

    from o3d_schrodinger.io.o3d_tensor import (class_path, is_tensor_point_cloud,
                                               tensor_point_arrays)

    given = input_normals(obj)
    if is_tensor_point_cloud(obj):                # Open3D's tensor API: same checks as arrays
        obj, source = tensor_point_arrays(obj), "<t.geometry.PointCloud>"
    if isinstance(obj, o3d.geometry.PointCloud):
        points = np.asarray(obj.points, dtype=np.float64).copy()
        colors = np.asarray(obj.colors, dtype=np.float64).copy() if obj.has_colors() else None
        source = "<PointCloud>" if source == "<array>" else source
    elif isinstance(obj, (tuple, list)) and len(obj) in (1, 2):
        points, colors = obj[0], (obj[1] if len(obj) == 2 else None)
    else:
        raise TypeError("expected an open3d.geometry.PointCloud, an open3d.t.geometry.PointCloud, "
                        f"a point-cloud file or a (points[, colors]) tuple, got {class_path(obj)}")
    tag = f"{source}: " if source != "<array>" else ""
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3 or not np.issubdtype(p.dtype, np.number) or p.dtype == bool:
        raise InvalidMeshError(f"{tag}points must be an (n, 3) array of float, got shape {p.shape} "
                               f"and dtype {p.dtype}")
    p = p.astype(np.float64, copy=True)
    n0 = p.shape[0]
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if bad.size:
        raise InvalidMeshError(f"{tag}{bad.size} points have NaN or infinite coordinates; first "
                               f"indices: {bad[:5].tolist()}")
    c = check_colors(colors, n0, tag, need_colors)
    repairs = []
    p, c, inverse, merged = merge_duplicate_points(p, c)
    if merged:
        repairs.append(f"merged {merged} duplicated points (colours averaged)")
    need = max(int(min_points), int(neighbors) + 1 if neighbors is not None else 0)
    if p.shape[0] < need:
        why = f"{neighbors} neighbours each, k + 2 for k eigenpairs" if neighbors is not None \
            else "k + 2 for k eigenpairs"
        raise InvalidMeshError(f"{tag}point cloud has {p.shape[0]} distinct points, at least {need} "
                               f"are needed ({why})")
    for line in repairs:
        log.info("%s%s", tag, line)
        if warn:
            warnings.warn(f"{tag}{line}", RepairWarning, stacklevel=3)
    vertex_map = np.full(p.shape[0], -1, dtype=np.int64)
    vertex_map[inverse[::-1]] = np.arange(n0)[::-1]
    normals = given[vertex_map] if given is not None and len(given) == n0 else None
    return InputRecord(vertices=p, triangles=np.zeros((0, 3), dtype=np.int32), colors=c,
                    vertex_map=vertex_map, n_input_vertices=n0, repairs=tuple(repairs),
                    source=source, components=1, inverse=inverse, kind="cloud", normals=normals,
                    checked=True)


def input_normals(obj):
    """The normals an input carries, or None: a legacy or tensor Open3D point cloud's, or those
    of a point-cloud file its format's reader gives (PLY files, read by our own reader, give
    none).

    Parameters
    ----------
    obj : open3d.geometry.PointCloud, open3d.t.geometry.PointCloud, path or tuple

    Returns
    -------
    (n, 3) float64 or None
        One row per input point (before duplicates are merged).
    """
    import open3d as o3d

    from o3d_schrodinger.io.o3d_tensor import is_tensor_point_cloud

    if isinstance(obj, (str, os.PathLike)):
        try:
            obj = read_point_cloud_file(obj)   # a PLY file, read by our own reader, gives none
        except (MeshFileError, OSError):  # the reader of the points reports bad files
            return None
    if is_tensor_point_cloud(obj):
        try:
            if "normals" not in obj.point:
                return None
            n = obj.point["normals"].cpu().numpy()
        except (AttributeError, RuntimeError, KeyError):
            return None
    elif isinstance(obj, o3d.geometry.PointCloud):
        if not obj.has_normals():
            return None
        n = np.asarray(obj.normals)
    else:
        return None
    n = np.asarray(n, dtype=np.float64)
    return n if n.ndim == 2 and n.shape[1] == 3 else None


@dataclass(frozen=True)
class Points:
    """A point cloud with the options of its discretisation, as an input of
    :func:`~o3d_schrodinger.describe`.

    ``describe(Points(cloud, neighbors=8), **options)`` describes ``cloud`` with ``K = 8``
    neighbours; ``describe(cloud)`` uses the default ``K``.

    Attributes
    ----------
    cloud : open3d.geometry.PointCloud, open3d.t.geometry.PointCloud, path or (points[, colors])
    neighbors : int, optional
        ``K`` (default :data:`~o3d_schrodinger.discretization.pointcloud.NEIGHBORS`, or
        :data:`~o3d_schrodinger.discretization.pointcloud.BELKIN_NEIGHBORS` for Belkin's
        operator).
    normals : {"auto", "input", "estimate", "off"}
        How normals shape the neighbourhoods
        (:func:`~o3d_schrodinger.discretization.pointcloud.point_discretization`).
    """

    cloud: object
    neighbors: int | None = None
    normals: str = "auto"
