"""The discretisation interface: describe reads only its common fields, for every builder."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import icosphere, striped_colors
from o3d_schrodinger import describe
from o3d_schrodinger.discretization.base import BuildOptions, Discretizable, Discretization
from o3d_schrodinger.discretization.belkin import gaussian_bandwidth
from o3d_schrodinger.errors import InvalidMeshError, InvalidTextureError
from o3d_schrodinger.pipeline import describe_points, discretize
from o3d_schrodinger.discretization.pointcloud import point_discretization
from o3d_schrodinger.io import read_input
from o3d_schrodinger.io.cloud import Points
from o3d_schrodinger.discretization.triangle_mesh import mesh_discretization

KW = dict(k=12, samples=10, bins=16, backend="numpy", signature="both")


def _same(a, b):
    for name in ("signature", "eigenvalues", "samples", "potential", "intensity", "gradient"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.params == b.params


@pytest.fixture(scope="module")
def striped():
    v, t = icosphere(3)
    return v, t, striped_colors(v)


def test_both_builders_fill_the_same_fields(striped):
    v, t, c = striped
    mesh = mesh_discretization(read_input((v, t, c), need_colors=True), backend="numpy")
    cloud = point_discretization(read_input((v, c), need_colors=True, kind="cloud"),
                                 backend="numpy")
    for disc, triangles in ((mesh, len(t)), (cloud, 0)):
        n = disc.n
        assert disc.stiffness.shape == (n, n) and disc.mass.shape == (n,)
        assert disc.vertex_area.shape == (n,) and disc.points.shape == (n, 3)
        assert disc.gradient_norm(disc.data.intensity).shape == (n,)
        assert disc.n_triangles == triangles and disc.spacing > 0
        assert disc.eigenvalue_unit == pytest.approx(disc.diffusivity / disc.area)
        assert disc.diffusivity == pytest.approx(1.0, rel=0.05)   # cotangent: kappa = 1
    assert mesh.defects is not None and set(mesh.record) == {"min_component", "defects"}
    assert cloud.defects is None and set(cloud.record) == {"neighbors", "input", "normals",
                                                          "normals_check"}
    assert cloud.record["normals"] == "estimated"          # no normals given: Open3D's, oriented


def test_a_ready_discretisation_is_described_like_its_input(striped):
    """A third representation only has to build a Discretization: describe does the rest."""
    v, t, c = striped
    disc = mesh_discretization(read_input((v, t, c), need_colors=True, min_vertices=KW["k"] + 2),
                               backend="numpy")
    _same(describe(disc, **KW), describe((v, t, c), **KW))
    # a hand-made gradient operator is used as it is: the stages read only the common fields
    flat = dataclasses.replace(disc, gradient_norm=lambda intensity: np.zeros_like(intensity))
    d = describe(flat, **KW)
    assert not np.any(d.gradient) and not np.any(d.potential)


def test_an_input_with_a_discretize_method_takes_describes_options(striped):
    v, t, c = striped
    seen = []

    @dataclasses.dataclass(frozen=True)
    class Grid:                      # a stand-in for a new representation's input type
        points: np.ndarray
        colors: np.ndarray

        def discretize(self, options, clock=None):
            seen.append(options)
            record = read_input((self.points, self.colors), kind="cloud", **options.reading())
            return point_discretization(record, clock=clock, **options.building())

    grid = Grid(v, c)
    assert isinstance(grid, Discretizable)
    _same(describe(grid, **KW), describe_points((v, c), **KW))
    assert seen == [BuildOptions(backend="numpy", need_colors=True, min_vertices=KW["k"] + 2)]


def test_points_carries_the_neighbour_count(striped):
    v, t, c = striped
    a = describe(Points((v, c), neighbors=20), **KW)
    b = describe_points((v, c), neighbors=20, **KW)
    _same(a, b)
    assert a.params["neighbors"] == 20 and a.params["input"] == "point cloud"
    assert isinstance(discretize(Points((v, c), neighbors=20)), Discretization)


def test_a_ready_discretisation_is_checked_against_the_options(striped):
    v, t, c = striped
    disc = mesh_discretization(read_input((v, t)), backend="numpy")
    with pytest.raises(InvalidTextureError, match="no colours"):
        describe(disc, **KW)
    with pytest.raises(InvalidMeshError, match="at least"):
        describe(disc, potential="none", k=disc.n, samples=5, backend="numpy")


def test_options_are_checked_before_any_work():
    with pytest.raises(ValueError, match="backend"):
        describe("no-such-file.ply", backend="cuda")
    with pytest.raises(ValueError, match="min_component"):
        describe_points("no-such-file.xyz", min_component=2.0)
    with pytest.raises(TypeError):
        describe_points("no-such-file.xyz", no_such_option=1)


def test_gaussian_bandwidth_rule():
    assert gaussian_bandwidth("robust", 0.5) == 0.25                     # h^2
    assert gaussian_bandwidth("robust", 0.5, longest=4.0) == 1.0         # l^2 / 16 wins
    assert gaussian_bandwidth("paper", 0.5) == pytest.approx(0.1)        # h / 5
    assert gaussian_bandwidth(np.float32(0.5), 1.0) == 0.5
    for bad in ("wide", -1.0, float("inf")):
        with pytest.raises(ValueError):
            gaussian_bandwidth(bad, 1.0)


def test_builders_take_only_the_door_s_records(striped):
    """Reading, checking and repairing happen once, in io: a builder given a raw input, a
    record built by hand or a record of the other kind says where records come from."""
    from o3d_schrodinger.io.mesh import InputRecord

    v, t, c = striped
    with pytest.raises(TypeError, match="read_input"):
        mesh_discretization((v, t, c), backend="numpy")
    with pytest.raises(TypeError, match="read_input"):
        point_discretization((v, c), backend="numpy")
    by_hand = InputRecord(vertices=v, triangles=t, colors=c, vertex_map=np.arange(len(v)),
                       n_input_vertices=len(v))
    with pytest.raises(TypeError, match="built by hand"):
        mesh_discretization(by_hand, backend="numpy")
    with pytest.raises(TypeError, match="a mesh record"):
        point_discretization(read_input((v, t, c)), backend="numpy")
    # describe checks a hand-built record at the door, as any input
    assert describe(by_hand, **KW).params["n_vertices"] == len(v)


def test_the_door_reads_a_cloud_s_normals_once(tmp_path, striped):
    import open3d as o3d

    v, _, c = striped
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(v))
    pc.colors = o3d.utility.Vector3dVector(c)
    pc.normals = o3d.utility.Vector3dVector(v / np.linalg.norm(v, axis=1, keepdims=True))
    path = tmp_path / "sphere.pcd"
    o3d.io.write_point_cloud(str(path), pc)
    for given in (pc, path):
        record = read_input(given)
        assert record.kind == "cloud" and record.triangles.shape == (0, 3)
        np.testing.assert_allclose(record.normals, np.asarray(pc.normals)[record.vertex_map])
        assert point_discretization(record, backend="numpy").record["normals"] == "input"
