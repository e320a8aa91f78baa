"""describe(): OpenCL = NumPy parity, invariances, robustness, and real TOSCA meshes."""

import json
import warnings

import numpy as np
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.pipeline import Description, describe_each
from o3d_schrodinger.signature.emd import emd_closed_form
from o3d_schrodinger.errors import DisconnectedOperatorWarning, InvalidTextureError
from o3d_schrodinger.discretization.operators import laplacian, vertex_gradient_norm, bandwidth

from conftest import icosphere, striped_colors

SMALL = dict(k=30, samples=30, bins=60, signature="histogram")


@pytest.fixture(scope="module")
def bumpy():
    """An irregular textured sphere-like shape (no symmetry, so eigenvalues are simple)."""
    rng = np.random.default_rng(11)
    v, f = icosphere(3)
    v = v * np.array([1.0, 0.8, 1.3]) * (1 + 0.05 * rng.standard_normal((len(v), 1)))
    c = striped_colors(v, 2.5) * 0.8 + 0.2 * rng.random((len(v), 1))
    return v, f, np.clip(c, 0, 1)


def test_opencl_matches_numpy(bumpy, opencl_required):
    v, f, c = bumpy
    intensity = c @ np.array([0.299, 0.587, 0.114])
    s = bandwidth(v, f)
    A = laplacian(v, f, s, backend="opencl")
    B = laplacian(v, f, s, backend="numpy")
    assert (A.indptr == B.indptr).all() and (A.indices == B.indices).all()
    # same terms, same order, the same exponential (portable_exp): bit for bit
    assert np.array_equal(A.data, B.data)
    ga = vertex_gradient_norm(v, f, intensity, backend="opencl")
    gb = vertex_gradient_norm(v, f, intensity, backend="numpy")
    assert np.array_equal(ga, gb)
    for operator in ("cotangent", "belkin"):
        da = describe((v, f, c), backend="opencl", operator=operator, **SMALL)
        db = describe((v, f, c), backend="numpy", operator=operator, **SMALL)
        assert da.params["backend"] == "opencl" and db.params["backend"] == "numpy"
        assert np.array_equal(da.eigenvalues, db.eigenvalues), operator
        assert np.array_equal(da.signature, db.signature), operator


def test_rigid_motion_and_permutation_invariance(bumpy):
    v, f, c = bumpy
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    base = describe((v, f, c), backend="numpy", **SMALL)
    moved = describe((v @ q.T + np.array([3.0, -2.0, 10.0]), f, c), backend="numpy", **SMALL)
    perm = rng.permutation(len(v))
    inv = np.argsort(perm)
    permuted = describe((v[perm], inv[f], c[perm]), backend="numpy", **SMALL)
    for other in (moved, permuted):
        np.testing.assert_allclose(other.eigenvalues, base.eigenvalues, rtol=1e-8)
        assert emd_closed_form(other.signature, base.signature) < 1e-3
    np.testing.assert_allclose(permuted.potential[inv], base.potential, rtol=1e-10, atol=1e-20)


@pytest.mark.parametrize("factor", [1e3, 1e-3, 1e6])
def test_uniform_scaling_leaves_signature_unchanged(bumpy, factor):
    v, f, c = bumpy
    base = describe((v, f, c), backend="numpy", **SMALL)
    scaled = describe((v * factor, f, c), backend="numpy", **SMALL)
    assert emd_closed_form(scaled.signature, base.signature) < 1e-3
    np.testing.assert_allclose(scaled.eigenvalues * factor ** 2, base.eigenvalues, rtol=1e-7)
    assert scaled.params["t"] == pytest.approx(base.params["t"] * factor ** 2, rel=1e-9)


def test_texture_changes_signature_and_none_ignores_it(bumpy):
    v, f, c = bumpy
    plain = describe((v, f, np.full_like(c, 0.5)), backend="numpy", **SMALL)
    none = describe((v, f, c), potential="none", backend="numpy", **SMALL)
    geometry_only = describe((v, f), potential="none", backend="numpy", **SMALL)
    textured = describe((v, f, c), backend="numpy", **SMALL)
    # constant colour: the potential is zero, the same as geometry only
    assert np.all(plain.potential == 0)
    np.testing.assert_allclose(plain.signature, none.signature, atol=1e-12)
    np.testing.assert_allclose(geometry_only.signature, none.signature, atol=1e-12)
    assert textured.potential.max() > 0
    assert emd_closed_form(textured.signature, none.signature) > 10 * emd_closed_form(plain.signature, none.signature) + 1e-3
    with pytest.raises(InvalidTextureError, match="no vertex colours"):
        describe((v, f), potential="log-gradient", backend="numpy", **SMALL)


@pytest.mark.parametrize("name", ["gradient", "intensity", "log-intensity"])
def test_other_potentials_and_strong_noise_stay_finite(bumpy, name):
    v, f, c = bumpy
    rng = np.random.default_rng(0)
    noisy = np.clip(c + rng.normal(0, 0.4, c.shape), 0, 1)
    for alpha0 in (None, 1e6):
        d = describe((v, f, noisy), potential=name, alpha0=alpha0, backend="numpy", **SMALL)
        assert np.all(np.isfinite(d.signature)) and d.signature.sum() == pytest.approx(1)
        assert np.all(d.potential >= 0) and np.all(np.isfinite(d.eigenvalues))


