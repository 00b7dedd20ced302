"""The VLM as reasoner for the two grounding steps of Hi-RAGrasp: instruction parsing and part selection.

Each asks an OpenAI-compatible model for one JSON object under a JSON schema, validates it
strictly (``json.loads`` only, every field typed, IDs restricted to the candidates the
geometry produced, repeats removed) and falls back to the offline rule reasoner when the
reply is unusable or too long, or the server cannot be reached in time (a deadline of the
client), recording why. The schema and the validation of each reply come from one pydantic
model of :mod:`tograsp.reasoning.reply_models`. The prompts and raw replies are returned
for the decision record.

* :func:`vlm_parse`: instruction -> :class:`~tograsp.core.records.TaskSpec`
  (``{"action", "target_object", "grasp_parts", "avoid_parts", "rationale"}``, S2 2.1).
* :func:`vlm_select_object`: the numbered object candidates drawn on the image -> the
  target object's ID (``{"object_id", "reasoning"}``, S2 2.1's coarse stage).
* :func:`vlm_select_parts`: the numbered part candidates drawn on the image (Set-of-Marks)
  plus their cue labels -> the task region (``{"grasp_ids", "avoid_ids", "reasoning"}``,
  S2 2.2), optionally aligned with a retrieved exemplar (S2 2.7's rag_context).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import BackendUnavailableError, InputError, ModelReplyError
from tograsp.core.records import Candidates, TaskSpec
from tograsp.reasoning.parse import parse_instruction
from tograsp.reasoning.reply_models import (
    ObjectChoiceReply,
    PartChoiceReply,
    TaskParseReply,
    VLMReply,
    load_json_reply,
    reply_json_schema,
    validate_reply,
)
from tograsp.reasoning.select import PartSelection, select_task_region
from tograsp.reasoning.vlm_client import ChatClient, ReplyTooLargeError, image_part, text_part

__all__ = ["VLMStep", "PARSE_SYSTEM_PROMPT", "PARTS_SYSTEM_PROMPT", "parse_json_schema", "parts_json_schema",
           "OBJECT_SYSTEM_PROMPT", "object_json_schema", "vlm_parse", "vlm_select_object", "vlm_select_parts"]

logger = logging.getLogger(__name__)


PARSE_SYSTEM_PROMPT = """\
You turn a robot task instruction into a structured task for a two-finger gripper.
Answer with exactly one JSON object and nothing else:
{"action": "<task verb, lower case>", "target_object": "<the object to grasp>",
 "grasp_parts": ["<parts the hand should take, most preferred first>"],
 "avoid_parts": ["<functional parts that must stay free for the task>"],
 "rationale": "<one sentence>"}
