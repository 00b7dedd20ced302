"""The simulator as a :class:`~tograsp.core.robot.GraspRobot`: the floating gripper runs the staged routine."""

from __future__ import annotations

import dataclasses
import logging
from typing import TYPE_CHECKING

import numpy as np

from tograsp.core.decision_record import FinalGrasp
from tograsp.core.errors import InputError, describe
from tograsp.core.robot import AttemptOutcome
from tograsp.sim.execution import ExecutionConfig
from tograsp.sim.outcome import TrialOutcome

if TYPE_CHECKING:
    from tograsp.sim.world import SimWorld

__all__ = ["SimRobot"]

logger = logging.getLogger(__name__)


class SimRobot:
    """Execute grasps in a :class:`~tograsp.sim.world.SimWorld`, each from the settled scene.

    The pre-grasp distance of each attempt is taken from the grasp's own pre-grasp
    pose, so the simulator runs exactly what the library sends.

    Parameters
    ----------
    world : SimWorld
        The scene; it is reset before every attempt.
    config : ExecutionConfig, optional
        Stage timing and thresholds of the routine.
    target : str, optional
        Object name to judge (default: the object the fingers touched most).

    Attributes
    ----------
    outcomes : list of TrialOutcome
        The physical outcome of every attempt, in order (for the evaluation).
    """

    name = "mujoco"

    def __init__(self, world: SimWorld, config: ExecutionConfig | None = None, target: str | None = None) -> None:
        self.world = world
        self.config = config or ExecutionConfig()
        self.target = target
        self.outcomes: list[TrialOutcome] = []

    def execute_grasp(self, grasp: FinalGrasp) -> AttemptOutcome:
        """Run pre-grasp -> approach -> close -> lift -> hold and report what physics says."""
        offset = grasp.T_base_from_grasp[:3, 3] - grasp.T_base_from_pregrasp[:3, 3]
        retreat = float(offset @ grasp.T_base_from_grasp[:3, 0])
        if not np.isfinite(retreat) or retreat <= 0:
            raise InputError(describe("T_base_from_pregrasp", "a pose behind the grasp along its approach",
                                      f"{retreat:.3f} m along the approach"))
        config = dataclasses.replace(self.config, retreat_m=retreat)
        outcome = self.world.execute(grasp.T_base_from_grasp, grasp.width_m, self.target, config)
        self.outcomes.append(outcome)
        if outcome.lifted and outcome.held:
            return AttemptOutcome(True, "hold", None, outcome.to_dict())
        if outcome.pregrasp_collision:
            stage, reason = "pregrasp", "gripper in contact at the pre-grasp pose"
        elif not outcome.touched_parts:
            stage, reason = "close", "the jaws closed on nothing"
        elif not outcome.lifted:
            stage, reason = "lift", "object not lifted"
        else:
            stage, reason = "hold", "object slipped during the hold"
        return AttemptOutcome(False, stage, reason, outcome.to_dict())
