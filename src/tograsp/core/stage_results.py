"""Typed results of the pipeline's stages: what each stage recorded, one frozen dataclass per stage.

Every stage of :func:`tograsp.pipeline.select_grasp` (and the execution that may follow)
returns one of these records. The decision record stores them as JSON, written by
:func:`stage_result_to_json` and read back by :func:`stage_result_from_json`; nothing
else in the library indexes a stage's output by string. Arrays (masks, poses) are not
part of these records: a run folder keeps the masks a correction needs beside the
record (see :mod:`tograsp.outputs`).

Stage name -> result type is :data:`STAGE_RESULT_TYPES`. Version 1 records (before these
types existed) used the same keys for the same values; they are read with unknown keys
ignored and missing ones defaulted.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeAlias, TypeVar

from tograsp.core.config import config_from_mapping
from tograsp.core.errors import ConfigError, FileFormatError, describe
from tograsp.core.records import Decision, PartSelection, TaskSpec
from tograsp.core.serialization import to_jsonable

__all__ = [
    "ParseResult",
    "ObjectsResult",
    "RecalledExperience",
    "RecallResult",
    "PartCandidateInfo",
    "CapacityVerdict",
    "PartsResult",
    "ProposeResult",
    "FilterResult",
    "ArmFeasibilityResult",
    "DescribeResult",
    "CriticResult",
    "ExecuteResult",
    "StageResult",
    "STAGE_RESULT_TYPES",
    "stage_result_to_json",
    "stage_result_from_json",
]

JsonRow: TypeAlias = Mapping[str, Any]


@dataclass(frozen=True)
class ParseResult:
    """Instruction parsing.

    Attributes
    ----------
    task : TaskSpec or None
        The parsed task; None when nothing needed it and it could not be parsed.
    problems : tuple of str
        What was wrong with a model's reply (empty for the rules).
    """

    task: TaskSpec | None = None
    problems: tuple[str, ...] = ()


@dataclass(frozen=True)
class ObjectsResult:
    """Object isolation and the choice of the target.

    Attributes
    ----------
    objects : int
        Number of object candidates standing on the table.
    object_pixels : int
        Pixels of the region that the next stages work on.
    region : str
        That region, in words.
    target_id : int or None
        The chosen object candidate (None: one object, or no choice made).
    merged_fragments : tuple of int
        Small candidates joined to the target as pieces of it.
    scores : dict of str to float
        Candidate ID -> how well it fits the named object (rule reasoner).
    reasoning : str
        Why this target.
    problems : tuple of str
        What was wrong with a model's reply.
    recognition : str
        What recognition by experience found (``PipelineConfig.recognise_objects``; "" when it did not run).
    recognised_by : str or None
        The experience whose object image recognised the target (None: the reasoner chose, or no choice).
    """

    objects: int = 0
    object_pixels: int = 0
    region: str = ""
    target_id: int | None = None
    merged_fragments: tuple[int, ...] = ()
    scores: Mapping[str, float] = field(default_factory=dict)
    reasoning: str = ""
    problems: tuple[str, ...] = ()
    recognition: str = ""
    recognised_by: str | None = None


@dataclass(frozen=True)
class RecalledExperience:
    """The experience that recall matched (a summary; the store holds the rest).

    ``image_sha256`` is the SHA-256 of the exemplar image given to the reasoner with it (the
    stored crop's PNG bytes, the corrected part tinted), None when the store holds no crop.
    """

    experience_id: str
    instruction: str
    target_object: str
    part_cue: str
    part_role: str
    reasoning: str
    source: str
    image_sha256: str | None = None


@dataclass(frozen=True)
class RecallResult:
    """Experience retrieval (Hi-RAGrasp 2.6-2.7).

    Attributes
    ----------
    level : str
        The level that matched (``"task"``, ``"object"``, ``"instance"``) or ``"none"``.
    activated : bool
        Whether the geometry gate let the experience steer the part choice.
    reason : str
        Why it matched or did not.
    text_similarity, image_similarity : float or None
        Best similarities at those levels.
    instance_distance : float or None
        Geometric distance at the instance level (None when infinite or not computed).
    scores : tuple of dict
        Per stored experience, the similarities that were computed.
    experience : RecalledExperience or None
    """

    level: str = "none"
    activated: bool = False
    reason: str = ""
    text_similarity: float | None = None
    image_similarity: float | None = None
    instance_distance: float | None = None
    scores: tuple[JsonRow, ...] = ()
    experience: RecalledExperience | None = None


@dataclass(frozen=True)
class PartCandidateInfo:
    """One numbered part candidate, as drawn on ``parts.png``.

    Attributes
    ----------
    id : int
    label : str
        The geometric cue (``"handle-like protrusion"``).
    points : int
        Depth points in it.
    extent_across_m : float
        Its width across the object's axis, metres.
    height_m : float
        Its height above the table, metres.
    """

    id: int
    label: str
    points: int = 0
    extent_across_m: float = 0.0
    height_m: float = 0.0


@dataclass(frozen=True)
class CapacityVerdict:
    """Whether the gripper can hold one part candidate, from its measured geometry.

    Attributes
    ----------
    id : int
        The part candidate.
    label : str
        Its cue label.
    holdable : bool
        False only when a measurement rules the grasp out (too wide for the stroke, too low
        for the fingertips); True when it fits or when nothing that could rule it out was measured.
    width_m : float or None
        The width across the part that the gripper would have to close on, metres (None when
        the cue's measurement is not a width across, e.g. a protrusion's radial reach).
    reason : str
        The verdict in words (``"the body is ~10.2 cm across, wider than the franka's 8.0 cm stroke"``).
    """

    id: int
    label: str
    holdable: bool = True
    width_m: float | None = None
    reason: str = ""


@dataclass(frozen=True)
class PartsResult:
    """Part candidates and the task region (Hi-RAGrasp 2.2-2.3, S1 III-A).

    Attributes
    ----------
    task_region : str
        The region that proposals were made and filtered in, in words.
    object_shape : str or None
        ``"elongated"`` or ``"upright"`` (None when no part was measured).
    object_height_m : float or None
    elongation : float or None
        Footprint length over width.
    candidates : tuple of PartCandidateInfo
    selection : PartSelection or None
        The reasoner's choice (None with semantic isolation off).
    region_pixels : int or None
        Pixels of the chosen parts.
    region_pixels_clear : int or None
        Pixels left after keeping clear of the parts to avoid.
    region_pixels_band : int or None
        Pixels of a tool's grip band next to its working end.
    problems : tuple of str
        What was wrong with a model's reply.
    object_width_m : float or None
        The object's footprint width across its main axis (5th-95th percentile of the visible
        points), metres; the gripper-capacity check reads it for bodies that are not round.
    capacity : tuple of CapacityVerdict
        The gripper-capacity verdict on each part candidate of the grasp parts that were tried,
        most preferred part first (empty when the check did not run).
    held_part : str or None
        The task part the region was finally taken from (None when no part was checked or none
        can be held).
    capacity_reason : str
        The capacity check's conclusion in words: which part is taken, which could not be held and
        why, or why the decision declines.
    capacity_declined : bool
        True when no part the task allows can be held: no grasp is offered.
    """

    task_region: str = ""
    object_shape: str | None = None
    object_height_m: float | None = None
    elongation: float | None = None
    candidates: tuple[PartCandidateInfo, ...] = ()
    selection: PartSelection | None = None
    region_pixels: int | None = None
    region_pixels_clear: int | None = None
    region_pixels_band: int | None = None
    problems: tuple[str, ...] = ()
    object_width_m: float | None = None
    capacity: tuple[CapacityVerdict, ...] = ()
    held_part: str | None = None
    capacity_reason: str = ""
    capacity_declined: bool = False

    def candidate(self, candidate_id: int) -> PartCandidateInfo:
        """The candidate numbered ``candidate_id``.

        Raises
        ------
        FileFormatError
            If there is none.
        """
        for info in self.candidates:
            if info.id == candidate_id:
                return info
        raise FileFormatError(describe("part candidate", f"one of {[c.id for c in self.candidates]}", candidate_id))


@dataclass(frozen=True)
class ProposeResult:
    """Grasp proposal.

    Attributes
    ----------
    grasps : int
        Proposed grasps (camera frame).
    seed_region : str
        ``"task region"`` or ``"whole object"``.
    best_score : float or None
    limits : tuple of str
        What the proposer cut to stay within its limits (a cloud averaged in coarser voxels,
        seeds left when its time budget ran out); empty when it did all its work.
    rejected : dict of str to int
        Candidate poses the proposer dropped, by the check that dropped them (the antipodal
        proposer's ``too_wide``, ``finger_collision``, ``palm_collision``, ``table_collision``,
        ``non_antipodal_contact`` ...); empty for a proposer that does not count them.
    """

    grasps: int = 0
    seed_region: str = ""
    best_score: float | None = None
    limits: tuple[str, ...] = ()
    rejected: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class FilterResult:
    """Task-region filter, camera -> base, reachability gate.

    Attributes
    ----------
    region : str
        What the region filter did.
    in_region : int
        Grasps left after the region filter and the hand's clearance checks.
    reachable : int
        Grasps that passed the gate.
    gate_rejections : tuple of str
        The first reasons of the gate's rejections.
    region_policy : str or None
        The region filter's policy that ran because too few grasps lay in the region
        (``"dilate"``, ``"widen_to_object"``, ``"keep"``), or ``"declined"`` when the parts
        stage found no part the gripper can hold; None when none ran.
    avoid_excluded : int
        Grasps that a widening policy would have kept but that lie within the region filter's
        near distance of a part to keep free (never kept).
    avoid_too_close : int
        Grasps in the region whose hand comes within ``RegionFilterConfig.avoid_clearance_m``
        of a part to keep free, or within ``avoid_part_clearance_m`` of one that is the part
        itself (a handle, a spout, a blade; not a band of a body) (dropped).
    """

    region: str = ""
    in_region: int = 0
    reachable: int = 0
    gate_rejections: tuple[str, ...] = ()
    region_policy: str | None = None
    avoid_excluded: int = 0
    avoid_too_close: int = 0


@dataclass(frozen=True)
class ArmFeasibilityResult:
    """The optional IK check.

    Attributes
    ----------
    checked, feasible : int
    per_grasp : tuple of dict
        Per checked grasp: ``feasible``, ``reason`` and the IK residuals (mm, deg).
    """

    checked: int = 0
    feasible: int = 0
    per_grasp: tuple[JsonRow, ...] = ()


@dataclass(frozen=True)
class DescribeResult:
    """Descriptors and the numbered overlay (S1 III-C).

    Attributes
    ----------
    table_z_m, object_top_z_m : float
        Table plane and object top in the base frame, metres.
    candidates : tuple of dict
        The descriptor table the critic reads (one row per candidate ID).
    overlay_crop_px : tuple of int or None
        ``(u0, v0, u1, v1)`` of the zoomed overlay in full-image pixels.
    mass_model : dict or None
        The hold model's estimate of the target (:class:`tograsp.grasping.hold.MassEstimate`:
        ``mass_kg``, ``com_m`` in the base frame, ``volume_m3``, ``how``); None when it did not run.
    holds : tuple of dict
        Per candidate (in ID order, with its ``id``), the hold model's loads, capacities and verdict in words
        (:meth:`tograsp.grasping.hold.HoldPrediction.as_dict`); empty when it did not run.
    """

    table_z_m: float = 0.0
    object_top_z_m: float = 0.0
    candidates: tuple[JsonRow, ...] = ()
    overlay_crop_px: tuple[int, ...] | None = None
    mass_model: JsonRow | None = None
    holds: tuple[JsonRow, ...] = ()


@dataclass(frozen=True)
class CriticResult:
    """The ranking (S1 III-D/E).

    Attributes
    ----------
    decision : Decision or None
        None when there was no candidate to judge.
    audit : tuple of dict
        The rule critic's verdict per candidate.
    problems : tuple of str
        What was wrong with a model's reply.
    note : str
    """

    decision: Decision | None = None
    audit: tuple[JsonRow, ...] = ()
    problems: tuple[str, ...] = ()
    note: str = ""


@dataclass(frozen=True)
class ExecuteResult:
    """Staged execution with ranked retry (S1 III-F).

    Attributes
    ----------
    success : bool
        Whether an attempt lifted and held the object.
    attempts : tuple of dict
        Per attempt: the candidate ID, the phase reached and why it stopped.
    reason : str
        In words, when nothing succeeded.
    """

    success: bool = False
    attempts: tuple[JsonRow, ...] = ()
    reason: str = ""


StageResult: TypeAlias = (ParseResult | ObjectsResult | RecallResult | PartsResult | ProposeResult | FilterResult
                          | ArmFeasibilityResult | DescribeResult | CriticResult | ExecuteResult)

#: Stage name -> the type of its result.
STAGE_RESULT_TYPES: dict[str, type] = {
    "parse": ParseResult,
    "objects": ObjectsResult,
    "recall": RecallResult,
    "parts": PartsResult,
    "propose": ProposeResult,
    "filter": FilterResult,
    "arm_feasibility": ArmFeasibilityResult,
    "describe": DescribeResult,
    "critic": CriticResult,
    "execute": ExecuteResult,
}

R = TypeVar("R")


def stage_result_to_json(result: Any) -> dict[str, Any]:
    """A stage result as the JSON mapping the decision record stores.

    Raises
    ------
    FileFormatError
        If ``result`` is not one of the stage result types.
    """
    if type(result) not in STAGE_RESULT_TYPES.values():
        names = sorted(t.__name__ for t in STAGE_RESULT_TYPES.values())
        raise FileFormatError(describe("stage result", f"one of {names}", type(result).__name__))
    return dict(to_jsonable(result))


def _record_type(annotation: Any) -> type | None:
    """The record type inside ``X``, ``X | None`` or ``tuple[X, ...]``, if any."""
    candidates = (annotation, *typing.get_args(annotation))
    for candidate in candidates:
        if dataclasses.is_dataclass(candidate) and isinstance(candidate, type):
            return candidate
    return None


def _known_keys(cls: type, data: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` without the keys ``cls`` (and its nested records) does not know, for version 1 records."""
    hints = typing.get_type_hints(cls)
    kept: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value, nested = data[f.name], _record_type(hints[f.name])
        if nested is not None and isinstance(value, Mapping):
            value = _known_keys(nested, value)
        elif nested is not None and isinstance(value, list):
            value = [_known_keys(nested, v) if isinstance(v, Mapping) else v for v in value]
        kept[f.name] = value
    return kept


def stage_result_from_json(name: str, data: Mapping[str, Any], version: int = 2) -> Any:
    """Read a stage's recorded output back into its typed result.

    Parameters
    ----------
    name : str
        The stage name (a key of :data:`STAGE_RESULT_TYPES`).
    data : Mapping
        The recorded output.
    version : int
        The record's version; version 1 outputs are read leniently (unknown keys ignored).

    Raises
    ------
    FileFormatError
        For an unknown stage name or an output that does not match its type.
    """
    try:
        cls = STAGE_RESULT_TYPES[name]
    except KeyError:
        raise FileFormatError(describe("stage name", f"one of {sorted(STAGE_RESULT_TYPES)}", repr(name))) from None
    if not isinstance(data, Mapping):
        raise FileFormatError(describe(f"output of stage {name!r}", "a JSON object", type(data).__name__))
    values: Mapping[str, Any] = _known_keys(cls, data) if version < 2 else data
    try:
        return config_from_mapping(cls, values, _where=f"stage {name!r}")
    except (ConfigError, ValueError) as exc:
        raise FileFormatError(describe(f"output of stage {name!r}", f"a {cls.__name__} record", str(exc))) from exc