A part may not be both grasped and avoided."""

OBJECT_SYSTEM_PROMPT = """\
You find the object a robot must grasp for a task. The image shows the objects on the
table as coloured regions with white numbers. Pick the number of the target object.
Answer with exactly one JSON object and nothing else:
{"object_id": <the target's number>, "reasoning": "<why>"}
Use only the numbers listed."""

PARTS_SYSTEM_PROMPT = """\
You choose where a robot's two-finger gripper may hold an object for a task. The image
shows the object's part candidates as coloured regions with white numbers; each number
also has a geometric description. Pick the candidates the hand should grasp so that the
task stays possible, and the candidates that must stay free.
Answer with exactly one JSON object and nothing else:
{"grasp_ids": [<candidate numbers to grasp, at least one>],
 "avoid_ids": [<candidate numbers to keep free>], "reasoning": "<why>"}
Use only the numbers listed."""


@dataclass(frozen=True)
class VLMStep:
    """What one VLM reasoning step returned, for the record.

    Attributes
    ----------
    result : TaskSpec or PartSelection
        The validated answer, or the rule reasoner's when the reply was unusable.
    problems : tuple of str
        What was wrong with the reply or the call (empty when clean).
    prompts : tuple of str
        System prompt and user text as sent.
    raw_replies : tuple of str
        The reply as received (empty when the call failed; for a reply over the client's
        ``max_reply_bytes``, its marked excerpt with the SHA-256 of the bytes read).
    fallback_reason : str or None
        Set when the rule reasoner's answer replaced the model's.
    """

    result: Any
    problems: tuple[str, ...]
    prompts: tuple[str, ...]
    raw_replies: tuple[str, ...]
    fallback_reason: str | None


def parse_json_schema() -> dict[str, Any]:
    """JSON schema of the parse reply (from :class:`~tograsp.reasoning.reply_models.TaskParseReply`)."""
    return reply_json_schema(TaskParseReply)


def object_json_schema(candidate_ids: list[int]) -> dict[str, Any]:
    """JSON schema of the object-selection reply, the ID restricted to ``candidate_ids``."""
    return reply_json_schema(ObjectChoiceReply, candidate_ids)


def parts_json_schema(candidate_ids: list[int]) -> dict[str, Any]:
    """JSON schema of the part-selection reply, IDs restricted to ``candidate_ids``."""
    return reply_json_schema(PartChoiceReply, candidate_ids)


_R = TypeVar("_R", bound=VLMReply)


def _ask(client: ChatClient, system: str, user: str, image: NDArray[np.uint8] | None, model: type[_R],
         candidate_ids: Sequence[int], name: str, extra: Sequence[dict[str, Any]] = ()
         ) -> tuple[str | None, _R | None, list[str]]:
    """One request under ``model``'s schema: (raw reply or None, the validated reply or None, the problems met).

    ``extra`` content parts (a caption and a second image) follow the image.
    """
    content = [text_part(user)] + ([image_part(image)] if image is not None else []) + list(extra)
    raw, failure = _call(client, system, content, reply_json_schema(model, candidate_ids), name)
    problems: list[str] = [failure] if failure else []
    if raw is None or failure is not None:  # a cut reply is recorded, not read
        return raw, None, problems
    parsed, data, found = load_json_reply(raw)
    problems += found
    if not parsed:
        return raw, None, problems
    check = validate_reply(model, data, candidate_ids)
    problems += check.problems
    return raw, check.reply, problems


def _call(client: ChatClient, system: str, content: list[dict[str, Any]], schema: dict[str, Any], name: str
          ) -> tuple[str | None, str | None]:
    messages: list[dict[str, Any]] = [{"role": "system", "content": system}, {"role": "user", "content": content}]
    try:
        return client.chat(messages, schema=schema, schema_name=name).text, None
    except ReplyTooLargeError as exc:  # the record keeps the marked excerpt and the body's hash
        return exc.record_text, f"{name} call failed: {exc}"
    except (BackendUnavailableError, ModelReplyError) as exc:  # unreachable, deadline reached, bad reply
        return None, f"{name} call failed: {exc}"


def vlm_parse(client: ChatClient, instruction: str) -> VLMStep:
    """Parse ``instruction`` with the VLM; the rule parser answers when the reply is unusable.

    Raises
    ------
    InputError
        Only when the fallback rule parser cannot parse the instruction either.
    """
    user = f"Instruction: {instruction}"
    prompts = (PARSE_SYSTEM_PROMPT, user)
    raw, reply, problems = _ask(client, PARSE_SYSTEM_PROMPT, user, None, TaskParseReply, (), "task_parse")
    task: TaskSpec | None = None
    if reply is not None:
        try:
            task = TaskSpec(instruction, reply.action, reply.target_object, tuple(reply.grasp_parts),
                            tuple(reply.avoid_parts), reply.rationale, client.name, 1.0)
        except InputError as exc:
            problems.append(f"reply does not make a task: {exc}")
    if task is not None:
        return VLMStep(task, tuple(problems), prompts, (raw,) if raw is not None else (), None)
    reason = "; ".join(problems) or "no usable reply"
    logger.warning("task parse reply unusable (%s); using the rule parser", reason)
    return VLMStep(parse_instruction(instruction), tuple(problems), prompts, (raw,) if raw is not None else (),
                   f"{reason}; the rule parser answered")


def vlm_select_object(client: ChatClient, task: TaskSpec | None, instruction: str, objects: Candidates,
                      marks_image: NDArray[np.uint8]) -> VLMStep:
    """Choose the target among the object candidates with the VLM; the largest (the first ID) on an unusable reply.

    Returns
    -------
    VLMStep
        ``result`` is the chosen object ID (int).
    """
    ids = [int(i) for i in objects.ids]
    lines = [f"Task instruction: {instruction}", f"Object numbers: {ids}"]
    if task is not None:
        lines.insert(1, f"Target object (parsed): {task.target_object}")
    user = "\n".join(lines)
    prompts = (OBJECT_SYSTEM_PROMPT, user)
    raw, reply, problems = _ask(client, OBJECT_SYSTEM_PROMPT, user, marks_image, ObjectChoiceReply, ids,
                                "object_selection")
    if reply is not None:
        return VLMStep(reply.object_id, tuple(problems), prompts, (raw,) if raw is not None else (), None)
    reason = "; ".join(problems) or "no usable reply"
    logger.warning("object selection reply unusable (%s); taking the largest object", reason)
    return VLMStep(ids[0], tuple(problems), prompts, (raw,) if raw is not None else (),
                   f"{reason}; the largest object candidate was taken")


#: The caption of the exemplar's image in a part-selection request (S2 2.7's exemplar-aligned prompt).
EXEMPLAR_IMAGE_CAPTION = ("The next image is that earlier case: the object as the person saw it, with the part "
                          "they chose tinted green. Choose the corresponding part in the first image.")


def vlm_select_parts(client: ChatClient, task: TaskSpec | None, instruction: str, parts: Candidates,
                     marks_image: NDArray[np.uint8], exemplar: str | None = None,
                     exemplar_image: NDArray[np.uint8] | None = None) -> VLMStep:
    """Choose the task region among ``parts`` with the VLM (Set-of-Marks); rule selection on an unusable reply.

    Parameters
    ----------
    client : ChatClient
    task : TaskSpec or None
        The parsed task (its parts are given as hints; the rule fallback needs it).
    instruction : str
    parts : Candidates
        The part candidates; their labels are their geometric descriptions.
    marks_image : numpy.ndarray of uint8, shape (H, W, 3)
        The candidates drawn with their numbers (:func:`tograsp.perception.marks.draw_marks`).
    exemplar : str, optional
        A retrieved corrected experience, in words, to align with.
    exemplar_image : numpy.ndarray of uint8, shape (h, w, 3), optional
        That experience's stored image (the corrected part tinted), sent after the Set-of-Marks
        image with :data:`EXEMPLAR_IMAGE_CAPTION`.
    """
    ids = [int(i) for i in parts.ids]
    lines = [f"Task instruction: {instruction}"]
    if task is not None:
        lines.append(f"Object: {task.target_object}; action: {task.action}; parts usually grasped: "
                     f"{list(task.grasp_parts)}; parts usually kept free: {list(task.avoid_parts)}.")
    lines.append("Part candidates: " + "; ".join(f"{i}: {label}" for i, label in zip(ids, parts.labels, strict=True)))
    if exemplar:
        lines.append(f"A person corrected a similar case before: {exemplar}. Follow that example.")
    user = "\n".join(lines)
    extra = [text_part(EXEMPLAR_IMAGE_CAPTION), image_part(exemplar_image)] if exemplar_image is not None else []
    prompts: tuple[str, ...] = (PARTS_SYSTEM_PROMPT, user) + ((EXEMPLAR_IMAGE_CAPTION,) if extra else ())
    raw, reply, problems = _ask(client, PARTS_SYSTEM_PROMPT, user, marks_image, PartChoiceReply, ids,
                                "part_selection", extra)
    if reply is not None:  # at least one grasp ID, none of them avoided
        selection = PartSelection(tuple(reply.grasp_ids), tuple(reply.avoid_ids), tuple(reply.grasp_ids),
                                  reply.reasoning, client.name)
        return VLMStep(selection, tuple(problems), prompts, (raw,) if raw is not None else (), None)
    reason = "; ".join(problems) or "no usable reply"
    logger.warning("part selection reply unusable (%s); using the rule selection", reason)
    fallback = select_task_region(task, parts) if task is not None else PartSelection(
        (), (), tuple(ids), "no task to select by; region = the whole object", "rule", "no task")
    return VLMStep(fallback, tuple(problems), prompts, (raw,) if raw is not None else (),
                   f"{reason}; the rule selection answered")
