"""What every surface operator measures: edge lengths, triangle areas and the diffusivity.

The cotangent operator, Belkin's Gaussian operator and the point cloud's operators all put their
eigenvalues in a surface's units with these (the eigenvalue unit ``kappa / area``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from o3d_schrodinger.discretization.mass import mass_diagonal

__all__ = ["edge_lengths", "triangle_areas", "diffusivity", "natural_scale"]


def edge_lengths(vertices: np.ndarray, triangles: np.ndarray, topology=None) -> np.ndarray:
    """Lengths of the unique undirected edges.

    Parameters
    ----------
    vertices : (n, 3) ndarray of float
    triangles : (m, 3) array_like of int
    topology : Topology, optional
        The :class:`~o3d_schrodinger.discretization.topology.Topology` of ``triangles``: its
        pattern's upper entries are the edges in that order (no sort).

    Returns
    -------
    (e,) ndarray of float
        One length per unique undirected edge ``(i, j)``, in the lexicographic order of
        ``(min(i, j), max(i, j))``.
    """
    n = len(vertices)
    if topology is not None:
        rows = np.repeat(np.arange(n), np.diff(topology.indptr))
        upper = topology.indices > rows
        return np.linalg.norm(vertices[rows[upper]] - vertices[topology.indices[upper]], axis=1)
    tri = np.asarray(triangles, dtype=np.int64)
    a, b = tri.reshape(-1), tri[:, [1, 2, 0]].reshape(-1)
    # one packed key per edge (lexicographic order of (min, max)), much faster than unique(axis=0)
    key = np.unique(np.minimum(a, b) * n + np.maximum(a, b))
    i = key // n
    return np.linalg.norm(vertices[i] - vertices[key - i * n], axis=1)


def triangle_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Areas of the ``(m, 3)`` triangles.

    Parameters
    ----------
    vertices : (n, 3) ndarray of float
    triangles : (m, 3) array_like of int

    Returns
    -------
    (m,) ndarray of float
        Zero for a degenerate triangle.
    """
    v = vertices
    t = np.asarray(triangles)
    e1 = v[t[:, 1]] - v[t[:, 0]]
    e2 = v[t[:, 2]] - v[t[:, 0]]
    return 0.5 * np.sqrt(np.sum(np.cross(e1, e2) ** 2, axis=1))


def diffusivity(L: sp.spmatrix, vertices: np.ndarray, mass=None) -> float:
    """Effective diffusivity ``kappa`` of an operator: ``L ~ kappa * (-Laplace-Beltrami)``.

    Measured from the coordinate functions, whose Dirichlet energy on any surface is twice its
    area. Without ``mass`` (a pointwise operator such as Belkin's), ``kappa = sum_c x_c^T L x_c
    / (2 n)`` (exact for the sphere's first harmonics); with the lumped ``mass`` of a weak-form
    operator ``L = K``, ``kappa = sum_c x_c^T K x_c / (2 sum(mass))``, which is exactly 1 for the
    cotangent stiffness on any triangulation (the coordinates are linear on every triangle).
    Dimensionless and invariant to rigid motions and to uniform scaling.

    Parameters
    ----------
    L : (n, n) scipy.sparse matrix
        The operator (its potential-free part).
    vertices : (n, 3) array_like of float
        The coordinates (centred here before use).
    mass : (n, n) diagonal sparse matrix or (n,) array_like of float, optional
        The lumped mass of a weak-form operator (the matrix or its diagonal); omitted for a
        pointwise operator.

    Returns
    -------
    float
    """
    x = np.asarray(vertices, dtype=np.float64)
    x = x - x.mean(axis=0)
    energy = float(np.einsum("ij,ij->", x, L @ x))
    if mass is None:
        return energy / (2.0 * x.shape[0])
    vector = isinstance(mass, np.ndarray) and mass.ndim == 1   # the layers' own form
    m = mass if vector else mass_diagonal(mass, x.shape[0])
    return energy / (2.0 * float(np.sum(m)))


def natural_scale(L: sp.spmatrix, vertices, triangles) -> float:
    """Eigenvalue unit ``kappa / area`` (1 / squared length): Weyl's law gives
    ``lambda_j ~ 4 pi j`` in it.

    Parameters
    ----------
    L : (n, n) scipy.sparse matrix
        A pointwise operator (its :func:`diffusivity` is taken without a mass).
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
        The triangles whose total area is ``area``.

    Returns
    -------
    float
    """
    area = float(triangle_areas(np.asarray(vertices, dtype=np.float64), triangles).sum())
    return diffusivity(L, vertices) / area
