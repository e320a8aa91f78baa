"""Texture images (OBJ + MTL + PNG/JPG) -> vertex colours: the image averaged over each
vertex's Voronoi region.

The method needs one colour per vertex. When the colour lives in an image, a vertex takes the
mean of the image over its Voronoi region (Iglesias & Kimmel, Section 4): in every incident
triangle, the part closer to the vertex than to the other two corners. Each triangle is cut into
``N^2`` congruent sub-triangles (a barycentric grid); the centroid of each goes to its nearest
corner (Euclidean, in 3-D), carries the weight ``area / N^2`` and reads the image at its
interpolated texture coordinate with bilinear filtering. The vertex colour is the weighted mean
of the samples it received: a quadrature of the area-weighted image mean over its Voronoi region
(exact as ``N`` grows; for an obtuse triangle the nearest-corner cells are the true
restricted Voronoi cells).

Texture coordinates follow the OBJ convention: ``(0, 0)`` is the image's bottom-left corner;
Open3D's OBJ reader flips the image on load, so in memory row 0 holds ``v = 0`` and that is the
row order used here. Coordinates outside ``[0, 1]`` wrap around (repeat), as in OpenGL's default.
"""

from __future__ import annotations

import logging
import warnings

import numpy as np

from o3d_schrodinger.errors import InvalidTextureError, RepairWarning, user_stacklevel

__all__ = ["has_uv_texture", "texture_vertex_colors", "sample_image", "barycentric_grid",
           "texture_image"]

log = logging.getLogger(__name__)


def _images(mesh):
    return [np.asarray(img) for img in mesh.textures]


def has_uv_texture(mesh) -> bool:
    """True when an Open3D ``TriangleMesh`` has per-corner UVs and at least one non-empty image.

    Parameters
    ----------
    mesh : open3d.geometry.TriangleMesh

    Returns
    -------
    bool
    """
    if not (hasattr(mesh, "textures") and mesh.has_triangle_uvs()):
        return False
    return any(img.ndim >= 2 and img.size > 0 for img in _images(mesh))


def _as_image(img):
    """``(H, W, 3)`` image and the value of full intensity, from an 8/16-bit or float, grey,
    RGB or RGBA image. Integer images stay integers (a view where possible): the samples are
    converted to float after the lookup, so memory stays near the image's own size."""
    a = np.asarray(img)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[0] == 0 or a.shape[1] == 0:
        raise InvalidTextureError(f"texture image must be (H, W[, C]), got shape {a.shape}")
    if np.issubdtype(a.dtype, np.integer):
        scale = float(np.iinfo(a.dtype).max)
    else:
        a = np.clip(np.nan_to_num(a.astype(np.float32)), 0.0, 1.0)
        scale = 1.0
    if a.shape[2] < 3:
        a = np.repeat(a[:, :, :1], 3, axis=2)
    return a[:, :, :3], scale


def texture_image(img) -> tuple:
    """A texture image as :func:`sample_image` reads it, and the value of full intensity.

    Parameters
    ----------
    img : array_like
        ``(H, W)`` or ``(H, W, C)``: 8/16-bit or float, grey, RGB or RGBA.

    Returns
    -------
    image : (H, W, 3) ndarray
        Integer images stay integers (a view where possible).
    scale : float
        255 for 8 bits, 65535 for 16, 1 for float images (clipped to ``[0, 1]``).

    Raises
    ------
    InvalidTextureError
        Not an image.
    """
    return _as_image(img)


def _as_float_image(img) -> np.ndarray:
    """``(H, W, 3)`` float64 in ``[0, 1]`` (the whole image: for small images and tests)."""
    a, scale = _as_image(img)
    return a.astype(np.float64) / scale


def sample_image(image, uv, scale: float = 1.0) -> np.ndarray:
    """Bilinear lookup of ``image`` (``(H, W, 3)``, row 0 at ``v = 0``) at ``(p, 2)`` UVs,
    wrapping outside ``[0, 1]``; returns ``(p, 3)`` float64 divided by ``scale`` (255 for an
    8-bit image). Pixel centres sit at ``(x + 1/2) / W``.

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Any numeric dtype.
    uv : (p, 2) ndarray of float
        Texture coordinates ``(u, v)``.
    scale : float
        Divisor of the interpolated values.

    Returns
    -------
    (p, 3) float64
    """
    H, W = image.shape[:2]
    x = np.asarray(uv[:, 0]) * W - 0.5
    y = np.asarray(uv[:, 1]) * H - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    xa, xb = x0 % W, (x0 + 1) % W
    ya, yb = y0 % H, (y0 + 1) % H

    def px(r, c):
        return image[r, c].astype(np.float64)

    top = px(ya, xa) * (1 - fx) + px(ya, xb) * fx
    bottom = px(yb, xa) * (1 - fx) + px(yb, xb) * fx
    return (top * (1 - fy) + bottom * fy) / scale


