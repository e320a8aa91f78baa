"""Assembly building blocks: ordered segment sums, the portable exponential, device choice and
thread-safe kernel launches."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from o3d_schrodinger.discretization import opencl
from o3d_schrodinger.errors import OpenCLUnavailableError
from o3d_schrodinger.discretization.operators import (cotangent_operator,
                                                      portable_exp, segment_sums)

from surfaces import graded_sphere


def test_segment_sums_are_left_to_right_loops():
    rng = np.random.default_rng(0)
    counts = rng.integers(0, 40, 300)
    counts[7] = 0
    counts[-1] = 0
    ptr = np.r_[0, np.cumsum(counts)]
    # magnitudes spread over 30 decades, so that any other order changes the last bits
    values = rng.standard_normal(ptr[-1]) * 10.0 ** rng.uniform(-15, 15, ptr[-1])
    expected = []
    for s in range(len(counts)):
        acc = 0.0
        for x in values[ptr[s]:ptr[s + 1]]:
            acc += float(x)
        expected.append(acc)
    assert np.array_equal(segment_sums(values, ptr), np.array(expected))
    # NumPy's own reduceat sums long segments pairwise: different bits somewhere
    starts = ptr[:-1][counts > 0]
    assert not np.array_equal(np.add.reduceat(values, starts), np.array(expected)[counts > 0])


def test_portable_exp_is_libm_to_one_ulp():
    x = -np.r_[0.0, np.geomspace(1e-12, 707.0, 200001)]
    e, ref = portable_exp(x), np.exp(x)
    assert np.all(np.abs(e - ref) <= np.spacing(ref))
    assert portable_exp(np.array([0.0]))[0] == 1.0
    assert np.all(portable_exp(np.array([-709.0, -1e6, -np.inf])) == 0.0)
    assert portable_exp(np.array([-1.0]))[0] == pytest.approx(math.exp(-1.0), rel=2e-16)


def test_portable_exp_matches_the_kernel(opencl_required):
    # Belkin's operator is the only kernel with an exponential: equal data means equal exp
    from o3d_schrodinger.discretization.operators import laplacian

    v, t = graded_sphere(2, 6.0)
    for s in (0.01, 0.05, 0.3):  # weights from ~1 down to underflow
        a = laplacian(v, t, s, backend="opencl")
        b = laplacian(v, t, s, backend="numpy")
        assert np.array_equal(a.data, b.data), s


def test_device_selection(monkeypatch, opencl_required):
    devices = opencl.list_devices()
    assert devices and ":" in devices[0]
    first = devices[0].split()[0]
    try:
        for selector in (first, "0", devices[0].split(None, 1)[1].split(" (")[0][:6]):
            monkeypatch.setenv(opencl.DEVICE_ENV, selector)
            opencl.reset()
            ctx, _ = opencl.get_context()
            assert ctx.devices[0].name in devices[0]
        monkeypatch.setenv(opencl.DEVICE_ENV, "no-such-device")
        opencl.reset()
        with pytest.raises(OpenCLUnavailableError, match="no-such-device.*devices are"):
            opencl.get_context()
        monkeypatch.delenv(opencl.DEVICE_ENV)
        monkeypatch.setenv("PYOPENCL_CTX", "99:99")
        opencl.reset()
        with pytest.raises(OpenCLUnavailableError, match="PYOPENCL_CTX"):
            opencl.get_context()
        monkeypatch.delenv("PYOPENCL_CTX")
        opencl.select_device(first)
        assert opencl.get_context()[0].devices[0].name in devices[0]
    finally:
        opencl.select_device(None)


def test_threads_sharing_kernels_get_their_own_results(opencl_required):
    # one kernel object, many threads: each launch must run with its own arguments
    meshes = [graded_sphere(2, 1.0 + 0.7 * i) for i in range(6)]
    meshes = [(v * (1.0 + 0.1 * i), t) for i, (v, t) in enumerate(meshes)]
    expected = [cotangent_operator(v, t, backend="numpy")[0].data for v, t in meshes]
    errors = []

    def work(i):
        v, t = meshes[i]
        for _ in range(15):
            S, _ = cotangent_operator(v, t, backend="opencl")
            if not np.array_equal(S.data, expected[i]):
                errors.append(i)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(meshes))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
