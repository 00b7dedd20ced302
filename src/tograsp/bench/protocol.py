"""The structured-critic paper's evaluation protocol: tasks x ablation groups x trials (S1 IV-A).

A trial is a seeded single-object simulated scene for the task's object; the pipeline
chooses grasps from the rendered observation only, the simulator executes them with
ranked retry, and the evaluation's task table judges the executed grasp. A trial
counts when the executed grasp is lifted and held **and** task-valid (the paper's
task-valid executed-selection rate). Results are raw counts, as in the paper's Table I,
with Wilson 95% intervals, Fisher's exact test of D against A and B, and the failure
modes. The headline counts one attempt per trial (Table I excludes retry); ranked retry
is a separate row over the same executions.

Groups: A = {semantic isolation off, critic off}, B = {on, off}, C = {off, on},
D = {on, on}, with the pipeline's offline reasoners (rule parser, geometric part cues,
rule critic) unless the pipeline configuration names the VLM critic.

The default camera is the world's angled one, mounted above the table and looking
down at the object from the robot's side: a camera straight overhead sees only the lid
of a travel mug, so no candidate could take its body.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field, replace
from typing import Any

from tograsp.bench.stats import Rate, fisher_p, rate
from tograsp.bench.tasks import judge, task_definition
from tograsp.core.errors import InputError, describe
from tograsp.execution.routine import execute_ranked
from tograsp.grasping.kinematics import arm_preset
from tograsp.pipeline import GROUPS, PipelineConfig, Selection, group_config, select_grasp_views

__all__ = ["GROUPS", "FAILURE_MODES", "ProtocolConfig", "run_protocol", "why_not_executed"]

logger = logging.getLogger(__name__)


#: The camera that decides, with ``views=2``, when the first camera's view offers no grasp: the
#: mirror image of the angled camera through the table's centre (:func:`tograsp.sim.camera.default_cameras`).
SECOND_VIEW: dict[str, str] = {"angled": "angled_far"}


def check_views(views: object, camera: str, owner: str) -> None:
    """Refuse a number of views other than 1 or 2, and a second view for a camera that has none."""
    if isinstance(views, bool) or views not in (1, 2):
        raise InputError(describe(f"{owner}.views", "1 or 2", repr(views)))
    if views == 2 and camera not in SECOND_VIEW:
        raise InputError(describe(f"{owner}.camera", f"one of {sorted(SECOND_VIEW)} with views=2", repr(camera),
                                  "A second view is defined for the angled camera (its mirror, angled_far)."))


@dataclass(frozen=True)
class ProtocolConfig:
    """Settings of the protocol.

    Attributes
    ----------
    tasks : tuple of str
        Tasks of the evaluation's table (default: the paper's three).
    groups : tuple of str
        Ablation groups among ``"A"``-``"D"``.
    trials : int
        Trials per task and group (10 in the paper; 20 here by default, for tighter intervals).
    seed : int
        Seed of the first trial; trial ``i`` of every task and group uses ``seed + i``,
        so the groups see the same scenes.
    camera : str
        Simulated camera (``"angled"``, or ``"overhead"``: straight down, as in the paper).
    split : {"tune", "test"} or None
        Generator split of the objects (:mod:`tograsp.sim.objects`); ``seed`` must lie in its
        seeds (tune 0-999, test 1000-1999). Reported numbers use ``"test"``; None draws any
        variant with the full size ranges.
    max_attempts : int
        Attempts that count for the headline rate: 1, as in the paper's Table I (no retry).
    retry_attempts : int
        Ranked-retry budget of the separate "with retry" row (the first attempts are the
        same executions: retry only continues down the ranked list). 0 runs no retry.
    pipeline : PipelineConfig
        Base settings; each group sets its two switches.
    arm : str or None
        Arm preset (:data:`tograsp.grasping.kinematics.ARM_PRESETS`: ``"ur5e"``, ``"panda"``,
        ``"tm5_700"``) whose IK checks the shortlist in every group (``PipelineConfig.arm``), as
        the critic paper's motion-planning extension would; None leaves it to ``pipeline``.
        A trial whose every reachable candidate the arm cannot reach fails as
        ``"kinematically infeasible"``.
    views : int
        1 (default; the paper's one camera) or 2: when the first camera's view offers no grasp,
        the :data:`SECOND_VIEW` camera's view of the same scene decides
        (:func:`tograsp.pipeline.select_grasp_views`; not fused).
    """

    tasks: tuple[str, ...] = ("pour_travel_mug", "pour_kettle", "hammer_nail")
    groups: tuple[str, ...] = ("A", "B", "C", "D")
    trials: int = 20
    seed: int = 0
    camera: str = "angled"
    split: str | None = None
    max_attempts: int = 1
    retry_attempts: int = 3
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    arm: str | None = None
    views: int = 1

    def __post_init__(self) -> None:
        check_views(self.views, self.camera, "ProtocolConfig")


#: Failure modes of a trial, after the paper's failure analysis (S1 IV-C), from what the record and physics say.
FAILURE_MODES = ("no reachable candidate", "kinematically infeasible", "critic rejected all", "execution failure",
                 "task-invalid grasp")


def _arm_counts(selection: Any) -> tuple[int, int]:
    """(candidates the arm's IK checked, of which feasible) in ``selection``'s record (0, 0 when it did not run)."""
    if not selection.record.has_stage("arm_feasibility"):
        return 0, 0
    result = selection.record.result("arm_feasibility")
    return (int(result.checked), int(result.feasible)) if result is not None else (0, 0)


def why_not_executed(selection: Selection) -> str:
    """The failure reason of a trial that executed nothing: why no candidate was left, or what the critic said.

    When the critic rejected every candidate, its per-candidate analysis is quoted (e.g. "1: rejected (task) -
    on the top, which is the opening to keep free"), shortened to 240 characters.
    """
    critic_note = str(selection.record.fallbacks.get("critic", ""))
    if critic_note.startswith("no reachable candidate ("):
        return critic_note.removesuffix("; nothing to execute")
    if "rejected every candidate" in critic_note:
        analysis = selection.decision.kinematic_analysis.strip()
        return f"{critic_note}: {analysis}" if len(analysis) <= 240 else f"{critic_note}: {analysis[:237]}..."
    return "no reachable candidate"


def _failure_mode(selection: Any, held: bool, valid: bool) -> str | None:
    """The failure mode of one trial (None for a task-valid one)."""
    if valid:
        return None
    if not selection.ranked:
        checked, feasible = _arm_counts(selection)
        if checked and not feasible:
            return "kinematically infeasible"
        critic = selection.record.stage("critic").fallback_reason or ""
        return "critic rejected all" if "rejected every candidate" in critic else "no reachable candidate"
    return "task-invalid grasp" if held else "execution failure"


def _within(outcomes: list[Any], task_name: str, attempts: int) -> tuple[bool, bool, list[str]]:
    """(held, task-valid, reasons) counting only the first ``attempts`` executions of the ranked list."""
    used = outcomes[:attempts]
    if not used:
        return False, False, ["no attempt"]
    held_at = next((i for i, outcome in enumerate(used) if outcome.held), None)
    verdict = judge(task_name, used[held_at if held_at is not None else -1])
    held = held_at is not None
    return held, bool(held and verdict.valid), list(verdict.reasons)


def run_protocol(config: ProtocolConfig | None = None) -> dict[str, Any]:
    """Run every task x group x trial; returns counts and Wilson intervals per cell, tests, failure modes, trials."""
    from tograsp.sim.robot import SimRobot
    from tograsp.sim.world import SceneConfig, SimWorld

    cfg = config or ProtocolConfig()
    unknown = [g for g in cfg.groups if g not in GROUPS]
    if unknown or cfg.trials < 1 or cfg.max_attempts < 1 or cfg.retry_attempts < 0:
        raise InputError(describe("groups/trials/attempts", f"groups among {sorted(GROUPS)}, trials >= 1, "
                                  "max_attempts >= 1, retry_attempts >= 0",
                                  (list(cfg.groups), cfg.trials, cfg.max_attempts, cfg.retry_attempts)))
    base = cfg.pipeline if cfg.arm is None else replace(cfg.pipeline, arm=cfg.arm)
    if base.arm is not None:
        arm_preset(base.arm)  # an unknown arm fails here, before any trial
    pipelines = {g: group_config(g, base) for g in cfg.groups}
    budget = max(cfg.max_attempts, cfg.retry_attempts)
    rows: list[dict[str, Any]] = []
    started = time.perf_counter()
    for task_name in cfg.tasks:
        task = task_definition(task_name)
        family = task.families[0]
        for group, pipeline_cfg in pipelines.items():
            for i in range(cfg.trials):
                seed = cfg.seed + i
                with SimWorld.from_seed(seed, family, scene=SceneConfig(family=family, split=cfg.split)) as world:
                    observation = world.render(cfg.camera).observation
                    gate = replace(pipeline_cfg.reachability, base_frame=observation.base_frame)
                    views = [observation] + [world.render(SECOND_VIEW[cfg.camera]).observation
                                             for _ in range(cfg.views - 1)]
                    selection = select_grasp_views(views, task.instruction, replace(pipeline_cfg, reachability=gate))
                    row: dict[str, Any] = {"task": task_name, "group": group, "seed": seed,
                                           "selected_id": selection.decision.selected_id,
                                           "decision_source": selection.decision.source, "attempts": 0,
                                           "held": False, "task_valid": False,
                                           "reasons": [why_not_executed(selection)],
                                           "task_valid_with_retry": False}
                    row.update(_predicted_hold(selection))
                    if selection.ranked:
                        robot = SimRobot(world)
                        report = execute_ranked(robot, selection.ranked, budget)
                        row["first_held"] = bool(robot.outcomes[0].held) if robot.outcomes else None
                        held, valid, reasons = _within(robot.outcomes, task_name, cfg.max_attempts)
                        _, valid_retry, _ = _within(robot.outcomes, task_name, max(cfg.retry_attempts, 1))
                        row.update(attempts=min(len(report.attempts), cfg.max_attempts), held=held, task_valid=valid,
                                   reasons=reasons, task_valid_with_retry=valid_retry,
                                   attempts_with_retry=len(report.attempts))
                    row["arm_checked"], row["arm_feasible"] = _arm_counts(selection)
                    row["failure_mode"] = _failure_mode(selection, row["held"], row["task_valid"])
                rows.append(row)
                logger.info("%s group %s seed %d: held %s, task-valid %s", task_name, group, seed, row["held"],
                            row["task_valid"])
    return _summarise(cfg, rows, time.perf_counter() - started)


def _predicted_hold(selection: Any) -> dict[str, Any]:
    """The hold model's verdict on the first grasp of the ranking: ``predicted_hold`` (None: nothing ranked, or no
    model), ``hold_margin`` and ``hold_limited_by``."""
    first = selection.ranked[0].candidate_id if selection.ranked else None
    d = next((d for d in selection.descriptors if d.id == first), None)
    return {"predicted_hold": None if d is None else d.predicted_hold,
            "hold_margin": None if d is None or d.hold_margin is None else round(d.hold_margin, 3),
            "hold_limited_by": None if d is None else d.hold_limiting}


def confusion_cells(verdicts: list[tuple[bool, bool]]) -> dict[str, dict[str, int]]:
    """The 2 x 2 table of (predicted to hold, held) pairs: ``{"predicted_hold": {"held": n, "dropped": n},
    "predicted_slip": {...}}``."""
    return {f"predicted_{p}": {o: sum(predicted is (p == "hold") and held is (o == "held")
                                      for predicted, held in verdicts)
                               for o in ("held", "dropped")} for p in ("hold", "slip")}


def hold_confusion(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Predicted hold / slip against held / dropped, over the rows whose first grasp was executed and judged.

    Returns
    -------
    dict
        ``{"predicted_hold": {"held": n, "dropped": n}, "predicted_slip": {...}, "executed": n,
        "agreement": share or None}``.
    """
    judged = [r for r in rows if r.get("first_held") is not None and r.get("predicted_hold") is not None]
    table = confusion_cells([(r["predicted_hold"], r["first_held"]) for r in judged])
    agree = table["predicted_hold"]["held"] + table["predicted_slip"]["dropped"]
    return {**table, "executed": len(judged), "agreement": agree / len(judged) if judged else None}


def _arm_summary(rows: list[dict[str, Any]]) -> dict[str, int]:
    """Candidates the arm's IK checked and rejected over ``rows``, and the trials it left with none."""
    return {"checked": sum(r["arm_checked"] for r in rows),
            "rejected": sum(r["arm_checked"] - r["arm_feasible"] for r in rows),
            "trials_with_none_feasible": sum(bool(r["arm_checked"]) and not r["arm_feasible"] for r in rows)}


def _summarise(cfg: ProtocolConfig, rows: list[dict[str, Any]], total_s: float) -> dict[str, Any]:
    def cell(selected: list[dict[str, Any]], key: str = "task_valid") -> Rate:
        return rate(sum(bool(r[key]) for r in selected), len(selected))

    def of(task: str | None, group: str) -> list[dict[str, Any]]:
        return [r for r in rows if r["group"] == group and (task is None or r["task"] == task)]

    counts = {t: {g: f"{cell(of(t, g)).successes}/{cfg.trials}" for g in cfg.groups} for t in cfg.tasks}
    overall_rates = {g: cell(of(None, g)) for g in cfg.groups}
    result: dict[str, Any] = {
        "config": {"tasks": list(cfg.tasks), "groups": list(cfg.groups), "trials": cfg.trials, "seed": cfg.seed,
                   "camera": cfg.camera, "views": cfg.views, "split": cfg.split, "max_attempts": cfg.max_attempts,
                   "retry_attempts": cfg.retry_attempts, "arm": cfg.arm if cfg.arm is not None else cfg.pipeline.arm},
        "task_valid_counts": counts,
        "overall": {g: f"{r.successes}/{r.trials}" for g, r in overall_rates.items()},
        "rates": {g: {"overall": dataclasses.asdict(overall_rates[g]),
                      **{t: dataclasses.asdict(cell(of(t, g))) for t in cfg.tasks}} for g in cfg.groups},
        "failure_modes": {g: {mode: sum(r["failure_mode"] == mode for r in of(None, g)) for mode in FAILURE_MODES}
                          for g in cfg.groups},
        "total_s": total_s,
        "trials": rows,
    }
    if result["config"]["arm"] is not None:
        result["arm_feasibility"] = {g: _arm_summary(of(None, g)) for g in cfg.groups}
    if cfg.retry_attempts > 1:
        result["with_retry"] = {g: str(cell(of(None, g), "task_valid_with_retry")) for g in cfg.groups}
    tests = {}
    for other in ("A", "B"):
        if "D" in cfg.groups and other in cfg.groups:
            d, o = overall_rates["D"], overall_rates[other]
            tests[f"D_vs_{other}"] = {"p_value": fisher_p(d.successes, d.trials, o.successes, o.trials),
                                      "test": "Fisher's exact, two-sided"}
    result["tests"] = tests
    result["hold_confusion"] = {"all": hold_confusion(rows), **{g: hold_confusion(of(None, g)) for g in cfg.groups}}
    return result
