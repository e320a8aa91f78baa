"""Random small meshes and point clouds, good and bad: no crash, no NaN, only documented errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from o3d_schrodinger import describe
from o3d_schrodinger.errors import (DisconnectedOperatorWarning, O3DSchrodingerError,
                                    RepairWarning, SpectrumError)
from o3d_schrodinger.io.mesh import as_mesh

#: What bad input may raise: our ValueError / TypeError subclasses, and SpectrumError.
DOCUMENTED = (O3DSchrodingerError, TypeError)
FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def meshes(draw):
    n = draw(st.integers(1, 40))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["sphere-ish", "random"]))
    if kind == "sphere-ish":
        v = rng.standard_normal((n, 3))
        v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    else:
        v = rng.uniform(-1, 1, (n, 3)) * 10.0 ** draw(st.integers(-3, 3))
    m = draw(st.integers(0, 80))
    lo, hi = draw(st.sampled_from([(0, n), (0, n), (0, n), (-2, n + 3)]))   # sometimes bad indices
    t = rng.integers(lo, max(hi, lo + 1), (m, 3))
    if draw(st.booleans()) and n > 1:                       # duplicated vertices
        dup = rng.integers(0, n, max(1, n // 4))
        v = np.vstack([v, v[dup]])
        t = np.where(rng.random(t.shape) < 0.2, n + rng.integers(0, dup.size, t.shape), t)
    if draw(st.booleans()) and m:                           # zero-area and repeated-index faces
        t[rng.integers(0, m)] = [0, 0, min(1, len(v) - 1)]
    if draw(st.booleans()) and len(v) >= 3:                 # collinear triple
        v[:3] = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    if draw(st.integers(0, 9)) == 0:
        v[rng.integers(0, len(v))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    color = draw(st.sampled_from(["none", "ok", "ok", "out", "nan", "wrong-count", "8bit"]))
    c = None
    if color != "none":
        c = rng.random((len(v) + (3 if color == "wrong-count" else 0), 3))
        if color == "out":
            c[0] = [2, -1, 0.5]
        elif color == "nan":
            c[-1, 1] = np.nan
        elif color == "8bit":
            c *= 255
    return v, t, c


def _check_description(d):
    for name in ("signature", "eigenvalues", "eigenvectors", "potential", "intensity", "gradient"):
        value = getattr(d, name)
        assert np.all(np.isfinite(value)), name
    assert np.all(d.potential >= 0) and np.all(d.signature >= 0)
    if d.params["signature"] == "histogram":
        assert abs(d.signature.sum() - 1) < 1e-9
    else:   # the spectrum: lambda_j area / j, one value per eigenpair
        assert d.signature.shape == d.eigenvalues.shape


@FUZZ
@given(meshes(), st.sampled_from(["log-gradient", "none", "intensity"]), st.integers(1, 6))
def test_random_meshes_never_crash(mesh, potential, k):
    v, t, c = mesh
    given_mesh = (v, t) if c is None else (v, t, c)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RepairWarning)
        warnings.simplefilter("ignore", DisconnectedOperatorWarning)
        try:
            md = as_mesh(given_mesh, need_colors=potential != "none")
        except DOCUMENTED:
            return
        assert np.all(np.isfinite(md.vertices)) and md.triangles.max() < md.n
        try:
            d = describe(given_mesh, potential=potential, k=k, samples=5, bins=16, backend="numpy")
        except (DOCUMENTED + (SpectrumError,)):
            return
    _check_description(d)


@pytest.mark.slow
@FUZZ
@given(st.integers(1, 60), st.integers(0, 2 ** 32 - 1), st.booleans(), st.booleans())
def test_random_point_clouds_never_crash(n, seed, duplicates, nan):
    from o3d_schrodinger.pipeline import describe_points

    rng = np.random.default_rng(seed)
    p = rng.standard_normal((n, 3)) * 10.0 ** rng.integers(-3, 4)
    if duplicates:
        p = np.vstack([p, p[: max(1, n // 3)]])
    if nan:
        p[rng.integers(0, len(p))] = np.nan
    c = rng.random((len(p), 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RepairWarning)
        warnings.simplefilter("ignore", DisconnectedOperatorWarning)
        try:
            d = describe_points((p, c), k=3, samples=5, bins=16, neighbors=6)
        except (DOCUMENTED + (SpectrumError,)):
            return
    _check_description(d)
