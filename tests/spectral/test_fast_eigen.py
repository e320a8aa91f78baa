"""The block Krylov-Schur solver against LAPACK and ARPACK; the tables it is fed from."""

import csv

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from o3d_schrodinger.errors import SpectrumError
from o3d_schrodinger.spectral import factor_cache, factorization, krylov
from o3d_schrodinger.spectral.krylov import block_krylov_schur
from o3d_schrodinger.spectral.factorization import cholespy_available, cholmod_available, count_below, qdldl_available, shift_invert
from o3d_schrodinger.discretization.operators import (bandwidth, edge_lengths, laplacian,
                                                      natural_scale, potential,
                                                      vertex_gradient_norm)
from o3d_schrodinger.spectral.spectrum import check_converged, default_shift, eigenpairs
from o3d_schrodinger.discretization.topology import build_topology

from conftest import cluster_angles, icosphere, require_module

FACTORS = (["superlu"] + (["cholmod"] if cholmod_available() else [])
           + (["cholespy"] if cholespy_available() else [])
           + (["qdldl"] if qdldl_available() else []))


def bumpy_operator(subdivisions=3, seed=1):
    """A sphere with random radial bumps and a random potential: no symmetry, no multiplicity."""
    v, f = icosphere(subdivisions)
    rng = np.random.default_rng(seed)
    v = v * (1.0 + 0.05 * rng.standard_normal(len(v)))[:, None]
    L = laplacian(v, f, bandwidth(v, f), backend="numpy")
    V = 5.0 * natural_scale(L, v, f) * rng.random(len(v))
    return (L + sp.diags(V)).tocsr()


@pytest.fixture(scope="module")
def bumpy():
    S = bumpy_operator()
    dense_vals, dense_vecs = np.linalg.eigh(S.toarray())
    return S, dense_vals, dense_vecs


@pytest.mark.parametrize("factor", FACTORS)
def test_block_matches_lapack(bumpy, factor):
    S, dvals, dvecs = bumpy
    k = 20
    vals, vecs = eigenpairs(S, k, method="block", factor=factor)
    np.testing.assert_allclose(vals, dvals[:k], rtol=1e-10)
    assert cluster_angles(dvals[:k], vecs, dvecs[:, :k]) < 1e-8
    np.testing.assert_allclose(vecs.T @ vecs, np.eye(k), atol=1e-10)


def test_block_contract(bumpy):
    S, _, _ = bumpy
    a = eigenpairs(S, 12, method="block")
    b = eigenpairs(S, 12, method="block")
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    vals, vecs = a
    assert np.all(np.diff(vals) >= 0) and vals[0] >= 0
    big = np.abs(vecs).argmax(axis=0)
    assert np.all(vecs[big, np.arange(12)] > 0)


def test_multiplicity_larger_than_block_is_found():
    # the icosphere Laplacian has exactly repeated eigenvalues (icosahedral symmetry: 3 and 5),
    # clusters larger than a block of 2
    v, f = icosphere(3)
    L = laplacian(v, f, bandwidth(v, f), backend="numpy")
    dense = np.linalg.eigvalsh(L.toarray())
    k = 16
    vals, vecs = eigenpairs(L, k, method="block", block=2)
    np.testing.assert_allclose(vals[1:], dense[1:k], rtol=1e-9)
    assert vals[0] == pytest.approx(0, abs=1e-10 * dense[k])
    np.testing.assert_allclose(vecs.T @ vecs, np.eye(k), atol=1e-10)
    residual = np.linalg.norm(L @ vecs - vecs * vals, axis=0)
    assert residual.max() < 1e-8 * dense[k]


