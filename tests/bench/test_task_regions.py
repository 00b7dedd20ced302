"""The task-region benchmark (semantic isolation against the grasp part's ground truth)."""

from __future__ import annotations

import pytest

from tograsp.core.errors import InputError

pytest.importorskip("mujoco")

from tograsp.bench.task_regions import TaskRegionBenchConfig, run_task_region_benchmark  # noqa: E402


def test_counts_and_ious_are_consistent():
    result = run_task_region_benchmark(TaskRegionBenchConfig(tasks=("cut", "hammer_nail"), scenes_per_task=1))
    rows = result["trials"]
    assert [r["task"] for r in rows] == ["cut", "hammer_nail"]
    for row in rows:
        assert 0.0 <= row["iou"] <= 1.0 and 0.0 <= row["whole_object_iou"] <= 1.0
        assert row["hidden"] == (row["visible_px"] < 30)
    visible = [r for r in rows if not r["hidden"]]
    assert result["overall"]["samples"] == len(visible)
    assert result["overall"]["success"] == f"{sum(r['iou'] > 0.5 for r in visible)}/{len(visible)}"
    # a knife's handle is its thick end: isolation finds it better than the whole knife does
    cut = result["by_task"]["cut"]
    assert cut["mIoU"] > cut["whole_object_mIoU"]


def test_bad_settings_are_refused():
    with pytest.raises(InputError, match="at least one task"):
        run_task_region_benchmark(TaskRegionBenchConfig(scenes_per_task=0))
