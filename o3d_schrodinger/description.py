"""The result of :func:`~o3d_schrodinger.describe` for one shape: :class:`Description`.

Its arrays (signature, spectrum, sources, potential, intensity, gradient), the checked input
they refer to, every parameter and derived constant (``params``) and the stage times; it
exports itself (:mod:`~o3d_schrodinger.export`: Open3D geometry, ``.npz``) and reads itself back
(:func:`load`).

One vertex index space
----------------------
Every per-vertex array and every vertex index of a description refers to the **described
vertices**: those of ``d.mesh`` (the input after its checks and repairs: duplicates merged,
unreferenced vertices and floating fragments dropped). ``d.samples``, ``d.potential``,
``d.intensity``, ``d.gradient``, the rows of ``d.eigenvectors``, the ``source=`` of
:meth:`Description.to_open3d`, :meth:`Description.markers` and
:func:`~o3d_schrodinger.export.field_values`: all the same space. The map to the caller's input is
:attr:`Description.vertex_map` (``d.vertex_map[i]`` is the input index of described vertex
``i``); :meth:`Description.index_from_input` converts input indices the other way, and
:meth:`Description.to_input` scatters a per-vertex array back onto the input's vertices.

One time
--------
``t`` is always an absolute diffusion time (in ``1 / eigenvalue`` = length², as
:func:`~o3d_schrodinger.heat_kernel`, :func:`~o3d_schrodinger.diffusion_distances` and
``params["t"]`` take it); ``t0`` is always the dimensionless time of :func:`describe` (in units
of ``1 / lambda_u = area / kappa``). :attr:`Description.time_unit` is that unit and
:meth:`Description.time_from_t0` converts: ``t = t0 * d.time_unit``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike

from o3d_schrodinger.export import FILE_FORMAT
from o3d_schrodinger.io.mesh import InputRecord
from o3d_schrodinger.types import Field

__all__ = ["Description", "load", "FILE_FORMAT", "is_description", "described"]

#: Arrays of a description, in the order they are saved.
_ARRAYS = ("signature", "eigenvalues", "eigenvectors", "samples", "potential", "intensity",
           "gradient")


def _same(a: Any, b: Any) -> bool:
    """Equality of two values of a description: arrays by shape and values (NaN equal to NaN),
    mappings and sequences item by item (a list equals a tuple of the same items), records
    (dataclasses) field by field."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if a is None or b is None:
            return False
        x, y = np.asarray(a), np.asarray(b)
        if x.shape != y.shape:
            return False
        numeric = x.dtype.kind in "fc" and y.dtype.kind in "fc"
        return bool(np.array_equal(x, y, equal_nan=numeric))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return False
        return all(_same(getattr(a, f.name), getattr(b, f.name))
                   for f in dataclasses.fields(a) if f.compare)
    return bool(a == b)


