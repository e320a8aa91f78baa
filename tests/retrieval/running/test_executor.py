"""The one executor interface: four modes, the same pairs back, a failing task costs only itself."""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import IN_CI
from o3d_schrodinger.errors import WorkerCrashError
from o3d_schrodinger.retrieval.running.executor import (MODES, DaskExecutor, Executor, SerialExecutor,
                                                WorkerPool, open_executor, resolve_workers)
from pool_probe import probe as _probe

TASKS = [(("value", 0), {}), (("value",), {"value": 1}), (("nope",), {"value": 2})]


def test_mode_is_chosen_from_the_arguments():
    assert MODES == ("serial", "processes", "dask-local", "dask")
    assert isinstance(open_executor(workers=1), SerialExecutor)
    assert isinstance(open_executor(workers=4, tasks=1), SerialExecutor)
    with open_executor(workers=8, tasks=3) as pool:
        assert isinstance(pool, WorkerPool) and pool.mode == "processes" and pool.workers == 3
    with pytest.raises(ValueError, match="mode must be one of"):
        open_executor("threads")
    with pytest.raises(ValueError, match="needs the scheduler address"):
        open_executor("dask")
    with pytest.raises(ValueError, match="positive integer"):
        resolve_workers(0)
    assert resolve_workers(None) >= 1


def test_serial_gives_a_failing_task_back_as_its_outcome():
    def boom():
        raise ValueError("bad mesh")

    with open_executor("serial") as ex:
        got = dict(ex.run(_probe, TASKS))
        assert got == {0: 0, 1: 1, 2: 2}
        (i, exc), = ex.run(boom, [((), {})])
        assert i == 0 and isinstance(exc, ValueError) and str(exc) == "bad mesh"


def test_every_executor_is_an_executor():
    assert all(issubclass(c, Executor) for c in (SerialExecutor, WorkerPool, DaskExecutor))


def test_workers_run_this_package_whatever_the_working_folder_holds(tmp_path, monkeypatch,
                                                                   probe_importable):
    """A folder named like the package in the working directory (a checkout of another version)
    does not stand in for the package the parent runs: the workers import the parent's."""
    import o3d_schrodinger

    fake = tmp_path / "o3d_schrodinger"
    fake.mkdir()
    (fake / "__init__.py").write_text("raise ImportError('the working folder copy')\n")
    monkeypatch.chdir(tmp_path)
    with open_executor("processes", workers=2) as pool:
        got = dict(pool.run(_probe, [(("package",), {}), (("package",), {})]))
    here = str(Path(o3d_schrodinger.__file__).resolve().parent)
    assert got == {0: here, 1: here}


def test_process_pool_and_local_dask_give_the_serial_pairs(probe_importable):
    with open_executor("processes", workers=2) as pool:
        crash = dict(pool.run(_probe, [*TASKS, (("crash",), {})], ["a", "b", "c", "d"]))
        assert {i: crash[i] for i in range(3)} == {0: 0, 1: 1, 2: 2}
        assert isinstance(crash[3], WorkerCrashError) and "d:" in str(crash[3])
    try:
        import distributed  # noqa: F401
    except ImportError:
        if IN_CI:
            pytest.fail("dask[distributed] must be installed in CI")
        pytest.skip("no dask[distributed]")
    with open_executor("dask-local", workers=2) as ex:
        assert ex.mode == "dask-local" and ex.workers == 2
        assert dict(ex.run(_probe, TASKS)) == {0: 0, 1: 1, 2: 2}
        again = open_executor("dask", scheduler=ex.address)  # the same cluster by its address
        with again:
            assert again.mode == "dask" and dict(again.run(_probe, TASKS[:1])) == {0: 0}
