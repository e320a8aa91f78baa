"""The Open3D edge: meshes (objects, files, arrays) -> checked, repaired arrays.

With ``meshfile.py`` (files), ``pointcloud.py`` and ``uvtexture.py`` this is the Open3D edge:
nothing downstream sees an Open3D object. The caller's mesh is never modified:
every repair happens on a copy, with one summary :class:`~o3d_schrodinger.errors.RepairWarning`
per repair and ``MeshData.vertex_map`` pointing each kept vertex back to the input.

Intensity rule
--------------
Vertex colours ``(r, g, b)`` in ``[0, 1]`` become the intensity ``I = 0.299 r + 0.587 g + 0.114 b``
(ITU-R BT.601 luma on the stored values, no gamma decoding), so ``I`` lies in ``[0, 1]``.
"""

from __future__ import annotations

import logging
import os
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from o3d_schrodinger.io.defects import mesh_defects
from o3d_schrodinger.io.checks import validate_arrays
from o3d_schrodinger.errors import InvalidMeshError, InvalidTextureError, RepairWarning
from o3d_schrodinger.io.meshfile import (NATIVE_SUFFIXES, native_output_captured, read_mesh_arrays,
                                         read_mesh_file)

__all__ = ["MeshData", "LUMA", "as_mesh", "check_mesh", "validate_arrays", "intensity_from_colors",
           "read_mesh_file", "native_output_captured", "connected_components", "check_colors",
           "merge_duplicate_points", "components_to_keep", "rescale_extreme"]

log = logging.getLogger(__name__)
LUMA = np.array([0.299, 0.587, 0.114])
#: A triangle is degenerate when its area is below this fraction of its longest edge squared.
DEGENERATE_RELATIVE_AREA = 1e-12


#: Connected components under this fraction of the total area count as floating fragments (a
#: scan's debris) and are dropped by default, with one repair warning.
MIN_COMPONENT = 0.05


@dataclass(frozen=True)
class MeshData:
    """The input record: a checked triangle mesh or point cloud as plain arrays.

    Made at the door (:func:`~o3d_schrodinger.io.read.read_input`, :func:`as_mesh`,
    :func:`~o3d_schrodinger.io.cloud.as_points`) and read by every stage below: no module under
    ``io`` reads a file, checks an Open3D type or repairs an input.

    Attributes
    ----------
    vertices : (n, 3) float64
    triangles : (m, 3) int32, every index in ``[0, n)``, no degenerate or repeated triangle.
    colors : (n, 3) float64 in [0, 1], or None
    vertex_map : (n,) int64
        Index in the caller's input of each vertex kept here.
    n_input_vertices : int
    repairs : tuple of str
        One line per repair made on the copy.
    source : str
        File name or a description of the input.
    components : int
        Connected components kept.
    inverse : (n_input_vertices,) int64, or None
        Index here of each input vertex (merged duplicates share one), -1 where a repair
        dropped it; None when ``vertex_map`` alone maps back (nothing merged or dropped).
    defects : dict of int, or None
        The accepted topological defects (:func:`~o3d_schrodinger.io.defects.mesh_defects`) of a
        triangle mesh; None for a point cloud.
    kind : {"mesh", "cloud"}
        A triangle mesh, or a point cloud (``triangles`` empty).
    normals : (n, 3) float64, or None
        A point cloud's own normals, one per point kept (None when the input has none).
    checked : bool
        Made by the checks (False for a record built by hand: :func:`as_mesh` checks it again).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    colors: np.ndarray | None
    vertex_map: np.ndarray
    n_input_vertices: int
    repairs: tuple = ()
    source: str = "<array>"
    components: int = 1
    inverse: np.ndarray | None = None
    defects: dict | None = None
    kind: str = "mesh"
    normals: np.ndarray | None = None
    checked: bool = field(default=False, repr=False, compare=False)

    @property
    def n(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def intensity(self) -> np.ndarray | None:
        return None if self.colors is None else intensity_from_colors(self.colors)

    def to_input(self, values, fill=np.nan):
        """Scatter a per-vertex array back onto the caller's vertices (``fill`` where dropped).

        Merged duplicates all receive the merged vertex's value."""
        values = np.asarray(values)
        out = np.full((self.n_input_vertices,) + values.shape[1:], fill, dtype=np.result_type(values, float))
        inverse = self.inverse
        if inverse is None:
            out[self.vertex_map] = values
        else:
            ok = inverse >= 0
            out[ok] = values[inverse[ok]]
        return out

    def subset(self, keep, repair: str) -> "MeshData":
        """The points ``keep`` of a point cloud's record, with the repair line added (the
        discretisation drops the components of its neighbour graph this way).

        Parameters
        ----------
        keep : (p,) int
            Indices of the points kept, ascending.
        repair : str
            What was dropped and why (warned as a :class:`RepairWarning` and logged).
        """
        if self.kind != "cloud":
            raise ValueError("subset() is for a point cloud's record (a mesh's components are "
                             "dropped by the checks)")
        keep = np.asarray(keep, dtype=np.int64)
        new_index = np.full(self.n, -1)
        new_index[keep] = np.arange(keep.size)
        inverse = np.where(self.inverse >= 0, new_index[self.inverse], -1)
        warnings.warn(f"{self.source}: {repair}", RepairWarning, stacklevel=4)
        log.info("%s: %s", self.source, repair)
        return MeshData(vertices=self.vertices[keep], triangles=self.triangles,
                        colors=None if self.colors is None else self.colors[keep],
                        vertex_map=self.vertex_map[keep], n_input_vertices=self.n_input_vertices,
                        repairs=self.repairs + (repair,), source=self.source, components=1,
                        inverse=inverse, kind="cloud",
                        normals=None if self.normals is None else self.normals[keep],
                        checked=self.checked)


