"""Open3D's tensor API at the edge: ``open3d.t.geometry`` meshes and point clouds -> arrays.

Open3D has two geometry APIs: the legacy ``open3d.geometry`` classes and the tensor classes of
``open3d.t.geometry`` that Open3D recommends for new code. :func:`~o3d_schrodinger.io.mesh.as_mesh`
and :func:`~o3d_schrodinger.io.cloud.as_points` accept both; this module turns a tensor
geometry into the plain arrays those functions check, and nothing else.

What is read
------------
* ``TriangleMesh``: ``vertex.positions`` ``(n, 3)``, ``triangle.indices`` ``(m, 3)`` and, when
  present, ``vertex.colors`` ``(n, 3)``. Without vertex colours, a UV texture (per-corner
  ``triangle.texture_uvs`` ``(m, 3, 2)`` and the material's ``albedo`` map, as
  ``open3d.t.io.read_triangle_mesh`` loads an OBJ + MTL + image) becomes vertex colours by the
  same Voronoi-region means as for legacy meshes (:mod:`~o3d_schrodinger.io.uvtexture`).
* ``PointCloud``: ``point.positions`` ``(n, 3)`` and, when present, ``point.colors``.

Colours stored as ``UInt8`` or ``UInt16`` are divided by their type's maximum; other integer
types (``Int32``, ``Int64``: NumPy's default integer) have no colour scale and are an error that
says how to store them; float colours are taken as they are (and must lie in ``[0, 1]``). Tensors on another device are
copied to the CPU. The caller's geometry is never modified: every array is a copy.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from o3d_schrodinger.errors import InvalidMeshError, InvalidTextureError

__all__ = ["class_path", "is_tensor_mesh", "is_tensor_point_cloud", "tensor_mesh_arrays",
           "tensor_point_arrays", "albedo_image"]


def class_path(obj) -> str:
    """Full class path of ``obj``, e.g. ``"open3d.cpu.pybind.t.geometry.TriangleMesh"``.

    Error messages use it so that the legacy and the tensor ``TriangleMesh`` (same short name)
    are told apart.

    Parameters
    ----------
    obj : object

    Returns
    -------
    str
        ``module.QualifiedName``, or the bare qualified name for a builtin type.
    """
    cls = type(obj)
    module = getattr(cls, "__module__", None)
    return f"{module}.{cls.__qualname__}" if module and module != "builtins" else cls.__qualname__


def _tensor_types():
    try:
        import open3d as o3d
        return o3d.t.geometry.TriangleMesh, o3d.t.geometry.PointCloud
    except (ImportError, AttributeError):  # pragma: no cover - open3d >= 0.18 is a dependency
        return (), ()


def is_tensor_mesh(obj) -> bool:
    """True for an ``open3d.t.geometry.TriangleMesh``.

    Parameters
    ----------
    obj : object

    Returns
    -------
    bool
        False as well when Open3D's tensor API is unavailable.
    """
    mesh_type, _ = _tensor_types()
    return bool(mesh_type) and isinstance(obj, mesh_type)


def is_tensor_point_cloud(obj) -> bool:
    """True for an ``open3d.t.geometry.PointCloud``.

    Parameters
    ----------
    obj : object

    Returns
    -------
    bool
        False as well when Open3D's tensor API is unavailable.
    """
    _, cloud_type = _tensor_types()
    return bool(cloud_type) and isinstance(obj, cloud_type)


def _cpu(geometry):
    if getattr(geometry, "is_cpu", True):
        return geometry
    import open3d as o3d

    return geometry.to(o3d.core.Device("CPU:0"))


def _numpy(tensor_map, key):
    """``tensor_map[key]`` as a NumPy copy, or None when the attribute is absent."""
    if key not in tensor_map:
        return None
    return np.array(tensor_map[key].numpy(), copy=True)


#: Integer colour types with a scale: 8-bit and 16-bit, divided by their maximum.
SCALED_COLOR_TYPES = (np.uint8, np.uint16)


def _colors(raw, what):
    if raw is None:
        return None
    if np.issubdtype(raw.dtype, np.integer):
        if raw.dtype in SCALED_COLOR_TYPES:
            return raw.astype(np.float64) / float(np.iinfo(raw.dtype).max)
        # Int32 / Int64 (NumPy's default integer) have no colour scale: dividing by 2**63 - 1
        # would make 0-255 values black (V ~ 1e-17), so say how to store them
        lo, hi = (int(raw.min()), int(raw.max())) if raw.size else (0, 0)
        attr = what.split(": ")[-1]
        owner = "mesh" if attr.startswith("vertex") else "cloud"
        looks = (" (they look 8-bit: store them as UInt8, e.g. "
                 f"{owner}.{attr} = o3d.core.Tensor(c.astype(np.uint8)))"
                 if 0 <= lo and hi <= 255 else "")
        raise InvalidTextureError(f"{what} of dtype {raw.dtype}: integer colours are read as "
                                  "UInt8 (divided by 255) or UInt16 (by 65535) only; these lie "
                                  f"in [{lo}, {hi}]{looks}, or give float colours in [0, 1]")
    if not np.issubdtype(raw.dtype, np.floating):
        raise InvalidMeshError(f"{what} must be float in [0, 1] or an integer type, got dtype "
                               f"{raw.dtype}")
    return raw.astype(np.float64)


def _albedo(mesh):
    """The material's albedo image ``(H, W, C)`` with row 0 at ``v = 0``, or None."""
    material = mesh.material
    if not material.is_valid() or "albedo" not in material.texture_maps:
        return None
    image = np.asarray(material.texture_maps["albedo"].as_tensor().numpy())
    if image.ndim < 2 or image.size == 0:
        return None
    # open3d.t.io keeps the file's row order (row 0 = top = v 1); the legacy reader flips it
    return np.ascontiguousarray(image[::-1])