def test_a_missed_eigenvalue_is_detected(bumpy, monkeypatch):
    import o3d_schrodinger.spectral.spectrum as spectrum

    real = spectrum.block_krylov_schur
    calls = []

    def drops_one(solve, n, k, **kw):  # skips the 4th pair on its first `misses` calls
        theta, X, info = real(solve, n, k + 1, **kw)
        calls.append(kw["block"])
        if len(calls) <= misses:
            keep = np.r_[0:3, 4:k + 1]
            return theta[keep], X[:, keep], info
        return theta[:k], X[:, :k], info

    S, dvals, _ = bumpy
    monkeypatch.setattr(spectrum, "block_krylov_schur", drops_one)
    misses = 1
    vals, _ = eigenpairs(S, 10, method="block", block=4, verify=True)
    np.testing.assert_allclose(vals, dvals[:10], rtol=1e-10)
    assert calls == [4, 8]  # the count found the gap and the block grew
    calls.clear()
    misses = 99
    with pytest.raises(SpectrumError, match="missed"):
        eigenpairs(S, 10, method="block", block=16, verify=True)
    calls.clear()
    # no multiple eigenvalue here, so "auto" does not count: a block Krylov space cannot miss
    # a simple eigenvalue, only this simulated solver can
    vals, _ = eigenpairs(S, 10, method="block", block=4)
    assert calls == [4]
    calls.clear()
    vals, _ = eigenpairs(S, 10, method="block", block=4, verify=False)
    assert not np.isclose(vals, dvals[3], rtol=1e-6).any()  # unverified, the gap goes unseen


def test_count_below_matches_lapack(bumpy):
    S, dvals, _ = bumpy
    for j in (0, 5, 17):
        x = 0.5 * (dvals[j] + dvals[j + 1])
        assert count_below(S, x) == j + 1
        assert count_below(S, x, factor="superlu") == j + 1


def test_krylov_schur_on_diagonal_operator():
    # an operator with a known spectrum: theta_i = 1 / (i + 1); no factorisation involved
    n, k = 500, 15
    d = 1.0 / np.arange(1, n + 1)
    theta, X, info = block_krylov_schur(lambda B: d[:, None] * B, n, k, block=4, tol=1e-12,
                                        reorth=2.0)
    np.testing.assert_allclose(theta, d[:k], rtol=1e-12)
    np.testing.assert_allclose(np.abs(X[np.arange(k), np.arange(k)]), 1.0, atol=1e-9)
    assert info.solves % 4 == 0 and info.converged == k


def test_shift_invert_solves(bumpy):
    S, _, _ = bumpy
    A = (S - default_shift(S) * sp.eye(S.shape[0])).tocsc()
    B = np.random.default_rng(0).standard_normal((S.shape[0], 3))
    for factor in FACTORS:
        solve, name = shift_invert(A, factor=factor)
        assert name.startswith(factor)
        np.testing.assert_allclose(A @ solve(B), B, atol=1e-9)


def test_cvxopt_solves_blocks_without_a_device(bumpy, monkeypatch):
    """Without an OpenCL device cvxopt's CHOLMOD solves blocks on the host, again and again
    (reading its factor back for the device would leave it symbolic: only a device may)."""
    require_module("cvxopt", "cvxopt (a dependency) is not installed")
    from o3d_schrodinger.discretization import opencl

    monkeypatch.setattr(opencl, "available", lambda: False)
    S, _, _ = bumpy
    A = (S - default_shift(S) * sp.eye(S.shape[0])).tocsc()
    B = np.random.default_rng(1).standard_normal((S.shape[0], 4))
    solve, name = shift_invert(A, factor="cvxopt")
    assert name.startswith("cvxopt")
    for _ in range(2):
        np.testing.assert_allclose(A @ solve(B), B, atol=1e-9)
    np.testing.assert_allclose(A @ solve(B[:, 0]), B[:, 0], atol=1e-9)


def test_an_indefinite_matrix_falls_back_to_superlu(bumpy):
    S, _, _ = bumpy
    vals = np.linalg.eigvalsh(S.toarray())
    A = (S - 0.5 * (vals[3] + vals[4]) * sp.eye(S.shape[0])).tocsc()  # four negative eigenvalues
    B = np.random.default_rng(1).standard_normal((S.shape[0], 2))
    for factor in [f for f in FACTORS if f != "superlu"]:
        solve, name = shift_invert(A, factor=factor)
        assert name.startswith("superlu")
        np.testing.assert_allclose(A @ solve(B), B, atol=1e-8)


def test_options_are_checked(bumpy):
    S, _, _ = bumpy
    with pytest.raises(ValueError, match="method"):
        eigenpairs(S, 5, method="lanczos")
    with pytest.raises(ValueError, match="block"):
        eigenpairs(S, 5, block=0)
    with pytest.raises(ValueError, match="factor"):
        eigenpairs(S, 5, factor="mumps")
    small = S[:60, :60]
    with pytest.raises(SpectrumError, match="block"):
        eigenpairs(small, 20, method="block")
    if not cholmod_available():
        with pytest.raises(SpectrumError, match="scikit-sparse"):
            eigenpairs(S, 5, method="block", factor="cholmod")