def barycentric_grid(n: int) -> np.ndarray:
    """Barycentric coordinates ``(n^2, 3)`` of the centroids of the ``n^2`` congruent
    sub-triangles of a triangle cut by an ``n``-step grid.

    Parameters
    ----------
    n : int
        Grid steps per edge, >= 1.

    Returns
    -------
    (n^2, 3) float64
        Rows sum to 1.
    """
    pts = []
    for i in range(n):
        for j in range(n - i):
            pts.append(((i + 1 / 3) / n, (j + 1 / 3) / n))      # upward sub-triangle
            if i + j <= n - 2:
                pts.append(((i + 2 / 3) / n, (j + 2 / 3) / n))  # downward sub-triangle
    b = np.array(pts)
    return np.column_stack([1.0 - b.sum(axis=1), b])


def texture_vertex_colors(mesh, *, subdivisions: int = 4, chunk: int = 20000) -> np.ndarray:
    """Per-vertex colours ``(n, 3)`` in ``[0, 1]`` of an Open3D ``TriangleMesh`` with
    ``triangle_uvs`` ``(3m, 2)`` and ``textures`` (one image per material id).

    Parameters
    ----------
    mesh : open3d.geometry.TriangleMesh
        Vertices and triangles must already be valid (finite, indices in range).
    subdivisions : int
        ``N``: each triangle gives ``N^2`` samples.
    chunk : int
        Triangles processed at a time (bounds the memory of the samples).

    Returns
    -------
    (n, 3) float64
        Colours in ``[0, 1]``; 0 for vertices no triangle references.

    Raises
    ------
    InvalidTextureError
        UVs missing, mis-sized or not finite; no usable image.

    Notes
    -----
    Vertices none of whose triangles has an image get the mean colour of all samples (one
    :class:`RepairWarning`).
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    t = np.asarray(mesh.triangles, dtype=np.int64)
    uv = np.asarray(mesh.triangle_uvs, dtype=np.float64)
    m, n = t.shape[0], v.shape[0]
    if uv.shape != (3 * m, 2):
        raise InvalidTextureError(f"triangle_uvs must be (3 m, 2) = ({3 * m}, 2) for {m} triangles, "
                                  f"got shape {uv.shape}")
    if not np.all(np.isfinite(uv)):
        raise InvalidTextureError(f"{int((~np.isfinite(uv).all(axis=1)).sum())} texture coordinates "
                                  "are NaN or infinite")
    images = [(_as_image(img) if img.ndim >= 2 and img.size > 0 else None)
              for img in _images(mesh)]
    if not any(img is not None for img in images):
        raise InvalidTextureError("the mesh has texture coordinates but no non-empty texture image")
    ids = np.asarray(mesh.triangle_material_ids, dtype=np.int64)
    if ids.shape != (m,):
        ids = np.full(m, next(i for i, img in enumerate(images) if img is not None))
    uv = uv.reshape(m, 3, 2)
    bary = barycentric_grid(int(subdivisions))
    # copies of one position (Open3D splits vertices at UV seams) share one Voronoi region
    _, group = np.unique(v, axis=0, return_inverse=True)
    group = group.reshape(-1)
    sums = np.zeros((n, 3))
    weights = np.zeros(n)
    for start in range(0, m, chunk):
        tt = t[start:start + chunk]
        corners = v[tt]                                        # (c, 3, 3)
        e1 = corners[:, 1] - corners[:, 0]
        e2 = corners[:, 2] - corners[:, 0]
        area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
        pts = np.einsum("sk,ckd->csd", bary, corners)          # (c, s, 3)
        d2 = np.sum((pts[:, :, None, :] - corners[:, None, :, :]) ** 2, axis=3)
        owner = tt[np.arange(tt.shape[0])[:, None], np.argmin(d2, axis=2)]   # (c, s)
        suv = np.einsum("sk,ckd->csd", bary, uv[start:start + chunk])
        w = np.repeat((area / bary.shape[0])[:, None], bary.shape[0], axis=1)
        col = np.zeros(pts.shape)
        tid = ids[start:start + chunk]
        for mat in np.unique(tid):
            img = images[mat] if 0 <= mat < len(images) else None
            sel = tid == mat
            if img is None:
                w[sel] = 0.0
                continue
            col[sel] = sample_image(img[0], suv[sel].reshape(-1, 2),
                                    img[1]).reshape(-1, bary.shape[0], 3)
        np.add.at(sums, group[owner.reshape(-1)], (col * w[:, :, None]).reshape(-1, 3))
        np.add.at(weights, group[owner.reshape(-1)], w.reshape(-1))
    sums, weights = sums[group], weights[group]
    got = weights > 0
    colors = np.zeros((n, 3))                                  # unreferenced: dropped later
    colors[got] = sums[got] / weights[got, None]
    missing = np.flatnonzero(~got & (np.bincount(t.reshape(-1), minlength=n) > 0))
    if missing.size:
        colors[missing] = sums.sum(axis=0) / max(weights.sum(), 1e-300)
        warnings.warn(f"{missing.size} vertices have no textured triangle: given the mean texture "
                      "colour", RepairWarning, stacklevel=user_stacklevel())
    log.info("vertex colours from the texture image: %d vertices, %d samples per triangle",
             n, bary.shape[0])
    return np.clip(colors, 0.0, 1.0)