def intensity_from_colors(colors) -> np.ndarray:
    """BT.601 luma of ``(n, 3)`` colours in ``[0, 1]``.

    Parameters
    ----------
    colors : (n, 3) array_like of float
        RGB in ``[0, 1]`` (not checked here).

    Returns
    -------
    (n,) float64
        ``0.299 R + 0.587 G + 0.114 B`` (:data:`LUMA`).
    """
    return np.asarray(colors, dtype=np.float64) @ LUMA


# --------------------------------------------------------------------------- checks and repairs
def as_mesh(obj, *, need_colors: bool = False, min_vertices: int = 3, keep_largest: bool = False,
            min_component: float = 0.0, warn: bool = True) -> MeshData:
    """Turn an Open3D ``TriangleMesh``, a mesh file path, a ``(vertices, triangles[, colors])``
    tuple or a :class:`MeshData` into a checked :class:`MeshData`.

    See :func:`check_mesh` for the checks and repairs.

    Parameters
    ----------
    obj : TriangleMesh (legacy or tensor), str, os.PathLike, tuple or MeshData
        The input: an ``open3d.geometry.TriangleMesh``, an ``open3d.t.geometry.TriangleMesh``,
        a mesh file path, arrays or a :class:`MeshData`. A tuple is ``(vertices, triangles)`` or
        ``(vertices, triangles, colors)`` with ``(n, 3)`` float vertices, ``(m, 3)`` int
        triangles and ``(n, 3)`` colours in ``[0, 1]``. A legacy mesh without vertex colours but
        with a UV texture gets its colours from the texture image.
    need_colors : bool
        Refuse an input without vertex colours.
    min_vertices : int
        Fewest vertices left after the repairs.
    keep_largest : bool
        Keep only the largest connected component (by area).
    min_component : float
        Drop components smaller than this fraction of the total area.
    warn : bool
        Issue the repair warnings (they are logged either way).

    Returns
    -------
    MeshData

    Raises
    ------
    TypeError
        ``obj`` is none of the accepted types.
    MeshFileError
        A mesh file that cannot be read (:func:`~o3d_schrodinger.io.meshfile.read_mesh_file`).
    InvalidMeshError, InvalidTextureError
        Arrays or colours that fail the checks of :func:`check_mesh`.
    """
    if isinstance(obj, MeshData):
        if obj.kind == "cloud":
            raise TypeError(f"{obj.source}: a point cloud's record, not a mesh (read_input takes "
                            "either)")
        return _recheck(obj, need_colors=need_colors, min_vertices=min_vertices,
                        keep_largest=keep_largest, min_component=min_component, warn=warn)
    source = "<array>"
    if isinstance(obj, (str, os.PathLike)):
        source = str(obj)
        # PLY and OFF go from our reader to the checks as arrays: no Open3D import (1-2 s of a
        # process that describes one file) and no round trip through its vectors
        native = Path(os.fspath(obj)).suffix.lower() in NATIVE_SUFFIXES
        obj = read_mesh_arrays(obj) if native else read_mesh_file(obj)
    # an Open3D object exists only once open3d is imported: no import for arrays
    o3d = sys.modules.get("open3d")
    tm_type = o3d.geometry.TriangleMesh if o3d is not None else ()
    from o3d_schrodinger.io.o3d_tensor import class_path, is_tensor_mesh, tensor_mesh_arrays

    seams = False  # colours from a UV texture: vertices duplicated at its seams are expected
    if o3d is not None and is_tensor_mesh(obj):   # Open3D's tensor API: same checks as arrays
        had_colors = "colors" in obj.vertex
        obj, source = tensor_mesh_arrays(obj), "<t.geometry.TriangleMesh>"
        seams = not had_colors and obj[2] is not None
    if tm_type and isinstance(obj, tm_type):
        vertices = np.asarray(obj.vertices, dtype=np.float64).copy()
        triangles = np.asarray(obj.triangles).copy()
        # has_vertex_colors() is False for a wrong colour count: look at the colours themselves
        colors = np.asarray(obj.vertex_colors, dtype=np.float64).copy() if len(obj.vertex_colors) else None
        if source == "<array>":
            source = "<TriangleMesh>"
        if colors is None:
            from o3d_schrodinger.io.uvtexture import has_uv_texture, texture_vertex_colors

            if has_uv_texture(obj):
                validate_arrays(vertices, triangles, source=source)
                colors = texture_vertex_colors(obj)
                seams = True
                log.info("%s: vertex colours taken from the texture image (Voronoi-area means)", source)
    elif isinstance(obj, (tuple, list)) and len(obj) in (2, 3):
        vertices, triangles = obj[0], obj[1]
        colors = obj[2] if len(obj) == 3 else None
    else:
        raise TypeError("expected an open3d.geometry.TriangleMesh, an open3d.t.geometry."
                        "TriangleMesh, a mesh file path or a (vertices, triangles[, colors]) "
                        f"tuple, got {class_path(obj)}")
    return check_mesh(vertices, triangles, colors, need_colors=need_colors, min_vertices=min_vertices,
                      keep_largest=keep_largest, min_component=min_component, source=source,
                      warn=warn, uv_seams=seams)