def test_topology_tables_match_a_direct_construction():
    v, f = icosphere(1)
    rng = np.random.default_rng(3)
    f = f[rng.permutation(len(f))]
    topo = build_topology(f, len(v))
    tris = {}
    for t, tri in enumerate(f):
        for a in range(3):
            for b in range(3):
                if a != b:
                    tris.setdefault((int(tri[a]), int(tri[b])), []).append(t)
    for i in range(len(v)):
        cols = topo.indices[topo.indptr[i]:topo.indptr[i + 1]]
        assert list(cols) == sorted({j for (r, j) in tris if r == i} | {i})
        for pos in range(topo.indptr[i], topo.indptr[i + 1]):
            j = int(topo.indices[pos])
            got = list(topo.entry_tris[topo.entry_ptr[pos]:topo.entry_ptr[pos + 1]])
            assert got == ([-1] if j == i else sorted(tris[(i, j)]))
        inc = [(t, c) for t, tri in enumerate(f) for c in range(3) if tri[c] == i]
        lo, hi = topo.vt_ptr[i], topo.vt_ptr[i + 1]
        assert list(zip(topo.vt_tri[lo:hi], topo.vt_corner[lo:hi])) == inc
    edges = {tuple(sorted((int(a), int(b)))) for tri in f for a, b in zip(tri, np.roll(tri, -1))}
    brute = [np.linalg.norm(v[a] - v[b]) for a, b in sorted(edges)]
    np.testing.assert_allclose(edge_lengths(v, f), brute, rtol=1e-15)


def test_opencl_keeps_topology_on_device(opencl_required):
    S = bumpy_operator(2)
    v, f = icosphere(2)
    topo = build_topology(f, len(v))
    s = bandwidth(v, f)
    first = laplacian(v, f, s, backend="opencl", topology=topo)
    assert topo.device  # the tables were uploaded once ...
    again = laplacian(v * 1.5, f, s, backend="opencl", topology=topo)  # ... and reused
    np.testing.assert_array_equal(first.indices, again.indices)
    np.testing.assert_allclose(again.toarray(), laplacian(v * 1.5, f, s, backend="numpy").toarray(),
                               rtol=1e-12, atol=1e-12 * abs(first).max())
    assert S.shape == first.shape


@pytest.mark.tosca
def test_wolf_matches_arpack(tosca_dir):
    import open3d as o3d

    from o3d_schrodinger.io.mesh import intensity_from_colors

    with open(tosca_dir / "labels.csv", newline="") as fh:
        rows = {r["file"]: r for r in csv.DictReader(fh)}
    name = "wolf0.ply" if "wolf0.ply" in rows else next(iter(rows))
    m = o3d.io.read_triangle_mesh(str(tosca_dir / name))
    v, f = np.asarray(m.vertices), np.asarray(m.triangles)
    L = laplacian(v, f, bandwidth(v, f), backend="numpy")
    grad = vertex_gradient_norm(v, f, intensity_from_colors(np.asarray(m.vertex_colors)),
                                backend="numpy")
    h = float(np.median(edge_lengths(v, f)))
    S = (L + sp.diags(potential("log-gradient", gradient=grad, alpha=1e3 * natural_scale(L, v, f),
                                beta=h))).tocsr()
    k = 60
    vals, vecs = eigenpairs(S, k)  # the default: the block solver
    shift = default_shift(S)
    ref_vals, ref_vecs = sla.eigsh(S.tocsc(), k=k, sigma=shift, which="LM", tol=0,
                                   v0=np.ones(S.shape[0]))
    order = np.argsort(ref_vals)
    ref_vals, ref_vecs = ref_vals[order], ref_vecs[:, order]
    np.testing.assert_allclose(vals, ref_vals, rtol=1e-8)
    assert cluster_angles(ref_vals, vecs, ref_vecs) < 1e-7


def test_pip_only_factorisations_are_installed():
    # cholespy (Cholesky) and qdldl (LDL^T counts) are plain dependencies: the fast paths must
    # not depend on SuiteSparse from the system
    assert cholespy_available() and qdldl_available()


