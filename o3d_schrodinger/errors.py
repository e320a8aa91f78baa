"""Exception and warning classes of o3d-schrodinger.

Every error subclasses a builtin (``ValueError``, ``RuntimeError``) so that
``except ValueError`` in user code keeps working.

Every warning the package issues names the caller's line: :func:`user_stacklevel` gives
``warnings.warn`` the ``stacklevel`` of the first frame outside the package, however deep in
the stages the warning arises (``describe`` -> the door -> the checks), so that
``warnings.catch_warnings(record=True)`` and the default filters see the line of the user's
script that called the library.
"""

import os
import sys
from types import FrameType

__all__ = [
    "InsufficientMemoryError",
    "O3DSchrodingerError",
    "InvalidMeshError",
    "InvalidTextureError",
    "InvalidHistogramError",
    "ParameterMismatchError",
    "MeshFileError",
    "SpectrumError",
    "OpenCLUnavailableError",
    "KernelBuildError",
    "WorkerCrashError",
    "DaskUnavailableError",
    "CacheWarning",
    "RepairWarning",
    "BackendFallbackWarning",
    "DisconnectedOperatorWarning",
    "user_stacklevel",
]

#: The package's folder: frames of files under it are the library's, not the caller's.
_PACKAGE_PREFIX = os.path.dirname(os.path.abspath(__file__)) + os.sep


def user_stacklevel() -> int:
    """The ``stacklevel`` for ``warnings.warn`` that names the first frame outside the package.

    Called by the function that then calls ``warnings.warn(..., stacklevel=user_stacklevel())``:
    level 1 is that function, and each enclosing frame whose file lies in the package adds one,
    so the warning is attributed to the user's code (a script, a notebook cell, a test) that
    called the library, whatever the path through the stages.

    Returns
    -------
    int
        At least 1.

    Examples
    --------
    >>> import warnings
    >>> def library_function():  # stands for a function of the package
    ...     warnings.warn("a repair", UserWarning, stacklevel=user_stacklevel())
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     library_function()
    >>> len(caught)
    1
    """
    frame: FrameType | None = sys._getframe(1)
    level = 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE_PREFIX):
        frame = frame.f_back
        level += 1
    return level


class O3DSchrodingerError(Exception):
    """Base class of the errors this package raises on purpose."""


class InvalidMeshError(O3DSchrodingerError, ValueError):
    """The mesh (vertices, triangles) cannot be used as given."""


class InvalidTextureError(O3DSchrodingerError, ValueError):
    """Vertex colours / intensity are missing, mis-sized or out of range."""


class InvalidHistogramError(O3DSchrodingerError, ValueError):
    """A histogram cannot be compared (empty, NaN, negative or zero mass, ...)."""


class ParameterMismatchError(O3DSchrodingerError, ValueError):
    """Signatures made with other parameters (operator, potential, kind, k, ...) were to be
    compared; the message lists each difference."""


class MeshFileError(O3DSchrodingerError, ValueError):
    """A mesh file cannot be read, or reads as something that is not a mesh."""


class SpectrumError(O3DSchrodingerError, RuntimeError):
    """The eigen-solver failed or the operator is not what it should be."""


class InsufficientMemoryError(O3DSchrodingerError, MemoryError):
    """The input would need more memory than the machine has available (estimated before the
    heavy stages start, see :mod:`o3d_schrodinger.memory`); the message gives the figures and
    what to change (``k``, decimation)."""


class OpenCLUnavailableError(O3DSchrodingerError, RuntimeError):
    """The OpenCL backend was requested but no usable device exists."""


class KernelBuildError(OpenCLUnavailableError):
    """An OpenCL kernel source is missing or fails to build (log attached): OpenCL cannot be
    used, so this is an :class:`OpenCLUnavailableError` too.

    Parameters
    ----------
    message : str
    build_log : str
        The compiler's output, appended to the message when not empty.
    options : iterable of str
        The build options used.

    Attributes
    ----------
    build_log : str
    options : tuple of str
    """

    def __init__(self, message, build_log="", options=()):
        super().__init__(message + (f"\n--- build log ---\n{build_log}" if build_log else ""))
        self.build_log = build_log
        self.options = tuple(options)


class WorkerCrashError(O3DSchrodingerError, RuntimeError):
    """A worker process died (native crash, killed) while computing one task."""


class DaskUnavailableError(O3DSchrodingerError, ImportError):
    """A Dask executor was asked for but ``distributed`` cannot be imported."""


class RepairWarning(UserWarning):
    """Input was repaired on a copy (one summary warning per repair)."""


class BackendFallbackWarning(RuntimeWarning):
    """Automatic backend choice fell back from OpenCL to NumPy."""


class DisconnectedOperatorWarning(RuntimeWarning):
    """The operator (or the mesh) falls apart into several components."""


class CacheWarning(RuntimeWarning):
    """A cache entry could not be read and is computed again."""
