"""The structured VLM critic (S1 III-D/E): prompt, call, strict validation, recorded fallback.

The critic gets three inputs, as in the paper: the instruction, the RGB image with
numbered candidates, and the JSON list of candidate descriptors. The system prompt
states the decision hierarchy (safety > task validity > geometric optimisation) and
the reply schema; the request asks the server for that JSON schema with the IDs
restricted to the candidates. The reply is validated by
:func:`~tograsp.reasoning.critic_reply.validate_critic_reply`; an unusable or too long
reply, or a server that cannot be reached in time (a deadline of the client), gives the
deterministic best-score fallback with the reason recorded. The model can only reorder
IDs the geometry produced.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import BackendUnavailableError, ModelReplyError
from tograsp.core.records import Decision, Descriptor, TaskSpec
from tograsp.reasoning.critic_reply import best_score_decision, critic_json_schema, validate_critic_reply
from tograsp.reasoning.vlm_client import ChatClient, ReplyTooLargeError, image_part, text_part

__all__ = ["CRITIC_SYSTEM_PROMPT", "critic_user_prompt", "VLMCriticResult", "vlm_critic"]

logger = logging.getLogger(__name__)

CRITIC_SYSTEM_PROMPT = """\
You are the grasp critic of a robot with a two-finger parallel-jaw gripper. A geometric
planner has proposed numbered, reachable 6-DoF grasp candidates for one object; they are
drawn on the image with their IDs. You do not produce poses: you rank the candidate IDs.

Judge every candidate in this strict order:
Level 1 - Safety: reject unsafe or collision-prone grasps (approach from below, fingers
  at the table surface, awkward approach geometry).
Level 2 - Task validity: the task's functional region must stay free. For pouring, the
  opening, lid and spout stay clear and the gripper must not cover the top from above;
  for tool use, take the handle and leave the working part (head, blade, tines, bowl,
  bristles, teeth) free. A hand that comes within 2 cm of a part kept free
  (keep_free_clearance_cm below 2) ranks after one on the same part that keeps that distance.
Level 3 - Hold: a grasp predicted to slip (predicted_hold false) ranks after every grasp
  predicted to hold; prefer grasps nearer the centre of mass when the task allows it.
Level 4 - Optimisation: among the grasps that pass levels 1 to 3, prefer higher
  proposal score, a natural approach tilt and arm alignment, and the body height that
  suits the task.