def test_every_factorisation_gives_the_same_eigenpairs(bumpy):
    S, dvals, dvecs = bumpy
    k = 24
    results = {f: eigenpairs(S, k, method="block", factor=f) for f in FACTORS}
    ref_vals, ref_vecs = results["superlu"]
    for f, (vals, vecs) in results.items():
        np.testing.assert_allclose(vals, ref_vals, rtol=1e-10, err_msg=f)
        assert cluster_angles(ref_vals, vecs, ref_vecs) < 1e-8, f
    # and the same as LAPACK on the dense matrix
    assert cluster_angles(dvals[:k], ref_vecs, dvecs[:, :k]) < 1e-8


@pytest.mark.parametrize("one_copy", [False, True])
@pytest.mark.parametrize("width", [1, 3, 8, 13])
def test_opencl_block_solve_is_qdldl_column_by_column(bumpy, opencl_required, width, one_copy,
                                                      monkeypatch):
    """kernels/ldl.cl against QDLDL's own solver, one column at a time: equal to the bit (the
    same sums in the same order), for blocks narrower than, equal to and wider than 8; with the
    factor by rows and columns (``ldl_solve``) and by columns only (``ldl_solve_cols``, the
    large meshes')."""
    import qdldl

    monkeypatch.setattr(factorization, "ONE_COPY_MIN", 0 if one_copy else 10 ** 9)
    S, _, _ = bumpy
    A = sp.csc_matrix(S + 0.1 * sp.eye(S.shape[0]))
    A.sort_indices()
    solve, name = shift_invert(A, factor="qdldl")
    assert name == "qdldl"
    B = np.random.default_rng(width).standard_normal((S.shape[0], width))
    X = solve(B)
    reference = qdldl.Solver(sp.triu(A, format="csc"), upper=True)
    columns = np.column_stack([reference.solve(np.ascontiguousarray(B[:, j]))
                               for j in range(width)])
    assert X.shape == B.shape
    assert np.array_equal(X, columns)
    assert np.abs(A @ X - B).max() < 1e-10 * np.abs(B).max()
    if width > 1:  # a single column is QDLDL's own solve
        assert solve._device, "the block went to the OpenCL kernel"
        assert len(solve._device[2]) == (5 if one_copy else 8)  # the tables on the device


def test_qdldl_blocks_without_opencl_give_the_same_numbers(bumpy, opencl_required, monkeypatch):
    S, _, _ = bumpy
    A = sp.csc_matrix(S + 0.1 * sp.eye(S.shape[0]))
    A.sort_indices()
    B = np.random.default_rng(5).standard_normal((S.shape[0], 8))
    on_device = shift_invert(A, factor="qdldl")[0](B)
    from o3d_schrodinger.discretization import opencl

    monkeypatch.setattr(opencl, "available", lambda: False)
    solve = shift_invert(A, factor="qdldl")[0]
    assert np.array_equal(solve(B), on_device)
    assert solve._device is False  # solved column by column


def test_a_released_qdldl_factor_is_reused_for_the_same_pattern(bumpy):
    """The ordering of a solver released into a FactorCache serves the next factorisation of the
    same pattern made with that cache, with the numbers of a fresh factorisation; another
    pattern, or no cache, gets a fresh one."""
    import qdldl

    S, _, _ = bumpy
    n = S.shape[0]
    first = sp.csc_matrix(S + 0.1 * sp.eye(n))
    second = sp.csc_matrix(S + 0.7 * sp.eye(n))
    other = sp.csc_matrix(sp.diags(np.arange(1.0, n + 1)) + sp.eye(n, k=2) * 0.1
                          + sp.eye(n, k=-2) * 0.1)
    b = np.random.default_rng(3).standard_normal(n)
    with factor_cache.FactorCache() as cache:
        solve, _ = shift_invert(first, factor="qdldl", cache=cache)
        pooled = solve._factor
        solve.release()
        with pytest.raises(RuntimeError, match="released"):
            solve(b)
        assert len(cache) == 1
        again, _ = shift_invert(second, factor="qdldl", cache=cache)
        assert again._factor is pooled and len(cache) == 0  # taken, refactorised in place
        fresh = qdldl.Solver(sp.triu(second, format="csc"), upper=True)
        assert np.array_equal(again(b), fresh.solve(b))
        again.release()
        third, _ = shift_invert(other, factor="qdldl", cache=cache)  # another pattern
        assert third._factor is not pooled and len(cache) == 0
        np.testing.assert_allclose(other @ third(b), b, atol=1e-10)
        held = third._factor
        third.release()
    assert len(cache) == 0  # closed with the block
    fourth, _ = shift_invert(other, factor="qdldl")  # no cache: fresh
    assert fourth._factor is not held
    fourth.release()  # without a cache the factor is simply dropped


