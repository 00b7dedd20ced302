"""Evaluation: the benchmark's own task table and verdicts (and, later, suites and reports).

Only this package and :mod:`tograsp.sim` may read the simulator's ground truth.
"""

from tograsp.bench.tasks import TASKS, TaskDefinition, TaskVerdict, family_for_task, judge, task_names

__all__ = ["TASKS", "TaskDefinition", "TaskVerdict", "family_for_task", "judge", "task_names"]
