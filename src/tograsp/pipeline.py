"""The one module that wires the stages into a decision.

``select_grasp`` runs, for one observation and instruction: instruction parsing ->
object isolation -> part candidates and task-region selection -> grasp proposal ->
task-region filter -> camera->base -> reachability gate -> optional arm feasibility
-> descriptors and the numbered overlay -> critic -> pre-grasps, and returns the
ranked grasps with a :class:`DecisionRecord` that holds every stage's output,
timing, prompts, raw model replies and fallbacks. Execution is separate
(:func:`tograsp.execution.execute_ranked`) so that the caller chooses the robot.

The two ablation switches of the structured-critic paper are options, not forks:
``semantic_isolation`` (off: the task region is the whole object) and ``critic``
(off: the best reachable proposal score). Groups A-D are their four combinations.
Offline defaults: the rule parser and rule critic of :mod:`tograsp.reasoning` and the
geometric part cues of :mod:`tograsp.perception.parts`; ``critic_backend="vlm"`` asks
an OpenAI-compatible VLM instead (the client is passed in, never configured here).
With several object candidates, the rule reasoner picks the target by its coarse shape
and size against its knowledge of the named object (a cue, not recognition; it declines
when no candidate clearly fits, and the record says so), or the VLM reasoner picks it
among the numbered object candidates.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tograsp.core.config import config_to_mapping
from tograsp.core.decision_record import DecisionRecord, FinalGrasp, StageRecord, observation_hashes
from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import gripper_preset
from tograsp.core.observation import Observation
from tograsp.core.records import Candidates, Decision, Descriptor, TaskSpec
from tograsp.grasping.antipodal import AntipodalConfig, AntipodalProposer
from tograsp.grasping.descriptors import DescriptorConfig, describe_grasps, descriptor_table
from tograsp.grasping.kinematics import ArmFeasibilityConfig, arm_preset, check_arm_feasibility
from tograsp.grasping.overlay import draw_candidate_overlay, overlay_crop_box
from tograsp.grasping.reachability import ReachabilityConfig, apply_gate, check_reachable
from tograsp.grasping.region import RegionFilterConfig, filter_by_region
from tograsp.perception.marks import draw_marks, draw_marks_zoomed, whiten_background
from tograsp.perception.parts import PartsConfig, clear_of, geometric_parts, measure_object
from tograsp.perception.tabletop import TabletopSegmenterConfig, segment_tabletop
from tograsp.reasoning.critic import vlm_critic
from tograsp.reasoning.objects import ObjectSize, select_object
from tograsp.reasoning.parse import parse_instruction
from tograsp.reasoning.rule_critic import RuleCriticConfig, rule_critic
from tograsp.reasoning.select import PartSelection, select_task_region, select_with_exemplar
from tograsp.reasoning.vlm_client import ChatClient
from tograsp.reasoning.vlm_reasoner import vlm_parse, vlm_select_object, vlm_select_parts

if TYPE_CHECKING:
    from tograsp.memory.retrieval import Recaller

__all__ = ["PipelineConfig", "Selection", "select_grasp"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of the whole decision, one section per stage.

    Attributes
    ----------
    semantic_isolation : bool
        Ablation switch: propose and filter in the task region (off: the whole object).
    critic : bool
        Ablation switch: rank candidates with the critic (off: best reachable score).
    memory : bool
        Ablation switch: recall human-corrected experience before choosing the task
        region (needs a ``recaller`` in :func:`select_grasp`); an activated exemplar's
        part cue replaces the rule reasoner's.
    critic_backend : {"rule", "vlm"}
        The critic: the offline rule critic, or a VLM through the ``client`` given to
        :func:`select_grasp`.
    reasoner_backend : {"rule", "vlm"}
        Instruction parsing and part selection: the offline rule reasoner, or the VLM
        (Set-of-Marks part choice) through ``client``, falling back to the rules on an
        unusable reply.
    rule_critic : RuleCriticConfig
        Thresholds of the rule critic.
    parts : PartsConfig
        Geometric part cues (used when either switch is on).
    region_clearance_m : float
        With semantic isolation, the task region keeps only points at least this far
        from the parts to keep free (the Franka hand's palm reaches 3 cm around the grasp
        centre, plus 2 cm); 0 keeps the whole grasp part.
    fragment_gap_m : float
        When the rule reasoner picks a target among several object candidates, small
        candidates (under a third of its pixels) within this distance of it are taken as
        pieces of it split by hidden parts (a kettle's handle behind its body).
    tool_grip_band_m : float or None
        For elongated objects (tools) with a part to keep free, the task region also
        keeps only points within ``region_clearance_m + tool_grip_band_m`` of that part:
        the handle next to the working end, where a heavy head twists the grip least.
        None keeps the whole cleared handle.
    gripper : str
        Gripper preset (:data:`tograsp.core.gripper.GRIPPER_PRESETS`).
    segmenter : TabletopSegmenterConfig
        Object isolation.
    proposer : str
        Grasp proposer backend (``"antipodal"``; others through :func:`tograsp.backends.registry`).
    antipodal : AntipodalConfig
        Settings of the antipodal proposer (its gripper is overridden by ``gripper``).
    region : RegionFilterConfig
        Task-region filter.
    reachability : ReachabilityConfig
        Workspace and reachability gate (its base frame must match the observation's).
    arm : str or None
        Arm preset for the IK feasibility check (``"ur5e"``, ``"tm5_700"``, ``"panda"``); None skips it.
    arm_feasibility : ArmFeasibilityConfig
        IK settings.
    descriptors : DescriptorConfig
        Descriptor thresholds.
    max_candidates : int
        Most candidates described, drawn and offered to the decision (best scores first).
    pregrasp_offset_m : float
        Retreat of the pre-grasp along the approach, metres.
    overlay_zoom : bool
        Zoom the numbered overlay on the object and its candidates (the crop, in
        full-image pixels, is recorded in the ``describe`` stage).
    """

    semantic_isolation: bool = False
    critic: bool = False
    memory: bool = False
    critic_backend: str = "rule"
    reasoner_backend: str = "rule"
    rule_critic: RuleCriticConfig = field(default_factory=RuleCriticConfig)
    parts: PartsConfig = field(default_factory=PartsConfig)
    region_clearance_m: float = 0.05
    fragment_gap_m: float = 0.03
    tool_grip_band_m: float | None = 0.08
    gripper: str = "franka"
    segmenter: TabletopSegmenterConfig = field(default_factory=TabletopSegmenterConfig)
    proposer: str = "antipodal"
    antipodal: AntipodalConfig = field(default_factory=AntipodalConfig)
    region: RegionFilterConfig = field(default_factory=RegionFilterConfig)
    reachability: ReachabilityConfig = field(default_factory=ReachabilityConfig)
    arm: str | None = None
    arm_feasibility: ArmFeasibilityConfig = field(default_factory=ArmFeasibilityConfig)
    descriptors: DescriptorConfig = field(default_factory=DescriptorConfig)
    max_candidates: int = 10
    pregrasp_offset_m: float = 0.10
    overlay_zoom: bool = True

    def __post_init__(self) -> None:
        for name in ("critic_backend", "reasoner_backend"):
            if getattr(self, name) not in ("rule", "vlm"):
                raise ConfigError(describe(f"PipelineConfig.{name}", "'rule' or 'vlm'", repr(getattr(self, name))))
        if self.max_candidates < 1:
            raise ConfigError(describe("PipelineConfig.max_candidates", "an integer >= 1", self.max_candidates))
        gripper_preset(self.gripper)


