"""One surface, one spectrum and one signature: TOSCA meshes against their own decimations and
point clouds sampled from them (Weyl's law and the between-pose spread decide, not us)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import o3d_schrodinger as o3s
from o3d_schrodinger.retrieval.measuring.fairsets import decimate

pytestmark = [pytest.mark.tosca, pytest.mark.slow]

SHAPES = {"horse": ("horse0", ("horse5", "horse6", "horse7")),
          "cat": ("cat0", ("cat1", "cat2", "cat3"))}
OTHERS = ("dog0", "centaur0", "david0")


def _describe(obj, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # repairs of the decimated meshes are reported, not errors
        return o3s.describe(obj, keep_eigenvectors=False, signature="both", **kw)


def _distance(a, b, kind):
    """EMD (bins) between the histogram parts, or Euclidean distance between the spectra."""
    from o3d_schrodinger.signature.kinds import kind_of

    parts = kind_of("both").parts(a.params["options"])
    ha, sa = (a.signature[parts[p]] for p in ("histogram", "spectrum"))
    hb, sb = (b.signature[parts[p]] for p in ("histogram", "spectrum"))
    return o3s.emd(ha, hb) if kind == "histogram" else float(np.linalg.norm(sa - sb))


@pytest.fixture(scope="module")
def fidelity(tosca_dir):
    import open3d as o3d

    out = {}
    for cls, (name, poses) in SHAPES.items():
        mesh = o3d.io.read_triangle_mesh(str(tosca_dir / f"{name}.ply"))
        small = decimate(mesh, 5000)
        for pot in ("none", "log-gradient"):
            out[cls, pot] = {
                "full": _describe(mesh, potential=pot),
                "5k": _describe(small, potential=pot),
                "poses": [_describe(tosca_dir / f"{p}.ply", potential=pot) for p in poses],
                "others": [_describe(tosca_dir / f"{p}.ply", potential=pot) for p in OTHERS],
            }
    return out


def _weyl(d):
    return d.eigenvalues[-1] * d.params["area"] / (4 * np.pi * len(d.eigenvalues))


@pytest.mark.parametrize("cls", sorted(SHAPES))
def test_spectrum_does_not_follow_the_resolution(fidelity, cls):
    full, small = fidelity[cls, "none"]["full"], fidelity[cls, "none"]["5k"]
    assert small.params["n_vertices"] < full.params["n_vertices"] / 3
    ratio = [d.eigenvalues[-1] / d.eigenvalues[1] for d in (full, small)]
    assert ratio[1] == pytest.approx(ratio[0], rel=0.05)
    for d in (full, small):
        assert 0.85 <= _weyl(d) <= 1.15


@pytest.mark.parametrize("cls", sorted(SHAPES))
@pytest.mark.parametrize("pot", ["none", "log-gradient"])
@pytest.mark.parametrize("kind", ["histogram", "spectrum"])
def test_signature_between_resolutions_is_within_the_pose_spread(fidelity, cls, pot, kind):
    """Decimating to 5k vertices moves the signature about as much as changing the pose does
    (its class's median) and far less than going to another class."""
    f = fidelity[cls, pot]
    res = _distance(f["full"], f["5k"], kind)
    poses = np.median([_distance(f["full"], p, kind) for p in f["poses"]])
    others = np.median([_distance(f["full"], p, kind) for p in f["others"]])
    assert res <= 2.5 * poses, (res, poses)
    assert res <= others / 3.0, (res, others)


@pytest.fixture(scope="module")
def cloud_and_mesh(tosca_dir):
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(tosca_dir / "horse0.ply"))
    o3d.utility.random.seed(0)
    cloud = mesh.sample_points_poisson_disk(8000)
    return mesh, cloud


def test_point_cloud_gets_its_mesh_spectrum(cloud_and_mesh):
    mesh, cloud = cloud_and_mesh
    dm = _describe(mesh, potential="none")
    dc = _describe(cloud, potential="none")
    ratio = dc.eigenvalues[1:] / dm.eigenvalues[1:]
    assert np.all(np.abs(ratio - 1) < 0.25), ratio.round(3)
    assert np.median(np.abs(ratio - 1)) < 0.1
    assert dc.params["area"] == pytest.approx(dm.params["area"], rel=0.05)


@pytest.mark.parametrize("pot", ["none", "log-gradient"])
def test_point_cloud_signature_is_nearer_its_mesh_than_other_classes(cloud_and_mesh, tosca_dir, pot):
    mesh, cloud = cloud_and_mesh
    dm = _describe(mesh, potential=pot)
    dc = _describe(cloud, potential=pot)
    others = [_describe(tosca_dir / f"{p}.ply", potential=pot) for p in OTHERS]
    # the histogram only: the cloud's eigenvalues are 7 % off its mesh's in the median (the
    # union of local triangulations is not intrinsically Delaunay), which the spectrum signature
    # of a horse feels as much as the step to a dog
    to_mesh = _distance(dc, dm, "histogram")
    to_others = [_distance(dc, o, "histogram") for o in others]
    assert to_mesh < min(to_others), (to_mesh, to_others)
