"""The two experience stores behind one test harness, so that each store test runs against both.

:class:`StoreBackend` opens stores by a short name (``"memory"``, ``"a"``, ``"race3"``): for
SQLite a file ``<tmp_path>/<name>.sqlite``, for PostgreSQL a database of its own on the
session's test server (created on first use, dropped after the test). It also gives the few
things the tests do below the store's API, each in the backend's own terms: raw SQL on the
store's database, its tables, holding its write lock, a role or file that may not be written, a
crop write that fails.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tograsp.memory import store as sqlite_module
from tograsp.memory.store import ExperienceStore

_COUNTER = itertools.count()


def open_store(kind: str, location: str, **kwargs: Any) -> Any:
    """A store of ``kind`` (``"sqlite"`` or ``"postgres"``) at ``location`` (also in child processes)."""
    if kind == "sqlite":
        return ExperienceStore(location, **kwargs)
    from tograsp.memory.pg_store import PostgresExperienceStore

    return PostgresExperienceStore(location, **kwargs)


class Raw:
    """SQL on a store's database outside the store (``?`` placeholders on both; every statement committed)."""

    def __init__(self, kind: str, connection: Any) -> None:
        self.kind, self.connection = kind, connection

    def execute(self, sql: str, params: tuple | list = ()) -> list[tuple]:
        if self.kind == "postgres":
            sql = sql.replace("?", "%s")
            cursor = self.connection.execute(sql, params)
            return [tuple(bytes(v) if isinstance(v, memoryview) else v for v in row) for row in cursor.fetchall()] \
                if cursor.description else []
        cursor = self.connection.execute(sql, params)
        rows = cursor.fetchall()
        self.connection.commit()
        return rows

    def script(self, sql: str) -> None:
        for statement in (s.strip() for s in sql.split(";")):
            if statement:
                self.execute(statement)


