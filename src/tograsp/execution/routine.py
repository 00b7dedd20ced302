"""The staged grasp routine with ranked retry.

A robot (real, or the simulator) implements :class:`GraspRobot`: given a grasp, its
pre-grasp and a jaw opening in the base frame, it runs the conservative routine of
the structured-critic paper (move to the pre-grasp, approach along the approach
axis, close, lift, hold) and reports an :class:`AttemptOutcome`. :func:`execute_ranked`
tries the candidates in the critic's order until one succeeds or the attempt budget
is spent, recording every attempt.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from tograsp.core.decision_record import FinalGrasp
from tograsp.core.errors import ExecutionError, InputError, describe
from tograsp.core.robot import AttemptOutcome, GraspRobot
from tograsp.core.serialization import to_jsonable

__all__ = ["AttemptOutcome", "ExecutionReport", "GraspRobot", "execute_ranked"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExecutionReport:
    """Every attempt of one ranked execution.

    Attributes
    ----------
    attempts : tuple of (int, AttemptOutcome)
        Candidate ID and outcome, in the order tried.
    succeeded_id : int or None
        The candidate that succeeded, if any.
    """

    attempts: tuple[tuple[int, AttemptOutcome], ...]
    succeeded_id: int | None

    @property
    def success(self) -> bool:
        """Whether any attempt succeeded."""
        return self.succeeded_id is not None

    def to_json(self) -> dict[str, Any]:
        """The report as JSON for the decision record."""
        return {
            "success": self.success,
            "succeeded_id": self.succeeded_id,
            "attempts": [{"candidate_id": cid, **to_jsonable(outcome)} for cid, outcome in self.attempts],
        }


def execute_ranked(robot: GraspRobot, ranked: Sequence[FinalGrasp], max_attempts: int = 3) -> ExecutionReport:
    """Try grasps in ranked order until one succeeds.

    Parameters
    ----------
    robot : GraspRobot
    ranked : sequence of FinalGrasp
        Most preferred first.
    max_attempts : int
        Attempt budget (>= 1).

    Returns
    -------
    ExecutionReport

    Raises
    ------
    InputError
        For an empty list or a budget below 1.
    ExecutionError
        If the robot raises something that is not a tograsp error (wrapped, with the candidate ID).
    """
    if max_attempts < 1:
        raise InputError(describe("max_attempts", "an attempt budget >= 1", max_attempts))
    if not ranked:
        raise InputError(describe("ranked", "at least one grasp to execute", "an empty list",
                                  "No candidate survived the gates; nothing may be executed."))
    attempts: list[tuple[int, AttemptOutcome]] = []
    for grasp in ranked[:max_attempts]:
        try:
            outcome = robot.execute_grasp(grasp)
        except InputError:
            raise
        except Exception as exc:  # a robot driver failing mid-routine
            raise ExecutionError(describe(f"candidate {grasp.candidate_id}", "the staged routine to run",
                                          f"{type(exc).__name__}: {exc}")) from exc
        attempts.append((grasp.candidate_id, outcome))
        logger.info("attempt %d on candidate %d: %s (%s)", len(attempts), grasp.candidate_id,
                    "success" if outcome.success else "failure", outcome.reason or outcome.stage_reached)
        if outcome.success:
            return ExecutionReport(tuple(attempts), grasp.candidate_id)
    return ExecutionReport(tuple(attempts), None)
