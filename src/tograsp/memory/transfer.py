"""Bulk export and import of experiences: JSON lines plus the object crops as PNG files.

An export folder holds

* ``experiences.jsonl``: one JSON object per line, oldest experience first, with every field of
  :class:`~tograsp.memory.experience.Experience` (embeddings and the shape profile as lists of
  numbers: float32 values, which read back bit for bit) and ``"crop"``: the crop's path relative
  to the folder, or null. ``"shape_profile"`` is written only for an experience whose profile was
  measured: a line without it (one of an export by an older tograsp, too) is an experience
  without a profile, and an export of such experiences still imports into an older tograsp;
* ``crops/<experience id>.png``: the object crops, the files the store kept.

:func:`import_experiences` reads such a folder (or one written by another tool in the same
format) into a store. It checks every line first and imports nothing when one is bad: the
error names each bad line by its number. It then stores the experiences in batches
(:meth:`~tograsp.memory.store.ExperienceStore.add_many`): each experience is stored whole, its
row with its crop, or not at all, and one whose ID the store already has (or that an earlier
line had) is skipped, so an interrupted import is finished by importing the folder again.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.memory.experience import Experience
from tograsp.memory.store import _FILE_ID, ExperienceStore, _write_atomically

__all__ = ["EXPERIENCES_FILE", "CROPS_FOLDER", "ExportReport", "ImportReport", "experience_to_json",
           "experience_from_json", "export_experiences", "import_experiences"]

logger = logging.getLogger(__name__)

#: The JSON-lines file of an export folder.
EXPERIENCES_FILE = "experiences.jsonl"
#: The folder of the crops inside an export folder.
CROPS_FOLDER = "crops"

_STRINGS = ("experience_id", "instruction", "action", "target_object", "part_cue", "part_role", "object_shape",
            "text_embedder", "image_embedder")
_VECTORS = ("text_embedding", "image_embedding")
_REQUIRED = (*_STRINGS, "elongation", *_VECTORS)
_OPTIONAL = ("reasoning", "created_utc", "source", "shape_profile", "crop")
#: Bad lines named in one error (the count says how many more there are).
_MAX_REPORTED = 20


@dataclass(frozen=True)
class ExportReport:
    """What :func:`export_experiences` wrote.

    Attributes
    ----------
    folder : str
        The export folder.
    experiences : int
        Lines written.
    crops : int
        Crops written.
    missing_crops : tuple of str
        IDs of experiences whose recorded crop was missing or damaged (exported without it).
    """

    folder: str
    experiences: int
    crops: int
    missing_crops: tuple[str, ...] = ()


@dataclass(frozen=True)
class ImportReport:
    """What :func:`import_experiences` did.

    Attributes
    ----------
    folder : str
        The folder read.
    lines : int
        Experiences in the file (blank lines not counted).
    imported : int
        Experiences stored.
    skipped_duplicates : int
        Experiences left out because their ID was already in the store or on an earlier line.
    crops : int
        Crops stored with the imported experiences.
    """

    folder: str
    lines: int
    imported: int
    skipped_duplicates: int
    crops: int


def experience_to_json(experience: Experience, crop: str | None = None) -> dict[str, Any]:
    """One line of ``experiences.jsonl``: every field (embeddings as lists) and the crop's relative path."""
    data: dict[str, Any] = {name: getattr(experience, name) for name in
                            ("experience_id", "created_utc", "source", "instruction", "action", "target_object",
                             "part_cue", "part_role", "object_shape", "elongation", "reasoning", "text_embedder",
                             "image_embedder")}
    for name in _VECTORS:
        data[name] = getattr(experience, name).tolist()  # float32 -> shortest float64 text: reads back exactly
    if len(experience.shape_profile):  # left out when not measured (what older versions read)
        data["shape_profile"] = experience.shape_profile.tolist()
    data["crop"] = crop
    return data


#: Characters that some readers take for line ends (str.splitlines does); JSON escapes them like any other.
_LINE_BREAKS = str.maketrans({"\x85": "\\u0085", "\u2028": "\\u2028", "\u2029": "\\u2029"})


def _json_line(data: dict[str, Any]) -> str:
    """One JSON line, UTF-8 text with no character a reader could take for a line break inside it."""
    return json.dumps(data, ensure_ascii=False).translate(_LINE_BREAKS) + "\n"


def _vector(value: object, name: str, empty: bool = False) -> NDArray[np.float32]:
    """``value`` (a JSON list of numbers; an empty one only where ``empty``) as float32; InputError otherwise."""
    if not isinstance(value, list) or not (value or empty) \
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise InputError(describe(name, "a list of numbers" if empty else "a non-empty list of numbers", _kind(value)))
    vector = np.asarray(value, np.float64)
    if not np.all(np.isfinite(vector)) or np.any(np.abs(vector) > np.finfo(np.float32).max):
        raise InputError(describe(name, "finite float32 values", "NaN, infinite or too large entries"))
    return vector.astype(np.float32)


