"""The clutter benchmark: instance scores, the scene draw and the target choice."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tograsp.bench.clutter import ClutterBenchConfig, instance_scores
from tograsp.core.errors import InputError
from tograsp.memory.recognition import RecognitionConfig


def _instances() -> np.ndarray:
    truth = np.zeros((20, 30), np.int32)
    truth[2:10, 2:12] = 1  # 80 px
    truth[2:10, 14:24] = 2  # 80 px
    truth[12:14, 2:4] = 3  # 4 px: below min_instance_px, not scored
    return truth


def test_a_perfect_segmentation_finds_every_scored_instance():
    truth = _instances()
    masks = np.stack([truth == 1, truth == 2])
    scores = instance_scores(masks, truth, min_instance_px=10)
    assert scores["instances"] == 2 and scores["found"] == 2
    assert scores["ious"] == {1: 1.0, 2: 1.0} and scores["under"] == 0 and scores["over"] == 0


def test_one_candidate_over_two_instances_is_an_under_segmentation():
    truth = _instances()
    merged = (truth == 1) | (truth == 2)
    scores = instance_scores(merged[None], truth, min_instance_px=10)
    assert scores["under"] == 1 and scores["found"] == 1 - 1  # IoU 0.5 each: not above the threshold
    assert scores["ious"][1] == pytest.approx(0.5)


def test_an_instance_cut_in_two_is_an_over_segmentation():
    truth = _instances()
    left, right = truth == 1, truth == 1
    left = left.copy()
    right = right.copy()
    left[:, 7:] = False
    right[:, :7] = False
    scores = instance_scores(np.stack([left, right, truth == 2]), truth, min_instance_px=10)
    assert scores["over"] == 1 and scores["under"] == 0
    assert scores["found"] == 1  # instance 2 only; the halves are 0.5 each at best


def test_no_candidates_find_nothing():
    truth = _instances()
    scores = instance_scores(np.zeros((0, *truth.shape), bool), truth, min_instance_px=10)
    assert scores["found"] == 0 and scores["ious"] == {1: 0.0, 2: 0.0}


@pytest.mark.parametrize("changes", [{"split": "train"}, {"scenes": 0}, {"min_categories": 7},
                                     {"tasks": ("no_such_task",)}])
def test_bad_settings_are_refused(changes):
    with pytest.raises(InputError):
        ClutterBenchConfig(**changes)


def test_the_benchmark_scores_both_readings_of_each_scene():
    pytest.importorskip("mujoco")
    from tograsp.bench.clutter import run_clutter_benchmark

    result = run_clutter_benchmark(ClutterBenchConfig(split="test", scenes=2, tasks=("pour_kettle", "cut")))
    rows = result["trials"]
    assert [r["task"] for r in rows] == ["pour_kettle", "cut"]
    assert all(len(set(r["families"])) >= 3 and 4 <= len(r["families"]) <= 6 for r in rows)
    assert all(r["seed"] >= 1000 for r in rows)  # the test split's seeds
    for variant in ("before", "after"):
        entries = [r[variant] for r in rows]
        found = sum(e["found"] for e in entries)
        scored = sum(len(e["instance_ious"]) for e in entries)
        assert result["instances"][variant]["found"] == f"{found}/{scored}"
        assert result["target_choice"][variant]["correct"] == f"{sum(e['correct'] for e in entries)}/2"
        for e in entries:
            assert e["correct"] == (e["chose"] and e["iou"] > 0.5)
            assert (e["chosen_family"] is None) == (not e["chose"])
    assert result["config"]["segmenter"]["after"]["split"] is True
    assert result["config"]["segmenter"]["before"]["split"] is False
    json.dumps(result)  # JSON-ready


@pytest.fixture
def fresh_backends():
    from tograsp.backends import reset_registries

    reset_registries()
    yield
    reset_registries()


def test_another_segmenter_is_read_once_and_named_after_itself(fresh_backends):
    pytest.importorskip("mujoco")
    from tograsp.backends import registry
    from tograsp.bench.clutter import run_clutter_benchmark
    from tograsp.perception.tabletop import TabletopSegmenter
    from tograsp.pipeline import PipelineConfig

    calls = []

    class LargestOnly(TabletopSegmenter):  # a plug-in: the tabletop's largest candidate only
        def segment(self, observation):
            calls.append(1)
            found = super().segment(observation)
            objects = found.objects
            kept = type(objects)(objects.masks[:1], objects.labels[:1], objects.scores[:1], objects.methods[:1],
                                 kind="object")
            return type(found)(kept, found.table, found.above_table)

    registry("object_segmenter").register("test-largest", LargestOnly)
    from tograsp.cli import main

    assert main(["bench", "clutter", "--split", "test", "--scenes", "1", "--segmenter", "test-largest",
                 "--instances-only", "--json"]) == 0
    assert len(calls) == 1  # instances only: no objects stage
    calls.clear()
    result = run_clutter_benchmark(ClutterBenchConfig(split="test", scenes=1, tasks=("pour_kettle",),
                                                      pipeline=PipelineConfig(object_segmenter="test-largest")))
    assert list(result["instances"]) == list(result["target_choice"]) == ["test-largest"]
    row = result["trials"][0]
    assert set(row) == {"task", "seed", "families", "test-largest"} and row["test-largest"]["candidates"] == 1
    assert len(calls) == 2  # the instances, then the pipeline's objects stage
    assert result["config"]["object_segmenter"] == "test-largest"
    json.dumps(result)


def test_taught_exemplars_recognise_the_target_and_are_scored_like_the_choice():
    pytest.importorskip("mujoco")
    from tograsp.bench.clutter import run_clutter_benchmark

    result = run_clutter_benchmark(ClutterBenchConfig(split="test", scenes=2, tasks=("pour_kettle", "hammer_nail"),
                                                      taught_views=1, taught_embedder="colour-shape"))
    taught = result["taught"]
    assert taught["views_per_family"] == 1 and taught["embedder"].startswith("colour-shape")
    assert taught["temperature"] == RecognitionConfig().temperature
    rows = result["trials"]
    for reading in ("before", "after"):
        entries = [r[reading] for r in rows]
        summary = taught["readings"][reading]
        for key, cue in (("taught", "look"), ("taught_sizes", "look_and_size"),
                         ("taught_shapes", "look_size_and_shape"), ("taught_both", "both_readings")):
            assert summary[cue]["correct"] == f"{sum(e[key]['correct'] for e in entries)}/2"
            assert summary[cue]["chose"] == f"{sum(e[key]['chose'] for e in entries)}/2"
        for e in entries:
            for key in ("taught", "taught_sizes", "taught_shapes", "taught_both"):
                assert e[key]["correct"] == (e[key]["chose"] and e[key]["iou"] > 0.5)
            for key in ("taught", "taught_sizes", "taught_shapes"):
                assert len(e[key]["labels"]) == e["candidates"]  # one label per candidate of this reading
            # both readings: this reading's candidates and the other's it does not repeat, the ceiling no lower
            assert len(e["taught_both"]["labels"]) >= e["candidates"]
            assert e["taught_both"]["ceiling"] >= e["taught_shapes"]["ceiling"]
            assert "look and size" in e["taught_sizes"]["reason"] and "look and size" not in e["taught"]["reason"]
            assert "shape" not in e["taught_sizes"]["reason"]
            assert "look, size and shape" in e["taught_shapes"]["reason"]  # every candidate and view has depth
        # the pipeline's order: the reasoner where it chooses, the look and size where it declines
        for key, row in (("taught_sizes", "reasoner_then_look_and_size"),
                         ("taught_shapes", "reasoner_then_look_size_and_shape"),
                         ("taught_both", "reasoner_then_both_readings")):
            fallback = sum(e["correct"] if e["chose"] else e[key]["correct"] for e in entries)
            assert summary[row]["correct"] == f"{fallback}/2"
    assert set(taught["by_task"]) == {"pour_kettle", "hammer_nail"}
    assert set(taught["by_task"]["pour_kettle"]) == {"before", "after"}
    assert run_clutter_benchmark(ClutterBenchConfig(split="test", scenes=1, tasks=("cut",),
                                                    target_choice=False))["taught"] is None
    with pytest.raises(InputError, match="taught_views"):
        ClutterBenchConfig(taught_views=-1)
