"""The experience store on PostgreSQL (psycopg 3): one database shared by a fleet of robots.

:class:`PostgresExperienceStore` has the public methods and the semantics of the SQLite
:class:`~tograsp.memory.store.ExperienceStore` (add, add_many, delete, get, all, iterate,
reading, embedding_index, fields, experience_at, read_crop, image_path, check, repair), so that
retrieval, import and export and the command line work on either. ``--db postgresql://user@host/db``
selects it (:func:`tograsp.backends.open_experience_store`); ``pip install 'tograsp[postgres]'``
installs the driver.

Layout
------
The tables live in the connection's current schema (``public`` unless the URL sets
``options=-csearch_path=<schema>``): ``meta`` (the schema version), ``experiences`` (one row per
experience, with an identity column ``rowid`` that plays SQLite's row number), ``crops`` (the
object crops) and ``deletions`` (the row numbers deleted, in commit order). Embeddings are
little-endian float32 ``bytea`` with their embedder's name, as in SQLite, and so is the shape
profile (empty when not measured); nothing is pickled.

**The crops are stored in the database** (``bytea``, with their size and SHA-256), not as files:
a fleet has no shared folder, and a crop must reach every robot that recalls its experience.
Row and crop are written in one transaction, so neither is ever kept without the other.
:meth:`~PostgresExperienceStore.image_path` keeps the same API as SQLite's by writing the
(verified) crop into a local cache folder, :attr:`~PostgresExperienceStore.images_dir`.

Text columns are PostgreSQL ``text``, which cannot hold U+0000; strings are stored through a
reversible escape (U+E000 is the escape character, see :func:`_encode_text`), so every string an
:class:`~tograsp.memory.experience.Experience` may hold round-trips exactly, and the database
must use the UTF8 encoding. ``created_utc`` and ``experience_id`` use the ``"C"`` collation, so
rows are ordered as SQLite orders them (by code point), whatever the database's locale.

Durability and concurrency
--------------------------
* Every change is one transaction that first takes a transaction-level advisory lock of the
  store (``pg_advisory_xact_lock``), waiting up to ``busy_timeout_s``: writers from any number
  of processes and machines queue, as SQLite's ``BEGIN IMMEDIATE`` makes them, and an
  interrupted write (a killed process, a lost connection) is rolled back by the server: an
  experience is never half stored, lost once committed, or stored twice (``experience_id`` is
  the primary key).
* A new store is created in one transaction, under the same lock: schema and version row
  together. Processes creating the same store at once all succeed: the first creates it, the
  others wait for it, find it made and check it. The database itself must exist (tograsp creates
  tables, not databases).
* A schema of another version, a schema with tables tograsp did not make and tograsp's tables
  without a version row are refused and left as they were.
* An older version is upgraded in one transaction when a role that owns the tables opens it
  for writing (read as it is otherwise, every experience without a shape profile): version 1's
  ``part_role`` gets ``'object'``; versions 1 and 2 get the ``shape_profile`` column, every
  stored experience with an empty profile (``ADD COLUMN`` with a constant default rewrites no
  row).

Embedding index and other processes
-----------------------------------
* :meth:`~PostgresExperienceStore.embedding_index` gives the same
  :class:`~tograsp.memory.index.EmbeddingIndex` as SQLite's: built on first use and kept in step
  with this object's own writes.
* Changes by other processes are found by a change counter read in the same snapshot as the
  index (one cheap query before each recall: the highest row number and the highest deletion
  number). Because writers hold the lock from their first row to their commit, row numbers
  become visible in increasing order, so the index is brought up to date *incrementally*: the
  rows deleted since it was synchronised are removed, the rows numbered above its highest are
  appended. Nothing is rebuilt, however many robots write.
* Every write also sends a ``NOTIFY`` on the store's channel (:attr:`~PostgresExperienceStore.channel`),
  and every store ``LISTEN``\\ s on it: :meth:`~PostgresExperienceStore.pending_changes` says
  without blocking whether other processes wrote, and :meth:`~PostgresExperienceStore.wait_for_change`
  blocks until one does (for a service that wants to refresh ahead of its next recall).
  Notifications are delivered asynchronously, a moment after the commit, so the index is not
  trusted to them: the counter decides, and the notifications only wake and inform.
* :meth:`~PostgresExperienceStore.reading` holds one ``REPEATABLE READ`` read-only transaction:
  the index and the rows read inside come from the same committed state. Writers elsewhere do
  not wait for it.

Errors
------
A URL that is not ``postgresql://[user[:password]@]host[:port]/dbname``, a server that cannot be
reached, a refused login, a missing database and a role that may not write raise
:class:`~tograsp.core.errors.InputError` naming the cause and the fix; a missing driver raises
:class:`~tograsp.core.errors.BackendUnavailableError` with ``pip install 'tograsp[postgres]'``.
Passwords are never written into messages or logs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import logging
import math
import os
import re
import select
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar, cast
from urllib.parse import urlsplit, urlunsplit

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import BackendUnavailableError, FileFormatError, InputError, describe
from tograsp.memory.experience import Experience
from tograsp.memory.index import EmbeddingIndex, check_kind
from tograsp.memory.store import (
    _COLUMNS,
    _FILE_ID,
    _OLD_COLUMNS,
    _VECTOR_COLUMNS,
    BulkAdd,
    StoreCheck,
    _blob,
    _encode_png,
    _vector,
    _write_atomically,
)

if TYPE_CHECKING:
    import psycopg

__all__ = ["PG_SCHEMA_VERSION", "INSTALL_HINT", "URL_SCHEMES", "PostgresStoreConfig", "PostgresExperienceStore",
           "is_postgres_url"]

logger = logging.getLogger(__name__)

#: Version of the PostgreSQL layout; a store refuses schemas of other versions (versions 1 and 2 are upgraded:
#: version 1's ``part_role`` allowed only 'grasp' and 'avoid', version 2 added 'object', object-only corrections;
#: version 3 added ``shape_profile``).
PG_SCHEMA_VERSION = 3
#: The older versions a store opens (read-only as they are; for writing, by the tables' owner, upgraded first).
_OLDER_VERSIONS = ("1", "2")
#: How to install the driver.
INSTALL_HINT = "pip install 'tograsp[postgres]' (psycopg[binary]>=3.1)"
#: URL schemes that name a PostgreSQL store.
URL_SCHEMES = ("postgresql", "postgres")

_URL_SHAPE = "a URL postgresql://[user[:password]@]host[:port]/dbname"

#: The definition of the column version 3 added (in the table, and in the upgrade from version 2).
_PROFILE_COLUMN = "shape_profile BYTEA NOT NULL DEFAULT ''::bytea"
#: The tables, one ``CREATE`` statement each, executed in order inside the creating transaction.
_TABLES = {
    "meta": 'CREATE TABLE meta (key TEXT COLLATE "C" PRIMARY KEY, value TEXT NOT NULL)',
    "experiences": """CREATE TABLE experiences (
    rowid BIGINT GENERATED ALWAYS AS IDENTITY UNIQUE,
    experience_id TEXT COLLATE "C" PRIMARY KEY,
    created_utc TEXT COLLATE "C" NOT NULL,
    source TEXT NOT NULL,
    instruction TEXT NOT NULL,
    action TEXT NOT NULL,
    target_object TEXT NOT NULL,
    part_cue TEXT NOT NULL,
    part_role TEXT NOT NULL CONSTRAINT experiences_part_role_check
        CHECK (part_role IN ('grasp', 'avoid', 'object')),
    object_shape TEXT NOT NULL CHECK (object_shape IN ('elongated', 'upright')),
    elongation DOUBLE PRECISION NOT NULL,
    reasoning TEXT NOT NULL,
    text_embedder TEXT NOT NULL,
    text_embedding BYTEA NOT NULL,
    image_embedder TEXT NOT NULL,
    image_embedding BYTEA NOT NULL,
    """ + _PROFILE_COLUMN + """
)""",
    "crops": """CREATE TABLE crops (
    experience_id TEXT COLLATE "C" PRIMARY KEY REFERENCES experiences (experience_id) ON DELETE CASCADE,
    sha256 TEXT NOT NULL,
    size_bytes BIGINT NOT NULL,
    png BYTEA NOT NULL
)""",
    "deletions": """CREATE TABLE deletions (
    generation BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    rowid BIGINT NOT NULL
)""",
}
#: Object-only experiences are few and part recall leaves them out: found through this index.
_BY_ROLE = "CREATE INDEX IF NOT EXISTS experiences_by_role ON experiences (part_role, rowid)"
#: Version 1 -> 2: ``part_role`` may also be 'object' (PostgreSQL names a column's CHECK table_column_check).
_UPGRADE_FROM_1 = (
    "ALTER TABLE experiences DROP CONSTRAINT IF EXISTS experiences_part_role_check",
    "ALTER TABLE experiences ADD CONSTRAINT experiences_part_role_check CHECK (part_role IN ('grasp', 'avoid', "
    "'object'))",
    _BY_ROLE,
    "UPDATE meta SET value = '2' WHERE key = 'schema_version'",
)
#: Version 2 -> 3: the shape profile, empty for every stored experience (a constant default: no row is rewritten).
_UPGRADE_FROM_2 = (
    f"ALTER TABLE experiences ADD COLUMN {_PROFILE_COLUMN}",
    "UPDATE meta SET value = '3' WHERE key = 'schema_version'",
)
#: The upgrade from each older version to the next; a store is taken through them in order.
_UPGRADES = {1: _UPGRADE_FROM_1, 2: _UPGRADE_FROM_2}
_INDEXES = (
    "CREATE INDEX experiences_by_action ON experiences (action)",
    "CREATE INDEX experiences_by_time ON experiences (created_utc, rowid)",
    "CREATE INDEX experiences_by_text_embedder ON experiences (text_embedder, rowid)",
    "CREATE INDEX experiences_by_image_embedder ON experiences (image_embedder, rowid)",
    _BY_ROLE,
)
_TABLE_COLUMNS = {"meta": ("key", "value"), "experiences": ("rowid", *_COLUMNS),
                  "crops": ("experience_id", "sha256", "size_bytes", "png"), "deletions": ("generation", "rowid")}
#: The columns of the tables of versions 1 and 2 (no ``shape_profile``).
_OLD_TABLE_COLUMNS = {**_TABLE_COLUMNS, "experiences": ("rowid", *_OLD_COLUMNS)}
#: The string columns of ``experiences`` (escaped on the way in, unescaped on the way out).
_TEXT = frozenset(c for c in _COLUMNS if c not in _VECTOR_COLUMNS and c != "elongation")
_SELECT = ", ".join(_COLUMNS)

#: The escape character of text columns (a private-use character; see :func:`_encode_text`).
_ESCAPE = "\ue000"
_ESCAPED = re.compile(f"{_ESCAPE}(.)", re.DOTALL)


def is_postgres_url(db: object) -> bool:
    """Whether ``db`` names a PostgreSQL store (a ``postgresql://`` or ``postgres://`` URL)."""
    return isinstance(db, str) and db.split("://", 1)[0].lower() in URL_SCHEMES and "://" in db


def _encode_text(value: str) -> str:
    """``value`` as PostgreSQL ``text`` can hold it: U+0000 -> U+E000 '0', U+E000 -> U+E000 U+E000.

    The identity for every string without U+0000 and U+E000; injective, so equality and lookups
    work on the encoded form. :func:`_decode_text` undoes it.
    """
    if "\x00" not in value and _ESCAPE not in value:
        return value
    return value.replace(_ESCAPE, _ESCAPE * 2).replace("\x00", _ESCAPE + "0")


def _decode_text(value: str) -> str:
    """Undo :func:`_encode_text`."""
    if _ESCAPE not in value:
        return value
    return _ESCAPED.sub(lambda m: _ESCAPE if m.group(1) == _ESCAPE else "\x00", value)


def _redacted(url: str) -> str:
    """``url`` with its password (if any) replaced by ``***``, for messages and logs."""
    try:
        parts = urlsplit(url)
    except ValueError:
        return "<a URL that cannot be parsed>"
    if parts.password is None:
        return url
    user = parts.username or ""
    host = parts.netloc.rsplit("@", 1)[1]
    return urlunsplit(parts._replace(netloc=f"{user}:***@{host}"))


def _import_psycopg(where: str) -> Any:
    try:
        import psycopg
    except ImportError as exc:
        raise BackendUnavailableError(describe(where, "the PostgreSQL driver psycopg 3 installed",
                                               f"an import error ({exc})", INSTALL_HINT)) from exc
    return psycopg


_Method = TypeVar("_Method", bound=Callable[..., Any])


def _translated(doing: str) -> Callable[[_Method], _Method]:
    """Turn the psycopg errors of a store method (a lost connection, a server error) into InputError."""
    def wrap(method: _Method) -> _Method:
        @functools.wraps(method)
        def call(self: PostgresExperienceStore, *args: Any, **kwargs: Any) -> Any:
            try:
                return method(self, *args, **kwargs)
            except self._psycopg.Error as exc:
                raise self._problem(exc, doing) from exc

        return cast(_Method, call)

    return wrap


def _lock_key(schema: str) -> int:
    """The advisory lock of a store: a signed 64-bit number from the schema's name."""
    digest = hashlib.sha256(f"tograsp experience store:{schema}".encode()).digest()
    return int.from_bytes(digest[:8], "big", signed=True)


@dataclasses.dataclass(frozen=True)
class PostgresStoreConfig:
    """Settings of a :class:`PostgresExperienceStore`.

    Attributes
    ----------
    url : str
        ``postgresql://[user[:password]@]host[:port]/dbname`` (``postgres://`` too), with
        optional libpq parameters (``?sslmode=require``, ``?options=-csearch_path%3Dfleet`` for a
        schema of its own). A password may also come from ``PGPASSWORD`` or ``~/.pgpass``.
    read_only : bool
        Open for reading only: the session is read-only on the server as well, and
        add, add_many, delete and repair raise InputError.
    busy_timeout_s : float
        How long a write waits for another process's write to finish before giving up (> 0).
    connect_timeout_s : float
        How long connecting may take before the server counts as unreachable (> 0; libpq
        rounds it up to whole seconds, at least 2).
    crop_cache : str or None
        Local folder where :meth:`PostgresExperienceStore.image_path` writes crops; None: a
        folder per store under ``$XDG_CACHE_HOME/tograsp/postgres`` (``~/.cache`` by default).
    """

    url: str
    read_only: bool = False
    busy_timeout_s: float = 10.0
    connect_timeout_s: float = 10.0
    crop_cache: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.url, str) or not is_postgres_url(self.url):
            raise InputError(describe("PostgreSQL store URL", _URL_SHAPE,
                                      repr(_redacted(self.url) if isinstance(self.url, str) else self.url),
                                      "A SQLite store is a file path; a PostgreSQL store a postgresql:// URL."))
        for name in ("busy_timeout_s", "connect_timeout_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 \
                    or not math.isfinite(value):
                raise InputError(describe(name, "a time > 0 in seconds", value))
        if self.crop_cache is not None and not isinstance(self.crop_cache, (str, os.PathLike)):
            raise InputError(describe("crop_cache", "a folder path or None", repr(self.crop_cache)))


class PostgresExperienceStore:
    """Experiences in a PostgreSQL database (see the module docstring).

    Parameters
    ----------
    url : str
        ``postgresql://[user[:password]@]host[:port]/dbname`` (see :class:`PostgresStoreConfig`).
    read_only : bool
        Open an existing store for reading only.
    busy_timeout_s : float
        How long a write waits for another writer (> 0).
    connect_timeout_s : float
        How long connecting may take (> 0).
    crop_cache : str or Path, optional
        Local folder of the crops that :meth:`image_path` hands out.

    Raises
    ------
    BackendUnavailableError
        When psycopg is not installed (the message gives the pip command).
    FileFormatError
        When the schema holds tables that are not a tograsp store of this version (left as it was).
    InputError
        For a bad URL, an unreachable server, a refused login, a missing database or schema, a
        database not in UTF8, or a role that may not create or write the store (and ``read_only``
        is not set).
    """

    def __init__(self, url: str, *, read_only: bool = False, busy_timeout_s: float = 10.0,
                 connect_timeout_s: float = 10.0, crop_cache: str | Path | None = None) -> None:
        config = PostgresStoreConfig(url, bool(read_only), busy_timeout_s, connect_timeout_s,
                                     None if crop_cache is None else str(crop_cache))
        self._open_from(config)

    @classmethod
    def from_config(cls, config: PostgresStoreConfig) -> PostgresExperienceStore:
        """Open the store that ``config`` describes."""
        if not isinstance(config, PostgresStoreConfig):
            raise InputError(describe("config", "a PostgresStoreConfig", type(config).__name__))
        store = cls.__new__(cls)
        store._open_from(config)
        return store

    # -- opening
    def _open_from(self, config: PostgresStoreConfig) -> None:
        self.config = config
        self.read_only = config.read_only
        self.busy_timeout_s = float(config.busy_timeout_s)
        self.url = _redacted(config.url)
        self._where = self.url
        self._indexes: dict[tuple[str, str], EmbeddingIndex] = {}
        self._synced: tuple[int, int] | None = None  # (highest row number, highest deletion) the indexes hold
        self._notices: deque[tuple[int, str]] = deque(maxlen=256)  # (backend pid, payload), the latest
        self._notified = 0  # other processes' writes notified since pending_changes() last answered
        self._cache: Path | None = Path(config.crop_cache) if config.crop_cache is not None else None
        self._read_columns(_COLUMNS)
        self._psycopg = _import_psycopg(f"experience store {self._where}")
        params = self._parameters(config.url)
        self._db = self._connect(params)
        try:
            self._session()
            self._open()
            self._db.add_notify_handler(self._on_notify)
            self._db.execute(f"LISTEN {self.channel}")
        except BaseException as exc:
            self._db.close()
            if isinstance(exc, self._psycopg.Error):  # e.g. the connection dropped while opening
                raise self._problem(exc, "open the store") from exc
            raise

    def _parameters(self, url: str) -> dict[str, Any]:
        """The libpq parameters of ``url``, checked (InputError naming what is wrong)."""
        from psycopg.conninfo import conninfo_to_dict

        where = f"experience store {self._where}"
        try:
            params = conninfo_to_dict(url)
        except self._psycopg.Error as exc:
            raise InputError(describe(where, _URL_SHAPE, f"a URL libpq cannot read ({str(exc).strip()})")) from None
        if not params.get("dbname"):
            raise InputError(describe(where, _URL_SHAPE, "no database name",
                                      "Name the database after the host: postgresql://user@host/dbname."))
        for port in str(params.get("port", "5432")).split(","):
            if port and (not port.isdigit() or not 0 < int(port) < 65536):
                raise InputError(describe(where, "a port number 1-65535 after the host", repr(port)))
        params["connect_timeout"] = max(2, math.ceil(self.config.connect_timeout_s))
        params.setdefault("application_name", "tograsp")
        if self.read_only:
            params["options"] = f"{params.get('options') or ''} -c default_transaction_read_only=on".strip()
        return params

    def _connect(self, params: dict[str, Any]) -> psycopg.Connection[tuple[Any, ...]]:
        psycopg = self._psycopg
        try:
            return psycopg.connect(autocommit=True, client_encoding="utf8", **params)
        except psycopg.OperationalError as exc:
            raise self._connection_problem(exc, params) from None
        except psycopg.Error as exc:  # e.g. an unknown parameter after '?'
            raise InputError(describe(f"experience store {self._where}", _URL_SHAPE,
                                      f"a URL libpq refuses ({str(exc).strip()})")) from None

    def _connection_problem(self, exc: Exception, params: dict[str, Any]) -> InputError:
        text = str(exc).strip()
        first = text.splitlines()[0] if text else type(exc).__name__
        where = f"experience store {self._where}"
        host = params.get("host", "the local socket")
        port = params.get("port", "5432")
        user = params.get("user", "the current user")
        db = params.get("dbname")
        lowered = text.lower()
        if "password authentication failed" in lowered or "no password supplied" in lowered \
                or "pg_hba.conf" in lowered or ("role" in lowered and "does not exist" in lowered) \
                or "authentication failed" in lowered:
            return InputError(describe(where, f"a login the server accepts for role {user!r}",
                                       f"a refusal ({first})",
                                       "Check the user and password in the URL (or PGPASSWORD / ~/.pgpass) and "
                                       "the server's pg_hba.conf."))
        if "database" in lowered and "does not exist" in lowered:
            return InputError(describe(where, f"an existing database {db!r}", f"none on the server ({first})",
                                       f"Create it (createdb -h {host} -p {port} -U {user} {db}); tograsp creates "
                                       "its tables, not the database."))
        return InputError(describe(where, f"a PostgreSQL server answering at {host} port {port}",
                                   f"no connection ({first})",
                                   f"Start the server or correct the host and port (pg_isready -h {host} -p {port} "
                                   "tells whether it answers); a firewall may also be in the way."))

    def _session(self) -> None:
        """Check the session: UTF8 database, an existing schema; note the schema, lock and channel."""
        where = f"experience store {self._where}"
        encoding, schema = self._one("SELECT current_setting('server_encoding'), current_schema()")
        if encoding.upper() not in ("UTF8", "UTF-8"):
            raise InputError(describe(where, "a database in the UTF8 encoding", f"encoding {encoding}",
                                      "Create the database with ENCODING 'UTF8' (createdb -E UTF8 -T template0)."))
        if schema is None:
            (path,) = self._one("SHOW search_path")
            raise InputError(describe(where, "a search_path naming an existing schema", repr(path),
                                      "Create the schema (CREATE SCHEMA ...) or fix options=-csearch_path in the URL."))
        self.schema = str(schema)
        self._lock = _lock_key(self.schema)
        self.channel = "tograsp_" + hashlib.sha256(self.schema.encode()).hexdigest()[:16]
        info = self._db.info
        self._address = (str(info.host), str(info.port), str(info.dbname), self.schema)

    def _open(self) -> None:
        """Check the schema in a read transaction; create it, when needed, under the store's lock."""
        with self._transaction("open the store", write=False):
            action = self._inspect()
        if action == "ok":
            return
        with self._transaction("create the store", write=True):
            action = self._inspect()
            if action == "create":
                self._require_create_privilege()
                for statement in (*_TABLES.values(), *_INDEXES):
                    self._db.execute(statement)
                _write_version(self._db)
                logger.info("created experience store %s (schema %s, version %d)", self._where, self.schema,
                            PG_SCHEMA_VERSION)
            elif action.startswith("upgrade from "):
                version = int(action.removeprefix("upgrade from "))
                self._require_owner(f"upgrade the store from schema version {version}")
                for step in range(version, PG_SCHEMA_VERSION):
                    for statement in _UPGRADES[step]:
                        self._db.execute(statement)
                logger.info("experience store %s (schema %s) upgraded from schema version %d to %d", self._where,
                            self.schema, version, PG_SCHEMA_VERSION)

    def _read_columns(self, present: tuple[str, ...]) -> None:
        """Read the experiences from a table with the columns ``present`` (fewer: an older version, read-only).

        A column the table lacks is read as the value of an experience that did not record it
        (``shape_profile``: an empty ``bytea``).
        """
        self._sql = {c: c if c in present else f"''::bytea AS {c}" for c in _COLUMNS}
        self._select = ", ".join(self._sql[c] for c in _COLUMNS)

    def _one(self, sql: str, params: Sequence[Any] | None = None) -> tuple[Any, ...]:
        """The one row that ``sql`` returns (an aggregate, a RETURNING of a row just written)."""
        row = self._db.execute(sql, params).fetchone()
        assert row is not None, sql
        return row

    def _layout(self) -> dict[str, tuple[str, ...]]:
        """The tables (and views) of the current schema with their columns in order, in one query."""
        rows = self._db.execute(
            "SELECT c.relname, array_remove(array_agg(a.attname::text ORDER BY a.attnum), NULL) FROM pg_class c "
            "JOIN pg_namespace n ON n.oid = c.relnamespace LEFT JOIN pg_attribute a ON a.attrelid = c.oid "
            "AND a.attnum > 0 AND NOT a.attisdropped WHERE n.nspname = current_schema() "
            "AND c.relkind IN ('r', 'p', 'v', 'm', 'f') GROUP BY c.relname")
        return {row[0]: tuple(row[1]) for row in rows}

    def _inspect(self) -> str:
        """What opening needs: 'ok', 'create' or 'upgrade from N'; or raise (changing nothing)."""
        where = f"experience store {self._where} (schema {self.schema})"
        layout = self._layout()
        tables = set(layout)
        if not tables:
            if self.read_only:
                raise FileFormatError(describe(where, "a tograsp experience store", "an empty schema",
                                               "Open it for writing once to create the store."))
            return "create"
        foreign = sorted(tables - set(_TABLES))
        if foreign:
            raise FileFormatError(describe(
                where, "a tograsp experience store (tables meta, experiences, crops and deletions)",
                f"a schema with tables {sorted(tables)}",
                "Give a database (or a schema, options=-csearch_path=...) of its own; tograsp does not write into "
                "other programs' tables."))
        version = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() \
            if layout.get("meta") == _TABLE_COLUMNS["meta"] else None
        if version is None:
            rows = "experiences" in tables and self._db.execute("SELECT 1 FROM experiences LIMIT 1").fetchone()
            raise FileFormatError(describe(
                where, "a tograsp experience store (with its schema version)",
                f"tograsp's tables {'with rows' if rows else '(empty)'} but no schema version",
                "tograsp writes the version in the transaction that creates the tables, so another program "
                "changed them; restore the database from a backup or give a new one."))
        if version[0] not in (str(PG_SCHEMA_VERSION), *_OLDER_VERSIONS):
            older = ", ".join(_OLDER_VERSIONS[:-1]) + f" or {_OLDER_VERSIONS[-1]}"
            raise FileFormatError(describe(where, f"schema version {PG_SCHEMA_VERSION} (or {older}, upgraded on "
                                           "opening)", f"version {version[0]}", "Use a tograsp version that wrote it."))
        columns = _OLD_TABLE_COLUMNS if version[0] in _OLDER_VERSIONS else _TABLE_COLUMNS
        wrong = [t for t in _TABLES if layout.get(t) != columns[t]]
        if wrong:
            raise FileFormatError(describe(where, "tograsp's tables with their columns",
                                           f"tables {wrong} missing or changed",
                                           "Restore the database from a backup or give a new one."))
        if not self.read_only:
            self._require_write_privilege()
            if version[0] in _OLDER_VERSIONS:
                return f"upgrade from {version[0]}"
        elif version[0] in _OLDER_VERSIONS:
            self._read_columns(columns["experiences"][1:])
        return "ok"

    def _require_create_privilege(self) -> None:
        (allowed,) = self._one("SELECT has_schema_privilege(current_schema(), 'CREATE')")
        if not allowed:
            raise InputError(describe(
                f"experience store {self._where}", f"a role that may create tables in schema {self.schema}",
                f"role {self._db.info.user!r} without that privilege",
                f"Have the owner grant it (GRANT CREATE ON SCHEMA {self.schema} TO {self._db.info.user}) or open "
                "the store once as a role that has it."))

    def _require_owner(self, doing: str) -> None:
        (owner,) = self._one("SELECT pg_has_role(current_user, c.relowner, 'USAGE') AND "
                             "has_table_privilege(quote_ident(current_schema()) || '.meta', 'UPDATE') FROM pg_class c "
                             "WHERE c.oid = (quote_ident(current_schema()) || '.experiences')::regclass")
        if not owner:
            raise InputError(describe(
                f"experience store {self._where}", f"a role that owns the table experiences, to {doing}",
                f"role {self._db.info.user!r}, which does not",
                "Open the store once as its owner (the upgrade is one transaction), or read it read-only "
                "(PostgresExperienceStore(url, read_only=True))."))

    def _require_write_privilege(self) -> None:
        checks = " AND ".join(f"has_table_privilege(quote_ident(current_schema()) || '.{t}', '{p}')"
                              for t, p in (("experiences", "INSERT"), ("experiences", "DELETE"),
                                           ("crops", "INSERT"), ("crops", "DELETE"), ("deletions", "INSERT")))
        (allowed,) = self._one(f"SELECT {checks}")
        if not allowed:
            raise InputError(describe(
                f"experience store {self._where}", "a role that may write the store's tables",
                f"role {self._db.info.user!r} with read access only",
                "Grant it INSERT and DELETE on experiences, crops and deletions, or open the store read-only "
                "(PostgresExperienceStore(url, read_only=True)) to read it."))

    # -- resource handling
    def close(self) -> None:
        """Close the connection (and drop the embedding indexes)."""
        self._indexes.clear()
        self._db.close()

    def __enter__(self) -> PostgresExperienceStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"PostgresExperienceStore({self.url!r}, schema={self.schema!r})"

    @property
    def images_dir(self) -> Path:
        """Local folder of the crops that :meth:`image_path` hands out (a cache: the database holds the crops)."""
        if self._cache is None:
            base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
            key = hashlib.sha256("\x00".join(self._address).encode()).hexdigest()[:16]
            self._cache = base / "tograsp" / "postgres" / key
        return self._cache

    # -- transactions
    def _problem(self, exc: Exception, doing: str) -> InputError:
        """InputError for a psycopg error met while ``doing``."""
        errors = self._psycopg.errors
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if isinstance(exc, errors.LockNotAvailable):
            expected = f"a database no other process keeps locked for more than {self.busy_timeout_s:g} s"
            fix = "Retry when the other writer is done, or raise busy_timeout_s."
        elif isinstance(exc, (errors.InsufficientPrivilege, errors.ReadOnlySqlTransaction)):
            expected = "a role and session that may write the store"
            fix = "Grant the role INSERT and DELETE on the store's tables, or open the store read-only to read it."
        elif isinstance(exc, errors.DiskFull):
            expected = "a server with free disk space"
            fix = "Free space on the database server."
        elif self._db.closed or isinstance(exc, self._psycopg.OperationalError):
            expected = "a connection to the server that stays open"
            fix = "Check the server and the network, then open the store again."
        else:
            expected = "a database that carries it out"
            fix = "Check the server's log."
        return InputError(describe(f"experience store {self._where} ({doing})", expected, f"an error ({text})", fix))

    @contextlib.contextmanager
    def _transaction(self, doing: str, *, write: bool) -> Iterator[None]:
        """One transaction, committed when the block ends and rolled back when it raises.

        A write first takes the store's advisory lock (waiting up to ``busy_timeout_s``); a read is
        a ``REPEATABLE READ`` snapshot. psycopg errors leave as InputError.
        """
        psycopg = self._psycopg
        if self._db.closed:
            raise InputError(describe(f"experience store {self._where} ({doing})", "an open store",
                                      "one closed (by close(), or its connection was lost)", "Open it again."))
        if write and self.read_only:
            raise InputError(describe(f"experience store {self._where}", f"a store opened for writing to {doing}",
                                      "one opened read-only", "Open it without read_only=True."))
        if self._in_transaction():
            raise InputError(describe(f"experience store {self._where} ({doing})",
                                      "no read transaction of this store open", "one open (reading() or iterate())",
                                      "Finish reading before writing."))
        try:
            if write:  # one round trip: our own integers, no parameters
                self._db.execute(f"BEGIN; SET LOCAL lock_timeout = {max(1, int(self.busy_timeout_s * 1000))}; "
                                 f"SELECT pg_advisory_xact_lock({int(self._lock)})")
            else:
                self._db.execute("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
        except psycopg.Error as exc:
            self._rollback()
            raise self._problem(exc, doing) from exc
        try:
            yield
            self._db.execute("COMMIT")
        except BaseException as exc:
            self._rollback()
            if isinstance(exc, psycopg.Error):
                raise self._problem(exc, doing) from exc
            raise

    def _in_transaction(self) -> bool:
        from psycopg.pq import TransactionStatus

        return self._db.info.transaction_status in (TransactionStatus.ACTIVE, TransactionStatus.INTRANS,
                                                    TransactionStatus.INERROR)

    def _rollback(self) -> None:
        if self._db.closed:
            return
        with contextlib.suppress(self._psycopg.Error):
            if self._in_transaction():
                self._db.execute("ROLLBACK")

    @contextlib.contextmanager
    def reading(self) -> Iterator[None]:
        """One read transaction (a snapshot): everything read inside sees the same committed state.

        Nested uses join the transaction already open. Writers elsewhere do not wait for it; do
        not write to this store inside it.
        """
        if self._in_transaction():
            yield
            return
        with self._transaction("read", write=False):
            yield

    # -- notifications and the change counter
    def _on_notify(self, notice: Any) -> None:
        if notice.channel == self.channel and notice.pid != self._db.info.backend_pid:
            self._notices.append((int(notice.pid), str(notice.payload)))
            self._notified += 1

    def _drain(self) -> None:
        """Read the notifications the server has sent, without blocking."""
        if self._in_transaction() or self._db.closed:
            return  # the server holds them back during a transaction; read after it
        pgconn = self._db.pgconn
        pgconn.consume_input()
        while (notice := pgconn.notifies()) is not None:
            self._on_notify(self._psycopg.Notify(notice.relname.decode(), notice.extra.decode(), notice.be_pid))

    @_translated("read the notifications")
    def pending_changes(self) -> int:
        """How many writes by other processes were notified since the last call (never blocks).

        Informative: the indexes follow the change counter read in each snapshot, not the
        notifications, which arrive a moment after the commit (and are not read during a read
        transaction).
        """
        self._drain()
        count, self._notified = self._notified, 0
        for pid, payload in self._notices:
            logger.debug("experience store %s: process %d wrote (%s)", self._where, pid, payload)
        self._notices.clear()
        return count

    @_translated("wait for a change")
    def wait_for_change(self, timeout_s: float) -> bool:
        """Block until another process writes to the store (notified) or ``timeout_s`` passes; True when one did.

        Raises
        ------
        InputError
            If ``timeout_s`` is negative, or inside a read transaction (nothing arrives during one).
        """
        if not timeout_s >= 0:
            raise InputError(describe("timeout_s", "a time >= 0 in seconds", timeout_s))
        if self._in_transaction():
            raise InputError(describe("wait_for_change", "no read transaction open", "one open (reading())"))
        deadline = time.monotonic() + float(timeout_s)
        while True:
            self._drain()
            if self._notified:
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            select.select([self._db.fileno()], [], [], left)

    def _counter(self) -> tuple[int, int]:
        """(highest row number, highest deletion number) in the current snapshot or transaction.

        Row numbers come from a sequence and writers hold the lock until they commit, so a row added
        by another process is numbered above every row this store has seen: the indexes miss rows
        exactly when the first number exceeds :attr:`_synced`'s (it may fall below it after this
        store deleted the highest rows) or the second differs.
        """
        high, generation = self._one("SELECT COALESCE((SELECT max(rowid) FROM experiences), 0), "
                                     "COALESCE((SELECT max(generation) FROM deletions), 0)")
        return int(high), int(generation)

    def _behind(self, counter: tuple[int, int]) -> bool:
        """Whether the indexes lack changes that ``counter`` (see :meth:`_counter`) shows."""
        assert self._synced is not None
        return counter[0] > self._synced[0] or counter[1] != self._synced[1]

    def _catch_up(self, counter: tuple[int, int]) -> None:
        """Bring the indexes to ``counter`` (inside the caller's snapshot): drop deleted rows, append new ones."""
        assert self._synced is not None
        high, generation = self._synced
        deleted: list[int] = []
        if counter[1] > generation:
            deleted = [int(r[0]) for r in self._db.execute("SELECT rowid FROM deletions WHERE generation > %s",
                                                           (generation,))]
        for key, index in list(self._indexes.items()):
            if deleted:
                index._remove(deleted)
            if counter[0] > high and not self._append_rows(index, *self._rows(index.kind, index.embedder, high)):
                del self._indexes[key]  # cannot follow (row numbers out of order): built again when next asked for
        logger.info("experience store %s was changed by other processes: %d row(s) deleted, the rows numbered "
                    "above %d appended to the embedding indexes", self._where, len(deleted), high)
        self._synced = (max(high, counter[0]), counter[1])

    @_translated("read the embeddings")
    def embedding_index(self, kind: str, embedder: str) -> EmbeddingIndex:
        """The embeddings of kind ``kind`` (``"text"`` or ``"image"``) made by ``embedder``, as one matrix.

        Built from the database on first use, kept in step with this object's writes, and brought
        up to date with other processes' writes before it is returned (see the module docstring).
        The index is this store's: read it, do not change it.

        Raises
        ------
        InputError
            If ``kind`` is neither ``"text"`` nor ``"image"``.
        """
        kind = check_kind(kind)
        self._drain()  # take the notifications off the connection (they are counted for pending_changes)
        with self.reading():
            counter = self._counter()
            if self._synced is None or not self._indexes:
                self._synced = counter
            elif self._behind(counter):
                self._catch_up(counter)
            index = self._indexes.get((kind, embedder))
            if index is None:
                chunks, lengths = self._rows(kind, embedder, 0)
                # the most common embedding length becomes the matrix's, as in SQLite's index
                size = max(sorted(lengths), key=lambda n: lengths[n]) if lengths else 0
                index = EmbeddingIndex(kind, embedder, size // 4, capacity=sum(lengths.values()))
                appended = self._append_rows(index, chunks, lengths)
                assert appended  # rows are read in row-number order
                self._indexes[(kind, embedder)] = index
                logger.debug("built the %s embedding index of %s in %s: %d rows of %d", kind, embedder, self._where,
                             len(index), index.dim)
        return index

    def _rows(self, kind: str, embedder: str,
              above: int) -> tuple[list[tuple[list[int], list[bytes], list[str] | None]], dict[int, int]]:
        """The ``kind`` embeddings of ``embedder`` in rows numbered above ``above``, in row-number order.

        Read once, in chunks, through a server-side cursor (inside the caller's snapshot). Returns
        the chunks (row numbers, blobs, instructions for text) and the count of each blob length.
        """
        column, text = f"{kind}_embedding", kind == "text"
        chunks: list[tuple[list[int], list[bytes], list[str] | None]] = []
        lengths: dict[int, int] = {}
        with self._db.cursor(name=f"tograsp_index_{os.getpid()}_{id(self)}") as cursor:
            cursor.itersize = 8192
            cursor.execute(f"SELECT rowid, {column}{', instruction' if text else ''} FROM experiences "
                           f"WHERE {kind}_embedder = %s AND rowid > %s ORDER BY rowid", (_encode_text(embedder), above))
            while rows := cursor.fetchmany(8192):
                blobs = [bytes(row[1]) for row in rows]
                for blob in blobs:
                    lengths[len(blob)] = lengths.get(len(blob), 0) + 1
                chunks.append(([int(row[0]) for row in rows], blobs,
                               [_decode_text(row[2]) for row in rows] if text else None))
        bad = [n for n in lengths if n % 4]
        if bad:
            raise FileFormatError(describe(column, "float32 blobs", f"a blob of {bad[0]} bytes"))
        return chunks, lengths

    @staticmethod
    def _append_rows(index: EmbeddingIndex, chunks: list[tuple[list[int], list[bytes], list[str] | None]],
                     lengths: dict[int, int]) -> bool:
        """Append the chunks read by :meth:`_rows` to ``index``; False when their row numbers do not follow."""
        column = f"{index.kind}_embedding"
        while chunks:
            rowids, blobs, instructions = chunks.pop(0)
            vectors: NDArray[np.float32] | list[NDArray[np.float32]]
            dim = index.dim
            if dim and all(len(b) == 4 * dim for b in blobs):
                vectors = np.frombuffer(b"".join(blobs), "<f4").reshape(len(blobs), dim)
            else:
                vectors = [_vector(b, column) for b in blobs]
            if not index._append(rowids, vectors, instructions):
                return False
        return True

    def _in_sync(self) -> bool:
        """Inside a write transaction (under the lock): whether the indexes hold every committed change."""
        return bool(self._indexes) and self._synced is not None and not self._behind(self._counter())

    def _notify(self, payload: str) -> None:
        self._db.execute("SELECT pg_notify(%s, %s)", (self.channel, payload))

    # -- writing
    def _prepare(self, experience: object,
                 object_crop: NDArray[np.uint8] | None) -> tuple[Experience, list, bytes | None]:
        """The experience, its column values and its crop as PNG bytes (checked before any transaction)."""
        if not isinstance(experience, Experience):
            raise InputError(describe("experience", "an Experience", type(experience).__name__))
        values: list[Any] = []
        for name in _COLUMNS:
            value = getattr(experience, name)
            if name in _VECTOR_COLUMNS:
                value = _blob(value)
            elif name in _TEXT:
                value = _encode_text(value)
            values.append(value)
        png: bytes | None = None
        if object_crop is not None:
            if not _FILE_ID.fullmatch(experience.experience_id):
                raise InputError(describe("experience_id", "letters, digits, '_', '-' or '.' (not first), at most "
                                          "128, to name the crop file", repr(experience.experience_id)))
            png = _encode_png(object_crop)
        return experience, values, png

    def _insert(self, prepared: tuple[Experience, list, bytes | None], skip_existing: bool) -> int | None:
        """Insert one prepared experience inside the caller's write transaction; its row number, or None if skipped."""
        experience, values, png = prepared
        insert = f"INSERT INTO experiences ({_SELECT}) VALUES ({', '.join(['%s'] * len(_COLUMNS))})"
        if skip_existing:
            insert += " ON CONFLICT (experience_id) DO NOTHING"
        try:
            row = self._db.execute(insert + " RETURNING rowid", values).fetchone()
        except self._psycopg.errors.UniqueViolation as exc:
            raise InputError(describe("experience_id", "an ID not yet in the store",
                                      repr(experience.experience_id))) from exc
        if row is None:
            return None
        if png is not None:
            self._db.execute("INSERT INTO crops VALUES (%s, %s, %s, %s)",
                             (values[0], hashlib.sha256(png).hexdigest(), len(png), png))
        return int(row[0])

    def _add_batch(self, batch: list[tuple[Experience, list, bytes | None]], skip_existing: bool,
                   doing: str) -> tuple[list[tuple[int, Experience]], list[str]]:
        """One transaction storing ``batch``: the (row number, experience) pairs added and the IDs skipped."""
        added: list[tuple[int, Experience]] = []
        skipped: list[str] = []
        with self._transaction(doing, write=True):
            in_sync = self._in_sync()
            for prepared in batch:
                rowid = self._insert(prepared, skip_existing)
                if rowid is None:
                    skipped.append(prepared[0].experience_id)
                else:
                    added.append((rowid, prepared[0]))
            if added:
                self._notify(f"add {len(added)} {added[0][0]}-{added[-1][0]}")
        if added and in_sync:
            self._index_added(added)
        return added, skipped

    def _index_added(self, added: list[tuple[int, Experience]]) -> None:
        """Append what this connection just committed to the indexes (they held everything before it)."""
        assert self._synced is not None
        for key, index in list(self._indexes.items()):
            kind, embedder = key
            rows = [(rowid, e) for rowid, e in added if getattr(e, f"{kind}_embedder") == embedder]
            if rows and not index._append([r for r, _ in rows], [getattr(e, f"{kind}_embedding") for _, e in rows],
                                          [e.instruction for _, e in rows] if kind == "text" else None):
                del self._indexes[key]
        self._synced = (max(self._synced[0], added[-1][0]), self._synced[1])

    def add(self, experience: Experience, object_crop: NDArray[np.uint8] | None = None) -> str:
        """Store ``experience`` (and its object crop as PNG, in the same transaction); returns its ID.

        Raises
        ------
        InputError
            If an experience with the same ID exists, the crop is not an image, the write fails
            or waits too long for another writer, or the store is read-only.
        """
        self._add_batch([self._prepare(experience, object_crop)], False, "add an experience")
        logger.info("stored experience %s (%s: %s)", experience.experience_id, experience.instruction,
                    experience.part_cue)
        return experience.experience_id

    def add_many(self, items: Iterable[Experience | tuple[Experience, NDArray[np.uint8] | None]], *,
                 skip_existing: bool = False, batch_size: int = 500) -> BulkAdd:
        """Store many experiences (each optionally with its object crop), ``batch_size`` per transaction.

        As :meth:`tograsp.memory.store.ExperienceStore.add_many`: ``items`` is read lazily, each
        experience is stored whole or not at all, a failing batch is rolled back and the batches
        before it stay; ``skip_existing`` leaves out IDs the store (or an earlier item) has.

        Raises
        ------
        InputError
            As :meth:`add`, or when an item is not an Experience or an (Experience, crop) pair.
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
        """Remove one experience and its crop (one transaction); True when it existed."""
        with self._transaction("delete an experience", write=True):
            in_sync = self._in_sync()
            row = self._db.execute("DELETE FROM experiences WHERE experience_id = %s RETURNING rowid",
                                   (_encode_text(experience_id),)).fetchone()
            generation = 0
            if row is not None:
                (generation,) = self._one("INSERT INTO deletions (rowid) VALUES (%s) RETURNING generation", (row[0],))
                self._notify(f"delete {row[0]}")
        if row is not None and in_sync:
            assert self._synced is not None
            for index in self._indexes.values():
                index._remove([int(row[0])])
            self._synced = (self._synced[0], int(generation))
        file = self._crop_file(experience_id)
        if file is not None:
            file.unlink(missing_ok=True)
        return row is not None

    # -- checking
    def _scan(self) -> StoreCheck:
        (experiences,) = self._one("SELECT count(*) FROM experiences")
        rows = self._db.execute("SELECT experience_id, octet_length(png) = size_bytes AND encode(sha256(png), 'hex') "
                                "= sha256 FROM crops ORDER BY experience_id").fetchall()
        damaged = tuple(_decode_text(r[0]) for r in rows if not r[1])
        return StoreCheck(int(experiences), len(rows), (), damaged, ())

    @_translated("check the crops")
    def check(self) -> StoreCheck:
        """Compare every stored crop with its recorded size and SHA-256, in the server; changes nothing.

        A crop cannot go missing or be orphaned here (it lives in the row's transaction, and is
        deleted with its row), so only ``damaged_crops`` can be reported: crops changed in the
        database by something other than tograsp. The local crop cache is not the store and is
        not checked (:meth:`image_path` verifies each file it hands out).
        """
        with self.reading():
            return self._scan()

    def repair(self) -> StoreCheck:
        """Drop damaged crops from their experiences (which are kept); returns what was found.

        Raises
        ------
        InputError
            If the store was opened read-only.
        """
        with self._transaction("repair", write=True):
            report = self._scan()
            for experience_id in report.damaged_crops:
                self._db.execute("DELETE FROM crops WHERE experience_id = %s", (_encode_text(experience_id),))
                logger.warning("experience %s: its crop is damaged; the experience is kept without it", experience_id)
        for experience_id in report.damaged_crops:
            file = self._crop_file(experience_id)
            if file is not None:
                file.unlink(missing_ok=True)
        return report

    # -- reading
    @_translated("count the experiences")
    def __len__(self) -> int:
        return int(self._one("SELECT count(*) FROM experiences")[0])

    @_translated("read the experiences")
    def all(self) -> list[Experience]:
        """Every experience, oldest first (ties in insertion order)."""
        rows = self._db.execute(f"SELECT {self._select} FROM experiences ORDER BY created_utc, rowid")
        return [_experience(row) for row in rows]

    def iterate(self) -> Iterator[Experience]:
        """Every experience, oldest first, read in chunks through a server-side cursor (one snapshot).

        The snapshot lasts until the iterator is exhausted or closed: do not write to this store
        meanwhile. Writers elsewhere do not wait for it.
        """
        with self.reading(), self._db.cursor(name=f"tograsp_iterate_{os.getpid()}_{id(self)}") as cursor:
            cursor.itersize = 500
            cursor.execute(f"SELECT {self._select} FROM experiences ORDER BY created_utc, rowid")
            for row in cursor:
                yield _experience(row)

    @_translated("read rows")
    def rowids_of_role(self, role: str) -> NDArray[np.int64]:
        """The row numbers of the experiences whose ``part_role`` is ``role``, ascending.

        Part recall leaves out the object-only experiences (``"object"``) with it; an index on the
        column keeps it quick when they are few. Call it inside :meth:`reading` to read the same
        state as an index.
        """
        rows = self._db.execute("SELECT rowid FROM experiences WHERE part_role = %s ORDER BY rowid",
                                (_encode_text(role),))
        return np.array([int(row[0]) for row in rows], np.int64)

    def fields(self, rowids: Sequence[int] | NDArray[np.int64], columns: Sequence[str]) -> dict[int, tuple]:
        """Some columns of the rows with these row numbers (see :attr:`EmbeddingIndex.rowids`).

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
        out: dict[int, tuple] = {}
        if not wanted:
            return out
        rows = self._db.execute(f"SELECT rowid, {', '.join(self._sql[c] for c in columns)} FROM experiences "
                                "WHERE rowid = ANY(%s::bigint[])", (wanted,))
        kinds = [2 if c in _VECTOR_COLUMNS else 1 if c in _TEXT else 0 for c in columns]
        for row in rows:
            values = list(row[1:])
            for i, k in enumerate(kinds):
                if k == 2:
                    values[i] = _vector(bytes(values[i]), columns[i])
                elif k == 1:
                    values[i] = _decode_text(values[i])
            out[int(row[0])] = tuple(values)
        return out

    @_translated("read a row")
    def experience_at(self, rowid: int) -> Experience:
        """The experience in the row with this row number.

        Raises
        ------
        InputError
            If there is no such row.
        """
        row = self._db.execute(f"SELECT {self._select} FROM experiences WHERE rowid = %s", (int(rowid),)).fetchone()
        if row is None:
            raise InputError(describe("rowid", "the row number of a stored experience", rowid,
                                      "Take it from the store's embedding index."))
        return _experience(row)

    @_translated("read an experience")
    def get(self, experience_id: str) -> Experience:
        """One experience by ID.

        Raises
        ------
        InputError
            If there is none with that ID.
        """
        row = self._db.execute(f"SELECT {self._select} FROM experiences WHERE experience_id = %s",
                               (_encode_text(experience_id),)).fetchone()
        if row is None:
            raise InputError(describe("experience_id", f"one of the {len(self)} stored IDs", repr(experience_id),
                                      "`tograsp memory list` shows them."))
        return _experience(row)

    @_translated("read a crop")
    def crop_recorded(self, experience_id: str) -> bool:
        """Whether the store holds a crop for this experience (intact or not)."""
        return self._db.execute("SELECT 1 FROM crops WHERE experience_id = %s",
                                (_encode_text(experience_id),)).fetchone() is not None

    @_translated("read a crop")
    def read_crop(self, experience_id: str) -> bytes | None:
        """The stored object crop's PNG bytes, when it is recorded and intact (None otherwise).

        A crop that differs from what was written is reported with a warning and not returned.
        """
        row = self._db.execute("SELECT sha256, size_bytes, png FROM crops WHERE experience_id = %s",
                               (_encode_text(experience_id),)).fetchone()
        if row is None:
            return None
        data = bytes(row[2])
        if len(data) != int(row[1]) or hashlib.sha256(data).hexdigest() != row[0]:
            logger.warning("experience %s: its crop in %s is damaged (`tograsp memory check`)", experience_id,
                           self._where)
            return None
        return data

    def _crop_file(self, experience_id: str) -> Path | None:
        if not _FILE_ID.fullmatch(experience_id):
            return None
        return self.images_dir / f"{experience_id}.png"

    def image_path(self, experience_id: str) -> Path | None:
        """A local PNG file of the stored object crop, if there is one (intact), written into :attr:`images_dir`.

        The file is a verified copy of the database's crop (rewritten when it differs); it stays
        after the store closes, and :meth:`delete` removes it.
        """
        file = self._crop_file(experience_id)
        if file is None:
            return None
        data = self.read_crop(experience_id)
        if data is None:
            return None
        try:
            if not (file.is_file() and file.stat().st_size == len(data) and file.read_bytes() == data):
                _write_atomically(file.parent, file.name, data)
        except OSError as exc:
            raise InputError(describe(f"crop cache {file.parent}", "a folder this user can write", f"an error ({exc})",
                                      "Give the store another crop_cache folder.")) from exc
        return file


def _write_version(db: Any) -> None:
    """The version row, inside the caller's transaction (the same one as the schema)."""
    db.execute("INSERT INTO meta VALUES ('schema_version', %s)", (str(PG_SCHEMA_VERSION),))


def _experience(row: tuple) -> Experience:
    data: dict[str, Any] = {}
    for name, value in zip(_COLUMNS, row, strict=True):
        if name in _VECTOR_COLUMNS:
            data[name] = _vector(bytes(value), name)
        elif name in _TEXT:
            data[name] = _decode_text(value)
        else:
            data[name] = float(value)
    return Experience(**data)
