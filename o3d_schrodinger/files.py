"""Writing output files so that a failure leaves nothing half-written under the final name.

:func:`write_atomically` writes to a temporary file beside the target, flushes it to disk and
renames it into place; a full disk, a read-only folder or any other ``OSError`` removes the
temporary file, leaves an existing target as it was, and raises :class:`OutputFileError`,
whose message names the file and the cause ("no space left on device").
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path

from o3d_schrodinger.errors import O3DSchrodingerError

__all__ = ["OutputFileError", "os_reason", "write_atomically", "fsync_dir", "file_digest",
           "free_bytes", "disk_full", "LOW_SPACE_BYTES"]

#: A folder whose file system has less free space than this counts as full (a failure there is
#: reported as "no space left on device", whatever the library that failed said).
LOW_SPACE_BYTES = 1 << 20


class OutputFileError(O3DSchrodingerError, OSError):
    """An output file could not be written (the message names it and the cause); nothing was
    left under its name."""


def os_reason(exc: OSError) -> str:
    """The cause of an ``OSError`` in words: its ``strerror``, lower-case first.

    Parameters
    ----------
    exc : OSError

    Returns
    -------
    str
        E.g. ``"no space left on device"``, ``"read-only file system"``.

    Examples
    --------
    >>> import errno
    >>> os_reason(OSError(errno.ENOSPC, "No space left on device"))
    'no space left on device'
    """
    text = (exc.strerror or str(exc) or type(exc).__name__).strip()
    return text[:1].lower() + text[1:]


def free_bytes(folder) -> int | None:
    """Bytes this process may still write on the file system holding ``folder`` (or its nearest
    existing parent).

    Parameters
    ----------
    folder : path-like

    Returns
    -------
    int or None
        ``f_bavail * f_frsize`` of :func:`os.statvfs`; None where it cannot be asked.
    """
    p = Path(os.fspath(folder)).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        st = os.statvfs(p)
    except (OSError, AttributeError):  # AttributeError: no statvfs (Windows)
        return None
    return int(st.f_bavail) * int(st.f_frsize)


def disk_full(folder) -> bool:
    """Whether the file system holding ``folder`` has less than :data:`LOW_SPACE_BYTES` free: a
    library that failed to write there (Open3D's PLY writer, PoCL, SQLite) gets the cause
    named ("no space left on device") instead of its own vaguer words.

    Parameters
    ----------
    folder : path-like

    Returns
    -------
    bool
        False where the free space is unknown.
    """
    free = free_bytes(folder)
    return free is not None and free < LOW_SPACE_BYTES


def fsync_dir(folder) -> None:
    """Make a rename in ``folder`` durable (where the platform allows opening folders).

    Parameters
    ----------
    folder : path-like
    """
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def write_atomically(path, *, what: str = "output file", mode: str = "wb"):
    """``with write_atomically(path) as fh: ...``: ``fh`` is a temporary file beside ``path``,
    renamed to ``path`` when the block ends without an error.

    Parameters
    ----------
    path : path-like
        The final name.
    what : str
        How the error message names the file (``"output file"``, ``"JSON file"``).
    mode : str
        ``"wb"`` or ``"w"`` (text, UTF-8).

    Yields
    ------
    file object

    Raises
    ------
    OutputFileError
        Writing, flushing or renaming failed (the temporary file is removed, an older ``path``
        is left as it was).
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OutputFileError(f"{path}: cannot write the {what} ({os_reason(exc)})") from exc
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a plain open() would not
        with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise OutputFileError(f"{path}: cannot write the {what} ({os_reason(exc)}); nothing "
                              "was left under that name") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def file_digest(path) -> str:
    """SHA-256 of the file's bytes, as 64 hex digits.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    str

    Raises
    ------
    OSError
        The file cannot be opened or read.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
