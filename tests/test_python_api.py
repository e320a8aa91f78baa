"""The Python API as a scientific Python user meets it (issue 31): one vertex index space, one
unit of time, a Description that is a value (equality, repr, save and load), feedback from
long work and warnings that name the caller's line."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import o3d_schrodinger as o3s
from conftest import icosphere, striped_colors
from o3d_schrodinger.errors import RepairWarning
from o3d_schrodinger.export import field_values, to_open3d

SMALL = dict(k=30, samples=12, signature="histogram", backend="numpy")


def repaired_input():
    """An icosphere whose input indices differ from the described ones: an unreferenced
    vertex first, then the sphere, then copies of 40 of its vertices that half of their
    triangles use (merged as duplicates). Returns ``(vertices, triangles, colours)``."""
    v, f = icosphere(3)
    c = striped_colors(v)
    dup = np.arange(10, 50)
    v = np.vstack([[[5.0, 5.0, 5.0]], v, v[dup]])
    c = np.vstack([[[0.5, 0.5, 0.5]], c, c[dup]])
    f = f + 1
    copy_of = {int(i) + 1: 643 + j for j, i in enumerate(dup)}
    for row in range(0, len(f), 2):
        f[row] = [copy_of.get(int(x), int(x)) for x in f[row]]
    return v, f, c


def describe_quietly(obj, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RepairWarning)
        return o3s.describe(obj, **kw)


@pytest.fixture(scope="module")
def repaired():
    v, f, c = repaired_input()
    return (v, f, c), describe_quietly((v, f, c), **SMALL)


# --------------------------------------------------------------------------- item 1: one index space
def test_the_input_and_described_vertices_differ(repaired):
    (v, f, c), d = repaired
    assert d.n < len(v) and d.params["n_input_vertices"] == len(v)
    assert not np.array_equal(d.vertex_map, np.arange(d.n))


def test_vertex_map_maps_described_vertices_to_the_input(repaired):
    (v, f, c), d = repaired
    np.testing.assert_array_equal(v[d.vertex_map], d.mesh.vertices)
    np.testing.assert_array_equal(d.index_from_input(d.vertex_map), np.arange(d.n))
    s = int(d.samples[5])
    assert d.index_from_input(int(d.vertex_map[s])) == s
    # a merged copy maps to its original's described vertex; the dropped vertex to none
    assert d.index_from_input(643) == d.index_from_input(11)
    with pytest.raises(ValueError, match="dropped"):
        d.index_from_input(0)
    with pytest.raises(ValueError, match="outside"):
        d.index_from_input(len(v))
    with pytest.raises(TypeError):
        d.index_from_input(1.5)
    back = d.to_input(d.potential)
    assert back.shape == (len(v),) and np.isnan(back[0])
    np.testing.assert_array_equal(back[d.vertex_map], d.potential)


@pytest.mark.parametrize("sample", [0, 5, 11])
def test_source_is_a_described_vertex_everywhere(repaired, sample):
    """``source=d.samples[i]`` is that sample in field_values, to_open3d and markers: the
    kernel peaks there, the marker sphere sits there (not at the input vertex of that index)."""
    _, d = repaired
    s = int(d.samples[sample])
    h, info = field_values(d, "kernel", source=s)
    assert info["source"] == s and int(np.argmax(h)) == s
    dist, info = field_values(d, "distance", source=s)
    assert info["source"] == s and dist[s] == 0.0
    where = d.mesh.vertices[s]
    (sphere,) = d.markers("kernel", source=s)
    assert np.linalg.norm(np.asarray(sphere.vertices).mean(axis=0) - where) < 1e-9
    m = to_open3d(d, "kernel", source=s, markers="source")
    extra = np.asarray(m.vertices)[d.n:]
    assert np.linalg.norm(extra.mean(axis=0) - where) < 1e-9
    colours = np.asarray(m.vertex_colors)[:d.n]
    assert int(np.argmax(colours @ [0.299, 0.587, 0.114])) == s   # inferno: brightest at s


def test_a_source_outside_the_described_vertices_says_how_to_convert(repaired):
    (v, _, _), d = repaired
    with pytest.raises(ValueError, match="index_from_input"):
        field_values(d, "kernel", source=d.n)


# --------------------------------------------------------------------------- item 3: one time
def test_t_is_the_absolute_time_of_heat_kernel_and_diffusion_distances(repaired):
    """The two kernels agree at the same ``t``: field_values / to_open3d and heat_kernel /
    diffusion_distances read ``t`` in one unit."""
    _, d = repaired
    s = int(d.samples[3])
    for t in (0.5 * d.params["t"], d.params["t"], 4.0 * d.params["t"]):
        h, info = field_values(d, "kernel", source=s, t=t)
        ref = o3s.heat_kernel(d.eigenvalues, d.eigenvectors, [s], t)[0]
        np.testing.assert_allclose(h, ref / ref.max(), rtol=1e-9, atol=1e-12)
        assert info["t"] == t and info["t0"] == pytest.approx(t / d.time_unit)
        dist, _ = field_values(d, "distance", source=s, t=t)
        ref_d = o3s.diffusion_distances(d.eigenvalues, d.eigenvectors, [s], t)[0]
        ratio = ref_d[ref_d > 0] / dist[ref_d > 0]
        np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)


def test_t0_converts_through_the_time_unit(repaired):
    _, d = repaired
    p = d.params
    assert d.time_from_t0(p["t0"]) == pytest.approx(p["t"], rel=1e-12)
    assert d.time_unit == pytest.approx(1.0 / p["eigenvalue_unit"], rel=1e-12)
    a, ia = field_values(d, "kernel", t0=0.03)
    b, ib = field_values(d, "kernel", t=d.time_from_t0(0.03))
    np.testing.assert_allclose(a, b, rtol=1e-12)
    default, info = field_values(d, "kernel")
    assert info["t"] == pytest.approx(p["t"]) and info["t0"] == pytest.approx(p["t0"])
    with pytest.raises(TypeError, match="not both"):
        field_values(d, "kernel", t=1.0, t0=0.01)
    np.testing.assert_allclose(np.asarray(d.to_open3d("kernel", t0=0.03).vertex_colors),
                               np.asarray(d.to_open3d("kernel", t=d.time_from_t0(0.03)).vertex_colors))


# --------------------------------------------------------------------------- item 7: a value
def test_describe_twice_gives_equal_descriptions():
    v, f = icosphere(3)
    c = striped_colors(v)
    a, b = o3s.describe((v, f, c), **SMALL), o3s.describe((v, f, c), **SMALL)
    assert a == b and not (a != b)
    assert a.timings is not b.timings                     # timings are not compared
    assert a != o3s.describe((v, f, c), **dict(SMALL, k=31))
    assert a != o3s.describe((v * 1.01, f, c), **SMALL)
    assert (a == "a description") is False
    with pytest.raises(TypeError):
        hash(a)


def test_repr_is_short_and_says_what_it_is(repaired):
    _, d = repaired
    text = repr(d)
    assert len(text) < 300 and "histogram" in text and f"vertices={d.n} of" in text
    assert "Description(" in text


@pytest.mark.parametrize("name", ["x", "x.npz", "sig.data"])
def test_save_writes_exactly_the_path_and_load_reads_it_back_equal(repaired, tmp_path, name):
    _, d = repaired
    path = tmp_path / name
    d.save(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]   # no suffix added
    back = o3s.load(path)
    assert back == d and back.timings == d.timings
    assert back.mesh.repairs == d.mesh.repairs and back.mesh.kind == d.mesh.kind
    assert o3s.Description.load(str(path)) == d
    np.testing.assert_array_equal(back.vertex_map, d.vertex_map)
    assert back.index_from_input(int(d.vertex_map[7])) == 7


def test_save_without_eigenvectors_loads_without_them(repaired, tmp_path):
    _, d = repaired
    d.save(tmp_path / "small", eigenvectors=False)
    back = o3s.load(tmp_path / "small")
    assert back.eigenvectors is None and back != d
    np.testing.assert_array_equal(back.signature, d.signature)


def test_a_point_cloud_description_round_trips(tmp_path):
    v, _ = icosphere(3)
    d = o3s.describe(o3s.Points((v, striped_colors(v))), **SMALL)
    d.save(tmp_path / "cloud")
    back = o3s.load(tmp_path / "cloud")
    assert back == d and back.mesh.kind == "cloud"


def test_load_refuses_what_is_not_a_description(tmp_path):
    with pytest.raises(FileNotFoundError):
        o3s.load(tmp_path / "missing.npz")
    (tmp_path / "text").write_text("not numpy")
    with pytest.raises(ValueError, match="not a description"):
        o3s.load(tmp_path / "text")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="lacks"):
        o3s.load(tmp_path / "other.npz")


# --------------------------------------------------------------------------- item 9: feedback
def test_progress_true_reports_the_stages(monkeypatch, capsys):
    from o3d_schrodinger import progress

    monkeypatch.setattr(progress, "MIN_SECONDS", 0.0)
    monkeypatch.setattr(progress, "INTERVAL", 0.0)
    v, f = icosphere(3)
    obj = (v, f, striped_colors(v))
    o3s.describe(obj, **SMALL)
    assert capsys.readouterr().err == ""                       # a library call is quiet
    o3s.describe(obj, progress=True, **SMALL)
    err = capsys.readouterr().err
    assert "mesh: done in" in err and "eigen: done in" in err
    with progress.reporting():                                 # the command line's switch
        o3s.describe(obj, progress=False, **SMALL)
    assert capsys.readouterr().err == ""
    with pytest.raises(TypeError, match="progress"):
        o3s.describe(obj, progress="yes", **SMALL)
    assert "progress" not in o3s.describe(obj, **SMALL).params["options"]


def _recorded(call):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = call()
    return out, [w for w in caught if not issubclass(w.category, DeprecationWarning)]


def test_warnings_name_the_callers_line():
    """A repair found deep in the door (describe -> discretize -> read_input -> check_mesh)
    is attributed to this file, at the line that called describe."""
    v, f, c = repaired_input()
    _, caught = _recorded(lambda: o3s.describe((v, f, c), **SMALL))
    repairs = [w for w in caught if issubclass(w.category, RepairWarning)]
    assert len(repairs) >= 2                     # duplicates merged, the vertex dropped
    assert all(w.filename == __file__ for w in caught), [(w.filename, w.lineno) for w in caught]
    _, caught = _recorded(lambda: o3s.laplacian(v, f))
    assert caught and all(w.filename == __file__ for w in caught)
    two = (np.vstack([v, v + 5.0]), np.vstack([f, f + len(v)]), np.vstack([c, c]))
    _, caught = _recorded(lambda: o3s.describe(two, min_component=0.0, **SMALL))
    apart = [w for w in caught if issubclass(w.category, o3s.DisconnectedOperatorWarning)]
    assert apart and all(w.filename == __file__ for w in caught)


def test_describe_each_surfaces_each_warning_once_at_the_callers_line():
    v, f, c = repaired_input()
    sets = [dict(SMALL, potential="none"), dict(SMALL)]
    out, caught = _recorded(lambda: o3s.describe_each((v, f, c), sets))
    texts = [str(w.message) for w in caught if issubclass(w.category, RepairWarning)]
    assert texts and len(texts) == len(set(texts))           # the shared repairs once
    assert all(w.filename == __file__ for w in caught)
    (plain, plain_warnings), (textured, _) = out             # the README's idiom
    assert isinstance(plain, o3s.Description) and isinstance(textured, o3s.Description)
    assert {str(w.message) for w in plain_warnings} >= set(texts)
    assert plain == describe_quietly((v, f, c), **sets[0])
