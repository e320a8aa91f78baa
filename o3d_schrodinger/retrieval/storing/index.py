"""A SQLite index of signatures, labels and the parameter set they were computed with.

Layout (stdlib :mod:`sqlite3`, WAL journal)
-------------------------------------------
``meta(key, value)``
    ``schema_version``, ``params_key`` (:func:`~o3d_schrodinger.retrieval.storing.keys.params_key` of the
    :func:`~o3d_schrodinger.describe` keyword arguments), ``params_json`` (those arguments),
    ``bins`` and ``package_version`` (the o3d-schrodinger that built it). One index holds
    signatures of one parameter set, computed by one version, only: opening it with other
    parameters raises :class:`IndexParameterError` unless a new index is asked for, and a
    query is refused when this version computes them otherwise
    (:meth:`SignatureIndex.check_current`).
``shapes(file, digest, class, bins, signature, params_json, timings_json, added, path)``
    One row per shape, keyed by the file's path *relative to the folder of the index file*
    (``shapes/cat0.ply``; POSIX separators), so same-named files of two folders are two
    shapes and a file that no longer exists can be found (:meth:`SignatureIndex.missing`,
    :meth:`SignatureIndex.prune`); ``path`` is the file's path as the user gave it when it was
    indexed (``scans/cat0.ply`` for ``index_folder("scans", ...)``), the ``file`` of every
    query result; ``signature`` is a little-endian float64 BLOB of ``bins`` values,
    ``digest`` the sha256 of the mesh file's bytes, ``params_json`` the shape's own
    :attr:`~o3d_schrodinger.Description.params`. An index of schema 2 (no ``path``) is read
    as it is (its results give absolute paths) and gains the column when opened for writing.
``meta.weights_json`` (schema 4)
    The weights a ``query`` of a ``parts`` index uses unless told otherwise
    (:meth:`SignatureIndex.set_weights`): ``{"mode": "preset", "weights": TASK}`` or
    ``{"mode": "learn", "weights": {part: w}, "fitted_on": N, "labels_digest": ...}``, the
    weights fitted to the index's own labels (:meth:`SignatureIndex.learn_weights`,
    ``index DIR --labels CSV --weights learn``). An index of schema 2 or 3 has none (its
    queries use the kind's default task) and is upgraded to 4 when opened for writing; an
    older version of the package refuses a schema-4 file rather than ignore its weights.

Durability
----------
Every shape is written in its own transaction (``BEGIN IMMEDIATE`` ... ``COMMIT``) with
``synchronous=FULL``: a process killed at any moment (SIGKILL included) loses no committed
shape and leaves no partial row, and a rerun with :meth:`SignatureIndex.plan` computes only
what is missing or changed.

Damage
------
Opening runs ``PRAGMA quick_check`` and checks the tables' columns: a damaged file, or a
database whose tables have another layout, is refused with :class:`IndexFileError` before
anything is written, and every later SQLite error is an :class:`IndexFileError` naming the
file. Without ``params`` the file is opened read-only (a read-only folder works). A busy
timeout is set before anything else and switching to WAL is retried, so processes creating the
same new index at once wait for each other.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import sqlite3
import time
import urllib.parse
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from o3d_schrodinger._version import __version__
from o3d_schrodinger.description import described, is_description
from o3d_schrodinger.errors import O3DSchrodingerError, user_stacklevel
from o3d_schrodinger.files import disk_full, file_digest
from o3d_schrodinger.parameters import check_comparable, differences, resolve
from o3d_schrodinger.retrieval.storing.keys import params_key
from o3d_schrodinger.signature.kinds import kind_of
from o3d_schrodinger.signature.learning import LEARN, fit_weights, learnable, learning_prior

__all__ = ["SignatureIndex", "IndexParameterError", "IndexFileError", "IndexResetError",
           "IndexWeightsError", "open_index", "load_signatures", "query", "SCHEMA_VERSION"]

log = logging.getLogger(__name__)
SCHEMA_VERSION = 4  # 2: shapes keyed by path relative to the index folder; 3: + path as given;
#                    4: + meta weights_json (the weights a query uses: a task or learned ones)
#: Schema versions this version reads (2 and 3 are upgraded when opened for writing).
READABLE_SCHEMAS = ("2", "3", "4")
_COLUMNS = {"meta": {"key", "value"},
            "shapes": {"file", "digest", "class", "bins", "signature", "params_json",
                       "timings_json", "added", "path"}}
_V2_SHAPES = _COLUMNS["shapes"] - {"path"}

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS shapes (
    file TEXT PRIMARY KEY,
    digest TEXT NOT NULL,
    class TEXT,
    bins INTEGER NOT NULL CHECK (bins > 0),
    signature BLOB NOT NULL CHECK (length(signature) = 8 * bins),
    params_json TEXT NOT NULL,
    timings_json TEXT NOT NULL,
    added REAL NOT NULL,
    path TEXT
);
"""


class IndexParameterError(O3DSchrodingerError, ValueError):
    """The index holds signatures of another parameter set than the one asked for."""