#: Meshes whose extent lies outside this range are rescaled to unit size first: squared
#: lengths, areas and the bandwidth's square would under- or overflow a float64.
SCALE_LIMITS = (1e-50, 1e50)


def rescale_extreme(v, repairs, what="mesh"):
    """``v`` rescaled to unit size about its centre, with a line in ``repairs``, when its extent
    lies outside :data:`SCALE_LIMITS`; else ``v`` itself.

    Parameters
    ----------
    v : (n, 3) float64
        Finite coordinates.
    repairs : list of str
        Receives the repair line.
    what : str
        How the line names the input (``"mesh"``, ``"point cloud"``).

    Returns
    -------
    (n, 3) float64
    """
    hi, lo = v.max(axis=0), v.min(axis=0)
    size = float(np.max(hi / 2 - lo / 2) * 2)
    if size == 0 or SCALE_LIMITS[0] <= size <= SCALE_LIMITS[1]:
        return v
    centre = hi / 2 + lo / 2
    repairs.append(f"rescaled the {what} by 1/{size:.3g} about its centre (its extent {size:.3g} "
                   f"lies outside [{SCALE_LIMITS[0]:g}, {SCALE_LIMITS[1]:g}]; the signature is "
                   "scale-invariant, eigenvalues and bandwidth refer to the rescaled mesh)")
    return (v - centre) / size


