"""The memory-scale benchmark at tiny sizes: its report, and the index agreeing with the linear scan."""

from __future__ import annotations

import pytest

from tograsp.bench.memory_scale import MemoryScaleConfig, parse_sizes, run_memory_scale_benchmark
from tograsp.core.errors import ConfigError


def test_the_report_has_every_number_per_size(tmp_path):
    config = MemoryScaleConfig(sizes=(50, 200), queries=12, linear_max=200, experiences_per_task=5, seed=3,
                               folder=str(tmp_path))
    result = run_memory_scale_benchmark(config)
    assert result["config"]["sizes"] == [50, 200] and result["config"]["text_embedder"] == "minilm-l6-v2"
    assert result["config"]["image_embedder"].startswith("colour-shape-24x12")
    assert set(result["machine"]) >= {"cpus", "python", "numpy", "OPENBLAS_NUM_THREADS"}
    for row, n in zip(result["sizes"], (50, 200), strict=True):
        assert row["experiences"] == n and row["tasks"] == n // 5 and row["queries"] == 12
        assert row["build_s"] > 0 and row["index_build_s"] >= 0 and row["index_mb"] > 0
        assert 0 < row["recall_ms"]["median"] <= row["recall_ms"]["p95"] <= row["recall_ms"]["max"]
        assert sum(row["levels"].values()) == 12 and row["levels"]["instance"] > 0
        assert row["identical_to_linear_scan"] is True and row["linear_scan_ms"]["median"] > 0
    assert list(tmp_path.iterdir()) == []  # the stores are removed


def test_sizes_above_linear_max_skip_the_scan_and_other_lengths_get_other_names():
    result = run_memory_scale_benchmark(MemoryScaleConfig(sizes=(20,), queries=3, linear_max=10, text_dim=16,
                                                          image_dim=8, hit_fraction=1.0))
    (row,) = result["sizes"]
    assert row["linear_scan_ms"] is None and row["identical_to_linear_scan"] is None
    assert row["levels"]["instance"] == 3
    assert result["config"]["text_embedder"] == "synthetic-16" and result["config"]["image_embedder"] == "synthetic-8"


@pytest.mark.parametrize(("changes", "match"), [
    ({"sizes": ()}, r"MemoryScaleConfig.sizes: expected one or more store sizes >= 1"),
    ({"sizes": (10, 0)}, r"MemoryScaleConfig.sizes"),
    ({"queries": 0}, r"MemoryScaleConfig.queries: expected an integer >= 1, got 0"),
    ({"linear_max": -1}, r"MemoryScaleConfig.linear_max: expected an integer >= 0"),
    ({"hit_fraction": 1.5}, r"MemoryScaleConfig.hit_fraction: expected a share in \[0, 1\]"),
])
def test_bad_settings_are_refused(changes, match):
    with pytest.raises(ConfigError, match=match):
        MemoryScaleConfig(**changes)


def test_sizes_parse_from_the_command_line_form():
    assert parse_sizes("1000,10000,100000") == (1000, 10000, 100000)
    with pytest.raises(ConfigError, match="--sizes: expected comma-separated store sizes"):
        parse_sizes("1e3")
    with pytest.raises(ConfigError, match="--sizes: expected store sizes >= 1"):
        parse_sizes("5,0")
