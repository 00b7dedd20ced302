"""The clutter target-selection benchmark."""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")

from tograsp.bench.objects import ObjectBenchConfig, run_object_benchmark  # noqa: E402


def test_counts_are_consistent():
    result = run_object_benchmark(ObjectBenchConfig(tasks=("pour_kettle",), scenes_per_task=2))
    rows = result["trials"]
    assert len(rows) == 2 and all(r["objects"] >= 4 for r in rows)  # clutter: 4-6 objects
    for row in rows:
        assert 0.0 <= row["iou"] <= 1.0 and 0.0 <= row["ceiling"] <= 1.0
        assert row["chose"] or row["iou"] == 0.0
    assert result["correct"] == f"{sum(r['iou'] > 0.5 for r in rows)}/2"