def _recheck(md: MeshData, **checks) -> MeshData:
    """A :class:`MeshData` built by hand goes through :func:`check_mesh` like any input; the
    result maps back to ``md``'s own input (``vertex_map`` and ``to_input`` composed)."""
    again = check_mesh(md.vertices, md.triangles, md.colors, source=md.source, **checks)
    old_inverse = md.inverse
    if old_inverse is None:
        old_inverse = np.full(md.n_input_vertices, -1, dtype=np.int64)
        old_inverse[np.asarray(md.vertex_map, dtype=np.int64)] = np.arange(md.n)
    new_inverse = again.inverse
    inverse = np.where(old_inverse >= 0, new_inverse[np.clip(old_inverse, 0, None)], -1)
    vertex_map = np.asarray(md.vertex_map, dtype=np.int64)[again.vertex_map]
    return MeshData(vertices=again.vertices, triangles=again.triangles, colors=again.colors,
                    vertex_map=vertex_map, n_input_vertices=md.n_input_vertices,
                    repairs=tuple(md.repairs) + again.repairs, source=md.source,
                    components=again.components, inverse=inverse, defects=again.defects,
                    checked=True)


def check_mesh(vertices, triangles, colors=None, *, need_colors=False, min_vertices=3,
               keep_largest=False, min_component=0.0, source="<array>", warn=True,
               uv_seams=False) -> MeshData:
    """Check arrays and repair a copy.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    colors : (n, 3) array_like of float in [0, 1], optional
    need_colors : bool
    min_vertices : int
        Fewest vertices left after the repairs.
    keep_largest : bool
    min_component : float
    source : str
        Named in every message.
    warn : bool
        Issue the repair warnings (they are logged either way).
    uv_seams : bool
        The colours came from a UV texture, whose reader duplicates vertices along the
        texture's seams: merging them is recorded in ``repairs`` (so in ``params``) but is not
        warned about.

    Returns
    -------
    MeshData

    Notes
    -----
    Errors (:class:`InvalidMeshError` / :class:`InvalidTextureError`, both ``ValueError``):
    wrong shapes or dtypes, indices out of range, NaN/inf coordinates, too few vertices, bad
    colours. Repairs (one :class:`RepairWarning` each): exact duplicate vertices merged (colours
    averaged), degenerate triangles (repeated index or zero area) dropped, duplicate triangles
    dropped, unreferenced vertices dropped. Several connected components give one warning with
    the count; ``keep_largest=True`` keeps the largest (by area) instead, and components smaller
    than ``min_component`` times the total area (floating fragments of a scan) are dropped with
    one repair warning. Non-manifold edges and
    vertices, holes and inconsistently oriented triangles are accepted: counted by
    :func:`~o3d_schrodinger.io.defects.mesh_defects` into ``MeshData.defects`` and logged.
    """
    tag = f"{source}: " if source != "<array>" else ""
    v, t = validate_arrays(vertices, triangles, source=source)
    n0 = v.shape[0]
    repairs: list[str] = []
    c = check_colors(colors, n0, tag, need_colors, repairs)
    v = rescale_extreme(v, repairs)

    # exact duplicate vertices (texture seams): merge, average colours
    v, c, inverse, merged = merge_duplicate_points(v, c)
    quiet = set()  # repairs recorded in params but not warned about: they are normal
    if merged:
        t = inverse[t]
        if uv_seams:
            repairs.append(f"merged {merged} vertices duplicated at the UV texture's seams "
                           "(colours averaged)")
            quiet.add(repairs[-1])
        else:
            repairs.append(f"merged {merged} duplicated vertices (colours averaged)")

    # degenerate triangles: repeated index or (numerically) zero area
    rep = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])
    e1 = v[t[:, 1]] - v[t[:, 0]]
    e2 = v[t[:, 2]] - v[t[:, 0]]
    e3 = v[t[:, 2]] - v[t[:, 1]]
    area2 = np.sqrt(np.sum(np.cross(e1, e2) ** 2, axis=1))
    longest2 = np.max(np.stack([np.sum(e * e, axis=1) for e in (e1, e2, e3)]), axis=0)
    zero = ~rep & (area2 <= DEGENERATE_RELATIVE_AREA * longest2)
    if rep.any() or zero.any():
        t = t[~(rep | zero)]
        repairs.append(f"dropped {int(rep.sum() + zero.sum())} degenerate triangles "
                       f"({int(rep.sum())} with a repeated index, {int(zero.sum())} of zero area)")
    if t.shape[0] == 0:
        raise InvalidMeshError(f"{tag}no triangle with non-zero area remains")

    # duplicate triangles (same vertex set)
    keep = _first_of_each_triangle(t, v.shape[0])
    if keep.size < t.shape[0]:
        repairs.append(f"dropped {t.shape[0] - keep.size} duplicate triangles")
        t = t[np.sort(keep)]

    # unreferenced vertices
    used = np.zeros(v.shape[0], dtype=bool)
    used[t.reshape(-1)] = True
    kept = np.flatnonzero(used)
    if kept.size < v.shape[0]:
        repairs.append(f"dropped {v.shape[0] - kept.size} unreferenced vertices")
        new_index = np.full(v.shape[0], -1)
        new_index[kept] = np.arange(kept.size)
        t = new_index[t]
        v = v[kept]
        c = c[kept] if c is not None else None
        inverse = np.where(inverse >= 0, new_index[inverse], -1)

    ncomp, labels = connected_components(t, v.shape[0])
    if ncomp > 1 and (keep_largest or min_component > 0):
        areas = 0.5 * np.sqrt(np.sum(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]) ** 2, axis=1))
        comp_area = np.bincount(labels[t[:, 0]], weights=areas, minlength=ncomp)
        keep_comp = components_to_keep(comp_area, keep_largest=keep_largest,
                                       min_component=min_component)
        if not keep_comp.all():
            keepv = np.flatnonzero(keep_comp[labels])
            new_index = np.full(v.shape[0], -1)
            new_index[keepv] = np.arange(keepv.size)
            t = new_index[t[keep_comp[labels[t[:, 0]]]]]
            v = v[keepv]
            c = c[keepv] if c is not None else None
            inverse = np.where(inverse >= 0, new_index[inverse], -1)
            share = 100.0 * comp_area[~keep_comp].sum() / comp_area.sum()
            if keep_largest:
                repairs.append(f"kept the largest of {ncomp} connected components "
                               f"({keepv.size} of {labels.size} vertices)")
            else:
                repairs.append(f"dropped {int((~keep_comp).sum())} floating fragment(s) of "
                               f"{ncomp} connected components ({share:.2g} % of the area, each "
                               f"under {100 * min_component:g} %)")
            ncomp = int(keep_comp.sum())
    if ncomp > 1:
        if warn:
            from o3d_schrodinger.errors import DisconnectedOperatorWarning
            warnings.warn(f"{tag}mesh has {ncomp} connected components; each adds a zero eigenvalue "
                          "(use keep_largest=True / --keep-largest to keep the largest)",
                          DisconnectedOperatorWarning, stacklevel=3)
    if v.shape[0] < min_vertices:
        raise InvalidMeshError(f"{tag}mesh has {v.shape[0]} usable vertices, at least {min_vertices} "
                               "are needed (k eigenpairs need k + 2 vertices)")
    vertex_map = np.full(v.shape[0], -1, dtype=np.int64)
    ok = inverse >= 0
    # first input vertex that maps to each kept vertex
    order = np.flatnonzero(ok)[::-1]
    vertex_map[inverse[order]] = order
    if warn:
        for line in repairs:
            if line not in quiet:
                warnings.warn(f"{tag}{line}", RepairWarning, stacklevel=3)
    for line in repairs:
        log.info("%s%s", tag, line)
    defects = mesh_defects(t, v.shape[0])
    if any(defects.values()):
        log.info("%saccepted with defects: %s", tag,
                 ", ".join(f"{count} {name.replace('_', ' ')}" for name, count in defects.items() if count))
    return MeshData(vertices=v, triangles=t.astype(np.int32), colors=c, vertex_map=vertex_map,
                    n_input_vertices=n0, repairs=tuple(repairs), source=source, components=ncomp,
                    inverse=inverse, defects=defects, checked=True)


