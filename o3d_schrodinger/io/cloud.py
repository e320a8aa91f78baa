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

from o3d_schrodinger.errors import InvalidMeshError, MeshFileError, RepairWarning, user_stacklevel
from o3d_schrodinger.io.formats import holds_points, read_point_cloud_file
from o3d_schrodinger.io.mesh import (MIN_COMPONENT, InputRecord, check_colors, components_to_keep,
                                     merge_duplicate_points, rescale_extreme)

__all__ = ["is_point_cloud", "as_points", "input_normals", "Points"]

log = logging.getLogger(__name__)
#: Stray points: two points are in one group when a chain of near neighbours (each among the
#: other's :data:`STRAY_NEIGHBORS` nearest) joins them with no step longer than
#: :data:`STRAY_GAP` times the median distance of a point to its :data:`STRAY_NEIGHBORS`-th
#: neighbour (about 1.7 sample spacings). A group under ``min_component`` of the points is a
#: floating fragment (a scanner's stray point), dropped with one repair warning as a mesh's is,
#: before any neighbourhood, normal or operator is built across the gap.
STRAY_NEIGHBORS = 8
STRAY_GAP = 20.0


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
              keep_largest: bool = False, min_component: float = MIN_COMPONENT,
              warn: bool = True) -> InputRecord:
    """A checked point cloud as a :class:`~o3d_schrodinger.io.record.InputRecord` of kind ``"cloud"``.

    Errors (``ValueError`` subclasses): wrong shapes, NaN/inf points, bad colours, fewer points
    than ``neighbors + 1`` or ``min_points``. Repairs (one :class:`RepairWarning` each): exact
    duplicate points merged, colours averaged
    (:func:`~o3d_schrodinger.io.mesh.merge_duplicate_points`); stray points (groups far from the
    rest, :data:`STRAY_GAP`) under ``min_component`` of the points dropped as floating fragments
    (all but the largest group with ``keep_largest``); a cloud whose extent lies outside
    :data:`~o3d_schrodinger.io.mesh.SCALE_LIMITS` rescaled to unit size, as a mesh is.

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
    keep_largest : bool
        Keep only the largest group of points (groups: :data:`STRAY_GAP`).
    min_component : float
        Drop groups of points under this fraction of the points (stray points far from the
        rest); 0 keeps them, and then a group too small to have ``K`` neighbours of its own is
        an error (its neighbourhoods would reach across the gap).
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
    need = max(int(min_points), int(neighbors) + 1 if neighbors is not None else 0)
    why = f"{neighbors} neighbours each, k + 2 for k eigenpairs" if neighbors is not None \
        else "k + 2 for k eigenpairs"
    if n0 == 0:  # before the colours: an empty cloud has no colours either
        raise InvalidMeshError(f"{tag}point cloud has 0 distinct points (it is empty), at least "
                               f"{need} are needed ({why})")
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if bad.size:
        raise InvalidMeshError(f"{tag}{bad.size} points have NaN or infinite coordinates; first "
                               f"indices: {bad[:5].tolist()}")
    c = check_colors(colors, n0, tag, need_colors)
    repairs = []
    p, c, inverse, merged = merge_duplicate_points(p, c)
    if merged:
        repairs.append(f"merged {merged} duplicated points (colours averaged)")
    keep, line = _stray_points(p, keep_largest=keep_largest, min_component=min_component,
                               neighbors=need - 1, tag=tag)
    if keep is not None:
        new_index = np.full(p.shape[0], -1, dtype=np.int64)
        new_index[keep] = np.arange(keep.size)
        p, c = p[keep], (None if c is None else c[keep])
        inverse = np.where(inverse >= 0, new_index[inverse], -1)
        repairs.append(line)
    p = rescale_extreme(p, repairs, what="point cloud")
    if p.shape[0] < need:
        raise InvalidMeshError(f"{tag}point cloud has {p.shape[0]} distinct points, at least {need} "
                               f"are needed ({why})")
    for line in repairs:
        log.info("%s%s", tag, line)
        if warn:
            warnings.warn(f"{tag}{line}", RepairWarning, stacklevel=user_stacklevel())
    vertex_map = np.full(p.shape[0], -1, dtype=np.int64)
    kept = np.flatnonzero(inverse >= 0)[::-1]
    vertex_map[inverse[kept]] = kept                 # the first input point of each kept one
    normals = given[vertex_map] if given is not None and len(given) == n0 else None
    return InputRecord(vertices=p, triangles=np.zeros((0, 3), dtype=np.int32), colors=c,
                    vertex_map=vertex_map, n_input_vertices=n0, repairs=tuple(repairs),
                    source=source, components=1, inverse=inverse, kind="cloud", normals=normals,
                    checked=True)


def _stray_points(p, *, keep_largest: bool, min_component: float, neighbors: int, tag: str):
    """``(indices kept, repair line)`` when groups of stray points are dropped (see
    :data:`STRAY_GAP`), else ``(None, None)``; an error when a group too small for ``neighbors``
    neighbours of its own is kept (``min_component=0``)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = p.shape[0]
    if n < 3:
        return None, None
    # centred and scaled by the median spread, so that the squared distances of the bulk neither
    # over- nor underflow whatever the coordinates (a stray point at 1e245 is at inf: cut off)
    centre = np.median(p, axis=0)
    spread = float(np.max(np.median(np.abs(p - centre), axis=0)))
    q = (p - centre) / spread if spread > 0 and np.isfinite(spread) else p - centre
    k = min(STRAY_NEIGHBORS, n - 1)
    with np.errstate(over="ignore", invalid="ignore"):
        dist, idx = cKDTree(q).query(q, k=k + 1)
    dist, idx = np.asarray(dist)[:, 1:], np.asarray(idx)[:, 1:]
    reach = STRAY_GAP * float(np.median(dist[:, -1]))
    near = np.isfinite(dist) & (dist <= reach) & (idx < n)
    rows = np.repeat(np.arange(n), k)[near.reshape(-1)]
    graph = coo_matrix((np.ones(rows.size), (rows, idx[near])), shape=(n, n))
    count, labels = connected_components(graph, directed=False)
    if count == 1:
        return None, None
    sizes = np.bincount(labels, minlength=count).astype(np.float64)
    keep_group = components_to_keep(sizes, keep_largest=keep_largest, min_component=min_component)
    if not keep_group.all():
        # a group the near-neighbour chains missed but that lies within reach of the groups
        # kept (a dense patch beside the surface) is no stray: only groups beyond reach go
        bulk = cKDTree(q[keep_group[labels]])
        for g in np.flatnonzero(~keep_group):
            mine = q[labels == g]
            with np.errstate(over="ignore", invalid="ignore"):
                if np.min(bulk.query(mine, k=1, distance_upper_bound=reach)[0]) <= reach:
                    keep_group[g] = True
    if keep_group.all():
        small = np.flatnonzero(sizes < neighbors + 1)
        if small.size:
            m = int(sizes[small].sum())
            raise InvalidMeshError(
                f"{tag}{m} point(s) lie in {small.size} group(s) of fewer than {neighbors + 1} "
                f"points far from the rest (gaps over {STRAY_GAP:g} neighbour spacings): their "
                f"{neighbors} neighbours would reach across the gap; min_component > 0 (default "
                f"{MIN_COMPONENT:g}) drops them as floating fragments, or remove them")
        return None, None
    keep = np.flatnonzero(keep_group[labels])
    dropped = ~keep_group[labels]
    # how far the nearest dropped point lies from the kept ones (in the input's units)
    tree = cKDTree(q[keep])          # the largest coordinate difference: it cannot overflow
    gap = float(np.min(tree.query(q[dropped], k=1, p=np.inf)[0]))
    gap *= spread if spread > 0 and np.isfinite(spread) else 1.0
    groups, m = int((~keep_group).sum()), int(dropped.sum())
    if keep_largest:
        line = (f"kept the largest of {count} groups of points separated by gaps over "
                f"{STRAY_GAP:g} neighbour spacings ({keep.size} of {n} points)")
    else:
        what = (f"{m} stray point" if m == 1 else f"{m} stray points") + \
            ("" if groups == 1 else f" in {groups} groups")
        line = (f"dropped {what} far from the rest (floating fragments: each group under "
                f"{100 * min_component:g} % of the points, the nearest about {gap:.2g} away)")
    return keep, line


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
