"""Coarse-stage object selection (Hi-RAGrasp 2.1), offline: which object candidate is the task's target.

Without object recognition, the rule reasoner reads each candidate's coarse geometry
(shape class, height, footprint length; see :class:`ObjectSize`) against what its
knowledge says about the named object (:attr:`~tograsp.reasoning.knowledge.ObjectKnowledge.height_m`,
``length_m``, ``shape``). A candidate's plausibility is the product of a shape match and
a soft membership of each size in its typical range (1 inside, falling off as a Gaussian
of the distance outside, relative to the range). The most plausible candidate is taken
when it is plausible enough and clearly ahead of the next one; otherwise the reasoner
declines, and the pipeline says so. Sizes overlap between tools (knife, fork, spoon):
this is a cue, not recognition; a VLM reasoner picks among numbered objects instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from tograsp.core.errors import InputError, describe
from tograsp.core.records import TaskSpec
from tograsp.reasoning.knowledge import OBJECTS

__all__ = ["ObjectSize", "ObjectChoice", "plausibility", "select_object"]


@dataclass(frozen=True)
class ObjectSize:
    """What the reasoner is told about one object candidate.

    Attributes
    ----------
    id : int
        Candidate ID.
    shape : {"elongated", "upright"}
    height_m, length_m : float
        Measured height above the table and footprint length, metres.
    """

    id: int
    shape: str
    height_m: float
    length_m: float


@dataclass(frozen=True)
class ObjectChoice:
    """The reasoner's choice.

    Attributes
    ----------
    target_id : int or None
        The chosen candidate, None when the reasoner declined.
    scores : dict of int to float
        Plausibility of every candidate, in [0, 1].
    reasoning : str
        Why, in words.
    """

    target_id: int | None
    scores: dict[int, float]
    reasoning: str


def _membership(value: float, low: float, high: float) -> float:
    if low <= value <= high:
        return 1.0
    scale = max(0.25 * (high - low), 1e-3)
    distance = (low - value) if value < low else (value - high)
    return math.exp(-0.5 * (distance / scale) ** 2)


def plausibility(target_object: str, size: ObjectSize) -> float:
    """How well ``size`` fits the reasoner's knowledge of ``target_object`` (0 when unknown)."""
    knowledge = OBJECTS.get(target_object)
    if knowledge is None:
        return 0.0
    shape = 1.0 if size.shape == knowledge.shape else 0.2
    return shape * _membership(size.height_m, *knowledge.height_m) * _membership(size.length_m, *knowledge.length_m)


def select_object(task: TaskSpec, sizes: Sequence[ObjectSize], min_score: float = 0.5, min_margin: float = 0.15
                  ) -> ObjectChoice:
    """Pick the candidate that best fits the task's target object (see the module docstring).

    Parameters
    ----------
    task : TaskSpec
    sizes : sequence of ObjectSize
        One per object candidate.
    min_score : float
        Least plausibility of the chosen candidate.
    min_margin : float
        Least lead of the chosen candidate over the next one.

    Raises
    ------
    InputError
        For no candidates.
    """
    if not sizes:
        raise InputError(describe("sizes", "at least one object candidate", "none"))
    scores = {s.id: round(plausibility(task.target_object, s), 4) for s in sizes}
    ranked = sorted(scores.items(), key=lambda item: (-item[1], item[0]))
    best_id, best = ranked[0]
    runner_up = ranked[1][1] if len(ranked) > 1 else 0.0
    described = ", ".join(f"{i}: {v:.2f}" for i, v in ranked)
    if task.target_object not in OBJECTS:
        return ObjectChoice(None, scores, f"no size knowledge of a {task.target_object!r}")
    if best < min_score or best - runner_up < min_margin:
        return ObjectChoice(None, scores, f"no candidate clearly looks like a {task.target_object} by its size and "
                                          f"shape (plausibility {described})")
    return ObjectChoice(best_id, scores, f"candidate {best_id} fits a {task.target_object}'s typical shape and size "
                                         f"best (plausibility {described})")