def _first_of_each_triangle(t, n):
    """Indices of the first triangle of each distinct vertex set (all of them, when none repeats).

    Parameters
    ----------
    t : (m, 3) int
        Vertex indices below ``n``.
    n : int

    Returns
    -------
    (p,) int64
        Sorted indices into ``t``.
    """
    lo = np.minimum(np.minimum(t[:, 0], t[:, 1]), t[:, 2]).astype(np.int64)
    hi = np.maximum(np.maximum(t[:, 0], t[:, 1]), t[:, 2]).astype(np.int64)
    if n ** 3 >= 2 ** 63:  # one int64 key per set does not fit: compare the sorted rows
        _, keep = np.unique(np.sort(t, axis=1), axis=0, return_index=True)
        return np.sort(keep)
    mid = t.astype(np.int64).sum(axis=1) - lo - hi
    key = (lo * n + mid) * n + hi
    order = np.argsort(key, kind="stable")
    sk = key[order]
    first = np.r_[True, sk[1:] != sk[:-1]]
    return np.arange(t.shape[0]) if first.all() else np.sort(order[first])


def _point_hash(points):
    """One ``uint64`` per point from its coordinates' bits: equal points get equal hashes."""
    bits = (np.asarray(points, dtype=np.float64) + 0.0).view(np.uint64)  # + 0.0: -0.0 is 0.0
    h = bits[:, 0] * np.uint64(0x9E3779B97F4A7C15)
    h ^= bits[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F) + (h >> np.uint64(29))
    h ^= bits[:, 2] * np.uint64(0x165667B19E3779F9) + (h >> np.uint64(31))
    return h