class StoreBackend:
    """One backend of the store tests (see the module docstring)."""

    def __init__(self, kind: str, tmp_path: Path, cluster: Any = None) -> None:
        self.name = kind
        self.tmp_path = tmp_path
        self.cluster = cluster
        self._prefix = f"t{os.getpid()}_{next(_COUNTER)}"
        self._databases: dict[str, str] = {}
        self._roles: list[str] = []
        if kind == "sqlite":
            self.module: Any = sqlite_module
            self.expected_tables = {"meta", "experiences", "crops"}
            self.version = str(sqlite_module.SCHEMA_VERSION)
            #: What a refusal of another schema version says it expected.
            self.expected_version = f"{sqlite_module.SCHEMA_VERSION} (or 1, 2 or 3, upgraded on opening)"
        else:
            from tograsp.memory import pg_store

            self.module = pg_store
            self.expected_tables = {"meta", "experiences", "crops", "deletions"}
            self.version = str(pg_store.PG_SCHEMA_VERSION)
            self.expected_version = f"{pg_store.PG_SCHEMA_VERSION} (or 1 or 2, upgraded on opening)"

    def __repr__(self) -> str:
        return f"StoreBackend({self.name!r})"

    # -- opening
    def location(self, name: str = "memory") -> str:
        """Where the store ``name`` lives: a file path or a database URL (created empty on first use)."""
        if self.name == "sqlite":
            return str(self.tmp_path / f"{name}.sqlite")
        database = self._databases.get(name)
        if database is None:
            database = f"{self._prefix}_{re.sub(r'[^a-z0-9_]', '_', name.lower())}"[:63]
            self.cluster.create_database(database)
            self._databases[name] = database
        return self.cluster.url(database)

    def options(self, name: str = "memory") -> dict[str, Any]:
        """Keyword arguments every store ``name`` is opened with (PostgreSQL: its local crop cache)."""
        if self.name == "sqlite":
            return {}
        return {"crop_cache": str(self.tmp_path / f"crops-{re.sub(r'[^A-Za-z0-9_]', '_', name)}")}

    def open(self, name: str = "memory", location: str | None = None, **kwargs: Any) -> Any:
        """Open (creating when missing) the store ``name``."""
        return open_store(self.name, location or self.location(name), **{**self.options(name), **kwargs})

    def fresh(self) -> Any:
        """An empty store: SQLite in memory; PostgreSQL the store ``"fresh"`` emptied through its API."""
        if self.name == "sqlite":
            return ExperienceStore(":memory:")
        store = self.open("fresh")
        for e in store.all():
            store.delete(e.experience_id)
        return store

    def images_dir(self, name: str = "memory") -> Path:
        """Where the store ``name`` keeps (SQLite) or hands out (PostgreSQL) its crop files."""
        if self.name == "sqlite":
            return self.tmp_path / f"{name}_images"
        return Path(self.options(name)["crop_cache"])

    # -- below the store's API
    @contextlib.contextmanager
    def raw(self, name: str = "memory") -> Iterator[Raw]:
        """A connection to the store's database that is not the store's."""
        if self.name == "sqlite":
            import sqlite3

            connection = sqlite3.connect(self.location(name))
            try:
                yield Raw("sqlite", connection)
            finally:
                connection.close()
            return
        import psycopg

        with psycopg.connect(self.location(name), autocommit=True) as connection:
            yield Raw("postgres", connection)

    def tables(self, name: str = "memory") -> set[str]:
        with self.raw(name) as raw:
            if self.name == "sqlite":
                rows = raw.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
            else:
                rows = raw.execute("SELECT tablename FROM pg_tables WHERE schemaname = 'public'")
        return {row[0] for row in rows}

    def exists(self, name: str = "memory") -> bool:
        """Whether the store ``name`` was created (its file, or its tables)."""
        if self.name == "sqlite":
            return Path(self.location(name)).is_file()
        return self.tables(name) == self.expected_tables

    @contextlib.contextmanager
    def hold_write_lock(self, name: str = "memory") -> Iterator[Any]:
        """Another connection holding the store's write lock; ``release()`` (from any thread) lets it go."""
        if self.name == "sqlite":
            import sqlite3

            other = sqlite3.connect(self.location(name), isolation_level=None, check_same_thread=False)
            other.execute("BEGIN IMMEDIATE")
        else:
            import psycopg

            other = psycopg.connect(self.location(name), autocommit=True)
            other.execute("BEGIN")
            other.execute("SELECT pg_advisory_xact_lock(%s)", (self.module._lock_key("public"),))

        class Holder:
            @staticmethod
            def release() -> None:
                other.execute("COMMIT")

        try:
            yield Holder()
        finally:
            with contextlib.suppress(Exception):
                other.execute("ROLLBACK")
            other.close()

    def busy_timeout_ms(self, store: Any) -> int:
        """The write-lock wait the store uses, as its database sees it (PostgreSQL: the store's own setting)."""
        if self.name == "sqlite":
            return int(store._db.execute("PRAGMA busy_timeout").fetchone()[0])
        return int(store.busy_timeout_s * 1000)

    def deny_writes(self, name: str, monkeypatch: Any) -> tuple[str, str]:
        """A location of store ``name`` that may be read but not written, and the refusal's wording (a regex).

        SQLite: the file, with ``os.access`` answering as for a user who may not write it (the tests
        may run as root). PostgreSQL: a login role with SELECT on the store's tables only.
        """
        location = self.location(name)
        if self.name == "sqlite":
            real = os.access

            def access(path, mode, *args, **kwargs):
                if os.path.abspath(path) == os.path.abspath(location) and mode & os.W_OK:
                    return False
                return real(path, mode, *args, **kwargs)

            monkeypatch.setattr(os, "access", access)
            return location, (r"expected a file this user can write, got a read-only file\. Make it writable "
                              r"\(chmod u\+w\), or open it read-only")
        role = f"r_{self._databases[name]}"[:63]
        database = self._databases[name]
        with self.cluster.connect() as admin:
            admin.execute(f"CREATE ROLE \"{role}\" LOGIN PASSWORD 'reader'")
        self._roles.append(role)
        with self.raw(name) as raw:
            raw.execute(f'GRANT USAGE ON SCHEMA public TO "{role}"')
            raw.execute(f'GRANT SELECT ON ALL TABLES IN SCHEMA public TO "{role}"')
        return self.cluster.url(database, role, "reader"), (
            rf"expected a role that may write the store's tables, got role '{role}' with read access only\. Grant "
            r"it .*or open the store read-only")

    def missing_read_only(self) -> tuple[Any, str]:
        """Opening read-only a store never created: (the location, the refusal's wording as a regex)."""
        if self.name == "sqlite":
            return (self.tmp_path / "absent.sqlite",
                    "expected an existing database file .opened read-only., got no such file")
        return self.location("absent"), "expected a tograsp experience store, got an empty schema. Open it for writing"

    def fail_crop_writes(self, name: str, monkeypatch: Any) -> str:
        """Make the next crop write fail as a full disk would; the refusal's wording (a regex).

        SQLite: ``os.fsync`` of the crop file fails; PostgreSQL: a trigger on the crops table raises
        ``disk_full`` in the server, inside the adding transaction. Undo with ``monkeypatch.undo()``
        and :meth:`allow_crop_writes`.
        """
        if self.name == "sqlite":
            def full_disk(fd):
                raise OSError(28, "No space left on device")

            monkeypatch.setattr(os, "fsync", full_disk)
            return r"object crop: expected a PNG file written in .*No space left on device"
        with self.raw(name) as raw:
            raw.execute("CREATE FUNCTION full_disk() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
                        "RAISE EXCEPTION 'No space left on device' USING ERRCODE = 'disk_full'; END $$")
            raw.execute("CREATE TRIGGER full_disk BEFORE INSERT ON crops FOR EACH ROW EXECUTE FUNCTION full_disk()")
        return (r"\(add an experience\): expected a server with free disk space, got an error \(No space left on "
                r"device\)")

    def allow_crop_writes(self, name: str) -> None:
        if self.name == "postgres":
            with self.raw(name) as raw:
                raw.execute("DROP TRIGGER full_disk ON crops")
                raw.execute("DROP FUNCTION full_disk()")

    def lose_crop(self, name: str, store: Any, experience_id: str) -> None:
        """Lose the recorded crop of one experience: its file deleted (SQLite), its bytes changed (PostgreSQL)."""
        if self.name == "sqlite":
            store.image_path(experience_id).unlink()
            return
        with self.raw(name) as raw:
            raw.execute("UPDATE crops SET png = ? WHERE experience_id = ?", (b"not the crop", experience_id))

    def crop_leftovers(self, name: str = "memory") -> list[str]:
        """What is left of crops no experience owns: files in the crop folder, or rows of the crops table."""
        if self.name == "sqlite":
            folder = self.images_dir(name)
            return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []
        with self.raw(name) as raw:
            return [r[0] for r in raw.execute("SELECT experience_id FROM crops WHERE experience_id NOT IN "
                                              "(SELECT experience_id FROM experiences)")]

    # -- clean-up
    def close(self) -> None:
        """Drop the test's databases and roles."""
        if self.cluster is None:
            return
        for database in self._databases.values():
            self.cluster.drop_database(database)
        if self._roles:
            with self.cluster.connect() as admin:
                for role in self._roles:
                    admin.execute(f'DROP ROLE IF EXISTS "{role}"')
