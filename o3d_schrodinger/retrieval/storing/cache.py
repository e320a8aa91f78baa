"""The on-disk caches under one folder, their size limit, and what ``o3d-schrodinger cache`` does.

Layout of the cache folder (default ``$XDG_CACHE_HOME/o3d_schrodinger``, else
``~/.cache/o3d_schrodinger``; ``evaluate --cache DIR`` moves the signature cache):

``<params key>/<sha256 of the file>.npz``
    One signature per (file content, parameters), written by
    :func:`~o3d_schrodinger.retrieval.running.collection.compute_signatures` (keys ``signature``, ``params``,
    ``timings``, ``warnings``, and ``digest`` and ``params_key``: what the entry was computed
    from, checked on every load, so an entry moved or copied under another name is never used
    for another file or parameter set; ``content``: the SHA-256 of those two and the signature
    and parameters themselves, so a signature replaced inside an entry, its other fields intact,
    is not used either, nor one that is not finite or not of its parameters' length). Written
    to a temporary ``.tmp-*.npz``, flushed (``fsync``) and moved into place, so no reader ever
    sees a partial entry.
``pocl/slot<N>/`` (with ``pocl/slot<N>.lock``)
    PoCL's compiled kernels, one slot per running process, held with an exclusive ``flock`` for
    the life of that process (:func:`~o3d_schrodinger.discretization.opencl.ensure_pocl_cache`).

Size limit
----------
``O3DS_CACHE_MAX_MB`` (MiB, default :data:`DEFAULT_MAX_MB`; ``0`` turns the limit off) bounds
the signature entries and the PoCL slots together. After every run that wrote signature entries,
the least recently used entries (a hit refreshes an entry's time) are deleted until the rest
fits; a slot that a running process holds is never touched. ``o3d-schrodinger cache info``
prints what the folder holds, ``o3d-schrodinger cache clear`` empties it.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import tempfile
import time
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from o3d_schrodinger.errors import CacheWarning, user_stacklevel
from o3d_schrodinger.files import fsync_dir, os_reason
from o3d_schrodinger.signature.kinds import KINDS

__all__ = ["ENV_MAX_MB", "DEFAULT_MAX_MB", "default_cache_dir", "max_cache_bytes", "CacheEntry",
           "SignatureCache", "json_default", "cache_entries", "cache_info", "evict", "clear_cache"]

log = logging.getLogger(__name__)

#: The environment variable that sets the size limit, in MiB.
ENV_MAX_MB = "O3DS_CACHE_MAX_MB"
#: The size limit when ``O3DS_CACHE_MAX_MB`` is unset (MiB).
DEFAULT_MAX_MB = 1024

_KEY_DIR = re.compile(r"[0-9a-f]{16}")
_ENTRY = re.compile(r"[0-9a-f]{64}\.npz")
_SLOT = re.compile(r"slot[0-9]+")
#: A temporary file older than this (seconds) was left by a killed writer.
_STALE_TMP_S = 3600.0


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/o3d_schrodinger``, or ``~/.cache/o3d_schrodinger``.

    Returns
    -------
    Path
        The cache folder (not created here).
    """
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "o3d_schrodinger"


def _folder(root) -> Path:
    return Path(os.fspath(root)) if root is not None else default_cache_dir()


def max_cache_bytes() -> int | None:
    """The size limit of the cache folder from ``O3DS_CACHE_MAX_MB``.

    Returns
    -------
    int or None
        Bytes; ``None`` when the variable is ``0`` (no limit). An unset variable gives
        :data:`DEFAULT_MAX_MB`; a value that is not a number ``>= 0`` gives the default too,
        with one :class:`~o3d_schrodinger.errors.CacheWarning`.
    """
    text = os.environ.get(ENV_MAX_MB, "").strip()
    mb = float(DEFAULT_MAX_MB)
    if text:
        try:
            mb = float(text)
            if not (mb >= 0 and np.isfinite(mb)):
                raise ValueError(text)
        except ValueError:
            warnings.warn(f"{ENV_MAX_MB}={text!r} is not a number of MiB >= 0; using the default "
                          f"{DEFAULT_MAX_MB}", CacheWarning, stacklevel=user_stacklevel())
            mb = float(DEFAULT_MAX_MB)
    return None if mb == 0 else int(mb * 2 ** 20)


# --------------------------------------------------------------------------- signature entries
def json_default(obj):
    """``json.dumps(default=...)`` for NumPy scalars and arrays (``TypeError`` for anything else).

    Parameters
    ----------
    obj : object
        A value :mod:`json` cannot serialise by itself.

    Returns
    -------
    object
        The Python scalar of a NumPy scalar, the nested list of an array.

    Raises
    ------
    TypeError
        Anything else.
    """
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"parameter value {obj!r} of type {type(obj).__name__} is not JSON-able")