def merge_duplicate_points(points, colors=None):
    """Merge exactly repeated points, in first-occurrence order, averaging their colours.

    Parameters
    ----------
    points : (n, 3) float64
    colors : (n, 3) float64, or None

    Returns
    -------
    points : (p, 3) float64
        The distinct points (``points`` itself when nothing repeats).
    colors : (p, 3) float64, or None
    inverse : (n,) int
        Index in the result of each input point.
    merged : int
        ``n - p``.
    """
    n0 = points.shape[0]
    if n0 == 0:
        return points, colors, np.arange(0), 0
    h = np.sort(_point_hash(points))
    if h.size < 2 or np.all(h[1:] != h[:-1]):  # distinct hashes: no point repeats
        return points, colors, np.arange(n0), 0
    uniq, first, inv = np.unique(points, axis=0, return_index=True, return_inverse=True)
    if uniq.shape[0] == n0:
        return points, colors, np.arange(n0), 0
    order = np.argsort(first)                      # keep first-occurrence order
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    inverse = rank[inv.reshape(-1)]
    merged = points[first[order]]
    if colors is not None:
        sums = np.zeros((merged.shape[0], 3))
        np.add.at(sums, inverse, colors)
        colors = sums / np.bincount(inverse, minlength=merged.shape[0])[:, None]
    return merged, colors, inverse, n0 - merged.shape[0]


def components_to_keep(comp_area, *, keep_largest: bool, min_component: float) -> np.ndarray:
    """Which connected components a repair keeps.

    Parameters
    ----------
    comp_area : (c,) float64
        Area of each component.
    keep_largest : bool
        Keep the largest only.
    min_component : float
        Otherwise keep those of at least this fraction of the total area, and always the
        largest (with any as large as it, to rounding).

    Returns
    -------
    (c,) bool

    Examples
    --------
    >>> components_to_keep([1.0] * 100, keep_largest=False, min_component=0.05).all()
    np.True_
    >>> components_to_keep([10.0, 0.1, 0.2], keep_largest=False, min_component=0.05).tolist()
    [True, False, False]
    """
    comp_area = np.asarray(comp_area, dtype=np.float64)
    if keep_largest:
        keep = np.zeros(comp_area.shape[0], dtype=bool)
        keep[int(np.argmax(comp_area))] = True
        return keep
    # the largest component is never a fragment (nor are those as large as it, to rounding):
    # 100 equal parts, each under min_component, are the shape, not 100 fragments
    largest = comp_area.max() if comp_area.size else 0.0
    return (comp_area >= min_component * comp_area.sum()) | (comp_area >= largest * (1 - 1e-9))


