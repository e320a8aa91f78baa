"""OpenCL plumbing: find the kernel sources, pick a device, build once, cache.

The OpenCL backend is the default. ``backend="auto"`` uses it when a platform with a
double-precision device exists and otherwise warns once and uses the NumPy reference;
``backend="opencl"`` never falls back. A kernel that is missing or fails to build is an
error in every mode (:class:`~o3d_schrodinger.errors.KernelBuildError`), never a silent
fallback. Setting the environment variable ``O3DS_DISABLE_OPENCL=1`` makes the automatic
choice skip OpenCL (useful on machines whose driver misbehaves).

The device is the first double-precision device found, unless ``O3DS_OPENCL_DEVICE`` (or
pyopencl's own ``PYOPENCL_CTX``) names one as ``platform:device`` indices (``"0:1"``), a bare
device index over all double-precision devices (``"1"``), or a case-insensitive substring of the
device or platform name (``"pthread"``). A selection that matches nothing is an error that lists
the devices, never a silent fallback. :func:`select_device` applies the same rule in-process.

Kernel objects carry their arguments (``clSetKernelArg``), so one kernel launched from two
threads at once (threaded Dask workers) could run with the other's arguments: every launch goes
through :func:`launch`, which holds the kernel's own lock from setting the arguments to the
enqueue.
"""

from __future__ import annotations

import functools
import importlib.resources
import logging
import os
import tempfile
import threading
import warnings
from pathlib import Path

from o3d_schrodinger.errors import BackendFallbackWarning, KernelBuildError, OpenCLUnavailableError

__all__ = ["available", "ensure_pocl_cache", "kernel_dir", "kernel_source", "get_context",
           "get_program", "get_kernel", "launch", "list_devices", "select_device", "resolve_backend",
           "BACKENDS", "DEVICE_ENV", "reset"]

log = logging.getLogger(__name__)
BACKENDS = ("auto", "opencl", "numpy")
_lock = threading.Lock()
_state: dict = {"ctx": None, "queue": None, "programs": {}, "kernels": {}, "error": None,
                "device": None}
#: Environment variable choosing the OpenCL device (``PYOPENCL_CTX`` is read when it is unset).
DEVICE_ENV = "O3DS_OPENCL_DEVICE"
_INSTALL_HINT = ("install an OpenCL driver, e.g. `pip install pocl-binary-distribution` for the "
                 "CPU driver PoCL, or use backend='numpy'")


def kernel_dir() -> Path:
    """Folder holding the ``.cl`` sources: inside the installed package, else the checkout's ``kernels/``."""
    try:
        packaged = importlib.resources.files("o3d_schrodinger").joinpath("kernels")
        if packaged.is_dir():
            return Path(str(packaged))
    except (ModuleNotFoundError, TypeError):  # pragma: no cover - defensive
        pass
    checkout = Path(__file__).resolve().parents[2] / "kernels"
    if checkout.is_dir():
        return checkout
    raise KernelBuildError("kernel sources not found: neither the installed package nor the "
                           f"checkout has a kernels/ folder (looked in {checkout})")


def kernel_source(name: str) -> str:
    """Text of ``kernels/<name>.cl``; :class:`KernelBuildError` when it is missing.

    Parameters
    ----------
    name : str
        The kernel file's stem (no ``.cl``).

    Returns
    -------
    str

    Raises
    ------
    KernelBuildError
        No ``kernels/`` folder, or the file cannot be read.
    """
    path = kernel_dir() / f"{name}.cl"
    try:
        return path.read_text()
    except OSError as exc:
        raise KernelBuildError(f"kernel source {path.name} cannot be read: {exc}") from exc


def _cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "o3d_schrodinger"


_POCL = {"dir": None, "lock": None}


def ensure_pocl_cache() -> None:
    """Give this process its own PoCL kernel cache unless ``POCL_CACHE_DIR`` is already set.

    The folder is ``<default_cache_dir>/pocl/slot<N>``, where slot ``N`` is held with an
    exclusive ``flock`` for the life of the process: no two processes share a folder, and the
    compiled kernels survive for the next run. Without ``flock`` (or a writable cache) a fresh
    temporary folder is used and removed at exit.
    """
    given = os.environ.get("POCL_CACHE_DIR")
    if given:
        if _writable_dir(given):
            return
        import warnings

        warnings.warn(f"POCL_CACHE_DIR={given} is not a writable folder; PoCL's kernel cache goes "
                      "to a temporary folder instead (set POCL_CACHE_DIR to a writable folder to "
                      "keep compiled kernels)", RuntimeWarning, stacklevel=2)
        _POCL["dir"] = _temporary_slot()
        os.environ["POCL_CACHE_DIR"] = _POCL["dir"]
        return
    if _POCL["dir"] is None:
        _POCL["dir"] = _locked_slot() or _temporary_slot()
    os.environ["POCL_CACHE_DIR"] = _POCL["dir"]


