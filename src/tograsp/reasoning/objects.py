"""Coarse-stage object selection (Hi-RAGrasp 2.1), offline: which object candidate is the task's target.

Without object recognition, the rule reasoner reads each candidate's coarse geometry
(shape class, height, footprint length, widest cross-section and taper; see
:class:`ObjectSize`) against what its knowledge says about every object it knows
(:attr:`~tograsp.reasoning.knowledge.ObjectKnowledge.height_m`, ``length_m``, ``width_m``,
``taper``, ``shape``), as a naive Bayes model:

* each size of an object is uniform over its typical (real-world) range, with Gaussian
  tails outside it (:func:`plausibility` is the unnormalised fit, 1 inside every range;
  :func:`likelihood` divides each membership by the range's width, so a narrow range
  that fits says more than a wide one);
* a candidate's evidence for being the target is its likelihood under the target's
  knowledge over its mean likelihood under every other known object (a comb that fits a
  knife's sizes fits a comb's better, and counts less as the knife);
* with exactly one target among the candidates, candidate *i* is the target with
  probability ``L_i / sum_j L_j``; the reasoner takes the most probable candidate when
  that probability reaches ``min_probability`` and the candidate fits the target at all
  (``plausibility >= min_fit``), and declines otherwise.

Sizes still overlap between tools (knife, fork, comb): this is a cue, not recognition;
a VLM reasoner picks among numbered objects instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from tograsp.core.errors import InputError, describe
from tograsp.core.records import TaskSpec
from tograsp.reasoning.knowledge import OBJECTS

#: Shape match of a candidate of the other shape class (a lying tool read as standing, or back).
_OTHER_SHAPE = 0.2

__all__ = ["ObjectSize", "ObjectChoice", "plausibility", "likelihood", "size_likelihoods", "select_object"]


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
    width_m : float, optional
        Measured width of the footprint's widest cross-section, across its length, metres
        (None: not measured, no width cue).
    taper : float, optional
        Widest cross-section over the median one (1 for a uniform strip, about 3 for a
        spoon's bowl on its handle; None: not measured, no taper cue).
    """

    id: int
    shape: str
    height_m: float
    length_m: float
    width_m: float | None = None
    taper: float | None = None


@dataclass(frozen=True)
class ObjectChoice:
    """The reasoner's choice.

    Attributes
    ----------
    target_id : int or None
        The chosen candidate, None when the reasoner declined.
    scores : dict of int to float
        Probability of every candidate that it is the target, in [0, 1] (summing to 1
        unless no candidate fits at all).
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


def _product(target_object: str, size: ObjectSize, per_range_width: bool) -> float:
    """The shape match times each size's membership in its range, each over the range's width when asked.

    The sizes are those the knowledge and the measurement both have; 0 for an object without knowledge.
    """
    knowledge = OBJECTS.get(target_object)
    if knowledge is None:
        return 0.0
    rows = [(size.height_m, knowledge.height_m), (size.length_m, knowledge.length_m),
            (size.width_m, knowledge.width_m), (size.taper, knowledge.taper)]
    value = 1.0 if size.shape == knowledge.shape else _OTHER_SHAPE
    for measured, (low, high) in rows:
        if measured is not None:
            value *= _membership(measured, low, high) / (max(high - low, 1e-6) if per_range_width else 1.0)
    return value


def plausibility(target_object: str, size: ObjectSize) -> float:
    """How well ``size`` fits the reasoner's knowledge of ``target_object``, in [0, 1] (0 when unknown).

    The product of a shape match (1, or 0.2 for the other shape class) and the membership
    of each size in its range (1 inside, Gaussian tails outside, relative to the range).
    """
    return _product(target_object, size, per_range_width=False)


def likelihood(target_object: str, size: ObjectSize) -> float:
    """The density of ``size`` under the knowledge of ``target_object``: each membership over its range's width.

    Returns 0 for an object without knowledge.
    """
    return _product(target_object, size, per_range_width=True)


def size_likelihoods(target_object: str, size: ObjectSize, min_fit: float = 0.1) -> dict[str, float]:
    """The density of ``size`` under every object the knowledge has (:func:`likelihood`), by name.

    The cue the reasoner weighs, handed to another one (the recognition of taught objects,
    :func:`tograsp.memory.recognition.recognise_target`, multiplies it with the look): the
    target's entry is 0 where ``size`` does not fit it at all (:func:`plausibility` below
    ``min_fit``), as in :func:`select_object`.
    """
    likelihoods = {name: likelihood(name, size) for name in OBJECTS}
    if target_object in likelihoods and plausibility(target_object, size) < min_fit:
        likelihoods[target_object] = 0.0
    return likelihoods


def _evidence(target_object: str, densities: dict[str, float]) -> float:
    """Likelihood under the target over the mean likelihood under every other known object."""
    others = [value for name, value in densities.items() if name != target_object]
    rest = sum(others) / max(len(others), 1)
    return densities[target_object] / max(rest, 1e-300)


def select_object(task: TaskSpec, sizes: Sequence[ObjectSize], min_probability: float = 0.6,
                  min_fit: float = 0.1) -> ObjectChoice:
    """Pick the candidate that is most probably the task's target object (see the module docstring).

    Parameters
    ----------
    task : TaskSpec
    sizes : sequence of ObjectSize
        One per object candidate.
    min_probability : float
        Least probability of the chosen candidate (chosen on the tune split of ``tograsp bench
        clutter``: 0.5 chose 32 of 45 scenes with 10 wrong, 0.6 26 with 5 wrong, 0.7 14 with 2
        wrong).
    min_fit : float
        Least :func:`plausibility` of a candidate to be the target at all.

    Raises
    ------
    InputError
        For no candidates.
    """
    if not sizes:
        raise InputError(describe("sizes", "at least one object candidate", "none"))
    target = task.target_object
    if target not in OBJECTS:
        return ObjectChoice(None, {s.id: 0.0 for s in sizes}, f"no size knowledge of a {target!r}")
    evidence = {s.id: _evidence(target, size_likelihoods(target, s, min_fit)) for s in sizes}
    total = sum(evidence.values())
    scores = {i: round(v / total, 4) if total > 0 else 0.0 for i, v in evidence.items()}
    ranked = sorted(scores.items(), key=lambda item: (-item[1], item[0]))
    best_id, best = ranked[0]
    described = ", ".join(f"{i}: {v:.2f}" for i, v in ranked)
    if best < min_probability:
        return ObjectChoice(None, scores, f"no candidate clearly looks like a {target} by its size and shape "
                                          f"(probability {described})")
    return ObjectChoice(best_id, scores, f"candidate {best_id} is most probably the {target} by its shape and size "
                                         f"against every object the reasoner knows (probability {described})")
