"""Instruction parsing (Hi-RAGrasp 2.1), offline: the rule reasoner's :class:`TaskSpec`.

``parse_instruction("Pour water from the travel mug.")`` gives action ``"pour"``,
target ``"travel mug"``, grasp parts ``("body",)`` and avoid parts
``("opening", "lid")``, from the reasoner's own knowledge
(:mod:`tograsp.reasoning.knowledge`). Explicit part words in the sentence win over
the knowledge ("hold the mug by its body"). Confidence says how much was matched:
1.0 for a known verb and object, lower when either had to be guessed.
"""

from __future__ import annotations

import re

from tograsp.core.errors import InputError, describe
from tograsp.core.records import TaskSpec
from tograsp.reasoning.knowledge import ACTIONS, OBJECTS, find_action, find_object

__all__ = ["parse_instruction"]

_BY_PART = re.compile(r"\b(?:by|at|on) (?:the|its|his|her|their) (?P<part>[a-z]+)\b")


def parse_instruction(instruction: str) -> TaskSpec:
    """Parse a task sentence with the offline rule reasoner.

    Parameters
    ----------
    instruction : str
        A task sentence in English ("Use the hammer to hit the nail.").

    Returns
    -------
    TaskSpec
        ``source="rule"``.

    Raises
    ------
    InputError
        For an empty instruction, or one naming no object the reasoner knows (the
        message lists the known objects; a VLM reasoner handles open vocabulary).
    """
    if not isinstance(instruction, str) or not instruction.strip():
        raise InputError(describe("instruction", "a non-empty task sentence", repr(instruction),
                                  "Say what to do with which object, e.g. 'Pour water from the travel mug.'"))
    obj = find_object(instruction)
    if obj is None:
        raise InputError(describe("instruction", f"a sentence naming one of the known objects {sorted(OBJECTS)}",
                                  repr(instruction),
                                  "Name the object, or configure a VLM reasoner for other objects."))
    action = find_action(instruction)
    confidence = 1.0
    if action is None:
        action, confidence = ACTIONS["pick"], 0.5
    grasp = action.parts_for(obj.name, "grasp") or obj.default_grasp
    avoid = tuple(p for p in action.parts_for(obj.name, "avoid") if p in obj.part_cues)
    rationale = action.rationale
    stated = _BY_PART.search(instruction.lower())
    if stated and stated.group("part") in obj.part_cues and action.action != "hang":
        part = stated.group("part")
        grasp = (part,) + tuple(p for p in grasp if p != part)
        avoid = tuple(p for p in avoid if p != part)
        rationale = f"the instruction says to hold it by the {part}; " + rationale
    grasp = tuple(p for p in grasp if p in obj.part_cues) or obj.default_grasp
    avoid = tuple(p for p in avoid if p not in grasp)
    return TaskSpec(instruction, action.action, obj.name, grasp, avoid, rationale, "rule", confidence)