@dataclass(frozen=True, eq=False)
class Selection:
    """The outcome of one decision.

    Attributes
    ----------
    record : DecisionRecord
        The auditable record (every stage).
    candidates_base : GraspSet
        The described candidates in the base frame, in ID order.
    descriptors : tuple of Descriptor
        One per candidate; ``descriptors[i].id`` is the ID drawn on the overlay.
    decision : Decision
        Ranked IDs and who decided.
    ranked : tuple of FinalGrasp
        The grasps to try, most preferred first, with pre-grasps (all inside the workspace).
    overlay : numpy.ndarray of uint8, shape (H, W, 3)
        The numbered candidate image.
    object_mask : numpy.ndarray of bool, shape (H, W)
        The isolated object region.
    parts : Candidates or None
        The part candidates (labels are geometric cues), when either switch is on.
    region_mask : numpy.ndarray of bool, shape (H, W)
        The task region grasps were proposed in and filtered by.
    part_region_mask : numpy.ndarray of bool, shape (H, W)
        The grasp part as grounded (the chosen part candidates), before the region was
        kept clear of the parts to avoid; the whole object with isolation off.
    """

    record: DecisionRecord
    candidates_base: GraspSet
    descriptors: tuple[Descriptor, ...]
    decision: Decision
    ranked: tuple[FinalGrasp, ...]
    overlay: NDArray[np.uint8]
    object_mask: NDArray[np.bool_]
    parts: Candidates | None = None
    region_mask: NDArray[np.bool_] | None = None
    part_region_mask: NDArray[np.bool_] | None = None

    @property
    def final_grasp(self) -> FinalGrasp | None:
        """The first grasp to execute, if any candidate survived."""
        return self.ranked[0] if self.ranked else None


