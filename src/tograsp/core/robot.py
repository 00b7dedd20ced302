"""The robot protocol: what executing one grasp means, for a real arm or the simulator.

A robot implements :class:`GraspRobot`; :mod:`tograsp.execution` drives it through
the ranked list. Defined in ``core`` so that robots (the simulator, a ROS 2 bridge, a
user's driver) and the execution stage depend on it, not on each other.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from tograsp.core.decision_record import FinalGrasp

__all__ = ["AttemptOutcome", "GraspRobot"]


@dataclass(frozen=True)
class AttemptOutcome:
    """What one execution attempt did.

    Attributes
    ----------
    success : bool
        The object was lifted and held.
    stage_reached : str
        The last stage that ran: ``"pregrasp"``, ``"approach"``, ``"close"``, ``"lift"`` or ``"hold"``.
    reason : str or None
        Why it failed (None on success).
    details : dict
        Robot-specific facts (contacts, forces, the simulator's verdicts), as JSON.
    """

    success: bool
    stage_reached: str
    reason: str | None = None
    details: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class GraspRobot(Protocol):
    """Anything that can run the staged grasp routine."""

    def execute_grasp(self, grasp: FinalGrasp) -> AttemptOutcome:
        """Run pre-grasp -> approach -> close -> lift -> hold for one grasp in the base frame."""
        ...
