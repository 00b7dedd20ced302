"""Gripper capacity: can a parallel-jaw gripper hold the task's part, judged from the part's measured geometry?

The parts stage measures every part candidate (:class:`~tograsp.core.stage_results.PartCandidateInfo`:
``extent_across_m``, ``height_m``); what that measurement means depends on the cue:

* a **body** (``"lower body"``, ``"upper body"``): ``extent_across_m`` is the diameter of the circle
  fitted to the body's side, i.e. the width the jaws close across when they take it from the side.
  A body whose footprint is clearly not round (``elongation >= round_elongation``: a carton seen
  broadside) may be taken across its narrow side instead, so the object's footprint width is used
  when it is smaller;
* a tool's **end** (``"narrow thick end"`` ...): ``extent_across_m`` is its width across the tool's
  axis, ``height_m`` how high it stands off the table. The fingertips stop ``fingertip_clearance_m``
  above the table, so an end lower than that cannot be pinched. An end wider than the stroke across
  the axis may still be taken along the axis (a hammer's head), which is not measured: it is not
  ruled out;
* anything else (protrusions, whose ``extent_across_m`` is a radial reach, and the top band): no
  width across is measured, so nothing rules the part out.

A part is too wide when its width plus ``jaw_clearance_m`` on each side exceeds the gripper's
stroke (:attr:`~tograsp.core.gripper.GripperGeometry.max_width_m`). :func:`part_capacity` judges one
candidate; :func:`check_capacity` judges the reasoner's chosen grasp part and, when no candidate of
it can be held, tries the task's next allowed grasp part (:attr:`TaskSpec.grasp_parts` is ordered
by preference) or declines with the reason, e.g. "the body is ~10.2 cm across, wider than the
franka's 8.0 cm stroke". It never widens onto a part to keep free: only the task's grasp parts are
tried.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.gripper import GripperGeometry
from tograsp.core.records import Candidates, PartSelection, TaskSpec
from tograsp.core.stage_results import CapacityVerdict, PartCandidateInfo
from tograsp.reasoning.select import part_roles_by_label, select_task_region

__all__ = ["CapacityConfig", "CapacityCheck", "CapacityVerdict", "part_capacity", "check_capacity"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class CapacityConfig:
    """Settings of the gripper-capacity check (metres).

    Attributes
    ----------
    jaw_clearance_m : float
        Free space each open jaw needs beside the part before it closes (the pipeline passes the
        least the antipodal proposer opens around a part with, its ``min_jaw_margin_m`` with the
        hand fully open, so a part the proposer could never open around is the one declared too
        wide). 0: the bare stroke.
    fingertip_clearance_m : float
        How high above the table the fingertips stay (the pipeline passes the proposer's
        ``table_clearance_m``): a tool end lower than this cannot be pinched from above. 0: not checked.
    round_elongation : float
        Footprint length / width from which a body is taken as not round, so that its narrow
        footprint width may be gripped instead of its fitted diameter. A round body with a handle
        stays below it: a 70-95 mm mug with a 25-45 mm handle is at most ~1.6 times longer than wide.
    """

    jaw_clearance_m: float = 0.0
    fingertip_clearance_m: float = 0.0
    round_elongation: float = 1.6

    def __post_init__(self) -> None:
        for name in ("jaw_clearance_m", "fingertip_clearance_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < 0.05:
                raise ConfigError(describe(f"CapacityConfig.{name}", "a distance in [0, 0.05) metres", value))
        value = self.round_elongation
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 1.0:
            raise ConfigError(describe("CapacityConfig.round_elongation", "a ratio >= 1", value))


@dataclass(frozen=True)
class CapacityCheck:
    """The capacity check of a part selection.

    Attributes
    ----------
    selection : PartSelection
        The selection to use: the reasoner's (with candidates that cannot be held dropped), the
        task's next holdable grasp part, or the reasoner's unchanged when the check declined or did
        not run.
    verdicts : tuple of CapacityVerdict
        One per candidate of every grasp part tried, in the order tried.
    held_part : str or None
        The grasp part the selection takes (None when nothing was checked or nothing can be held).
    declined : bool
        True when no grasp part of the task can be held: nothing should be offered.
    reason : str
        The conclusion in words.
    """

    selection: PartSelection
    verdicts: tuple[CapacityVerdict, ...]
    held_part: str | None
    declined: bool
    reason: str


def _cm(value: float) -> str:
    return f"{value * 100:.1f} cm"


def part_capacity(info: PartCandidateInfo, gripper: GripperGeometry, config: CapacityConfig | None = None, *,
                  part: str | None = None, object_width_m: float | None = None,
                  elongation: float | None = None) -> CapacityVerdict:
    """Whether ``gripper`` can hold the part candidate ``info`` (see the module docstring).

    Parameters
    ----------
    info : PartCandidateInfo
        The candidate's label and measurements (metres).
    gripper : GripperGeometry
    config : CapacityConfig, optional
    part : str, optional
        The task's name for the part (``"body"``), used in the reason; default: the label.
    object_width_m : float, optional
        The object's footprint width (5th-95th percentile across its main axis), metres.
    elongation : float, optional
        The object's footprint length / width.

    Returns
    -------
    CapacityVerdict
        ``holdable`` False only when a measurement rules the grasp out.

    Raises
    ------
    InputError
        For a negative or non-finite measurement.
    """
    cfg = config or CapacityConfig()
    for name, value in (("extent_across_m", info.extent_across_m), ("height_m", info.height_m),
                        ("object_width_m", object_width_m), ("elongation", elongation)):
        if value is not None and (not np.isfinite(value) or value < 0):
            raise InputError(describe(f"part candidate {info.id}: {name}", "a finite number >= 0", value))
    tags = info.label.lower().split()
    what = f"the {part or info.label}"
    stroke = gripper.max_width_m
    room = stroke - 2 * cfg.jaw_clearance_m

    def too_wide(width: float, how: str) -> str:
        if width > stroke or cfg.jaw_clearance_m <= 0:
            return f"{what} is ~{_cm(width)} {how}, wider than the {gripper.name}'s {_cm(stroke)} stroke"
        return (f"{what} is ~{_cm(width)} {how}: with {_cm(cfg.jaw_clearance_m)} of free space for each jaw it "
                f"needs {_cm(width + 2 * cfg.jaw_clearance_m)}, more than the {gripper.name}'s {_cm(stroke)} stroke")
    if "body" in tags and info.extent_across_m > 0:
        width, how = float(info.extent_across_m), "across"
        if (object_width_m is not None and elongation is not None and elongation >= cfg.round_elongation
                and 0 < object_width_m < width):
            width = float(object_width_m)
            how = f"across its narrow side (footprint {elongation:.1f} times longer than wide: not round)"
        if width > room:
            return CapacityVerdict(info.id, info.label, False, round(width, 4), too_wide(width, how))
        return CapacityVerdict(info.id, info.label, True, round(width, 4),
                               f"{what} is ~{_cm(width)} {how}: it fits the {gripper.name}'s {_cm(stroke)} stroke")
    if "end" in tags and info.extent_across_m > 0:
        width = float(info.extent_across_m)
        if cfg.fingertip_clearance_m > 0 and info.height_m < cfg.fingertip_clearance_m:
            return CapacityVerdict(info.id, info.label, False, round(width, 4),
                                   f"{what} is ~{info.height_m * 1000:.0f} mm high: the fingertips stay "
                                   f"{cfg.fingertip_clearance_m * 1000:.0f} mm above the table and cannot close on it")
        if width > room:
            return CapacityVerdict(info.id, info.label, True, round(width, 4),
                                   f"{too_wide(width, 'across the tool axis')}; it may still be held along the axis "
                                   f"(not measured)")
        return CapacityVerdict(info.id, info.label, True, round(width, 4),
                               f"{what} is ~{_cm(width)} across and ~{info.height_m * 1000:.0f} mm high: it fits the "
                               f"{gripper.name}'s {_cm(stroke)} stroke")
    return CapacityVerdict(info.id, info.label, True, None,
                           f"{what} ({info.label}): no width across is measured for this cue; not ruled out")


def _selected_part(task: TaskSpec | None, parts: Candidates, selection: PartSelection) -> str | None:
    """The task grasp part whose cue the selection's grasp candidates carry (None: an exemplar's or unknown)."""
    if task is None:
        return None
    roles = part_roles_by_label(task, parts.labels)
    found = {roles[parts.labels[i - parts.first_id]][6:] for i in selection.grasp_ids
             if roles.get(parts.labels[i - parts.first_id], "").startswith("grasp:")}
    return next((p for p in task.grasp_parts if p in found), None)


def check_capacity(task: TaskSpec | None, parts: Candidates, selection: PartSelection,
                   infos: Sequence[PartCandidateInfo], gripper: GripperGeometry, config: CapacityConfig | None = None,
                   *, object_width_m: float | None = None, elongation: float | None = None) -> CapacityCheck:
    """Check that the selection's grasp part can be held; else take the task's next allowed part, or decline.

    Parameters
    ----------
    task : TaskSpec or None
        The parsed task (its ``grasp_parts`` are the allowed parts, most preferred first).
    parts : Candidates
        The part candidates (``kind="part"``), labelled with their cues.
    selection : PartSelection
        The reasoner's choice (rule, VLM or exemplar).
    infos : sequence of PartCandidateInfo
        The measurements of the candidates (at least those in ``selection.grasp_ids``).
    gripper : GripperGeometry
    config : CapacityConfig, optional
    object_width_m, elongation : float, optional
        The object's footprint width (metres) and length / width (see :func:`part_capacity`).

    Returns
    -------
    CapacityCheck
        ``declined`` when no allowed grasp part can be held (the reason says why for each part tried).

    Raises
    ------
    InputError
        If a chosen candidate has no measurement.
    """
    cfg = config or CapacityConfig()
    if not selection.grasp_ids:
        return CapacityCheck(selection, (), None, False,
                             "no grasp-part candidate was chosen (region = the object minus the parts to keep free); "
                             "gripper capacity not checked")
    by_id = {info.id: info for info in infos}
    missing = [i for i in selection.grasp_ids if i not in by_id]
    if missing:
        raise InputError(describe("infos", f"measurements of the chosen candidates {list(selection.grasp_ids)}",
                                  f"none for {missing}"))
    first = _selected_part(task, parts, selection)
    options: list[tuple[str | None, PartSelection]] = [(first, selection)]
    if task is not None:
        later = task.grasp_parts[task.grasp_parts.index(first) + 1:] if first is not None else task.grasp_parts
        for name in later:
            found = select_task_region(dataclasses.replace(task, grasp_parts=(name,)), parts)
            if found.grasp_ids and all(i in by_id for i in found.grasp_ids):
                options.append((name, found))
    verdicts: list[CapacityVerdict] = []
    refused: list[str] = []
    for k, (part, option) in enumerate(options):
        judged = [part_capacity(by_id[i], gripper, cfg, part=part, object_width_m=object_width_m,
                                elongation=elongation) for i in option.grasp_ids]
        verdicts += judged
        held = tuple(v.id for v in judged if v.holdable)
        if not held:  # the narrowest candidate says best why the part cannot be held
            refused.append(min(judged, key=lambda v: v.width_m if v.width_m is not None else np.inf).reason)
            continue
        dropped = [v for v in judged if not v.holdable]
        notes = [f"{v.reason}: candidate {v.id} left out" for v in dropped]
        if k == 0:
            reason = "; ".join(dict.fromkeys([*notes, *(v.reason for v in judged if v.holdable)]))
            if not dropped:
                return CapacityCheck(selection, tuple(verdicts), part, False, reason)
            chosen = dataclasses.replace(selection, grasp_ids=held,
                                         region_ids=tuple(i for i in selection.region_ids if i not in
                                                          {v.id for v in dropped}) or held,
                                         reasoning=f"{selection.reasoning}; {'; '.join(notes)}")
            return CapacityCheck(chosen, tuple(verdicts), part, False, reason)
        reason = (f"{'; '.join(refused)}; the {part}, the task's next allowed part, is taken instead "
                  f"(candidates {list(held)})")
        chosen = PartSelection(held, selection.avoid_ids, held, f"{reason}. {option.reasoning}", option.source,
                               fallback_reason=reason)
        logger.info("gripper capacity: %s", reason)
        return CapacityCheck(chosen, tuple(verdicts), part, False, reason)
    allowed = ", ".join(task.grasp_parts) if task is not None and task.grasp_parts else "the chosen part"
    tried = {p for p, _ in options}
    unseen = [p for p in (task.grasp_parts if task is not None else ()) if p not in tried]
    reason = f"no part the task allows ({allowed}) can be held by the {gripper.name}: {'; '.join(refused)}"
    if unseen:
        reason += f" (no candidate carries the cue of the {', '.join(unseen)})"
    logger.info("gripper capacity: %s", reason)
    return CapacityCheck(selection, tuple(verdicts), None, True, reason)
