"""Irregular triangulations of known surfaces, made in code (no data files)."""

from __future__ import annotations

import numpy as np


def latlong_sphere(rings: int = 24, segments: int = 48):
    """Unit sphere as a latitude-longitude grid with a vertex at each pole: slivers near the poles.

    ``rings=24, segments=48`` gives 1106 vertices.
    """
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    T, P = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1).reshape(-1, 3)
    v = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]])
    north, south = 0, len(v) - 1

    def idx(r, s):
        return 1 + r * segments + (s % segments)

    tris = []
    for s in range(segments):
        tris.append([north, idx(0, s), idx(0, s + 1)])
        tris.append([south, idx(rings - 2, s + 1), idx(rings - 2, s)])
    for r in range(rings - 2):
        for s in range(segments):
            a, b, c, d = idx(r, s), idx(r, s + 1), idx(r + 1, s), idx(r + 1, s + 1)
            tris.append([a, c, b])
            tris.append([b, c, d])
    return v, np.asarray(tris, dtype=np.int64)


def icosphere(subdivisions: int = 4):
    """Unit icosphere (``subdivisions=4``: 2562 vertices)."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_icosahedron().subdivide_loop(subdivisions)
    v = np.asarray(m.vertices)
    return v / np.linalg.norm(v, axis=1, keepdims=True), np.asarray(m.triangles).astype(np.int64)


def graded_sphere(subdivisions: int = 4, factor: float = 5.0):
    """An icosphere pushed by a conformal map of the sphere (stereographic projection from the
    south pole, scaling by ``factor``, back): edges shrink near the north pole and grow near the
    south pole, by about ``factor^2`` from one end to the other."""
    v, t = icosphere(subdivisions)
    z = np.clip(v[:, 2], -1.0 + 1e-15, None)
    u = v[:, :2] / (1.0 + z)[:, None] / factor      # stereographic plane, contracted
    r2 = np.sum(u * u, axis=1)
    w = np.column_stack([2.0 * u, 1.0 - r2]) / (1.0 + r2)[:, None]
    south = v[:, 2] <= -1.0 + 1e-12
    w[south] = [0.0, 0.0, -1.0]
    return w, t


def edge_ratio(vertices, triangles) -> float:
    """Longest over shortest edge."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    lengths = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    return float(lengths.max() / lengths.min())


def harmonics(vertices, degree: int) -> np.ndarray:
    """A basis of the spherical harmonics of ``degree`` 1 or 2 (real, unnormalised), ``(n, 2l+1)``."""
    x, y, z = np.asarray(vertices, dtype=np.float64).T
    if degree == 1:
        return np.column_stack([x, y, z])
    if degree == 2:
        return np.column_stack([x * y, y * z, x * z, x * x - y * y, 2 * z * z - x * x - y * y])
    raise ValueError(degree)


def principal_angles_deg(A, B, mass) -> np.ndarray:
    """Principal angles (degrees) between the column spaces of ``A`` and ``B`` in the inner
    product ``<f, g> = f^T diag(mass) g``."""
    w = np.sqrt(np.asarray(mass, dtype=np.float64))[:, None]
    qa, _ = np.linalg.qr(A * w)
    qb, _ = np.linalg.qr(B * w)
    s = np.clip(np.linalg.svd(qa.T @ qb, compute_uv=False), -1.0, 1.0)
    return np.degrees(np.arccos(s))


def thin_bowl(thickness: float = 0.02, *, opening: float = 0.55, cap_points: int = 80,
              rim_points: int = 12, segments: int = 240):
    """A closed thin-walled bowl of outer radius 1: a spherical cap of ``opening * pi``, its
    inner copy ``thickness`` closer to the centre, and a half-round rim joining them, revolved
    about the z axis (smooth everywhere; ``cap_points`` profile points per cap, ``rim_points``
    on the rim, ``segments`` around).

    Returns
    -------
    vertices : (n, 3) float64
    triangles : (m, 3) int64
        Outward oriented.
    """
    top = opening * np.pi
    w = float(thickness)
    outer = np.linspace(0.0, top, cap_points + 1)[1:]
    prof = [np.column_stack([np.sin(outer), -np.cos(outer)])]
    centre = (1.0 - w / 2) * np.array([np.sin(top), -np.cos(top)])
    out_dir = np.array([np.sin(top), -np.cos(top)])
    tangent = np.array([np.cos(top), np.sin(top)])        # along the cap, away from the pole
    a = np.linspace(0.0, np.pi, rim_points + 2)[1:-1]
    prof.append(centre + (w / 2) * (np.cos(a)[:, None] * out_dir + np.sin(a)[:, None] * tangent))
    inner = np.linspace(top, 0.0, cap_points + 1)[:-1]
    prof.append((1.0 - w) * np.column_stack([np.sin(inner), -np.cos(inner)]))
    prof = np.vstack(prof)                                # (r, z) from the outer pole round
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([prof[:, 0, None] * np.cos(phi), prof[:, 0, None] * np.sin(phi),
                     np.repeat(prof[:, 1, None], segments, axis=1)], axis=-1).reshape(-1, 3)
    v = np.vstack([[0.0, 0.0, -1.0], ring, [0.0, 0.0, -(1.0 - w)]])
    first, last = 0, len(v) - 1
    rows = len(prof)

    def idx(r, s):
        return 1 + r * segments + (s % segments)

    tris = []
    for s in range(segments):
        tris.append([first, idx(0, s + 1), idx(0, s)])
        tris.append([last, idx(rows - 1, s), idx(rows - 1, s + 1)])
    for r in range(rows - 1):
        for s in range(segments):
            p, q, u, x = idx(r, s), idx(r, s + 1), idx(r + 1, s), idx(r + 1, s + 1)
            tris.append([p, q, u])
            tris.append([q, x, u])
    return v, np.asarray(tris, dtype=np.int64)