@pytest.mark.parametrize("ordering", ["amd", "metis"])
def test_cvxopt_cholmod_matches_lapack(bumpy, ordering, monkeypatch):
    """CHOLMOD's supernodal LL^T (cvxopt), its permutation read back and its factor rewritten as
    L D L^T for the block solve: the eigenpairs of LAPACK, and a solve to round-off, with AMD and
    with METIS's nested dissection."""
    require_module("cvxopt", "cvxopt (a dependency) is not installed")
    if ordering == "metis":
        require_module("pymetis", "pymetis (a dependency) is not installed")
    monkeypatch.setattr(factorization, "ND_MIN", 0 if ordering == "metis" else 10 ** 9)
    S, dvals, dvecs = bumpy
    k = 20
    vals, vecs = eigenpairs(S, k, method="block", factor="cvxopt")
    np.testing.assert_allclose(vals, dvals[:k], rtol=1e-10)
    assert cluster_angles(dvals[:k], vecs, dvecs[:, :k]) < 1e-8
    A = sp.csc_matrix(S - (dvals[0] - 1.0) * sp.eye(S.shape[0]))
    solve, name = shift_invert(A, factor="cvxopt")
    assert name == "cvxopt" and solve.ordering == ordering
    B = np.random.default_rng(5).standard_normal((S.shape[0], 3))
    np.testing.assert_allclose(A @ solve(B), B, atol=1e-9)
    L, d, perm = shift_invert(A, factor="cvxopt")[0]._ldl_tables()  # (once per factor)
    P = sp.eye(S.shape[0], format="csr")[perm]
    Lu = L + sp.eye(S.shape[0])
    np.testing.assert_allclose((Lu @ sp.diags(d) @ Lu.T).toarray(), (P @ A @ P.T).toarray(),
                               atol=1e-12 * abs(A).max())
    with pytest.raises(factorization.NotDefiniteError):
        shift_invert(sp.csc_matrix(S - 0.5 * (dvals[3] + dvals[4]) * sp.eye(S.shape[0])),
                     factor="cvxopt", definite=True)


@pytest.mark.parametrize("threads", [2, 3, 4])
def test_block_solver_threads_give_the_same_bits(bumpy, threads):
    """The basis products are summed over fixed row slices, whatever the number of threads."""
    S, _, _ = bumpy
    n = S.shape[0]
    solve, _ = shift_invert(S - 0.01 * sp.eye(n, format="csc"), factor="superlu")
    one = block_krylov_schur(solve, n, 20, seed=4)
    many = block_krylov_schur(solve, n, 20, seed=4, threads=threads)
    assert np.array_equal(one[0], many[0]) and np.array_equal(one[1], many[1])
    assert one[2].as_dict() == many[2].as_dict()


def test_auto_factor_takes_qdldl_only_with_a_device(opencl_required, monkeypatch):
    monkeypatch.setattr(factorization, "cholmod_available", lambda: False)
    assert factorization.factor_choice("auto", 50_000) == "qdldl"
    assert factorization.factor_choice("auto", 210_000) == "qdldl"
    monkeypatch.setattr(factorization, "cvxopt_available", lambda: False)
    assert factorization.factor_choice("auto", factorization.QDLDL_MAX + 1) == "cholespy"
    monkeypatch.setattr(factorization, "cvxopt_available", lambda: True)
    assert factorization.factor_choice("auto", factorization.QDLDL_MAX + 1) == "cvxopt"
    monkeypatch.setattr(factorization, "_opencl_available", lambda: False)
    assert factorization.factor_choice("auto", factorization.QDLDL_MAX + 1) == "cholespy"
    assert factorization.factor_choice("auto", 50_000) == "cholespy"
    monkeypatch.setattr(factorization, "cholespy_available", lambda: False)
    assert factorization.factor_choice("auto", 50_000) == "superlu"


