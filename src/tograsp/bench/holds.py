"""Does the hold model tell the grasps that hold from those that do not? Every ranked candidate, executed alone.

The protocol's confusion table (:func:`tograsp.bench.protocol.hold_confusion`) judges the hold
model on the grasp each trial executes first: mostly grasps the critic already ranked first, most
of which hold, so a model that always says "holds" scores well there. This benchmark asks the
harder question the critic depends on: for each trial (a seeded single-object scene of the task's
object, as in the protocol), the pipeline ranks its candidates once, and each of the first
``candidates`` ranked grasps is executed **on its own**, in a fresh copy of the scene; the table
is the model's verdict on every one of them against whether the simulator held the object to
the end of the hold.

Reported per task and overall: the confusion table (predicted hold / slip against held /
dropped), the agreement, the share of the dropped grasps predicted to slip (recall of slips) and
of the predicted slips that were dropped (precision), and what limited the margin of each
mispredicted grasp. One attempt a grasp, the angled camera, the pipeline's group D by default.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

from tograsp.bench.protocol import confusion_cells
from tograsp.bench.tasks import judge, task_definition
from tograsp.core.errors import InputError, describe
from tograsp.pipeline import GROUPS, PipelineConfig, group_config, select_grasp

__all__ = ["HoldsBenchConfig", "run_holds_benchmark", "confusion"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class HoldsBenchConfig:
    """Settings of :func:`run_holds_benchmark`.

    Attributes
    ----------
    tasks : tuple of str
        Tasks of the evaluation's table (default: the critic paper's three).
    trials : int
        Scenes per task; trial ``i`` uses ``seed + i``.
    seed : int
        First seed; it must lie in ``split``'s seeds (tune 0-999, test 1000-1999).
    split : {"tune", "test"} or None
        Generator split of the objects (:mod:`tograsp.sim.objects`).
    candidates : int
        Ranked grasps executed per scene, from the first (fewer when fewer are ranked).
    group : str
        Ablation group whose pipeline ranks the grasps (``"D"``: isolation and critic on).
    camera : str
        Simulated camera.
    pipeline : PipelineConfig
        Base settings; ``group`` sets its two switches.
    """

    tasks: tuple[str, ...] = ("pour_travel_mug", "pour_kettle", "hammer_nail")
    trials: int = 20
    seed: int = 0
    split: str | None = None
    candidates: int = 10
    group: str = "D"
    camera: str = "angled"
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)

    def __post_init__(self) -> None:
        if self.group not in GROUPS:
            raise InputError(describe("HoldsBenchConfig.group", f"one of {sorted(GROUPS)}", repr(self.group)))
        for name in ("trials", "candidates"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(describe(f"HoldsBenchConfig.{name}", "an integer >= 1", repr(value)))
        for task in self.tasks:
            task_definition(task)  # an unknown task fails here, naming the known ones


def confusion(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Predicted hold / slip against held / dropped over ``rows`` (those with a verdict).

    Returns
    -------
    dict
        ``predicted_hold`` and ``predicted_slip`` (each ``{"held": n, "dropped": n}``), ``executed``,
        ``agreement``, ``slip_recall`` (dropped grasps predicted to slip / dropped grasps) and
        ``slip_precision`` (dropped / predicted to slip); a share is None where its denominator is 0.
    """
    judged = [r for r in rows if r["predicted_hold"] is not None]
    table = confusion_cells([(r["predicted_hold"], r["held"]) for r in judged])
    caught = table["predicted_slip"]["dropped"]
    dropped = caught + table["predicted_hold"]["dropped"]
    flagged = caught + table["predicted_slip"]["held"]
    agree = table["predicted_hold"]["held"] + caught

    def share(n: int, d: int) -> float | None:
        return round(n / d, 4) if d else None

    return {**table, "executed": len(judged), "agreement": share(agree, len(judged)),
            "slip_recall": share(caught, dropped), "slip_precision": share(caught, flagged)}


def run_holds_benchmark(config: HoldsBenchConfig | None = None) -> dict[str, Any]:
    """Execute every ranked candidate alone and table the hold model's verdicts (see the module docstring)."""
    from tograsp.sim.robot import SimRobot
    from tograsp.sim.world import SceneConfig, SimWorld

    cfg = config or HoldsBenchConfig()
    pipeline = group_config(cfg.group, cfg.pipeline)
    rows: list[dict[str, Any]] = []
    started = time.perf_counter()
    for task_name in cfg.tasks:
        task = task_definition(task_name)
        family = task.families[0]
        scene = SceneConfig(family=family, split=cfg.split)
        for i in range(cfg.trials):
            seed = cfg.seed + i
            with SimWorld.from_seed(seed, family, scene=scene) as world:
                observation = world.render(cfg.camera).observation
            gate = replace(pipeline.reachability, base_frame=observation.base_frame)
            selection = select_grasp(observation, task.instruction, replace(pipeline, reachability=gate))
            described = {d.id: d for d in selection.descriptors}
            for rank, grasp in enumerate(selection.ranked[:cfg.candidates]):
                d = described[grasp.candidate_id]
                with SimWorld.from_seed(seed, family, scene=scene) as world:
                    robot = SimRobot(world)
                    robot.execute_grasp(grasp)
                    outcome = robot.outcomes[-1]
                verdict = judge(task_name, outcome)
                rows.append({"task": task_name, "seed": seed, "rank": rank, "id": d.id, "held": bool(outcome.held),
                             "lifted": bool(outcome.lifted), "task_valid": bool(verdict.valid),
                             "predicted_hold": d.predicted_hold,
                             "hold_margin": None if d.hold_margin is None else round(d.hold_margin, 3),
                             "hold_limited_by": d.hold_limiting, "approach_tilt_deg": round(d.approach_tilt_deg, 1),
                             "part": d.part_label})
            logger.info("%s seed %d: %d candidates executed", task_name, seed, min(len(selection.ranked),
                                                                                     cfg.candidates))
    wrong = [r for r in rows if r["predicted_hold"] is not None and r["predicted_hold"] is not r["held"]]
    return {"config": {"tasks": list(cfg.tasks), "trials": cfg.trials, "seed": cfg.seed, "split": cfg.split,
                       "candidates": cfg.candidates, "group": cfg.group, "camera": cfg.camera,
                       "contact_tilt": cfg.pipeline.hold.round_fit_rms_m is not None,
                       "contact_yaw": cfg.pipeline.hold.axis_radius_m is not None},
            "overall": confusion(rows),
            "by_task": {t: confusion([r for r in rows if r["task"] == t]) for t in cfg.tasks},
            "first_ranked": confusion([r for r in rows if r["rank"] == 0]),
            "mispredicted_by_limit": dict(Counter(f"{'slip' if r['held'] else 'hold'} predicted, "
                                                  f"limited by {r['hold_limited_by']}" for r in wrong)),
            "total_s": round(time.perf_counter() - started, 1), "trials": rows}