Descriptor fields: id; pixel_uv (where the grasp centre is in the image); score
(proposal quality, higher is better); approach_tilt_deg (0 = straight down, 90 =
horizontal side grasp); arm_alignment (facing_outwards = the hand points away from
the robot base, facing_inwards = towards it); z_height_cm (above the table); z_tag
(upper, middle or lower third of the object); part (the geometric part cue the grasp
centre falls in, when known); keep_free_clearance_cm (when parts are kept free: how close
the hand comes to the nearest of them, fingers and palm; more is safer); predicted_hold,
hold_margin, hold_limited_by, com_distance_cm, contact_tilt_deg, contact_yaw_deg (a physical
model of the grip at lift: whether the pads' friction carries the object's weight and the torque
of its estimated centre of mass, the smallest capacity/load ratio, what limits it, how far the
centre of mass lies from the grasp, how far the contacts face back towards the palm on a round
section the pads meet above its widest line, and how far the closing axis is turned off square
to the part's axis, so the pads meet it at an edge; the margin already counts both angles).

Answer with exactly one JSON object and nothing else:
{"functional_constraint": "<what the task needs kept free>",
 "kinematic_analysis": "<how you read the descriptors>",
 "ranked_ids": [<candidate IDs, most preferred first; leave out rejected ones>],
 "reasoning": "<why this order>"}
Use only IDs from the candidate list."""


def critic_user_prompt(instruction: str, task: TaskSpec | None, candidate_table: Sequence[dict[str, Any]]) -> str:
    """The text part of the critic's user message: the task and the descriptor JSON."""
    lines = [f"Task instruction: {instruction}"]
    if task is not None:
        lines.append(f"Target object: {task.target_object}; action: {task.action}.")
        if task.grasp_parts:
            lines.append(f"Parts suited for grasping (reasoner's guess): {', '.join(task.grasp_parts)}.")
        if task.avoid_parts:
            lines.append(f"Functional parts to keep free (reasoner's guess): {', '.join(task.avoid_parts)}.")
    lines.append(f"Candidate IDs: {[int(c['id']) for c in candidate_table]}")
    lines.append("Candidate descriptors (JSON):")
    lines.append(json.dumps(list(candidate_table), separators=(", ", ": ")))
    return "\n".join(lines)


@dataclass(frozen=True)
class VLMCriticResult:
    """The outcome of one critic call.

    Attributes
    ----------
    decision : Decision
        The validated ranking, or the recorded best-score fallback.
    problems : tuple of str
        What was wrong with the reply or the call (empty when clean).
    prompts : tuple of str
        The system prompt and the user text as sent (the image is not repeated here).
    raw_replies : tuple of str
        The reply text as received (empty when the call failed; for a reply over the client's
        ``max_reply_bytes``, its marked excerpt with the SHA-256 of the bytes read).
    backend : str
        Who answered (the client's name).
    """

    decision: Decision
    problems: tuple[str, ...]
    prompts: tuple[str, ...]
    raw_replies: tuple[str, ...]
    backend: str


def vlm_critic(client: ChatClient, instruction: str, task: TaskSpec | None, descriptors: Sequence[Descriptor],
               candidate_table: Sequence[dict[str, Any]], overlay: NDArray[np.uint8] | None) -> VLMCriticResult:
    """Ask the VLM to rank the candidates; validate; fall back deterministically when needed.

    Parameters
    ----------
    client : ChatClient
        An OpenAI-compatible client (or a replay of recorded replies).
    instruction : str
        The user's sentence.
    task : TaskSpec or None
        The parsed task, given to the model as hints.
    descriptors : sequence of Descriptor
        The candidates (their IDs are the only valid answers).
    candidate_table : sequence of dict
        The descriptors as the JSON the model reads (:func:`tograsp.grasping.descriptors.descriptor_table`).
    overlay : numpy.ndarray of uint8, shape (H, W, 3), or None
        The numbered candidate image.

    Returns
    -------
    VLMCriticResult
        Never raises for a bad reply or an unreachable server: those become the fallback.
    """
    user_text = critic_user_prompt(instruction, task, candidate_table)
    prompts = (CRITIC_SYSTEM_PROMPT, user_text)
    content: list[dict[str, Any]] = [text_part(user_text)]
    if overlay is not None:
        content.append(image_part(overlay))
    messages: list[dict[str, Any]] = [{"role": "system", "content": CRITIC_SYSTEM_PROMPT},
                                      {"role": "user", "content": content}]
    schema = critic_json_schema([d.id for d in descriptors])
    try:
        reply = client.chat(messages, schema=schema, schema_name="grasp_critic")
    except (BackendUnavailableError, ModelReplyError) as exc:  # unreachable, deadline reached, bad or long reply
        reason = f"critic call failed: {exc}"
        logger.warning("%s; using the best-score fallback", reason)
        decision = best_score_decision(descriptors, reason, "fallback:best-score")
        raw = (exc.record_text,) if isinstance(exc, ReplyTooLargeError) else ()  # a cut reply: excerpt and hash
        return VLMCriticResult(decision, (reason,), prompts, raw, client.name)
    checked = validate_critic_reply(reply.text, descriptors, source=client.name)
    if checked.fell_back:
        logger.warning("critic reply unusable (%s); using the best-score fallback", "; ".join(checked.problems))
    return VLMCriticResult(checked.decision, checked.problems, prompts, (reply.text,), client.name)
