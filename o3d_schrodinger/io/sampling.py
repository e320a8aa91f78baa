"""Textured Open3D meshes as coloured vertices and coloured point clouds.

Open3D keeps a UV texture on a mesh (``triangle_uvs`` and ``textures``, or the tensor API's
``triangle.texture_uvs`` and the material's ``albedo`` map) but its samplers
(``sample_points_uniformly``, ``sample_points_poisson_disk``) and most of its filters read the
vertex colours only, so the texture is dropped. Two functions close the gap:

* :func:`vertex_colors`: the colour of each vertex, baked from the texture as
  :func:`~o3d_schrodinger.describe` does it (the image averaged over the vertex's Voronoi
  region, :mod:`~o3d_schrodinger.io.uvtexture`), or the vertex colours when the mesh has them;
* :func:`sample_points`: points on the surface, area-weighted (uniform) or Poisson-disk (blue
  noise, Open3D's sample elimination on a coloured uniform set), each coloured by the texture
  at its own texture coordinate (bilinear lookup; interpolated vertex colours without a
  texture), as an Open3D point cloud.

For an OBJ + MTL + image scan::

    mesh = o3d.io.read_triangle_mesh("scan.obj")
    mesh.vertex_colors = o3d.utility.Vector3dVector(o3s.vertex_colors(mesh))  # baked
    cloud = o3s.sample_points(mesh, 100_000, method="poisson")               # coloured points
"""

from __future__ import annotations

import os
import sys
import warnings
from types import SimpleNamespace
from typing import Any

import numpy as np

from o3d_schrodinger.errors import (InvalidMeshError, InvalidTextureError, RepairWarning,
                                    user_stacklevel)
from o3d_schrodinger.types import SamplingMethod

__all__ = ["vertex_colors", "sample_points", "SAMPLING_METHODS"]

#: What :func:`sample_points` can do: area-weighted uniform samples, or Poisson-disk samples.
SAMPLING_METHODS = ("uniform", "poisson")


def _textured(mesh: Any) -> SimpleNamespace:
    """The arrays of an Open3D mesh (legacy or tensor) or a mesh file: ``vertices`` ``(n, 3)``,
    ``triangles`` ``(m, 3)``, ``colors`` ``(n, 3)`` or None, ``uvs`` ``(m, 3, 2)`` or None,
    ``images`` (one ``(image, scale)`` or None per material), ``ids`` ``(m,)``, ``normals``
    ``(n, 3)`` or None."""
    from o3d_schrodinger.io.checks import validate_arrays
    from o3d_schrodinger.io.o3d_tensor import albedo_image, class_path, is_tensor_mesh
    from o3d_schrodinger.io.uvtexture import texture_image

    if isinstance(mesh, (str, os.PathLike)):
        from o3d_schrodinger.io.formats import read_mesh_file

        mesh = read_mesh_file(mesh)
    o3d = sys.modules.get("open3d")
    if o3d is not None and is_tensor_mesh(mesh):
        m = mesh.cpu() if hasattr(mesh, "cpu") else mesh
        uvs = m.triangle["texture_uvs"].numpy() if "texture_uvs" in m.triangle else None
        image = albedo_image(m)
        images = [None if image is None else texture_image(image)]
        colors = None
        if "colors" in m.vertex:
            raw = m.vertex["colors"].numpy()
            colors = (raw.astype(np.float64) / float(np.iinfo(raw.dtype).max)
                      if np.issubdtype(raw.dtype, np.integer) else raw.astype(np.float64))
        normals = m.vertex["normals"].numpy().astype(np.float64) if "normals" in m.vertex else None
        v, t = m.vertex["positions"].numpy(), (m.triangle["indices"].numpy()
                                               if "indices" in m.triangle else np.zeros((0, 3)))
        ids = np.zeros(len(t), dtype=np.int64)
    elif o3d is not None and isinstance(mesh, o3d.geometry.TriangleMesh):
        v, t = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
        uvs = np.asarray(mesh.triangle_uvs) if mesh.has_triangle_uvs() else None
        images = [(texture_image(np.asarray(img)) if np.asarray(img).ndim >= 2
                   and np.asarray(img).size else None) for img in mesh.textures]
        colors = np.asarray(mesh.vertex_colors, dtype=np.float64) if mesh.has_vertex_colors() \
            else None
        normals = np.asarray(mesh.vertex_normals, dtype=np.float64) \
            if mesh.has_vertex_normals() else None
        ids = np.asarray(mesh.triangle_material_ids, dtype=np.int64)
        if ids.shape != (len(t),):
            ids = np.zeros(len(t), dtype=np.int64)
    else:
        raise TypeError("expected an open3d.geometry.TriangleMesh, an open3d.t.geometry."
                        f"TriangleMesh or a mesh file path, got {class_path(mesh)}")
    v, t = validate_arrays(np.asarray(v, dtype=np.float64), np.asarray(t), source="mesh")
    m = len(t)
    if uvs is not None:
        uvs = np.asarray(uvs, dtype=np.float64)
        if uvs.size != 6 * m:
            raise InvalidTextureError(f"texture coordinates must be 3 per triangle ({3 * m}), "
                                      f"got {uvs.size // 2}")
        uvs = uvs.reshape(m, 3, 2)
        if not np.all(np.isfinite(uvs)):
            raise InvalidTextureError("some texture coordinates are NaN or infinite")
        if not any(img is not None for img in images):
            uvs = None                      # coordinates without an image: no texture
    if colors is not None and colors.shape != v.shape:
        colors = None                       # a wrong count: not this mesh's colours
    if normals is not None and normals.shape != v.shape:
        normals = None
    return SimpleNamespace(vertices=v, triangles=t, colors=colors, uvs=uvs, images=images,
                           ids=ids, normals=normals)


