"""Small helpers shared by the readers and writers (not public API)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tograsp.core.errors import FileFormatError, InputError, describe

PathLike = str | os.PathLike[str]


def as_path(path: object, name: str = "path") -> Path:
    """Convert ``path`` to a :class:`~pathlib.Path` or raise :class:`InputError`."""
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(describe(name, "a str or os.PathLike file path", type(path).__name__))
    return Path(path)


def existing_file(path: object, what: str, layout: str | None = None) -> Path:
    """Return ``path`` as a Path if it is an existing file, else raise :class:`FileFormatError`."""
    p = as_path(path)
    if not p.is_file():
        fix = f"Expected layout: {layout}." if layout else "Check the path."
        got = "a directory" if p.is_dir() else "no such file"
        raise FileFormatError(describe(f"{what} '{p}'", "an existing file", got, fix))
    return p


def read_yaml_mapping(path: Path, what: str) -> dict[str, Any]:
    """Parse the first non-empty YAML document of ``path`` and require a mapping.

    ``ros2 topic echo`` ends each message with ``---``, so a file may hold
    several documents; the first non-empty one is used.
    """
    try:
        with path.open("r", encoding="utf-8") as handle:
            documents = [doc for doc in yaml.safe_load_all(handle) if doc is not None]
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise FileFormatError(describe(f"{what} '{path}'", "valid YAML", f"a parse error ({exc})",
                                       "Check the file's syntax.")) from exc
    if not documents or not isinstance(documents[0], dict):
        got = "an empty file" if not documents else type(documents[0]).__name__
        raise FileFormatError(describe(f"{what} '{path}'", "a YAML mapping at the top level", got))
    return documents[0]


def read_json_mapping(path: Path, what: str) -> dict[str, Any]:
    """Parse ``path`` as JSON and require an object at the top level."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(describe(f"{what} '{path}'", "valid JSON", f"a parse error ({exc})",
                                       "Check the file's syntax.")) from exc
    if not isinstance(data, dict):
        raise FileFormatError(describe(f"{what} '{path}'", "a JSON object at the top level", type(data).__name__))
    return data


def write_text(path: object, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path``, creating parent folders."""
    p = as_path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p


def load_npy(path: Path, what: str) -> np.ndarray:
    """Load one ``.npy`` array without pickle, or raise :class:`FileFormatError`."""
    try:
        array = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise FileFormatError(describe(f"{what} '{path}'", "a numeric .npy array (no pickled objects)",
                                       f"an unreadable file ({exc})")) from exc
    if not isinstance(array, np.ndarray):
        array.close()
        raise FileFormatError(describe(f"{what} '{path}'", "a single .npy array", "an .npz archive",
                                       "Pass the .npy file, not an .npz archive."))
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise FileFormatError(describe(f"{what} '{path}'", "a numeric array", f"dtype {array.dtype}"))
    return array


def in_file(path: Path, exc: InputError) -> FileFormatError:
    """Wrap a validation error raised while reading ``path`` as a :class:`FileFormatError`."""
    return FileFormatError(f"in '{path}': {exc}")