def _kind(value: object) -> str:
    if isinstance(value, list):
        return "an empty list" if not value else "a list with entries that are not numbers"
    return f"{type(value).__name__} {value!r}"


def experience_from_json(data: object) -> tuple[Experience, str | None]:
    """The experience of one line of ``experiences.jsonl`` and its crop's relative path (or None).

    Raises
    ------
    InputError
        When the line is not an object with the fields of an experience (each named in the message).
    """
    if not isinstance(data, dict):
        raise InputError(describe("line", "a JSON object", type(data).__name__))
    missing = [k for k in _REQUIRED if k not in data]
    unknown = sorted(k for k in data if k not in _REQUIRED and k not in _OPTIONAL)
    if missing or unknown:
        raise InputError(describe("fields", f"{list(_REQUIRED)} (and optionally {list(_OPTIONAL)})",
                                  (f"missing {missing}" if missing else "")
                                  + ("; " if missing and unknown else "") + (f"unknown {unknown}" if unknown else "")))
    for name in (*_STRINGS, "reasoning", "created_utc", "source"):
        if name in data and not isinstance(data[name], str):
            raise InputError(describe(name, "a string", _kind(data[name])))
    elongation = data["elongation"]
    if isinstance(elongation, bool) or not isinstance(elongation, (int, float)) or not math.isfinite(elongation):
        raise InputError(describe("elongation", "a finite number", _kind(elongation)))
    crop = data.get("crop")
    if crop is not None and (not isinstance(crop, str) or not crop):
        raise InputError(describe("crop", "a path relative to the folder, or null", _kind(crop)))
    fields = {k: v for k, v in data.items() if k != "crop"}
    for name in _VECTORS:
        fields[name] = _vector(data[name], name)
    if "shape_profile" in data:
        fields["shape_profile"] = _vector(data["shape_profile"], "shape_profile", empty=True)
    fields["elongation"] = float(elongation)
    return Experience(**fields), crop


# ---------------------------------------------------------------------------------------------- export


def export_experiences(store: ExperienceStore, folder: str | Path) -> ExportReport:
    """Write every experience of ``store`` (oldest first) and its crop into ``folder``.

    The folder is created when missing. ``experiences.jsonl`` is written under a temporary name
    and renamed into place at the end, so a complete file is a complete export. A recorded crop
    that is missing or damaged is left out (with a warning): its experience is exported without it.

    Raises
    ------
    InputError
        If ``folder`` is a file, cannot be created or written, or already holds an export.
    """
    out = Path(folder)
    target = out / EXPERIENCES_FILE
    if out.exists() and not out.is_dir():
        raise InputError(describe(f"export folder {out}", "a folder (or the name of a new one)", "a file"))
    if target.exists():
        raise InputError(describe(f"export folder {out}", f"a folder without {EXPERIENCES_FILE}",
                                  "one that holds an export already", "Choose a new folder, or remove the old export."))
    crops_dir = out / CROPS_FOLDER
    temporary = out / f".{EXPERIENCES_FILE}.{os.getpid()}.tmp"
    count, crops, missing = 0, 0, []
    try:
        crops_dir.mkdir(parents=True, exist_ok=True)
        with store.reading(), temporary.open("w", encoding="utf-8") as handle:
            for experience in store.iterate():
                crop: str | None = None
                data = store.read_crop(experience.experience_id)
                if data is not None:
                    crop = f"{CROPS_FOLDER}/{experience.experience_id}.png"
                    _write_atomically(crops_dir, f"{experience.experience_id}.png", data)
                    crops += 1
                elif store.crop_recorded(experience.experience_id):
                    missing.append(experience.experience_id)
                handle.write(_json_line(experience_to_json(experience, crop)))
                count += 1
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, target)
    except OSError as exc:
        temporary.unlink(missing_ok=True)
        raise InputError(describe(f"export folder {out}", "a folder this user can write", f"an error ({exc})",
                                  "Check the path, its permissions and the free space.")) from exc
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    if missing:
        logger.warning("exported %d experiences without their crops (missing or damaged: `tograsp memory check`)",
                       len(missing))
    logger.info("exported %d experiences and %d crops to %s", count, crops, out)
    return ExportReport(str(out), count, crops, tuple(missing))


# ---------------------------------------------------------------------------------------------- import


def _crop_path(folder: Path, relative: str) -> Path:
    """The crop file ``relative`` inside ``folder``; InputError when it leaves the folder or is not a file."""
    path = Path(relative)
    full = folder / path
    if path.is_absolute() or ".." in path.parts or not full.resolve().is_relative_to(folder.resolve()):
        raise InputError(describe("crop", f"a path inside the folder {folder}", repr(relative)))
    if not full.is_file():
        raise InputError(describe("crop", "an existing PNG file", f"no file {full}"))
    return full


