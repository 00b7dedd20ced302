"""The evaluation's task table: which object each task uses and when a trial counts as task-valid.

This table belongs to the evaluation. It deliberately shares no code or data with
the pipeline's task knowledge (``tograsp.reasoning``): the verdicts are written
here, once, over the physical :class:`~tograsp.sim.outcome.TrialOutcome` only.

Rules are over part names of the generated objects (see :mod:`tograsp.sim.objects`).

:data:`TASKS` holds the original rows. :data:`GENERALISATION_TASKS` holds rows over the
families added to test generalisation (thermos, bottle, pot, pan, ladle, spatula,
screwdriver): they are kept apart because the pipeline's own task knowledge and the
sentence suite do not cover those objects yet (merge them into :data:`TASKS` when they
do). :func:`task_definition`, :func:`family_for_task` and :func:`judge` accept both;
:data:`ALL_TASKS` is their union.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from tograsp.core.errors import InputError, describe
from tograsp.sim.outcome import TrialOutcome

__all__ = ["TaskVerdict", "TaskDefinition", "TASKS", "GENERALISATION_TASKS", "ALL_TASKS", "task_names",
           "task_definition", "family_for_task", "judge"]


@dataclass(frozen=True)
class TaskVerdict:
    """Whether one trial satisfied a task.

    Attributes
    ----------
    task : str
        Task name.
    valid : bool
        True when every requirement held.
    stable : bool
        The object was lifted and held (the task-free success criterion).
    reasons : tuple of str
        Each failed requirement, in words (empty when valid).
    """

    task: str
    valid: bool
    stable: bool
    reasons: tuple[str, ...] = ()


@dataclass(frozen=True)
class TaskDefinition:
    """One row of the task table.

    Attributes
    ----------
    name : str
        Task name (``"pour_travel_mug"``).
    families : tuple of str
        Object families the task is posed on; the first is used to draw scenes.
    instruction : str
        The sentence given to the pipeline.
    grasp_parts : tuple of str
        Parts the gripper may touch (every contact must be on one of them).
    keep_clear : tuple of str
        Parts that must not be touched, approached within the clearance, or covered from above
        (whatever their role: hanging keeps the handle, a grasp-role part, free).
    require_touch : tuple of str
        Parts that must be touched (empty: any of ``grasp_parts``).
    max_tilt_deg : float or None
        Largest tilt of the object while held (None: no limit).
    paper : str
        Where the task comes from (``"S1"`` structured critic, ``"S2"`` Hi-RAGrasp).
    required_parts : tuple of str
        Parts the object must have for the task to be possible at all (hanging a cup by its
        handle needs a handle; the generator also makes cups without one): a trial on an object
        without them is invalid, whatever was grasped.
    may_cover : tuple of str
        Parts of ``keep_clear`` that the hand may be above, as long as it keeps the clearance: a
        lid that stays shut is not in the way of pouring whatever is over it, and a kettle's bail
        handle arches over its lid, so every grasp of that handle is above the lid. An opening
        (the S1 rule: the opening stays clear) is never in it.
    """

    name: str
    families: tuple[str, ...]
    instruction: str
    grasp_parts: tuple[str, ...]
    keep_clear: tuple[str, ...] = ()
    require_touch: tuple[str, ...] = ()
    max_tilt_deg: float | None = None
    paper: str = ""
    required_parts: tuple[str, ...] = ()
    may_cover: tuple[str, ...] = ()
    extra_rule: Callable[[TrialOutcome], list[str]] | None = field(default=None, compare=False)

    @property
    def family(self) -> str:
        """The family scenes for this task are drawn with."""
        return self.families[0]

    def judge(self, outcome: TrialOutcome) -> TaskVerdict:
        """The verdict of ``outcome`` for this task."""
        reasons: list[str] = []
        if outcome.object_family not in self.families:
            reasons.append(f"grasped a {outcome.object_family}, the task needs one of {list(self.families)}")
        for part in self.required_parts:
            if part not in outcome.part_roles:
                reasons.append(f"the {outcome.object_family} has no {part}: the task cannot be done with it")
        stable = outcome.lifted and outcome.held
        if not outcome.lifted:
            reasons.append("object not lifted")
        elif not outcome.held:
            reasons.append("object not held for the whole hold")
        stray = [p for p in outcome.touched_parts if p not in self.grasp_parts]
        if stray:
            reasons.append(f"gripper touched {stray}, only {list(self.grasp_parts)} allowed")
        if not outcome.touched_parts:
            reasons.append("gripper touched nothing of the object")
        for part in self.require_touch:
            if part not in outcome.touched_parts:
                reasons.append(f"gripper did not touch the {part}")
        for part in self.keep_clear:
            if part in outcome.touched_parts:
                continue  # already reported as a stray contact
            distance = outcome.part_min_distance_m.get(part)
            if distance is not None and distance < outcome.clearance_m:
                reasons.append(f"gripper came within {distance * 1000:.0f} mm of the {part} "
                               f"(clearance {outcome.clearance_m * 1000:.0f} mm)")
            over = outcome.over_parts if outcome.over_parts is not None else outcome.over_functional_parts
            if part in over and part not in self.may_cover:
                reasons.append(f"gripper over the {part}")
        if self.max_tilt_deg is not None and stable and outcome.tilt_deg_while_held > self.max_tilt_deg:
            reasons.append(f"object tilted {outcome.tilt_deg_while_held:.0f} deg while held "
                           f"(limit {self.max_tilt_deg:.0f})")
        if self.extra_rule is not None:
            reasons.extend(self.extra_rule(outcome))
        return TaskVerdict(self.name, not reasons, stable, tuple(reasons))


def _table() -> dict[str, TaskDefinition]:
    rows = [
        TaskDefinition("pour_travel_mug", ("travel_mug",), "Pour water from the travel mug.", ("body",),
                       keep_clear=("opening", "lid"), max_tilt_deg=30.0, paper="S1"),
        TaskDefinition("pour_kettle", ("kettle",), "Pour water from the kettle.", ("handle",),
                       keep_clear=("spout", "lid"), require_touch=("handle",), paper="S1", may_cover=("lid",)),
        TaskDefinition("hammer_nail", ("hammer",), "Hammer a nail with the hammer.", ("handle",),
                       keep_clear=("head",), paper="S1/S2"),
        TaskDefinition("cut", ("knife",), "Cut the bread with the knife.", ("handle",), keep_clear=("blade",),
                       paper="S2"),
        TaskDefinition("poke", ("fork",), "Poke the food with the fork.", ("handle",), keep_clear=("tines",),
                       paper="S2"),
        TaskDefinition("scoop", ("spoon",), "Scoop the sugar with the spoon.", ("handle",), keep_clear=("bowl",),
                       paper="S2"),
        TaskDefinition("comb", ("comb",), "Comb the hair.", ("grip",), keep_clear=("teeth",), paper="S2"),
        TaskDefinition("brush_oil", ("brush",), "Brush oil on the pan with the brush.", ("handle",),
                       keep_clear=("bristles",), paper="S2"),
        TaskDefinition("sweep_with_hammer_head", ("hammer",), "Sweep the crumbs aside with the hammer's head.",
                       ("head",), require_touch=("head",), paper="S2"),
        TaskDefinition("hang_cup", ("cup", "mug"), "Hang the cup on the rack by its handle.", ("body",),
                       keep_clear=("handle",), paper="S2", required_parts=("handle",)),
    ]
    return {row.name: row for row in rows}


def _not_over(part: str) -> Callable[[TrialOutcome], list[str]]:
    """A rule: the gripper must not cover ``part`` from above (touching it is already a stray contact)."""

    def rule(outcome: TrialOutcome) -> list[str]:
        over = outcome.over_parts if outcome.over_parts is not None else outcome.over_functional_parts
        return [f"gripper over the {part}"] if part in over else []

    return rule


def _generalisation_table() -> dict[str, TaskDefinition]:
    # The same protocols (S1 pouring with the top clear, S2 tool use by the handle) on the new families;
    # part names are those of tograsp.sim.objects, the same in every variant of a family.
    rows = [
        TaskDefinition("pour_thermos", ("thermos",), "Pour the coffee from the thermos.", ("body",),
                       keep_clear=("opening", "lid"), max_tilt_deg=30.0, paper="S1 protocol, new family"),
        TaskDefinition("pour_bottle", ("bottle",), "Pour water from the bottle.", ("body",), keep_clear=("cap",),
                       max_tilt_deg=30.0, paper="S1 protocol, new family"),
        # a pot's side handles sit just below the rim, closer to it than the clearance: the rim must not be
        # touched or covered, but the fingers may come near it
        TaskDefinition("pour_pot", ("pot",), "Pour the soup from the pot.", ("handle",), require_touch=("handle",),
                       paper="S1 protocol, new family", extra_rule=_not_over("opening")),
        TaskDefinition("fry_pan", ("pan",), "Fry an egg in the pan.", ("handle",), keep_clear=("surface",),
                       require_touch=("handle",), paper="S2 protocol, new family"),
        TaskDefinition("scoop_ladle", ("ladle",), "Scoop the soup with the ladle.", ("handle",), keep_clear=("bowl",),
                       paper="S2 protocol, new family"),
        TaskDefinition("flip_spatula", ("spatula",), "Flip the pancake with the spatula.", ("handle",),
                       keep_clear=("blade",), paper="S2 protocol, new family"),
        TaskDefinition("screw", ("screwdriver",), "Tighten the screw with the screwdriver.", ("handle",),
                       keep_clear=("tip",), paper="S2 protocol, new family"),
    ]
    return {row.name: row for row in rows}


#: Task name -> definition (the original table).
TASKS: Mapping[str, TaskDefinition] = _table()
#: Task name -> definition, for the families added to test generalisation (see the module docstring).
GENERALISATION_TASKS: Mapping[str, TaskDefinition] = _generalisation_table()
#: Both tables.
ALL_TASKS: Mapping[str, TaskDefinition] = {**TASKS, **GENERALISATION_TASKS}


def task_names(include_generalisation: bool = False) -> tuple[str, ...]:
    """Names of the tasks in :data:`TASKS` (and :data:`GENERALISATION_TASKS` when ``include_generalisation``)."""
    return tuple(ALL_TASKS if include_generalisation else TASKS)


def task_definition(task: str) -> TaskDefinition:
    """The row for ``task``, from :data:`TASKS` or :data:`GENERALISATION_TASKS`.

    Raises
    ------
    InputError
        If the task is in neither table; the message lists the tasks.
    """
    if task not in ALL_TASKS:
        raise InputError(describe("task", f"one of {sorted(ALL_TASKS)}", repr(task)))
    return ALL_TASKS[task]


def family_for_task(task: str) -> str:
    """The object family a task is drawn with (the first of its families); see :func:`task_definition`."""
    return task_definition(task).families[0]


def judge(task: str, outcome: TrialOutcome) -> TaskVerdict:
    """The verdict of ``outcome`` for ``task``; see :func:`task_definition`."""
    return task_definition(task).judge(outcome)