def test_count_below_with_each_ldlt(bumpy, monkeypatch):
    S, dvals, _ = bumpy
    x = 0.5 * (dvals[9] + dvals[10])
    assert count_below(S, x) == 10  # CHOLMOD where installed
    monkeypatch.setattr(factorization, "cholmod_available", lambda: False)
    assert count_below(S, x) == 10  # QDLDL
    monkeypatch.setattr(factorization, "qdldl_available", lambda: False)
    assert count_below(S, x) == 10  # SuperLU in symmetric mode


def test_converged_pairs_are_checked_against_the_eigen_equation(bumpy, monkeypatch):
    S, dvals, dvecs = bumpy
    k = 12
    good = check_converged(S, dvals[:k], dvecs[:, :k])
    assert good["residual"] < 1e-12 and good["orthonormality"] < 1e-12
    wrong = dvecs[:, :k].copy()
    wrong[:, 3] = dvecs[:, k + 5]  # an orthonormal vector of another eigenvalue
    with pytest.raises(SpectrumError, match="eigen-equation"):
        check_converged(S, dvals[:k], wrong)
    skewed = dvecs[:, :k].copy()
    skewed[:, 1] += 1e-6 * skewed[:, 0]  # the right span, but not orthonormal
    with pytest.raises(SpectrumError, match="orthonormal"):
        check_converged(S, dvals[:k], skewed, residual_rtol=1.0)
    # a solver returning such pairs is caught by eigenpairs itself
    from o3d_schrodinger.spectral import spectrum

    def bad_solver(solve, n, kk, **kw):
        theta, X, info = krylov.block_krylov_schur(solve, n, kk, **kw)
        X = X.copy()
        X[:, 0] = X[:, -1]
        return theta, X, info

    monkeypatch.setattr(spectrum, "block_krylov_schur", bad_solver)
    with pytest.raises(SpectrumError):
        eigenpairs(S, k, method="block", verify=False)


def test_auto_verify_grows_the_block_through_sphere_multiplicities(monkeypatch):
    """On a round sphere l = 1, 2 have 3 and 5 eigenvalues (icosahedral symmetry keeps them
    exactly equal): a block of 2 cannot hold them, the found clusters reveal it, the count
    runs and the block grows until LAPACK's spectrum is matched, multiplicities and all."""
    import o3d_schrodinger.spectral.spectrum as spectrum
    from o3d_schrodinger.discretization.operators import cotangent_laplacian

    v, f = icosphere(3)
    K, mass = cotangent_laplacian(v, f, backend="numpy")
    S = sp.diags(mass ** -0.5) @ K @ sp.diags(mass ** -0.5)
    dense = np.linalg.eigvalsh(S.toarray())
    counts = []
    real = spectrum.count_below
    monkeypatch.setattr(spectrum, "count_below",
                        lambda *a, **kw: counts.append(1) or real(*a, **kw))
    vals, _ = eigenpairs(K, 12, mass=mass, method="block", block=2)
    np.testing.assert_allclose(vals[1:], dense[1:12], rtol=1e-9)
    assert counts  # the clusters triggered the count
    assert spectrum.largest_cluster(vals, -1e-3) == 5