def test_paper_bandwidth_falls_apart_and_is_reported():
    """A grid with a strip of long edges: the paper's s = h/5 cuts it in two, 'robust' does not."""
    xs = np.arange(8.0)
    ys = np.r_[np.arange(8.0), 37.0 + np.arange(8.0)]
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    v = np.c_[X.ravel(), Y.ravel(), 0.05 * np.sin(X.ravel() + Y.ravel())]
    ny = ys.size
    f = []
    for i in range(xs.size - 1):
        for j in range(ny - 1):
            a, b, c_, d = i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1
            f += [[a, b, c_], [a, c_, d]]
    f = np.array(f)
    with pytest.warns(DisconnectedOperatorWarning, match="falls apart"):
        paper = describe((v, f), potential="none", operator="belkin", bandwidth="paper",
                         backend="numpy", k=10, samples=10)
    assert paper.params["operator_components"] == 2 and paper.params["near_zero_eigenvalues"] >= 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robust = describe((v, f), potential="none", operator="belkin", backend="numpy", k=10,
                          samples=10)
    assert robust.params["operator_components"] == 1 and robust.params["near_zero_eigenvalues"] == 1
    # the cotangent default has no bandwidth to cut the strip with
    cot = describe((v, f), potential="none", backend="numpy", k=10, samples=10)
    assert cot.params["operator_components"] == 1 and cot.params["near_zero_eigenvalues"] == 1


def test_params_are_complete_and_json(bumpy):
    v, f, c = bumpy
    d = describe((v, f, c), backend="numpy", **SMALL)
    p = json.loads(d.params_json())
    for key in ("bandwidth", "alpha", "beta", "t", "potential", "k", "samples", "bins", "histogram",
                "backend"):
        assert key in p
    assert p["histogram"]["rule"] == "rms" and p["k"] == 30 and p["bins"] == 60
    assert d.signature.shape == (60,) and d.eigenvalues.shape == (30,)
    assert np.all(np.diff(d.eigenvalues) >= 0)


@pytest.mark.tosca
def test_real_tosca_mesh(tosca_dir):
    """A real textured TOSCA mesh (wolf0, 4,344 vertices) through the default pipeline."""
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(tosca_dir / "wolf0.ply"))
    before = np.asarray(mesh.vertices).copy()
    d = describe(mesh)
    np.testing.assert_array_equal(np.asarray(mesh.vertices), before)   # caller's mesh untouched
    assert d.params["backend"] in ("opencl", "numpy")
    assert d.params["near_zero_eigenvalues"] == 1 and d.params["operator_components"] == 1
    # the default signature: ShapeDNA of the Schrodinger operator, lambda_j area / j ~ 4 pi
    assert d.eigenvalues.shape == (100,) and d.signature.shape == (100,)
    assert np.all(np.isfinite(d.signature)) and np.all(d.signature >= 0)
    assert 0.85 * 4 * np.pi < np.median(d.signature) < 1.6 * 4 * np.pi
    assert d.potential.max() > 0 and d.intensity.min() >= 0 and d.intensity.max() <= 1


def test_describe_each_equals_describe_per_set(bumpy):
    """One discretisation for three option sets: each description is describe's, bit for bit."""
    v, f, c = bumpy
    sets = [dict(potential="none", **SMALL), dict(SMALL),
            dict(potential="gradient", alpha0=30.0, **SMALL)]
    out = describe_each((v, f, c), sets)
    assert len(out) == 3
    for opts, (desc, caught) in zip(sets, out):
        ref = describe((v, f, c), **opts)
        assert np.array_equal(desc.signature, ref.signature)
        assert np.array_equal(desc.eigenvalues, ref.eigenvalues)
        assert np.array_equal(desc.eigenvectors, ref.eigenvectors)
        assert desc.params["potential"] == opts.get("potential", "log-gradient")
        assert not [w for w in caught if not issubclass(w.category, DeprecationWarning)]
    assert "mesh" in out[0][0].timings and "mesh" not in out[1][0].timings  # shared, timed once


def test_describe_each_returns_each_sets_error(bumpy):
    """No colours: with errors="return", V = 0 is described, the texture potential gets
    describe's error and a bad keyword fails alone too, each error in ``errors`` (its pair
    holds None, never the exception); by default the first error is raised."""
    v, f, _ = bumpy
    sets = [dict(potential="none", **SMALL), dict(SMALL), dict(kk=1)]
    out = describe_each((v, f), sets, errors="return")
    assert isinstance(out[0][0], Description) and out[1][0] is None and out[2][0] is None
    assert sorted(out.errors) == [1, 2]
    assert isinstance(out.errors[1], InvalidTextureError) and "colour" in str(out.errors[1])
    assert isinstance(out.errors[2], TypeError) and "kk" in str(out.errors[2])
    assert out.descriptions[0] is out[0].description
    with pytest.raises(InvalidTextureError, match="colour") as exc:
        describe_each((v, f), sets)
    assert "option set 1" in " ".join(getattr(exc.value, "__notes__", []))
    with pytest.raises(InvalidTextureError):
        describe((v, f), **SMALL)


def test_constant_potential_shifts_every_eigenvalue_by_alpha_times_it(bumpy):
    """(K + M c) phi = (lambda + c) M phi: a constant potential moves the whole spectrum by c,
    on an irregular mesh too. With the potential 'intensity' and one grey, c = alpha I with
    describe's documented alpha = alpha0 / area (cotangent operator: kappa = 1)."""
    v, f, _ = bumpy
    grey = np.full((len(v), 3), 0.4)
    a, b, c = (v[f[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = describe((v, f, grey), potential="none", k=20)
        shifted = describe((v, f, grey), potential="intensity", k=20, alpha0=50.0)
    expected = 50.0 / area * 0.4
    assert np.allclose(shifted.eigenvalues - plain.eigenvalues, expected, rtol=1e-7, atol=0)
