"""The embedded data set: procedural textured tube creatures in near-isometric poses.

Made in code, deterministic, no download. Every shape is a closed tube (genus 0) swept along a
centre line of fixed length with a class-specific radius profile and rounded end caps. A pose
bends the centre line at a few *joints* (smooth bumps of curvature) without stretching it, so
the surface metric changes only by the factor ``1 - kappa r cos(theta)`` near a joint: surface
distances stay nearly unchanged (near-isometric poses, as in TOSCA). Within a class every pose
has the same vertex order and the same colour per vertex (texture painted once in the tube's
own coordinates).

Classes (4 poses each by default):

=========== ====================================== ===========================================
class       geometry                               texture
=========== ====================================== ===========================================
horse       thick torso, thin neck, head bulge     smooth brown, lighter belly (weak gradient)
zebra       *exactly* the horse geometry and poses black/white stripes across the body
snake       long, thin, tapering                   yellow diamonds on green
caterpillar segmented (periodic bulges)            green with yellow bands on the segments
fish        spindle                                orange with dark spots
gourd       two bulbs and a waist                  smooth yellow-green gradient
=========== ====================================== ===========================================

``horse`` and ``zebra`` differ only in texture: with ``V = 0`` their signatures are identical
pose by pose, and only a texture potential can tell them apart.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Shape", "embedded_dataset", "write_dataset", "CLASSES", "tube_mesh"]

#: Class names in the order :func:`embedded_dataset` returns them.
CLASSES = ("horse", "zebra", "snake", "caterpillar", "fish", "gourd")


@dataclass(frozen=True, eq=False)
class Shape:
    """One textured triangle mesh of the embedded data set.

    Attributes
    ----------
    name : str
        File stem, e.g. ``"zebra2"``.
    label : str
        Class name.
    vertices : (n, 3) ndarray of float64
    triangles : (m, 3) ndarray of int32
    colors : (n, 3) ndarray of float64 in [0, 1]
    """

    name: str
    label: str
    vertices: np.ndarray
    triangles: np.ndarray
    colors: np.ndarray

    def to_open3d(self):
        """An ``open3d.geometry.TriangleMesh`` with vertex colours (a new object each call)."""
        import open3d as o3d

        m = o3d.geometry.TriangleMesh()
        m.vertices = o3d.utility.Vector3dVector(np.ascontiguousarray(self.vertices, dtype=np.float64))
        m.triangles = o3d.utility.Vector3iVector(np.ascontiguousarray(self.triangles, dtype=np.int32))
        m.vertex_colors = o3d.utility.Vector3dVector(np.ascontiguousarray(self.colors, dtype=np.float64))
        return m


# --------------------------------------------------------------------------- geometry
def _cap(u, length, a):
    """Hemispherical end caps of radius ``a``: 1 in the middle, ``sqrt(1 - (1 - d/a)^2)`` near an end."""
    d = np.minimum(u, length - u)
    x = np.clip(1.0 - d / a, 0.0, 1.0)
    return np.sqrt(np.maximum(1.0 - x * x, 0.0))


def _centre_line(length, joints, steps=1500):
    """Arc-length parametrised centre line bent at ``joints``.

    ``joints`` is a list of ``(position u, width, up angle, side angle)``: the tangent turns by
    the angles (radians) about the local side / up axes, spread as a Gaussian of ``width``.
    Returns ``u (steps+1,)``, ``points``, ``up`` and ``side`` frames ``(steps+1, 3)``.
    """
    u = np.linspace(0.0, length, steps + 1)
    du = u[1] - u[0]
    k_up = np.zeros_like(u)
    k_side = np.zeros_like(u)
    for pos, width, up, side in joints:
        g = np.exp(-0.5 * ((u - pos) / width) ** 2) / (width * math.sqrt(2.0 * math.pi))
        k_up += up * g
        k_side += side * g
    # plain floats: a 3-vector loop is ~50x faster without NumPy's per-call overhead
    T, N, B = [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]   # tangent, up, side = T x N
    frames = np.empty((u.size, 3, 3))
    for i in range(u.size):
        frames[i] = (T, N, B)
        a, b = float(k_up[i] * du), float(k_side[i] * du)
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        # T turns towards N by a (about B), then towards -B by b (about N)
        T, N = [t * ca + n * sa for t, n in zip(T, N)], [n * ca - t * sa for t, n in zip(T, N)]
        T, B = [t * cb - q * sb for t, q in zip(T, B)], [q * cb + t * sb for t, q in zip(T, B)]
    frames /= np.linalg.norm(frames, axis=2, keepdims=True)
    tangent, ups, sides = frames[:, 0], frames[:, 1], frames[:, 2]
    pts = np.concatenate([np.zeros((1, 3)), np.cumsum(tangent[:-1] * du, axis=0)])
    return u, pts, ups, sides


def tube_mesh(length, profile, *, segments, spacing, joints=()):
    """A closed tube around a bent centre line.

    Parameters
    ----------
    length : float
        Centre-line length (caps included).
    profile : callable
        ``profile(x) -> r`` with ``x = u / length`` in ``[0, 1]``; end caps are added.
    segments : int
        Vertices per ring.
    spacing : float
        Distance between rings along the meridian.
    joints : sequence of (u, width, up_angle, side_angle)
        See :func:`_centre_line`; ``()`` is the straight rest pose.

    Returns
    -------
    vertices : (n, 3) ndarray, triangles : (m, 3) ndarray of int32,
    coords : (n, 2) ndarray
        ``(u, theta)`` of each vertex in the tube's own coordinates (the poles get theta = 0).
    """
    # fine grid denser near the ends, where the caps make r'(u) large
    t = np.linspace(0.0, 1.0, 20001)
    uf = length * 0.5 * (1.0 - np.cos(np.pi * t))
    a0, a1 = float(profile(0.0)), float(profile(1.0))
    rf = profile(uf / length) * np.where(uf < length / 2, _cap(uf, length, a0), _cap(uf, length, a1))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(uf), np.diff(rf)))])
    rings = max(int(round(s[-1] / spacing)) - 1, 2)
    ring_s = s[-1] * np.arange(1, rings + 1) / (rings + 1)
    ring_u = np.interp(ring_s, s, uf)
    ring_r = np.interp(ring_s, s, rf)

    cu, cp, cn, cb = _centre_line(length, joints)

    def at(arr, x):
        return np.stack([np.interp(x, cu, arr[:, d]) for d in range(3)], axis=1)
    P, N, B = at(cp, ring_u), at(cn, ring_u), at(cb, ring_u)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    B /= np.linalg.norm(B, axis=1, keepdims=True)

    j = np.arange(segments)
    # each ring is turned by half a segment against the previous one: near-equilateral triangles
    theta = 2.0 * np.pi * (j[None, :] + 0.5 * np.arange(rings)[:, None]) / segments
    ring = (P[:, None, :] + ring_r[:, None, None]
            * (np.cos(theta)[..., None] * N[:, None, :] + np.sin(theta)[..., None] * B[:, None, :]))
    start = at(cp, np.array([0.0]))[0]
    end = at(cp, np.array([length]))[0]
    vertices = np.concatenate([start[None], ring.reshape(-1, 3), end[None]])
    coords = np.concatenate([[[0.0, 0.0]],
                             np.stack([np.repeat(ring_u, segments), theta.reshape(-1)], axis=1),
                             [[length, 0.0]]])

    k = np.arange(segments)
    k1 = (k + 1) % segments
    last = vertices.shape[0] - 1
    rows = 1 + segments * np.arange(rings - 1)[:, None]          # first vertex of ring i
    a, a1 = rows + k, rows + k1
    b, b1 = a + segments, a1 + segments                          # ring i+1 sits half a segment ahead
    triangles = np.concatenate([
        np.stack([np.zeros(segments, dtype=np.int64), 1 + k1, 1 + k], axis=1),           # start cap
        np.stack([a, a1, b], axis=-1).reshape(-1, 3),
        np.stack([b, a1, b1], axis=-1).reshape(-1, 3),
        np.stack([np.full(segments, last), last - segments + k, last - segments + k1], axis=1),
    ]).astype(np.int32)
    if _signed_volume(vertices, triangles) < 0:     # outward normals
        triangles = triangles[:, ::-1].copy()
    return vertices, triangles, coords


def _signed_volume(v, t):
    return float(np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6.0)


# --------------------------------------------------------------------------- classes
def _bump(x, c, w):
    return np.exp(-(((x - c) / w) ** 2))


def _horse_profile(x):
    x = np.asarray(x, dtype=float)
    return 0.16 + 0.30 * _bump(x, 0.42, 0.22) + 0.12 * _bump(x, 0.9, 0.07)


def _snake_profile(x):
    x = np.asarray(x, dtype=float)
    return 0.17 * (1.0 - 0.55 * x ** 2) + 0.04 * _bump(x, 0.04, 0.05)


def _caterpillar_profile(x):
    x = np.asarray(x, dtype=float)
    return 0.27 + 0.06 * np.cos(2.0 * np.pi * 7.0 * x)


def _fish_profile(x):
    x = np.asarray(x, dtype=float)
    return 0.12 + 0.42 * np.sin(np.pi * np.clip(x, 0, 1)) ** 1.5 * (1.0 - 0.35 * x)


def _gourd_profile(x):
    x = np.asarray(x, dtype=float)
    return 0.2 + 0.38 * _bump(x, 0.3, 0.2) + 0.26 * _bump(x, 0.76, 0.14)


# Texture functions: (u, theta) tube coordinates and rest-pose positions xyz -> (n, 3) colours.
def _horse_colors(u, th, xyz, length, rng):
    x = u / length
    belly = np.clip(0.5 - xyz[:, 2], 0.0, 1.0)  # a smooth function of the rest-pose height
    base = np.array([0.50, 0.32, 0.18])
    return base[None, :] * (0.9 + 0.15 * x[:, None]) + 0.25 * belly[:, None] ** 2 * np.array([1.0, 0.9, 0.8])


def _zebra_colors(u, th, xyz, length, rng):
    wave = np.sin(2.0 * np.pi * 2.6 * u + 2.0 * xyz[:, 1])
    level = 0.5 + 0.45 * np.tanh(6.0 * wave)
    return np.repeat(level[:, None], 3, axis=1)


def _snake_colors(u, th, xyz, length, rng):
    a = 4.0 * u + 2.0 * th / np.pi
    b = 4.0 * u - 2.0 * th / np.pi
    diamond = (np.floor(a) + np.floor(b)) % 2 == 0
    green, yellow = np.array([0.15, 0.45, 0.12]), np.array([0.9, 0.85, 0.2])
    return np.where(diamond[:, None], yellow, green)


def _caterpillar_colors(u, th, xyz, length, rng):
    band = 0.5 + 0.5 * np.cos(2.0 * np.pi * 7.0 * u / length)
    green, yellow = np.array([0.25, 0.6, 0.15]), np.array([0.95, 0.85, 0.25])
    w = band[:, None] ** 4
    return (1 - w) * green + w * yellow


def _fish_colors(u, th, xyz, length, rng):
    centres = np.stack([rng.uniform(0.15, 0.85, 14) * length, rng.uniform(0, 2 * np.pi, 14)], axis=1)
    du = u[:, None] - centres[None, :, 0]
    dth = np.angle(np.exp(1j * (th[:, None] - centres[None, :, 1])))
    d2 = du ** 2 + (0.4 * dth) ** 2
    spot = np.exp(-d2 / (2 * 0.06 ** 2)).max(axis=1)
    orange, dark = np.array([0.95, 0.5, 0.1]), np.array([0.1, 0.05, 0.05])
    return (1 - spot[:, None]) * orange + spot[:, None] * dark


def _gourd_colors(u, th, xyz, length, rng):
    x = u / length
    yellow, green = np.array([0.85, 0.8, 0.3]), np.array([0.35, 0.55, 0.2])
    return (1 - x[:, None]) * yellow + x[:, None] * green


# length, profile, segments, spacing, texture, joints: list of (x, width, (up angles), (side angles))
# with one angle per pose (degrees); pose p uses the p-th angle of every joint (cycled).
_SPECS: dict[str, dict[str, Any]] = {
    "horse": dict(length=4.0, profile=_horse_profile, segments=30, spacing=0.065, colors=_horse_colors,
                  joints=[(0.80, 0.22, (0, 45, -25, 60), (0, 15, 30, -20)),
                          (0.40, 0.35, (0, -8, 12, 6), (0, 12, -10, 15)),
                          (0.08, 0.18, (0, -40, 30, 50), (0, 30, -35, 0))]),
    "snake": dict(length=6.0, profile=_snake_profile, segments=18, spacing=0.06, colors=_snake_colors,
                  joints=[(0.2, 0.3, (0, 10, -10, 0), (0, 70, -60, 90)),
                          (0.45, 0.3, (0, -10, 10, 20), (0, -80, 70, -90)),
                          (0.7, 0.3, (0, 0, 20, -15), (0, 75, -80, 90))]),
    "caterpillar": dict(length=4.0, profile=_caterpillar_profile, segments=26, spacing=0.07,
                        colors=_caterpillar_colors,
                        joints=[(0.5, 0.45, (0, 70, 120, -40), (0, 0, 10, 40)),
                                (0.2, 0.3, (0, -30, -45, 20), (0, 25, 0, -30))]),
    "fish": dict(length=3.2, profile=_fish_profile, segments=32, spacing=0.065, colors=_fish_colors,
                 joints=[(0.75, 0.3, (0, 10, -5, 0), (0, 65, -60, 80)),
                         (0.3, 0.35, (0, 0, 10, -10), (0, -20, 25, -30))]),
    "gourd": dict(length=2.6, profile=_gourd_profile, segments=34, spacing=0.07, colors=_gourd_colors,
                  joints=[(0.56, 0.2, (0, 35, -40, 20), (0, 10, 20, -45))]),
}
for _name, _spec in _SPECS.items():
    _spec["geometry"] = _name
_SPECS["zebra"] = dict(_SPECS["horse"], colors=_zebra_colors)   # geometry "horse"


#: Largest ``kappa * r`` a joint may reach: the metric changes by at most this factor there.
MAX_BEND = 0.12


def _joint_width(spec, x, width, ups, sides):
    """``width``, widened so that the largest bend of the joint keeps ``kappa r <= MAX_BEND``."""
    turn = max(math.hypot(math.radians(a), math.radians(b)) for a, b in zip(ups, sides)) + math.radians(7)
    r = float(spec["profile"](x))
    return max(width, turn * r / (math.sqrt(2.0 * math.pi) * MAX_BEND))


def _rest_pose(geometry):
    spec = _SPECS[geometry]
    return tube_mesh(spec["length"], spec["profile"], segments=spec["segments"], spacing=spec["spacing"])


def _poses(geometry, poses, rng):
    """``(vertices, triangles, coords)`` of each pose of the geometry class ``geometry``."""
    spec = _SPECS[geometry]
    length = spec["length"]
    jitter = rng.uniform(-5.0, 5.0, size=(poses, len(spec["joints"]), 2))
    out = []
    for p in range(poses):
        joints = []
        for j, (x, w, ups, sides) in enumerate(spec["joints"]):
            up, side = ups[p % len(ups)], sides[p % len(sides)]
            if p >= len(ups):                   # more poses than listed: mirror and jitter
                up, side = -up, -side
            if p > 0:
                up, side = up + jitter[p, j, 0], side + jitter[p, j, 1]
            w = _joint_width(spec, x, w, ups, sides)
            joints.append((x * length, w, math.radians(up), math.radians(side)))
        out.append(tube_mesh(length, spec["profile"], segments=spec["segments"],
                             spacing=spec["spacing"], joints=joints))
    return out


def embedded_dataset(*, seed: int = 0, poses: int = 4) -> list[Shape]:
    """The embedded textured data set: ``len(CLASSES) * poses`` shapes.

    Parameters
    ----------
    seed : int
        Seeds the small pose jitter (a few degrees) and the fish's spot positions; the same seed
        gives the same meshes, bit for bit. ``horse`` and ``zebra`` always share their poses.
    poses : int
        Poses per class (>= 1); pose 0 is the straight rest pose.

    Returns
    -------
    list of Shape
        Grouped by class in the order of :data:`CLASSES`, poses ``0..poses-1`` within a class;
        1,000-3,000 vertices each.

    Examples
    --------
    >>> shapes = embedded_dataset()
    >>> sorted({s.label for s in shapes}) == sorted(CLASSES)
    True
    >>> bool(np.array_equal(shapes[0].vertices, shapes[4].vertices))   # horse0 and zebra0
    True
    """
    if not isinstance(poses, (int, np.integer)) or isinstance(poses, bool) or poses < 1:
        raise ValueError(f"poses must be a positive integer, got {poses!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    shapes = []
    geometries = {}
    for label in CLASSES:
        spec = _SPECS[label]
        geometry = spec["geometry"]
        if geometry not in geometries:        # zebra reuses the horse's meshes exactly
            rng = np.random.default_rng([int(seed), CLASSES.index(geometry), 0])
            geometries[geometry] = _poses(geometry, poses, rng)
        meshes = geometries[geometry]
        rest, _, coords = _rest_pose(geometry)  # painted once per class, copied by vertex index
        rng = np.random.default_rng([int(seed), CLASSES.index(label), 1])
        colors = spec["colors"](coords[:, 0], coords[:, 1], rest, spec["length"], rng)
        colors = np.clip(colors, 0.0, 1.0)
        for p, (v, t, _) in enumerate(meshes):
            shapes.append(Shape(name=f"{label}{p}", label=label, vertices=v.copy(),
                                triangles=t.copy(), colors=colors.copy()))
    return shapes


def write_dataset(folder, *, seed: int = 0, poses: int = 4) -> Path:
    """Write :func:`embedded_dataset` as one binary PLY per shape plus ``labels.csv``.

    Every file is written to a temporary name beside its own, read back whole, flushed to disk
    and renamed into place, so a failure (a full disk, say) leaves no partial or empty file
    under a final name; an older file of the same name stays as it was.

    Parameters
    ----------
    folder : str or path-like
        Created if missing; existing files of the same names are overwritten.

    Returns
    -------
    Path
        ``folder``. ``labels.csv`` has the columns ``file,class``. Colours are stored as 8-bit
        values by Open3D's PLY writer.

    Raises
    ------
    OutputFileError
        A file could not be written: the message names it and the cause ("no space left on
        device"); the files written before it are complete.
    """
    from o3d_schrodinger.files import write_atomically

    folder = Path(os.fspath(folder))
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for shape in embedded_dataset(seed=seed, poses=poses):
        path = folder / f"{shape.name}.ply"
        _write_ply_atomically(path, shape.to_open3d())
        rows.append((path.name, shape.label))
    with write_atomically(folder / "labels.csv", what="labels file", mode="w") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "class"])
        w.writerows(rows)
    return folder


def _write_ply_atomically(path: Path, mesh) -> None:
    """Open3D's PLY writer to a temporary name, checked by reading the file back (the writer
    reports success although RPly failed to write, as on a full disk, and prints one line per
    failed value), then flushed and renamed to ``path``."""
    import contextlib
    import tempfile

    import open3d as o3d

    from o3d_schrodinger.errors import MeshFileError
    from o3d_schrodinger.files import OutputFileError, disk_full, fsync_dir, os_reason
    from o3d_schrodinger.io.meshfile import native_output_captured
    from o3d_schrodinger.io.plyoff import read_ply

    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".ply")
    os.close(fd)  # Open3D opens it by name (and picks the format by the suffix)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes 0600; a plain open() would not
    said = ""
    try:
        with native_output_captured() as native:
            # Open3D's stubs name os.PathLike; its writers take a str as well
            ok = o3d.io.write_triangle_mesh(tmp, mesh, write_ascii=False,  # type: ignore[arg-type]
                                            write_vertex_normals=False)
        said = next((ln.strip() for ln in native.text.splitlines() if ln.strip()), "")
        back = read_ply(tmp) if ok else None
        if back is None or len(back["vertices"]) != len(mesh.vertices) \
                or len(back["triangles"]) != len(mesh.triangles):
            raise MeshFileError(f"{tmp}: not the mesh that was written")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except (OSError, MeshFileError) as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if disk_full(path.parent):
            why = "no space left on device"
        elif isinstance(exc, OSError):
            why = os_reason(exc)
        else:
            why = "Open3D's PLY writer failed" + (f": {said}" if said else "")
        raise OutputFileError(f"{path}: cannot write the data set's mesh ({why}); nothing was "
                              "left under that name") from exc
