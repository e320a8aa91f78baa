"""The Open3D edge: meshes (objects, files, arrays) -> checked, repaired arrays.

With ``meshfile.py`` (files), ``pointcloud.py`` and ``uvtexture.py`` this is the Open3D edge:
nothing downstream sees an Open3D object. The caller's mesh is never modified:
every repair happens on a copy, with one summary :class:`~o3d_schrodinger.errors.RepairWarning`
per repair and ``InputRecord.vertex_map`` pointing each kept vertex back to the input.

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

import numpy as np

from o3d_schrodinger.io.defects import mesh_defects
from o3d_schrodinger.io.record import LUMA, InputRecord, intensity_from_colors, moved_record
from o3d_schrodinger.io.checks import validate_arrays
from o3d_schrodinger.errors import (InvalidMeshError, InvalidTextureError, RepairWarning,
                                    user_stacklevel)
from o3d_schrodinger.io.formats import read_mesh, read_mesh_file
from o3d_schrodinger.io.meshfile import native_output_captured

__all__ = ["InputRecord", "LUMA", "as_mesh", "check_mesh", "given_arrays", "GivenMesh",
           "validate_arrays", "intensity_from_colors", "count_duplicate_points",
           "read_mesh_file", "native_output_captured", "connected_components", "check_colors",
           "merge_duplicate_points", "components_to_keep", "rescale_extreme"]

log = logging.getLogger(__name__)
#: A triangle is degenerate when its area is below this fraction of its longest edge squared.
DEGENERATE_RELATIVE_AREA = 1e-12


#: Connected components under this fraction of the total area count as floating fragments (a
#: scan's debris) and are dropped by default, with one repair warning.
MIN_COMPONENT = 0.05


# --------------------------------------------------------------------------- checks and repairs
def as_mesh(obj, *, need_colors: bool = False, min_vertices: int = 3, keep_largest: bool = False,
            min_component: float = MIN_COMPONENT, warn: bool = True) -> InputRecord:
    """Turn an Open3D ``TriangleMesh``, a mesh file path, a ``(vertices, triangles[, colors])``
    tuple or a :class:`InputRecord` into a checked :class:`InputRecord`.

    See :func:`check_mesh` for the checks and repairs.

    Parameters
    ----------
    obj : TriangleMesh (legacy or tensor), str, os.PathLike, tuple or InputRecord
        The input: an ``open3d.geometry.TriangleMesh``, an ``open3d.t.geometry.TriangleMesh``,
        a mesh file path, arrays or a :class:`InputRecord`. A tuple is ``(vertices, triangles)`` or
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
        Drop components smaller than this fraction of the total area: by default
        :data:`MIN_COMPONENT`, the default of :func:`~o3d_schrodinger.describe` and of
        ``laplacian(..., repair=True)`` (one default wherever a repair is made); 0 keeps all.
    warn : bool
        Issue the repair warnings (they are logged either way).

    Returns
    -------
    InputRecord

    Raises
    ------
    TypeError
        ``obj`` is none of the accepted types.
    MeshFileError
        A mesh file that cannot be read (:func:`~o3d_schrodinger.io.formats.read_mesh_file`).
    InvalidMeshError, InvalidTextureError
        Arrays or colours that fail the checks of :func:`check_mesh`.
    """
    if isinstance(obj, InputRecord):
        if obj.kind == "cloud":
            raise TypeError(f"{obj.source}: a point cloud's record, not a mesh (read_input takes "
                            "either)")
        return _recheck(obj, need_colors=need_colors, min_vertices=min_vertices,
                        keep_largest=keep_largest, min_component=min_component, warn=warn)
    given = given_arrays(obj)
    return check_mesh(given.vertices, given.triangles, given.colors, need_colors=need_colors,
                      min_vertices=min_vertices, keep_largest=keep_largest,
                      min_component=min_component, source=given.source, warn=warn,
                      uv_seams=given.uv_seams)


@dataclass(frozen=True)
class GivenMesh:
    """A mesh input's arrays as given, before any check (:func:`given_arrays`).

    Attributes
    ----------
    vertices : (n, 3) array_like
    triangles : (m, 3) array_like
    colors : (n, 3) array_like or None
    source : str
        File name or a description of the input.
    uv_seams : bool
        The colours were sampled from a UV texture (its reader duplicates vertices at seams).
    """

    vertices: object
    triangles: object
    colors: object
    source: str
    uv_seams: bool = False


def given_arrays(obj, *, colors: bool = True) -> GivenMesh:
    """The arrays of a mesh input as given: nothing checked, nothing repaired, no copies where
    the input's own arrays can be read.

    Parameters
    ----------
    obj : TriangleMesh (legacy or tensor), str, os.PathLike, tuple or InputRecord
        As :func:`as_mesh`.
    colors : bool
        Read the colours (for a legacy mesh with a UV texture and no vertex colours: sample
        them from the texture image, which checks the arrays first). False leaves them None.

    Returns
    -------
    GivenMesh

    Raises
    ------
    TypeError
        ``obj`` is none of the accepted types (a point cloud's record included).
    MeshFileError
        A mesh file that cannot be read.
    """
    if isinstance(obj, InputRecord):
        if obj.kind == "cloud":
            raise TypeError(f"{obj.source}: a point cloud's record, not a mesh")
        return GivenMesh(obj.vertices, obj.triangles, obj.colors if colors else None, obj.source)
    source = "<array>"
    if isinstance(obj, (str, os.PathLike)):
        source = str(obj)
        # a native format (PLY, OFF) goes from our reader to the checks as arrays: no Open3D
        # import and no round trip through its vectors
        obj = read_mesh(obj)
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
        vertices = np.asarray(obj.vertices)
        triangles = np.asarray(obj.triangles)
        vcolors = None
        # has_vertex_colors() is False for a wrong colour count: look at the colours themselves
        if colors and len(obj.vertex_colors):
            vcolors = np.asarray(obj.vertex_colors, dtype=np.float64).copy()
        if source == "<array>":
            source = "<TriangleMesh>"
        if colors and vcolors is None:
            from o3d_schrodinger.io.uvtexture import has_uv_texture, texture_vertex_colors

            if has_uv_texture(obj):
                validate_arrays(vertices, triangles, source=source, copy=False)
                vcolors = texture_vertex_colors(obj)
                seams = True
                log.info("%s: vertex colours taken from the texture image (Voronoi-area means)", source)
        return GivenMesh(vertices, triangles, vcolors, source, seams)
    if isinstance(obj, (tuple, list)) and len(obj) in (2, 3):
        return GivenMesh(obj[0], obj[1], obj[2] if len(obj) == 3 and colors else None, source,
                         seams and colors)
    raise TypeError("expected an open3d.geometry.TriangleMesh, an open3d.t.geometry."
                    "TriangleMesh, a mesh file path or a (vertices, triangles[, colors]) "
                    f"tuple, got {class_path(obj)}")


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


def _recheck(md: InputRecord, **checks) -> InputRecord:
    """A :class:`InputRecord` built by hand goes through :func:`check_mesh` like any input; the
    result maps back to ``md``'s own input (``vertex_map`` and ``to_input`` composed)."""
    again = check_mesh(md.vertices, md.triangles, md.colors, source=md.source, **checks)
    old_inverse = md.inverse
    if old_inverse is None:
        old_inverse = np.full(md.n_input_vertices, -1, dtype=np.int64)
        old_inverse[np.asarray(md.vertex_map, dtype=np.int64)] = np.arange(md.n)
    new_inverse = again.inverse
    if new_inverse is None:
        raise RuntimeError("check_mesh returned a record without its inverse vertex map")
    inverse = np.where(old_inverse >= 0, new_inverse[np.clip(old_inverse, 0, None)], -1)
    vertex_map = np.asarray(md.vertex_map, dtype=np.int64)[again.vertex_map]
    return InputRecord(vertices=again.vertices, triangles=again.triangles, colors=again.colors,
                    vertex_map=vertex_map, n_input_vertices=md.n_input_vertices,
                    repairs=tuple(md.repairs) + again.repairs, source=md.source,
                    components=again.components, inverse=inverse, defects=again.defects,
                    checked=True)


def check_mesh(vertices, triangles, colors=None, *, need_colors=False, min_vertices=3,
               keep_largest=False, min_component=MIN_COMPONENT, source="<array>", warn=True,
               uv_seams=False) -> InputRecord:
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
    InputRecord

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
    :func:`~o3d_schrodinger.io.defects.mesh_defects` into ``InputRecord.defects`` and logged.
    """
    tag = f"{source}: " if source != "<array>" else ""
    v, t = validate_arrays(vertices, triangles, source=source)
    n0 = v.shape[0]
    work = _Repairs(v=v, t=t, c=None, inverse=np.arange(0), tag=tag, uv_seams=uv_seams)
    work.c = check_colors(colors, n0, tag, need_colors, work.repairs)
    work.v = rescale_extreme(work.v, work.repairs)
    for step in REPAIR_STEPS:
        step(work)
    ncomp = _drop_components(work, keep_largest=keep_largest, min_component=min_component)
    v, t, c, inverse, repairs = work.v, work.t, work.c, work.inverse, work.repairs
    if ncomp > 1 and warn:
        from o3d_schrodinger.errors import DisconnectedOperatorWarning
        warnings.warn(f"{tag}mesh has {ncomp} connected components; each adds a zero eigenvalue "
                      "(use keep_largest=True / --keep-largest to keep the largest)",
                      DisconnectedOperatorWarning, stacklevel=user_stacklevel())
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
            if line not in work.quiet:
                warnings.warn(f"{tag}{line}", RepairWarning, stacklevel=user_stacklevel())
    for line in repairs:
        log.info("%s%s", tag, line)
    defects = mesh_defects(t, v.shape[0])
    if any(defects.values()):
        log.info("%saccepted with defects: %s", tag,
                 ", ".join(f"{count} {name.replace('_', ' ')}" for name, count in defects.items() if count))
    return InputRecord(vertices=v, triangles=t.astype(np.int32), colors=c, vertex_map=vertex_map,
                    n_input_vertices=n0, repairs=tuple(repairs), source=source, components=ncomp,
                    inverse=inverse, defects=defects, checked=True)


@dataclass
class _Repairs:
    """The copy :func:`check_mesh` repairs, step by step: the arrays, the index here of each
    input vertex (``inverse``, -1 once dropped), and one line per repair made (``quiet``: those
    recorded but not warned about)."""

    v: np.ndarray
    t: np.ndarray
    c: np.ndarray | None
    inverse: np.ndarray
    tag: str = ""
    uv_seams: bool = False
    repairs: list = field(default_factory=list)
    quiet: set = field(default_factory=set)

    def keep_vertices(self, kept) -> np.ndarray:
        """Keep the vertices ``kept`` (ascending); returns the new index of each old vertex."""
        new_index = np.full(self.v.shape[0], -1)
        new_index[kept] = np.arange(kept.size)
        self.v = self.v[kept]
        self.c = self.c[kept] if self.c is not None else None
        self.inverse = np.where(self.inverse >= 0, new_index[self.inverse], -1)
        return new_index


def _merge_duplicate_vertices(w: _Repairs) -> None:
    """Exact duplicate vertices (texture seams) merged, their colours averaged."""
    w.v, w.c, w.inverse, merged = merge_duplicate_points(w.v, w.c)
    if merged:
        w.t = w.inverse[w.t]
        if w.uv_seams:
            w.repairs.append(f"merged {merged} vertices duplicated at the UV texture's seams "
                             "(colours averaged)")
            w.quiet.add(w.repairs[-1])
        else:
            w.repairs.append(f"merged {merged} duplicated vertices (colours averaged)")


def _drop_degenerate_triangles(w: _Repairs) -> None:
    """Triangles with a repeated index or (numerically) zero area dropped."""
    v, t = w.v, w.t
    rep = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])
    e1 = v[t[:, 1]] - v[t[:, 0]]
    e2 = v[t[:, 2]] - v[t[:, 0]]
    e3 = v[t[:, 2]] - v[t[:, 1]]
    area2 = np.sqrt(np.sum(np.cross(e1, e2) ** 2, axis=1))
    longest2 = np.max(np.stack([np.sum(e * e, axis=1) for e in (e1, e2, e3)]), axis=0)
    zero = ~rep & (area2 <= DEGENERATE_RELATIVE_AREA * longest2)
    if rep.any() or zero.any():
        w.t = t[~(rep | zero)]
        w.repairs.append(f"dropped {int(rep.sum() + zero.sum())} degenerate triangles "
                         f"({int(rep.sum())} with a repeated index, {int(zero.sum())} of zero area)")
    if w.t.shape[0] == 0:
        raise InvalidMeshError(f"{w.tag}no triangle with non-zero area remains")


def _drop_duplicate_triangles(w: _Repairs) -> None:
    """Triangles on the same vertex set as an earlier one dropped."""
    keep = _first_of_each_triangle(w.t, w.v.shape[0])
    if keep.size < w.t.shape[0]:
        w.repairs.append(f"dropped {w.t.shape[0] - keep.size} duplicate triangles")
        w.t = w.t[np.sort(keep)]


def _drop_unreferenced_vertices(w: _Repairs) -> None:
    """Vertices no triangle uses dropped."""
    used = np.zeros(w.v.shape[0], dtype=bool)
    used[w.t.reshape(-1)] = True
    kept = np.flatnonzero(used)
    if kept.size < w.v.shape[0]:
        w.repairs.append(f"dropped {w.v.shape[0] - kept.size} unreferenced vertices")
        w.t = w.keep_vertices(kept)[w.t]


#: The repairs of :func:`check_mesh`, in order (then the components, which take options).
REPAIR_STEPS = (_merge_duplicate_vertices, _drop_degenerate_triangles, _drop_duplicate_triangles,
                _drop_unreferenced_vertices)


def _drop_components(w: _Repairs, *, keep_largest: bool, min_component: float) -> int:
    """The connected components kept (the largest only, or those of at least ``min_component``
    of the area); returns how many are left."""
    v, t = w.v, w.t
    ncomp, labels = connected_components(t, v.shape[0])
    if ncomp == 1 or not (keep_largest or min_component > 0):
        return ncomp
    areas = 0.5 * np.sqrt(np.sum(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]) ** 2, axis=1))
    comp_area = np.bincount(labels[t[:, 0]], weights=areas, minlength=ncomp)
    keep_comp = components_to_keep(comp_area, keep_largest=keep_largest,
                                   min_component=min_component)
    if keep_comp.all():
        return ncomp
    keepv = np.flatnonzero(keep_comp[labels])
    w.t = w.keep_vertices(keepv)[t[keep_comp[labels[t[:, 0]]]]]
    share = 100.0 * comp_area[~keep_comp].sum() / comp_area.sum()
    if keep_largest:
        w.repairs.append(f"kept the largest of {ncomp} connected components "
                         f"({keepv.size} of {labels.size} vertices)")
    else:
        w.repairs.append(f"dropped {int((~keep_comp).sum())} floating fragment(s) of "
                         f"{ncomp} connected components ({share:.2g} % of the area, each "
                         f"under {100 * min_component:g} %)")
    return int(keep_comp.sum())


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


def count_duplicate_points(points) -> int:
    """How many points repeat an earlier point exactly (``-0.0`` equals ``0.0``).

    One hash per point and a sort; the points whose hashes collide are then compared exactly.

    Parameters
    ----------
    points : (n, 3) float64

    Returns
    -------
    int
        ``n`` minus the number of distinct points.

    Examples
    --------
    >>> count_duplicate_points(np.array([[0.0, 0, 0], [1, 0, 0], [-0.0, 0, 0]]))
    1
    """
    p = np.asarray(points, dtype=np.float64)
    if p.shape[0] < 2:
        return 0
    h = _point_hash(p)
    hs = np.sort(h)
    same = hs[1:] == hs[:-1]
    if not same.any():
        return 0
    repeated = np.unique(hs[1:][same])
    rows = p[np.isin(h, repeated)] + 0.0
    return int(rows.shape[0] - np.unique(rows, axis=0).shape[0])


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


def __getattr__(name):
    """``MeshData``, the record's old name, announces its move (it holds point clouds too)."""
    if name == "MeshData":
        return moved_record()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
