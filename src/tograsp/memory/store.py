"""The experience store: one SQLite database file, with the object crops as PNG files beside it.

Layout: ``<path>`` is the database (tables ``experiences``, ``crops`` and ``meta``, the last
holding the schema version); ``<path stem>_images/<experience id>.png`` holds each object
crop when one was given, and ``crops`` records its size and SHA-256. Embeddings are stored
as little-endian float32 blobs with their embedder's name, and the object's shape profile
(``Experience.shape_profile``) as one more such blob, empty when it was not measured; nothing
is pickled.

Durability and concurrency
--------------------------
* Every change is one SQLite transaction taken with ``BEGIN IMMEDIATE`` (writers queue for
  up to ``busy_timeout_s`` instead of failing), so an interrupted session loses nothing
  that was added and never leaves half a change.
* A new file is created in one transaction (schema and version row together). Several
  processes creating the same new file at once all succeed: the first creates it, the
  others find it made and check it.
* A file that an older tograsp left half-created (some or all of the tables, all empty,
  and no version row: a process killed while creating it) is finished on opening, with a
  warning: its empty tables are made again as this version makes them (it cannot hold
  anything). A file with tograsp's tables but rows and no version is refused: it was changed
  by another program.
* A crop is written to a temporary file, flushed to disk and renamed into place *before*
  its row commits; when the write or the commit fails, neither stays. A process killed
  between the rename and the commit leaves a crop file that no row owns, which
  :meth:`ExperienceStore.check` reports and :meth:`ExperienceStore.repair` removes.
* Older schema versions are upgraded in place, in one transaction, when opened for writing
  (opened read-only they are read as they are, every experience without a shape profile):
  version 1 (no ``crops`` table) gets it, with the crop files present and readable registered,
  so that later losses are detected; versions 1 and 2 (whose ``part_role`` allowed only
  ``'grasp'`` and ``'avoid'``) get the table rebuilt with ``'object'`` allowed (object-only
  corrections), every row and its rowid kept; versions 1 to 3 (no ``shape_profile`` column) get
  the column, every stored experience with an empty profile (not measured). Version 3 gets it
  by ``ALTER TABLE ... ADD COLUMN``, which rewrites no row.

Embedding index and bulk writes
-------------------------------
* :meth:`ExperienceStore.embedding_index` gives retrieval the embeddings of one kind and one
  embedder as one contiguous matrix (:class:`~tograsp.memory.index.EmbeddingIndex`), built
  from the file the first time it is asked for and then kept in step with this object's
  :meth:`~ExperienceStore.add`, :meth:`~ExperienceStore.add_many` and
  :meth:`~ExperienceStore.delete`. A change committed through another connection (another
  process, or another store object on the same file) changes SQLite's ``PRAGMA data_version``;
  the indexes are then dropped and built again when next asked for.
* :meth:`ExperienceStore.reading` holds one read transaction, so that everything read inside
  it (the index, the rows it points to) comes from the same committed state.
* :meth:`ExperienceStore.add_many` stores many experiences in transactions of ``batch_size``:
  each experience is stored whole (its row with its crop) or not at all, and an interruption
  keeps the batches already committed (``skip_existing=True`` lets the same input be given
  again to finish).

A file of another schema version, a file that is not SQLite and a foreign SQLite database
are refused and left as they were. A folder given as the path, a file or folder this user
cannot write (pass ``read_only=True`` to read it) and a missing file opened read-only raise
:class:`~tograsp.core.errors.InputError` naming the path and the fix.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import logging
import os
import re
import secrets
import sqlite3
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.memory.experience import Experience
from tograsp.memory.index import EmbeddingIndex, check_kind

__all__ = ["SCHEMA_VERSION", "BulkAdd", "ExperienceStore", "StoreCheck"]

logger = logging.getLogger(__name__)

#: Version of the database layout; a store refuses files of other versions (versions 1, 2 and 3 are upgraded).
#: Version 4 added ``shape_profile``, 3 allowed ``part_role`` 'object', 2 added the ``crops`` table.
SCHEMA_VERSION = 4
#: The older versions a store opens (read-only as they are; for writing, upgraded first).
_OLDER_VERSIONS = ("1", "2", "3")

_COLUMNS = ("experience_id", "created_utc", "source", "instruction", "action", "target_object", "part_cue",
            "part_role", "object_shape", "elongation", "reasoning", "text_embedder", "text_embedding",
            "image_embedder", "image_embedding", "shape_profile")
#: The columns of ``experiences`` in versions 1 to 3 (no ``shape_profile``: version 4 added it, last).
_OLD_COLUMNS = _COLUMNS[:-1]
#: The columns holding little-endian float32 vectors (read back as float32 arrays; an empty blob: an empty one).
_VECTOR_COLUMNS = frozenset({"text_embedding", "image_embedding", "shape_profile"})
#: The definition of the column version 4 added (in the table, and in the upgrade from version 3).
_PROFILE_COLUMN = "shape_profile BLOB NOT NULL DEFAULT x''"

#: The tables, one ``CREATE`` statement each (executed one by one inside the creating transaction).
_TABLES = {
    "meta": "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
    "experiences": """CREATE TABLE IF NOT EXISTS experiences (
    experience_id TEXT PRIMARY KEY,
    created_utc TEXT NOT NULL,
    source TEXT NOT NULL,
    instruction TEXT NOT NULL,
    action TEXT NOT NULL,
    target_object TEXT NOT NULL,
    part_cue TEXT NOT NULL,
    part_role TEXT NOT NULL CHECK (part_role IN ('grasp', 'avoid', 'object')),
    object_shape TEXT NOT NULL CHECK (object_shape IN ('elongated', 'upright')),
    elongation REAL NOT NULL,
    reasoning TEXT NOT NULL,
    text_embedder TEXT NOT NULL,
    text_embedding BLOB NOT NULL,
    image_embedder TEXT NOT NULL,
    image_embedding BLOB NOT NULL,
    """ + _PROFILE_COLUMN + """
)""",
    "crops": """CREATE TABLE IF NOT EXISTS crops (
    experience_id TEXT PRIMARY KEY,
    sha256 TEXT NOT NULL,
    size_bytes INTEGER NOT NULL
)""",
}
_INDEXES = ("CREATE INDEX IF NOT EXISTS experiences_by_action ON experiences (action)",
            # object-only experiences are few and part recall leaves them out: found through this index
            "CREATE INDEX IF NOT EXISTS experiences_by_role ON experiences (part_role)")
_TABLE_COLUMNS = {"meta": ("key", "value"), "experiences": _COLUMNS,
                  "crops": ("experience_id", "sha256", "size_bytes")}
#: The columns of the tables of versions 1 to 3.
_OLD_TABLE_COLUMNS = {**_TABLE_COLUMNS, "experiences": _OLD_COLUMNS}

#: Experience IDs that can name a crop file (no separators, no leading dot: those are temporary files).
_FILE_ID = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,127}")


def _blob(vector: NDArray[np.float32]) -> bytes:
    return np.asarray(vector, "<f4").tobytes()


def _vector(blob: bytes, what: str) -> NDArray[np.float32]:
    if len(blob) % 4:
        raise FileFormatError(describe(what, "a float32 blob", f"{len(blob)} bytes"))
    return np.frombuffer(blob, "<f4").astype(np.float32)


def _create_schema(db: sqlite3.Connection) -> None:
    """Every table and index (each only if missing), inside the caller's transaction."""
    for statement in (*_TABLES.values(), *_INDEXES):
        db.execute(statement)


