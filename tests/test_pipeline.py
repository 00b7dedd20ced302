"""The group-A pipeline on simulated observations: ranked grasps, gates, the decision record."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from tograsp.core.decision_record import DecisionRecord
from tograsp.core.errors import ConfigError
from tograsp.grasping.reachability import ReachabilityConfig
from tograsp.pipeline import PipelineConfig, select_grasp

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def box_observation():
    from tograsp.sim.world import SceneConfig, SimWorld

    with SimWorld.from_seed(0, "box", scene=SceneConfig(family="box")) as world:
        return world.render("overhead").observation


def test_selection_is_ranked_recorded_and_inside_the_workspace(box_observation):
    selection = select_grasp(box_observation, "pick up the box")
    assert 0 < len(selection.ranked) <= PipelineConfig().max_candidates
    assert [g.candidate_id for g in selection.ranked] == list(selection.decision.ranked_ids)
    assert selection.decision.ranked_ids[0] == selection.final_grasp.candidate_id
    scores = {d.id: d.score for d in selection.descriptors}
    assert [scores[i] for i in selection.decision.ranked_ids] == sorted(scores.values(), reverse=True)
    gate = ReachabilityConfig()
    for grasp in selection.ranked:
        t = grasp.T_base_from_grasp[:3, 3]
        assert gate.min_radius_m <= np.hypot(t[0], t[1]) <= gate.max_radius_m
        back = grasp.T_base_from_grasp[:3, 3] - grasp.T_base_from_pregrasp[:3, 3]
        np.testing.assert_allclose(back, 0.1 * grasp.T_base_from_grasp[:3, 0], atol=1e-9)
    names = [s.name for s in selection.record.stages]
    assert names == ["objects", "parts", "propose", "filter", "describe", "critic"]
    assert selection.overlay.shape == box_observation.rgb.shape
    again = DecisionRecord.from_json(json.loads(json.dumps(selection.record.to_json())))
    assert again.final_grasp.candidate_id == selection.final_grasp.candidate_id
    assert again.stage("describe").output["candidates"][0]["id"] == 1


def test_nothing_outside_the_workspace_leaves(box_observation):
    tight = replace(PipelineConfig(), reachability=ReachabilityConfig(max_radius_m=0.25))
    selection = select_grasp(box_observation, "pick up the box", tight)
    assert selection.ranked == () and selection.final_grasp is None
    assert selection.record.fallbacks["critic"].startswith("no reachable candidate")
    assert selection.record.stage("filter").output["reachable"] == 0


def test_arm_feasibility_stage_runs_and_is_recorded(box_observation):
    selection = select_grasp(box_observation, "pick up the box", replace(PipelineConfig(), arm="ur5e"))
    stage = selection.record.stage("arm_feasibility")
    assert stage.output["checked"] >= stage.output["feasible"] >= len(selection.ranked)
    rows = stage.output["per_grasp"]
    assert len(rows) == stage.output["checked"]
    for row in rows:
        if row["feasible"]:  # never accepted above the IK tolerance (1 mm)
            assert row["grasp_residual_mm"] <= 1.0 and row["pregrasp_residual_mm"] <= 1.0
        else:
            assert row["reason"]


def test_config_checks(box_observation):
    with pytest.raises(ConfigError, match="group A only"):
        PipelineConfig(critic=True)
    with pytest.raises(ConfigError, match="base frame"):
        select_grasp(box_observation, "x", replace(PipelineConfig(), reachability=ReachabilityConfig(
            base_frame="world")))