@dataclass(eq=False, repr=False)
class Description:
    """Everything :func:`describe` computed for one shape.

    A value: ``describe(m) == describe(m)`` (equal arrays, parameters and input record; the
    stage ``timings`` are not compared), a short ``repr``, and :meth:`save` / :func:`load` give
    back an equal description.

    Attributes
    ----------
    signature : (d,) float64
        The histogram (``bins``), the spectrum signature (``k``), both concatenated, or the parts.
    eigenvalues : (k,) float64
    eigenvectors : (n, k) float64, or None
        ``M``-orthonormal; None with ``keep_eigenvectors=False``.
    samples : (samples,) int64
        Farthest-point sources, indices of described vertices (into ``mesh``).
    potential, intensity, gradient : (n,) float64
        Per described vertex.
    params : dict
        JSON-able record of every choice and derived constant.
    timings : dict
        Seconds per stage (not part of equality).
    mesh : InputRecord or None
        The checked input the indices refer to (no triangles for a point cloud).

    Notes
    -----
    Every index and per-vertex array refers to the described vertices (module docstring);
    :attr:`vertex_map` and :meth:`index_from_input` map to and from the caller's input.
    """

    signature: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray | None
    samples: np.ndarray
    potential: np.ndarray
    intensity: np.ndarray
    gradient: np.ndarray
    params: dict
    timings: dict = field(default_factory=dict)
    mesh: InputRecord | None = None

    # -- a value -----------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Description):
            return NotImplemented
        return all(_same(getattr(self, name), getattr(other, name))
                   for name in (*_ARRAYS, "params", "mesh"))

    __hash__ = None  # type: ignore[assignment]  # mutable arrays: not hashable, as ndarray

    def __repr__(self) -> str:
        p = self.params if isinstance(self.params, dict) else {}
        n_in = p.get("n_input_vertices")
        kind = "points" if self.mesh is not None and self.mesh.kind == "cloud" else "vertices"
        of = f" of {n_in}" if n_in is not None and n_in != self.n else ""
        source = str(p.get("source", "?"))
        if len(source) > 80:
            source = "..." + source[-77:]
        return (f"Description(signature={p.get('signature', '?')!r} {tuple(np.shape(self.signature))}, "
                f"k={np.size(self.eigenvalues)}, {kind}={self.n}{of}, "
                f"potential={p.get('potential', '?')!r}, operator={p.get('operator', '?')!r}, "
                f"source={source!r})")

    # -- the index space ---------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of described vertices (points)."""
        return int(np.shape(self.potential)[0])

    @property
    def vertex_map(self) -> np.ndarray:
        """``(n,)`` int64: the index in the caller's input of each described vertex
        (``d.vertex_map[d.samples]`` are the sources as input indices); the identity when the
        description holds no input record."""
        if self.mesh is None:
            return np.arange(self.n, dtype=np.int64)
        return np.asarray(self.mesh.vertex_map, dtype=np.int64)

    @overload
    def index_from_input(self, index: int | np.integer) -> int: ...

    @overload
    def index_from_input(self, index: ArrayLike) -> int | np.ndarray: ...

    def index_from_input(self, index: ArrayLike) -> int | np.ndarray:
        """The described vertex of each input vertex index (the inverse of :attr:`vertex_map`).

        Parameters
        ----------
        index : int or array_like of int
            Vertex indices of the input given to :func:`describe` (``[0, n_input_vertices)``).

        Returns
        -------
        int or ndarray of int64
            Indices of described vertices (into ``mesh``, as ``samples``); merged duplicates
            share one.

        Raises
        ------
        TypeError
            Not integers (a bool included).
        ValueError
            An index outside the input's vertices, or a vertex the repairs dropped.

        Examples
        --------
        >>> import o3d_schrodinger as o3s
        >>> d = o3s.describe(o3s.embedded_dataset()[4].to_open3d(), k=20, samples=10)
        >>> s = int(d.samples[3])
        >>> d.index_from_input(d.vertex_map[s]) == s
        True
        """
        scalar = np.ndim(index) == 0
        if isinstance(index, (bool, np.bool_)):
            raise TypeError("vertex indices must be integers, got bool")
        idx = np.asarray(index)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise TypeError(f"vertex indices must be integers, got dtype {idx.dtype}")
        idx = idx.astype(np.int64).reshape(-1)
        md = self.mesh
        n_in = self.n if md is None else int(md.n_input_vertices)
        if idx.size and (idx.min() < 0 or idx.max() >= n_in):
            bad = int(idx[(idx < 0) | (idx >= n_in)][0])
            raise ValueError(f"input vertex index {bad} outside [0, {n_in}) (the input has "
                             f"{n_in} vertices)")
        if md is None:
            out = idx
        else:
            inverse = md.inverse
            if inverse is None:
                inverse = np.full(n_in, -1, dtype=np.int64)
                inverse[np.asarray(md.vertex_map, dtype=np.int64)] = np.arange(md.n)
            out = np.asarray(inverse, dtype=np.int64)[idx]
            if np.any(out < 0):
                bad = int(idx[out < 0][0])
                raise ValueError(f"input vertex {bad} was dropped while repairing the input "
                                 f"({'; '.join(md.repairs) or 'no repair recorded'}), so it "
                                 "has no described vertex")
        return int(out[0]) if scalar else out

    def to_input(self, values: ArrayLike, fill: float = np.nan) -> np.ndarray:
        """A per-vertex array scattered back onto the input's vertices.

        Parameters
        ----------
        values : (n, ...) array_like
            One row per described vertex (``d.potential``, a field of
            :func:`~o3d_schrodinger.export.field_values`, an eigenvector).
        fill : float
            The value of input vertices the repairs dropped.

        Returns
        -------
        (n_input_vertices, ...) ndarray
            Merged duplicates all receive their merged vertex's value.
        """
        values = np.asarray(values)
        if values.shape[:1] != (self.n,):
            raise ValueError(f"values must have one row per described vertex ({self.n}), got "
                             f"shape {values.shape}")
        if self.mesh is None:
            return values.copy()
        return self.mesh.to_input(values, fill=fill)

    # -- the time unit -----------------------------------------------------------------------
    @property
    def time_unit(self) -> float:
        """``1 / lambda_u = area / kappa``: the absolute time of ``t0 = 1``
        (``t = t0 * d.time_unit``; ``params["t"] = params["t0"] * d.time_unit``)."""
        return 1.0 / float(self.params["eigenvalue_unit"])

    def time_from_t0(self, t0: float) -> float:
        """The absolute diffusion time ``t`` of a dimensionless ``t0``.

        Parameters
        ----------
        t0 : float
            In units of ``1 / lambda_u``, as :func:`describe`'s ``t0``.

        Returns
        -------
        float
            ``t0 * time_unit``, the ``t`` of :func:`~o3d_schrodinger.heat_kernel`,
            :func:`~o3d_schrodinger.diffusion_distances` and :meth:`to_open3d`.
        """
        return float(t0) * self.time_unit

    # -- output ------------------------------------------------------------------------------
    def to_open3d(self, field: Field = "texture", **options: Any) -> Any:
        """An Open3D mesh or point cloud coloured by ``field``.

        Parameters
        ----------
        field : {"texture", "potential", "kernel", "distance", "sources"}
        **options
            Those of :func:`o3d_schrodinger.export.to_open3d` (``source``, ``t``, ``t0``, ...).

        Returns
        -------
        open3d.geometry.TriangleMesh or PointCloud (or their tensor twins)
        """
        from o3d_schrodinger.export import to_open3d

        return to_open3d(self, field, **options)

    def markers(self, field: Field = "kernel", **options: Any) -> list:
        """The marker spheres of ``field`` (the source of a kernel, the signature's sources) as
        separate Open3D meshes.

        Parameters
        ----------
        field : str
        **options
            Those of :func:`o3d_schrodinger.export.marker_geometries` (``source``, ``markers``).

        Returns
        -------
        list of open3d.geometry.TriangleMesh
        """
        from o3d_schrodinger.export import marker_geometries

        return marker_geometries(self, field, **options)

    def params_json(self) -> str:
        """``params`` as JSON text (sorted keys).

        Returns
        -------
        str
        """
        return json.dumps(self.params, sort_keys=True)

    def save(self, path: str | os.PathLike, *, eigenvectors: bool = True,
             mesh: bool = True) -> None:
        """Write the description to an ``.npz`` file at exactly ``path`` (no suffix is added),
        atomically; :func:`load` reads it back to an equal description.

        Parameters
        ----------
        path : str or os.PathLike
            The file, written as given (``save("x")`` writes ``x``, not ``x.npz``).
        eigenvectors : bool
            Write the eigenvectors (``n k`` values, the bulk of the file); False leaves them
            out and the loaded description has none.
        mesh : bool
            Write the input record (vertices, triangles, colours, the vertex map); False
            leaves it out.

        Raises
        ------
        OutputFileError
            The file cannot be written (full disk, unwritable folder): the message names the
            file and the cause, and nothing is left under its name.
        """
        from o3d_schrodinger.export import save_npz

        save_npz(self, path, eigenvectors=eigenvectors, mesh=mesh)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Description":
        """The description saved at ``path`` (:func:`load`).

        Parameters
        ----------
        path : str or os.PathLike

        Returns
        -------
        Description
        """
        return load(path)


