"""Hi-RAGrasp's experiment in simulation: 8 tasks x 3 methods in clutter."""

from __future__ import annotations

import pytest

from tograsp.core.errors import InputError

pytest.importorskip("mujoco")

from tograsp.bench.s2 import PAPER, S2_METHODS, S2_TASKS, S2BenchConfig, run_s2_benchmark  # noqa: E402


def test_the_paper_tasks_and_methods():
    assert S2_TASKS == ("cut", "poke", "scoop", "hammer_nail", "sweep_with_hammer_head", "hang_cup", "brush_oil",
                        "comb")
    assert set(PAPER["grasp_success"]) == set(S2_METHODS)
    assert PAPER["grasp_success"]["with_memory"] == 75.0 and PAPER["task_region_ssr"]["with_memory"] == 90.0


def test_one_scene_per_method_is_decided_executed_judged_and_scored():
    # one correction on tune view 0 whatever the baseline did (the default searches 40 views for failures to fix,
    # which tests/bench/test_s2_sweep.py covers through make_corrections)
    result = run_s2_benchmark(S2BenchConfig(tasks=("scoop",), trials=1, correction_seeds=(0,),
                                            corrections_per_task=None))
    assert S2BenchConfig().corrections_per_task == 2 and len(S2BenchConfig().correction_seeds) == 40
    rows = result["trials"]
    assert [r["method"] for r in rows] == list(S2_METHODS)
    assert len({r["seed"] for r in rows}) == 1 and rows[0]["seed"] >= 1000  # one test-split scene for all three
    assert len(set(rows[0]["families"])) >= 3 and rows[0]["families"][0] == "spoon"  # clutter, the target first
    assert result["config"]["corrections_split"] == "tune" and result["corrections"]
    assert all(c["seed"] < 1000 for c in result["corrections"])  # corrections never come from test scenes
    for row in rows:
        assert 0.0 <= row["iou"] <= 1.0 and row["error"] is None
        assert not row["task_valid"] or (row["executed"] and row["held"])
        assert row["task_valid"] or row["reasons"]  # every failure says why
    memory = next(r for r in rows if r["method"] == "with_memory")
    assert memory["recall"] is not None and memory["recall"]["level"]
    assert next(r for r in rows if r["method"] == "without_memory")["recall"] is None
    for method, summary in result["methods"].items():
        own = [r for r in rows if r["method"] == method]
        assert summary["grasp_success"] == f"{sum(r['task_valid'] for r in own)}/1"
        assert summary["task_region_ssr"] == f"{sum(r['iou'] > 0.5 for r in own)}/1"
        low, high = summary["grasp_success_rate"]["low"], summary["grasp_success_rate"]["high"]
        assert 0.0 <= low <= high <= 1.0
    assert set(result["by_task"]) == {"scoop"}


def test_the_object_mask_method_grounds_the_whole_target():
    result = run_s2_benchmark(S2BenchConfig(tasks=("hammer_nail",), trials=1, methods=("object_mask",
                                                                                          "without_memory")))
    whole, parts = result["trials"]
    # the hammer's handle is part of the object: the whole object overlaps it less than the handle region does
    assert whole["method"] == "object_mask" and parts["method"] == "without_memory"
    assert parts["iou"] > whole["iou"] > 0.0
    assert result["corrections"] == []  # no memory method, no corrections


def test_the_experiences_take_the_configured_image_embedder():
    from tograsp.backends import registry

    if not registry("image_embedder").entry("efficientnet-lite0").availability().available:
        pytest.skip("tograsp[efficientnet] is not installed")
    assert S2BenchConfig().image_embedder == "colour-shape"  # the one retrieval's thresholds were chosen with
    result = run_s2_benchmark(S2BenchConfig(tasks=("scoop",), trials=1, correction_seeds=(0,),
                                            corrections_per_task=None, methods=("with_memory",),
                                            image_embedder="efficientnet-lite0"))
    assert result["config"]["image_embedder"] == "efficientnet-lite0-axis" and result["corrections"]


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"methods": ("anygrasp",)}, "methods"), ({"methods": ()}, "methods"), ({"tasks": ("juggle",)}, "one of"),
    ({"trials": 0}, "trials"), ({"split": "all"}, "split"), ({"correction_seeds": ()}, "correction_seeds"),
    ({"success_iou": 1.0}, "success_iou"), ({"corrections_per_task": 0}, "corrections_per_task"),
])
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(InputError, match=match):
        S2BenchConfig(**kwargs)


def test_the_cli_takes_its_options():
    from tograsp.cli import build_parser

    args = build_parser().parse_args(["bench", "s2", "--trials", "2", "--methods", "object_mask", "--tasks", "comb"])
    assert args.trials == 2 and args.methods == "object_mask" and args.tasks == "comb" and args.split == "test"
