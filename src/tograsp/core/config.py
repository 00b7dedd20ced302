"""Configuration: one dataclass per component, loaded from mappings or TOML.

Components declare their settings as (frozen) dataclasses with defaults and a
docstring that explains every field. This module turns a plain mapping (from a
TOML file, a CLI flag, a test) into such a dataclass, checking every key and
type, and writes the resolved configuration beside a result so it can be rerun.

Example
-------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class GateConfig:
...     max_radius_m: float = 0.8
>>> config_from_mapping(GateConfig, {"max_radius_m": 0.7})
GateConfig(max_radius_m=0.7)
"""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar, cast

from tograsp.core.errors import ConfigError, describe
from tograsp.core.serialization import to_jsonable

__all__ = ["config_from_mapping", "config_to_mapping", "load_toml_config", "write_resolved_config"]

C = TypeVar("C")


def _convert(value: Any, annotation: Any, where: str) -> Any:
    """Check ``value`` against a field annotation, converting lists to tuples and ints to floats."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if annotation is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in (a for a in args if a is not type(None)):
            try:
                return _convert(value, option, where)
            except ConfigError:
                continue
        raise ConfigError(describe(where, " or ".join(getattr(a, "__name__", str(a)) for a in args), repr(value)))
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(describe(where, f"one of {list(args)}", repr(value)))
        return value
    if dataclasses.is_dataclass(annotation):
        dataclass_type = cast("type[Any]", annotation)  # a field annotation is a class, not an instance
        if not isinstance(value, Mapping):
            raise ConfigError(describe(where, f"a table for {dataclass_type.__name__}", repr(value)))
        return config_from_mapping(dataclass_type, value, _where=where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(describe(where, "an array", repr(value)))
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if args and len(args) != len(value):
            raise ConfigError(describe(where, f"an array of {len(args)} entries", repr(value)))
        item_types = args or (Any,) * len(value)
        return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, item_types, strict=True)))
    if origin in (dict, Mapping, typing.Mapping) or annotation is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(describe(where, "a table", repr(value)))
        key_type, value_type = args if args else (Any, Any)
        return {_convert(k, key_type, where): _convert(v, value_type, f"{where}.{k}") for k, v in value.items()}
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(describe(where, "a number", repr(value)))
        try:
            return float(value)
        except OverflowError:  # an integer beyond the float range (TOML allows long integer literals)
            raise ConfigError(describe(where, "a number within the float range (about 1.8e308)",
                                       f"an integer of {len(str(abs(value)))} digits")) from None
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(describe(where, "an integer", repr(value)))
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(describe(where, "true or false", repr(value)))
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(describe(where, "a string", repr(value)))
        return value
    if annotation is Path:
        if not isinstance(value, (str, Path)):
            raise ConfigError(describe(where, "a path string", repr(value)))
        return Path(value)
    return value


def config_from_mapping(cls: type[C], data: Mapping[str, Any], *, _where: str | None = None) -> C:
    """Build the config dataclass ``cls`` from a mapping, checking keys and types.

    Parameters
    ----------
    cls : type
        A dataclass type whose fields all have defaults or appear in ``data``.
    data : Mapping
        Field values; nested dataclass fields take nested mappings.

    Returns
    -------
    cls
        The instance, with defaults for keys not given.

    Raises
    ------
    ConfigError
        On an unknown key (the message lists the valid ones), a missing required
        key or a value of the wrong type.
    """
    if not dataclasses.is_dataclass(cls):
        raise ConfigError(describe("cls", "a dataclass type", repr(cls)))
    where = _where or cls.__name__
    if not isinstance(data, Mapping):
        raise ConfigError(describe(where, f"a table of {cls.__name__} settings", f"a {type(data).__name__}",
                                   "Point --section at a [table] of the file, not at a value."))
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(describe(f"{where}", f"keys among {sorted(fields)}", f"unknown key(s) {unknown}",
                                   "Check the spelling against the component's config docstring."))
    values = {name: _convert(value, hints[name], f"{where}.{name}") for name, value in data.items()}
    try:
        return cls(**values)
    except TypeError as exc:
        raise ConfigError(describe(where, "every required key", str(exc))) from exc


def config_to_mapping(config: Any) -> dict[str, Any]:
    """The config dataclass as a plain JSON/TOML-compatible mapping."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise ConfigError(describe("config", "a dataclass instance", type(config).__name__))
    return to_jsonable(config)


