"""One pool of worker processes for every command that computes signatures in parallel.

Why not :class:`concurrent.futures.ProcessPoolExecutor`: when one of its workers dies (a native
crash, the OOM killer), every pending future fails with ``BrokenProcessPool`` and nothing says
which task killed it. Here each worker runs one task at a time and the pool knows which, so a
dead worker costs exactly its own task (:class:`~o3d_schrodinger.errors.WorkerCrashError`)
and a fresh worker takes its place.

Workers are plain ``python`` child processes (no ``multiprocessing``, hence no resource
tracker) that talk to the parent over their stdin/stdout with length-prefixed pickles. They die
with the parent: on Linux through ``PR_SET_PDEATHSIG`` (SIGKILL when the parent goes, SIGKILL
of the parent included), elsewhere by a thread that watches the parent's pid, and in any case
when the parent's end of the pipe closes. :meth:`WorkerPool.close` (also on an exception,
``KeyboardInterrupt`` and the SIGTERM the CLI turns into one) kills and reaps every worker.
"""

from __future__ import annotations

import importlib
import os
import pickle
import selectors
import signal
import struct
import subprocess
import sys
from pathlib import Path

from .errors import WorkerCrashError

__all__ = ["WorkerPool", "default_workers"]

_HEADER = struct.Struct("<Q")
_PACKAGE_PARENT = str(Path(__file__).resolve().parent.parent)


def default_workers() -> int:
    """The CPUs this process may use (the default of ``--workers`` everywhere)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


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


class _Worker:
    def __init__(self):
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [_PACKAGE_PARENT, env.get("PYTHONPATH")]))
        env.setdefault("OMP_NUM_THREADS", "1")
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        env.setdefault("MKL_NUM_THREADS", "1")
        env["O3DS_PARENT_PID"] = str(os.getpid())
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "from o3d_schrodinger.executor import _worker_main; _worker_main()"],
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


class WorkerPool:
    """``workers`` single-task worker processes (use as a context manager).

    Parameters
    ----------
    workers : int, optional
        How many processes (default :func:`default_workers`); started lazily, never more than
        there are tasks at a time.
    """

    def __init__(self, workers=None):
        if workers is None:
            workers = default_workers()
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
            raise ValueError(f"workers must be a positive integer or None, got {workers!r}")
        self.workers = workers
        self._idle: list[_Worker] = []
        self._all: list[_Worker] = []
        self._closed = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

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
        ``(index, result or exception)`` as each ends (in completion order).

        ``fn`` must be importable by its module and name. An exception raised by ``fn`` comes
        back as that exception (or a ``RuntimeError`` with its text when it cannot be pickled);
        a worker that dies gives :class:`WorkerCrashError` for its task only, naming
        ``labels[index]``. Closing the generator early kills the busy workers.
        """
        if self._closed:
            raise RuntimeError("the worker pool is closed")
        tasks = list(tasks)
        labels = list(labels) if labels is not None else [f"task {i}" for i in range(len(tasks))]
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
            fn = importlib.import_module(module)
            for part in name.split("."):
                fn = getattr(fn, part)
            value = (True, fn(*args, **kwargs))
        except Exception as exc:  # the task's error goes back to the parent
            value = (False, exc)
        try:
            _send(out, value)
        except (pickle.PicklingError, TypeError, AttributeError):
            _send(out, (False, RuntimeError(" ".join(str(value[1]).split()) or type(value[1]).__name__)))


def _probe(action: str, value=None):
    """A task for checking the pool itself: ``"crash"`` kills its worker with SIGSEGV,
    ``"sleep"`` sleeps ``value`` seconds, ``"pid"`` returns the worker's pid, anything else
    returns ``value``."""
    if action == "crash":
        os.kill(os.getpid(), signal.SIGSEGV)
    if action == "sleep":
        import time

        time.sleep(float(value))
    if action == "pid":
        return os.getpid()
    return value
