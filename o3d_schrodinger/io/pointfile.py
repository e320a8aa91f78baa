"""The readers of point-cloud files, one per format: PLY by our own reader
(:func:`~o3d_schrodinger.io.plyoff.read_ply`, colours scaled by their stored type), the others
by Open3D after a check of the header against the file's size (a hostile count would make Open3D
allocate gigabytes). Which reader reads which suffix is :mod:`~o3d_schrodinger.io.formats`'s
table. Each returns an ``open3d.geometry.PointCloud`` with the file's colours (and, for the
formats Open3D reads, its normals), or raises :class:`~o3d_schrodinger.errors.MeshFileError`
naming the file.
"""

from __future__ import annotations

from pathlib import Path

from o3d_schrodinger.errors import MeshFileError
from o3d_schrodinger.io.meshfile import check_ply_size, existing_file, native_output_captured
from o3d_schrodinger.io.plyoff import ply_header, read_ply

__all__ = ["read_ply_points", "read_pcd", "read_xyz", "read_pts", "read_points_with_open3d",
           "ply_holds_points"]


def ply_holds_points(path) -> bool:
    """Whether a PLY file's header declares vertices and no faces (an unreadable header: False,
    the mesh reader reports the bad file).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    bool
    """
    p = Path(path)
    if not (p.is_file() and p.stat().st_size > 0):
        return False
    try:
        info = ply_header(p)
    except MeshFileError:
        return False
    return info.get("vertex", 0) > 0 and not info.get("face", 0)


def read_ply_points(path):
    """The points (and colours) of a PLY file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.PointCloud
    """
    import open3d as o3d

    p = existing_file(path)
    check_ply_size(p, p.stat().st_size, ply_header(p))
    data = read_ply(p)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(data["vertices"]))
    if data["colors"] is not None:
        cloud.colors = o3d.utility.Vector3dVector(data["colors"])
    if len(cloud.points) == 0:
        raise MeshFileError(f"{p}: not a point cloud (0 points)")
    return cloud


def _open3d_points(p: Path):
    import open3d as o3d

    with native_output_captured():
        try:
            # Open3D's stubs name os.PathLike; its readers take a str as well
            cloud = o3d.io.read_point_cloud(str(p))  # type: ignore[arg-type]
        except Exception as exc:  # Open3D raises RuntimeError for unknown formats
            raise MeshFileError(f"{p}: cannot be read as a point cloud ({exc})") from exc
    if len(cloud.points) == 0:
        raise MeshFileError(f"{p}: not a point cloud, or unreadable (Open3D read 0 points)")
    return cloud


def _head_lines(p: Path) -> list:
    with open(p, "rb") as fh:
        return fh.read(4096).decode("ascii", "replace").splitlines()


def _refuse_short(p: Path, need: int, declared) -> None:
    if need > p.stat().st_size:
        raise MeshFileError(f"{p}: truncated or corrupt ({p.stat().st_size} bytes cannot hold the "
                            f"{declared} points its header declares)")


def read_pcd(path):
    """A PCD file by Open3D, its ``POINTS`` count checked against its size first.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.PointCloud
    """
    p = existing_file(path)
    lines = _head_lines(p)
    fields = {ln.split()[0].upper(): ln.split()[1:] for ln in lines if ln.split()}
    need = 0
    try:
        declared = int(fields.get("POINTS", ["0"])[0])
        data = fields.get("DATA", ["ascii"])[0].lower()
        if data == "ascii":
            need = 2 * len(fields.get("FIELDS", ["x"])) * declared
        elif data == "binary":
            sizes = [int(a) * int(b) for a, b in zip(fields.get("SIZE", []), fields.get("COUNT", []))]
            need = sum(sizes) * declared
    except ValueError:
        raise MeshFileError(f"{p}: corrupt PCD header") from None
    _refuse_short(p, need, declared)
    return _open3d_points(p)


def read_pts(path):
    """A PTS file by Open3D, the count on its first line (when there is one) checked against
    its size first.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.PointCloud
    """
    p = existing_file(path)
    lines = _head_lines(p)
    if lines and lines[0].strip().isdigit():
        declared = int(lines[0].strip())
        _refuse_short(p, 6 * declared, declared)   # "0 0 0\n" per point at least
    return _open3d_points(p)


def read_xyz(path):
    """An XYZ-family file (``.xyz``, ``.xyzn``, ``.xyzrgb``) by Open3D.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.PointCloud
    """
    return _open3d_points(existing_file(path))


def read_points_with_open3d(path):
    """The points of any other file Open3D reads as a point cloud.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    open3d.geometry.PointCloud
    """
    return _open3d_points(existing_file(path))