def _write_version(db: sqlite3.Connection) -> None:
    """The version row, inside the caller's transaction (the same one as the schema)."""
    db.execute("INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))


def _encode_png(crop: NDArray[np.uint8]) -> bytes:
    from PIL import Image

    array = np.asarray(crop)
    if array.dtype != np.uint8 or not (array.ndim == 2 or (array.ndim == 3 and array.shape[2] in (3, 4))) \
            or min(array.shape[:2]) == 0:
        raise InputError(describe("object_crop", "a non-empty (H, W) or (H, W, 3|4) uint8 image",
                                  f"{array.dtype} array of shape {array.shape}"))
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG")
    return buffer.getvalue()


def _png_readable(path: Path) -> bool:
    from PIL import Image

    try:
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            image.load()
    except (OSError, ValueError, SyntaxError):
        return False
    return True


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (where the platform can open folders)."""
    flags = getattr(os, "O_DIRECTORY", None)
    if flags is None:
        return
    fd = os.open(folder, os.O_RDONLY | flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomically(folder: Path, name: str, data: bytes) -> Path:
    """``folder/name`` holding ``data`` in full or not at all: temporary file, fsync, rename, fsync the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    temporary = folder / f".{name}.{secrets.token_hex(6)}.tmp"
    fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, folder / name)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    _fsync_folder(folder)
    return folder / name


