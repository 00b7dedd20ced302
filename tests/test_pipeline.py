"""The pipeline on simulated observations: groups A-D, gates, the rule and VLM critics, the decision record."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from tograsp.core.decision_record import DecisionRecord
from tograsp.core.errors import ConfigError, InputError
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
    assert names == ["parse", "objects", "parts", "propose", "filter", "describe", "critic"]
    assert selection.record.stage("parse").output["task"]["target_object"] == "box"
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
    with pytest.raises(ConfigError, match="critic_backend"):
        PipelineConfig(critic=True, critic_backend="oracle")
    with pytest.raises(ConfigError, match="ChatClient"):
        select_grasp(box_observation, "pick up the box", PipelineConfig(critic=True, critic_backend="vlm"))
    with pytest.raises(InputError, match="known objects"):
        select_grasp(box_observation, "fetch the unicorn", PipelineConfig(semantic_isolation=True))
    unparsed = select_grasp(box_observation, "fetch the unicorn")  # group A needs no parse: recorded, not raised
    assert "instruction not parsed" in unparsed.record.fallbacks["parse"] and unparsed.ranked
    with pytest.raises(ConfigError, match="base frame"):
        select_grasp(box_observation, "x", replace(PipelineConfig(), reachability=ReachabilityConfig(
            base_frame="world")))


def _scene(seed: int, family: str, camera: str = "angled"):
    from tograsp.sim.world import SceneConfig, SimWorld

    with SimWorld.from_seed(seed, family, scene=SceneConfig(family=family)) as world:
        rendered = world.render(camera)
        return rendered.observation, rendered.ground_truth


def _config(observation, **switches) -> PipelineConfig:
    config = PipelineConfig(**switches)
    return replace(config, reachability=replace(config.reachability, base_frame=observation.base_frame))


@pytest.fixture(scope="module")
def hammer_scene():
    return _scene(0, "hammer")


def test_semantic_isolation_keeps_grasps_on_the_handle(hammer_scene):
    observation, truth = hammer_scene
    selection = select_grasp(observation, "Hammer a nail with the hammer.", _config(observation,
                                                                                    semantic_isolation=True))
    parts_stage = selection.record.stage("parts")
    chosen = parts_stage.output["selection"]["grasp_ids"]
    assert chosen and selection.parts is not None
    assert all("narrow" in selection.parts.labels[i - 1] for i in chosen)  # the hammer's handle cue
    region = selection.region_mask
    handle_ids = [pid for pid, name in truth.part_names.items() if name.endswith("/handle")]
    assert np.isin(truth.part_mask[region], handle_ids).mean() > 0.9  # the region is the handle
    assert selection.ranked
    for descriptor in selection.descriptors:  # every candidate's centre projects into the region (dilated)
        u, v = (int(round(c)) for c in descriptor.pixel_uv)
        window = region[max(v - 6, 0): v + 7, max(u - 6, 0): u + 7]
        assert window.any(), descriptor
    assert selection.record.stage("propose").output["seed_region"] == "task region"


def test_rule_critic_rejects_top_grasps_of_a_travel_mug_for_pouring():
    observation, _ = _scene(0, "travel_mug")
    instruction = "Pour water from the travel mug."
    baseline = select_grasp(observation, instruction, _config(observation))
    critic = select_grasp(observation, instruction, _config(observation, critic=True))
    assert critic.decision.source == "rule"
    assert [d.id for d in critic.descriptors] == [d.id for d in baseline.descriptors]  # same pool (isolation off)
    audit = {a["id"]: a for a in critic.record.stage("critic").output["audit"]}
    by_id = {d.id: d for d in critic.descriptors}
    for cid in critic.decision.ranked_ids:
        d = by_id[cid]
        assert audit[cid]["level"] == 3 and d.part_label != "top"
        assert not (d.z_tag == "upper" and d.approach_tilt_deg < 45)
    rejected = [cid for cid, a in audit.items() if a["level"] < 3]
    assert rejected and not set(rejected) & set(critic.decision.ranked_ids)
    assert baseline.decision.selected_id in rejected  # the geometric top-1 is task-invalid here


def _vlm_client(server):
    from tograsp.reasoning.vlm_client import OpenAICompatibleClient, VLMConfig

    return OpenAICompatibleClient(VLMConfig(base_url=server.base_url, model="test-vlm", timeout_s=5.0,
                                            max_retries=0))


def test_vlm_critic_through_a_local_openai_server(hammer_scene, monkeypatch):
    from tests.reasoning.openai_server import FakeOpenAIServer

    for name in ("http_proxy", "HTTP_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(name, raising=False)
    observation, _ = hammer_scene
    config = _config(observation, semantic_isolation=True, critic=True, critic_backend="vlm")
    reply = json.dumps({"functional_constraint": "keep the head free", "kinematic_analysis": "side grasps",
                        "ranked_ids": [2, 99, 1], "reasoning": "2 is on the handle"})
    with FakeOpenAIServer([reply]) as server:
        selection = select_grasp(observation, "Hammer a nail with the hammer.", config, client=_vlm_client(server))
        request = server.requests[0].body
    assert selection.decision.ranked_ids == (2, 1)  # 99 was not a candidate: dropped, and recorded
    assert selection.decision.source == "vlm:test-vlm"
    stage = selection.record.stage("critic")
    assert stage.backend == "vlm:test-vlm" and stage.raw_replies == (reply,)
    assert any("99" in p for p in stage.output["problems"])
    assert "Level 1 - Safety" in stage.prompts[0] and "Hammer a nail" in stage.prompts[1]
    allowed = request["response_format"]["json_schema"]["schema"]["properties"]["ranked_ids"]["items"]["enum"]
    assert allowed == [d.id for d in selection.descriptors]
    user = request["messages"][1]["content"]
    assert user[1]["image_url"]["url"].startswith("data:image/png;base64,")
    assert [g.candidate_id for g in selection.ranked] == [2, 1]


@pytest.mark.parametrize("script", ["I think number two.", (500, b"overloaded")])
def test_vlm_failures_fall_back_to_the_best_score_and_say_why(hammer_scene, monkeypatch, script):
    from tests.reasoning.openai_server import FakeOpenAIServer

    for name in ("http_proxy", "HTTP_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(name, raising=False)
    observation, _ = hammer_scene
    config = _config(observation, critic=True, critic_backend="vlm")
    with FakeOpenAIServer([script]) as server:
        selection = select_grasp(observation, "Hammer a nail with the hammer.", config, client=_vlm_client(server))
    assert selection.decision.source == "fallback:best-score"
    reason = selection.record.fallbacks["critic"]
    assert ("not JSON" in reason) if isinstance(script, str) else ("500" in reason)
    scores = {d.id: d.score for d in selection.descriptors}
    assert selection.decision.selected_id == max(scores, key=scores.get)
