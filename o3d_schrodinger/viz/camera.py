"""Camera, light and colours for :mod:`~o3d_schrodinger.viz.figures`: a default view along a
shape's thinnest principal axis, Lambert shading from a fixed light, colormaps whose black
end is cut off so dark faces still show the shape."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["choose_view", "axis_index", "eye_direction", "lambert_shade", "colormap", "VIEW_TILT", "AMBIENT"]

#: Degrees added to the principal-axis view so the shape does not look flat.
VIEW_TILT = (18.0, -32.0)
AMBIENT = 0.32
#: Low end cut off colormaps that start at black (see :func:`colormap`).
CMAP_FLOORS = {"magma": 0.18, "inferno": 0.18, "gray": 0.15, "Greys_r": 0.15}
#: Skewness along the view axis below which a shape counts as front/back symmetric.
SKEW_TOLERANCE = 0.1
#: How far :func:`choose_view` turns towards a point it should show (1 = 45 degrees).
FOCUS_TURN = 0.7
#: Elevations (degrees) :func:`choose_view` keeps to when it looks towards a point; views
#: from far below read badly.
FOCUS_ELEVATION = (-12.0, 35.0)


def axis_index(name) -> int:
    """Index 0, 1 or 2 of the axis named ``"x"``, ``"y"`` or ``"z"``.

    Parameters
    ----------
    name : {"x", "y", "z"}

    Returns
    -------
    int

    Raises
    ------
    KeyError
        Any other name.
    """
    return {"x": 0, "y": 1, "z": 2}[name]


def eye_direction(elev, azim, vertical_axis) -> np.ndarray:
    """Unit vector from the centre to the camera, in data coordinates (mplot3d's convention).

    Parameters
    ----------
    elev, azim : float
        Elevation and azimuth in degrees.
    vertical_axis : {"x", "y", "z"}

    Returns
    -------
    (3,) float64
    """
    e, a = math.radians(elev), math.radians(azim)
    p = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    return np.roll(p, axis_index(vertical_axis) - 2)


def choose_view(vertices, *, tilt=VIEW_TILT, toward=None):
    """A camera that looks along the mesh's smallest principal axis, slightly tilted.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    tilt : (float, float)
        Degrees added to the elevation and azimuth of the principal-axis view.
    toward : (3,) array_like of float, optional
        A point that should face the camera (e.g. the source of a heat kernel): the camera
        goes on its side of the shape, turns towards it by :data:`FOCUS_TURN` and looks from
        the point's elevation (within :data:`FOCUS_ELEVATION`) instead of ``tilt``.

    Returns
    -------
    (elev, azim, vertical_axis) : (float, float, str)
        For ``Axes3D.view_init``. The vertical axis is ``"z"`` unless the view direction is
        close to z, then ``"y"``: data sets usually stand on z (TOSCA) or y.

    Notes
    -----
    The smallest principal axis is the direction the shape is thinnest along, so looking along
    it shows the largest silhouette (a side view of a quadruped, a front view of a person).
    Unless ``toward`` decides, the camera goes on the side opposite the longer tail of the
    vertex distribution along that axis (a standing person's heels and seat stick out at the
    back); for a symmetric shape (skewness below :data:`SKEW_TOLERANCE`) on the side where the
    axis' largest coordinate is positive. Both rules are deterministic.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise ValueError(f"vertices must be an (n, 3) array with n >= 3, got shape {v.shape}")
    c = v - v.mean(axis=0)
    _, vecs = np.linalg.eigh(c.T @ c)
    d = vecs[:, 0]
    p = c @ d
    skew = float(np.mean(p ** 3) / max(float(np.mean(p ** 2)) ** 1.5, 1e-300))
    f = None
    if toward is not None:
        f = np.asarray(toward, dtype=np.float64).reshape(3) - v.mean(axis=0)
        f = f / (np.linalg.norm(f) or 1.0)
        d = -d if f @ d < 0 else d
    elif abs(skew) > SKEW_TOLERANCE:
        d = -d if skew > 0 else d        # camera away from the long tail (heels, seat)
    elif d[np.argmax(np.abs(d))] < 0:
        d = -d
    vertical = "y" if abs(d[2]) > 0.8 else "z"
    up = np.eye(3)[axis_index(vertical)]
    elev_tilt = tilt[0]
    if f is not None:                    # turn towards the point, look from its height
        f_flat = f - (f @ up) * up
        d = d + FOCUS_TURN * f_flat
        d /= np.linalg.norm(d)
        elev_tilt = float(np.clip(math.degrees(math.asin(float(np.clip(f @ up, -1, 1)))),
                                  *FOCUS_ELEVATION))
    p = np.roll(d, 2 - axis_index(vertical))           # undo mplot3d's roll
    elev = math.degrees(math.asin(float(np.clip(p[2], -1.0, 1.0))))
    azim = math.degrees(math.atan2(p[1], p[0]))
    return elev + elev_tilt, azim + (0.0 if f is not None else tilt[1]), vertical


def lambert_shade(vertices, triangles, eye, *, up=(0.0, 0.0, 1.0), ambient=AMBIENT):
    """Two-sided Lambert brightness per face, for a light above-left of the camera.

    Parameters
    ----------
    vertices : (n, 3) array of float
    triangles : (m, 3) array of int
    eye : (3,) array of float
        Direction from the shape to the camera.
    up : (3,) array of float
        The screen's up direction.
    ambient : float
        Brightness of a face seen edge-on to the light; 1 for a face facing it.

    Returns
    -------
    (m,) float64 in ``[ambient, 1]``
    """
    e = np.asarray(eye, dtype=np.float64)
    e = e / np.linalg.norm(e)
    u = np.asarray(up, dtype=np.float64)
    u = u - (u @ e) * e
    u = u / (np.linalg.norm(u) or 1.0)
    right = np.cross(u, e)
    light = e + 0.6 * u - 0.45 * right
    light /= np.linalg.norm(light)
    p = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(nrm, axis=1)
    nrm = nrm / np.where(length > 0, length, 1.0)[:, None]
    return ambient + (1.0 - ambient) * np.abs(nrm @ light)


def colormap(name, *, floor=None):
    """A matplotlib colormap whose darkest end is cut off, so shaded faces keep their relief.

    Parameters
    ----------
    name : str or matplotlib.colors.Colormap
    floor : float in [0, 1), optional
        Fraction of the colormap's low end to drop; default :data:`CMAP_FLOORS` for the
        colormaps that start at black (magma, inferno), else 0.

    Returns
    -------
    matplotlib.colors.Colormap
    """
    from matplotlib import colormaps
    from matplotlib.colors import Colormap, ListedColormap

    if isinstance(name, Colormap):
        cmap = name
    elif name in colormaps:
        cmap = colormaps[name]
    else:
        raise ValueError(f"unknown colormap {name!r}; expected a matplotlib colormap name "
                         "such as 'viridis'")
    floor = CMAP_FLOORS.get(cmap.name, 0.0) if floor is None else float(floor)
    if not 0.0 <= floor < 1.0:
        raise ValueError(f"floor must lie in [0, 1), got {floor!r}")
    if floor == 0.0:
        return cmap
    return ListedColormap(cmap(np.linspace(floor, 1.0, 256)), name=f"{cmap.name}_from_{floor:g}")