def _content_digest(digest: str, pkey: str, signature, params_json: str) -> str:
    """SHA-256 of what an entry holds: the file digest and parameter key it was computed from,
    the signature's bytes (as little-endian float64) and the parameters' JSON."""
    import hashlib

    h = hashlib.sha256()
    for part in (digest, pkey, params_json):
        h.update(part.encode("utf-8") + b"\0")
    sig = np.ascontiguousarray(signature, dtype="<f8")
    h.update(str(sig.shape).encode("ascii") + b"\0" + sig.tobytes())
    return h.hexdigest()


def _unusable_signature(signature, params) -> str | None:
    """Why a stored signature cannot be this entry's (not 1-D floats, not finite, not the
    length its kind, ``k`` and ``bins`` give), or None."""
    sig = np.asarray(signature)
    if sig.ndim != 1 or not np.issubdtype(sig.dtype, np.floating):
        return f"its signature is an array of shape {sig.shape} and dtype {sig.dtype}"
    bad = int(np.count_nonzero(~np.isfinite(sig)))
    if bad:
        return f"{bad} of its {sig.size} signature values are NaN or infinite"
    if not all(key in params for key in ("signature", "k", "bins")):
        return None  # an entry written by other code: its content digest is the check
    try:
        options = {**(params.get("options") or {}), "k": int(params["k"]),
                   "bins": int(params["bins"])}
        want = KINDS[params["signature"]].length(options)
    except (TypeError, ValueError, KeyError):
        return "its parameters do not say the signature's length"
    if sig.size != want:
        return (f"its signature has {sig.size} values, a {params.get('signature')!r} signature "
                f"of k={params.get('k')} has {want}")
    return None


def _category(name: str):
    """The warning class named ``module.Class`` (``UserWarning`` when it cannot be found)."""
    import importlib

    module, _, qual = name.rpartition(".")
    try:
        cls = getattr(importlib.import_module(module), qual)
    except (ImportError, AttributeError, ValueError):
        return UserWarning
    return cls if isinstance(cls, type) and issubclass(cls, Warning) else UserWarning


class SignatureCache:
    """The signature entries of one cache folder: ``<root>/<params key>/<digest>.npz``.

    Parameters
    ----------
    root : path-like, optional
        The cache folder (default :func:`default_cache_dir`).
    """

    def __init__(self, root=None):
        self.root = _folder(root)

    def unwritable(self):
        """Why entries cannot be written here (``"[Errno 30] Read-only file system"``, ...), or
        None when a test file can be created and removed in the folder.

        Returns
        -------
        str or None
        """
        if self.root.is_symlink() and not self.root.exists():
            return (f"it is a symbolic link to {os.readlink(self.root)}, which does not exist: "
                    "create that folder or remove the link")
        if self.root.exists() and not self.root.is_dir():
            return "it is a file, not a folder"
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.root, prefix=".tmp-probe-")
            os.close(fd)
            os.unlink(tmp)
        except OSError as exc:
            return os_reason(exc) + (f": {exc.filename}" if exc.filename else "")
        return None

    def path(self, pkey: str, digest: str) -> Path:
        """Where the entry of parameters key ``pkey`` and file digest ``digest`` lives."""
        return self.root / pkey / f"{digest}.npz"

    def load(self, pkey: str, digest: str):
        """The stored result, or ``None`` on a miss.

        An entry that cannot be read (cut short, not a zip, missing keys), that was computed
        from another file or parameter set (its stored ``digest`` / ``params_key`` differ from
        its name's: replaced or copied by hand), whose content does not match its ``content``
        digest (a signature replaced inside it), or whose signature is not finite or not of its
        parameters' length, is a miss with one :class:`~o3d_schrodinger.errors.CacheWarning`
        naming the entry, and is computed again. A hit refreshes the
        entry's time, so that :func:`evict` removes the least recently used entries first.

        Returns
        -------
        dict or None
            ``signature`` ``(bins,)`` ndarray, ``params`` dict, ``timings`` dict and
            ``warnings`` (list of ``(category, message)``).
        """
        path = self.path(pkey, digest)
        if not path.is_file():
            return None
        try:
            with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
                params_json = str(z["params"])
                hit = {"signature": z["signature"].copy(), "params": json.loads(params_json),
                       "timings": json.loads(str(z["timings"])),
                       "warnings": [(_category(c), m) for c, m in json.loads(str(z["warnings"]))]}
                made_from = (str(z["digest"]), str(z["params_key"]))
                content = str(z["content"])
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, TypeError) as exc:
            warnings.warn(f"unreadable signature cache entry {path} ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:120]}): computing it again", CacheWarning,
                          stacklevel=user_stacklevel())
            return None
        if made_from != (digest, pkey):
            what = "another file" if made_from[0] != digest else "other parameters"
            warnings.warn(f"signature cache entry {path} was computed from {what} (file "
                          f"{made_from[0][:12]}..., parameters {made_from[1]}): not used, "
                          "computing it again", CacheWarning, stacklevel=user_stacklevel())
            return None
        why = _unusable_signature(hit["signature"], hit["params"])
        if why is None and content != _content_digest(digest, pkey, hit["signature"], params_json):
            why = "its content does not match its digest (the signature was changed)"
        if why is not None:
            warnings.warn(f"signature cache entry {path} is damaged ({why}): not used, computing "
                          "it again", CacheWarning, stacklevel=3)
            return None
        try:
            os.utime(path)
        except OSError:  # a read-only cache still serves hits
            pass
        return hit

    def store(self, pkey: str, digest: str, result: dict) -> Path:
        """Write ``result`` (the keys :meth:`load` returns) atomically; returns its path."""
        path = self.path(pkey, digest)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
        try:
            params_json = json.dumps(result["params"], default=json_default)
            signature = np.asarray(result["signature"], dtype=np.float64)
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, signature=signature, digest=np.array(str(digest)),
                         params_key=np.array(str(pkey)), params=np.array(params_json),
                         content=np.array(_content_digest(str(digest), str(pkey), signature,
                                                          params_json)),
                         timings=np.array(json.dumps(result["timings"])),
                         warnings=np.array(json.dumps([[f"{c.__module__}.{c.__qualname__}", m]
                                                       for c, m in result.get("warnings", ())])))
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
            fsync_dir(path.parent)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise
        return path


