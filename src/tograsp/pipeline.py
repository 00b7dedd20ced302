"""The one module that wires the stages into a decision.

``select_grasp`` runs, for one observation and instruction: object isolation ->
grasp proposal -> task-region filter -> camera->base -> reachability gate ->
optional arm feasibility -> descriptors and the numbered overlay -> decision ->
pre-grasps, and returns the ranked grasps with a :class:`DecisionRecord` that
holds every stage's output, timing and fallback. Execution is separate
(:func:`tograsp.execution.execute_ranked`) so that the caller chooses the robot.

Stages implemented so far: the geometric baseline of the structured-critic paper
(group A: semantic isolation off, critic off). The task region is the whole object
isolated by the offline tabletop segmenter (all points standing on the table until
object selection lands); the decision is the best reachable proposal score.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tograsp.core.config import config_to_mapping
from tograsp.core.decision_record import DecisionRecord, FinalGrasp, StageRecord, observation_hashes
from tograsp.core.errors import ConfigError, describe
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import gripper_preset
from tograsp.core.observation import Observation
from tograsp.core.records import Decision, Descriptor
from tograsp.grasping.antipodal import AntipodalConfig, AntipodalProposer
from tograsp.grasping.descriptors import DescriptorConfig, describe_grasps, descriptor_table
from tograsp.grasping.kinematics import ArmFeasibilityConfig, arm_preset, check_arm_feasibility
from tograsp.grasping.overlay import draw_candidate_overlay, overlay_crop_box
from tograsp.grasping.reachability import ReachabilityConfig, apply_gate, check_reachable
from tograsp.grasping.region import RegionFilterConfig, filter_by_region
from tograsp.perception.tabletop import TabletopSegmenterConfig, segment_tabletop

__all__ = ["PipelineConfig", "Selection", "select_grasp"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of the whole decision, one section per stage.

    Attributes
    ----------
    semantic_isolation : bool
        Ablation switch: restrict grasps to the task region (off: the whole object).
        Only ``False`` is implemented in this version.
    critic : bool
        Ablation switch: rank candidates with the critic (off: best reachable score).
        Only ``False`` is implemented in this version.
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
        for switch in ("semantic_isolation", "critic"):
            if getattr(self, switch):
                raise ConfigError(describe(f"PipelineConfig.{switch}", "False in this version (group A only)",
                                           True, "Semantic isolation and the critic land in later versions."))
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
    """

    record: DecisionRecord
    candidates_base: GraspSet
    descriptors: tuple[Descriptor, ...]
    decision: Decision
    ranked: tuple[FinalGrasp, ...]
    overlay: NDArray[np.uint8]
    object_mask: NDArray[np.bool_]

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
        slot: dict[str, Any] = {"output": {}, "fallback_reason": None}
        started = time.perf_counter()
        yield slot
        self.records.append(StageRecord(name, backend, time.perf_counter() - started, slot["output"],
                                        fallback_reason=slot["fallback_reason"]))


def _proposer(config: PipelineConfig) -> Callable[[Observation, NDArray[np.bool_] | None], GraspSet]:
    if config.proposer == "antipodal":
        return AntipodalProposer(dataclasses.replace(config.antipodal, gripper=config.gripper)).propose
    from tograsp.backends import registry

    return registry("grasp_proposer").create(config.proposer).propose


def select_grasp(observation: Observation, instruction: str, config: PipelineConfig | None = None) -> Selection:
    """Choose ranked grasps for one observation and instruction (see the module docstring).

    Parameters
    ----------
    observation : Observation
        RGB-D frame with intrinsics and ``T_base_from_cam``.
    instruction : str
        The task sentence (recorded; group A does not reason about it).
    config : PipelineConfig, optional

    Returns
    -------
    Selection
        Never contains a grasp outside the configured workspace.
    """
    cfg = config or PipelineConfig()
    if cfg.reachability.base_frame != observation.base_frame:
        raise ConfigError(describe("reachability.base_frame", f"the observation's base frame "
                                   f"{observation.base_frame!r}", repr(cfg.reachability.base_frame)))
    gripper = gripper_preset(cfg.gripper)
    stages = _Stages()
    notes: list[str] = []

    with stages.stage("objects", "tabletop") as slot:
        segmentation = segment_tabletop(observation, cfg.segmenter)
        object_mask = segmentation.objects_mask
        slot["output"] = {"objects": len(segmentation.objects), "object_pixels": int(object_mask.sum()),
                          "region": "every object standing on the table (no object selection in this version)"}
        if not object_mask.any():
            slot["fallback_reason"] = "nothing stands on the table; proposing on the whole scene"
            notes.append("no object was isolated")

    with stages.stage("parts", "none") as slot:
        region_mask = object_mask
        slot["output"] = {"task_region": "whole object (semantic isolation off)"}

    with stages.stage("propose", cfg.proposer) as slot:
        grasps_cam = _proposer(cfg)(observation, object_mask if object_mask.any() else None)
        slot["output"] = {"grasps": len(grasps_cam),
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
            shortlist = reachable.subset(np.arange(min(len(reachable), 3 * cfg.max_candidates)))
            if len(shortlist):
                feasibility = check_arm_feasibility(shortlist, arm_preset(cfg.arm), gripper.tcp_from_base_m,
                                                    cfg.arm_feasibility)
                reachable = shortlist.subset(np.flatnonzero(feasibility.feasible))
                slot["output"] = {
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
            else:
                slot["output"] = {"checked": 0, "feasible": 0}

    candidates = reachable.subset(np.arange(min(len(reachable), cfg.max_candidates)))
    with stages.stage("describe", "descriptors") as slot:
        table_z, top_z = _table_and_top_z(observation, segmentation, object_mask)
        descriptors = describe_grasps(candidates, observation, table_z, top_z, None, cfg.descriptors)
        crop = None
        if cfg.overlay_zoom and descriptors:
            v, u = np.nonzero(object_mask)
            anchors = np.vstack([np.array([d.pixel_uv for d in descriptors]), np.stack([u, v], axis=1)])
            crop = overlay_crop_box(anchors, (observation.width, observation.height))
        overlay = draw_candidate_overlay(observation, candidates, descriptors, gripper,
                                         highlight_id=descriptors[0].id if descriptors else None, crop=crop)
        slot["output"] = {"table_z_m": table_z, "object_top_z_m": top_z, "candidates": descriptor_table(descriptors),
                          "overlay_crop_px": None if crop is None else list(crop)}

    with stages.stage("critic", "geometric:best-score") as slot:
        ranked_ids = tuple(d.id for d in sorted(descriptors, key=lambda d: -d.score))
        decision = Decision(ranked_ids, ranked_ids[0] if ranked_ids else None,
                            functional_constraint="none (critic off: group A)",
                            kinematic_analysis="candidates ranked by proposal score",
                            reasoning="the critic is disabled; the best reachable proposal score is taken",
                            source="geometric:best-score")
        slot["output"] = {"decision": decision}
        if not ranked_ids:
            slot["fallback_reason"] = "no reachable candidate; nothing to execute"

    by_id = {d.id: i for i, d in enumerate(descriptors)}
    ranked_poses = candidates.subset([by_id[i] for i in decision.ranked_ids]) if ranked_ids else candidates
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
    return Selection(record, candidates, descriptors, decision, ranked, overlay, object_mask)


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