def _locked_slot():
    import atexit

    try:
        import fcntl

        root = _cache_root() / "pocl"
        root.mkdir(parents=True, exist_ok=True)
        for slot in range(1024):
            fh = open(root / f"slot{slot}.lock", "a")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                continue
            _POCL["lock"] = fh                       # held until the process ends
            atexit.register(fh.close)
            folder = root / f"slot{slot}"
            folder.mkdir(exist_ok=True)
            if not _writable_dir(folder):  # a read-only cache: XDG_CACHE_HOME moves it
                log.info("PoCL cache %s is read-only (XDG_CACHE_HOME or POCL_CACHE_DIR moves "
                         "it); using a temporary folder", folder)
                return None
            return str(folder)
    except (ImportError, OSError) as exc:
        log.info("no shared PoCL cache slot (%s); using a temporary folder", exc)
    return None


def _writable_dir(folder) -> bool:
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK | os.X_OK)


def _temporary_slot():
    import atexit
    import shutil

    folder = tempfile.mkdtemp(prefix="o3ds-pocl-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def _fp64_devices(platforms):
    """``[(platform index, device index, device)]`` of every double-precision device."""
    found = []
    for p, platform in enumerate(platforms):
        try:
            devices = platform.get_devices()
        except Exception:  # noqa: BLE001 - a platform without devices
            continue
        for d, device in enumerate(devices):
            if "cl_khr_fp64" in device.extensions or device.double_fp_config:
                found.append((p, d, device))
    return found


def _match_device(candidates, selector: str):
    """The candidate ``selector`` names (see the module docstring), or None."""
    sel = selector.strip()
    if ":" in sel:
        head, _, tail = sel.partition(":")
        if head.strip().isdigit() and (tail.strip().isdigit() or not tail.strip()):
            p, d = int(head), int(tail) if tail.strip() else 0
            return next((dev for pi, di, dev in candidates if (pi, di) == (p, d)), None)
    if sel.isdigit():
        i = int(sel)
        return candidates[i][2] if i < len(candidates) else None
    low = sel.lower()
    return next((dev for _, _, dev in candidates
                 if low in dev.name.lower() or low in dev.platform.name.lower()), None)


def list_devices() -> list[str]:
    """``"platform:device  name (platform)"`` for every double-precision OpenCL device."""
    import pyopencl as cl

    try:
        platforms = cl.get_platforms()
    except Exception:  # noqa: BLE001 - no platform at all
        return []
    return [f"{p}:{d}  {dev.name} ({dev.platform.name})" for p, d, dev in _fp64_devices(platforms)]


def select_device(selector: str | None) -> None:
    """Use the device ``selector`` names from now on (None: the environment's or the first).

    The cached context, programs and kernels are dropped, so the next launch builds anew.

    Parameters
    ----------
    selector : str or None
        ``"platform:device"`` indices, a bare device index or a substring of the device or
        platform name (module docstring); None goes back to ``O3DS_OPENCL_DEVICE`` /
        ``PYOPENCL_CTX`` or the first double-precision device. A selector that matches nothing
        raises :class:`OpenCLUnavailableError` at the next launch, not here.
    """
    reset()
    with _lock:
        _state["device"] = selector


def _create_context():
    if os.environ.get("O3DS_DISABLE_OPENCL", "").strip() not in ("", "0"):
        raise OpenCLUnavailableError("OpenCL disabled by O3DS_DISABLE_OPENCL")
    ensure_pocl_cache()
    try:
        import pyopencl as cl
    except ImportError as exc:
        raise OpenCLUnavailableError(f"pyopencl is not importable ({exc}); {_INSTALL_HINT}") from exc
    try:
        platforms = cl.get_platforms()
    except Exception as exc:  # pyopencl raises LogicError/RuntimeError for "no platform"
        raise OpenCLUnavailableError(f"no OpenCL platform found ({exc}); {_INSTALL_HINT}") from exc
    candidates = _fp64_devices(platforms)
    if not candidates:
        raise OpenCLUnavailableError("no OpenCL device with double precision (cl_khr_fp64); "
                                     + _INSTALL_HINT)
    selector = _state["device"]
    source = "select_device()"
    if selector is None:
        for var in (DEVICE_ENV, "PYOPENCL_CTX"):
            if os.environ.get(var, "").strip():
                selector, source = os.environ[var], var
                break
    if selector is None:
        device = candidates[0][2]
    else:
        device = _match_device(candidates, selector)
        if device is None:
            names = "; ".join(f"{p}:{d} {dev.name} ({dev.platform.name})"
                              for p, d, dev in candidates)
            raise OpenCLUnavailableError(f"{source}={selector!r} matches no double-precision "
                                         f"OpenCL device; the devices are: {names}")
    ctx = cl.Context([device])
    log.info("OpenCL device: %s (%s)", device.name, device.platform.name)
    return ctx, cl.CommandQueue(ctx)


def get_context():
    """The shared ``(context, queue)``; raises :class:`OpenCLUnavailableError`."""
    with _lock:
        if _state["ctx"] is None:
            if _state["error"] is not None:
                raise _state["error"]
            try:
                _state["ctx"], _state["queue"] = _create_context()
            except OpenCLUnavailableError as exc:
                _state["error"] = exc
                raise
        return _state["ctx"], _state["queue"]


def get_program(name: str):
    """Build ``kernels/<name>.cl`` once per context and cache it.

    Parameters
    ----------
    name : str
        The kernel file's stem (no ``.cl``).

    Returns
    -------
    pyopencl.Program
        The built program.

    Raises
    ------
    OpenCLUnavailableError
        No usable OpenCL device.
    KernelBuildError
        The source is missing or fails to build (log attached).
    """
    ctx, _ = get_context()
    with _lock:
        program = _state["programs"].get(name)
        if program is None:
            program = _build(ctx, name, kernel_source(name))
            _state["programs"][name] = program
        return program


def _build(ctx, name, source, options=("-cl-std=CL1.2",)):
    import pyopencl as cl

    from o3d_schrodinger.io.meshfile import native_output_captured  # the compiler also prints to the C-level stderr

    try:
        with warnings.catch_warnings(), native_output_captured(open3d=False) as native:
            warnings.simplefilter("ignore")  # pyopencl's "compiler output" chatter
            return cl.Program(ctx, source).build(options=list(options))
    except cl.RuntimeError as exc:
        log_text = str(exc) + (f"\n{native.text.strip()}" if native.text.strip() else "")
        raise KernelBuildError(f"OpenCL kernel {name}.cl failed to build", build_log=log_text,
                               options=options) from exc


def get_kernel(program_name: str, kernel_name: str):
    """A cached kernel object (retrieving a kernel from a program anew costs a rebuild of it).

    Launch it through :func:`launch`, not by calling it: a kernel object is not thread-safe.

    Parameters
    ----------
    program_name : str
        The kernel file's stem (no ``.cl``).
    kernel_name : str
        The ``__kernel`` function in it.

    Returns
    -------
    pyopencl.Kernel

    Raises
    ------
    OpenCLUnavailableError
        No usable OpenCL device.
    KernelBuildError
        The source is missing or fails to build.
    """
    return _kernel_entry(program_name, kernel_name)[0]


def _kernel_entry(program_name: str, kernel_name: str):
    key = (program_name, kernel_name)
    entry = _state["kernels"].get(key)
    if entry is None:
        import pyopencl as cl

        program = get_program(program_name)
        with _lock:
            entry = _state["kernels"].get(key)
            if entry is None:
                entry = _state["kernels"][key] = (cl.Kernel(program, kernel_name),
                                                  threading.Lock())
    return entry


def launch(program_name: str, kernel_name: str, queue, global_size, local_size, *args):
    """Set the arguments of a cached kernel and enqueue it, under that kernel's lock.

    Returns the launch's ``pyopencl.Event``.

    Parameters
    ----------
    program_name : str
        The kernel file's stem (no ``.cl``).
    kernel_name : str
        The ``__kernel`` function in it.
    queue : pyopencl.CommandQueue
    global_size : tuple of int
        The NDRange.
    local_size : tuple of int or None
        The work-group size (None: the driver's choice).
    *args
        The kernel's arguments (buffers and NumPy scalars), in its order.

    Returns
    -------
    pyopencl.Event

    Raises
    ------
    OpenCLUnavailableError
        No usable OpenCL device.
    KernelBuildError
        The source is missing or fails to build.
    """
    kern, lock = _kernel_entry(program_name, kernel_name)
    with lock:
        return kern(queue, global_size, local_size, *args)


@functools.lru_cache(maxsize=None)
def _warn_once(message: str) -> None:
    warnings.warn(message, BackendFallbackWarning, stacklevel=4)


def available() -> bool:
    """True when a double-precision OpenCL device can be used (no warning when not).

    Returns
    -------
    bool
    """
    try:
        get_context()
    except OpenCLUnavailableError:
        return False
    return True


def resolve_backend(backend: str = "auto") -> str:
    """Turn ``auto``/``opencl``/``numpy`` into the backend that will run.

    ``opencl`` raises :class:`OpenCLUnavailableError` (with the fix) when no device exists;
    ``auto`` then warns once (:class:`BackendFallbackWarning`) and returns ``"numpy"``.

    Parameters
    ----------
    backend : {"auto", "opencl", "numpy"}

    Returns
    -------
    {"opencl", "numpy"}

    Raises
    ------
    ValueError
        ``backend`` is not one of :data:`BACKENDS`.
    OpenCLUnavailableError
        ``backend="opencl"`` and no usable device.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    try:
        get_context()
    except OpenCLUnavailableError as exc:
        if backend == "opencl":
            raise
        _warn_once(f"OpenCL unavailable, using the NumPy backend: {exc}")
        return "numpy"
    return "opencl"


def reset() -> None:
    """Forget the cached context, programs and warnings (tests, forked workers)."""
    with _lock:
        _state.update(ctx=None, queue=None, programs={}, kernels={}, error=None)  # keeps "device"
    _warn_once.cache_clear()
