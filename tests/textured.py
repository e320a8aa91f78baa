"""A textured lat-long sphere written as OBJ + MTL + PNG, for the UV-texture tests."""

from __future__ import annotations

import numpy as np
import open3d as o3d

__all__ = ["stripe", "uv_sphere", "write_obj", "latitude_v"]


def stripe(v):
    """Grey level as a smooth function of the texture coordinate v (latitude)."""
    return 0.5 + 0.4 * np.sin(2 * np.pi * 3 * v)


def uv_sphere(nlat=24, nlon=48):
    """Lat-long sphere: positions once, texture coordinates per corner (u = longitude / 2 pi,
    v = latitude from the south pole, 0..1), so the seam and the poles need no duplicate position."""
    theta = np.linspace(0, np.pi, nlat + 1)
    V = [[0.0, 0.0, -1.0]]
    for i in range(1, nlat):
        for j in range(nlon):
            ph = 2 * np.pi * j / nlon
            V.append([np.sin(theta[i]) * np.cos(ph), np.sin(theta[i]) * np.sin(ph), -np.cos(theta[i])])
    V.append([0.0, 0.0, 1.0])
    V = np.array(V)

    def vid(i, j):
        return 0 if i == 0 else (len(V) - 1 if i == nlat else 1 + (i - 1) * nlon + j % nlon)

    faces, uvs = [], []
    for i in range(nlat):
        for j in range(nlon):
            quad = [(i, j), (i, j + 1), (i + 1, j + 1), (i + 1, j)]
            for tri in ((quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])):
                ids = [vid(*p) for p in tri]
                if len(set(ids)) == 3:
                    faces.append(ids)
                    uvs.append([(b / nlon, a / nlat) for a, b in tri])
    return V, np.array(faces), np.array(uvs)


def write_obj(folder, V, F, UV, image_rows):
    """OBJ + MTL + PNG; ``image_rows`` is the grey level of each image row, top row first
    (the OBJ convention: v = 1 at the top of the image)."""
    img = np.repeat(np.repeat(image_rows[:, None, None], 8, axis=1), 3, axis=2)
    o3d.io.write_image(str(folder / "tex.png"), o3d.geometry.Image((img * 255 + 0.5).astype(np.uint8)))
    (folder / "s.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd tex.png\n")
    lines = ["mtllib s.mtl"] + [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V]
    lines += [f"vt {u:.17g} {v:.17g}" for u, v in UV.reshape(-1, 2)] + ["usemtl m"]
    lines += ["f " + " ".join(f"{f[c] + 1}/{3 * k + c + 1}" for c in range(3)) for k, f in enumerate(F)]
    (folder / "s.obj").write_text("\n".join(lines) + "\n")
    return folder / "s.obj"


def latitude_v(vertices):
    return np.arccos(np.clip(-vertices[:, 2], -1, 1)) / np.pi
