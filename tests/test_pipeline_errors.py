"""A decision that fails still leaves its record: every stage made to raise in turn, and execution."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tograsp.backends import clear_backend_cache, registry
from tograsp.cli import main
from tograsp.core.decision_record import read_jsonl
from tograsp.core.errors import InputError, StageError, ToGraspError
from tograsp.pipeline import PipelineConfig, select_grasp

pytest.importorskip("mujoco")

STAGES = ["parse", "objects", "parts", "propose", "filter", "describe", "critic"]


@pytest.fixture(scope="module")
def box_scene(tmp_path_factory):
    from tograsp.io.scene import save_scene
    from tograsp.sim.world import SceneConfig, SimWorld

    with SimWorld.from_seed(0, "box", scene=SceneConfig(family="box")) as world:
        rendered = world.render("overhead")
    path = tmp_path_factory.mktemp("scene") / "scene.npz"
    save_scene(path, rendered.observation, rendered.ground_truth)
    return path, rendered.observation


class _Boom:
    """A backend whose every call raises the given exception."""

    def __init__(self, exc: Exception) -> None:
        self.exc = exc

    def __call__(self, *args, **kwargs):
        raise self.exc


def _break(monkeypatch, stage: str, exc: Exception) -> None:
    """Make ``stage`` raise ``exc``: a failing registered backend where the stage has one, else a patched function."""
    boom = _Boom(exc)
    if stage == "objects":
        monkeypatch.setattr("tograsp.perception.tabletop.TabletopSegmenter.segment", boom)
    elif stage == "parts":
        monkeypatch.setattr("tograsp.perception.parts.GeometricPartProposer.propose_parts", boom)
    elif stage == "propose":
        monkeypatch.setattr("tograsp.grasping.antipodal.AntipodalProposer.propose", boom)
        monkeypatch.setattr("tograsp.grasping.antipodal.AntipodalProposer.propose_with_stats", boom)  # what runs
    elif stage == "parse":
        monkeypatch.setattr("tograsp.reasoning.reasoners.RuleReasoner.parse", boom)
    elif stage == "critic":
        monkeypatch.setattr("tograsp.reasoning.reasoners.RuleCritic.rank", boom)
    else:
        target = {"filter": "apply_gate", "describe": "describe_grasps"}[stage]
        monkeypatch.setattr(f"tograsp.pipeline.{target}", boom)


@pytest.mark.parametrize("stage", STAGES)
def test_each_stage_that_raises_is_recorded_and_select_exits_with_one_line(stage, box_scene, tmp_path, monkeypatch,
                                                                           capsys):
    scene_path, _ = box_scene
    _break(monkeypatch, stage, RuntimeError(f"the {stage} backend broke"))
    out = tmp_path / "run"
    assert main(["select", str(scene_path), "pick up the box", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "StageError" in lines[0] and f"the {stage} backend broke" in lines[0]
    (record,) = list(read_jsonl(out / "decisions.jsonl"))
    names = [s.name for s in record.stages]
    assert names == STAGES[: STAGES.index(stage) + 1]
    assert record.error == {"type": "RuntimeError", "message": f"the {stage} backend broke", "stage": stage}
    failed = record.stages[-1]
    assert failed.error == {"type": "RuntimeError", "message": f"the {stage} backend broke"}
    assert all(s.error is None for s in record.stages[:-1])
    assert record.final_grasp is None


def test_a_tograsp_error_keeps_its_type_and_carries_the_record(box_scene, monkeypatch):
    _, observation = box_scene
    _break(monkeypatch, "propose", InputError("a proposer refused the cloud"))
    with pytest.raises(InputError, match="refused the cloud") as caught:
        select_grasp(observation, "pick up the box", PipelineConfig(semantic_isolation=True, critic=True))
    record = caught.value.record
    assert [s.name for s in record.stages] == ["parse", "objects", "parts", "propose"]
    assert record.error["stage"] == "propose" and record.error["type"] == "InputError"


def test_a_foreign_exception_becomes_a_stage_error_with_its_cause(box_scene, monkeypatch):
    _, observation = box_scene
    _break(monkeypatch, "describe", ZeroDivisionError("division by zero"))
    with pytest.raises(StageError, match="'describe' raised ZeroDivisionError") as caught:
        select_grasp(observation, "pick up the box")
    assert isinstance(caught.value.__cause__, ZeroDivisionError)
    assert caught.value.stage == "describe" and caught.value.record.error["stage"] == "describe"


def test_an_error_before_any_stage_is_recorded_too(box_scene):
    _, observation = box_scene
    from dataclasses import replace

    from tograsp.grasping.reachability import ReachabilityConfig

    wrong = replace(PipelineConfig(), reachability=ReachabilityConfig(base_frame="world"))
    with pytest.raises(ToGraspError, match="base_frame") as caught:
        select_grasp(observation, "pick up the box", wrong)
    assert caught.value.record.stages == () and caught.value.record.error["stage"] == "inputs"


def test_a_registered_failing_backend_is_recorded(box_scene, monkeypatch):
    _, observation = box_scene

    class FailingProposer:
        name = "failing"

        def propose(self, observation, region_mask):
            raise OSError("the weights file is gone")

    proposers = registry("grasp_proposer")
    proposers.register("failing-test", FailingProposer, description="always fails (test)")
    try:
        with pytest.raises(StageError) as caught:
            select_grasp(observation, "pick up the box", PipelineConfig(proposer="failing-test"))
    finally:
        proposers._entries.pop("failing-test")
        clear_backend_cache()
    stage = caught.value.record.stage("propose")
    assert stage.backend == "failing-test" and stage.error["type"] == "OSError"


def test_an_execution_error_is_recorded_as_the_execute_stage(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("the gripper driver crashed")

    monkeypatch.setattr("tograsp.execution.routine.execute_ranked", broken)
    out = tmp_path / "demo"
    # seed 1: a straight travel mug the pipeline does try to grasp (on seed 0's wide tumbler it proposes nothing, so
    # the robot, and its crash, are never reached)
    assert main(["demo", "--out", str(out), "--seed", "1"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "gripper driver crashed" in err
    (record,) = list(read_jsonl(out / "decisions.jsonl"))
    assert [s.name for s in record.stages][-1] == "execute"
    assert record.error["stage"] == "execute" and record.stages[-1].error["type"] == "RuntimeError"
    assert record.final_grasp is not None  # the decision itself was made and is kept


def test_the_partial_record_is_json(box_scene, monkeypatch):
    _, observation = box_scene
    _break(monkeypatch, "filter", RuntimeError("x"))
    with pytest.raises(StageError) as caught:
        select_grasp(observation, "pick up the box")
    data = json.loads(json.dumps(caught.value.record.to_json(), allow_nan=False))
    assert data["error"]["stage"] == "filter" and data["version"] == 2
    assert np.isfinite(data["stages"][-1]["duration_s"])