class _Stages:
    """Collects StageRecords with timings."""

    def __init__(self) -> None:
        self.records: list[StageRecord] = []

    @contextmanager
    def stage(self, name: str, backend: str) -> Iterator[dict[str, Any]]:
        slot: dict[str, Any] = {"output": {}, "fallback_reason": None, "prompts": (), "raw_replies": (),
                                "backend": backend}
        started = time.perf_counter()
        yield slot
        self.records.append(StageRecord(name, slot["backend"], time.perf_counter() - started, slot["output"],
                                        tuple(slot["prompts"]), tuple(slot["raw_replies"]),
                                        fallback_reason=slot["fallback_reason"]))


def _proposer(config: PipelineConfig) -> Callable[[Observation, NDArray[np.bool_] | None], GraspSet]:
    if config.proposer == "antipodal":
        return AntipodalProposer(dataclasses.replace(config.antipodal, gripper=config.gripper)).propose
    from tograsp.backends import registry

    return registry("grasp_proposer").create(config.proposer).propose


def select_grasp(observation: Observation, instruction: str, config: PipelineConfig | None = None, *,
                 client: ChatClient | None = None, recaller: Recaller | None = None) -> Selection:
    """Choose ranked grasps for one observation and instruction (see the module docstring).

    Parameters
    ----------
    observation : Observation
        RGB-D frame with intrinsics and ``T_base_from_cam``.
    instruction : str
        The task sentence.
    config : PipelineConfig, optional
    client : ChatClient, optional
        The VLM for ``critic_backend="vlm"`` (for example
        ``OpenAICompatibleClient(VLMConfig.from_env())``); required then, unused otherwise.
    recaller : Recaller, optional
        Experience retrieval (:class:`tograsp.memory.retrieval.Recaller`) for ``memory=True``.

    Returns
    -------
    Selection
        Never contains a grasp outside the configured workspace.

    Raises
    ------
    ConfigError
        If the gate's base frame differs from the observation's, or the VLM critic has no client.
    InputError
        If a rule-based stage is on and the instruction names no object the rule reasoner knows.
    """
    cfg = config or PipelineConfig()
    if cfg.reachability.base_frame != observation.base_frame:
        raise ConfigError(describe("reachability.base_frame", f"the observation's base frame "
                                   f"{observation.base_frame!r}", repr(cfg.reachability.base_frame)))
    use_vlm = (cfg.critic and cfg.critic_backend == "vlm") or cfg.reasoner_backend == "vlm"
    if cfg.memory and recaller is None:
        raise ConfigError(describe("recaller", "a tograsp.memory.retrieval.Recaller for memory=True", None,
                                   "Open an ExperienceStore and pass recaller=Recaller(store, text, image)."))
    if use_vlm and client is None:
        raise ConfigError(describe("client", "a ChatClient for critic_backend='vlm' or reasoner_backend='vlm'", None,
                                   "Pass client=OpenAICompatibleClient(VLMConfig.from_env()), or use the rule critic."))
    gripper = gripper_preset(cfg.gripper)
    stages = _Stages()
    notes: list[str] = []
    needs_task = cfg.semantic_isolation or (cfg.critic and cfg.critic_backend == "rule")

    with stages.stage("parse", "rule") as slot:
        task: TaskSpec | None
        try:
            if cfg.reasoner_backend == "vlm":
                assert client is not None
                step = vlm_parse(client, instruction)
                task = step.result
                slot.update(backend=client.name, prompts=step.prompts, raw_replies=step.raw_replies,
                            fallback_reason=step.fallback_reason)
                slot["output"] = {"task": task, "problems": list(step.problems)}
            else:
                task = parse_instruction(instruction)
                slot["output"] = {"task": task}
        except InputError as exc:
            if needs_task:
                raise
            task = None
            slot["output"] = {"task": None}
            slot["fallback_reason"] = f"instruction not parsed ({exc}); no stage here needs it"

    with stages.stage("objects", "tabletop") as slot:
        segmentation = segment_tabletop(observation, cfg.segmenter)
        object_mask = segmentation.objects_mask
        objects = segmentation.objects
        target_mask = objects.masks[0] if len(objects) else object_mask
        slot["output"] = {"objects": len(objects), "object_pixels": int(object_mask.sum()),
                          "region": "every object candidate standing on the table"}
        if not object_mask.any():
            slot["fallback_reason"] = "nothing stands on the table; proposing on the whole scene"
            notes.append("no object was isolated")
        elif len(objects) > 1 and cfg.reasoner_backend == "vlm" and client is not None:
            marks = draw_marks(observation.rgb, objects)
            step = vlm_select_object(client, task, instruction, objects, marks)
            target_mask = object_mask = objects.mask_of(step.result)
            slot.update(backend=f"tabletop+{client.name}", prompts=step.prompts, raw_replies=step.raw_replies,
                        fallback_reason=step.fallback_reason)
            slot["output"].update(target_id=int(step.result), region=f"object candidate {step.result}",
                                  problems=list(step.problems), object_pixels=int(object_mask.sum()))
        elif len(objects) > 1 and task is not None:
            sizes = []
            for cid, mask in zip(objects.ids, objects.masks, strict=True):
                try:
                    size = measure_object(observation, mask, _table_z(observation, segmentation), cfg.parts)
                    sizes.append(ObjectSize(int(cid), size.shape, size.height_m, size.length_m))
                except InputError:
                    sizes.append(ObjectSize(int(cid), "upright", 0.0, 0.0))
            choice = select_object(task, sizes)
            slot["output"].update(scores=choice.scores, reasoning=choice.reasoning)
            if choice.target_id is not None:
                target_mask, merged = _with_fragments(observation, objects, choice.target_id, cfg.fragment_gap_m)
                object_mask = target_mask
                slot["output"].update(target_id=choice.target_id, merged_fragments=merged,
                                      region=f"object candidate {choice.target_id}"
                                      + (f" with its fragments {merged}" if merged else ""),
                                      object_pixels=int(object_mask.sum()))
            else:
                slot["fallback_reason"] = (f"{len(objects)} object candidates: {choice.reasoning}; the region is all "
                                           "of them and the parts are read on the largest (a VLM reasoner picks the "
                                           "target among numbered objects)")
    table_z, top_z = _table_and_top_z(observation, segmentation, object_mask)

    parts: Candidates | None = None
    region_mask = part_region = object_mask
    if cfg.semantic_isolation or cfg.critic or cfg.memory:
        with stages.stage("parts", "geometric-cues+rule") as slot:
            parts, region_mask, part_region, slot["output"], slot["fallback_reason"] = _parts_stage(
                observation, target_mask if object_mask.any() else None, object_mask, table_z, task, cfg, recaller,
                stages, instruction, client, slot)
            if slot["output"].get("selection") is not None and slot["output"]["selection"].source != "rule":
                slot["backend"] = f"geometric-cues+{slot['output']['selection'].source}"
    else:
        with stages.stage("parts", "none") as slot:
            slot["output"] = {"task_region": "whole object (semantic isolation off)"}

    with stages.stage("propose", cfg.proposer) as slot:
        seeds = region_mask if region_mask.any() else (object_mask if object_mask.any() else None)
        grasps_cam = _proposer(cfg)(observation, seeds)
        slot["output"] = {"grasps": len(grasps_cam),
                          "seed_region": "task region" if cfg.semantic_isolation else "whole object",
                          "best_score": float(grasps_cam.scores.max()) if len(grasps_cam) else None}

    with stages.stage("filter", "region+reachability") as slot:
        if region_mask.any():
            region = filter_by_region(grasps_cam, observation, region_mask, object_mask, cfg.region)
            grasps_cam, region_note = region.grasps, region.note
            if region.policy_applied:
                slot["fallback_reason"] = region.note
        else:
            region_note = "no task region; region filter skipped"
        grasps_base = grasps_cam.transformed(observation.T_base_from_cam, observation.base_frame)
        reachable, gate = apply_gate(grasps_base, cfg.reachability)
        rejected_reasons = [r for r in gate.reasons if r is not None]
        slot["output"] = {"region": region_note, "in_region": len(grasps_base), "reachable": len(reachable),
                          "gate_rejections": rejected_reasons[:20]}
        reachable = reachable.sorted_by_score()

    if cfg.arm is not None:
        with stages.stage("arm_feasibility", cfg.arm) as slot:
            reachable, slot["output"] = _arm_stage(reachable, gripper, cfg)

    candidates = reachable.subset(np.arange(min(len(reachable), cfg.max_candidates)))
    with stages.stage("describe", "descriptors") as slot:
        descriptors = describe_grasps(candidates, observation, table_z, top_z, parts, cfg.descriptors)
        crop = None
        if cfg.overlay_zoom and descriptors:
            v, u = np.nonzero(object_mask)
            anchors = np.vstack([np.array([d.pixel_uv for d in descriptors]), np.stack([u, v], axis=1)])
            crop = overlay_crop_box(anchors, (observation.width, observation.height))
        table = descriptor_table(descriptors)
        critic_image = draw_candidate_overlay(observation, candidates, descriptors, gripper, None, crop=crop)
        slot["output"] = {"table_z_m": table_z, "object_top_z_m": top_z, "candidates": table,
                          "overlay_crop_px": None if crop is None else list(crop)}

    with stages.stage("critic", "geometric:best-score") as slot:
        decision, slot["output"] = _decide(cfg, task, instruction, descriptors, table, critic_image, client, slot,
                                           top_z - table_z)
        if not decision.ranked_ids and slot["fallback_reason"] is None:
            slot["fallback_reason"] = decision.fallback_reason or "no reachable candidate; nothing to execute"

    overlay = draw_candidate_overlay(observation, candidates, descriptors, gripper,
                                     highlight_id=decision.selected_id, crop=crop)
    decision.check_ids({d.id for d in descriptors})  # the critic may only pick IDs the geometry produced
    by_id = {d.id: i for i, d in enumerate(descriptors)}
    ranked_poses = candidates.subset([by_id[i] for i in decision.ranked_ids])
    check_reachable(ranked_poses, cfg.reachability)  # the last gate: nothing outside ever leaves
    pre = ranked_poses.pregrasp_poses(cfg.pregrasp_offset_m)
    ranked = tuple(FinalGrasp(cid, ranked_poses.poses[k], pre[k], float(ranked_poses.widths_m[k]),
                              observation.base_frame) for k, cid in enumerate(decision.ranked_ids))
    record = DecisionRecord(
        instruction=instruction,
        input_hashes=observation_hashes(observation, instruction),
        config=config_to_mapping(cfg),
        stages=tuple(stages.records),
        final_grasp=ranked[0] if ranked else None,
        notes=tuple(notes),
    )
    return Selection(record, candidates, descriptors, decision, ranked, overlay, object_mask, parts, region_mask,
                     part_region)