# --------------------------------------------------------------------------- listing, limit, clear
@dataclass(frozen=True)
class CacheEntry:
    """One removable unit of the cache folder.

    Attributes
    ----------
    path : Path
        The ``.npz`` file, or the PoCL slot folder.
    kind : str
        ``"signature"``, ``"pocl"`` or ``"temporary"`` (a ``.tmp-*`` file a killed writer left).
    bytes : int
        Its size (a slot: every file in it).
    mtime : float
        Last use (a slot: its newest file), seconds since the epoch.
    in_use : bool
        A PoCL slot a running process holds (never removed).
    """

    path: Path
    kind: str
    bytes: int
    mtime: float
    in_use: bool = False


def _stat(path: Path):
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_size, st.st_mtime


def _slot_usage(folder: Path):
    size, newest = 0, 0.0
    for dirpath, _, files in os.walk(folder):
        for name in files:
            got = _stat(Path(dirpath) / name)
            if got is not None:
                size += got[0]
                newest = max(newest, got[1])
    if newest == 0.0:
        got = _stat(folder)
        newest = got[1] if got else 0.0
    return size, newest


class _SlotLock:
    """Hold ``slot<N>.lock`` while removing a slot, if no process holds it (else ``held`` False)."""

    def __init__(self, lock_path: Path):
        self.lock_path, self.fh, self.held = lock_path, None, False

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: assume it is in use
            return self
        try:
            self.fh = open(self.lock_path, "a")
        except OSError:
            return self
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            self.held = True
        except OSError:
            pass
        return self

    def __exit__(self, *exc):
        if self.fh is not None:
            self.fh.close()  # closing releases the lock


def _pocl_in_use(slot: Path) -> bool:
    with _SlotLock(slot.with_name(slot.name + ".lock")) as lock:
        return not lock.held


def cache_entries(root=None) -> list:
    """Everything :func:`evict` and :func:`clear_cache` may remove in the cache folder.

    Parameters
    ----------
    root : path-like, optional
        The cache folder (default :func:`default_cache_dir`).

    Returns
    -------
    list of CacheEntry
        Signature entries, leftover temporary files and PoCL slots, oldest first. Other files in
        the folder are not listed and never removed.
    """
    root = _folder(root)
    out: list[CacheEntry] = []
    try:
        children = list(root.iterdir())
    except OSError:
        return out
    for child in children:
        if child.is_dir() and _KEY_DIR.fullmatch(child.name):
            try:
                files = list(child.iterdir())
            except OSError:
                continue
            for f in files:
                kind = ("signature" if _ENTRY.fullmatch(f.name) else
                        "temporary" if f.name.startswith(".tmp-") and f.suffix == ".npz" else None)
                got = _stat(f) if kind else None
                if kind is not None and got is not None:
                    out.append(CacheEntry(f, kind, got[0], got[1]))
        elif child.is_dir() and child.name == "pocl":
            for slot in sorted(child.iterdir()):
                if slot.is_dir() and _SLOT.fullmatch(slot.name):
                    size, mtime = _slot_usage(slot)
                    out.append(CacheEntry(slot, "pocl", size, mtime, _pocl_in_use(slot)))
    out.sort(key=lambda e: (e.mtime, str(e.path)))
    return out


