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
``i`` of the output is ``desc.mesh.vertices[i]``; marker spheres are appended after those
vertices. Times are dimensionless, in the unit of ``t0`` (``t = t0 / lambda_u`` is the
signature's time, ``desc.params["t"]``).

Nothing here imports Open3D at module level, and the description is never modified.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FIELDS", "save_npz", "to_open3d", "marker_geometries", "field_values",
           "source_vertex", "MARKER_COLOR", "SAMPLE_COLOR"]


def save_npz(desc, path) -> None:
    """Write the ``.npz`` of ``describe -o``: ``signature``, ``eigenvalues``, ``samples``,
    ``potential``, ``intensity``, ``gradient``, ``vertex_map``, ``params`` (JSON) and
    ``timings`` (JSON), atomically (:func:`~o3d_schrodinger.files.write_atomically`).

    Parameters
    ----------
    desc : Description
    path : str or os.PathLike
        The file (written as given, ``.npz`` or not).

    Raises
    ------
    OutputFileError
        The file cannot be written (it names the file and the cause; nothing is left).
    """
    import json

    from o3d_schrodinger.files import write_atomically

    vertex_map = (desc.mesh.vertex_map if desc.mesh is not None
                  else np.arange(len(desc.potential)))
    with write_atomically(path, what="signature file") as fh:
        np.savez_compressed(
            fh, signature=desc.signature, eigenvalues=desc.eigenvalues, samples=desc.samples,
            potential=desc.potential, intensity=desc.intensity, gradient=desc.gradient,
            vertex_map=vertex_map, params=np.array(desc.params_json()),
            timings=np.array(json.dumps(desc.timings)))

FIELDS = ("texture", "potential", "kernel", "distance", "sources")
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


def source_vertex(desc, source=None) -> int:
    """Index in ``desc.mesh`` of the caller's vertex ``source`` (default: the first sample).

    Parameters
    ----------
    desc : Description
    source : int, optional
        Vertex index in the input that was described (before repairs).

    Returns
    -------
    int
        Index into ``desc.mesh.vertices``.

    Raises
    ------
    TypeError
        ``source`` not an integer (a bool included).
    ValueError
        ``source`` outside the input's vertices, or a vertex the repairs dropped.
    """
    md = desc.mesh
    if source is None:
        return int(desc.samples[0])
    if isinstance(source, bool) or not isinstance(source, (int, np.integer)):
        raise TypeError(f"source must be an integer vertex index, got {type(source).__name__}")
    n_in = md.n_input_vertices
    if not 0 <= source < n_in:
        raise ValueError(f"source must be a vertex index in [0, {n_in}), got {source}")
    inverse = md.inverse
    if inverse is None:
        return int(source)
    i = int(inverse[source])
    if i < 0:
        raise ValueError(f"source {source}: that vertex was dropped while repairing the mesh "
                         f"({'; '.join(md.repairs)})")
    return i


def _check_description(desc, field):
    if getattr(desc, "mesh", None) is None:
        raise ValueError("the description holds no mesh (desc.mesh is None); describe keeps it")
    if field in ("kernel", "distance") and desc.eigenvectors is None:
        raise ValueError(f"field {field!r} needs the eigenvectors: describe with "
                         "keep_eigenvectors=True")


