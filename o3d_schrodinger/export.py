"""Output: a :class:`~o3d_schrodinger.pipeline.Description` as an ``.npz`` file
(:func:`save_npz`, what ``describe -o`` writes) or as a coloured Open3D geometry.

:func:`to_open3d` (also ``Description.to_open3d``) returns a mesh, or a point cloud for a
described point cloud, whose vertex colours show one field of the description, ready for
``open3d.visualization.draw`` and ``open3d.io.write_triangle_mesh`` /
``open3d.io.write_point_cloud`` (or their ``open3d.t.io`` twins with ``tensor=True``):

=============  ==========================================================================
field          colours
=============  ==========================================================================
``texture``    the vertex colours ``describe`` used (a UV texture's Voronoi means)
``potential``  ``V`` in eigenvalue units ``lambda_u = kappa / area`` (magma)
``kernel``     heat kernel ``h_t(s, .)`` from a source ``s``, divided by its maximum (inferno)
``distance``   diffusion distance ``d_t(s, .)``, divided by the shape's RMS distance (viridis)
``sources``    the texture (grey without colours) with the signature's sources as spheres
=============  ==========================================================================

The geometry is the mesh ``describe`` worked on (after its repairs: ``desc.mesh``), so vertex
``i`` of the output is ``desc.mesh.vertices[i]``, and every ``source=`` is such an index (the
space of ``desc.samples``; an input index converts with ``desc.index_from_input(i)``); marker
spheres are appended after those vertices. ``t=`` is the absolute diffusion time, as
:func:`~o3d_schrodinger.heat_kernel` takes it (default the signature's ``desc.params["t"]``);
``t0=`` gives it in units of ``1 / lambda_u`` instead (``t = t0 * desc.time_unit``).

Nothing here imports Open3D at module level, and the description is never modified.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from o3d_schrodinger.types import Field, Markers

__all__ = ["FIELDS", "MARKERS", "FILE_FORMAT", "save_npz", "to_open3d", "marker_geometries", "field_values",
           "field_time", "source_vertex", "MARKER_COLOR", "SAMPLE_COLOR"]


#: Written into every ``.npz`` of :func:`save_npz` (key ``format``).
FILE_FORMAT = "o3d-schrodinger description 1"


def save_npz(desc: Any, path: str | os.PathLike, *, eigenvectors: bool = True,
             mesh: bool = True) -> None:
    """Write the ``.npz`` of :meth:`~o3d_schrodinger.Description.save` (and ``describe -o``),
    atomically (:func:`~o3d_schrodinger.files.write_atomically`).

    Keys: ``signature``, ``eigenvalues``, ``samples``, ``potential``, ``intensity``,
    ``gradient``, ``vertex_map`` (the input index of each described vertex), ``params`` (JSON),
    ``timings`` (JSON), ``format``; with ``eigenvectors`` (and the description has them)
    ``eigenvectors``; with ``mesh`` the input record: ``mesh_vertices``, ``mesh_triangles``,
    ``mesh_colors``, ``mesh_vertex_map``, ... (its arrays) and ``mesh_json`` (its other fields).

    Parameters
    ----------
    desc : Description
    path : str or os.PathLike
        The file, written as given (``.npz`` or not: no suffix is added).
    eigenvectors : bool
        Write the eigenvectors.
    mesh : bool
        Write the input record.

    Raises
    ------
    OutputFileError
        The file cannot be written (it names the file and the cause; nothing is left).
    """
    import dataclasses
    import json

    from o3d_schrodinger.files import write_atomically

    md = desc.mesh
    arrays = dict(signature=desc.signature, eigenvalues=desc.eigenvalues, samples=desc.samples,
                  potential=desc.potential, intensity=desc.intensity, gradient=desc.gradient,
                  vertex_map=desc.vertex_map)
    if eigenvectors and desc.eigenvectors is not None:
        arrays["eigenvectors"] = desc.eigenvectors
    if mesh and md is not None:
        meta = {}
        for f in dataclasses.fields(md):
            value = getattr(md, f.name)
            if isinstance(value, np.ndarray):
                arrays[f"mesh_{f.name}"] = value
            else:
                meta[f.name] = list(value) if isinstance(value, tuple) else value
        arrays["mesh_json"] = np.array(json.dumps(meta, sort_keys=True))
    with write_atomically(path, what="signature file") as fh:
        np.savez_compressed(fh, params=np.array(desc.params_json()),
                            timings=np.array(json.dumps(desc.timings)),
                            format=np.array(FILE_FORMAT), **arrays)


FIELDS = ("texture", "potential", "kernel", "distance", "sources")
#: The marker spheres :func:`to_open3d` and :func:`marker_geometries` can add.
MARKERS = ("auto", "none", "source", "samples")
#: Colour of the sphere that marks a kernel's or distance map's source (cyan).
MARKER_COLOR = (0.0, 0.85, 1.0)
#: Colour of the spheres that mark the signature's sources (``field="sources"``).
SAMPLE_COLOR = (1.0, 0.1, 0.6)
#: Marker radii as fractions of the bounding-box diagonal.
SOURCE_RADIUS, SAMPLE_RADIUS = 0.02, 0.008
#: Percentile that tops the colour range of the potential and distance fields.
ROBUST_PERCENTILE = 99.0
_CMAPS = {"potential": "magma", "kernel": "inferno", "distance": "viridis"}
_GREY = 0.7


def source_vertex(desc: Any, source: int | np.integer | None = None) -> int:
    """The source vertex of a field, checked: an index of the described vertices.

    Parameters
    ----------
    desc : Description
    source : int, optional
        Index into ``desc.mesh`` (the described vertices, the space of ``desc.samples``);
        default the signature's first farthest-point sample ``desc.samples[0]``. An index of
        the input converts with :meth:`~o3d_schrodinger.Description.index_from_input`.

    Returns
    -------
    int
        Index into ``desc.mesh.vertices``.

    Raises
    ------
    TypeError
        ``source`` not an integer (a bool included).
    ValueError
        ``source`` outside ``[0, n)``.
    """
    if source is None:
        return int(desc.samples[0])
    if isinstance(source, (bool, np.bool_)) or not isinstance(source, (int, np.integer)):
        raise TypeError(f"source must be an integer vertex index, got {type(source).__name__}")
    n = int(np.shape(desc.potential)[0])
    if not 0 <= source < n:
        n_in = desc.params.get("n_input_vertices", n) if isinstance(desc.params, dict) else n
        hint = (f"; the input had {n_in} vertices: convert an input index with "
                "d.index_from_input(i)") if n_in != n else ""
        raise ValueError(f"source must be a vertex index in [0, {n}) of the described vertices "
                         f"(the space of d.samples and d.mesh), got {source}{hint}")
    return int(source)


def _check_description(desc, field):
    if getattr(desc, "mesh", None) is None:
        raise ValueError("the description holds no mesh (desc.mesh is None); describe keeps it")
    if field in ("kernel", "distance") and desc.eigenvectors is None:
        raise ValueError(f"field {field!r} needs the eigenvectors: describe with "
                         "keep_eigenvectors=True")


def field_time(desc: Any, t: float | None = None, t0: float | None = None) -> float:
    """The absolute diffusion time of a field: ``t`` as given, or ``t0`` converted.

    Parameters
    ----------
    desc : Description
    t : float, optional
        Absolute time (``1 / eigenvalue`` = length², as :func:`~o3d_schrodinger.heat_kernel`).
    t0 : float, optional
        Dimensionless time, in ``1 / lambda_u`` (as ``describe``'s ``t0``):
        ``t = t0 * desc.time_unit``. Neither given: the signature's own ``params["t"]``.

    Returns
    -------
    float

    Raises
    ------
    TypeError
        Both ``t`` and ``t0`` given.
    ValueError
        A time that is not positive and finite.
    """
    if t is not None and t0 is not None:
        raise TypeError("give t (absolute time) or t0 (in 1/lambda_u), not both")
    params = desc.params
    unit = float(params["eigenvalue_unit"])
    if t0 is not None:
        if isinstance(t0, bool) or not (np.isfinite(t0) and t0 > 0):
            raise ValueError(f"t0 must be positive and finite, got {t0!r}")
        return float(t0) / unit
    tt = float(params["t"]) if t is None else t
    if isinstance(tt, bool) or not (np.isfinite(tt) and tt > 0):
        raise ValueError(f"t must be positive and finite, got {t!r}")
    return float(tt)


def field_values(desc: Any, field: Field, *, source: int | np.integer | None = None,
                 t: float | None = None, t0: float | None = None) -> tuple[np.ndarray, dict]:
    """Per-vertex values of ``field`` and how to colour them.

    Parameters
    ----------
    desc : Description
    field : {"potential", "kernel", "distance"}
    source : int, optional
        A described vertex (:func:`source_vertex`); default ``desc.samples[0]``.
    t : float, optional
        Absolute diffusion time, as :func:`~o3d_schrodinger.heat_kernel` and
        :func:`~o3d_schrodinger.diffusion_distances` take it (``params["t"]`` is the
        signature's); default the signature's ``params["t"]``.
    t0 : float, optional
        The time in units of ``1 / lambda_u`` instead (``t = t0 * desc.time_unit``).

    Returns
    -------
    values : (n,) float64
    info : dict
        ``label`` (with units), ``cmap``, ``vmin``, ``vmax``, ``source`` (index in ``desc.mesh``
        or None), ``t`` (absolute) and ``t0`` (dimensionless; both None for the potential).

    Notes
    -----
    The kernel is ``heat_kernel(desc.eigenvalues, desc.eigenvectors, [source], t)`` divided by
    its maximum, so it reads as "fraction of the peak" (computed with the shift
    ``exp(lambda_1 t)``, which the division cancels: no underflow under a strong potential); the
    distance is ``diffusion_distances(...)`` at the same ``t`` divided by the RMS diffusion
    distance over all vertex pairs (the histogram's unit).
    """
    from o3d_schrodinger.spectral.diffusion import diffusion_distances, heat_kernel
    from o3d_schrodinger.signature.histogram import rms_distance

    _check_description(desc, field)
    params = desc.params
    unit = float(params["eigenvalue_unit"])
    if field == "potential":
        V = np.asarray(desc.potential, dtype=np.float64) / unit
        top = float(np.percentile(V, ROBUST_PERCENTILE)) if V.size else 0.0
        return V, dict(label="V / lambda_u", cmap=_CMAPS[field], vmin=0.0,
                       vmax=top if top > 0 else None, source=None, t=None, t0=None)
    if field not in ("kernel", "distance"):
        raise ValueError(f"field must be one of {FIELDS}, got {field!r}")
    tt = field_time(desc, t, t0)
    src = source_vertex(desc, source)
    vals, vecs = desc.eigenvalues, desc.eigenvectors
    if field == "kernel":
        h = heat_kernel(vals, vecs, np.array([src]), tt, shifted=True)[0]
        top = float(np.abs(h).max())
        h = h / top if top > 0 else h
        return h, dict(label="h_t(s, x) / max_x", cmap=_CMAPS[field], vmin=0.0, vmax=1.0,
                       source=src, t=tt, t0=tt * unit)
    d = diffusion_distances(vals, vecs, np.array([src]), tt)[0]
    scale = rms_distance(vals, vecs, tt)
    d = d / scale if scale > 0 else d
    top = float(np.percentile(d, ROBUST_PERCENTILE))
    return d, dict(label="d_t(s, x) / RMS distance", cmap=_CMAPS[field], vmin=0.0,
                   vmax=top if top > 0 else None, source=src, t=tt, t0=tt * unit)


def _colorize(values, cmap, vmin, vmax):
    from matplotlib.colors import Normalize

    from o3d_schrodinger.viz.camera import colormap

    lo = float(values.min()) if vmin is None else float(vmin)
    hi = float(values.max()) if vmax is None else float(vmax)
    if not hi > lo:
        lo, hi = lo - 0.5, hi + 0.5
    return colormap(cmap)(Normalize(lo, hi, clip=True)(values))[:, :3].astype(np.float64)


def _sphere(o3d, centre, radius, color):
    s = o3d.geometry.TriangleMesh.create_sphere(radius=float(radius), resolution=10)
    s.translate(np.asarray(centre, dtype=np.float64))
    s.paint_uniform_color(color)
    return s


def marker_geometries(desc, field: Field = "kernel", *, source=None,
                      markers: Markers = "auto") -> list:
    """The marker spheres of a field, as separate Open3D meshes to draw beside the geometry
    (``o3d.visualization.draw([d.to_open3d("kernel"), *d.markers("kernel")])``).

    Parameters
    ----------
    desc : Description
    field : {"texture", "potential", "kernel", "distance", "sources"}
    source : int, optional
        A described vertex, as for :func:`to_open3d` (default ``desc.samples[0]``).
    markers : {"auto", "none", "source", "samples"}
        ``"auto"``: the source of ``kernel`` and ``distance`` (cyan), the signature's sources
        for ``sources`` (magenta), none otherwise.

    Returns
    -------
    list of open3d.geometry.TriangleMesh
    """
    import open3d as o3d

    if field not in FIELDS:
        raise ValueError(f"field must be one of {FIELDS}, got {field!r}")
    if markers not in MARKERS:
        raise ValueError(f"markers must be 'auto', 'none', 'source' or 'samples', got {markers!r}")
    if markers == "auto":
        auto: dict[str, Markers] = {"sources": "samples", "kernel": "source", "distance": "source"}
        markers = auto.get(field, "none")
    v = np.asarray(desc.mesh.vertices, dtype=np.float64)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) or 1.0
    if markers == "source":
        return [_sphere(o3d, v[source_vertex(desc, source)], SOURCE_RADIUS * diag, MARKER_COLOR)]
    if markers == "samples":
        return [_sphere(o3d, v[i], SAMPLE_RADIUS * diag, SAMPLE_COLOR) for i in desc.samples]
    return []


def to_open3d(desc, field: Field = "texture", *, source=None, t=None, t0=None, tensor: bool = False,
              markers: Markers = "none", cmap=None, vmin=None, vmax=None, normals: bool = True
              ) -> Any:
    """An Open3D mesh (or point cloud) coloured by one field of a description.

    Parameters
    ----------
    desc : Description
        From :func:`~o3d_schrodinger.pipeline.describe` (a mesh or a point cloud).
    field : {"texture", "potential", "kernel", "distance", "sources"}
        What the vertex colours show (module docstring).
    source : int, optional
        Source vertex of ``kernel`` and ``distance``: an index of the described vertices
        (``desc.mesh``, the space of ``desc.samples``); default ``desc.samples[0]``.
    t : float, optional
        Absolute diffusion time of ``kernel`` and ``distance`` (as
        :func:`~o3d_schrodinger.heat_kernel` takes it); default the signature's ``params["t"]``.
    t0 : float, optional
        The time in units of ``1 / lambda_u`` instead (``t = t0 * desc.time_unit``).
    tensor : bool
        False (default): ``open3d.geometry.TriangleMesh`` / ``PointCloud``; True: the
        ``open3d.t.geometry`` classes, which also carry the raw values as the vertex (point)
        attribute named ``field`` (float32, NaN on marker vertices).
    markers : {"none", "auto", "source", "samples"}
        ``"none"`` (default): the geometry is the described mesh (or cloud) and nothing else,
        so that a written PLY is what was described; draw the markers beside it with
        :func:`marker_geometries` (``Description.markers``). Otherwise spheres are merged into
        the geometry: ``"auto"`` marks the source of ``kernel`` and ``distance`` (cyan) and the
        signature's sources for ``"sources"`` (magenta); on a point cloud a sphere is added as
        points.
    cmap : str, optional
        Matplotlib colormap for scalar fields (default magma, inferno, viridis).
    vmin, vmax : float, optional
        Colour range (default: 0 to the 99th percentile, 0 to 1 for the kernel).
    normals : bool
        Compute vertex normals on meshes (shaded display in ``draw``).

    Returns
    -------
    open3d.geometry.TriangleMesh or PointCloud, or their ``open3d.t.geometry`` twins

    Raises
    ------
    ValueError
        Unknown field or markers, no colours for ``texture``, no eigenvectors for ``kernel`` /
        ``distance``, a bad source or time.

    Examples
    --------
    >>> import o3d_schrodinger as o3s
    >>> d = o3s.describe(o3s.embedded_dataset()[4].to_open3d(), k=20, samples=10)
    >>> m = d.to_open3d("kernel")                    # doctest: +SKIP
    >>> o3d.visualization.draw(m)                    # doctest: +SKIP
    """
    import open3d as o3d

    if field not in FIELDS:
        raise ValueError(f"field must be one of {FIELDS}, got {field!r}")
    if markers not in MARKERS:
        raise ValueError(f"markers must be 'auto', 'none', 'source' or 'samples', got {markers!r}")
    _check_description(desc, field)
    md = desc.mesh
    v = np.asarray(md.vertices, dtype=np.float64)
    values, info = None, {"source": None}
    if field in ("texture", "sources"):
        if md.colors is None:
            if field == "texture":
                raise ValueError("field 'texture': the described mesh has no colours")
            colors = np.full((md.n, 3), _GREY)
        else:
            colors = np.asarray(md.colors, dtype=np.float64)
    else:
        values, info = field_values(desc, field, source=source, t=t, t0=t0)
        colors = _colorize(values, cmap or info["cmap"], info["vmin"] if vmin is None else vmin,
                           info["vmax"] if vmax is None else vmax)
    src = info["source"] if info["source"] is not None else source
    spheres = marker_geometries(desc, field, source=src, markers=markers)

    is_mesh = md.triangles.shape[0] > 0
    geom: o3d.geometry.TriangleMesh | o3d.geometry.PointCloud
    if is_mesh:
        geom = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v.copy()),
                                         o3d.utility.Vector3iVector(
                                             np.ascontiguousarray(md.triangles, dtype=np.int32)))
        geom.vertex_colors = o3d.utility.Vector3dVector(np.ascontiguousarray(colors))
        for s in spheres:
            geom += s
        if normals:
            geom.compute_vertex_normals()
    else:
        pts, cols = [v], [colors]
        for s in spheres:
            pts.append(np.asarray(s.vertices))
            cols.append(np.asarray(s.vertex_colors))
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(pts)))
        cloud.colors = o3d.utility.Vector3dVector(np.concatenate(cols))
        geom = cloud
    if not tensor:
        return geom
    out: o3d.t.geometry.TriangleMesh | o3d.t.geometry.PointCloud
    if isinstance(geom, o3d.geometry.TriangleMesh):
        out = o3d.t.geometry.TriangleMesh.from_legacy(geom)
        total, attributes = len(geom.vertices), out.vertex
    else:
        out = o3d.t.geometry.PointCloud.from_legacy(geom)
        total, attributes = len(geom.points), out.point
    if values is not None:
        raw = np.full((total, 1), np.nan, dtype=np.float32)
        raw[:md.n, 0] = values
        attributes[field] = o3d.core.Tensor(raw, o3d.core.float32, o3d.core.Device("CPU:0"))
    return out