def _remove(entry: CacheEntry) -> bool:
    """Delete one entry; a PoCL slot only while holding its lock. True when it is gone."""
    if entry.kind == "pocl":
        with _SlotLock(entry.path.with_name(entry.path.name + ".lock")) as lock:
            if not lock.held:
                return False
            shutil.rmtree(entry.path, ignore_errors=True)
            return not entry.path.exists()
    try:
        entry.path.unlink()
    except FileNotFoundError:
        return True
    except OSError as exc:
        log.info("cannot remove cache entry %s: %s", entry.path, exc)
        return False
    return True


def _drop_empty_key_dirs(root: Path) -> None:
    try:
        children = list(root.iterdir())
    except OSError:
        return
    for child in children:
        if child.is_dir() and _KEY_DIR.fullmatch(child.name):
            try:
                child.rmdir()  # only when empty
            except OSError:
                pass


def evict(root=None, max_bytes=None) -> list:
    """Delete the least recently used entries until the cache folder fits ``max_bytes``.

    Parameters
    ----------
    root : path-like, optional
        The cache folder (default :func:`default_cache_dir`).
    max_bytes : int, optional
        The limit (default :func:`max_cache_bytes`; ``None`` from there: no limit, nothing is
        removed but temporary files older than an hour).

    Returns
    -------
    list of Path
        What was removed, oldest first. PoCL slots that a running process holds, and temporary
        files younger than an hour (a writer may still be busy with them), are kept.
    """
    root = _folder(root)
    limit = max_cache_bytes() if max_bytes is None else int(max_bytes)
    entries = cache_entries(root)
    now = time.time()
    removed = []
    kept = []
    for e in entries:  # a killed writer's leftovers go first, whatever the limit
        if e.kind == "temporary" and now - e.mtime > _STALE_TMP_S and _remove(e):
            removed.append(e.path)
        else:
            kept.append(e)
    if limit is not None:
        total = sum(e.bytes for e in kept)
        for e in kept:
            if total <= limit:
                break
            if e.in_use or e.kind == "temporary":
                continue
            if _remove(e):
                total -= e.bytes
                removed.append(e.path)
    if removed:
        _drop_empty_key_dirs(root)
        log.info("cache %s: %d entries evicted (limit %s bytes)", root, len(removed), limit)
    return removed


def cache_info(root=None) -> dict:
    """What the cache folder ``root`` (default :func:`default_cache_dir`) holds.

    Parameters
    ----------
    root : str or os.PathLike, optional

    Returns
    -------
    dict
        ``folder`` (str), ``limit_bytes`` (int or None), ``bytes`` (int, total), and per kind
        (``signature``, ``pocl``, ``temporary``) a dict of ``entries`` and ``bytes``; ``pocl``
        also has ``in_use`` (slots a running process holds). ``oldest`` and ``newest``: the
        times of the oldest and newest entry (seconds since the epoch, or None when empty).
    """
    root = _folder(root)
    entries = cache_entries(root)
    info: dict[str, Any] = {"folder": str(root), "limit_bytes": max_cache_bytes(),
            "bytes": sum(e.bytes for e in entries),
            "oldest": entries[0].mtime if entries else None,
            "newest": max(e.mtime for e in entries) if entries else None}
    for kind in ("signature", "pocl", "temporary"):
        mine = [e for e in entries if e.kind == kind]
        info[kind] = {"entries": len(mine), "bytes": sum(e.bytes for e in mine)}
    info["pocl"]["in_use"] = sum(e.in_use for e in entries if e.kind == "pocl")
    return info


def clear_cache(root=None) -> dict:
    """Delete every signature entry and every PoCL slot no running process holds in the cache
    folder ``root`` (default :func:`default_cache_dir`).

    Parameters
    ----------
    root : str or os.PathLike, optional

    Returns
    -------
    dict
        ``removed`` (entries deleted), ``bytes`` (their size), ``kept`` (PoCL slots in use and
        temporary files a writer may still be busy with). Files the cache does not own stay.
    """
    root = _folder(root)
    now = time.time()
    removed = freed = kept = 0
    for e in cache_entries(root):
        young_tmp = e.kind == "temporary" and now - e.mtime <= _STALE_TMP_S
        if e.in_use or young_tmp or not _remove(e):
            kept += 1
            continue
        removed += 1
        freed += e.bytes
    _drop_empty_key_dirs(root)
    return {"removed": removed, "bytes": freed, "kept": kept}
