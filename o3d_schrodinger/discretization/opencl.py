"""OpenCL plumbing: find the kernel sources, pick a device on which they build, cache it.

The OpenCL backend is the default. Choosing it means more than finding a device: PoCL from PyPI
(3.0, LLVM 14) lists a device on CPUs its LLVM cannot name and then fails every build ("unknown
target CPU 'generic'"). So the first use *probes*: it takes the double-precision devices in ICD
order (or the one ``O3DS_OPENCL_DEVICE`` / ``PYOPENCL_CTX`` names), creates a context on each
and builds every kernel file of the project on it, and the first device where all of them
build is the one that runs (:func:`probe`).

* ``backend="auto"`` then uses that device; when none builds (or none exists, or
  ``O3DS_DISABLE_OPENCL=1``) it runs the NumPy reference with one
  :class:`~o3d_schrodinger.errors.BackendFallbackWarning` that names the cause (the build log's
  first ``error:`` line) and the fix;
* ``backend="opencl"`` never falls back: it raises
  :class:`~o3d_schrodinger.errors.KernelBuildError` (the kernels do not build; message: the
  device, the first error, the fix; the whole log in ``.build_log``) or
  :class:`~o3d_schrodinger.errors.OpenCLUnavailableError` (no device at all).

The outcome is remembered for the process in one bounded memo keyed by everything that decides
it (the selection, ``O3DS_DISABLE_OPENCL``, ``O3DS_OPENCL_DEVICE``, ``PYOPENCL_CTX``,
``POCL_EXTRA_BUILD_FLAGS``, ``OCL_ICD_VENDORS``, ``OCL_ICD_FILENAMES``): a changed variable or
:func:`select_device` probes anew, and :func:`reset` forgets everything. Nothing else is kept
between calls; a failure never outlives the configuration that caused it.

The device is chosen by ``O3DS_OPENCL_DEVICE`` (or pyopencl's own ``PYOPENCL_CTX`` when it is
unset): ``platform:device`` indices (``"0:1"``), a bare index over all double-precision devices
(``"1"``), or a case-insensitive substring of the device or platform name (``"pthread"``). A
selection that matches nothing is an error listing the devices, never a silent fallback.
:func:`select_device` applies the same rule in-process; ``o3d-schrodinger info`` lists every
device and whether the kernels build on it (:func:`survey`).

Kernel objects carry their arguments (``clSetKernelArg``), so one kernel launched from two
threads at once (threaded Dask workers) could run with the other's arguments: every launch goes
through :func:`launch`, which holds the kernel's own lock from setting the arguments to the
enqueue.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import logging
import os
import tempfile
import threading
import warnings
from pathlib import Path
from typing import Any

from o3d_schrodinger.errors import (BackendFallbackWarning, KernelBuildError, OpenCLUnavailableError,
                                    user_stacklevel)
from o3d_schrodinger.files import disk_full

__all__ = ["available", "ensure_pocl_cache", "prepare_environment", "kernel_dir", "kernel_source", "kernel_files",
           "get_context", "get_program", "launch", "list_devices", "select_device",
           "resolve_backend", "probe", "survey", "DeviceReport", "Runtime", "Unavailable",
           "first_error_line", "BACKENDS", "DEVICE_ENV", "CONFIG_ENV", "BUILD_OPTIONS", "reset"]

log = logging.getLogger(__name__)
BACKENDS = ("auto", "opencl", "numpy")
#: Environment variable choosing the OpenCL device (``PYOPENCL_CTX`` is read when it is unset).
DEVICE_ENV = "O3DS_OPENCL_DEVICE"
#: The variables that decide the probe's outcome: a change to any of them probes anew.
CONFIG_ENV = ("O3DS_DISABLE_OPENCL", DEVICE_ENV, "PYOPENCL_CTX", "POCL_EXTRA_BUILD_FLAGS",
              "OCL_ICD_VENDORS", "OCL_ICD_FILENAMES")
BUILD_OPTIONS = ("-cl-std=CL1.2",)
_INSTALL_HINT = ("install an OpenCL driver (Debian/Ubuntu: `sudo apt-get install "
                 "pocl-opencl-icd`, which `bash scripts/setup` does; elsewhere `pip install "
                 "pocl-binary-distribution`), or use backend='numpy' (--backend numpy)")
_lock = threading.RLock()
#: The bounded memo: configuration key -> Runtime or Unavailable (module docstring).
_MEMO: dict = {}
_MEMO_MAX = 4
#: The selection made by :func:`select_device` (None: the environment's); part of the memo key.
_SELECTION: list = [None]


# --------------------------------------------------------------------------- kernel sources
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


#: Every kernel file of the project (stems); a device is used only when all of them build on it.
KERNEL_FILES = ("cotangent", "direct", "gradient", "laplacian", "ldl", "topology")


def kernel_files() -> tuple[str, ...]:
    """The stems of the kernel files a device must build (:data:`KERNEL_FILES`)."""
    return KERNEL_FILES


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


# --------------------------------------------------------------------------- PoCL's cache
def _cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "o3d_schrodinger"


_POCL: dict[str, Any] = {"dir": None, "lock": None}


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
        warnings.warn(f"POCL_CACHE_DIR={given} is not a writable folder; PoCL's kernel cache goes "
                      "to a temporary folder instead (set POCL_CACHE_DIR to a writable folder to "
                      "keep compiled kernels)", RuntimeWarning, stacklevel=user_stacklevel())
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


# --------------------------------------------------------------------------- devices
@dataclasses.dataclass(frozen=True)
class DeviceReport:
    """One OpenCL device as the probe saw it.

    Attributes
    ----------
    platform_index, device_index : int
        Its place in ICD order (``platform:device``, as ``O3DS_OPENCL_DEVICE`` takes it).
    platform, device, version : str
        The platform's name, the device's name, the platform's version string.
    fp64 : bool
        Double precision (the kernels need it).
    builds : bool or None
        Every kernel file built on it; None when it was not tried.
    error : str or None
        Why not: the build log's first ``error:`` line, or the failure's message.
    """

    platform_index: int
    device_index: int
    platform: str
    device: str
    version: str
    fp64: bool
    builds: bool | None = None
    error: str | None = None

    @property
    def label(self) -> str:
        """``"p:d device (platform)"``."""
        return f"{self.platform_index}:{self.device_index} {self.device} ({self.platform})"

    def as_dict(self) -> dict:
        """JSON-able fields, ``label`` included."""
        return {**dataclasses.asdict(self), "label": self.label}


class Runtime:
    """A context and queue on one device with every kernel file built (the probe's success).

    Attributes
    ----------
    device : pyopencl.Device
    context : pyopencl.Context
    queue : pyopencl.CommandQueue
    report : DeviceReport
    """

    def __init__(self, device, context, queue, programs: dict, report: DeviceReport):
        self.device, self.context, self.queue = device, context, queue
        self.report = report
        self._programs = programs
        self._kernels: dict = {}
        self._lock = threading.Lock()

    def program(self, name: str):
        """The built program of ``kernels/<name>.cl``."""
        try:
            return self._programs[name]
        except KeyError:
            raise KernelBuildError(f"no kernel file {name}.cl among {sorted(self._programs)}") from None

    def kernel_entry(self, program_name: str, kernel_name: str):
        """``(kernel, lock)``: one kernel object per name and its launch lock."""
        key = (program_name, kernel_name)
        with self._lock:
            entry = self._kernels.get(key)
            if entry is None:
                import pyopencl as cl

                entry = self._kernels[key] = (cl.Kernel(self.program(program_name), kernel_name),
                                              threading.Lock())
            return entry


@dataclasses.dataclass
class Unavailable:
    """The probe's failure: why no device can run the kernels, and the fix.

    Attributes
    ----------
    reason : str
        One line: the cause (for a build failure the device and the first ``error:`` line).
    fix : str
        One line: what to do.
    kind : str
        ``"disabled"``, ``"no-pyopencl"``, ``"no-platform"``, ``"no-fp64"``, ``"source"`` (a
        kernel file is missing), ``"selection"`` (the selected device matches nothing, or does
        not build the kernels while another device does), ``"cache-full"`` (PoCL's kernel cache
        is on a full disk) or ``"build"``.
    reports : tuple of DeviceReport
        The devices tried.
    build_log : str
        The first failing device's whole build log (``"build"`` only).
    """

    reason: str
    fix: str
    kind: str
    reports: tuple = ()
    build_log: str = ""
    warned: bool = False

    def message(self) -> str:
        return f"{self.reason}; fix: {self.fix}"

    def error(self) -> OpenCLUnavailableError:
        """A fresh exception for ``backend="opencl"`` (never the same object twice)."""
        if self.kind in ("build", "source", "cache-full") or self.build_log:
            return KernelBuildError(self.message(), build_log=self.build_log,
                                    options=BUILD_OPTIONS)
        return OpenCLUnavailableError(self.message())


def _fp64_devices(platforms):
    """``[(platform index, device index, device, platform)]`` of every double-precision device."""
    found = []
    for p, platform in enumerate(platforms):
        try:
            devices = platform.get_devices()
        except Exception:  # noqa: BLE001 - a platform without devices
            continue
        for d, device in enumerate(devices):
            if _has_fp64(device):
                found.append((p, d, device, platform))
    return found


def _has_fp64(device) -> bool:
    try:
        return "cl_khr_fp64" in device.extensions or bool(device.double_fp_config)
    except Exception:  # noqa: BLE001 - a driver that cannot answer
        return False


def _text(obj, attribute: str) -> str:
    """``obj.attribute`` as stripped text; ``"?"`` when the driver cannot answer."""
    try:
        return str(getattr(obj, attribute)).strip()
    except Exception:  # noqa: BLE001 - a driver that cannot answer
        return "?"


def _report(p, d, device, platform, **kw) -> DeviceReport:
    return DeviceReport(p, d, _text(platform, "name"), _text(device, "name"),
                        _text(platform, "version"), _has_fp64(device), **kw)


def _match_device(candidates, selector: str):
    """The candidate ``selector`` names (see the module docstring), or None."""
    sel = selector.strip()
    if ":" in sel:
        head, _, tail = sel.partition(":")
        if head.strip().isdigit() and (tail.strip().isdigit() or not tail.strip()):
            p, d = int(head), int(tail) if tail.strip() else 0
            return next((c for c in candidates if (c[0], c[1]) == (p, d)), None)
    if sel.isdigit():
        i = int(sel)
        return candidates[i] if i < len(candidates) else None
    low = sel.lower()
    return next((c for c in candidates
                 if low in c[2].name.lower() or low in c[3].name.lower()), None)


def first_error_line(text: str) -> str:
    """The first line of a build log that says what went wrong, from its ``error:`` on.

    Parameters
    ----------
    text : str
        A compiler log or an exception's message.

    Returns
    -------
    str
        The first line holding ``error:`` (from there), else the first naming something
        invalid or unknown, else the first non-empty line.

    Examples
    --------
    >>> first_error_line("<source>:3:1: warning: x\\nerror: unknown target CPU 'generic'\\n")
    "error: unknown target CPU 'generic'"
    """
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    for ln in lines:
        at = ln.lower().find("error:")
        if at >= 0 and not ln.lower().startswith("clbuildprogram failed"):
            return ln[at:]
    for ln in lines:
        low = ln.lower()
        if ("invalid" in low or "unknown" in low) and not low.startswith(("clbuildprogram", "build on")):
            return ln
    return lines[0] if lines else "unknown error"


def _build_fix(error: str) -> str:
    extra = os.environ.get("POCL_EXTRA_BUILD_FLAGS", "").strip()
    if extra:
        return (f"POCL_EXTRA_BUILD_FLAGS={extra!r} is set and PoCL rejects it: unset it, or use "
                "--backend numpy")
    cpu = "unknown target cpu" in error.lower()
    why = "this PoCL's LLVM cannot name this CPU: " if cpu else ""
    return (f"{why}install the distribution's PoCL (Debian/Ubuntu: `sudo apt-get install "
            "pocl-opencl-icd`, which `bash scripts/setup` does), or pick a device that builds "
            f"with {DEVICE_ENV} (`o3d-schrodinger info` lists them), or use --backend numpy")


def _build(ctx, name, source, options=BUILD_OPTIONS):
    import pyopencl as cl

    from o3d_schrodinger.io.meshfile import native_output_captured  # the compiler also prints to the C-level stderr

    try:
        with warnings.catch_warnings(), native_output_captured(open3d=False) as native:
            warnings.simplefilter("ignore")  # pyopencl's "compiler output" chatter
            return cl.Program(ctx, source).build(options=list(options))
    except cl.Error as exc:
        log_text = str(exc) + (f"\n{native.text.strip()}" if native.text.strip() else "")
        raise KernelBuildError(f"OpenCL kernel {name}.cl failed to build", build_log=log_text,
                               options=options) from exc


def _sources():
    """``({stem: source}, None)``, or ``(None, Unavailable)`` when a kernel file is missing."""
    try:
        return {name: kernel_source(name) for name in kernel_files()}, None
    except KernelBuildError as exc:
        return None, Unavailable(str(exc), "reinstall o3d-schrodinger (`pip install .` from the "
                                 "checkout ships kernels/ inside the package), or use --backend "
                                 "numpy", "source")


def _try_device(p, d, device, platform, sources):
    """``(Runtime, report, "")`` when every kernel file builds on the device, else ``(None,
    report, build log)``."""
    import pyopencl as cl

    try:
        ctx = cl.Context([device])
        queue = cl.CommandQueue(ctx)
    except Exception as exc:  # noqa: BLE001 - a driver failing to make a context
        text = f"cannot create a context: {first_error_line(exc)}"
        return None, _report(p, d, device, platform, builds=False, error=text), str(exc)
    programs = {}
    for name, source in sources.items():
        try:
            programs[name] = _build(ctx, name, source)
        except KernelBuildError as exc:
            first = first_error_line(exc.build_log or str(exc))
            error = f"{name}.cl: {first}"
            return None, _report(p, d, device, platform, builds=False, error=error), \
                exc.build_log or str(exc)
    report = _report(p, d, device, platform, builds=True)
    return Runtime(device, ctx, queue, programs, report), report, ""


def prepare_environment() -> None:
    """Settle, before any worker starts, what OpenCL's caches need: PyOpenCL's cache is turned
    off with one warning when its folder cannot be written (the workers inherit the setting, so
    they do not warn again). Called by the collection runs; harmless to call twice."""
    _pyopencl_cache_usable()


def _pyopencl_cache_usable() -> None:
    """PyOpenCL keeps its kernel-invoker cache in ``$XDG_CACHE_HOME/pytools`` and fails to import
    (``[Errno 30] Read-only file system`` and an ignored-exception traceback) when that folder
    cannot be written. Before the first import, an unwritable folder turns PyOpenCL's cache off
    (``PYOPENCL_NO_CACHE=1``) with one warning: the cache only saves time."""
    import sys

    if "pyopencl" in sys.modules or os.environ.get("PYOPENCL_NO_CACHE"):
        return
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = Path(base) / "pytools"
    if _writable_dir(folder) and _can_create_in(folder):
        return
    os.environ["PYOPENCL_NO_CACHE"] = "1"
    warnings.warn(f"{folder} cannot be written (XDG_CACHE_HOME moves it): PyOpenCL's cache is "
                  "off for this process (PYOPENCL_NO_CACHE=1), kernels are built as usual",
                  RuntimeWarning, stacklevel=user_stacklevel())


def _can_create_in(folder) -> bool:
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".o3ds-probe-")
    except OSError:
        return False
    os.close(fd)
    try:
        os.unlink(name)
    except OSError:
        pass
    return True


def _platforms():
    """``(platforms, None)`` or ``(None, Unavailable)``."""
    if os.environ.get("O3DS_DISABLE_OPENCL", "").strip() not in ("", "0"):
        return None, Unavailable("OpenCL disabled by O3DS_DISABLE_OPENCL",
                                 "unset O3DS_DISABLE_OPENCL to use OpenCL", "disabled")
    _pyopencl_cache_usable()
    try:
        import pyopencl as cl
    except ImportError as exc:
        return None, Unavailable(f"pyopencl is not importable ({exc})", _INSTALL_HINT,
                                 "no-pyopencl")
    ensure_pocl_cache()
    try:
        return cl.get_platforms(), None
    except Exception as exc:  # noqa: BLE001 - pyopencl raises LogicError/RuntimeError
        return None, Unavailable(f"no OpenCL platform found ({first_error_line(exc)})",
                                 _INSTALL_HINT, "no-platform")


def _selection():
    """``(selector, where it came from)``; ``(None, None)`` when nothing is selected."""
    if _SELECTION[0] is not None:
        return _SELECTION[0], "select_device()"
    for var in (DEVICE_ENV, "PYOPENCL_CTX"):
        if os.environ.get(var, "").strip():
            return os.environ[var], var
    return None, None


def _probe_now():
    platforms, failed = _platforms()
    if failed is not None:
        return failed
    candidates = _fp64_devices(platforms)
    if not candidates:
        return Unavailable("no OpenCL device with double precision (cl_khr_fp64)",
                           _INSTALL_HINT, "no-fp64")
    sources, failed = _sources()
    if failed is not None:
        return failed
    selector, source = _selection()
    others = []
    if selector is not None:
        chosen = _match_device(candidates, selector)
        if chosen is None:
            names = "; ".join(_report(*c).label for c in candidates)
            return Unavailable(f"{source}={selector!r} matches no double-precision OpenCL "
                               f"device; the devices are: {names}",
                               f"set {source} to one of them, or unset it", "selection",
                               tuple(_report(*c) for c in candidates))
        others = [c for c in candidates if c is not chosen]
        candidates = [chosen]
    reports, first_log = [], ""
    for c in candidates:
        runtime, report, build_log = _try_device(*c, sources)
        reports.append(report)
        if runtime is not None:
            log.info("OpenCL device: %s", report.label)
            return runtime
        log.info("OpenCL kernels do not build on %s: %s", report.label, report.error)
        first_log = first_log or build_log
    tried = "; ".join(f"{r.label}: {r.error}" for r in reports)
    # the selected device fails: say whether another one builds (the fix is then the selection)
    builds = [r for r in (_try_device(*c, sources)[1] for c in others) if r.builds]
    if builds:
        ids = f"{builds[0].platform_index}:{builds[0].device_index}"
        return Unavailable(f"the OpenCL kernels do not build on the device {source}={selector!r} "
                           f"selects ({tried}), but they build on "
                           + ", ".join(r.label for r in builds),
                           f"set {source}={ids}, or unset {source} (the first device that "
                           "builds is then used), or use --backend numpy", "selection",
                           tuple(reports + builds), first_log)
    cache = os.environ.get("POCL_CACHE_DIR")
    if cache and disk_full(cache):  # PoCL writes every compiled kernel there: its build fails
        return Unavailable(f"PoCL's kernel cache {cache} is on a full disk (no space left on "
                           f"device), so no kernel can be built ({tried})",
                           "free space on that disk, or set POCL_CACHE_DIR (or XDG_CACHE_HOME) "
                           "to a folder on another disk, or use --backend numpy", "cache-full",
                           tuple(reports), first_log)
    return Unavailable(f"the OpenCL kernels do not build on any device ({tried})",
                       _build_fix(reports[0].error or ""), "build", tuple(reports), first_log)


def _key():
    return (_SELECTION[0],) + tuple(os.environ.get(v) for v in CONFIG_ENV)


def probe():
    """The device that runs the kernels, probed once per configuration (module docstring).

    Returns
    -------
    Runtime or Unavailable
        A :class:`Runtime` (context, queue and every program built) or why there is none.
    """
    key = _key()
    with _lock:
        outcome = _MEMO.get(key)
        if outcome is None:
            outcome = _probe_now()
            while len(_MEMO) >= _MEMO_MAX:
                _MEMO.pop(next(iter(_MEMO)))
            _MEMO[key] = outcome
        return outcome


def _runtime() -> Runtime:
    outcome = probe()
    if isinstance(outcome, Unavailable):
        raise outcome.error()
    return outcome


def survey() -> dict:
    """Every OpenCL platform and device, whether the kernels build on each, and the choice.

    Builds every kernel file on every double-precision device (fresh contexts; the memo of
    :func:`probe` is used for the choice only).

    Returns
    -------
    dict
        ``platforms`` (name, version, ``devices``: :meth:`DeviceReport.as_dict` each, a device
        without double precision with ``builds`` None), ``selected`` (the selection and where it
        came from), ``auto`` (the device ``backend="auto"`` uses, None for NumPy) and
        ``fallback`` (why not OpenCL, with the fix; None when OpenCL runs).
    """
    platforms, _ = _platforms()
    sources, missing = _sources()
    found = []
    for p, platform in enumerate(platforms or ()):
        entry: dict[str, Any] = {"index": p, "name": _text(platform, "name"),
                 "version": _text(platform, "version"), "devices": []}
        try:
            devices = platform.get_devices()
        except Exception as exc:  # noqa: BLE001
            entry["error"] = first_error_line(str(exc))
            devices = []
        for d, device in enumerate(devices):
            if _has_fp64(device) and sources is not None:
                report = _try_device(p, d, device, platform, sources)[1]
            elif _has_fp64(device):
                report = _report(p, d, device, platform, error=missing.reason)
            else:
                report = _report(p, d, device, platform, error="no double precision")
            entry["devices"].append(report.as_dict())
        found.append(entry)
    outcome = probe()
    selector, source = _selection()
    return {"platforms": found,
            "selected": None if selector is None else {"selector": selector, "from": source},
            "auto": outcome.report.as_dict() if isinstance(outcome, Runtime) else None,
            "fallback": None if isinstance(outcome, Runtime) else
            {"reason": outcome.reason, "fix": outcome.fix, "kind": outcome.kind}}


def list_devices() -> list[str]:
    """``"platform:device  name (platform)"`` for every double-precision OpenCL device."""
    platforms, failed = _platforms()
    if failed is not None and failed.kind != "disabled":
        return []
    if platforms is None:
        import pyopencl as cl

        try:
            platforms = cl.get_platforms()
        except Exception:  # noqa: BLE001 - no platform at all
            return []
    return [f"{p}:{d}  {dev.name} ({plat.name})" for p, d, dev, plat in _fp64_devices(platforms)]


def select_device(selector: str | None) -> None:
    """Use the device ``selector`` names from now on (None: the environment's or the first).

    Parameters
    ----------
    selector : str or None
        ``"platform:device"`` indices, a bare device index or a substring of the device or
        platform name (module docstring); None goes back to ``O3DS_OPENCL_DEVICE`` /
        ``PYOPENCL_CTX`` or the first device that builds. A selector that matches nothing
        raises :class:`OpenCLUnavailableError` at the next ``backend="opencl"`` use, and makes
        ``"auto"`` fall back with the warning, not here.
    """
    with _lock:
        _SELECTION[0] = selector


# --------------------------------------------------------------------------- use
def get_context():
    """The ``(context, queue)`` of the probed device.

    Raises
    ------
    OpenCLUnavailableError
        No device; :class:`KernelBuildError` (a subclass) when the kernels build on none.
    """
    runtime = _runtime()
    return runtime.context, runtime.queue


def get_program(name: str):
    """The built program of ``kernels/<name>.cl`` on the probed device.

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
        The kernels do not build (log attached).
    """
    return _runtime().program(name)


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
        The kernels do not build.
    """
    kern, lock = _runtime().kernel_entry(program_name, kernel_name)
    with lock:
        return kern(queue, global_size, local_size, *args)


def available() -> bool:
    """True when the kernels build on an OpenCL device (no warning when not).

    Returns
    -------
    bool
    """
    return isinstance(probe(), Runtime)


def resolve_backend(backend: str = "auto") -> str:
    """Turn ``auto``/``opencl``/``numpy`` into the backend that will run.

    ``opencl`` raises (with the device, the first build error and the fix) when the kernels
    build on no device; ``auto`` then warns once per configuration
    (:class:`BackendFallbackWarning`) and returns ``"numpy"``.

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
        ``backend="opencl"`` and no usable device (:class:`KernelBuildError` when the kernels
        do not build).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    outcome = probe()
    if isinstance(outcome, Runtime):
        return "opencl"
    if backend == "opencl":
        raise outcome.error()
    with _lock:
        warn, outcome.warned = not outcome.warned, True
    if warn:
        warnings.warn(f"OpenCL unusable, using the NumPy backend: {outcome.message()}",
                      BackendFallbackWarning, stacklevel=user_stacklevel())
    return "numpy"


def reset() -> None:
    """Forget every probed outcome (contexts, programs, warnings); the next use probes anew.

    The selection of :func:`select_device` is kept.
    """
    with _lock:
        _MEMO.clear()