def vertex_colors(mesh: Any, *, from_texture: bool | None = None,
                  subdivisions: int = 4) -> np.ndarray:
    """The colour of each vertex of an Open3D mesh, baked from its UV texture when it has one.

    Parameters
    ----------
    mesh : open3d.geometry.TriangleMesh, open3d.t.geometry.TriangleMesh or path
        A mesh with a UV texture (``triangle_uvs`` and ``textures``; the tensor API's
        ``triangle.texture_uvs`` and the material's ``albedo``) or vertex colours; a file is
        read as :func:`~o3d_schrodinger.describe` reads it (OBJ + MTL + image, glTF, PLY).
    from_texture : bool, optional
        None (default): as :func:`~o3d_schrodinger.describe` chooses, the vertex colours when
        the mesh has them, else the texture; True: the texture; False: the vertex colours.
    subdivisions : int
        Samples per triangle edge of the Voronoi quadrature (``N^2`` per triangle;
        :func:`~o3d_schrodinger.io.uvtexture.texture_vertex_colors`).

    Returns
    -------
    (n, 3) float64
        In ``[0, 1]``, one row per vertex of ``mesh`` (its own indices: nothing is merged or
        dropped), ready for ``mesh.vertex_colors = open3d.utility.Vector3dVector(...)``.

    Raises
    ------
    InvalidTextureError
        No colours of the kind asked for (no texture image, or no vertex colours).
    TypeError
        Not an Open3D triangle mesh or a path.
    """
    from o3d_schrodinger.io.uvtexture import texture_vertex_colors

    tex = _textured(mesh)
    use_texture = (tex.colors is None) if from_texture is None else bool(from_texture)
    if not use_texture:
        if tex.colors is None:
            raise InvalidTextureError("the mesh has no vertex colours (from_texture=False)")
        return np.clip(tex.colors, 0.0, 1.0)
    if tex.uvs is None:
        raise InvalidTextureError("the mesh has no UV texture (texture coordinates and an image)"
                                  + ("" if tex.colors is None else "; it has vertex colours: "
                                     "from_texture=False or None returns them"))
    legacy_like = SimpleNamespace(vertices=tex.vertices, triangles=tex.triangles,
                                  triangle_uvs=tex.uvs.reshape(-1, 2), triangle_material_ids=tex.ids,
                                  textures=[np.zeros((0, 0, 3)) if img is None else img[0]
                                            for img in tex.images])
    return texture_vertex_colors(legacy_like, subdivisions=int(subdivisions))