def _mesh_from(z: Any, meta: dict | None) -> InputRecord | None:
    if meta is None:
        return None
    values: dict[str, Any] = {}
    for f in dataclasses.fields(InputRecord):
        key = f"mesh_{f.name}"
        if key in z.files:
            values[f.name] = np.array(z[key])
        elif f.name in meta:
            value = meta[f.name]
            if isinstance(f.default, tuple) and isinstance(value, list):
                value = tuple(value)
            values[f.name] = value
    return InputRecord(**values)


def load(path: str | os.PathLike) -> Description:
    """Read a description written by :meth:`Description.save` (or ``describe -o``).

    Parameters
    ----------
    path : str or os.PathLike
        The file, read as given (no suffix is added).

    Returns
    -------
    Description
        Equal to the one saved; without eigenvectors (or the input record) when the file was
        written without them.

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        The file is not a description (not an ``.npz``, or keys missing).

    Examples
    --------
    >>> import os, tempfile
    >>> import o3d_schrodinger as o3s
    >>> d = o3s.describe(o3s.embedded_dataset()[4].to_open3d(), k=20, samples=10)
    >>> path = os.path.join(tempfile.mkdtemp(), "zebra")
    >>> d.save(path)
    >>> o3s.load(path) == d
    True
    """
    p = os.fspath(path)
    if not os.path.isfile(p):
        raise FileNotFoundError(f"{p}: no such description file")
    try:
        z = np.load(p, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{p}: not a description file (.npz of Description.save): {exc}") from None
    if not hasattr(z, "files"):
        raise ValueError(f"{p}: a single NumPy array, not a description file (.npz of "
                         "Description.save)")
    with z:
        missing = [k for k in (*(a for a in _ARRAYS if a != "eigenvectors"), "params")
                   if k not in z.files]
        if missing:
            raise ValueError(f"{p}: not a description file: it lacks {missing}")
        arrays: dict[str, Any] = {k: (np.array(z[k]) if k in z.files else None)
                                  for k in _ARRAYS}
        params = json.loads(str(z["params"]))
        timings = json.loads(str(z["timings"])) if "timings" in z.files else {}
        meta = json.loads(str(z["mesh_json"])) if "mesh_json" in z.files else None
        mesh = _mesh_from(z, meta)
    return Description(**arrays, params=params, timings=timings, mesh=mesh)


def is_description(x) -> bool:
    """Whether ``x`` is a description: an object with ``signature`` and a ``params`` dict (a
    :class:`~o3d_schrodinger.pipeline.Description`), or a mapping with those two keys (what
    :func:`~o3d_schrodinger.retrieval.running.collection.signature_task` returns).

    Parameters
    ----------
    x : object

    Returns
    -------
    bool
    """
    if isinstance(x, dict):
        return "signature" in x and isinstance(x.get("params"), dict)
    return hasattr(x, "signature") and isinstance(getattr(x, "params", None), dict)


def described(x):
    """``x`` with ``.signature`` and ``.params`` (a mapping becomes a namespace).

    Parameters
    ----------
    x : Description or dict

    Returns
    -------
    object
        ``x`` itself, or a namespace of the mapping's two keys.
    """
    if isinstance(x, dict) and is_description(x):
        return SimpleNamespace(signature=x["signature"], params=x["params"])
    return x
