"""Ranked retry against a scripted robot."""

from __future__ import annotations

import numpy as np
import pytest

from tograsp.core.decision_record import FinalGrasp
from tograsp.core.errors import ExecutionError, InputError
from tograsp.execution import AttemptOutcome, GraspRobot, execute_ranked


class ScriptedRobot:
    """Succeeds on the candidate IDs it is told to, records what it was asked."""

    def __init__(self, good_ids, explode_on=None):
        self.good_ids, self.explode_on, self.seen = set(good_ids), explode_on, []

    def execute_grasp(self, grasp):
        self.seen.append(grasp.candidate_id)
        if grasp.candidate_id == self.explode_on:
            raise RuntimeError("driver lost connection")
        ok = grasp.candidate_id in self.good_ids
        return AttemptOutcome(ok, "hold" if ok else "lift", None if ok else "slipped", {"id": grasp.candidate_id})


def _grasps(ids):
    return [FinalGrasp(i, np.eye(4), np.eye(4), 0.04) for i in ids]


def test_retries_down_the_ranked_list():
    robot = ScriptedRobot({3})
    assert isinstance(robot, GraspRobot)
    report = execute_ranked(robot, _grasps([5, 2, 3, 1]), max_attempts=3)
    assert robot.seen == [5, 2, 3]
    assert report.success and report.succeeded_id == 3
    data = report.to_json()
    assert [a["candidate_id"] for a in data["attempts"]] == [5, 2, 3]
    assert data["attempts"][0]["reason"] == "slipped"


def test_budget_and_failures():
    robot = ScriptedRobot(set())
    report = execute_ranked(robot, _grasps([1, 2, 3]), max_attempts=2)
    assert robot.seen == [1, 2] and not report.success
    with pytest.raises(InputError, match="at least one grasp"):
        execute_ranked(robot, [])
    with pytest.raises(InputError, match="budget"):
        execute_ranked(robot, _grasps([1]), max_attempts=0)
    with pytest.raises(ExecutionError, match="driver lost connection"):
        execute_ranked(ScriptedRobot(set(), explode_on=1), _grasps([1]))