def load_toml_config(cls: type[C], path: str | Path, section: str | None = None) -> C:
    """Load ``cls`` from a TOML file, optionally from one ``[section]`` of it.

    Raises
    ------
    ConfigError
        If the file is not valid TOML, the section is missing, or a key is wrong.
    """
    source = Path(path)
    if not source.is_file():
        raise ConfigError(describe(str(source), "a TOML file", "a folder" if source.is_dir() else "no such file",
                                   "Check the --config path."))
    try:
        text = source.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(describe(str(source), "a valid TOML file", str(exc))) from exc
    if _DOTTED_RUN.search(text):  # tomllib reads a dotted key in time quadratic in its length
        raise ConfigError(describe(str(source), f"keys nested at most {MAX_CONFIG_DEPTH} deep",
                                   f"a dotted key of over {MAX_CONFIG_DEPTH} parts",
                                   "Write each setting as key = value under its [table]."))
    try:
        data: Any = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(describe(str(source), "a valid TOML file", str(exc))) from exc
    except RecursionError:
        raise ConfigError(describe(str(source), "a TOML file of settings", "values nested too deeply to read",
                                   "Write each setting as key = value under its [table].")) from None
    except ValueError as exc:  # tomllib lets int() refuse a literal of over 4300 digits
        raise ConfigError(describe(str(source), "a valid TOML file", str(exc).split(";")[0],
                                   "Write numbers within the 64-bit range TOML allows.")) from None
    _check_depth(data, str(source))
    if section is not None:
        for key in section.split("."):
            if not isinstance(data, Mapping) or key not in data:
                tables = sorted(k for k, v in data.items() if isinstance(v, Mapping)) if isinstance(
                    data, Mapping) else []
                raise ConfigError(describe(str(source), f"a [{section}] table", f"tables {tables}",
                                           "Name a table of the file with --section (dots for nested tables)."))
            data = data[key]
    return config_from_mapping(cls, data, _where=f"{source}:{section or cls.__name__}")


#: Deepest nesting of tables and arrays read from a config file (the deepest setting is three tables down).
MAX_CONFIG_DEPTH = 32

#: A dotted key of more than MAX_CONFIG_DEPTH parts (bare or quoted), which tomllib reads in quadratic time.
#: Possessive quantifiers and the look-behind keep the search itself linear in the file's length.
_KEY_PART = r"""(?:(?<![A-Za-z0-9_-])[A-Za-z0-9_-]++|"[^"\n]*+"|'[^'\n]*+')"""
_DOTTED_RUN = re.compile(_KEY_PART + r"(?:[ \t]*+\.[ \t]*+" + _KEY_PART + f"){{{MAX_CONFIG_DEPTH}}}")


def _check_depth(data: Any, where: str) -> None:
    """Refuse tables and arrays nested deeper than :data:`MAX_CONFIG_DEPTH` (checked without recursion)."""
    level: list[Any] = [data]
    for _ in range(MAX_CONFIG_DEPTH + 1):
        level = [child for node in level for child in (
            node.values() if isinstance(node, Mapping) else node if isinstance(node, list) else ())
            if isinstance(child, (Mapping, list))]
        if not level:
            return
    raise ConfigError(describe(where, f"tables and arrays nested at most {MAX_CONFIG_DEPTH} deep",
                               "deeper nesting", "Write each setting as key = value under its [table]."))


def write_resolved_config(config: Any, directory: str | Path, name: str = "config.resolved.json") -> Path:
    """Write the resolved config beside a result and return the file's path.

    JSON is used (not TOML) because it round-trips ``None``; the file loads back
    with ``config_from_mapping(cls, json.load(f))``.
    """
    target = Path(directory) / name
    target.parent.mkdir(parents=True, exist_ok=True)
    mapping = config_to_mapping(config)
    mapping_with_type = {"type": f"{type(config).__module__}.{type(config).__qualname__}", "config": mapping}
    target.write_text(json.dumps(mapping_with_type, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return target
