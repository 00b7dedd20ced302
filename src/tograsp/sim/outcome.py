"""The outcome of one simulated grasp trial, measured from physics only.

This module does not import MuJoCo, so the evaluation's task table can use it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

__all__ = ["GRIPPER_LINKS", "TrialOutcome"]

#: Names of the gripper's links as they appear in :attr:`TrialOutcome.link_contacts`.
GRIPPER_LINKS: tuple[str, str, str] = ("left_finger", "right_finger", "palm")


@dataclass(frozen=True)
class TrialOutcome:
    """What happened when the floating gripper executed one grasp.

    Every field comes from contacts and body motion in the simulator, never from
    what the pipeline believed about the grasp.

    Attributes
    ----------
    target_object : str
        Object the trial is judged on (given, or the object the fingers touched most).
    object_family : str
        Generator family of the target object.
    part_roles : Mapping[str, str]
        Part name -> role of the target object (``"grasp"``, ``"functional"``, ``"neutral"``).
    lifted : bool
        The object rose at least ``lift_fraction`` of the commanded lift by the end of the lift.
    held : bool
        At the end of the hold the object was still raised and touching a finger.
    lift_height_m : float
        Rise of the object's centre of mass at the end of the hold, metres.
    link_contacts : Mapping[str, tuple of str]
        Gripper link (``left_finger``, ``right_finger``, ``palm``) -> target parts it touched
        at any time during approach, close, lift and hold (sorted).
    touched_parts : tuple of str
        Union of the parts in ``link_contacts`` (sorted).
    held_parts : tuple of str
        Parts in contact with the gripper at the end of the hold (sorted; empty when dropped).
    part_min_distance_m : Mapping[str, float]
        Part -> smallest distance between any gripper link and the part during the
        trial, metres (0 on contact; capped at the measurement range).
    near_functional_parts : tuple of str
        Functional parts that a gripper link came within ``clearance_m`` of (or touched).
    over_functional_parts : tuple of str
        Functional parts that some gripper link was above (inside the part's footprint, higher than its base).
    over_parts : tuple of str or None
        Every part, whatever its role, that some gripper link was above (the same test); None in an outcome
        that did not measure it (then the functional ones are all that is known).
    clearance_m : float
        The clearance distance used.
    table_collision_during_approach : bool
        A gripper link touched the table before the jaws closed.
    pregrasp_collision : bool
        The gripper was already in contact with something at the pre-grasp pose.
    other_objects_touched : tuple of str
        Other objects that a gripper link touched (clutter).
    tilt_deg_while_held : float
        Largest angle, degrees, between the object's orientation when the lift started and during the hold.
    final_width_m : float
        Jaw opening at the end of the hold, metres.
    sim_time_s : float
        Simulated duration of the trial.
    wall_time_s : float
        Wall-clock time the trial took.
    """

    target_object: str
    object_family: str
    part_roles: Mapping[str, str]
    lifted: bool
    held: bool
    lift_height_m: float
    link_contacts: Mapping[str, tuple[str, ...]]
    touched_parts: tuple[str, ...]
    held_parts: tuple[str, ...]
    part_min_distance_m: Mapping[str, float]
    near_functional_parts: tuple[str, ...]
    over_functional_parts: tuple[str, ...]
    clearance_m: float
    table_collision_during_approach: bool
    pregrasp_collision: bool
    other_objects_touched: tuple[str, ...] = ()
    tilt_deg_while_held: float = 0.0
    final_width_m: float = 0.0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    extra: Mapping[str, float] = field(default_factory=dict)
    over_parts: tuple[str, ...] | None = None

    @property
    def functional_clear(self) -> bool:
        """No gripper link touched, came near, or was over a functional part."""
        return not self.near_functional_parts and not self.over_functional_parts

    def parts_with_role(self, role: str) -> tuple[str, ...]:
        """Names of the target's parts with ``role``."""
        return tuple(sorted(p for p, r in self.part_roles.items() if r == role))

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dict of every field."""
        return {
            "target_object": self.target_object, "object_family": self.object_family,
            "part_roles": dict(self.part_roles), "lifted": self.lifted, "held": self.held,
            "lift_height_m": self.lift_height_m,
            "link_contacts": {k: list(v) for k, v in self.link_contacts.items()},
            "touched_parts": list(self.touched_parts), "held_parts": list(self.held_parts),
            "part_min_distance_m": dict(self.part_min_distance_m),
            "near_functional_parts": list(self.near_functional_parts),
            "over_functional_parts": list(self.over_functional_parts), "clearance_m": self.clearance_m,
            "over_parts": None if self.over_parts is None else list(self.over_parts),
            "functional_clear": self.functional_clear,
            "table_collision_during_approach": self.table_collision_during_approach,
            "pregrasp_collision": self.pregrasp_collision,
            "other_objects_touched": list(self.other_objects_touched),
            "tilt_deg_while_held": self.tilt_deg_while_held, "final_width_m": self.final_width_m,
            "sim_time_s": self.sim_time_s, "wall_time_s": self.wall_time_s, "extra": dict(self.extra),
        }
