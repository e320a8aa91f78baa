"""Where tasks run: one interface, four places.

Every command and example that computes many signatures hands its tasks to an
:class:`Executor` and reads ``(index, result or exception)`` pairs back as they end:

========================  ===============================  ==========================================
mode                      class                            where
========================  ===============================  ==========================================
``"serial"``              :class:`SerialExecutor`          this process, one task after the other
``"processes"``           :class:`WorkerPool`              our own pool of worker processes
``"dask-local"``          :class:`DaskExecutor`            a Dask ``LocalCluster`` started for it
``"dask"``                :class:`DaskExecutor`            a running Dask scheduler at an address
========================  ===============================  ==========================================

:func:`open_executor` picks one. In every mode a task that raises costs only itself: its
exception comes back in its pair and the other tasks go on.

Why our own pool and not :class:`concurrent.futures.ProcessPoolExecutor`: when one of its
workers dies (a native crash, the OOM killer), every pending future fails with
``BrokenProcessPool`` and nothing says which task killed it. Here each worker runs one task at a
time and the pool knows which, so a dead worker costs exactly its own task
(:class:`~o3d_schrodinger.errors.WorkerCrashError`) and a fresh worker takes its place.

Workers are plain ``python`` child processes (no ``multiprocessing``, hence no resource
tracker) that talk to the parent over their stdin/stdout with length-prefixed pickles. They die
with the parent: on Linux through ``PR_SET_PDEATHSIG`` (SIGKILL when the parent goes, SIGKILL
of the parent included), elsewhere by a thread that watches the parent's pid, and in any case
when the parent's end of the pipe closes. :meth:`Executor.close` (also on an exception,
``KeyboardInterrupt`` and the SIGTERM the CLI turns into one) kills and reaps every worker, and
cancels what a Dask cluster still has queued.
"""

from __future__ import annotations

import importlib
import logging
import numbers
import os
import pickle
import selectors
import signal
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

from o3d_schrodinger.errors import DaskUnavailableError, WorkerCrashError
from o3d_schrodinger.spectral.spectrum import usable_cpus
from o3d_schrodinger.types import ExecutorMode

__all__ = ["Executor", "SerialExecutor", "WorkerPool", "DaskExecutor", "open_executor",
           "default_workers", "resolve_workers", "MODES"]

#: The names :func:`open_executor` takes for ``mode``.
MODES = ("serial", "processes", "dask-local", "dask")

log = logging.getLogger(__name__)
_HEADER = struct.Struct("<Q")
_PACKAGE_PARENT = str(Path(__file__).resolve().parents[3])


def default_workers() -> int:
    """The CPUs this process may use (the default of ``--workers`` everywhere)."""
    return usable_cpus()


