"""Scans as they come: seeded perturbed copies of a textured mesh, for the identity protocol.

A scanner sees one side of an object, its depth is noisy, its exposure differs from the
database's, and a depth camera gives a few thousand points. Each perturbation below makes one
such copy of a mesh, from a seed, with a magnitude that :class:`Magnitudes` holds (the defaults
are those of the protocol: ``o3d-schrodinger evaluate DIR --perturb``, docs/benchmarks.md):

* ``cut``: one-sided. A direction ``d`` drawn uniformly on the sphere; the triangles whose
  centroids lie farthest along ``d`` are removed until :attr:`Magnitudes.cut` (35 %) of the area
  is gone, and the largest remaining piece (by area) is kept;
* ``noise``: every vertex moved along its (area-weighted) normal by ``N(0, sigma^2)``,
  ``sigma`` = :attr:`Magnitudes.noise` (0.4 %) of the bounding-box diagonal;
* ``relit``: colours ``c -> gain c^gamma + offset`` per channel (:attr:`Magnitudes.relight`:
  ``0.8 c^1.25 + 0.03``), clipped to ``[0, 1]``: another exposure and tone curve;
* ``decimated``: Open3D's quadric decimation to :attr:`Magnitudes.decimate` (8 %) of the
  triangles, colours interpolated;
* ``cloud``: a Poisson-disk cloud of :attr:`Magnitudes.points` (3,000) points with the mesh's
  colours, every point moved by isotropic ``N(0, sigma^2 I)``, ``sigma`` =
  :attr:`Magnitudes.cloud_noise` (0.2 %) of the diagonal, and no normals;
* ``cut+noise+relit``: the three in that order (the noise scaled by the *original's* diagonal,
  as a scanner's noise does not shrink with the part it sees).

Every copy is drawn from its own generator, seeded by ``(seed, crc32(file name),
perturbation)``: the same file gets the same copy whatever the other files or their order.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass, replace

import numpy as np

__all__ = ["PERTURBATIONS", "Magnitudes", "MAGNITUDES", "perturbed_copy", "perturbation_rng",
           "cut", "normal_noise", "relight", "decimate", "noisy_cloud", "vertex_normals",
           "bounding_diagonal", "largest_piece"]

#: The perturbations of the protocol, in table order.
PERTURBATIONS = ("cut", "noise", "relit", "decimated", "cloud", "cut+noise+relit")


@dataclass(frozen=True)
class Magnitudes:
    """How strong each perturbation is (module docstring).

    Attributes
    ----------
    cut : float
        Fraction of the area removed, in ``[0, 1)``.
    noise : float
        Standard deviation of the displacement along the normal, in bounding-box diagonals.
    relight : (float, float, float)
        ``(gain, gamma, offset)`` of ``c -> gain c^gamma + offset``.
    decimate : float
        Fraction of the triangles kept, in ``(0, 1]``.
    points : int
        Points of the cloud.
    cloud_noise : float
        Standard deviation of each coordinate's noise in the cloud, in bounding-box diagonals.
    """

    cut: float = 0.35
    noise: float = 0.004
    relight: tuple = (0.8, 1.25, 0.03)
    decimate: float = 0.08
    points: int = 3000
    cloud_noise: float = 0.002

    def __post_init__(self):
        if not (np.isfinite(self.cut) and 0 <= self.cut < 1):
            raise ValueError(f"the cut fraction must lie in [0, 1), got {self.cut!r}")
        for name in ("noise", "cloud_noise"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (np.isfinite(self.decimate) and 0 < self.decimate <= 1):
            raise ValueError(f"the decimation fraction must lie in (0, 1], got {self.decimate!r}")
        if int(self.points) != self.points or self.points < 100:
            raise ValueError(f"the cloud needs at least 100 points, got {self.points!r}")
        r = tuple(float(x) for x in self.relight)
        if len(r) != 3 or not all(np.isfinite(r)) or r[0] <= 0 or r[1] <= 0:
            raise ValueError(f"relight is (gain > 0, gamma > 0, offset), got {self.relight!r}")
        object.__setattr__(self, "relight", r)
        object.__setattr__(self, "points", int(self.points))

    def as_dict(self) -> dict:
        """The magnitudes as a JSON-able dict."""
        d = asdict(self)
        d["relight"] = list(self.relight)
        return d

    def replace(self, **changes) -> "Magnitudes":
        """A copy with some magnitudes changed (and checked)."""
        return replace(self, **changes)


#: The protocol's magnitudes.
MAGNITUDES = Magnitudes()


def perturbation_rng(name: str, perturbation: str, seed: int = 0) -> np.random.Generator:
    """The generator of one copy: seeded by ``(seed, crc32(name), index of perturbation)``.

    Parameters
    ----------
    name : str
        The file's name (its base name, so a moved folder draws the same copies).
    perturbation : str
        One of :data:`PERTURBATIONS`.
    seed : int

    Returns
    -------
    numpy.random.Generator
    """
    if perturbation not in PERTURBATIONS:
        raise ValueError(f"perturbation must be one of {PERTURBATIONS}, got {perturbation!r}")
    return np.random.default_rng([int(seed), zlib.crc32(str(name).encode()),
                                  PERTURBATIONS.index(perturbation)])


def bounding_diagonal(vertices) -> float:
    """Length of the diagonal of the axis-aligned bounding box.

    Parameters
    ----------
    vertices : (n, 3) array_like of float

    Returns
    -------
    float
    """
    v = np.asarray(vertices, dtype=np.float64)
    return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))


def _triangle_areas(v, t):
    return 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)


def vertex_normals(vertices, triangles) -> np.ndarray:
    """Unit vertex normals: the sum of the incident triangles' area-weighted normals (a vertex
    on no triangle of positive area gets a zero normal).

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int

    Returns
    -------
    (n, 3) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])   # 2 area * unit normal
    n = np.zeros_like(v)
    for i in range(3):
        np.add.at(n, t[:, i], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def largest_piece(vertices, triangles, colors=None):
    """The connected piece of largest area (triangles joined by a shared vertex), its unused
    vertices dropped.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    colors : (n, 3) array_like of float, optional

    Returns
    -------
    vertices, triangles, colors
        ``colors`` is None when none were given.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    n = len(v)
    rows = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    cols = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    g = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    _, label = connected_components(g, directed=False)
    area = np.bincount(label[t[:, 0]], weights=_triangle_areas(v, t))
    keep = t[label[t[:, 0]] == int(np.argmax(area))]
    return _compact(v, keep, colors)


def _compact(v, t, colors):
    used = np.unique(t)
    new = np.full(len(v), -1, dtype=np.int64)
    new[used] = np.arange(used.size)
    c = None if colors is None else np.asarray(colors, dtype=np.float64)[used]
    return v[used], new[t], c


def cut(vertices, triangles, colors=None, *, fraction: float = MAGNITUDES.cut, rng=None):
    """The one-sided copy: the ``fraction`` of the area farthest along a random direction
    removed (by triangle centroid), the largest remaining piece kept.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    colors : (n, 3) array_like of float, optional
    fraction : float
        In ``[0, 1)``.
    rng : numpy.random.Generator or int, optional
        Draws the direction.

    Returns
    -------
    vertices, triangles, colors
    """
    rng = np.random.default_rng(rng)
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    height = v[t].mean(axis=1) @ d
    order = np.argsort(-height, kind="stable")
    a = _triangle_areas(v, t)[order]
    removed = np.cumsum(a) - a < float(fraction) * a.sum()   # the farthest until the fraction
    keep = np.sort(order[~removed]) if fraction > 0 else np.arange(len(t))
    return largest_piece(v, t[keep], colors)


def normal_noise(vertices, triangles, *, sigma: float = MAGNITUDES.noise, diagonal=None,
                 rng=None) -> np.ndarray:
    """Every vertex moved along its normal by ``N(0, (sigma diagonal)^2)``.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    sigma : float
        In bounding-box diagonals.
    diagonal : float, optional
        The length ``sigma`` is counted in (default: this mesh's bounding-box diagonal).
    rng : numpy.random.Generator or int, optional

    Returns
    -------
    (n, 3) float64
    """
    rng = np.random.default_rng(rng)
    v = np.asarray(vertices, dtype=np.float64)
    diag = bounding_diagonal(v) if diagonal is None else float(diagonal)
    return v + vertex_normals(v, triangles) * rng.normal(scale=float(sigma) * diag, size=(len(v), 1))


def relight(colors, *, gain: float = MAGNITUDES.relight[0], gamma: float = MAGNITUDES.relight[1],
            offset: float = MAGNITUDES.relight[2]) -> np.ndarray:
    """``gain c^gamma + offset`` of every channel, clipped to ``[0, 1]``.

    Parameters
    ----------
    colors : (n, 3) array_like of float in [0, 1]
    gain, gamma, offset : float

    Returns
    -------
    (n, 3) float64

    Examples
    --------
    >>> relight([[0.0, 0.5, 1.0]]).round(4).tolist()
    [[0.03, 0.3664, 0.83]]
    """
    c = np.clip(np.asarray(colors, dtype=np.float64), 0.0, 1.0)
    return np.clip(float(gain) * c ** float(gamma) + float(offset), 0.0, 1.0)


def decimate(vertices, triangles, colors=None, *, fraction: float = MAGNITUDES.decimate):
    """Open3D's quadric decimation to ``fraction`` of the triangles (colours interpolated).

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    colors : (n, 3) array_like of float, optional
    fraction : float
        In ``(0, 1]``.

    Returns
    -------
    vertices, triangles, colors
    """
    from o3d_schrodinger.io.meshfile import mesh_from_arrays

    mesh = mesh_from_arrays(vertices, triangles, colors)
    target = max(4, int(round(float(fraction) * len(np.asarray(triangles)))))
    dec = mesh.simplify_quadric_decimation(target_number_of_triangles=target)
    dec.remove_unreferenced_vertices()
    v = np.asarray(dec.vertices, dtype=np.float64).copy()
    t = np.asarray(dec.triangles, dtype=np.int64).copy()
    c = (np.clip(np.asarray(dec.vertex_colors, dtype=np.float64), 0, 1).copy()
         if colors is not None and dec.has_vertex_colors() else None)
    return v, t, c


def noisy_cloud(vertices, triangles, colors=None, *, points: int = MAGNITUDES.points,
                sigma: float = MAGNITUDES.cloud_noise, rng=None):
    """A Poisson-disk cloud of ``points`` points with the mesh's colours, each point moved by
    isotropic ``N(0, (sigma diagonal)^2 I)``, without normals.

    Parameters
    ----------
    vertices, triangles, colors
        The mesh.
    points : int
    sigma : float
        In bounding-box diagonals.
    rng : numpy.random.Generator or int, optional
        Seeds Open3D's sampler and draws the noise.

    Returns
    -------
    points : (points, 3) float64
    colors : (points, 3) float64 or None
    """
    import open3d as o3d

    from o3d_schrodinger.io.meshfile import mesh_from_arrays

    rng = np.random.default_rng(rng)
    mesh = mesh_from_arrays(vertices, triangles, colors)
    o3d.utility.random.seed(int(rng.integers(0, 2 ** 31 - 1)))
    pc = mesh.sample_points_poisson_disk(int(points))
    p = np.asarray(pc.points, dtype=np.float64).copy()
    p += rng.normal(scale=float(sigma) * bounding_diagonal(vertices), size=p.shape)
    c = (np.clip(np.asarray(pc.colors, dtype=np.float64), 0, 1).copy()
         if colors is not None and pc.has_colors() else None)
    return p, c


def perturbed_copy(vertices, triangles, colors, perturbation: str, *, name: str = "",
                   seed: int = 0, magnitudes: Magnitudes = MAGNITUDES):
    """One copy of the protocol (module docstring).

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    colors : (n, 3) array_like of float or None
    perturbation : str
        One of :data:`PERTURBATIONS`.
    name : str
        The file's name (with ``seed``, it seeds the copy: :func:`perturbation_rng`).
    seed : int
    magnitudes : Magnitudes

    Returns
    -------
    tuple
        ``(vertices, triangles, colors)`` of a mesh, or ``(points, colors)`` of the cloud.
    """
    rng = perturbation_rng(name, perturbation, seed)
    m = magnitudes
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    c = None if colors is None else np.asarray(colors, dtype=np.float64)
    gain, gamma, offset = m.relight
    if perturbation == "cut":
        return cut(v, t, c, fraction=m.cut, rng=rng)
    if perturbation == "noise":
        return normal_noise(v, t, sigma=m.noise, rng=rng), t, c
    if perturbation == "relit":
        return v, t, None if c is None else relight(c, gain=gain, gamma=gamma, offset=offset)
    if perturbation == "decimated":
        return decimate(v, t, c, fraction=m.decimate)
    if perturbation == "cloud":
        return noisy_cloud(v, t, c, points=m.points, sigma=m.cloud_noise, rng=rng)
    # cut + noise + relit
    vc, tc, cc = cut(v, t, c, fraction=m.cut, rng=rng)
    vc = normal_noise(vc, tc, sigma=m.noise, diagonal=bounding_diagonal(v), rng=rng)
    return vc, tc, None if cc is None else relight(cc, gain=gain, gamma=gamma, offset=offset)
