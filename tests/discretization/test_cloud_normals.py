"""Point clouds against their meshes: normal-aware neighbourhoods, the orientation check, thin
walls. The outside fact is the mesh's own cotangent spectrum (and, on real scans and TOSCA,
robust-laplacian's point-cloud operator as a second opinion)."""

from __future__ import annotations

import warnings

import numpy as np
import open3d as o3d
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.errors import RepairWarning
from o3d_schrodinger.discretization.pointcloud import (MAX_FLIPPED, estimate_normals,
                                                       flipped_fraction, normal_neighbours,
                                                       point_normals)
from o3d_schrodinger.pipeline import Points

from conftest import icosphere, require_module
from surfaces import thin_bowl


def relative_error(vals, ref):
    """Median relative error of lambda_2..lambda_k."""
    return float(np.median(np.abs(vals[1:] - ref[1:]) / ref[1:]))


def quiet(fn, *args, **kw):
    """``fn(*args, **kw)`` with the repair warnings of a real scan silenced (they are tested
    elsewhere)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RepairWarning)
        return fn(*args, **kw)


def poisson_cloud(vertices, triangles, points, seed=0, colors=None):
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices),
                                  o3d.utility.Vector3iVector(triangles))
    if colors is not None:
        m.vertex_colors = o3d.utility.Vector3dVector(colors)
    m.compute_vertex_normals()
    o3d.utility.random.seed(seed)
    return m.sample_points_poisson_disk(points)


def test_orientation_check_tells_flipped_normals_from_a_thin_wall():
    v, f = icosphere(4)
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    assert flipped_fraction(v, n) == 0.0                       # outward normals of a sphere
    signs = np.where(np.random.default_rng(0).random(len(v)) < 0.5, -1.0, 1.0)
    assert flipped_fraction(v, n * signs[:, None]) > 10 * MAX_FLIPPED
    # two sheets 0.01 apart with outward normals: opposite normals, back to back, not flipped
    inner = 0.99 * v
    p = np.vstack([v, inner])
    normals = np.vstack([n, -n])
    assert flipped_fraction(p, normals) <= MAX_FLIPPED
    # Open3D's estimate, oriented, passes the check on the sphere
    assert flipped_fraction(v, estimate_normals(v)) <= MAX_FLIPPED


def test_point_normals_falls_back_from_unoriented_input_normals():
    v, _ = icosphere(3)
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    signs = np.where(np.random.default_rng(1).random(len(v)) < 0.5, -1.0, 1.0)
    got, how = point_normals(v, n * signs[:, None])
    assert how["normals"] == "estimated" and "fail the orientation check" in how["reason"]
    assert np.all(np.abs(np.einsum("ij,ij->i", got, n)) > 0.9)
    got, how = point_normals(v, n)
    assert how["normals"] == "input" and np.allclose(got, n, atol=1e-12)
    assert point_normals(v, n, mode="off")[0] is None
    with pytest.raises(ValueError, match="normals must be one of"):
        point_normals(v, n, mode="sideways")


def test_normal_neighbours_keep_the_point_s_own_sheet():
    v, _ = icosphere(3)
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    p = np.vstack([v, 0.995 * v])            # a wall far thinner than the spacing
    normals = np.vstack([n, -n])
    dist, idx, keep = normal_neighbours(p, normals, neighbors=10)
    outer = np.arange(len(v))
    assert np.all(keep[outer].sum(axis=1) >= 5)            # half of the nearest are on each sheet
    assert np.all(idx[outer][keep[outer]] < len(v))           # no neighbour on the inner sheet
    assert np.any(idx[outer, :10] >= len(v))                  # where plain k-NN would take them


@pytest.mark.slow
def test_thin_walled_bowl_cloud_has_its_mesh_s_spectrum():
    """A closed bowl whose wall is 0.4 point spacings thick: with the normals of the cloud its
    operator has the mesh's spectrum within 2 % (lambda_2..lambda_100, median relative error);
    the plain 30 nearest neighbours join the two sheets and miss it by far."""
    v, f = thin_bowl(0.02, segments=180, cap_points=60)
    ref = describe((v, f), potential="none", keep_eigenvectors=False, backend="numpy").eigenvalues
    cloud = poisson_cloud(v, f, 8000)
    d = describe(Points(cloud), potential="none", keep_eigenvectors=False, backend="numpy")
    assert d.params["normals"] == "input"
    assert relative_error(d.eigenvalues, ref) < 0.02
    plain = describe(Points(cloud, normals="off"), potential="none", keep_eigenvectors=False,
                     backend="numpy")
    assert plain.params["normals"] == "none"
    assert relative_error(plain.eigenvalues, ref) > 0.10


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ycb16k_bowl", "hope_butter", "scanned_red_bowl"])
def test_real_scan_clouds_have_their_mesh_s_spectrum(real_dev_dir, name):
    """8,000-point Poisson-disk clouds of real scans (a thin-walled bowl among them) within 2 %
    of the mesh's spectrum, nearer than robust-laplacian's point-cloud operator gets."""
    rl = require_module("robust_laplacian", "robust-laplacian is the second opinion here")
    from o3d_schrodinger.io.mesh import as_mesh
    from o3d_schrodinger.spectral.spectrum import eigenpairs

    md = as_mesh(real_dev_dir / f"{name}.ply", warn=False)
    ref = quiet(describe, real_dev_dir / f"{name}.ply", potential="none",
                keep_eigenvectors=False).eigenvalues
    cloud = poisson_cloud(md.vertices, md.triangles, 8000)
    d = describe(Points(cloud), potential="none", keep_eigenvectors=False)
    ours = relative_error(d.eigenvalues, ref)
    L, M = rl.point_cloud_laplacian(np.asarray(cloud.points))
    m = M.diagonal()
    theirs = relative_error(eigenpairs(L.tocsr(), 100, m, shift=-0.1 / m.sum())[0], ref)
    assert ours < 0.02 and ours < theirs


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cat0", "centaur0"])
def test_tosca_clouds_have_their_mesh_s_spectrum(tosca_dir, name):
    from o3d_schrodinger.io.mesh import as_mesh

    md = as_mesh(tosca_dir / f"{name}.ply", warn=False)
    ref = quiet(describe, tosca_dir / f"{name}.ply", potential="none",
                keep_eigenvectors=False).eigenvalues
    d = describe(Points(poisson_cloud(md.vertices, md.triangles, 8000)), potential="none",
                 keep_eigenvectors=False)
    assert relative_error(d.eigenvalues, ref) < 0.02


@pytest.mark.slow
def test_tosca_cloud_is_nearer_its_own_mesh_than_the_other_poses(tosca_dir):
    """An 8,000-point cloud of cat0 against the meshes of every cat pose: its own mesh is the
    nearest, by the parts signature with and without texture and by the spectrum alone."""
    import csv

    from o3d_schrodinger.pipeline import describe_each
    from o3d_schrodinger.retrieval.measuring.realbench import derived_copies
    from o3d_schrodinger.signature.kinds import kind_of

    with open(tosca_dir / "labels.csv", newline="", encoding="utf-8") as fh:
        cats = [r["file"] for r in csv.DictReader(fh) if r["class"] == "cat"]
    assert "cat0.ply" in cats and len(cats) >= 5
    sets = [dict(signature="parts", potential="none"), dict(signature="parts"),
            dict(signature="spectrum", potential="none")]
    meshes = {f: [d.signature for d, _ in describe_each(tosca_dir / f, sets)] for f in cats}
    _, cloud = derived_copies(tosca_dir / "cat0.ply")
    mine = [d.signature for d, _ in describe_each(Points(cloud), sets)]
    for i, opts in enumerate(sets):
        kind = kind_of(opts["signature"])
        d = {f: kind.pair(mine[i], meshes[f][i]) for f in cats}
        assert min(d, key=d.get) == "cat0.ply", (opts, sorted(d.items(), key=lambda x: x[1])[:3])
