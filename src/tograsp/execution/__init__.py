"""Executing a selected grasp: the robot protocol and the staged routine with ranked retry (S1 III-F)."""

from tograsp.execution.routine import AttemptOutcome, ExecutionReport, GraspRobot, execute_ranked

__all__ = ["AttemptOutcome", "ExecutionReport", "GraspRobot", "execute_ranked"]