def _check_png(path: Path) -> None:
    """A cheap look at the header: a PNG of a mode the store keeps."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            form, mode = image.format, image.mode
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise InputError(describe("crop", "a PNG file", f"{path} ({exc})")) from exc
    if form != "PNG" or mode not in ("L", "RGB", "RGBA"):
        raise InputError(describe("crop", "a PNG file in mode L, RGB or RGBA", f"{form} in mode {mode} ({path})"))


def _read_png(path: Path) -> NDArray[np.uint8]:
    from PIL import Image

    try:
        with Image.open(path) as image:
            image.load()
            return np.asarray(image, np.uint8)
    except (OSError, ValueError, SyntaxError) as exc:
        raise InputError(describe("crop", "a PNG file that decodes", f"{path} ({exc})")) from exc


def _experiences_file(folder: Path) -> Path:
    """The experiences file of an export folder (InputError naming the problem when there is none)."""
    if not folder.is_dir():
        raise InputError(describe(f"import folder {folder}", f"a folder holding {EXPERIENCES_FILE}",
                                  "a file" if folder.exists() else "no such folder",
                                  "Give a folder written by `tograsp memory export`."))
    path = folder / EXPERIENCES_FILE
    if not path.is_file():
        raise InputError(describe(f"import folder {folder}", f"a folder holding {EXPERIENCES_FILE}",
                                  f"no {EXPERIENCES_FILE} in it", "Give a folder written by `tograsp memory export`."))
    return path


def _numbered_lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, line) of every line that is not blank, read one at a time (lines end at ``\\n`` only)."""
    try:
        with path.open("rb") as handle:
            for number, raw in enumerate(handle, 1):
                try:
                    line = raw.decode("utf-8")
                except UnicodeDecodeError as exc:
                    raise FileFormatError(describe(f"{path} line {number}", "UTF-8 text",
                                                   f"undecodable bytes ({exc.reason} at column {exc.start + 1})")) \
                        from exc
                if line.strip():
                    yield number, line
    except OSError as exc:
        raise InputError(describe(str(path), "a file this user can read", f"an error ({exc})")) from exc


def _parse(folder: Path, line: str, check_crop: bool) -> tuple[Experience, Path | None]:
    try:
        data = json.loads(line)
    except json.JSONDecodeError as exc:
        raise InputError(describe("line", "one JSON object", f"text that is not JSON ({exc.msg} at column "
                                  f"{exc.colno})")) from exc
    experience, crop = experience_from_json(data)
    if crop is None:
        return experience, None
    if not _FILE_ID.fullmatch(experience.experience_id):
        raise InputError(describe("experience_id", "letters, digits, '_', '-' or '.' (not first), at most 128, to "
                                  "name the crop file", repr(experience.experience_id)))
    path = _crop_path(folder, crop)
    if check_crop:
        _check_png(path)
    return experience, path


def import_experiences(store: ExperienceStore, folder: str | Path, *, batch_size: int = 256) -> ImportReport:
    """Store the experiences (and crops) of an export folder; see the module docstring.

    Parameters
    ----------
    store : ExperienceStore
        Opened for writing.
    folder : str or Path
        A folder holding ``experiences.jsonl`` (and the crops it names).
    batch_size : int
        Experiences per transaction.

    Returns
    -------
    ImportReport

    Raises
    ------
    FileFormatError
        When a line is bad (not JSON, not an experience, a crop missing, outside the folder or not
        a PNG): every bad line is named with its number, and nothing is imported.
    InputError
        When the folder or its file is missing, or the store cannot be written.
    """
    where = Path(folder)
    path = _experiences_file(where)
    problems: list[str] = []
    count = 0
    for number, line in _numbered_lines(path):
        count += 1
        try:
            _parse(where, line, check_crop=True)
        except InputError as exc:
            problems.append(f"line {number}: {exc}")
    if problems:
        shown = problems[:_MAX_REPORTED]
        more = f" ... and {len(problems) - len(shown)} more bad line(s)" if len(problems) > len(shown) else ""
        raise FileFormatError(f"{path}: {len(problems)} of {count} line(s) are not experiences as `tograsp memory "
                              f"export` writes them; nothing was imported. Fix or remove them: "
                              + " | ".join(shown) + more)
    with_crop: dict[str, bool] = {}  # ID -> whether its first line has a crop (the line that can be imported)

    def items() -> Iterator[tuple[Experience, NDArray[np.uint8] | None]]:
        for number, line in _numbered_lines(path):
            try:
                experience, crop_path = _parse(where, line, check_crop=False)
                crop = None if crop_path is None else _read_png(crop_path)
            except InputError as exc:  # changed since it was checked
                raise FileFormatError(f"{path}: line {number}: {exc}") from exc
            with_crop.setdefault(experience.experience_id, crop is not None)
            yield experience, crop

    result = store.add_many(items(), skip_existing=True, batch_size=batch_size)
    crops = sum(with_crop[i] for i in result.added)
    logger.info("imported %d experiences from %s (%d skipped: already in the store)", len(result.added), path,
                len(result.skipped))
    return ImportReport(str(where), count, len(result.added), len(result.skipped), crops)