#: Colours this close outside [0, 1] (rounding in a writer) are clipped with a warning.
COLOR_TOLERANCE = 1e-6


def check_colors(colors, n, tag, need_colors, repairs=None):
    """Checked per-vertex colours, or None.

    Parameters
    ----------
    colors : (n, 3) array_like of float in [0, 1], or None
    n : int
        Number of vertices (or points) the colours belong to.
    tag : str
        Prefix of every message (``"file.ply: "`` or ``""``).
    need_colors : bool
        Raise when there are no colours.
    repairs : list of str, optional
        Receives one line when values within :data:`COLOR_TOLERANCE` of ``[0, 1]`` are clipped.

    Returns
    -------
    (n, 3) float64 in [0, 1], or None

    Raises
    ------
    InvalidTextureError
        Missing colours (with ``need_colors``), a wrong shape, count or type, NaN/inf values, or
        values outside ``[0, 1]`` (with a hint when they look 8- or 16-bit).
    """
    if colors is None or (hasattr(colors, "__len__") and len(colors) == 0):
        if need_colors:
            raise InvalidTextureError(f"{tag}mesh has no vertex colours; the texture potential needs "
                                      "them (use potential='none' for geometry only)")
        return None
    c = np.asarray(colors)
    if not np.issubdtype(c.dtype, np.number) or c.dtype == bool:
        raise InvalidTextureError(f"{tag}colors must be numbers (an (n, 3) float array in [0, 1]), "
                                  f"got dtype {c.dtype} of shape {c.shape}")
    if c.ndim != 2 or c.shape[1] != 3:
        raise InvalidTextureError(f"{tag}colors must be an (n, 3) array, got shape {c.shape}")
    if c.shape[0] != n:
        raise InvalidTextureError(f"{tag}{c.shape[0]} colours for {n} vertices: one colour per vertex "
                                  "is needed")
    c = c.astype(np.float64, copy=True)
    nonfinite = np.flatnonzero(~np.isfinite(c).all(axis=1))
    if nonfinite.size:
        raise InvalidTextureError(f"{tag}{nonfinite.size} colours are NaN or infinite; first indices: "
                                  f"{nonfinite[:5].tolist()}")
    lo, hi = c.min(), c.max()
    if (lo < 0 or hi > 1) and lo >= -COLOR_TOLERANCE and hi <= 1 + COLOR_TOLERANCE:
        outside = int(np.count_nonzero((c < 0) | (c > 1)))
        c = np.clip(c, 0.0, 1.0)
        if repairs is not None:
            repairs.append(f"clipped {outside} colour values within {COLOR_TOLERANCE:g} of [0, 1]")
    elif lo < 0 or hi > 1:
        integral = bool(np.all(c == np.round(c)))
        hint = ""
        if lo >= 0 and hi <= 255 and (integral or hi > 2):
            hint = " (values look 8-bit: divide by 255)"
        elif lo >= 0 and hi <= 65535 and integral:
            hint = " (values look 16-bit: divide by 65535)"
        elif lo >= 0 and hi <= 2:
            hint = (" (values a little above 1: clip them to [0, 1], or check the writer's "
                    "colour scale)")
        raise InvalidTextureError(f"{tag}colours must lie in [0, 1], got range "
                                  f"[{lo:g}, {hi:g}]{hint}")
    return c


def connected_components(triangles, n):
    """Number of components and per-vertex labels of the triangles' vertex graph.

    Parameters
    ----------
    triangles : (m, 3) array_like of int
        Vertex indices in ``[0, n)``.
    n : int
        Number of vertices (an unreferenced vertex is a component of its own).

    Returns
    -------
    count : int
    labels : (n,) int32
        Component of each vertex, in ``[0, count)``.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components as cc

    t = np.asarray(triangles, dtype=np.int64)
    rows = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    cols = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    g = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    return cc(g, directed=False)