class IndexFileError(O3DSchrodingerError, ValueError):
    """The file is missing, not an SQLite database or not a signature index."""


class IndexWeightsError(O3DSchrodingerError, ValueError):
    """Weights that the index cannot use or learn (``"learn"`` for an index without learned
    weights, learning without labels, or a kind whose weights cannot be learned)."""


class IndexResetError(IndexParameterError):
    """Another process started a new index (``--new``, other parameters) in the file while this
    one was writing to it: this writer stops, and adds nothing to the new index."""


def signature_length(params: dict) -> int:
    """The length of every signature of an index with these describe keywords (its kind's
    :meth:`~o3d_schrodinger.signature.base.Kind.length`).

    Parameters
    ----------
    params : dict
        describe keywords.

    Returns
    -------
    int
    """
    options = resolve(params)
    return kind_of(options["signature"]).length(options)


def _canonical(params: dict) -> str:
    if not isinstance(params, dict):
        raise TypeError(f"params must be a dict of describe() keyword arguments, got {type(params).__name__}")
    try:
        return json.dumps(params, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"params must be JSON-serialisable, got {params!r} ({exc})") from exc


def _difference(stored_json: str, params: dict) -> str:
    """``"k: index 20, asked 21; ..."``: where the signatures of the stored and the asked
    parameters differ (:func:`~o3d_schrodinger.parameters.differences`, the rule of the key)."""
    try:
        stored = json.loads(stored_json)
        diff = differences(stored, params, unread=True)
    except (TypeError, ValueError):
        diff = []
    return "; ".join(f"{name}: index {va!r}, asked {vb!r}" for name, va, vb in diff) or \
        "same values but a different parameter key (another version?)"


def _disk_full(exc, path=None) -> bool:
    """SQLite's "database or disk is full", or an I/O error (writing its WAL index, say) where
    the folder of ``path`` has no space left: SQLite says "disk I/O error" for a full disk when
    it cannot grow its ``-shm`` file."""
    code = getattr(exc, "sqlite_errorcode", None)
    if code == getattr(sqlite3, "SQLITE_FULL", 13) or "disk is full" in str(exc):
        return True
    io_error = (code is not None and code & 0xFF == getattr(sqlite3, "SQLITE_IOERR", 10)) \
        or "disk i/o error" in str(exc).lower()
    return bool(io_error and path is not None and disk_full(Path(path).absolute().parent))