@dataclasses.dataclass(frozen=True)
class StoreCheck:
    """What :meth:`ExperienceStore.check` found (or :meth:`ExperienceStore.repair` fixed).

    Attributes
    ----------
    experiences : int
        Rows in the store.
    crops : int
        Rows whose crop is recorded.
    missing_crops : tuple of str
        Experience IDs whose recorded crop file is gone.
    damaged_crops : tuple of str
        Experience IDs whose crop file differs from what was written (truncated, changed) or
        cannot be decoded.
    orphan_files : tuple of str
        Names of files in the crop folder that no stored experience owns: left by an add or
        a delete that was interrupted, temporary files, or unreadable crops of a version 1 store.
    """

    experiences: int
    crops: int
    missing_crops: tuple[str, ...] = ()
    damaged_crops: tuple[str, ...] = ()
    orphan_files: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True when every recorded crop is intact and no stray file lies in the crop folder."""
        return not (self.missing_crops or self.damaged_crops or self.orphan_files)

    def as_dict(self) -> dict[str, object]:
        """The check as JSON-ready values (``ok`` included)."""
        return {"ok": self.ok, "experiences": self.experiences, "crops": self.crops,
                "missing_crops": list(self.missing_crops), "damaged_crops": list(self.damaged_crops),
                "orphan_files": list(self.orphan_files)}


@dataclasses.dataclass(frozen=True)
class BulkAdd:
    """What :meth:`ExperienceStore.add_many` stored.

    Attributes
    ----------
    added : tuple of str
        IDs of the experiences stored, in the order given.
    skipped : tuple of str
        IDs left out because the store (or an earlier item) already had them (``skip_existing=True``).
    """

    added: tuple[str, ...] = ()
    skipped: tuple[str, ...] = ()


#: Rows per ``IN (...)`` list when reading rows by number (below SQLite's oldest limit of 999 variables).
_IN_CHUNK = 500


class ExperienceStore:
    """Experiences in a SQLite file (see the module docstring).

    Parameters
    ----------
    path : str or Path
        Database file; created with its folder when missing. ``":memory:"`` keeps
        everything in memory (no images on disk).
    read_only : bool
        Open an existing file for reading only (also on a read-only file or folder):
        :meth:`add`, :meth:`delete` and :meth:`repair` then raise InputError.
    busy_timeout_s : float
        How long a write waits for another process's write to finish before giving up (> 0).

    Raises
    ------
    FileFormatError
        When the file is not a tograsp experience database of this schema version (a file
        that is refused is left as it was).
    InputError
        When the path is a folder, this user cannot write the file or its folder (and
        ``read_only`` is not set), or a file opened read-only does not exist.
    """

    def __init__(self, path: str | Path, *, read_only: bool = False, busy_timeout_s: float = 10.0) -> None:
        if not busy_timeout_s > 0:
            raise InputError(describe("busy_timeout_s", "a time > 0 in seconds", busy_timeout_s))
        self.read_only = bool(read_only)
        self.busy_timeout_s = float(busy_timeout_s)
        self.path = Path(path) if str(path) != ":memory:" else None
        self._where = str(path)
        self._registry = True  # False for a version 1 file opened read-only (no crops table)
        self._read_columns(_COLUMNS)
        self._indexes: dict[tuple[str, str], EmbeddingIndex] = {}
        self._indexes_version: int | None = None  # PRAGMA data_version the indexes were built at
        if self.path is None:
            if self.read_only:
                raise InputError(describe("read_only", "False for an in-memory store", "True",
                                          "Give the path of a database file to read."))
            target, uri = ":memory:", False
        else:
            self._check_path(self.path)
            target, uri = str(self.path), False
            if self.read_only:
                target, uri = self.path.resolve().as_uri() + "?mode=ro", True
        try:
            self._db = sqlite3.connect(target, timeout=self.busy_timeout_s, isolation_level=None, uri=uri,
                                       check_same_thread=True)
        except sqlite3.Error as exc:
            raise InputError(describe(f"experience store {path}", "a database file SQLite can open",
                                      f"an error ({exc})", "Check the path and its permissions.")) from exc
        try:
            self._db.execute(f"PRAGMA busy_timeout = {int(self.busy_timeout_s * 1000)}")
            self._open()
        except (sqlite3.DatabaseError, FileFormatError, InputError) as exc:
            self._db.close()
            if isinstance(exc, InputError):  # FileFormatError included
                raise
            if isinstance(exc, sqlite3.OperationalError) and not str(exc).startswith("file is not a database"):
                raise self._sqlite_problem(exc, "open") from exc
            raise FileFormatError(describe(f"experience store {path}", "a SQLite database written by tograsp",
                                           f"an unreadable file ({exc})")) from exc

    # -- opening
    def _check_path(self, path: Path) -> None:
        """Refuse, before SQLite sees it, a path that is a folder or that this user cannot use."""
        where = f"experience store {path}"
        if path.is_dir():
            raise InputError(describe(where, "a database file (or the name of a new one)", "a folder",
                                      f"Give a file inside it, e.g. --db {path / 'memory.db'}."))
        if path.exists() and not path.is_file():
            raise InputError(describe(where, "a regular file", "something else (a device, socket or pipe)"))
        if self.read_only:
            if not path.is_file():
                raise InputError(describe(where, "an existing database file (opened read-only)", "no such file",
                                          "Check the path; a store is created only when opened for writing."))
            if not os.access(path, os.R_OK):
                raise InputError(describe(where, "a file this user can read", "a file without read permission"))
            return
        folder = path.parent
        if folder.exists() and not folder.is_dir():
            raise InputError(describe(where, "a path inside a folder", f"{folder}, which is a file"))
        if not folder.exists():
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InputError(describe(where, "a folder that exists or can be created",
                                          f"an error creating {folder} ({exc})",
                                          "Create the folder, or choose another path.")) from exc
        if path.exists() and not os.access(path, os.R_OK | os.W_OK):
            raise InputError(describe(where, "a file this user can write", "a read-only file",
                                      "Make it writable (chmod u+w), or open it read-only "
                                      "(ExperienceStore(path, read_only=True)) to read it."))
        if not os.access(folder, os.W_OK | os.X_OK):
            raise InputError(describe(where, "a folder this user can write (SQLite writes its journal, and "
                                      "tograsp the object crops, beside the database)", f"read-only folder {folder}",
                                      "Make the folder writable, choose another path, or open an existing file "
                                      "read-only (ExperienceStore(path, read_only=True))."))
        images = path.with_name(path.stem + "_images")
        if images.exists() and not (images.is_dir() and os.access(images, os.W_OK | os.X_OK)):
            raise InputError(describe(where, f"a writable crop folder {images}",
                                      "a file" if not images.is_dir() else "a read-only folder",
                                      "Make it a writable folder, or open the store read-only."))

    def _open(self) -> None:
        """Check the file in a read transaction; create, finish or upgrade it, when needed, under the write lock.

        A valid store is opened without waiting for writers elsewhere; only a file that must
        change takes ``BEGIN IMMEDIATE`` and is looked at again under it (another process may
        have created it meanwhile).
        """
        self._db.execute("BEGIN")
        try:
            action = self._inspect()
        finally:
            self._db.execute("ROLLBACK")
        if action == "ok":
            return
        self._db.execute("BEGIN IMMEDIATE")
        try:
            action = self._inspect()
            if action in ("create", "finish"):
                if action == "finish":
                    logger.warning("experience store %s: finishing a creation that was interrupted (tograsp's "
                                   "tables, some or all, empty, and no schema version)", self._where)
                    # all tograsp's and empty (looked at again under this lock): made again as this version makes
                    # them (an older tograsp's have older columns and constraints)
                    for table in sorted(self._user_tables()):
                        self._db.execute(f"DROP TABLE {table}")
                _create_schema(self._db)
                _write_version(self._db)
                if action == "create":
                    logger.info("created experience store %s (schema version %d)", self._where, SCHEMA_VERSION)
            elif action.startswith("upgrade from "):
                self._upgrade(int(action.removeprefix("upgrade from ")))
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        self._db.execute("COMMIT")

    def _user_tables(self) -> set[str]:
        rows = self._db.execute("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'")
        return {row[0] for row in rows}

    def _inspect(self) -> str:
        """What opening needs: 'ok', 'create', 'finish' (an interrupted creation) or 'upgrade from N'; or raise."""
        where = f"experience store {self._where}"
        tables = self._user_tables()
        if not tables:
            if self.read_only:
                raise FileFormatError(describe(where, "a tograsp experience database", "an empty database",
                                               "Open it for writing once to create the store."))
            return "create"
        version = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() \
            if "meta" in tables and self._columns("meta") == _TABLE_COLUMNS["meta"] else None
        if version is None:
            if self._interrupted_creation(tables):
                if self.read_only:
                    raise FileFormatError(describe(where, "a tograsp experience database",
                                                   "a store whose creation was interrupted",
                                                   "Open it for writing once: the creation is then finished."))
                return "finish"
            if tables <= set(_TABLES) and "experiences" in tables:
                raise FileFormatError(describe(
                    where, "a tograsp experience database (with its schema version)",
                    "tograsp's tables with rows but no schema version",
                    "tograsp writes the version before any experience, so another program changed this file; "
                    "restore it from a backup or give a new file name."))
            raise FileFormatError(describe(
                where, "a tograsp experience database (tables meta and experiences)",
                f"a SQLite file with tables {sorted(tables)}",
                "Give a new file name; tograsp does not write into other databases."))
        if version[0] not in (str(SCHEMA_VERSION), *_OLDER_VERSIONS):
            older = ", ".join(_OLDER_VERSIONS[:-1]) + f" or {_OLDER_VERSIONS[-1]}"
            raise FileFormatError(describe(where, f"schema version {SCHEMA_VERSION} (or {older}, upgraded on opening)",
                                           f"version {version[0]}", "Use a tograsp version that wrote it."))
        columns = _OLD_COLUMNS if version[0] in _OLDER_VERSIONS else _COLUMNS
        if "experiences" not in tables or self._columns("experiences") != columns:
            raise FileFormatError(describe(where, "a tograsp experience database (tables meta and experiences)",
                                           f"a SQLite file with tables {sorted(tables)}",
                                           "Give a new file name; tograsp does not write into other databases."))
        if version[0] in _OLDER_VERSIONS:
            if self.read_only:
                self._registry = "crops" in tables
                self._read_columns(columns)
                return "ok"
            return f"upgrade from {version[0]}"
        return "ok"

    def _columns(self, table: str) -> tuple[str, ...]:
        return tuple(row[1] for row in self._db.execute(f"PRAGMA table_info({table})"))

    def _read_columns(self, present: tuple[str, ...]) -> None:
        """Read the experiences from a table with the columns ``present`` (fewer: an older version, read-only).

        A column the table lacks is read as the value of an experience that did not record it
        (``shape_profile``: an empty blob).
        """
        self._sql = {c: c if c in present else f"x'' AS {c}" for c in _COLUMNS}
        self._select = ", ".join(self._sql[c] for c in _COLUMNS)

    def _interrupted_creation(self, tables: set[str]) -> bool:
        """Whether ``tables`` is what a killed creation leaves: tograsp's tables (some), exact columns (of this version
        or an older one), no rows."""
        if not tables <= set(_TABLES):
            return False
        for table in tables:
            if self._columns(table) not in (_TABLE_COLUMNS[table], _OLD_TABLE_COLUMNS[table]):
                return False
            if self._db.execute(f"SELECT 1 FROM {table} LIMIT 1").fetchone() is not None:
                return False
        return True

    def _upgrade(self, version: int) -> None:
        """Version ``version`` -> :data:`SCHEMA_VERSION` inside the opening transaction (see the module docstring)."""
        registered = 0
        if version == 1:  # add ``crops``, register the readable crop files
            self._db.execute(_TABLES["crops"])
            if self.images_dir is not None and self.images_dir.is_dir():
                ids = {row[0] for row in self._db.execute("SELECT experience_id FROM experiences")}
                for file in sorted(self.images_dir.glob("*.png")):
                    if file.stem in ids and _FILE_ID.fullmatch(file.stem) and _png_readable(file):
                        data = file.read_bytes()
                        self._db.execute("INSERT OR REPLACE INTO crops VALUES (?, ?, ?)",
                                         (file.stem, hashlib.sha256(data).hexdigest(), len(data)))
                        registered += 1
        if version < 3:
            # SQLite cannot change a CHECK constraint: the table is made again with the new one (and the columns
            # of this version: shape_profile empty), rowids kept
            columns = ", ".join(_OLD_COLUMNS)
            self._db.execute(_TABLES["experiences"].replace("IF NOT EXISTS experiences", "experiences_upgraded", 1))
            self._db.execute(f"INSERT INTO experiences_upgraded (rowid, {columns}) "
                             f"SELECT rowid, {columns} FROM experiences")
            self._db.execute("DROP TABLE experiences")
            self._db.execute("ALTER TABLE experiences_upgraded RENAME TO experiences")
        else:  # version 3: only the column is missing; added with its default, no row rewritten
            self._db.execute(f"ALTER TABLE experiences ADD COLUMN {_PROFILE_COLUMN}")
        for statement in _INDEXES:
            self._db.execute(statement)
        _write_version(self._db)
        logger.info("experience store %s upgraded from schema version %d to %d (%d crops registered)",
                    self._where, version, SCHEMA_VERSION, registered)

    # -- resource handling
    def close(self) -> None:
        """Close the database (and drop the embedding indexes)."""
        self._indexes.clear()
        self._db.close()

    def __enter__(self) -> ExperienceStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def images_dir(self) -> Path | None:
        """Folder of the object crops (None for an in-memory store)."""
        return None if self.path is None else self.path.with_name(self.path.stem + "_images")

    def _crop_file(self, experience_id: str) -> Path | None:
        if self.images_dir is None or not _FILE_ID.fullmatch(experience_id):
            return None
        return self.images_dir / f"{experience_id}.png"

    def _sqlite_problem(self, exc: sqlite3.Error, doing: str) -> InputError:
        text = str(exc)
        if "locked" in text or "busy" in text:
            expected = f"a database no other process keeps locked for more than {self.busy_timeout_s:g} s"
            fix = "Retry when the other writer is done, or raise busy_timeout_s."
        elif "readonly" in text or "read-only" in text or "unable to open" in text:
            expected = "a database file and folder this user can write"
            fix = "Make them writable, or open the store read-only to read it."
        else:
            expected = "a database SQLite can write"
            fix = "Check the free disk space and the file's permissions."
        return InputError(describe(f"experience store {self._where} ({doing})", expected, f"an error ({text})", fix))

    @contextlib.contextmanager
    def _write(self, doing: str) -> Iterator[None]:
        """One ``BEGIN IMMEDIATE`` transaction: committed when the block ends, rolled back when it raises."""
        if self.read_only:
            raise InputError(describe(f"experience store {self._where}", f"a store opened for writing to {doing}",
                                      "one opened read-only", "Open it without read_only=True."))
        try:
            self._db.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise self._sqlite_problem(exc, doing) from exc
        try:
            yield
            self._db.execute("COMMIT")
        except BaseException as exc:
            if self._db.in_transaction:
                self._db.execute("ROLLBACK")
            if isinstance(exc, sqlite3.OperationalError):
                raise self._sqlite_problem(exc, doing) from exc
            raise

    # -- writing
    def _prepare(self, experience: object,
                 object_crop: NDArray[np.uint8] | None) -> tuple[Experience, list, bytes | None]:
        """The experience, its column values and its crop as PNG bytes (checked before any transaction)."""
        if not isinstance(experience, Experience):
            raise InputError(describe("experience", "an Experience", type(experience).__name__))
        values = {name: getattr(experience, name) for name in _COLUMNS}
        for name in _VECTOR_COLUMNS:
            values[name] = _blob(values[name])
        png: bytes | None = None
        if object_crop is not None and self.images_dir is not None:
            if self._crop_file(experience.experience_id) is None:
                raise InputError(describe("experience_id", "letters, digits, '_', '-' or '.' (not first), at most "
                                          "128, to name the crop file", repr(experience.experience_id)))
            png = _encode_png(object_crop)
        return experience, [values[c] for c in _COLUMNS], png

    def _insert(self, prepared: tuple[Experience, list, bytes | None], written: list[Path],
                skip_existing: bool) -> int | None:
        """Insert one prepared experience inside the caller's write transaction; its row number, or None if skipped.

        The crop file is written (atomically) before the transaction commits and appended to ``written``,
        so that the caller removes it when the transaction does not commit.
        """
        experience, values, png = prepared
        if skip_existing and self._db.execute("SELECT 1 FROM experiences WHERE experience_id = ?",
                                              (experience.experience_id,)).fetchone() is not None:
            return None
        try:
            cursor = self._db.execute(f"INSERT INTO experiences ({', '.join(_COLUMNS)}) VALUES "
                                      f"({', '.join('?' * len(_COLUMNS))})", values)
        except sqlite3.IntegrityError as exc:
            raise InputError(describe("experience_id", "an ID not yet in the store",
                                      repr(experience.experience_id))) from exc
        if png is not None and self.images_dir is not None:
            self._db.execute("INSERT OR REPLACE INTO crops VALUES (?, ?, ?)",
                             (experience.experience_id, hashlib.sha256(png).hexdigest(), len(png)))
            try:
                written.append(_write_atomically(self.images_dir, f"{experience.experience_id}.png", png))
            except OSError as exc:
                raise InputError(describe("object crop", f"a PNG file written in {self.images_dir}",
                                          f"an error ({exc})",
                                          "Check the folder's free space and permissions.")) from exc
        rowid = cursor.lastrowid
        assert rowid is not None  # an INSERT always sets it
        return int(rowid)

    def _add_batch(self, batch: list[tuple[Experience, list, bytes | None]], skip_existing: bool,
                   doing: str) -> tuple[list[tuple[int, Experience]], list[str]]:
        """One transaction storing ``batch``: the (row number, experience) pairs added and the IDs skipped."""
        written: list[Path] = []
        added: list[tuple[int, Experience]] = []
        skipped: list[str] = []
        try:
            with self._write(doing):
                for prepared in batch:
                    rowid = self._insert(prepared, written, skip_existing)
                    if rowid is None:
                        skipped.append(prepared[0].experience_id)
                    else:
                        added.append((rowid, prepared[0]))
        except BaseException:
            for file in written:  # the transaction did not commit: its crops go too
                file.unlink(missing_ok=True)
            raise
        self._index_added(added)
        return added, skipped

    def add(self, experience: Experience, object_crop: NDArray[np.uint8] | None = None) -> str:
        """Store ``experience`` (and its object crop as PNG); returns its ID.

        The crop is written (atomically) before the row commits; if either fails, neither is kept.

        Raises
        ------
        InputError
            If an experience with the same ID exists, the crop is not an image, the crop
            cannot be written, or the store is read-only.
        """
        self._add_batch([self._prepare(experience, object_crop)], False, "add an experience")
        logger.info("stored experience %s (%s: %s)", experience.experience_id, experience.instruction,
                    experience.part_cue)
        return experience.experience_id

    def add_many(self, items: Iterable[Experience | tuple[Experience, NDArray[np.uint8] | None]], *,
                 skip_existing: bool = False, batch_size: int = 500) -> BulkAdd:
        """Store many experiences (each optionally with its object crop), ``batch_size`` per transaction.

        ``items`` is read lazily, one batch at a time. Each experience is stored whole (row and
        crop) or not at all; when a batch fails, it is rolled back and the batches before it stay.

        Parameters
        ----------
        items : iterable of Experience or (Experience, crop or None)
            What to store, in order.
        skip_existing : bool
            Leave out, instead of failing on, an experience whose ID the store (or an earlier item) has.
        batch_size : int
            Experiences per transaction (>= 1).

        Returns
        -------
        BulkAdd
            The IDs stored and skipped.

        Raises
        ------
        InputError
            As :meth:`add` (a duplicate ID only without ``skip_existing``), or when an item is not
            an Experience or an (Experience, crop) pair.
        """
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise InputError(describe("batch_size", "an integer >= 1", repr(batch_size)))
        added: list[str] = []
        skipped: list[str] = []
        batch: list[tuple[Experience, list, bytes | None]] = []

        def flush() -> None:
            done, left_out = self._add_batch(batch, skip_existing, "add experiences")
            added.extend(e.experience_id for _, e in done)
            skipped.extend(left_out)
            batch.clear()

        for item in items:
            if isinstance(item, tuple):
                if len(item) != 2:
                    raise InputError(describe("add_many item", "an Experience or an (Experience, crop) pair",
                                              f"a tuple of {len(item)}"))
                batch.append(self._prepare(item[0], item[1]))
            else:
                batch.append(self._prepare(item, None))
            if len(batch) >= batch_size:
                flush()
        if batch:
            flush()
        logger.info("stored %d experiences in %s%s", len(added), self._where,
                    f" ({len(skipped)} already there, skipped)" if skipped else "")
        return BulkAdd(tuple(added), tuple(skipped))

    def delete(self, experience_id: str) -> bool:
        """Remove one experience (and its crop); True when it existed.

        The row goes first (one transaction), the file after it: an interruption between
        them leaves an orphan file (see :meth:`repair`), never a row without its crop.
        """
        with self._write("delete an experience"):
            found = self._db.execute("SELECT rowid FROM experiences WHERE experience_id = ?",
                                     (experience_id,)).fetchone()
            cursor = self._db.execute("DELETE FROM experiences WHERE experience_id = ?", (experience_id,))
            if self._registry:
                self._db.execute("DELETE FROM crops WHERE experience_id = ?", (experience_id,))
        if found is not None:
            for index in self._indexes.values():
                index._remove([int(found[0])])
        file = self._crop_file(experience_id)
        if file is not None:
            file.unlink(missing_ok=True)
        return cursor.rowcount > 0

    # -- the embedding indexes
    def _index_added(self, added: list[tuple[int, Experience]]) -> None:
        """Append what this connection just committed to the indexes already built (dropping one that cannot follow)."""
        if not added or not self._indexes:
            return
        for key, index in list(self._indexes.items()):
            kind, embedder = key
            rows = [(rowid, e) for rowid, e in added if getattr(e, f"{kind}_embedder") == embedder]
            if rows and not index._append([r for r, _ in rows], [getattr(e, f"{kind}_embedding") for _, e in rows],
                                          [e.instruction for _, e in rows] if kind == "text" else None):
                del self._indexes[key]  # row numbers out of order (reused): built again when next asked for

    @contextlib.contextmanager
    def reading(self) -> Iterator[None]:
        """One read transaction: everything read inside sees the same committed state.

        Nested uses (and use inside a write) join the transaction already open. Writers in other
        processes wait (up to their busy timeout) for it to end, so keep it short.
        """
        if self._db.in_transaction:
            yield
            return
        self._db.execute("BEGIN")
        try:
            yield
        finally:
            if self._db.in_transaction:
                self._db.execute("ROLLBACK")

    def embedding_index(self, kind: str, embedder: str) -> EmbeddingIndex:
        """The embeddings of kind ``kind`` (``"text"`` or ``"image"``) made by ``embedder``, as one matrix.

        Built from the file on first use, kept in step with this object's writes, and built again
        after another connection changed the file (see the module docstring). The index is this
        store's: read it, do not change it; it holds rows only while the store is open.

        Raises
        ------
        InputError
            If ``kind`` is neither ``"text"`` nor ``"image"``.
        """
        kind = check_kind(kind)
        with self.reading():
            (version,) = self._db.execute("PRAGMA data_version").fetchone()
            if version != self._indexes_version:
                if self._indexes:
                    logger.info("experience store %s was changed by another connection; its embedding indexes "
                                "are built again", self._where)
                self._indexes.clear()
                self._indexes_version = int(version)
            index = self._indexes.get((kind, embedder))
            if index is None:
                index = self._indexes[(kind, embedder)] = self._build_index(kind, embedder)
        return index

    def _build_index(self, kind: str, embedder: str) -> EmbeddingIndex:
        """Read every ``kind`` embedding of ``embedder`` into a new index (inside the caller's read transaction).

        The rows are read once, in row-number order, grouped by embedding length; the most common
        length becomes the matrix's, the rows of other lengths are kept aside by the index.
        """
        column, name = f"{kind}_embedding", f"{kind}_embedder"
        text = kind == "text"
        cursor = self._db.execute(f"SELECT rowid, {column}{', instruction' if text else ''} FROM experiences "
                                  f"WHERE {name} = ? ORDER BY rowid", (embedder,))
        chunks: list[tuple[list[int], list[bytes], list[str] | None]] = []
        lengths: dict[int, int] = {}
        while rows := cursor.fetchmany(8192):
            blobs = [row[1] for row in rows]
            for blob in blobs:
                lengths[len(blob)] = lengths.get(len(blob), 0) + 1
            chunks.append(([row[0] for row in rows], blobs, [row[2] for row in rows] if text else None))
        bad = [n for n in lengths if n % 4]
        if bad:
            raise FileFormatError(describe(column, "float32 blobs", f"a blob of {bad[0]} bytes"))
        size = max(sorted(lengths), key=lambda n: lengths[n]) if lengths else 0
        dim = size // 4
        index = EmbeddingIndex(kind, embedder, dim, capacity=sum(lengths.values()))
        while chunks:
            rowids, blobs, instructions = chunks.pop(0)
            vectors: NDArray[np.float32] | list[NDArray[np.float32]]
            if all(len(b) == size for b in blobs):
                vectors = np.frombuffer(b"".join(blobs), "<f4").reshape(len(blobs), dim)
            else:
                vectors = [_vector(b, column) for b in blobs]
            appended = index._append(rowids, vectors, instructions)
            assert appended  # rows are read in row-number order
        logger.debug("built the %s embedding index of %s in %s: %d rows of %d", kind, embedder, self._where,
                     len(index), dim)
        return index

    # -- checking
    def _scan(self) -> tuple[StoreCheck, dict[str, Path]]:
        """The check, and the paths of the damaged crops and orphan files by their reported name."""
        ids = [row[0] for row in self._db.execute("SELECT experience_id FROM experiences")]
        recorded: dict[str, tuple[str, int] | None]
        if self._registry:
            recorded = {row[0]: (row[1], int(row[2])) for row in
                        self._db.execute("SELECT c.experience_id, c.sha256, c.size_bytes FROM crops c "
                                         "JOIN experiences e ON e.experience_id = c.experience_id")}
        else:  # version 1, read-only: the crop files of stored rows, verified by decoding
            recorded = {i: None for i in ids if (f := self._crop_file(i)) is not None and f.is_file()}
        missing: list[str] = []
        damaged: list[str] = []
        paths: dict[str, Path] = {}
        owned: set[str] = set()
        for experience_id, expected in sorted(recorded.items()):
            file = self._crop_file(experience_id)
            if file is None or not file.is_file():
                missing.append(experience_id)
                continue
            owned.add(file.name)
            if expected is None:
                intact = _png_readable(file)
            else:
                data = file.read_bytes()
                intact = len(data) == expected[1] and hashlib.sha256(data).hexdigest() == expected[0]
            if not intact:
                damaged.append(experience_id)
                paths[experience_id] = file
        orphans: list[str] = []
        if self.images_dir is not None and self.images_dir.is_dir():
            for file in sorted(self.images_dir.iterdir()):
                if file.name not in owned and (file.is_file() or file.is_symlink()):
                    orphans.append(file.name)
                    paths[file.name] = file
        report = StoreCheck(len(ids), len(recorded), tuple(missing), tuple(damaged), tuple(orphans))
        return report, paths

    def check(self) -> StoreCheck:
        """Compare the crops on disk with what the store recorded; changes nothing.

        Opened for writing, the check holds the write lock while it looks, so an add in
        another process is never half-seen; opened read-only, an add in progress elsewhere
        can show as an orphan file. A version 1 store opened read-only has no record of its
        crops: the crop files present are checked by decoding them, and a lost one cannot be
        told from one never given.
        """
        if self.read_only:
            self._db.execute("BEGIN")
            try:
                return self._scan()[0]
            finally:
                self._db.execute("ROLLBACK")
        with self._write("check"):
            report = self._scan()[0]
        return report

    def repair(self) -> StoreCheck:
        """Make the crops agree with the rows; returns what was found (and fixed).

        A row whose crop is missing or damaged is kept (its embeddings still serve
        retrieval) and loses the crop: :meth:`image_path` returns None for it. A damaged
        crop file and every orphan file are deleted. Nothing is changed when
        :meth:`check` is ``ok``.

        Raises
        ------
        InputError
            If the store was opened read-only.
        """
        with self._write("repair"):
            report, paths = self._scan()
            for experience_id in report.missing_crops + report.damaged_crops:
                self._db.execute("DELETE FROM crops WHERE experience_id = ?", (experience_id,))
                logger.warning("experience %s: its crop is %s; the experience is kept without it", experience_id,
                               "missing" if experience_id in report.missing_crops else "damaged")
            for name in report.damaged_crops + report.orphan_files:
                paths[name].unlink(missing_ok=True)
            if report.orphan_files:
                logger.warning("removed %d orphan file(s) from %s: %s", len(report.orphan_files), self.images_dir,
                               ", ".join(report.orphan_files))
        return report

    # -- reading
    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM experiences").fetchone()[0])

    def all(self) -> list[Experience]:
        """Every experience, oldest first."""
        rows = self._db.execute(f"SELECT {self._select} FROM experiences ORDER BY created_utc, rowid")
        return [self._experience(row) for row in rows]

    def iterate(self) -> Iterator[Experience]:
        """Every experience, oldest first, read one at a time (all from one read transaction).

        The transaction lasts until the iterator is exhausted or closed: do not write to this store
        meanwhile, and do not keep a half-read iterator (writers elsewhere wait for it).
        """
        with self.reading():
            cursor = self._db.execute(f"SELECT {self._select} FROM experiences ORDER BY created_utc, rowid")
            for row in cursor:
                yield self._experience(row)

    def rowids_of_role(self, role: str) -> NDArray[np.int64]:
        """The row numbers of the experiences whose ``part_role`` is ``role``, ascending.

        Part recall leaves out the object-only experiences (``"object"``) with it; an index on the
        column keeps it quick when they are few. Call it inside :meth:`reading` to read the same
        state as an index.
        """
        rows = self._db.execute("SELECT rowid FROM experiences WHERE part_role = ? ORDER BY rowid", (role,))
        return np.array([int(row[0]) for row in rows], np.int64)

    def fields(self, rowids: Sequence[int] | NDArray[np.int64], columns: Sequence[str]) -> dict[int, tuple]:
        """Some columns of the rows with these SQLite row numbers (see :attr:`EmbeddingIndex.rowids`).

        Returns ``{row number: (value per column)}`` for the rows that exist; embeddings and
        ``shape_profile`` come as float32 arrays (an empty one for a profile not measured), other
        columns as stored. Call it inside :meth:`reading` to read the same state as an index.

        Raises
        ------
        InputError
            If a column is not one of the experience table's.
        """
        unknown = [c for c in columns if c not in _COLUMNS]
        if unknown or not columns:
            raise InputError(describe("columns", f"some of {list(_COLUMNS)}", list(columns)))
        wanted = [int(r) for r in rowids]
        vectors = [i for i, c in enumerate(columns) if c in _VECTOR_COLUMNS]
        out: dict[int, tuple] = {}
        for start in range(0, len(wanted), _IN_CHUNK):
            chunk = wanted[start: start + _IN_CHUNK]
            rows = self._db.execute(f"SELECT rowid, {', '.join(self._sql[c] for c in columns)} FROM experiences "
                                    f"WHERE rowid IN ({', '.join('?' * len(chunk))})", chunk)
            for row in rows:
                values = list(row[1:])
                for i in vectors:
                    values[i] = _vector(values[i], columns[i])
                out[int(row[0])] = tuple(values)
        return out

    def experience_at(self, rowid: int) -> Experience:
        """The experience in the row with this SQLite row number.

        Raises
        ------
        InputError
            If there is no such row.
        """
        row = self._db.execute(f"SELECT {self._select} FROM experiences WHERE rowid = ?",
                               (int(rowid),)).fetchone()
        if row is None:
            raise InputError(describe("rowid", "the row number of a stored experience", rowid,
                                      "Take it from the store's embedding index."))
        return self._experience(row)

    def crop_recorded(self, experience_id: str) -> bool:
        """Whether the store recorded a crop for this experience (present on disk or not)."""
        if not self._registry:  # version 1 read-only: the files are the only record
            return self.image_path(experience_id) is not None
        return self._db.execute("SELECT 1 FROM crops WHERE experience_id = ?", (experience_id,)).fetchone() is not None

    def read_crop(self, experience_id: str) -> bytes | None:
        """The stored object crop's PNG bytes, when it is recorded, present and intact (None otherwise).

        A crop that differs from what was written (or, in a version 1 store read-only, cannot be
        decoded) is reported with a warning and not returned.
        """
        path = self.image_path(experience_id)
        if path is None:
            return None
        data = path.read_bytes()
        if self._registry:
            recorded = self._db.execute("SELECT sha256, size_bytes FROM crops WHERE experience_id = ?",
                                        (experience_id,)).fetchone()
            intact = recorded is not None and len(data) == int(recorded[1]) \
                and hashlib.sha256(data).hexdigest() == recorded[0]
        else:
            intact = _png_readable(path)
        if not intact:
            logger.warning("experience %s: its crop %s is damaged (`tograsp memory check`)", experience_id, path)
            return None
        return data

    def get(self, experience_id: str) -> Experience:
        """One experience by ID.

        Raises
        ------
        InputError
            If there is none with that ID.
        """
        row = self._db.execute(f"SELECT {self._select} FROM experiences WHERE experience_id = ?",
                               (experience_id,)).fetchone()
        if row is None:
            raise InputError(describe("experience_id", f"one of the {len(self)} stored IDs", repr(experience_id),
                                      "`tograsp memory list` shows them."))
        return self._experience(row)

    def image_path(self, experience_id: str) -> Path | None:
        """Path of the stored object crop, if there is one (recorded by the store and present on disk)."""
        path = self._crop_file(experience_id)
        if path is None:
            return None
        if self._registry and self._db.execute("SELECT 1 FROM crops WHERE experience_id = ?",
                                               (experience_id,)).fetchone() is None:
            return None
        return path if path.is_file() else None

    def _experience(self, row: tuple) -> Experience:
        data = dict(zip(_COLUMNS, row, strict=True))
        for name in _VECTOR_COLUMNS:
            data[name] = _vector(data[name], name)
        return Experience(**data)
