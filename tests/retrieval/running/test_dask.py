"""``index`` on Dask: a real scheduler and two workers on loopback, a LocalCluster, and the
process-pool fallback without Dask. Each must give the ranking of a serial index."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import textwrap
import time
import warnings

import pytest

from o3d_schrodinger import progress
from o3d_schrodinger.cli.main import main

from conftest import require_module
from shape_folders import FAST, cli_env, rankings, run_cli, write_folder

#: a real scheduler, workers and process pools: tens of seconds each
pytestmark = pytest.mark.slow

N_SHAPES = 6


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(procs, timeout=10):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=timeout)


@pytest.fixture(scope="module")
def distributed():
    """Dask's distributed: a test dependency (dask[distributed]); a failure in CI when missing."""
    return require_module("distributed", "the Dask tests need the test extra dask[distributed]")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    f = tmp_path_factory.mktemp("dask_shapes")
    write_folder(f, N_SHAPES)
    return f


@pytest.fixture(scope="module")
def serial_ranking(folder, tmp_path_factory):
    """Ranking of a fresh serial index of ``folder``, computed in this process."""
    db = tmp_path_factory.mktemp("dask_serial") / "serial.sqlite"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(warnings, "showwarning", warnings.showwarning)  # main() replaces it
        assert main(["index", str(folder), "--db", str(db), *FAST]) == 0
    return rankings(db)


@pytest.fixture(scope="module")
def cluster(distributed, tmp_path_factory):
    """``tcp://127.0.0.1:PORT`` of a running scheduler with two single-threaded workers."""
    logs = tmp_path_factory.mktemp("dask_logs")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = cli_env()
    procs, files = [], []

    def spawn(name, *args):
        fh = open(logs / f"{name}.log", "wb")
        files.append(fh)
        procs.append(subprocess.Popen([sys.executable, "-m", *args], stdout=fh, stderr=subprocess.STDOUT,
                                      env=env, cwd=str(logs)))

    try:
        spawn("scheduler", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
              "--no-dashboard")
        for i in range(2):
            spawn(f"worker{i}", "distributed.cli.dask_worker", address, "--nthreads", "1",
                  "--host", "127.0.0.1", "--no-nanny", "--no-dashboard", "--death-timeout", "60",
                  "--name", f"w{i}")
        sched_log = logs / "scheduler.log"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if any(p.poll() is not None for p in procs):
                pytest.fail("a Dask process exited early:\n" + "\n".join(
                    (logs / f).read_text(errors="replace")[-2000:] for f in ("scheduler.log",)))
            if sched_log.read_text(errors="replace").count("Register worker") >= 2:
                break
            time.sleep(0.2)
        else:
            pytest.fail(f"two workers did not register within 60 s:\n{sched_log.read_text()[-3000:]}")
        yield address
    finally:
        stop(procs[1:])
        stop(procs[:1])
        for fh in files:
            fh.close()


SCHEDULER_FACTS = textwrap.dedent("""
    import json, sys
    from distributed import Client
    with Client(sys.argv[1], timeout=30) as c:
        counts = c.run_on_scheduler(
            lambda dask_scheduler: dict(dask_scheduler.task_prefixes["signature_task"].state_counts)
            if "signature_task" in dask_scheduler.task_prefixes else {})
        print(json.dumps({"workers": len(c.scheduler_info(n_workers=-1)["workers"]),
                          "memory": counts.get("memory", 0)}))
""")


def test_scheduler_ranking_equals_serial(folder, serial_ranking, cluster, tmp_path):
    db = tmp_path / "cluster.sqlite"
    res = run_cli("index", folder, "--db", db, "--scheduler", cluster, *FAST, timeout=180)
    assert res.returncode == 0, res.stderr
    assert re.search(rf"{N_SHAPES} added, 0 replaced, 0 skipped, 0 failed", res.stdout)
    facts = subprocess.run([sys.executable, "-c", SCHEDULER_FACTS, cluster], capture_output=True,
                           text=True, timeout=60, env=cli_env())
    assert facts.returncode == 0, facts.stderr
    facts = json.loads(facts.stdout.strip().splitlines()[-1])
    assert facts == {"workers": 2, "memory": N_SHAPES}  # every shape was computed on the cluster
    assert rankings(db) == serial_ranking


def test_scheduler_unreachable(distributed, folder, tmp_path, monkeypatch):
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "2s")
    res = run_cli("index", folder, "--db", tmp_path / "x.sqlite", "--scheduler",
                  f"tcp://127.0.0.1:{free_port()}", *FAST, timeout=60)
    assert res.returncode == 1
    assert res.stderr.strip().splitlines()[-1].startswith("error: --scheduler tcp://127.0.0.1:")


def test_local_cluster_ranking_equals_serial(distributed, folder, serial_ranking, tmp_path):
    db = tmp_path / "local.sqlite"
    res = run_cli("index", folder, "--db", db, "--workers", "2", *FAST, timeout=180)
    assert res.returncode == 0, res.stderr
    assert re.search(rf"{N_SHAPES} added, 0 replaced, 0 skipped, 0 failed", res.stdout)
    assert rankings(db) == serial_ranking


def test_process_pool_without_dask(folder, serial_ranking, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    monkeypatch.setattr(warnings, "showwarning", warnings.showwarning)
    # the failure is the only line on stderr: no progress lines, however slow the machine is
    monkeypatch.setattr(progress, "MIN_SECONDS", float("inf"))
    monkeypatch.setattr(progress, "INTERVAL", float("inf"))
    (folder_bad := tmp_path / "m").mkdir()
    for p in folder.iterdir():
        (folder_bad / p.name).write_bytes(p.read_bytes())
    (folder_bad / "broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 9\n")
    db = tmp_path / "pool.sqlite"
    code = main(["index", str(folder_bad), "--db", str(db), "--workers", "2", *FAST])
    out = capsys.readouterr()
    assert code == 1 and out.err.startswith("failed: broken.ply: ") and out.err.count("\n") == 1
    assert re.search(rf"{N_SHAPES} added, 0 replaced, 0 skipped, 1 failed", out.out)
    assert rankings(db) == serial_ranking