def _parts_stage(observation: Observation, target: NDArray[np.bool_] | None, object_mask: NDArray[np.bool_],
                 table_z: float,
                 task: TaskSpec | None, cfg: PipelineConfig, recaller: Recaller | None = None,
                 stages: _Stages | None = None, instruction: str = "", client: ChatClient | None = None,
                 slot: dict[str, Any] | None = None
                 ) -> tuple[Candidates | None, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any], str | None]:
    """Part candidates of the largest object, the grasp part chosen among them, and the task region.

    Returns ``(parts, region, part_region, output, fallback_reason)``: ``part_region`` is the
    union of the chosen part candidates, ``region`` the same kept clear of the parts to avoid.
    """
    if target is None:
        return None, object_mask, object_mask, {"task_region": "whole scene (no object)"}, "no object to cut into parts"
    try:
        found = geometric_parts(observation, target, table_z, cfg.parts)
    except InputError as exc:
        return None, object_mask, object_mask, {"task_region": "whole object"}, f"no part candidates ({exc})"
    parts = found.candidates
    output: dict[str, Any] = {
        "object_shape": found.shape, "object_height_m": found.height_m, "elongation": round(found.elongation, 3),
        "candidates": [{"id": int(i), "label": cue.label, "points": cue.points,
                        "extent_across_m": round(cue.extent_across_m, 4), "height_m": round(cue.height_m, 4)}
                       for i, cue in zip(parts.ids, found.cues, strict=True)],
    }
    recall = None
    if cfg.memory and recaller is not None and stages is not None:
        with stages.stage("recall", f"experience:{recaller.text_embedder.name}") as recall_slot:
            target_name = task.target_object if task is not None else ""
            recall = recaller.recall(instruction, target_name, observation.rgb, target, found.shape, found.elongation)
            exemplar = recall.experience
            recall_slot["output"] = {
                "level": recall.level, "activated": recall.activated, "reason": recall.reason,
                "text_similarity": recall.text_similarity, "image_similarity": recall.image_similarity,
                "instance_distance": _finite(recall.instance_distance),
                "scores": [{k: _finite(v) for k, v in row.items()} for row in recall.candidates],
                "experience": None if exemplar is None else {
                    "experience_id": exemplar.experience_id, "instruction": exemplar.instruction,
                    "target_object": exemplar.target_object, "part_cue": exemplar.part_cue,
                    "part_role": exemplar.part_role, "reasoning": exemplar.reasoning, "source": exemplar.source},
            }
            if not recall.activated:
                recall_slot["fallback_reason"] = f"{recall.reason}; the reasoner's own knowledge is used"
    if not cfg.semantic_isolation:
        output["task_region"] = "whole object (semantic isolation off; parts only label the descriptors)"
        return parts, object_mask, object_mask, output, None
    if (task is None and not (recall and recall.activated)) or len(parts) == 0:
        output["task_region"] = "whole object"
        return parts, object_mask, object_mask, output, "no task or no part candidates; region = whole object"
    exemplar = recall.experience if recall is not None and recall.activated else None
    if cfg.reasoner_backend == "vlm" and client is not None:
        example = None if exemplar is None else (f"for {exemplar.instruction!r} the right part to "
                                                 f"{exemplar.part_role} was the {exemplar.part_cue!r}"
                                                 f" ({exemplar.reasoning})")
        v, u = np.nonzero(parts.masks.any(axis=0))
        marks = draw_marks_zoomed(whiten_background(observation.rgb, object_mask), parts,
                                  overlay_crop_box(np.stack([u, v], axis=1), (observation.width, observation.height)))
        step = vlm_select_parts(client, task, instruction, parts, marks, example)
        choice = step.result
        if slot is not None:
            slot.update(prompts=step.prompts, raw_replies=step.raw_replies, backend=f"geometric-cues+{client.name}")
        output["problems"] = list(step.problems)
        if step.fallback_reason:
            choice = PartSelection(choice.grasp_ids, choice.avoid_ids, choice.region_ids, choice.reasoning,
                                   choice.source, step.fallback_reason)
    elif exemplar is not None:
        choice = select_with_exemplar(task, parts, exemplar.part_cue, exemplar.part_role,
                                      f"experience:{exemplar.experience_id[:8]}", exemplar.reasoning)
    else:
        assert task is not None
        choice = select_task_region(task, parts)
    region = parts.masks[[i - parts.first_id for i in choice.region_ids]].any(axis=0) if choice.region_ids \
        else object_mask
    output.update({"selection": choice, "task_region": f"part candidates {list(choice.region_ids)}",
                   "region_pixels": int(region.sum())})
    if not region.any():
        return parts, object_mask, object_mask, output, "the selected region is empty; region = whole object"
    fallback, part_region = choice.fallback_reason, region
    if choice.avoid_ids and cfg.region_clearance_m > 0:
        avoid = parts.masks[[i - parts.first_id for i in choice.avoid_ids]].any(axis=0)
        cleared = clear_of(observation, region, avoid, cfg.region_clearance_m)
        output["region_pixels_clear"] = int(cleared.sum())
        if found.shape == "elongated" and cfg.tool_grip_band_m is not None:
            band = clear_of(observation, region, avoid, cfg.region_clearance_m,
                            cfg.region_clearance_m + cfg.tool_grip_band_m)
            output["region_pixels_band"] = int(band.sum())
            if band.sum() >= cfg.parts.min_part_points:
                cleared = band
        if cleared.sum() >= cfg.parts.min_part_points:
            region = cleared
            output["task_region"] += (f", farther than {cfg.region_clearance_m * 100:.0f} cm from "
                                      f"{list(choice.avoid_ids)}")
        else:
            note = (f"no region point is {cfg.region_clearance_m * 100:.0f} cm from the parts to keep free; "
                    "the whole grasp part is kept")
            fallback = f"{fallback}; {note}" if fallback else note
    return parts, region, part_region, output, fallback