def albedo_image(mesh):
    """The albedo texture of an ``open3d.t.geometry.TriangleMesh``, rows in the order the
    legacy reader gives them (row 0 at ``v = 0``).

    Parameters
    ----------
    mesh : open3d.t.geometry.TriangleMesh

    Returns
    -------
    (H, W, C) ndarray or None
        None without a material or an albedo map.
    """
    return _albedo(mesh)


def tensor_mesh_arrays(mesh):
    """``(vertices, triangles, colors)`` copies of an ``open3d.t.geometry.TriangleMesh``.

    Parameters
    ----------
    mesh : open3d.t.geometry.TriangleMesh

    Returns
    -------
    vertices : (n, 3) float64
    triangles : (m, 3) int64, or the raw indices if they have another shape (the checks in
        :func:`~o3d_schrodinger.io.mesh.check_mesh` then name it)
    colors : (n, 3) float64 or None
        ``vertex.colors``, else the UV texture's Voronoi means, else None.

    Raises
    ------
    InvalidMeshError
        No ``positions``, or colours of a non-numeric type.
    """
    mesh = _cpu(mesh)
    vertices = _numpy(mesh.vertex, "positions")
    if vertices is None:
        raise InvalidMeshError("open3d.t.geometry.TriangleMesh has no vertex.positions")
    triangles = _numpy(mesh.triangle, "indices")
    if triangles is None:
        triangles = np.zeros((0, 3), dtype=np.int64)
    colors = _colors(_numpy(mesh.vertex, "colors"), "<t.geometry.TriangleMesh>: vertex.colors")
    uvs = _numpy(mesh.triangle, "texture_uvs")
    if colors is None and uvs is not None:
        image = _albedo(mesh)
        if image is not None:
            from o3d_schrodinger.io.checks import validate_arrays
            from o3d_schrodinger.io.uvtexture import texture_vertex_colors

            v, t = validate_arrays(vertices, triangles, source="<t.geometry.TriangleMesh>")
            legacy_like = SimpleNamespace(vertices=v, triangles=t, textures=[image],
                                          triangle_uvs=uvs.reshape(-1, 2),
                                          triangle_material_ids=np.zeros(len(t), dtype=np.int64))
            colors = texture_vertex_colors(legacy_like)
    return vertices.astype(np.float64, copy=False), triangles, colors


def tensor_point_arrays(cloud):
    """``(points, colors)`` copies of an ``open3d.t.geometry.PointCloud``.

    Parameters
    ----------
    cloud : open3d.t.geometry.PointCloud

    Returns
    -------
    points : (n, 3) float64
    colors : (n, 3) float64 or None
    """
    cloud = _cpu(cloud)
    points = _numpy(cloud.point, "positions")
    if points is None:
        points = np.zeros((0, 3))
    colors = _colors(_numpy(cloud.point, "colors"), "<t.geometry.PointCloud>: point.colors")
    return points.astype(np.float64, copy=False), colors
