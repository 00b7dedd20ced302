"""Config loading: keys, types, nesting, TOML, the resolved file."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Literal

import pytest

from tograsp.core.config import config_from_mapping, config_to_mapping, load_toml_config, write_resolved_config
from tograsp.core.errors import ConfigError


@dataclass(frozen=True)
class GateConfig:
    """Reachability limits (test fixture)."""

    max_radius_m: float = 0.8
    z_range_m: tuple[float, float] = (0.0, 0.5)


@dataclass(frozen=True)
class DemoConfig:
    """A component config with nesting (test fixture)."""

    gate: GateConfig = field(default_factory=GateConfig)
    proposer: str = "antipodal"
    mode: Literal["dilate", "object"] = "dilate"
    seed: int | None = None
    tags: tuple[str, ...] = ()


def test_defaults_and_nesting():
    config = config_from_mapping(DemoConfig, {"gate": {"max_radius_m": 1}, "tags": ["a", "b"], "seed": 3})
    assert config.gate.max_radius_m == 1.0 and isinstance(config.gate.max_radius_m, float)
    assert config.tags == ("a", "b")
    assert config.seed == 3
    assert config_from_mapping(DemoConfig, {}) == DemoConfig()


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"propser": "x"}, r"unknown key\(s\) \['propser'\]"),
        ({"gate": {"max_radius_m": "far"}}, "DemoConfig.gate.max_radius_m: expected a number"),
        ({"gate": {"z_range_m": [0.0]}}, "2 entries"),
        ({"mode": "widen"}, r"one of \['dilate', 'object'\]"),
        ({"seed": 1.5}, "int or NoneType"),
        ({"gate": 3}, "a table for GateConfig"),
        ({"seed": True}, "int or NoneType"),
    ],
)
def test_bad_values_are_rejected(data, match):
    with pytest.raises(ConfigError, match=match):
        config_from_mapping(DemoConfig, data)


def test_toml_section_and_resolved_file(tmp_path):
    path = tmp_path / "tograsp.toml"
    path.write_text('[pipeline]\nproposer = "cgn"\n[pipeline.gate]\nmax_radius_m = 0.65\n')
    config = load_toml_config(DemoConfig, path, section="pipeline")
    assert config.proposer == "cgn" and config.gate.max_radius_m == 0.65
    with pytest.raises(ConfigError, match=r"\[robot\]"):
        load_toml_config(DemoConfig, path, section="robot")
    (tmp_path / "broken.toml").write_text("proposer = \n")
    with pytest.raises(ConfigError, match="valid TOML"):
        load_toml_config(DemoConfig, tmp_path / "broken.toml")
    written = write_resolved_config(config, tmp_path / "out")
    data = json.loads(written.read_text())
    assert data["type"].endswith("DemoConfig")
    assert config_from_mapping(DemoConfig, data["config"]) == config
    assert config_to_mapping(config)["gate"]["z_range_m"] == [0.0, 0.5]


# ---------------------------------------------------------------------------- found by the fuzz suite (bench fuzz)


def _toml(tmp_path, text: str):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_an_integer_beyond_the_float_range_is_a_config_error():
    with pytest.raises(ConfigError, match="within the float range"):
        config_from_mapping(GateConfig, {"max_radius_m": 10**400})


def test_an_integer_literal_of_thousands_of_digits_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="4300 digits"):
        load_toml_config(GateConfig, _toml(tmp_path, "max_radius_m = " + "9" * 5000))


@pytest.mark.parametrize("text", ["a = " + "[" * 100000 + "]" * 100000,                  # tomllib recursion
                                  "a = " + "{b = " * 40 + "1" + "}" * 40,                  # read, then too deep
                                  "[" + ".".join(["a"] * 100000) + "]\nb = 1\n",           # quadratic in tomllib
                                  "a." + ".".join(["b"] * 40) + " = 1\n"])
def test_deeply_nested_settings_are_refused_quickly(tmp_path, text):
    import time

    started = time.perf_counter()
    with pytest.raises(ConfigError, match="nested"):
        load_toml_config(GateConfig, _toml(tmp_path, text))
    assert time.perf_counter() - started < 5


@pytest.mark.parametrize("section", ["max_radius_m", "max_radius_m.x", "rows", "missing"])
def test_a_section_that_is_not_a_table_is_a_config_error(tmp_path, section):
    path = _toml(tmp_path, "max_radius_m = 0.7\nrows = [{a = 1}]\n")
    with pytest.raises(ConfigError, match=r"table"):
        load_toml_config(GateConfig, path, section)


def test_a_mapping_is_required():
    with pytest.raises(ConfigError, match="a table of GateConfig settings"):
        config_from_mapping(GateConfig, [("max_radius_m", 0.7)])  # type: ignore[arg-type]
