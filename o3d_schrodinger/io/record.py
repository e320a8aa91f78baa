"""The input record: a checked triangle mesh or point cloud as plain arrays (:class:`InputRecord`),
and the intensity rule that turns its colours into ``I``.

Intensity rule
--------------
Vertex colours ``(r, g, b)`` in ``[0, 1]`` become the intensity ``I = 0.299 r + 0.587 g + 0.114 b``
(ITU-R BT.601 luma on the stored values, no gamma decoding), so ``I`` lies in ``[0, 1]``.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field

import numpy as np

from o3d_schrodinger.errors import RepairWarning, user_stacklevel

__all__ = ["InputRecord", "LUMA", "intensity_from_colors", "moved_record"]

log = logging.getLogger(__name__)
LUMA = np.array([0.299, 0.587, 0.114])


@dataclass(frozen=True)
class InputRecord:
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

    def to_kept(self, values) -> np.ndarray:
        """Gather a per-vertex array of the caller's vertices onto the kept ones: for each kept
        vertex, the mean over the input vertices merged into it (the inverse of
        :meth:`to_input` where nothing was merged).

        Parameters
        ----------
        values : (n_input_vertices, ...) array_like of float

        Returns
        -------
        (n, ...) float64
        """
        values = np.asarray(values, dtype=np.float64)
        if values.shape[:1] != (self.n_input_vertices,):
            raise ValueError(f"{self.source}: {values.shape[:1]} values for "
                             f"{self.n_input_vertices} input vertices")
        inverse = self.inverse
        if inverse is None:
            return values[self.vertex_map]
        ok = inverse >= 0
        sums = np.zeros((self.n,) + values.shape[1:])
        np.add.at(sums, inverse[ok], values[ok])
        counts = np.bincount(inverse[ok], minlength=self.n).reshape((-1,) + (1,) * (values.ndim - 1))
        return sums / np.maximum(counts, 1)

    def subset(self, keep, repair: str) -> "InputRecord":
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
        old = self.inverse
        if old is None:  # a record made without it: the vertex map, inverted
            old = np.full(self.n_input_vertices, -1, dtype=np.int64)
            old[np.asarray(self.vertex_map, dtype=np.int64)] = np.arange(self.n)
        inverse = np.where(old >= 0, new_index[old], -1)
        warnings.warn(f"{self.source}: {repair}", RepairWarning, stacklevel=user_stacklevel())
        log.info("%s: %s", self.source, repair)
        return InputRecord(vertices=self.vertices[keep], triangles=self.triangles,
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


def moved_record():
    """:class:`InputRecord`, with the ``FutureWarning`` that its old name ``MeshData`` (from
    version 0.1; it will go in 0.3) gives: the record holds point clouds too."""
    warnings.warn("MeshData is now InputRecord (the record holds point clouds too); the old name "
                  "will be removed in version 0.3", FutureWarning, stacklevel=3)
    return InputRecord
