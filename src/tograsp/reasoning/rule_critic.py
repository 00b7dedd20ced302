"""The offline critic: the structured critic's decision hierarchy (S1 III-D) as explicit rules.

It reads the same inputs the VLM critic gets, minus the picture: the parsed task and
the candidate descriptors (with the part cue each grasp centre falls in), and applies
the paper's hierarchy in order:

1. **Safety**: reject approaches from below (tilt above ``max_tilt_deg``) and grasp
   centres within ``min_height_m`` of the table (tabletop contact risk).
2. **Task validity**: reject grasps whose centre lies on a part to avoid; when the
   task keeps the top clear (the knowledge's approach for the object is ``"side"``,
   e.g. pouring from a travel mug held by its body), reject steep top-down approaches
   (tilt below ``top_down_tilt_deg``) in the upper third of the object, which would
   cover the opening, and grasps whose centre lies within ``min(top_clearance_m,
   top_clearance_fraction * height)`` of the object's top (the hand body would reach
   up to the lid). Grasps on the task's most preferred grasp part rank first, then
   those on its other grasp parts, then those whose part is unknown or neutral; within
   each, when the height fraction shortened the top clearance (a short container),
   grasps that keep the full ``top_clearance_m`` below the top rank before those that
   keep only the shortened one (the hand's palm may reach a lid the depth did not find).
   Within a tier, the grasps whose hand lies above none of the parts to keep free (the
   descriptor's ``covers``) rank first, compared part by part in the task's order of them
   (the first is what the task is about: the spout a pour leaves by, before the lid): a hand
   holding a kettle's bail over its spout ranks after one over its lid only (``cover_rule``);
   then those whose hand keeps ``keep_free_margin_m`` from the seen parts to keep free rank
   before those whose hand comes nearer (a top-down grasp on a kettle's handle whose fingers
   pass 17 mm from its lid, after a side grasp on the same handle).
3. **Hold**: a candidate the hold model (:mod:`tograsp.grasping.hold`, the descriptor's
   ``predicted_hold``) predicts to slip, or to close on too few seen points, is rejected with
   its margin and what limits it (rule ``"hold:slip_margin"`` or ``"hold:contact"``); it stays
   in the ranked list after every candidate of its part tier predicted to hold (the task's part
   preference, step 2, comes first), so a retry may still take it. When the first candidate is
   not predicted to hold, the decision says so.
4. **Optimisation**: within a tier, rank by proposal score plus small bonuses for the
   task's preferred height tags, for an outward-facing arm alignment and (``com_bonus``) for a
   grasp near the estimated centre of mass.

The reply is a :class:`~tograsp.core.records.Decision` with the same fields as the
VLM's, plus a per-candidate audit. When every candidate is rejected, the configured
policy applies (``"fallback"``: the candidates that passed safety, best proposal score
first, recorded as a fallback; safety rejections are never executed, nor, unless
``fallback_on_avoided``, grasps centred on a part the task keeps free or, when that part
is the top (an opening, a lid), grasps that would cover the top; ``"abstain"``:
nothing to execute).

Where the thresholds come from is stated field by field in :class:`RuleCriticConfig`:
the gripper's dimensions (:data:`tograsp.core.gripper.GRIPPER_PRESETS`), real object
sizes, or a stated design choice where no measurement decides them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from tograsp.core.errors import ConfigError, describe
from tograsp.core.gripper import GripperGeometry, gripper_preset
from tograsp.core.records import Decision, Descriptor, TaskSpec
from tograsp.reasoning.critic_reply import best_score_decision
from tograsp.reasoning.knowledge import ACTIONS, only_untouched, part_cue
from tograsp.reasoning.select import part_roles_by_label

__all__ = ["RuleCriticConfig", "CandidateAudit", "RuleCriticResult", "rule_critic", "LID_BAND_M", "TOP_MARGIN_M",
           "LIP_BAND_M"]

#: Height of the lid or rim band a hand must stay below to keep a container's top free: travel-mug and
#: tumbler sip lids are 20-35 mm tall, a mug's or cup's rim band (where the lips go) 10-20 mm (drinkware
#: catalogues); 35 mm, the tallest lid, since a lid flush with the body is not measured (the parts stage
#: finds a lid by a step in the section). On the own tune split 25 mm gave 151 of 180 task-valid, 35 mm 152
#: (a 26 mm travel-mug lid approached within 18 mm at 25); robosuite 126 of 160 with either.
LID_BAND_M = 0.035
#: Margin between the hand and the lid band: the region clearance the pipeline keeps from parts to avoid
#: (``PipelineConfig.region_clearance_m``, 5 cm) less the Franka palm's half height (3 cm) it covers.
TOP_MARGIN_M = 0.02
#: The rim band a hand keeps off when it may pass beside a rim but not touch it (hanging): the narrow end of the
#: 10-20 mm cup and mug rim bands above.
LIP_BAND_M = 0.01


def _top_clearance(gripper: GripperGeometry) -> float:
    """Lid band + the hand's reach above a side grasp's centre (half its palm height) + the margin."""
    return round(LID_BAND_M + gripper.palm_height_m / 2 + TOP_MARGIN_M, 4)


def _touch_only_clearance(gripper: GripperGeometry) -> float:
    """Lip band + the pad's reach above a side grasp's centre (half the finger's width)."""
    return round(LIP_BAND_M + gripper.finger_width_m / 2, 4)


@dataclass(frozen=True)
class RuleCriticConfig:
    """Thresholds of the rule critic (see the module docstring).

    Attributes
    ----------
    max_tilt_deg : float
        Approaches tilted more than this from straight down are from below, unsafe: 90 deg is
        horizontal, and the hand of a table-mounted arm cannot come up from under the table
        plane. The 20 deg beyond horizontal (110) are a stated design choice, not fitted: a side
        grasp on a sloping wall (a kettle's belly, a tapered tumbler) tilts that far.
    min_height_m : float
        Grasp centres lower than this above the table risk table contact: the antipodal
        proposer's lowest fingertips, ``AntipodalConfig.flat_tip_height_m`` (0.5 mm, on a part
        lying flat; elsewhere ``table_clearance_m + table_tip_margin_m``, 1 mm), chosen with it on
        the tune split (see there).
    top_down_tilt_deg : float
        Approaches steeper than this (tilt below it) in the upper third cover the top: below
        45 deg the hand body (the palm, ``finger_length_m`` behind the centre) lies more above the
        grasp than beside it (cos t > sin t), i.e. over the opening. Geometry, not fitted.
    top_clearance_m : float
        For tasks that keep the top clear: least distance from the grasp centre down to it from
        the object's top. Default, from the Franka preset: the lid band :data:`LID_BAND_M`
        (3.5 cm) + the hand's reach above a side grasp's centre, half its palm height
        (``GRIPPER_PRESETS["franka"].palm_height_m / 2`` = 3 cm) + :data:`TOP_MARGIN_M` (2 cm) =
        8.5 cm. :meth:`for_gripper` derives it for another hand.
    top_clearance_fraction : float
        ... but never more than this fraction of the object's height: a short cup (6-8 cm) can only
        be held below its middle; a stated design choice (half), not fitted. Letting the clearance
        shrink only to a level side grasp's floor (half the palm + half the pad, 4 cm) instead was
        tried: own tune 152/180 either way, robosuite 126 -> 124/160 (the milk carton), so not kept.
    touch_only_clearance_m : float
        ... and when the tops the task keeps free are only kept untouched (hanging's rim, see
        ``ActionKnowledge.touch_only``), the hand may reach up beside them: the centre then lies
        at least this far below the top, half the finger's width (the pad above a side grasp's
        centre; 1 cm for the Franka) plus :data:`LIP_BAND_M` (1 cm). :meth:`for_gripper` derives it.
    height_bonus : float
        Added to the score for the task's most preferred height tag (half for the second): a
        tie-breaker smaller than the spread of proposal scores in [0, 1]; a design choice, not
        fitted to any split.
    outward_bonus : float
        Added for ``facing_outwards`` alignment (a natural reach of the arm): a tie-breaker, half
        the height bonus; a design choice, not fitted.
    clearance_bonus : float
        Added, times ``min(keep_free_clearance_m / clearance_scale_m, 1)``, for a candidate whose
        hand keeps its distance from the parts the task keeps free (the descriptor's
        ``keep_free_clearance_m``; none measured: no bonus): of two grasps on the right part, the
        one farther from the blade, lid or spout ranks first. 0 turns it off. Off by default: on
        the own tune split 0, 0.25 and 0.5 all gave 150 of 180 task-valid trials, and 0.5 the same
        118 of 160 as 0 on the robosuite development set; nothing measured chose it.
    clearance_scale_m : float
        The clearance that earns the whole bonus: the hand's reach around its centre, half the
        Franka palm's height (3 cm), plus :data:`TOP_MARGIN_M` (2 cm) = 5 cm, as the pipeline's
        region clearance; a design choice, not fitted. :meth:`for_gripper` derives it.
    when_none_valid : {"fallback", "abstain"}
        What to do when every candidate is rejected.
    fallback_on_avoided : bool
        Whether the ``"fallback"`` policy may take a grasp whose centre lies on a part the task
        keeps free, or that covers the top when the part kept free is the top (off: such a grasp
        is never executed; if nothing else passed safety, abstain).
    palm_offset_m, palm_half_height_m : float
        Where the palm's front lies behind the grasp centre along the approach (the finger
        length) and half its height (the Franka preset's; :meth:`for_gripper` derives them):
        the palm's front edge then rises ``palm_offset_m cos t + palm_half_height_m sin t``
        above the centre of an approach tilted ``t`` from straight down. Ranking only: a grasp
        whose palm edge comes nearer the top than :data:`LID_BAND_M` + :data:`TOP_MARGIN_M`
        ranks after those of its tier that keep that distance (``CandidateAudit.near_top``).
    hold_rule : bool
        Apply the hold rule (step 3); off, the hold model's verdict is only reported.
    com_bonus : float
        Added, times ``1 - min(com_offset_m / com_scale_m, 1)``, for a grasp near the estimated
        centre of mass (the descriptor's ``com_offset_m``). Off (0) by default: see the docs'
        hold section for what was measured.
    com_scale_m : float
        The distance from the centre of mass at which the bonus is gone: 10 cm, a third of a
        claw hammer (a design choice).
    cover_rule : bool
        Rank, within a tier, the grasps whose hand lies above the task's parts to keep free after
        those whose hand does not (step 2; ``CandidateAudit.covers``); off, ``covers`` is only
        reported.
    keep_free_margin_m : float
        Rank, within a tier (after the cover rule), the grasps whose hand comes nearer than this to
        the seen points of a part the task keeps free (the descriptor's ``keep_free_clearance_m``,
        fingers and palm) after those that keep it (``CandidateAudit.near_kept_free``); 0 turns it
        off. Ranking only: nothing is rejected for it. :data:`TOP_MARGIN_M` (2 cm), the margin this
        critic already keeps between the hand and a lid band; not fitted. On tune: the protocol's group
        D over tune seeds 0-59 (60 a task) 156 of 180 without it, 157 at 2 and at 3 cm (a kettle held
        top-down by its handle 17 mm from the lid gives way to a side grasp on it); the own tune split
        157/180 and the robosuite set 128/160 at 0, 2 and 3 cm.
    """

    max_tilt_deg: float = 110.0
    min_height_m: float = 0.0005
    top_down_tilt_deg: float = 45.0
    top_clearance_m: float = _top_clearance(gripper_preset("franka"))
    top_clearance_fraction: float = 0.5
    touch_only_clearance_m: float = _touch_only_clearance(gripper_preset("franka"))
    height_bonus: float = 0.1
    outward_bonus: float = 0.05
    clearance_bonus: float = 0.0
    clearance_scale_m: float = gripper_preset("franka").palm_height_m / 2 + TOP_MARGIN_M
    when_none_valid: Literal["fallback", "abstain"] = "fallback"
    fallback_on_avoided: bool = False
    palm_offset_m: float = gripper_preset("franka").finger_length_m
    palm_half_height_m: float = gripper_preset("franka").palm_height_m / 2
    hold_rule: bool = True
    com_bonus: float = 0.0
    com_scale_m: float = 0.1
    cover_rule: bool = True
    keep_free_margin_m: float = TOP_MARGIN_M

    @classmethod
    def for_gripper(cls, gripper: str | GripperGeometry, **overrides: Any) -> RuleCriticConfig:
        """The defaults with ``top_clearance_m`` derived from ``gripper`` (a preset name or geometry).

        Raises
        ------
        InputError
            For an unknown preset name.
        """
        geometry = gripper_preset(gripper) if isinstance(gripper, str) else gripper
        return dataclasses.replace(cls(), **{"top_clearance_m": _top_clearance(geometry),
                                             "touch_only_clearance_m": _touch_only_clearance(geometry),
                                             "clearance_scale_m": geometry.palm_height_m / 2 + TOP_MARGIN_M,
                                             "palm_offset_m": geometry.finger_length_m,
                                             "palm_half_height_m": geometry.palm_height_m / 2,
                                             **overrides})

    def __post_init__(self) -> None:
        if self.when_none_valid not in ("fallback", "abstain"):
            raise ConfigError(describe("RuleCriticConfig.when_none_valid", "'fallback' or 'abstain'",
                                       repr(self.when_none_valid)))
        for name in ("hold_rule", "cover_rule"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(describe(f"RuleCriticConfig.{name}", "true or false", repr(getattr(self, name))))
        if isinstance(self.com_scale_m, bool) or not isinstance(self.com_scale_m, (int, float)) \
                or not self.com_scale_m > 0:
            raise ConfigError(describe("RuleCriticConfig.com_scale_m", "a distance > 0 in metres", self.com_scale_m))
        if not isinstance(self.fallback_on_avoided, bool):
            raise ConfigError(describe("RuleCriticConfig.fallback_on_avoided", "true or false",
                                       repr(self.fallback_on_avoided)))
        if isinstance(self.clearance_scale_m, bool) or not isinstance(self.clearance_scale_m, (int, float)) \
                or not self.clearance_scale_m > 0:
            raise ConfigError(describe("RuleCriticConfig.clearance_scale_m", "a distance > 0 in metres",
                                       self.clearance_scale_m))
        for name in ("min_height_m", "top_clearance_m", "touch_only_clearance_m", "height_bonus", "outward_bonus",
                     "clearance_bonus", "palm_offset_m", "palm_half_height_m", "com_bonus",
                     "keep_free_margin_m"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not value >= 0:
                raise ConfigError(describe(f"RuleCriticConfig.{name}", "a number >= 0", value))
        if not 0.0 <= self.top_clearance_fraction <= 1.0:
            raise ConfigError(describe("RuleCriticConfig.top_clearance_fraction", "a fraction in [0, 1]",
                                       self.top_clearance_fraction))
        if not 0.0 <= self.top_down_tilt_deg <= 90.0 or not 90.0 <= self.max_tilt_deg <= 180.0:
            raise ConfigError(describe("RuleCriticConfig tilts", "top_down_tilt_deg in [0, 90], max_tilt_deg "
                                       "in [90, 180]", (self.top_down_tilt_deg, self.max_tilt_deg)))


@dataclass(frozen=True)
class CandidateAudit:
    """The rule critic's verdict on one candidate.

    Attributes
    ----------
    id : int
        Candidate ID.
    level : int
        1 rejected for safety, 2 rejected for the task, 3 accepted.
    tier : int
        Index of the task's grasp part the centre is on (0 = most preferred part);
        ``len(task.grasp_parts)`` when the part is unknown or neutral (accepted candidates only).
    utility : float
        Score plus bonuses (accepted candidates only).
    reason : str
        The verdict in words.
    near_top : bool
        Accepted on a container whose top clearance ``top_clearance_fraction`` shortened, with the
        palm's front edge (see ``RuleCriticConfig.palm_offset_m``) nearer the top than the full
        ``top_clearance_m`` allows: ranked after the candidates of its tier that keep it.
    rule : str
        The rule that rejected it, ``"<level>:<name>"`` (``"safety:max_tilt_deg"``,
        ``"safety:min_height_m"``, ``"task:avoid_part"``, ``"task:top_down_tilt_deg"``,
        ``"task:top_clearance"``, ``"task:touch_only_clearance_m"``, ``"task:body_from_above"``), or
        the hold rule's ``"hold:slip_margin"`` / ``"hold:contact"`` for a candidate that passed safety
        and task validity (``level`` 3) but is predicted not to hold; ``""`` when accepted. The reason
        gives the numbers and the limit that decided it.
    slips : bool
        Rejected by the hold rule: ranked after every candidate of its tier predicted to hold.
    covers : tuple of str
        The task's parts to keep free its hand lies above (accepted candidates): with
        ``cover_rule``, within a tier, those covering none first, compared part by part in the
        order of ``TaskSpec.avoid_parts``, before the hold verdict.
    near_kept_free : bool
        Accepted with its hand nearer a part to keep free than ``RuleCriticConfig.keep_free_margin_m``:
        ranked after the candidates of its tier (and cover) that keep that distance, before the hold verdict.
    """

    id: int
    level: int
    tier: int
    utility: float
    reason: str
    near_top: bool = False
    rule: str = ""
    slips: bool = False
    covers: tuple[str, ...] = ()
    near_kept_free: bool = False


@dataclass(frozen=True)
class RuleCriticResult:
    """Decision plus audit.

    Attributes
    ----------
    decision : Decision
    audits : tuple of CandidateAudit
        One per candidate, in ID order.
    """

    decision: Decision
    audits: tuple[CandidateAudit, ...]


#: Part names that stand for an object's top: a task that keeps one free and takes the body cannot come from above.
TOP_PARTS = ("top", "opening", "lid", "cap", "rim", "mouth", "neck")


def _kept_tops(task: TaskSpec) -> list[str]:
    """The parts at the object's top (an opening, a lid) that the task keeps free."""
    return [p for p in task.avoid_parts if p in TOP_PARTS]


def _body_below_kept_top(task: TaskSpec) -> bool:
    """True when the task may take the body and keeps the top free (a tin handed over by its body, its top clear).

    A hand that takes a body from above passes its fingers beside the top on the way down and
    covers it, so a top-down grasp on the body is rejected for such a task whatever the
    knowledge's approach says for the object; a grasp on a handle (a mug's, a kettle's) is
    not: the handle stands beside the top.
    """
    return "body" in task.grasp_parts and bool(_kept_tops(task))


def _body_from_above(d: Descriptor, task: TaskSpec, role: str, cfg: RuleCriticConfig) -> str | None:
    """Why a steep grasp on the body passes a top the task keeps free (see :func:`_body_below_kept_top`), or None."""
    on_body = role == "grasp:body" or (not role.startswith("grasp:") and task.grasp_parts == ("body",))
    if on_body and _body_below_kept_top(task) and d.approach_tilt_deg < cfg.top_down_tilt_deg:
        return (f"top-down ({d.approach_tilt_deg:.0f} deg, steeper than top_down_tilt_deg "
                f"{cfg.top_down_tilt_deg:g}) on the body: the fingers pass the top on the way down, "
                f"which the {task.action} task needs clear")
    return None


def _covers_top(d: Descriptor, task: TaskSpec, side_only: bool, object_height_m: float | None,
                cfg: RuleCriticConfig) -> tuple[str, str] | None:
    """(rule, why) the grasp would cover the top a side-only task needs clear, or None."""
    if not side_only:
        return None
    if d.z_tag == "upper" and d.approach_tilt_deg < cfg.top_down_tilt_deg:
        return "task:top_down_tilt_deg", (
            f"top-down ({d.approach_tilt_deg:.0f} deg, steeper than top_down_tilt_deg {cfg.top_down_tilt_deg:g}) "
            f"over the upper third would cover the top, which the {task.action} task needs clear")

    if object_height_m is None:
        return None
    kept_tops = _kept_tops(task)
    if only_untouched(task.action, task.target_object, kept_tops):  # a rim kept untouched, not clear (hanging)
        clearance = cfg.touch_only_clearance_m
        rule, limit = "task:touch_only_clearance_m", f"touch_only_clearance_m {clearance * 100:.1f} cm"
    else:
        clearance = min(cfg.top_clearance_m, cfg.top_clearance_fraction * object_height_m)
        rule, limit = "task:top_clearance", (
            f"{clearance * 100:.1f} cm = min(top_clearance_m {cfg.top_clearance_m * 100:.1f} cm, "
            f"top_clearance_fraction {cfg.top_clearance_fraction:g} x height {object_height_m * 100:.1f} cm)")
    if object_height_m - d.z_m < clearance:
        return rule, (f"{(object_height_m - d.z_m) * 100:.1f} cm below the top, less than {limit}: the hand would "
                      f"reach the top, which the {task.action} task needs clear")
    return None


def _audit(d: Descriptor, task: TaskSpec, roles: dict[str, str], side_only: bool, heights: tuple[str, ...],
           object_height_m: float | None, cfg: RuleCriticConfig) -> CandidateAudit:
    role = roles.get(d.part_label or "", "other")
    where = f"on the {d.part_label}" if d.part_label else "part unknown"
    if d.approach_tilt_deg > cfg.max_tilt_deg:
        return CandidateAudit(d.id, 1, 0, 0.0, f"approaches from below ({d.approach_tilt_deg:.0f} deg, more than "
                                              f"max_tilt_deg {cfg.max_tilt_deg:g})", rule="safety:max_tilt_deg")
    if d.z_m < cfg.min_height_m:
        return CandidateAudit(d.id, 1, 0, 0.0, f"{d.z_m * 1000:.1f} mm above the table, less than min_height_m "
                                              f"{cfg.min_height_m * 1000:g} mm: tabletop contact risk",
                              rule="safety:min_height_m")
    if role.startswith("avoid:"):
        return CandidateAudit(d.id, 2, 0, 0.0, f"{where}, which is the {role[6:]} to keep free", rule="task:avoid_part")
    covers = _covers_top(d, task, side_only, object_height_m, cfg)
    if covers is not None:
        return CandidateAudit(d.id, 2, 0, 0.0, covers[1], rule=covers[0])
    from_above = _body_from_above(d, task, role, cfg)
    if from_above is not None:
        return CandidateAudit(d.id, 2, 0, 0.0, from_above, rule="task:body_from_above")
    utility = d.score
    if heights and d.z_tag in heights:
        utility += cfg.height_bonus * (1.0 if d.z_tag == heights[0] else 0.5)
    if d.arm_alignment == "facing_outwards":
        utility += cfg.outward_bonus
    if d.keep_free_clearance_m is not None:
        utility += cfg.clearance_bonus * min(d.keep_free_clearance_m / cfg.clearance_scale_m, 1.0)
    if d.com_offset_m is not None:
        utility += cfg.com_bonus * (1.0 - min(d.com_offset_m / cfg.com_scale_m, 1.0))
    on_grasp_part = role.startswith("grasp:") and role[6:] in task.grasp_parts
    tier = task.grasp_parts.index(role[6:]) if on_grasp_part else len(task.grasp_parts)
    what = f"on the {role[6:]} ({d.part_label})" if on_grasp_part else where
    near_top = _near_top(d, task, side_only, object_height_m, cfg)
    reason = (f"{what}, tilt {d.approach_tilt_deg:.0f} deg, {d.z_tag} third, {d.arm_alignment.replace('_', ' ')}"
              + (f", {(object_height_m or 0.0) * 100 - d.z_m * 100:.1f} cm below the top (less than "
                 f"{cfg.top_clearance_m * 100:.1f} cm)" if near_top else ""))
    covered = tuple(dict.fromkeys(roles[c][6:] for c in d.covers if roles.get(c, "").startswith("avoid:")))
    if covered:
        reason += f", the hand above the {', '.join(covered)} ({', '.join(d.covers)}), to keep free"
    clearance = d.keep_free_clearance_m
    near_free = clearance is not None and clearance < cfg.keep_free_margin_m
    if clearance is not None and near_free:
        reason += (f", the hand {clearance * 1000:.0f} mm from a part to keep free "
                   f"(less than keep_free_margin_m {cfg.keep_free_margin_m * 1000:g} mm)")
    slip = _slip(d) if cfg.hold_rule else None
    if slip is not None:
        return CandidateAudit(d.id, 3, tier, utility, f"{reason}; {slip[1]}", near_top, rule=slip[0], slips=True,
                              covers=covered, near_kept_free=near_free)
    return CandidateAudit(d.id, 3, tier, utility, reason, near_top, covers=covered, near_kept_free=near_free)


def _slip(d: Descriptor) -> tuple[str, str] | None:
    """(rule, why) the hold model predicts the grasp not to hold, or None (it holds, or did not run)."""
    if d.predicted_hold is not False:
        return None
    com = "" if d.com_offset_m is None else f", centre of mass {d.com_offset_m * 100:.1f} cm away"
    if d.hold_limiting == "contact":
        return "hold:contact", f"predicted not to hold: too few seen points between the pads{com}"
    return "hold:slip_margin", (f"predicted to slip: hold margin {d.hold_margin or 0.0:.2f}, below the hold "
                                f"model's min_margin ({d.hold_limiting}){com}")


def _near_top(d: Descriptor, task: TaskSpec, side_only: bool, object_height_m: float | None,
              cfg: RuleCriticConfig) -> bool:
    """Whether an accepted grasp's palm edge comes nearer a top kept clear than the full clearance allows."""
    if not side_only or object_height_m is None:
        return False
    kept_tops = _kept_tops(task)
    if not kept_tops or only_untouched(task.action, task.target_object, kept_tops):
        return False
    # the palm's front edge rises above the centre by its offset along a downward-tilted approach plus its half
    # height across it; level (90 deg) that is the half height that top_clearance_m already holds
    tilt = math.radians(min(max(d.approach_tilt_deg, 0.0), 90.0))
    rise = cfg.palm_offset_m * math.cos(tilt) + cfg.palm_half_height_m * math.sin(tilt)
    return object_height_m - d.z_m < cfg.top_clearance_m - cfg.palm_half_height_m + rise


def rule_critic(task: TaskSpec, descriptors: Sequence[Descriptor], config: RuleCriticConfig | None = None,
                object_height_m: float | None = None) -> RuleCriticResult:
    """Rank the candidates for ``task`` by the decision hierarchy (see the module docstring).

    Parameters
    ----------
    task : TaskSpec
        The parsed task (its action selects the reasoner's knowledge).
    descriptors : sequence of Descriptor
        The reachable candidates, with ``part_label`` set where parts are known.
    config : RuleCriticConfig, optional
    object_height_m : float, optional
        Height of the object's top above the table (from the depth), for the top clearance rule.

    Returns
    -------
    RuleCriticResult
        ``decision.source == "rule"``, or ``"fallback:best-score"`` when everything was rejected
        and the policy is ``"fallback"``.
    """
    cfg = config or RuleCriticConfig()
    action = ACTIONS.get(task.action)
    side_only = action is not None and action.approach_for(task.target_object) == "side"
    heights = action.preferred_heights if action is not None else ()
    ordered = sorted(descriptors, key=lambda d: d.id)
    roles = part_roles_by_label(task, [label for d in descriptors for label in (d.part_label, *d.covers) if label])
    audits = tuple(_audit(d, task, roles, side_only, heights, object_height_m, cfg) for d in ordered)
    # task validity before hold: the task's part tiers first, then the hold verdict within a tier
    def covered(a: CandidateAudit) -> tuple[bool, ...]:
        return tuple(part in a.covers for part in task.avoid_parts) if cfg.cover_rule else ()

    accepted = sorted((a for a in audits if a.level == 3),
                      key=lambda a: (a.tier, covered(a), a.near_kept_free, a.slips, a.near_top, -a.utility, a.id))
    keep = list(task.avoid_parts)
    constraint = (f"keep the {', '.join(keep)} of the {task.target_object} free" if keep
                  else f"hold the {task.target_object} stably")
    if side_only:
        constraint += "; do not cover the top from above"
    if task.grasp_parts:
        constraint += f"; take it by the {' or '.join(task.grasp_parts)}"
    verdicts = {1: "rejected (safety)", 2: "rejected (task)", 3: "ok"}
    analysis = "; ".join(f"{a.id}: {'rejected (hold)' if a.slips else verdicts[a.level]} - {a.reason}"
                         for a in audits)
    if not accepted:
        reason = "the rule critic rejected every candidate"
        passed = [d for d, a in zip(ordered, audits, strict=True) if a.level > 1]
        # a part to keep free is never taken by the fallback: a grasp centred on it, nor one covering the top when
        # the part kept free is the top (a container's opening or lid)
        top_free = side_only and any("top" in (part_cue(task.target_object, p) or "").split() for p in task.avoid_parts)
        safe = [d for d in passed if cfg.fallback_on_avoided or not (
            roles.get(d.part_label or "", "other").startswith("avoid:")
            or (top_free and _covers_top(d, task, side_only, object_height_m, cfg) is not None)
            or _body_from_above(d, task, roles.get(d.part_label or "", "other"), cfg) is not None)]
        if cfg.when_none_valid == "abstain" or not safe:
            if safe or not audits:
                why = f"{reason}; abstaining"
            elif passed:
                why = (f"{reason}; the {len(passed)} that passed safety lie on or cover a part to keep free "
                       f"({', '.join(task.avoid_parts)}), never executed; abstaining")
            else:
                why = f"{reason}, all for safety; abstaining"
            decision = Decision((), None, constraint, analysis, why, "rule", reason)
        else:
            fallback = best_score_decision(safe, f"{reason}; best proposal score among the {len(safe)} that passed "
                                                 f"safety taken", "fallback:best-score")
            decision = Decision(fallback.ranked_ids, fallback.selected_id, constraint, analysis, fallback.reasoning,
                                fallback.source, fallback.fallback_reason)
        return RuleCriticResult(decision, audits)
    ranked = tuple(a.id for a in accepted)
    best = accepted[0]
    slipping = sum(a.slips for a in accepted)
    held = ("" if not slipping else f"; {slipping} of them predicted not to hold, ranked last in their tier"
            if not best.slips else "; the first is not predicted to hold (none of its tier is), kept for retry")
    reasoning = (f"{len(accepted)} of {len(audits)} candidates pass safety and task validity{held}; "
                 f"ID {best.id} is first: {best.reason} (utility {best.utility:.3f}). {task.rationale[:1].upper()}"
                 f"{task.rationale[1:]}".strip())
    return RuleCriticResult(Decision(ranked, ranked[0], constraint, analysis, reasoning, "rule"), audits)