def field_values(desc, field, *, source=None, t=None):
    """Per-vertex values of ``field`` and how to colour them.

    Parameters
    ----------
    desc : Description
    field : {"potential", "kernel", "distance"}
    source : int, optional
        See :func:`source_vertex`.
    t : float, optional
        Dimensionless time (unit of ``t0``); default the signature's ``t0``.

    Returns
    -------
    values : (n,) float64
    info : dict
        ``label`` (with units), ``cmap``, ``vmin``, ``vmax``, ``source`` (index in ``desc.mesh``
        or None) and ``t`` (dimensionless, or None).

    Notes
    -----
    The kernel is computed with the shift ``exp(lambda_1 t)`` (no underflow under a strong
    potential) and divided by its maximum, so it reads as "fraction of the peak"; the distance
    is divided by the RMS diffusion distance over all vertex pairs (the histogram's unit).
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
                       vmax=top if top > 0 else None, source=None, t=None)
    if field not in ("kernel", "distance"):
        raise ValueError(f"field must be one of {FIELDS}, got {field!r}")
    tt = float(params["t0"] if t is None else t)
    if not (np.isfinite(tt) and tt > 0):
        raise ValueError(f"t must be positive and finite, got {t!r}")
    src = source_vertex(desc, source)
    vals, vecs = desc.eigenvalues, desc.eigenvectors
    if field == "kernel":
        h = heat_kernel(vals, vecs, np.array([src]), tt / unit, shifted=True)[0]
        top = float(np.abs(h).max())
        h = h / top if top > 0 else h
        return h, dict(label="h_t(s, x) / max_x", cmap=_CMAPS[field], vmin=0.0, vmax=1.0,
                       source=src, t=tt)
    d = diffusion_distances(vals, vecs, np.array([src]), tt / unit)[0]
    scale = rms_distance(vals, vecs, tt / unit)
    d = d / scale if scale > 0 else d
    top = float(np.percentile(d, ROBUST_PERCENTILE))
    return d, dict(label="d_t(s, x) / RMS distance", cmap=_CMAPS[field], vmin=0.0,
                   vmax=top if top > 0 else None, source=src, t=tt)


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


def marker_geometries(desc, field: str = "kernel", *, source=None, markers: str = "auto") -> list:
    """The marker spheres of a field, as separate Open3D meshes to draw beside the geometry
    (``o3d.visualization.draw([d.to_open3d("kernel"), *d.markers("kernel")])``).

    Parameters
    ----------
    desc : Description
    field : {"texture", "potential", "kernel", "distance", "sources"}
    source : int, optional
        As for :func:`to_open3d`.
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
    if markers not in ("auto", "none", "source", "samples"):
        raise ValueError(f"markers must be 'auto', 'none', 'source' or 'samples', got {markers!r}")
    if markers == "auto":
        markers = {"sources": "samples", "kernel": "source", "distance": "source"}.get(field, "none")
    v = np.asarray(desc.mesh.vertices, dtype=np.float64)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) or 1.0
    if markers == "source":
        return [_sphere(o3d, v[source_vertex(desc, source)], SOURCE_RADIUS * diag, MARKER_COLOR)]
    if markers == "samples":
        return [_sphere(o3d, v[i], SAMPLE_RADIUS * diag, SAMPLE_COLOR) for i in desc.samples]
    return []


def to_open3d(desc, field: str = "texture", *, source=None, t=None, tensor: bool = False,
              markers: str = "none", cmap=None, vmin=None, vmax=None, normals: bool = True):
    """An Open3D mesh (or point cloud) coloured by one field of a description.

    Parameters
    ----------
    desc : Description
        From :func:`~o3d_schrodinger.pipeline.describe` (a mesh or a point cloud).
    field : {"texture", "potential", "kernel", "distance", "sources"}
        What the vertex colours show (module docstring).
    source : int, optional
        Source vertex of ``kernel`` and ``distance``, as an index in the described input;
        default the signature's first farthest-point sample.
    t : float, optional
        Dimensionless time of ``kernel`` and ``distance`` (unit of ``t0``); default ``t0``.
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
    if markers not in ("auto", "none", "source", "samples"):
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
        values, info = field_values(desc, field, source=source, t=t)
        colors = _colorize(values, cmap or info["cmap"], info["vmin"] if vmin is None else vmin,
                           info["vmax"] if vmax is None else vmax)
    src = info["source"] if info["source"] is not None else source
    spheres = marker_geometries(desc, field, source=src, markers=markers)

    is_mesh = md.triangles.shape[0] > 0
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
        geom = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(pts)))
        geom.colors = o3d.utility.Vector3dVector(np.concatenate(cols))
    if not tensor:
        return geom
    out = (o3d.t.geometry.TriangleMesh if is_mesh else o3d.t.geometry.PointCloud).from_legacy(geom)
    if values is not None:
        total = len(geom.vertices) if is_mesh else len(geom.points)
        raw = np.full((total, 1), np.nan, dtype=np.float32)
        raw[:md.n, 0] = values
        (out.vertex if is_mesh else out.point)[field] = o3d.core.Tensor(raw)
    return out
