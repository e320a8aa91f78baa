"""Benchmark sets that break the sharing a plain collection allows: resolutions, paint, twins.

A collection whose shapes of a class share one triangulation and one paint job flatters every
method (an RGB histogram alone retrieves textured TOSCA perfectly). The sets made here from any
labelled collection of meshes break that sharing, procedurally and reproducibly (``rng``):

* :func:`mixed_resolution_counts` and :func:`decimate`: every shape decimated to its own
  random vertex count;
* :func:`paint_pattern`: a *kind* of pattern (stripes, spots, checks, rings, ...) per class in
  one shared two-colour palette, a fresh random instance (phase, frequency, centres) per shape;
* twins: one class's geometry carrying two pattern kinds (see ``benchmarks/fair_benchmark.py``);
* :func:`twin_set`: *every* class painted in two ways, each way a class of its own: the same
  geometries in twice as many classes, which only the texture separates (the Sumner-Popovic
  poses: 52 meshes in 5 classes become 104 in 10, :data:`SUMNER_TWIN_KINDS`).

Patterns live in the shape's own coordinates, centred and divided by ``sqrt(area)``, so they
have the same size on every pose and at every scale.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PATTERNS", "PALETTE", "paint_pattern", "decimate", "mixed_resolution_counts",
           "twin_set", "SUMNER_TWIN_KINDS"]

#: Two colours shared by every pattern: the texture potential sees the same contrast everywhere.
PALETTE = np.array([[0.86, 0.76, 0.56], [0.22, 0.17, 0.12]])
PATTERNS = ("stripes-x", "stripes-y", "stripes-z", "spots", "checks", "rings", "waves", "blotches")


def _normalised(vertices, triangles):
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    area = 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum()
    # principal axes, so "stripes-x" runs along the shape's longest extent on every pose
    c = v - v.mean(axis=0)
    _, _, vt = np.linalg.svd(c[:: max(1, len(c) // 5000)], full_matrices=False)
    return (c @ vt.T) / np.sqrt(area)


def paint_pattern(vertices, triangles, kind: str, *, rng=None) -> np.ndarray:
    """Vertex colours ``(n, 3)`` of a fresh random instance of the pattern ``kind``.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    kind : str
        One of :data:`PATTERNS`.
    rng : numpy.random.Generator or int, optional
        The instance's randomness: phase, frequency, centres, orientation.

    Returns
    -------
    (n, 3) float64 in [0, 1], two colours of :data:`PALETTE`.
    """
    rng = np.random.default_rng(rng)
    x = _normalised(vertices, triangles)
    if kind.startswith("stripes-"):
        axis = "xyz".index(kind[-1])
        freq = rng.uniform(2.5, 4.0)
        field = np.sin(2 * np.pi * freq * x[:, axis] + rng.uniform(0, 2 * np.pi))
    elif kind == "spots":
        centres = x[rng.choice(len(x), size=int(rng.integers(10, 16)), replace=False)]
        radius = rng.uniform(0.06, 0.09)
        d = np.min(np.linalg.norm(x[:, None, :] - centres[None], axis=2), axis=1)
        field = radius - d
    elif kind == "checks":
        freq = rng.uniform(2.0, 3.0)
        ph = rng.uniform(0, 2 * np.pi, 3)
        field = np.prod(np.sin(2 * np.pi * freq * x + ph), axis=1)
    elif kind == "rings":
        centre = x[rng.integers(len(x))]
        freq = rng.uniform(2.5, 4.0)
        field = np.sin(2 * np.pi * freq * np.linalg.norm(x - centre, axis=1) + rng.uniform(0, 2 * np.pi))
    elif kind == "waves":
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        freq = rng.uniform(2.0, 3.0)
        u = x @ direction
        field = np.sin(2 * np.pi * freq * u + 1.5 * np.sin(2 * np.pi * 2.0 * x[:, 0] + rng.uniform(0, 6)))
    elif kind == "blotches":
        centres = x[rng.choice(len(x), size=6, replace=False)]
        d = np.linalg.norm(x[:, None, :] - centres[None], axis=2)
        field = np.exp(-(d / 0.18) ** 2).sum(axis=1) - 0.5
    else:
        raise ValueError(f"pattern kind must be one of {PATTERNS}, got {kind!r}")
    return PALETTE[(field > 0).astype(int)]


#: The two pattern kinds of each class of the Sumner-Popovic poses in :func:`twin_set`.
SUMNER_TWIN_KINDS = {"cat": ("spots", "stripes-x"), "elephant": ("checks", "rings"),
                     "face": ("waves", "blotches"), "horse": ("stripes-z", "spots"),
                     "lion": ("stripes-y", "checks")}


def twin_set(shapes, kinds: dict, *, shared: bool = True, rng=None) -> list:
    """Every class painted in two ways, each way a class of its own.

    Parameters
    ----------
    shapes : sequence of (name, class, vertices, triangles)
        The geometries. With ``shared``, the shapes of a class must share their vertex order
        (the poses of one mesh, as the Sumner-Popovic poses do).
    kinds : dict
        ``{class: (kind_a, kind_b)}``, two of :data:`PATTERNS` per class.
    shared : bool
        True: one paint job per class and kind, made on the class's first shape and carried to
        the others by vertex index ("each class painted in two ways"); False: a fresh instance
        of the kind on every shape (harder: the paint then varies within a class too).
    rng : numpy.random.Generator or int, optional

    Returns
    -------
    list of (name, class, (vertices, triangles, colors))
        Two entries per shape, named ``name-a`` / ``name-b`` in classes ``class-a`` /
        ``class-b``, in the order of ``shapes``.

    Raises
    ------
    ValueError
        A class without two kinds, or (``shared``) a shape whose vertex count differs from its
        class's first.
    """
    rng = np.random.default_rng(rng)
    paint: dict = {}
    out = []
    for name, cls, v, t in shapes:
        pair = kinds.get(cls)
        if pair is None or len(pair) != 2:
            raise ValueError(f"class {cls!r} needs two pattern kinds, got {pair!r}")
        v = np.asarray(v, dtype=np.float64)
        for tag, kind in zip("ab", pair):
            if not shared:
                colors = paint_pattern(v, t, kind, rng=rng)
            else:
                if (cls, tag) not in paint:
                    paint[(cls, tag)] = paint_pattern(v, t, kind, rng=rng)
                colors = paint[(cls, tag)]
                if len(colors) != len(v):
                    raise ValueError(f"{name}: {len(v)} vertices, but the first shape of class "
                                     f"{cls!r} has {len(colors)}: a shared paint needs one "
                                     "vertex order per class")
            out.append((f"{name}-{tag}", f"{cls}-{tag}", (v, t, colors)))
    return out


def mixed_resolution_counts(n_shapes: int, *, low: int = 2000, high: int = 20000, rng=None) -> np.ndarray:
    """Random target vertex counts, log-uniform in ``[low, high]``.

    Parameters
    ----------
    n_shapes : int
        How many counts.
    low, high : int
        The range of the counts.
    rng : int, numpy.random.Generator or None
        Seed or generator (:func:`numpy.random.default_rng`).

    Returns
    -------
    (n_shapes,) int
    """
    rng = np.random.default_rng(rng)
    return np.exp(rng.uniform(np.log(low), np.log(high), n_shapes)).astype(int)


def decimate(mesh, vertices: int):
    """Quadric decimation of an Open3D mesh to about ``vertices`` vertices, colours kept
    (Open3D interpolates them); the mesh is returned unchanged when it is smaller already.

    Parameters
    ----------
    mesh : open3d.geometry.TriangleMesh
    vertices : int
        The target vertex count (``2 * vertices`` triangles are asked for).

    Returns
    -------
    open3d.geometry.TriangleMesh
        A new mesh without unreferenced vertices, or ``mesh`` itself.
    """
    if len(mesh.vertices) <= vertices:
        return mesh
    out = mesh.simplify_quadric_decimation(target_number_of_triangles=int(2 * vertices))
    out.remove_unreferenced_vertices()
    return out


def scan_like(vertices, triangles, colors, *, rng=None, holes=(2, 5), fragments=(1, 3),
              jitter: float = 0.2, color_noise: float = 0.04):
    """A scan-like copy of a coloured mesh: holes, floating fragments, jitter and colour noise.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    colors : (n, 3) array_like of float in [0, 1]
    rng : numpy.random.Generator or int, optional
    holes : (int, int)
        Range of the number of holes: the triangles within a random radius (3-6 % of
        ``sqrt(area)``) of a random vertex are removed.
    fragments : (int, int)
        Range of the number of floating fragments: a copy of a small patch of the surface
        (radius 3-5 % of ``sqrt(area)``) moved off the surface by 5-10 % of ``sqrt(area)``.
    jitter : float
        Standard deviation of the vertex noise, in median edge lengths.
    color_noise : float
        Standard deviation of the per-vertex colour noise.

    Returns
    -------
    vertices, triangles, colors : the new arrays (unreferenced vertices removed).
    """
    rng = np.random.default_rng(rng)
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    c = np.asarray(colors, dtype=np.float64)
    area = 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum()
    unit = float(np.sqrt(area))
    centroid = v[t].mean(axis=1)
    keep = np.ones(len(t), dtype=bool)
    for _ in range(int(rng.integers(holes[0], holes[1] + 1))):
        centre = v[rng.integers(len(v))]
        keep &= np.linalg.norm(centroid - centre, axis=1) > rng.uniform(0.03, 0.06) * unit
    pieces_v, pieces_t, pieces_c = [v], [t[keep]], [c]
    offset = len(v)
    for _ in range(int(rng.integers(fragments[0], fragments[1] + 1))):
        centre = v[rng.integers(len(v))]
        patch = t[np.linalg.norm(centroid - centre, axis=1) < rng.uniform(0.03, 0.05) * unit]
        if len(patch) == 0:
            continue
        ids, local = np.unique(patch, return_inverse=True)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        pieces_v.append(v[ids] + direction * rng.uniform(0.05, 0.1) * unit)
        pieces_t.append(local.reshape(-1, 3) + offset)
        pieces_c.append(c[ids])
        offset += len(ids)
    v2, t2, c2 = np.vstack(pieces_v), np.vstack(pieces_t), np.vstack(pieces_c)
    used = np.unique(t2)
    remap = np.full(len(v2), -1)
    remap[used] = np.arange(used.size)
    v2, t2, c2 = v2[used], remap[t2], c2[used]
    e = np.linalg.norm(v2[t2[:, 1]] - v2[t2[:, 0]], axis=1)
    v2 = v2 + rng.normal(scale=jitter * float(np.median(e)), size=v2.shape)
    c2 = np.clip(c2 + rng.normal(scale=color_noise, size=c2.shape), 0.0, 1.0)
    return v2, t2, c2
