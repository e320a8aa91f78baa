"""A task for checking the executors themselves (it lives here, not in the package: nothing but
the tests runs it). Worker processes import it by name, so the tests that hand it to a pool
put this folder on their ``PYTHONPATH`` first (the ``probe_importable`` fixture of conftest)."""

from __future__ import annotations

import os
import signal
from pathlib import Path


def probe(action: str, value=None):
    """``"crash"`` kills its worker with SIGSEGV, ``"sleep"`` sleeps ``value`` seconds, ``"pid"``
    returns the worker's pid, ``"package"`` the folder of the ``o3d_schrodinger`` it imported,
    anything else returns ``value``."""
    if action == "crash":
        os.kill(os.getpid(), signal.SIGSEGV)
    if action == "sleep":
        import time

        time.sleep(float(value))
    if action == "pid":
        return os.getpid()
    if action == "package":
        import o3d_schrodinger

        return str(Path(o3d_schrodinger.__file__).resolve().parent)
    return value