def _finite(value: Any) -> Any:
    """None for an infinite float (JSON has no infinity), the value otherwise."""
    return None if isinstance(value, float) and not np.isfinite(value) else value


def _arm_stage(reachable: GraspSet, gripper, cfg: PipelineConfig) -> tuple[GraspSet, dict[str, Any]]:
    shortlist = reachable.subset(np.arange(min(len(reachable), 3 * cfg.max_candidates)))
    if not len(shortlist):
        return shortlist, {"checked": 0, "feasible": 0}
    feasibility = check_arm_feasibility(shortlist, arm_preset(cfg.arm), gripper.tcp_from_base_m, cfg.arm_feasibility)
    output = {
        "checked": len(shortlist), "feasible": int(feasibility.feasible.sum()),
        "per_grasp": [
            {"feasible": bool(ok), "reason": reason,
             "grasp_residual_mm": float(gp * 1000), "grasp_residual_deg": float(np.degrees(go)),
             "pregrasp_residual_mm": float(pp * 1000), "pregrasp_residual_deg": float(np.degrees(po))}
            for ok, reason, gp, go, pp, po in zip(
                feasibility.feasible, feasibility.reasons, feasibility.grasp_position_residual_m,
                feasibility.grasp_orientation_residual_rad, feasibility.pregrasp_position_residual_m,
                feasibility.pregrasp_orientation_residual_rad, strict=True)
        ],
    }
    return shortlist.subset(np.flatnonzero(feasibility.feasible)), output


