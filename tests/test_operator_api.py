"""The operator API follows SciPy's and Open3D's conventions (issue 31, item 4): operators over
the vertices the caller gave (``n x n``, or the repaired input's with its vertex map), one
``min_component`` default, a sparse ``M`` from every layer, ``eigenpairs(A, k, M)`` in
``eigsh``'s order, the caller's own ``V``, and ``(n, 3)`` arrays taken as point clouds.

The references are outside the code under test: a plain SciPy cotangent assembly written here,
robust-laplacian, and SciPy's ``eigsh``.
"""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import open3d as o3d
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla

import o3d_schrodinger as o3s
from o3d_schrodinger.errors import InputWarning
from o3d_schrodinger.pipeline import discretize

from conftest import icosphere


def scipy_cotangent(v, f):
    """Cotangent stiffness and lumped mass in plain SciPy (the reference; ``v`` of every vertex,
    a vertex of no triangle keeps a zero row and mass)."""
    v, f = np.asarray(v, dtype=float), np.asarray(f)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    twice = np.linalg.norm(np.cross(b - a, c - a), axis=1)

    def half_cot(p, q, r):
        return np.einsum("ij,ij->i", q - p, r - p) / (2.0 * twice)

    w = np.concatenate([half_cot(c, a, b), half_cot(a, b, c), half_cot(b, c, a)])
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    n = len(v)
    W = sp.coo_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(n, n)).tocsr()
    K = (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()
    mass = np.bincount(f.ravel(), weights=np.repeat(twice / 6.0, 3), minlength=n)
    return K, mass


def _seamed_sphere():
    """An icosphere cut along a seam (the vertices of one meridian duplicated on one side, as a
    UV reader writes them) plus one vertex of no triangle, first (so that a repair's vertex
    map is not the identity): 8,461-vs-8,190 in miniature."""
    v, f = icosphere(2)
    seam = np.flatnonzero((np.abs(v[:, 1]) < 1e-9) & (v[:, 0] > 0))
    copies = np.arange(len(v), len(v) + len(seam))
    remap = np.arange(len(v))
    remap[seam] = copies
    f = f.copy()
    side = v[f].mean(axis=1)[:, 1] > 0        # triangles on one side of the seam use the copies
    f[side] = remap[f[side]]
    v = np.vstack([[[3.0, 3.0, 3.0]], v, v[seam]])   # a stray vertex first, the copies last
    return v, f + 1, len(seam)


def _mesh(v, f, colors=None):
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    if colors is not None:
        m.vertex_colors = o3d.utility.Vector3dVector(colors)
    return m


# --------------------------------------------------------------------------- n x n as given
@pytest.mark.parametrize("as_open3d", [False, True])
def test_laplacian_is_over_the_vertices_given(as_open3d, backend):
    v, f, seam = _seamed_sphere()
    given = (_mesh(v, f),) if as_open3d else (v, f)
    with pytest.warns(InputWarning, match=f"{seam} boundary vertices repeat") as caught:
        K, M = o3s.laplacian(*given, backend=backend)
    assert caught[0].filename == __file__                 # the caller's line
    assert K.shape == M.shape == (len(v), len(v))
    assert (K @ v).shape == v.shape                       # the failing call
    Kr, mr = scipy_cotangent(v, f)
    assert abs(K - Kr).max() <= 1e-12 * abs(Kr).max()
    np.testing.assert_allclose(M.diagonal(), mr, rtol=1e-12, atol=0)
    assert M.diagonal()[0] == 0 and abs(K[[0]]).sum() == 0          # the stray vertex: zero


def test_repair_returns_describes_operator_with_its_vertex_map():
    v, f, seam = _seamed_sphere()
    mesh = _mesh(v, f)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", o3s.RepairWarning)
        K, M, vertex_map = o3s.laplacian(mesh, repair=True, backend="numpy")
        d = o3s.describe(mesh, potential="none", k=8, samples=8, backend="numpy")
    n = len(v) - seam - 1                                 # seam merged, stray vertex dropped
    assert K.shape == M.shape == (n, n) and vertex_map.shape == (n,)
    assert vertex_map[0] == 1                             # the stray vertex 0 is gone
    np.testing.assert_array_equal(vertex_map, d.vertex_map)     # describe's one index space
    np.testing.assert_array_equal(d.index_from_input(vertex_map), np.arange(n))
    np.testing.assert_array_equal(v[vertex_map], d.mesh.vertices)
    # the repaired operator is the closed sphere's: the cotangent matrices of its own arrays
    Kr, mr = scipy_cotangent(d.mesh.vertices, d.mesh.triangles)
    assert abs(K - Kr).max() <= 1e-12 * abs(Kr).max()
    np.testing.assert_allclose(M.diagonal(), mr, rtol=1e-12)
    assert (K @ v[vertex_map]).shape == (n, 3)


def test_a_repair_option_without_repair_is_refused():
    v, f = icosphere(1)
    with pytest.raises(ValueError, match="repair=True"):
        o3s.laplacian(v, f, keep_largest=True)
    with pytest.raises(ValueError, match="repair=True"):
        o3s.laplacian(v, f, min_component=0.2)


def test_a_repeated_triangle_is_refused_without_repair(backend):
    v, f = icosphere(1)
    with pytest.raises(o3s.InvalidMeshError, match="1 triangles repeat"):
        o3s.laplacian(v, np.vstack([f, f[3, ::-1]]), backend=backend)


# --------------------------------------------------------------------------- one default
def test_one_min_component_default():
    from o3d_schrodinger.io.mesh import MIN_COMPONENT

    for fn in (o3s.as_mesh, o3s.laplacian, o3s.schrodinger_operator, o3s.describe):
        assert inspect.signature(fn).parameters["min_component"].default == MIN_COMPONENT, fn
    # and as_mesh uses it: a fragment of under 5 % of the area is dropped by default
    v, f = icosphere(2)
    small, sf = icosphere(0, radius=0.1)
    v2, f2 = np.vstack([v, small + 5.0]), np.vstack([f, sf + len(v)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", o3s.RepairWarning)
        assert o3s.as_mesh((v2, f2)).n == len(v)
        K, M, vmap = o3s.laplacian(v2, f2, repair=True, backend="numpy")
    assert K.shape == (len(v), len(v))


# --------------------------------------------------------------------------- sparse M
def test_every_layer_gives_a_sparse_mass_matrix():
    from o3d_schrodinger.discretization.operators import cotangent_laplacian, cotangent_operator

    v, f = icosphere(2)
    _, mr = scipy_cotangent(v, f)
    outputs = {"cotangent_laplacian": cotangent_laplacian(v, f, backend="numpy")[1],
               "cotangent_operator": cotangent_operator(v, f, backend="numpy")[1],
               "laplacian": o3s.laplacian(v, f, backend="numpy")[1],
               "schrodinger_operator": o3s.schrodinger_operator(v, f, V=np.ones(len(v)),
                                                                backend="numpy")[1]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", o3s.RepairWarning)
        outputs["Discretization.M"] = discretize((v, f)).M
    for name, M in outputs.items():
        assert sp.issparse(M) and M.shape == (len(v), len(v)), name
        assert M.nnz == len(v) and (M - sp.diags(M.diagonal())).count_nonzero() == 0, name
        np.testing.assert_allclose(M.diagonal(), mr, rtol=1e-12, err_msg=name)


# --------------------------------------------------------------------------- eigsh's order
def test_eigenpairs_takes_eigshs_arguments():
    v, f = icosphere(2)
    K, M = o3s.laplacian(v, f, backend="numpy")
    ref = np.sort(sla.eigsh(K, 10, M, sigma=-1e-3, which="LM")[0])
    vals, vecs = o3s.eigenpairs(K, 10, M)
    np.testing.assert_allclose(vals, ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(vecs.T @ (M @ vecs), np.eye(10), atol=1e-9)   # M-orthonormal
    diag = o3s.eigenpairs(K, 10, M.diagonal())[0]        # its diagonal does too
    np.testing.assert_allclose(diag, vals, rtol=1e-12, atol=1e-14)
    with pytest.warns(FutureWarning, match="eigenpairs"):
        old = o3s.eigenpairs(K, 10, mass=M.diagonal())[0]
    np.testing.assert_allclose(old, vals, rtol=1e-12, atol=1e-14)
    with pytest.raises(TypeError, match="mass"):
        o3s.eigenpairs(K, 10, M, mass=M)


def test_eigenpairs_refuses_a_consistent_mass():
    v, f = icosphere(1)
    K, M = o3s.laplacian(v, f, backend="numpy")
    with pytest.raises(o3s.SpectrumError, match="off-diagonal"):
        o3s.eigenpairs(K, 4, M + 0.01 * abs(K))


# --------------------------------------------------------------------------- the caller's V
def test_schrodinger_operator_takes_the_callers_potential(backend):
    v, f = icosphere(2)
    rng = np.random.default_rng(5)
    V = rng.uniform(0.0, 3.0, len(v))
    S, M = o3s.schrodinger_operator(v, f, V=V, backend=backend)
    Kr, mr = scipy_cotangent(v, f)
    ref = Kr + sp.diags(mr * V)
    assert abs(S - ref).max() <= 1e-12 * abs(ref).max()
    with pytest.raises(ValueError, match="one value per input vertex"):
        o3s.schrodinger_operator(v, f, V=V[:-1])
    with pytest.raises(ValueError, match="NaN"):
        o3s.schrodinger_operator(v, f, V=np.where(np.arange(len(v)) == 3, np.nan, V))


def test_a_given_potential_with_repair_follows_the_vertex_map():
    v, f, seam = _seamed_sphere()
    V = np.linalg.norm(v, axis=1)                         # equal on both copies of the seam
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", o3s.RepairWarning)
        S, M, vmap = o3s.schrodinger_operator(v, f, V=V, repair=True, backend="numpy")
        K, _, _ = o3s.laplacian(v, f, repair=True, backend="numpy")
    np.testing.assert_allclose((S - K).diagonal(), M.diagonal() * V[vmap], rtol=1e-12)


def test_the_texture_potential_over_the_vertices_given(textured_sphere):
    """Without V, the texture potential describe makes, on every input vertex."""
    v, f, c = textured_sphere
    S, M = o3s.schrodinger_operator(v, f, c, backend="numpy")
    d = o3s.describe((v, f, c), k=8, samples=8, backend="numpy")
    K, _ = o3s.laplacian(v, f, backend="numpy")
    np.testing.assert_allclose((S - K).diagonal(), M.diagonal() * d.potential, rtol=1e-10,
                               atol=1e-14)


# --------------------------------------------------------------------------- (n, 3) clouds
def test_an_n_by_3_array_is_a_point_cloud():
    v, _ = icosphere(3)
    K, M = o3s.laplacian(v, backend="numpy")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(v))
    Kc, Mc = o3s.laplacian(cloud, backend="numpy")
    assert K.shape == (len(v), len(v))
    assert abs(K - Kc).max() == 0 and abs(M - Mc).max() == 0
    vals = np.sort(sla.eigsh(K, 4, M, sigma=-1e-3, which="LM")[0])
    np.testing.assert_allclose(vals[1:4], 2.0, rtol=0.05)    # the unit sphere's l = 1
    S, _ = o3s.schrodinger_operator(v, V=np.full(len(v), 2.0), backend="numpy")
    np.testing.assert_allclose((S - K).diagonal(), 2.0 * M.diagonal(), rtol=1e-12)
    with pytest.raises(o3s.InvalidMeshError, match="repeat another point"):
        o3s.laplacian(np.vstack([v, v[:3]]), backend="numpy")