def _uniform(tex: SimpleNamespace, n: int,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` area-weighted points: triangle indices and barycentric coordinates."""
    v, t = tex.vertices, tex.triangles
    area = 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)
    total = float(area.sum())
    if not total > 0:
        raise InvalidMeshError("the mesh has no area to sample")
    tri = rng.choice(len(t), size=n, p=area / total)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.column_stack([1.0 - s, s * (1.0 - r2), s * r2])
    return tri, bary


def _colours(tex: SimpleNamespace, tri: np.ndarray, bary: np.ndarray) -> np.ndarray | None:
    """The colour of each sample: the texture at its interpolated UV (bilinear), else the
    interpolated vertex colours, else None."""
    from o3d_schrodinger.io.uvtexture import sample_image

    if tex.uvs is None:
        if tex.colors is None:
            return None
        return np.einsum("pk,pkc->pc", bary, tex.colors[tex.triangles[tri]])
    uv = np.einsum("pk,pkd->pd", bary, tex.uvs[tri])
    out = np.full((len(tri), 3), np.nan)
    mats = tex.ids[tri]
    for mat in np.unique(mats):
        img = tex.images[mat] if 0 <= mat < len(tex.images) else None
        if img is None:
            continue
        sel = mats == mat
        out[sel] = sample_image(img[0], uv[sel], img[1])
    missing = np.isnan(out[:, 0])
    if missing.any():
        fill = np.nanmean(out, axis=0) if (~missing).any() else np.full(3, 0.5)
        out[missing] = fill
        warnings.warn(f"{int(missing.sum())} samples lie on triangles without a texture image: "
                      "given the mean texture colour", RepairWarning, stacklevel=user_stacklevel())
    return np.clip(out, 0.0, 1.0)


def _normals(tex: SimpleNamespace, tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    v, t = tex.vertices, tex.triangles
    if tex.normals is not None:
        nrm = np.einsum("pk,pkd->pd", bary, tex.normals[t[tri]])
    else:
        nrm = np.cross(v[t[tri, 1]] - v[t[tri, 0]], v[t[tri, 2]] - v[t[tri, 0]])
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    return nrm / np.where(length > 0, length, 1.0)


def sample_points(mesh: Any, n: int, *, method: SamplingMethod = "uniform", seed: int | None = 0,
                  normals: bool = True, init_factor: float = 5.0, tensor: bool = False) -> Any:
    """Points on a textured mesh, coloured by the texture at each point.

    Parameters
    ----------
    mesh : open3d.geometry.TriangleMesh, open3d.t.geometry.TriangleMesh or path
        A mesh with a UV texture or vertex colours (without either the points have no
        colours), as for :func:`vertex_colors`.
    n : int
        Number of points.
    method : {"uniform", "poisson"}
        ``"uniform"``: independent samples, each triangle chosen with probability proportional
        to its area and a uniform point inside it. ``"poisson"``: Poisson-disk samples (blue
        noise, about equally spaced), Open3D's sample elimination (Yuksel 2015,
        ``sample_points_poisson_disk``) run on ``init_factor * n`` coloured uniform samples,
        so the colours come from the texture too.
    seed : int or None
        Seed of the uniform samples (None: fresh entropy); the same seed gives the same points.
    normals : bool
        Give each point a normal: the mesh's vertex normals interpolated when it has them, else
        its triangle's normal.
    init_factor : float
        Uniform samples per Poisson-disk sample (``method="poisson"``), at least 1.
    tensor : bool
        Return an ``open3d.t.geometry.PointCloud`` instead of a legacy one.

    Returns
    -------
    open3d.geometry.PointCloud or open3d.t.geometry.PointCloud
        ``n`` points with colours in ``[0, 1]`` (the texture's bilinear value at the point's
        interpolated texture coordinate; the vertex colours interpolated without a texture)
        and, with ``normals``, unit normals.

    Raises
    ------
    ValueError
        ``n`` not a positive integer, an unknown ``method``, ``init_factor < 1``.
    InvalidMeshError
        A mesh without triangles or area.

    Examples
    --------
    >>> import open3d as o3d
    >>> mesh = o3d.geometry.TriangleMesh.create_sphere(1.0, 20)
    >>> _ = mesh.paint_uniform_color([0.2, 0.5, 0.8])
    >>> cloud = sample_points(mesh, 1000, method="poisson")
    >>> len(cloud.points), cloud.has_colors(), cloud.has_normals()
    (1000, True, True)
    """
    import open3d as o3d

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if method not in SAMPLING_METHODS:
        raise ValueError(f"method must be one of {SAMPLING_METHODS}, got {method!r}")
    if isinstance(init_factor, bool) or not (np.isfinite(init_factor) and init_factor >= 1):
        raise ValueError(f"init_factor must be a number >= 1, got {init_factor!r}")
    tex = _textured(mesh)
    rng = np.random.default_rng(seed)
    count = int(n) if method == "uniform" else int(np.ceil(init_factor * n))
    tri, bary = _uniform(tex, count, rng)
    points = np.einsum("pk,pkd->pd", bary, tex.vertices[tex.triangles[tri]])
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    colours = _colours(tex, tri, bary)
    if colours is not None:
        cloud.colors = o3d.utility.Vector3dVector(colours)
    if normals or method == "poisson":  # the elimination keeps what the candidates carry
        cloud.normals = o3d.utility.Vector3dVector(_normals(tex, tri, bary))
    if method == "poisson":
        legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(tex.vertices),
                                           o3d.utility.Vector3iVector(tex.triangles))
        cloud = legacy.sample_points_poisson_disk(int(n), pcl=cloud)
        if not normals:
            cloud.normals = o3d.utility.Vector3dVector(np.zeros((0, 3)))
    if tensor:
        return o3d.t.geometry.PointCloud.from_legacy(cloud)
    return cloud