def _guarded(method):
    """Any ``sqlite3.Error`` inside ``method`` becomes an :class:`IndexFileError` naming the file
    (a full disk says so: the transaction was rolled back, committed shapes are kept)."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except sqlite3.Error as exc:
            if _disk_full(exc, self.path):
                raise IndexFileError(f"{self.path}: cannot write the index (no space left on "
                                     "device); the shapes committed so far are kept") from exc
            raise IndexFileError(f"{self.path}: SQLite error ({type(exc).__name__}: {exc}); the "
                                 "index may be damaged: rebuild it with --new") from exc
    return wrapper


def _retry_busy(fn, attempts: int = 50):
    for i in range(attempts):
        try:
            return fn()
        except sqlite3.OperationalError as exc:
            text = str(exc).lower()
            if ("locked" not in text and "busy" not in text) or i == attempts - 1:
                raise
            time.sleep(0.02 * (i + 1))


class SignatureIndex:
    """An open signature index (use as a context manager, or call :meth:`close`).

    Parameters
    ----------
    path : str or Path
        The ``.sqlite`` file.
    params : dict, optional
        :func:`~o3d_schrodinger.describe` keyword arguments. Given, the file is created when
        missing and must otherwise hold signatures of exactly these parameters; omitted, the
        file must exist and its stored parameters are used (:attr:`params`).
    new : bool
        With ``params``: discard what the file holds (any parameters) and start a new index.

    Attributes
    ----------
    params : dict
        The keyword arguments the index was built with (as given).
    params_key : str
        Their :func:`~o3d_schrodinger.retrieval.storing.keys.params_key` at build time.
    bins : int
        Length of every stored signature.

    Raises
    ------
    IndexParameterError
        The file holds signatures of other parameters (and ``new`` is false).
    IndexFileError
        ``params`` omitted and the file is missing, or the file is not a signature index.
    """

    def __init__(self, path, params: dict | None = None, *, new: bool = False):
        self.path = Path(path)
        if params is None and not self.path.is_file():
            raise IndexFileError(f"{self.path}: no such index file (build one with "
                                 "`o3d-schrodinger index DIR --db FILE`)")
        if params is None and new:
            raise ValueError("new=True needs the params of the new index")
        self.root = self.path.absolute().parent
        self._con: sqlite3.Connection | None = None
        existed = self.path.exists()
        try:
            self._connect(read_only=params is None)
            self._setup(params, new)
        except sqlite3.DatabaseError as exc:
            self.close()
            if not existed:
                self._remove_new_file()
            if _disk_full(exc, self.path):
                raise IndexFileError(f"{self.path}: cannot write the index (no space left on "
                                     "device)" + ("" if existed else "; no file was left")) from exc
            if "disk i/o error" in str(exc).lower():  # the file may be fine: the disk is not
                raise IndexFileError(f"{self.path}: SQLite cannot write beside the index "
                                     f"({exc}: its -wal or -shm file); check the disk and the "
                                     "folder's permissions") from exc
            raise IndexFileError(f"{self.path}: not a usable SQLite database ({exc})") from exc
        except BaseException:
            self.close()
            if not existed:
                self._remove_new_file()
            raise

    def _remove_new_file(self) -> None:
        """Remove the file this object created before it could hold an index (and SQLite's
        journal files), so a failed creation leaves no empty database behind."""
        for suffix in ("", "-wal", "-shm", "-journal"):
            try:
                os.unlink(f"{self.path}{suffix}")
            except OSError:
                pass

    def _connect(self, *, read_only: bool) -> None:
        try:
            if read_only:
                uri = "file:" + urllib.parse.quote(str(self.path.absolute())) + "?mode=ro"
                con = self._con = sqlite3.connect(uri, uri=True, timeout=60.0,
                                                  isolation_level=None)
                try:
                    con.execute("SELECT count(*) FROM sqlite_master").fetchone()
                except sqlite3.OperationalError:  # WAL in a read-only folder: no -shm file
                    con.close()
                    con = self._con = sqlite3.connect(uri + "&immutable=1", uri=True,
                                                      timeout=60.0, isolation_level=None)
            else:
                con = self._con = sqlite3.connect(str(self.path), timeout=60.0,
                                                  isolation_level=None)
            con.execute("PRAGMA busy_timeout = 60000")
        except sqlite3.Error as exc:
            raise IndexFileError(f"{self.path}: cannot be opened as SQLite ({exc})") from exc

    # -- opening ---------------------------------------------------------------------------
    def _check_file(self, tables):
        con = self._db
        rows = [r[0] for r in con.execute("PRAGMA quick_check").fetchall()]
        if rows != ["ok"]:
            raise IndexFileError(f"{self.path}: the SQLite file is damaged ({rows[0][:120]}); "
                                 "rebuild it with `o3d-schrodinger index DIR --db FILE --new` or "
                                 "another --db file")
        for name, want in _COLUMNS.items():
            if name in tables:
                have = {r[1] for r in con.execute(f"PRAGMA table_info({name})").fetchall()}
                if have != want and not (name == "shapes" and have == _V2_SHAPES):
                    raise IndexFileError(f"{self.path}: an SQLite database but not a signature "
                                         f"index (table {name!r} has columns {sorted(have)})")

    def _setup(self, params, new):
        con = self._db
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        self._check_file(tables)
        if params is None:
            if "meta" not in tables or "shapes" not in tables:
                raise IndexFileError(f"{self.path}: not a signature index (no meta/shapes tables)")
            self._read_meta()
            return
        con.execute("PRAGMA synchronous=FULL")
        text = _canonical(params)
        key = params_key(params)
        # the "bins" column and meta value hold the signature's length (the kind's: the number
        # of bins for the paper's histogram, k for the spectrum, ...)
        bins = signature_length(params)
        if tables - {"meta", "shapes"} and not {"meta", "shapes"} <= tables:
            raise IndexFileError(f"{self.path}: an SQLite database but not a signature index "
                                 f"(tables {sorted(tables)})")
        _retry_busy(lambda: con.execute("PRAGMA journal_mode=WAL").fetchall())
        with self._transaction():
            for stmt in filter(str.strip, _SCHEMA.split(";")):
                con.execute(stmt)
            stored = dict(con.execute("SELECT key, value FROM meta").fetchall())
            if stored and stored.get("params_key") != key and not new:
                built = stored.get("package_version")
                if built is not None and built != __version__ and \
                        _difference(stored.get("params_json", "{}"), params).startswith("same"):
                    raise IndexParameterError(
                        f"{self.path} was built by o3d-schrodinger {built}, this is "
                        f"{__version__}: its signatures may differ from this version's; "
                        "rebuild it with --new (or use another --db file)")
                raise IndexParameterError(
                    f"{self.path} holds signatures of other parameters: "
                    f"{_difference(stored.get('params_json', '{}'), params)}; use the index's options, "
                    "another --db file, or --new to discard it and start again")
            if stored and not new and stored.get("schema_version") not in READABLE_SCHEMAS:
                raise IndexFileError(f"{self.path}: index schema version "
                                     f"{stored.get('schema_version')}, this version writes "
                                     f"{SCHEMA_VERSION}; rebuild it with --new")
            columns = {r[1] for r in con.execute("PRAGMA table_info(shapes)").fetchall()}
            if "path" not in columns:  # schema 2: the paths as given are new in 3
                con.execute("ALTER TABLE shapes ADD COLUMN path TEXT")
            if stored and not new:
                con.execute("INSERT OR REPLACE INTO meta(key, value) VALUES ('schema_version', ?)",
                            (str(SCHEMA_VERSION),))
                if "package_version" not in stored:  # same key: built by this version
                    con.execute("INSERT INTO meta(key, value) VALUES ('package_version', ?)",
                                (__version__,))
            if new or not stored:
                n_old = con.execute("SELECT count(*) FROM shapes").fetchone()[0]
                if n_old:
                    log.warning("%s: discarding %d shapes of the previous index", self.path, n_old)
                con.execute("DELETE FROM shapes")
                con.execute("DELETE FROM meta")
                con.executemany("INSERT INTO meta(key, value) VALUES (?, ?)", [
                    ("schema_version", str(SCHEMA_VERSION)), ("params_key", key),
                    ("params_json", text), ("bins", str(bins)),
                    ("package_version", __version__),
                    ("created", f"{time.time_ns()}-{os.getpid()}")])
        self._read_meta()

    def _read_meta(self):
        meta = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        missing = {"schema_version", "params_key", "params_json", "bins"} - meta.keys()
        if missing:
            raise IndexFileError(f"{self.path}: index metadata lacks {sorted(missing)}")
        damaged = (f"{self.path}: the index metadata is damaged ({{}}); rebuild it with "
                   "`o3d-schrodinger index DIR --db FILE --new`")
        if str(meta["schema_version"]) not in READABLE_SCHEMAS:
            raise IndexFileError(f"{self.path}: index schema version {meta['schema_version']!r}, "
                                 f"this version reads {', '.join(READABLE_SCHEMAS)}")
        try:
            params = json.loads(meta["params_json"])
        except (TypeError, ValueError) as exc:
            raise IndexFileError(damaged.format(f"params_json is not JSON: {exc}")) from None
        if not isinstance(params, dict):
            raise IndexFileError(damaged.format("params_json is not an object"))
        try:
            bins = int(meta["bins"])
        except (TypeError, ValueError):
            raise IndexFileError(damaged.format(f"bins is {meta['bins']!r}, not a number")) from None
        try:
            expected = signature_length(params)
        except (TypeError, ValueError) as exc:
            raise IndexFileError(damaged.format(f"params_json holds {exc}")) from None
        if bins != expected:
            raise IndexFileError(damaged.format(
                f"it says signatures have {bins} values, its parameters give {expected}"))
        bad = self._db.execute("SELECT file, length(signature) FROM shapes WHERE bins != ? OR "
                                "length(signature) != 8 * ? LIMIT 1", (bins, bins)).fetchone()
        if bad is not None:
            raise IndexFileError(damaged.format(
                f"the entry {bad[0]!r} holds {bad[1]} bytes where {8 * bins} are expected"))
        self.params = params
        self.params_key = meta["params_key"]
        self.bins = bins
        self.package_version = meta.get("package_version")
        self._has_path = "path" in {r[1] for r in self._db.execute(
            "PRAGMA table_info(shapes)").fetchall()}
        created = meta.get("created")
        self._created = created
        self._weights_json = meta.get("weights_json")

    @_guarded
    def check_current(self) -> None:
        """:class:`IndexParameterError` when this version of the package would compute the stored
        parameters differently (their key changed: new defaults or a new version), so that a
        new signature must not be compared with the indexed ones."""
        now = params_key(self.params)
        if now != self.params_key:
            built = self.package_version or "an earlier version"
            raise IndexParameterError(
                f"{self.path} was built by o3d-schrodinger {built} (parameter key "
                f"{self.params_key}); this is o3d-schrodinger {__version__}, whose signatures of "
                f"the same parameters have key {now}: a signature computed now would not be "
                "comparable with the indexed ones; rebuild the index with "
                "`o3d-schrodinger index DIR --db FILE --new`")

    # -- the weights of the distance -------------------------------------------------------
    @property
    def weights(self) -> dict | None:
        """The stored weights of the distance (module docstring, ``weights_json``), or None.

        Returns
        -------
        dict or None
            ``{"mode": "preset", "weights": task}`` or ``{"mode": "learn", "weights": {part:
            w}, "fitted_on": N, "labels_digest": str}``.
        """
        if not self._weights_json:
            return None
        try:
            spec = json.loads(self._weights_json)
        except (TypeError, ValueError):
            spec = None
        if not isinstance(spec, dict) or spec.get("mode") not in ("preset", LEARN):
            raise IndexFileError(f"{self.path}: the index metadata is damaged (weights_json is "
                                 f"{self._weights_json!r}); store them again with "
                                 "`o3d-schrodinger index DIR --db FILE --weights ...`")
        return spec

    @_guarded
    def set_weights(self, weights) -> dict:
        """Store the weights a query uses unless told otherwise.

        Parameters
        ----------
        weights : str
            A task of the index's kind, or ``"learn"``: weights fitted now to the classes of
            the indexed shapes (:meth:`learn_weights`).

        Returns
        -------
        dict
            The stored :attr:`weights`.

        Raises
        ------
        IndexWeightsError
            A kind without tasks, an unknown task, or ``"learn"`` that cannot learn
            (:meth:`learn_weights`).
        """
        kind = kind_of(self.kind)
        if weights == LEARN:
            spec = self.learn_weights()
        elif isinstance(weights, str) and weights in kind.tasks:
            spec = {"mode": "preset", "weights": weights}
        else:
            raise IndexWeightsError(f"{self.path}: weights must be one of "
                                    f"{(*kind.tasks, LEARN)} for a {self.kind!r} index, got "
                                    f"{weights!r}" if kind.tasks else
                                    f"{self.path}: a {self.kind!r} index has no part weights")
        text = json.dumps(spec, sort_keys=True)
        with self._transaction(check=True):
            self._db.execute("INSERT OR REPLACE INTO meta(key, value) VALUES ('weights_json', "
                              "?)", (text,))
        self._weights_json = text
        return spec

    def _labelled(self):
        files, classes, H = self.load()
        rows = [i for i, c in enumerate(classes) if c is not None]
        pairs = sorted((files[i], str(classes[i])) for i in rows)
        digest = hashlib.sha256(json.dumps(pairs).encode()).hexdigest()[:16]
        return [classes[i] for i in rows], H[rows], digest

    def learn_weights(self) -> dict:
        """Weights of the index's distance fitted to the classes of its labelled shapes
        (:func:`~o3d_schrodinger.signature.learning.fit_weights`); not stored (that is
        :meth:`set_weights`).

        Returns
        -------
        dict
            ``{"mode": "learn", "weights": {part: w}, "fitted_on": N, "labels_digest": str}``.

        Raises
        ------
        IndexWeightsError
            A kind whose weights cannot be learned, or no class with two labelled shapes.
        """
        kind = kind_of(self.kind)
        if not learnable(kind):
            raise IndexWeightsError(f"{self.path}: weights can be learned for 'parts' indexes "
                                    f"(a weighted sum of part distances), not {self.kind!r}")
        labels, H, digest = self._labelled()
        if len(labels) < 3 or max(Counter(labels).values()) < 2:
            raise IndexWeightsError(
                f"{self.path}: learning the weights needs labelled shapes, at least two of one "
                f"class ({len(labels)} of {len(self)} shapes have a class); give the labels "
                "with `o3d-schrodinger index DIR --db FILE --labels CSV --weights learn` "
                "(CSV columns file,class)")
        prior, starts = learning_prior(kind)
        fitted = fit_weights(kind.part_matrices(H), labels, prior, starts=starts)
        return {"mode": LEARN, "weights": fitted, "fitted_on": len(labels),
                "labels_digest": digest}

    def query_weights(self, weights=None):
        """The weights a query with ``weights`` uses: as given; ``"learn"``: the stored
        learned ones; None: the stored ones, else the kind's default (None).

        Parameters
        ----------
        weights : str, dict or None

        Returns
        -------
        str, dict or None

        Raises
        ------
        IndexWeightsError
            ``"learn"`` and the index holds no learned weights.
        """
        kind = kind_of(self.kind)
        spec = self.weights if kind.tasks else None
        if weights == LEARN:
            if spec is None or spec["mode"] != LEARN:
                raise IndexWeightsError(
                    f"{self.path} holds no learned weights: build them with `o3d-schrodinger "
                    "index DIR --db FILE --labels CSV --weights learn`, or choose a task "
                    f"({', '.join(kind.tasks) or 'none: its kind has no weights'})")
        elif weights is not None or spec is None:
            return kind.check_weights(weights)
        if spec["mode"] == LEARN:
            _, _, digest = self._labelled()
            if digest != spec.get("labels_digest"):
                warnings.warn(f"{self.path}: its learned weights were fitted on "
                              f"{spec.get('fitted_on')} labelled shapes, and its shapes or "
                              "classes have changed since; run `o3d-schrodinger index` with "
                              "--weights learn again to refit them", UserWarning,
                              stacklevel=user_stacklevel())
        return spec["weights"]

    def _transaction(self, *, check=False):
        """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` on an error). With ``check``, the
        meta table is read inside the write lock first: when another process has reset the index
        (other parameters, ``--new``) since this one opened it, :class:`IndexResetError` is
        raised before anything is written, so no row of the old parameters lands in the new
        index."""
        con = self._db
        index = self

        class _Tx:
            def __enter__(self_):
                _retry_busy(lambda: con.execute("BEGIN IMMEDIATE"))
                if check:
                    try:
                        index._check_not_reset()
                    except BaseException:
                        con.execute("ROLLBACK")
                        raise

            def __exit__(self_, exc_type, exc, tb):
                con.execute("COMMIT" if exc_type is None else "ROLLBACK")
                return False

        return _Tx()

    def _check_not_reset(self) -> None:
        row = self._db.execute("SELECT value FROM meta WHERE key = 'params_key'").fetchone()
        created = self._db.execute("SELECT value FROM meta WHERE key = 'created'").fetchone()
        if row is None or row[0] != self.params_key or \
                (created[0] if created else None) != self._created:
            raise IndexResetError(
                f"{self.path}: the index was reset by another process (a new index"
                + (f" with parameter key {row[0]}" if row and row[0] != self.params_key else "")
                + ") while this one was writing to it; nothing more is added: run `index` "
                "again with the new index's options, or another --db file")

    @property
    def _db(self) -> sqlite3.Connection:
        """The open connection; :class:`ValueError` once the index is closed (as a closed file)."""
        if self._con is None:
            raise ValueError(f"{self.path}: the index is closed")
        return self._con

    def close(self) -> None:
        if self._con is not None:
            self._con.close()
            self._con = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- contents --------------------------------------------------------------------------
    @_guarded
    def __len__(self) -> int:
        return int(self._db.execute("SELECT count(*) FROM shapes").fetchone()[0])

    @_guarded
    def digests(self) -> dict:
        """``{file name: sha256}`` of every indexed shape."""
        return dict(self._db.execute("SELECT file, digest FROM shapes").fetchall())

    @_guarded
    def plan(self, paths, *, digest=None):
        """Split mesh files into those to compute and those already indexed unchanged.

        Parameters
        ----------
        paths : sequence of path
        digest : callable, optional
            ``path -> str``; default :func:`~o3d_schrodinger.files.file_digest`.

        Returns
        -------
        todo, skipped : list of Path
            ``todo`` holds new files and files whose bytes changed since they were indexed.
        """
        if digest is None:
            digest = file_digest
        known = self.digests()
        todo, skipped = [], []
        for p in map(Path, paths):
            (skipped if known.get(self.key(p)) == digest(p) else todo).append(p)
        return todo, skipped

    def key(self, path) -> str:
        """The key of a mesh file: its path relative to the index file's folder (POSIX)."""
        return Path(os.path.relpath(Path(path).absolute(), self.root)).as_posix()

    @_guarded
    def missing(self) -> list:
        """Keys of indexed shapes whose file no longer exists (sorted)."""
        return sorted(k for k in self.digests() if not (self.root / k).is_file())

    @_guarded
    def prune(self) -> list:
        """Remove the shapes whose file no longer exists; returns their keys."""
        gone = self.missing()
        with self._transaction(check=True):
            self._db.executemany("DELETE FROM shapes WHERE file = ?", [(k,) for k in gone])
        return gone

    @_guarded
    def add(self, result: dict, *, label: str | None = None) -> str:
        """Write one shape atomically (a changed file's row is replaced).

        Parameters
        ----------
        result : dict
            :func:`~o3d_schrodinger.retrieval.running.collection.signature_task` output: ``file`` (stored under
            :meth:`key` of ``result["path"]`` when given, else as given), ``digest``,
            ``signature`` ((bins,) float), ``params``, ``timings``.
        label : str, optional
            The shape's class.

        Returns
        -------
        str
            ``"added"`` or ``"replaced"``.
        """
        try:
            name = self.key(result["path"]) if result.get("path") else str(result["file"])
            given = os.fspath(result["path"]) if result.get("path") else name
            digest = str(result["digest"])
            sig = np.asarray(result["signature"], dtype=np.float64)
            shape_params = json.dumps(result.get("params", {}), sort_keys=True, default=str)
            timings = json.dumps(result.get("timings", {}), sort_keys=True, default=str)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"result must be a signature_task dict with file, digest and "
                             f"signature; got keys {sorted(result) if isinstance(result, dict) else result!r}"
                             f" ({exc})") from exc
        if sig.shape != (self.bins,) or not np.all(np.isfinite(sig)):
            raise ValueError(f"{name}: signature must be {self.bins} finite values (the index's "
                             f"bins), got shape {sig.shape}")
        blob = np.ascontiguousarray(sig, dtype="<f8").tobytes()
        with self._transaction(check=True):
            old = self._db.execute("SELECT 1 FROM shapes WHERE file = ?", (name,)).fetchone()
            self._db.execute(
                "INSERT OR REPLACE INTO shapes(file, digest, class, bins, signature, params_json, "
                "timings_json, added, path) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (name, digest, label, self.bins, blob, shape_params, timings, time.time(), given))
        return "replaced" if old else "added"

    @_guarded
    def remove(self, file: str) -> bool:
        """Delete the shape named ``file``; whether there was one."""
        with self._transaction(check=True):
            return self._db.execute("DELETE FROM shapes WHERE file = ?", (str(file),)).rowcount > 0

    @_guarded
    def set_classes(self, labels: dict) -> int:
        """Update the class of indexed shapes named in ``labels``; returns how many changed."""
        with self._transaction(check=True):
            cur = self._db.executemany(
                "UPDATE shapes SET class = ? WHERE file = ? AND class IS NOT ?",
                [(str(c), str(f), str(c)) for f, c in labels.items()])
            return max(cur.rowcount, 0)

    @_guarded
    def set_paths(self, paths: dict) -> None:
        """Record how the user now names indexed files: ``{key: path as given}``.

        Parameters
        ----------
        paths : dict
            Keys of indexed shapes and the paths to report for them.
        """
        with self._transaction(check=True):
            self._db.executemany("UPDATE shapes SET path = ? WHERE file = ?",
                                  [(str(p), str(k)) for k, p in paths.items()])

    @_guarded
    def classes(self) -> dict:
        """``{key: class or None}`` of every indexed shape.

        Returns
        -------
        dict
        """
        return dict(self._db.execute("SELECT file, class FROM shapes").fetchall())

    def _given(self, key: str, path: str | None) -> str:
        """The path a result reports: as the user gave it, or (an index of schema 2) the
        absolute path of the key."""
        return str(path) if path is not None else os.path.normpath(self.root / key)

    @_guarded
    def paths(self) -> dict:
        """``{key: path as the user gave it when indexing}`` of every indexed shape.

        Returns
        -------
        dict
        """
        if not self._has_path:
            return {k: self._given(k, None) for k in self.digests()}
        return {k: self._given(k, p) for k, p in
                self._db.execute("SELECT file, path FROM shapes").fetchall()}

    @_guarded
    def load(self):
        """Every indexed shape, sorted by file name.

        Returns
        -------
        files : list of str
        classes : list of str or None
        H : (N, bins) float64
        """
        rows = self._db.execute("SELECT file, class, signature FROM shapes ORDER BY file").fetchall()
        files = [r[0] for r in rows]
        classes = [r[1] for r in rows]
        H = np.frombuffer(b"".join(r[2] for r in rows), dtype="<f8").astype(np.float64)
        return files, classes, H.reshape(len(rows), self.bins)

    @property
    def kind(self) -> str:
        """The signature kind of the indexed shapes (it decides the distance)."""
        return resolve(self.params)["signature"]

    @_guarded
    def _stored(self, key: str) -> np.ndarray | None:
        row = self._db.execute("SELECT signature FROM shapes WHERE file = ?", (key,)).fetchone()
        if row is None and self._has_path:
            row = self._db.execute("SELECT signature FROM shapes WHERE path = ?",
                                    (key,)).fetchone()
        if row is None:
            return None
        return np.frombuffer(row[0], dtype="<f8").astype(np.float64)

    def _query_signature(self, query: Any, allow_mismatch: bool) -> np.ndarray:
        """The signature to rank against: a Description's (its parameters checked), an indexed
        file's or key's (stored), or a mesh file's (described with the index's parameters)."""
        if not allow_mismatch:  # built by another version: refused, whatever the query
            self.check_current()
        if is_description(query):
            query = described(query)
            if not allow_mismatch:
                check_comparable(self.params, query.params,
                                 what=(f"index {self.path}'s", "query's"))
            return np.asarray(query.signature, dtype=np.float64)
        if isinstance(query, (str, os.PathLike)):
            path = Path(os.fspath(query))
            if path.is_file():
                from o3d_schrodinger.pipeline import describe

                key = self.key(path)
                if self.digests().get(key) == file_digest(path):  # indexed, unchanged
                    return self._stored(key)
                return np.asarray(describe(str(path), **self.params).signature,
                                  dtype=np.float64)
            stored = self._stored(os.fspath(query))
            if stored is None:
                keys = sorted(self.digests())[:3]
                raise FileNotFoundError(
                    f"{os.fspath(query)}: neither a mesh file nor a shape of the index "
                    f"{self.path} (its keys look like {', '.join(keys) or '(none: it is empty)'})")
            return stored
        if not allow_mismatch:
            raise TypeError("query() takes a mesh file, an indexed key or a Description made "
                            "with the index's parameters (describe(mesh, **index.params)): a "
                            "bare array carries no parameters to check against the index's; "
                            "pass allow_mismatch=True to rank it as it is")
        return np.asarray(query, dtype=np.float64)

    def query(self, query: Any, k: int = 10, *, weights: str | dict | None = None,
              allow_mismatch: bool = False) -> list[dict]:
        """The ``k`` indexed shapes nearest to ``query``, by the distance of the index's kind.

        Parameters
        ----------
        query : str, os.PathLike, Description or dict
            A mesh file (described with the index's :attr:`params`, or, when it is indexed
            with the same bytes, its stored signature), an indexed key or path as a result
            names it (its stored signature), or a
            :class:`~o3d_schrodinger.Description` made with the index's parameters
            (``describe(mesh, **index.params)``; its parameters are checked against the
            index's, as ``index`` does for a folder). A bare signature array carries no
            parameters to check, so it is refused unless ``allow_mismatch=True``.
        k : int
            How many to return; every shape when ``k`` exceeds the index size.
        weights : str or dict, optional
            ``"parts"`` indexes only: the task whose part weights the distance uses
            (``"category"``, ``"articulated"``, ``"texture"`` or ``{part: weight}``,
            :func:`~o3d_schrodinger.signature.parts.part_weights`), or ``"learn"``: the
            weights fitted to the index's labels (``index --weights learn``). Default: the
            index's stored :attr:`weights` (learned or a task), else the kind's default task.
        allow_mismatch : bool
            Rank a bare array, a Description of other parameters or a signature computed by
            another package version, all the same.

        Returns
        -------
        list of dict
            ``{"file", "key", "class", "distance"}`` by ascending distance (ties by key):
            ``file`` is the path as the user gave it when indexing (relative paths are relative
            to the folder the indexing ran from), ``key`` the index's own name for the shape.
            Entries whose stored signature is not finite are left out with one warning naming
            them.

        Raises
        ------
        FileNotFoundError
            ``query`` is a string that names neither a file nor an indexed shape.
        TypeError
            A bare array without ``allow_mismatch``.
        ParameterMismatchError
            A Description of other parameters.
        IndexParameterError
            The index was built by a version that computes its parameters differently
            (:meth:`check_current`; ``allow_mismatch=True`` ranks all the same).
        IndexWeightsError
            ``weights="learn"`` and the index holds no learned weights.
        """
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
            raise ValueError(f"k must be a positive integer, got {k!r}")
        q = self._query_signature(query, allow_mismatch)
        files, classes, H = self.load()
        if not files:
            raise IndexFileError(f"{self.path}: the index holds no shapes")
        if q.shape != (H.shape[1],):
            raise ValueError(f"the query signature has shape {q.shape}, the index's signatures "
                             f"({self.kind}) have {H.shape[1]} values")
        if not np.all(np.isfinite(q)):
            raise ValueError("the query signature has NaN or infinite values")
        good = np.all(np.isfinite(H), axis=1)
        if not good.all():
            bad = [files[i] for i in np.flatnonzero(~good)]
            warnings.warn(f"{self.path}: {len(bad)} indexed signature(s) hold NaN or infinite "
                          f"values and are left out of the ranking: {', '.join(bad[:5])}"
                          + (" ..." if len(bad) > 5 else "") + "; re-index them (index "
                          "--new, or delete the file's entry)", RuntimeWarning,
                          stacklevel=user_stacklevel())
            keep = np.flatnonzero(good)
            files, classes, H = [files[i] for i in keep], [classes[i] for i in keep], H[keep]
            if not files:
                raise IndexFileError(f"{self.path}: no indexed signature is usable")
        d = kind_of(self.kind).to_many(q, H, bins=resolve(self.params)["bins"],
                                       weights=self.query_weights(weights))
        cand = np.arange(d.size)
        if k < d.size:  # the k smallest, plus every tie of the k-th, then an exact sort
            cut = d[np.argpartition(d, int(k) - 1)[:int(k)]].max()
            cand = np.flatnonzero(d <= cut)
        order = cand[np.lexsort((cand, d[cand]))][:int(k)]
        given = self.paths()
        return [{"file": given.get(files[i], files[i]), "key": files[i], "class": classes[i],
                 "distance": float(d[i])} for i in order]


def open_index(path, params: dict | None = None, *, new: bool = False) -> SignatureIndex:
    """Open (or, with ``params``, create) a signature index; see :class:`SignatureIndex`.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.sqlite`` file.
    params : dict, optional
        :func:`~o3d_schrodinger.describe` keyword arguments of a new or existing index; omitted,
        the file must exist and its stored parameters are used.
    new : bool
        With ``params``: discard what the file holds and start a new index.

    Returns
    -------
    SignatureIndex
        Open; close it (or use it as a context manager).

    Raises
    ------
    IndexParameterError
        The file holds signatures of other parameters (and ``new`` is false).
    IndexFileError
        ``params`` omitted and the file is missing, or the file is not a signature index.
    ValueError
        ``new`` without ``params``.
    """
    return SignatureIndex(path, params, new=new)


def load_signatures(db):
    """``(files, classes, H)`` of an index file or open :class:`SignatureIndex` (sorted by file).

    Parameters
    ----------
    db : str, os.PathLike or SignatureIndex
        An index file (opened read-only and closed again) or an open index.

    Returns
    -------
    files : list of str
    classes : list of str or None
    H : (N, bins) float64

    Raises
    ------
    IndexFileError
        The file is missing or not a signature index.
    """
    if isinstance(db, SignatureIndex):
        return db.load()
    with SignatureIndex(db) as idx:
        return idx.load()


def query(db: Any, query: Any, k: int = 10, *, weights: str | dict | None = None,
          allow_mismatch: bool = False) -> list[dict]:
    """Rank the indexed shapes by their signature kind's distance to ``query``.

    Parameters
    ----------
    db : str, Path or SignatureIndex
    query : str, os.PathLike, Description or dict
        A mesh file, an indexed key, or a Description made with the index's parameters
        (:meth:`SignatureIndex.query`); a bare array only with ``allow_mismatch=True``.
    k : int
        How many to return; every shape when ``k`` exceeds the index size.
    weights : str or dict, optional
        ``"parts"`` indexes only: the part weights of the distance.
    allow_mismatch : bool
        Rank a bare array, or a Description of other parameters, all the same.

    Returns
    -------
    list of dict
        ``{"file", "key", "class", "distance"}`` by ascending distance (ties by key): Euclidean
        for spectra, EMD in bins for histograms (:mod:`o3d_schrodinger.signature.kinds`);
        ``file`` as the user gave it when indexing.
    """
    if isinstance(db, SignatureIndex):
        return db.query(query, k, weights=weights, allow_mismatch=allow_mismatch)
    with SignatureIndex(db) as idx:
        return idx.query(query, k, weights=weights, allow_mismatch=allow_mismatch)
