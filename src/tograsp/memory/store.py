"""The experience store: one SQLite database file, with the object crops as PNG files beside it.

Layout: ``<path>`` is the database (table ``experiences`` and a ``meta`` table holding
the schema version); ``<path stem>_images/<experience id>.png`` holds each object crop
when one was given. Embeddings are stored as little-endian float32 blobs with their
embedder's name; nothing is pickled. The store is a context manager and commits each
change at once, so an interrupted session loses nothing that was added.
"""

from __future__ import annotations

import logging
import sqlite3
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.memory.experience import Experience

__all__ = ["SCHEMA_VERSION", "ExperienceStore"]

logger = logging.getLogger(__name__)

#: Version of the database layout; a store refuses files of other versions.
SCHEMA_VERSION = 1

_COLUMNS = ("experience_id", "created_utc", "source", "instruction", "action", "target_object", "part_cue",
            "part_role", "object_shape", "elongation", "reasoning", "text_embedder", "text_embedding",
            "image_embedder", "image_embedding")

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE experiences (
    experience_id TEXT PRIMARY KEY,
    created_utc TEXT NOT NULL,
    source TEXT NOT NULL,
    instruction TEXT NOT NULL,
    action TEXT NOT NULL,
    target_object TEXT NOT NULL,
    part_cue TEXT NOT NULL,
    part_role TEXT NOT NULL CHECK (part_role IN ('grasp', 'avoid')),
    object_shape TEXT NOT NULL CHECK (object_shape IN ('elongated', 'upright')),
    elongation REAL NOT NULL,
    reasoning TEXT NOT NULL,
    text_embedder TEXT NOT NULL,
    text_embedding BLOB NOT NULL,
    image_embedder TEXT NOT NULL,
    image_embedding BLOB NOT NULL
);
CREATE INDEX experiences_by_action ON experiences (action);
"""


def _blob(vector: NDArray[np.float32]) -> bytes:
    return np.asarray(vector, "<f4").tobytes()


def _vector(blob: bytes, what: str) -> NDArray[np.float32]:
    if len(blob) % 4:
        raise FileFormatError(describe(what, "a float32 blob", f"{len(blob)} bytes"))
    return np.frombuffer(blob, "<f4").astype(np.float32)


class ExperienceStore:
    """Experiences in a SQLite file (see the module docstring).

    Parameters
    ----------
    path : str or Path
        Database file; created with its folder when missing. ``":memory:"`` keeps
        everything in memory (no images on disk).

    Raises
    ------
    FileFormatError
        When the file is not a tograsp experience database of this schema version (a file
        that is refused is left as it was).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path) if str(path) != ":memory:" else None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(str(path) if self.path is None else str(self.path))
        try:
            self._open(str(path))
        except (sqlite3.DatabaseError, FileFormatError) as exc:
            self._db.close()
            if isinstance(exc, FileFormatError):
                raise
            raise FileFormatError(describe(f"experience store {path}", "a SQLite database written by tograsp",
                                           f"an unreadable file ({exc})")) from exc

    def _open(self, where: str) -> None:
        """Create the schema in an empty database; check, without writing, one that has tables."""
        tables = {row[0] for row in self._db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not tables:
            self._db.executescript(_SCHEMA)
            self._db.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
            self._db.commit()
            return
        row = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() \
            if "meta" in tables else None
        if row is not None and row[0] != str(SCHEMA_VERSION):
            raise FileFormatError(describe(f"experience store {where}", f"schema version {SCHEMA_VERSION}",
                                           f"version {row[0]}", "Use a tograsp version that wrote it."))
        if row is None or "experiences" not in tables:
            raise FileFormatError(describe(
                f"experience store {where}", "a tograsp experience database (tables meta and experiences)",
                f"a SQLite file with tables {sorted(tables)}",
                "Give a new file name; tograsp does not write into other databases."))

    # -- resource handling
    def close(self) -> None:
        """Close the database."""
        self._db.close()

    def __enter__(self) -> ExperienceStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def images_dir(self) -> Path | None:
        """Folder of the object crops (None for an in-memory store)."""
        return None if self.path is None else self.path.with_name(self.path.stem + "_images")

    # -- writing
    def add(self, experience: Experience, object_crop: NDArray[np.uint8] | None = None) -> str:
        """Store ``experience`` (and its object crop as PNG); returns its ID.

        Raises
        ------
        InputError
            If an experience with the same ID exists.
        """
        if not isinstance(experience, Experience):
            raise InputError(describe("experience", "an Experience", type(experience).__name__))
        values = {name: getattr(experience, name) for name in _COLUMNS}
        values["text_embedding"] = _blob(experience.text_embedding)
        values["image_embedding"] = _blob(experience.image_embedding)
        try:
            self._db.execute(f"INSERT INTO experiences ({', '.join(_COLUMNS)}) VALUES "
                             f"({', '.join('?' * len(_COLUMNS))})", [values[c] for c in _COLUMNS])
        except sqlite3.IntegrityError as exc:
            raise InputError(describe("experience_id", "an ID not yet in the store",
                                      repr(experience.experience_id))) from exc
        self._db.commit()
        if object_crop is not None and self.images_dir is not None:
            from PIL import Image

            self.images_dir.mkdir(parents=True, exist_ok=True)
            Image.fromarray(np.asarray(object_crop, np.uint8)).save(self.images_dir / f"{experience.experience_id}.png")
        logger.info("stored experience %s (%s: %s)", experience.experience_id, experience.instruction,
                    experience.part_cue)
        return experience.experience_id

    def delete(self, experience_id: str) -> bool:
        """Remove one experience (and its crop); True when it existed."""
        cursor = self._db.execute("DELETE FROM experiences WHERE experience_id = ?", (experience_id,))
        self._db.commit()
        if self.images_dir is not None:
            (self.images_dir / f"{experience_id}.png").unlink(missing_ok=True)
        return cursor.rowcount > 0

    # -- reading
    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM experiences").fetchone()[0])

    def all(self) -> list[Experience]:
        """Every experience, oldest first."""
        rows = self._db.execute(f"SELECT {', '.join(_COLUMNS)} FROM experiences ORDER BY created_utc, rowid")
        return [self._experience(row) for row in rows]

    def get(self, experience_id: str) -> Experience:
        """One experience by ID.

        Raises
        ------
        InputError
            If there is none with that ID.
        """
        row = self._db.execute(f"SELECT {', '.join(_COLUMNS)} FROM experiences WHERE experience_id = ?",
                               (experience_id,)).fetchone()
        if row is None:
            raise InputError(describe("experience_id", f"one of the {len(self)} stored IDs", repr(experience_id),
                                      "`tograsp memory list` shows them."))
        return self._experience(row)

    def image_path(self, experience_id: str) -> Path | None:
        """Path of the stored object crop, if there is one."""
        if self.images_dir is None:
            return None
        path = self.images_dir / f"{experience_id}.png"
        return path if path.is_file() else None

    def _experience(self, row: tuple) -> Experience:
        data = dict(zip(_COLUMNS, row, strict=True))
        data["text_embedding"] = _vector(data["text_embedding"], "text_embedding")
        data["image_embedding"] = _vector(data["image_embedding"], "image_embedding")
        return Experience(**data)
