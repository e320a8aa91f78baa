"""The eigen-solve's BLAS thread limit: chosen per call, recorded, never left behind."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from o3d_schrodinger import describe
from o3d_schrodinger.spectral.spectrum import AUTO_THREADS, THREADS_ENV, solver_threads

from conftest import icosphere


def _blas_threads():
    return sorted(i["num_threads"] for i in threadpool_info() if i.get("user_api") == "blas")


def test_solver_threads_rule(monkeypatch):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert solver_threads("auto") == AUTO_THREADS == 1
    assert solver_threads(3) == 3 and solver_threads(None) is None
    monkeypatch.setenv(THREADS_ENV, "2")
    assert solver_threads("auto") == 2
    for bad in ("0", "-1", "two"):
        monkeypatch.setenv(THREADS_ENV, bad)
        with pytest.raises(ValueError, match=THREADS_ENV):
            solver_threads("auto")
    for bad in (0, 1.5, True, "many"):
        with pytest.raises(ValueError, match="threads"):
            solver_threads(bad)


def test_describe_records_threads_and_leaves_blas_as_it_was(monkeypatch):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    v, f = icosphere(3)
    before = _blas_threads()
    d = describe((v, f), potential="none", k=10, samples=10, backend="numpy")
    assert d.params["threads"] == 1
    assert d.params["factorisation"] in ("cholmod", "cholespy", "qdldl", "superlu")
    monkeypatch.setenv(THREADS_ENV, "2")
    d2 = describe((v, f), potential="none", k=10, samples=10, backend="numpy")
    assert d2.params["threads"] == 2
    assert np.array_equal(d.eigenvalues, d2.eigenvalues) or np.allclose(
        d.eigenvalues, d2.eigenvalues, rtol=1e-10)
    assert _blas_threads() == before  # the limit was only around the solve
