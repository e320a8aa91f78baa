"""The eigen-solve's threads: chosen per call, recorded, never left behind, and the same
eigenpairs for any count."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from o3d_schrodinger import describe
from o3d_schrodinger.spectral.spectrum import (AUTO_THREADS_MAX, THREADS_ENV, solver_threads,
                                               usable_cpus)

from conftest import icosphere


def _blas_threads():
    return sorted(i["num_threads"] for i in threadpool_info() if i.get("user_api") == "blas")


def test_solver_threads_rule(monkeypatch):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert solver_threads("auto") == min(usable_cpus(), AUTO_THREADS_MAX) >= 1
    import multiprocessing

    monkeypatch.setattr(multiprocessing, "parent_process", lambda: object())  # in a pool
    assert solver_threads("auto") == 1
    monkeypatch.setattr(multiprocessing, "parent_process", lambda: None)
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


def test_a_process_pool_child_takes_one_thread(monkeypatch):
    """Someone else's process pool: its workers share the cores, so "auto" is one thread."""
    from concurrent.futures import ProcessPoolExecutor

    monkeypatch.delenv(THREADS_ENV, raising=False)
    with ProcessPoolExecutor(1) as pool:
        assert pool.submit(solver_threads, "auto").result(timeout=120) == 1


def test_describe_records_threads_and_leaves_blas_as_it_was(monkeypatch):
    v, f = icosphere(4)  # 2562 vertices: the block solver
    before = _blas_threads()
    monkeypatch.setenv(THREADS_ENV, "1")
    d = describe((v, f), potential="none", k=10, samples=10, backend="numpy")
    assert d.params["threads"] == 1
    assert d.params["factorisation"] in ("cholmod", "cholespy", "qdldl", "superlu")
    monkeypatch.setenv(THREADS_ENV, "3")
    d3 = describe((v, f), potential="none", k=10, samples=10, backend="numpy")
    assert d3.params["threads"] == 3
    # the block solver's own threads share its products by fixed row slices: the same bits
    assert np.array_equal(d.eigenvalues, d3.eigenvalues)
    assert np.array_equal(d.eigenvectors, d3.eigenvectors)
    assert _blas_threads() == before  # the limit was only around the solve


def test_tasks_of_a_pool_share_the_cpus():
    from o3d_schrodinger.retrieval.running.collection import task_params
    from o3d_schrodinger.retrieval.running.executor import Executor, SerialExecutor

    class Pool(Executor):
        mode, workers = "processes", 2

    class Remote(Executor):
        mode, workers = "dask", 8

    assert task_params({"k": 10}, SerialExecutor()) == {"k": 10}  # describe's own "auto"
    assert task_params({"k": 10}, Pool()) == {"k": 10, "threads": max(1, usable_cpus() // 2)}
    assert task_params({}, Remote()) == {"threads": 1}
    assert task_params({"threads": 4}, Pool()) == {"threads": 4}  # the caller's choice stays