def _decide(cfg: PipelineConfig, task: TaskSpec | None, instruction: str, descriptors: tuple[Descriptor, ...],
            table: list[dict], image: NDArray[np.uint8], client: ChatClient | None, slot: dict[str, Any],
            object_height_m: float) -> tuple[Decision, dict[str, Any]]:
    """The critic stage: group A's best score, the rule critic, or the VLM critic."""
    if not cfg.critic:
        ranked_ids = tuple(d.id for d in sorted(descriptors, key=lambda d: (-d.score, d.id)))
        decision = Decision(ranked_ids, ranked_ids[0] if ranked_ids else None,
                            functional_constraint="none (critic off)",
                            kinematic_analysis="candidates ranked by proposal score",
                            reasoning="the critic is disabled; the best reachable proposal score is taken",
                            source="geometric:best-score")
        return decision, {"decision": decision}
    if not descriptors:
        slot["backend"] = cfg.critic_backend
        return Decision((), None, source=cfg.critic_backend), {"decision": None, "note": "no candidate to judge"}
    if cfg.critic_backend == "rule":
        assert task is not None  # parse raised otherwise
        slot["backend"] = "rule"
        result = rule_critic(task, descriptors, cfg.rule_critic, object_height_m)
        if result.decision.fallback_reason:
            slot["fallback_reason"] = result.decision.fallback_reason
        return result.decision, {"decision": result.decision, "audit": list(result.audits)}
    assert client is not None
    slot["backend"] = client.name
    answer = vlm_critic(client, instruction, task, descriptors, table, image)
    slot["prompts"], slot["raw_replies"] = answer.prompts, answer.raw_replies
    if answer.decision.fallback_reason:
        slot["fallback_reason"] = answer.decision.fallback_reason
    return answer.decision, {"decision": answer.decision, "problems": list(answer.problems)}