def test_failure_paths_of_the_block_solver(bumpy, monkeypatch, caplog):
    """Each remedy of _solve_block runs when its failure happens, and gives up with a clear
    error when it cannot help."""
    import logging

    import o3d_schrodinger.spectral.spectrum as spectrum

    S, dvals, _ = bumpy
    real = spectrum.block_krylov_schur
    seen = []

    # 1. no convergence with one Gram-Schmidt pass: retried with full re-orthogonalisation
    def fails_once(solve, n, k, **kw):
        seen.append((kw["block"], kw["reorth"]))
        if len(seen) == 1:
            raise RuntimeError("no convergence after 60 restarts (9 of 10 pairs converged)")
        return real(solve, n, k, **kw)

    monkeypatch.setattr(spectrum, "block_krylov_schur", fails_once)
    with caplog.at_level(logging.INFO, logger="o3d_schrodinger.spectral.spectrum"):
        vals, _ = eigenpairs(S, 10, method="block", block=4)
    np.testing.assert_allclose(vals, dvals[:10], rtol=1e-10)
    assert seen == [(4, spectrum.REORTH), (4, 2.0)]
    assert "full re-orthogonalisation" in caplog.text

    # 2. still stalling with full re-orthogonalisation: the block grows, then gives up
    seen.clear()

    def always_stalls(solve, n, k, **kw):
        seen.append((kw["block"], kw["reorth"]))
        raise RuntimeError("no convergence after 12 restarts (3 of 10 pairs converged)")

    monkeypatch.setattr(spectrum, "block_krylov_schur", always_stalls)
    with pytest.raises(SpectrumError, match="no convergence"):
        eigenpairs(S, 10, method="block", block=16)
    assert seen == [(16, spectrum.REORTH), (16, 2.0), (32, 2.0)]  # block 64 does not fit n = 642

    # 3. spurious pairs: more eigenvalues found below x than the matrix has
    def duplicates_one(solve, n, k, **kw):
        theta, X, info = real(solve, n, k, **kw)
        theta = theta.copy()
        theta[-1] = 0.5 * (theta[3] + theta[4])  # a made-up eigenvalue instead of the top one
        return theta, X, info

    monkeypatch.setattr(spectrum, "block_krylov_schur", duplicates_one)
    monkeypatch.setattr(spectrum, "check_converged", lambda *a, **kw: {})
    with pytest.raises(SpectrumError, match="spurious"):
        eigenpairs(S, 10, method="block", block=4, verify=True)

    # 4. a count that cannot be made is logged, and the pairs are kept
    monkeypatch.setattr(spectrum, "block_krylov_schur", real)
    monkeypatch.setattr(spectrum, "count_below", lambda *a, **kw: None)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="o3d_schrodinger.spectral.spectrum"):
        vals, _ = eigenpairs(S, 10, method="block", block=4, verify=True)
    np.testing.assert_allclose(vals, dvals[:10], rtol=1e-10)
    assert "could not be made" in caplog.text


def test_krylov_stall_is_reported():
    # a solve that returns noise never converges: the stall rule stops it with the counts
    rng = np.random.default_rng(0)
    n = 400
    with pytest.raises(RuntimeError, match=r"no convergence after \d+ restarts \(\d+ of 10"):
        block_krylov_schur(lambda B: rng.standard_normal(B.shape), n, 10, block=4,
                           maxrestart=30)


def test_randomness_comes_through_rng(bumpy):
    S, dvals, _ = bumpy
    a_vals, a_vecs = eigenpairs(S, 12, method="block", rng=np.random.default_rng(7))
    b_vals, b_vecs = eigenpairs(S, 12, method="block", rng=7)
    c_vals, c_vecs = eigenpairs(S, 12, method="block", seed=7)
    assert np.array_equal(a_vecs, b_vecs) and np.array_equal(b_vecs, c_vecs)
    d_vals, d_vecs = eigenpairs(S, 12, method="block", rng=8)
    np.testing.assert_allclose(d_vals, dvals[:12], rtol=1e-10)
    assert not np.array_equal(d_vecs, a_vecs)  # another start, the same (sign-fixed) pairs
    assert np.abs(np.abs(d_vecs) - np.abs(a_vecs)).max() < 1e-6
    for method in ("scipy", "block"):
        v1 = eigenpairs(S, 8, method=method, rng=3)[1]
        v2 = eigenpairs(S, 8, method=method, rng=3)[1]
        assert np.array_equal(v1, v2), method


def test_cvxopt_reads_its_factor_back_in_chunks_to_the_same_bits(bumpy, opencl_required,
                                                                  monkeypatch):
    """The factor read back from CHOLMOD column chunk by chunk (to bound the memory beside
    cvxopt's copy) is the factor read in one piece: the same solves, bit for bit."""
    require_module("cvxopt", "cvxopt is not installed")
    S, _, _ = bumpy
    A = (S + 0.1 * sp.eye(S.shape[0])).tocsc()
    B = np.random.default_rng(0).standard_normal((S.shape[0], 8))
    whole = shift_invert(A, factor="cvxopt")[0](B)
    monkeypatch.setattr(factorization, "LDL_CHUNK", 50)
    solve = shift_invert(A, factor="cvxopt")[0]
    assert np.array_equal(solve(B), whole) and solve._device
    assert np.abs(A @ whole - B).max() < 1e-10 * np.abs(B).max()