def _send(fh, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(_HEADER.pack(len(data)) + data)
    fh.flush()


def _recv(fh):
    """The next message, or None at end of file (or a message cut short)."""
    head = fh.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None
    (n,) = _HEADER.unpack(head)
    data = fh.read(n)
    if len(data) < n:
        return None
    return pickle.loads(data)


def resolve_workers(workers) -> int:
    """``workers`` as a count: ``None`` gives :func:`default_workers`.

    Parameters
    ----------
    workers : int or None

    Returns
    -------
    int
        >= 1.

    Raises
    ------
    ValueError
        Not a positive integer (``bool`` included) nor ``None``.
    """
    if workers is None:
        return default_workers()
    if not isinstance(workers, numbers.Integral) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers must be a positive integer or None, got {workers!r}")
    return int(workers)


def _labels(tasks, labels):
    return list(labels) if labels is not None else [f"task {i}" for i in range(len(tasks))]


class Executor:
    """Runs ``fn(*args, **kwargs)`` for a list of tasks; use as a context manager.

    Subclasses implement :meth:`run` and, where they hold processes or connections,
    :meth:`close`. ``mode`` is one of :data:`MODES`; ``workers`` how many tasks run at once.
    """

    mode = "serial"
    workers = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Release what the executor holds (idempotent)."""

    def run(self, fn, tasks, labels=None):
        """Run ``fn(*args, **kwargs)`` for each ``(args, kwargs)`` of ``tasks``.

        Parameters
        ----------
        fn : callable
            A module-level function (the process and Dask modes import or pickle it by name).
        tasks : sequence of (tuple, dict)
            Positional and keyword arguments of each call.
        labels : sequence of str, optional
            A name per task for error messages (default ``"task <i>"``).

        Yields
        ------
        index : int
            Position of the task in ``tasks``.
        outcome : object or BaseException
            What ``fn`` returned, or the exception it raised (a crashed worker process gives
            :class:`~o3d_schrodinger.errors.WorkerCrashError`), in completion order.
        """
        raise NotImplementedError


class SerialExecutor(Executor):
    """Every task in this process, in order (``mode="serial"``); an ``Exception`` a task raises
    is yielded as its outcome, ``KeyboardInterrupt`` and ``SystemExit`` stop the run."""

    mode = "serial"
    workers = 1

    def run(self, fn, tasks, labels=None):
        tasks = list(tasks)
        for i, (args, kwargs) in enumerate(tasks):
            try:
                value = fn(*args, **kwargs)
            except Exception as exc:  # one bad task must not stop the others
                log.debug("%s failed", _labels(tasks, labels)[i], exc_info=True)
                value = exc
            yield i, value


class DaskExecutor(Executor):
    """Tasks on a Dask cluster: a running scheduler (``address``, ``mode="dask"``) or, without
    one, a ``LocalCluster`` of ``workers`` single-threaded processes started here and shut down
    by :meth:`close` (``mode="dask-local"``).

    The cluster's workers must import this package and see the task's files under the same
    paths. Dask logs at INFO on its own handler; unless the root logger is at INFO, its
    ``distributed`` logger is set to WARNING until :meth:`close`.

    Parameters
    ----------
    address : str, optional
        ``tcp://HOST:PORT`` of a running scheduler (connect timeout: Dask's
        ``distributed.comm.timeouts.connect``, default 30 s).
    workers : int, optional
        Worker processes of the ``LocalCluster`` (default :func:`default_workers`); ignored with
        ``address``.

    Raises
    ------
    DaskUnavailableError
        ``distributed`` cannot be imported.
    OSError
        No scheduler answers at ``address``.
    """

    def __init__(self, address=None, *, workers=None):
        try:
            from distributed import Client
        except ImportError as exc:
            raise DaskUnavailableError("Dask is not installed: pip install 'dask[distributed]'") from exc
        self._dask_log = logging.getLogger("distributed")
        self._dask_level = self._dask_log.level  # restored by close()
        if not logging.getLogger().isEnabledFor(logging.INFO):
            self._dask_log.setLevel(logging.WARNING)
        self._cluster = None
        if address is None:
            from distributed import LocalCluster

            self.mode = "dask-local"
            n = resolve_workers(workers)
            # no dashboard; the scheduler's HTTP endpoint (health, metrics) on a free port
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                         dashboard_address=None,
                                         scheduler_kwargs={"dashboard_address": ":0"})
            address = self._cluster.scheduler_address
        else:
            self.mode = "dask"
        try:
            self.client = Client(address)
        except OSError as exc:
            self.close()
            detail = " ".join(str(exc).split("\n")[0].split()) or type(exc).__name__
            raise OSError(f"{address}: cannot connect to a Dask scheduler ({detail})") from exc
        self.address = address
        self.workers = n if self._cluster is not None else self._remote_workers()

    def _remote_workers(self) -> int:
        try:
            return max(len(self.client.scheduler_info().get("workers", {})), 1)
        except Exception:  # informative only
            return 1

    def close(self) -> None:
        client, self.client = getattr(self, "client", None), None
        if client is not None:
            client.close()
        cluster, self._cluster = getattr(self, "_cluster", None), None
        if cluster is not None:
            cluster.close()
        if hasattr(self, "_dask_level"):
            self._dask_log.setLevel(self._dask_level)

    def run(self, fn, tasks, labels=None):
        from distributed import as_completed

        if self.client is None:
            raise RuntimeError("the Dask executor is closed")
        tasks = list(tasks)
        futures = [self.client.submit(fn, *args, pure=False, **kwargs) for args, kwargs in tasks]
        index_of = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                try:
                    value = fut.result()
                except Exception as exc:  # the task's own error, or KilledWorker
                    value = exc
                finally:
                    fut.release()
                yield index_of[fut.key], value
        finally:  # interrupted: drop what is still queued
            pending = [f for f in futures if not f.done()]
            if pending:
                self.client.cancel(pending)


def open_executor(mode: ExecutorMode | None = None, *, workers=None, scheduler=None,
                  tasks=None) -> Executor:
    """The executor for ``mode`` (one of :data:`MODES`), or the one the other arguments imply.

    Parameters
    ----------
    mode : str, optional
        ``"serial"``, ``"processes"``, ``"dask-local"`` or ``"dask"``. Default: ``"dask"``
        with ``scheduler``, else ``"serial"`` when ``workers == 1`` or there is at most one
        task, else ``"processes"``.
    workers : int, optional
        Processes of the pool or of the ``LocalCluster`` (default :func:`default_workers`).
    scheduler : str, optional
        Address of a running Dask scheduler (``mode="dask"``).
    tasks : int, optional
        How many tasks will run, when known: a pool never starts more processes than that.

    Returns
    -------
    Executor
        To be closed by the caller (``with open_executor(...) as ex:``).
    """
    if mode is None:
        if scheduler is not None:
            mode = "dask"
        elif workers == 1 or (tasks is not None and tasks <= 1):
            mode = "serial"
        else:
            mode = "processes"
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if mode == "dask":
        if not scheduler:
            raise ValueError("mode 'dask' needs the scheduler address")
        return DaskExecutor(scheduler)
    if scheduler is not None:
        raise ValueError(f"a scheduler address is for mode 'dask', not {mode!r}")
    if mode == "dask-local":
        return DaskExecutor(workers=workers)
    if mode == "serial":
        return SerialExecutor()
    n = resolve_workers(workers)
    if tasks is not None:
        n = max(1, min(n, int(tasks)))
    return WorkerPool(n)


class _Worker:
    def __init__(self):
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [_PACKAGE_PARENT, env.get("PYTHONPATH")]))
        # one BLAS/OpenMP thread in the worker's own process (never the user's): the workers
        # share the cores; describe's solve thread limit is threads="auto" (O3DS_THREADS)
        env.setdefault("OMP_NUM_THREADS", "1")
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        env.setdefault("MKL_NUM_THREADS", "1")
        env["O3DS_PARENT_PID"] = str(os.getpid())
        # the parent's package ahead of the working directory, which "-c" puts first on the
        # path: a checkout in the current folder must not stand in for the package running here
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "import sys; sys.path.insert(0, sys.argv[1]); from "
             "o3d_schrodinger.retrieval.running.executor import _worker_main; _worker_main()",
             _PACKAGE_PARENT],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env,
            start_new_session=False)
        self.task = None  # (index, label) while busy

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.kill()
            except OSError:
                pass
        for fh in (self.proc.stdin, self.proc.stdout):
            try:
                fh.close()
            except OSError:
                pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # pragma: no cover - a process that ignores SIGKILL
            pass


def _describe_exit(code) -> str:
    if code is None:
        return "closed its pipe"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"was killed by {name}"
    return f"exited with status {code}"


class WorkerPool(Executor):
    """``workers`` single-task worker processes (``mode="processes"``; a context manager).

    Parameters
    ----------
    workers : int, optional
        How many processes (default :func:`default_workers`); started lazily, never more than
        there are tasks at a time.
    """

    mode = "processes"

    def __init__(self, workers=None):
        self.workers = resolve_workers(workers)
        self._idle: list[_Worker] = []
        self._all: list[_Worker] = []
        self._closed = False

    def close(self) -> None:
        """Kill and reap every worker (idempotent)."""
        self._closed = True
        for w in self._all:
            w.kill()
        self._all.clear()
        self._idle.clear()

    def _worker(self) -> _Worker:
        if self._idle:
            return self._idle.pop()
        w = _Worker()
        self._all.append(w)
        return w

    def _retire(self, w: _Worker) -> None:
        w.kill()
        if w in self._all:
            self._all.remove(w)

    def run(self, fn, tasks, labels=None):
        """Run ``fn(*args, **kwargs)`` for each ``(args, kwargs)`` of ``tasks``; yield
        ``(index, result or exception)`` as each ends (see :meth:`Executor.run`).

        ``fn`` must be importable by its module and name. An exception raised by ``fn`` comes
        back as that exception (or a ``RuntimeError`` with its text when it cannot be pickled);
        a worker that dies gives :class:`WorkerCrashError` for its task only, naming
        ``labels[index]``. Closing the generator early kills the busy workers.
        """
        if self._closed:
            raise RuntimeError("the worker pool is closed")
        tasks = list(tasks)
        labels = _labels(tasks, labels)
        target = (fn.__module__, fn.__qualname__)
        pending = list(range(len(tasks)))[::-1]
        busy: dict[int, _Worker] = {}
        sel = selectors.DefaultSelector()
        clean = False
        try:
            while pending or busy:
                while pending and len(busy) < self.workers:
                    i = pending.pop()
                    w = self._worker()
                    try:
                        _send(w.proc.stdin, (target, tasks[i]))
                    except (BrokenPipeError, OSError):
                        self._retire(w)
                        w = self._worker()
                        _send(w.proc.stdin, (target, tasks[i]))
                    w.task = i
                    busy[w.proc.stdout.fileno()] = w
                    sel.register(w.proc.stdout, selectors.EVENT_READ, w)
                for key, _ in sel.select():
                    w = key.data
                    sel.unregister(key.fileobj)
                    del busy[key.fileobj.fileno()]
                    i, w.task = w.task, None
                    msg = _recv(w.proc.stdout)
                    if msg is None:
                        w.proc.poll()
                        try:
                            code = w.proc.wait(timeout=5)
                        except subprocess.TimeoutExpired:
                            code = None
                        self._retire(w)
                        yield i, WorkerCrashError(f"{labels[i]}: the worker process "
                                                  f"{_describe_exit(code)} while computing it")
                        continue
                    self._idle.append(w)
                    ok, value = msg
                    yield i, value
            clean = True
        finally:
            sel.close()
            if not clean:  # interrupted: the busy workers' results are not wanted
                for w in busy.values():
                    self._retire(w)


# --------------------------------------------------------------------------- worker side
def _die_with_parent() -> None:
    parent = int(os.environ.get("O3DS_PARENT_PID", "0") or 0)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover
            pass
    if parent and os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    import threading
    import time

    def watch():
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    if parent:
        threading.Thread(target=watch, daemon=True).start()


def _worker_main() -> None:
    """Read ``((module, name), (args, kwargs))`` tasks from stdin, write ``(ok, value)``."""
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; it kills us when done
    out = os.fdopen(os.dup(1), "wb")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)                            # stray prints must not corrupt the protocol
    inp = os.fdopen(os.dup(0), "rb")
    while True:
        msg = _recv(inp)
        if msg is None:
            return
        (module, name), (args, kwargs) = msg
        try:
            fn: Any = importlib.import_module(module)
            for part in name.split("."):
                fn = getattr(fn, part)
            value = (True, fn(*args, **kwargs))
        except Exception as exc:  # the task's error goes back to the parent
            value = (False, exc)
        try:
            _send(out, value)
        except (pickle.PicklingError, TypeError, AttributeError):
            _send(out, (False, RuntimeError(" ".join(str(value[1]).split()) or type(value[1]).__name__)))