def _table_z(observation: Observation, segmentation) -> float:
    """Height of the table plane in the base frame (0 without a plane)."""
    from tograsp.core.geometry import transform_points

    if segmentation.table is None:
        return 0.0
    on_plane = -segmentation.table.offset * segmentation.table.normal
    return float(transform_points(observation.T_base_from_cam, on_plane[None])[0, 2])


def _with_fragments(observation: Observation, objects: Candidates, target_id: int, gap_m: float
                    ) -> tuple[NDArray[np.bool_], list[int]]:
    """The target's mask with the small candidates within ``gap_m`` of it (pieces of it split by hidden parts).

    A candidate is a fragment when it has under a third of the target's pixels and its
    nearest point is within ``gap_m`` of the target's points.
    """
    from scipy.spatial import cKDTree

    target = objects.mask_of(target_id).copy()
    _, target_points = observation.points_cam(target)
    if len(target_points) == 0 or gap_m <= 0:
        return target, []
    tree = cKDTree(target_points)
    merged = []
    for cid, mask in zip(objects.ids, objects.masks, strict=True):
        if int(cid) == target_id or mask.sum() >= objects.mask_of(target_id).sum() / 3:
            continue
        _, points = observation.points_cam(mask)
        if len(points) and float(tree.query(points)[0].min()) <= gap_m:
            target |= mask
            merged.append(int(cid))
    return target, merged


def _table_and_top_z(observation: Observation, segmentation, object_mask: NDArray[np.bool_]) -> tuple[float, float]:
    """Table height and object top in the base frame, from the depth (not from any ground truth)."""
    from tograsp.core.geometry import transform_points

    if segmentation.table is not None:
        # a point on the table plane closest to the camera origin, expressed in the base frame
        on_plane = -segmentation.table.offset * segmentation.table.normal
        table_z = float(transform_points(observation.T_base_from_cam, on_plane[None])[0, 2])
    else:
        table_z = 0.0
    if object_mask.any():
        _, points = observation.points_cam(object_mask)
        z = transform_points(observation.T_base_from_cam, points)[:, 2]
        top_z = float(np.percentile(z, 99))
    else:
        top_z = table_z + 0.1
    return table_z, max(top_z, table_z + 0.01)
