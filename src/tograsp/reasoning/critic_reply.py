"""The structured critic's reply: its JSON schema, strict validation and the deterministic fallback (S1 III-E).

The critic answers with one JSON object::

    {"functional_constraint": "...", "kinematic_analysis": "...",
     "ranked_ids": [<int>, ...], "reasoning": "..."}

(or, in the single-choice setting, ``"selected_id": <int>`` instead of ``ranked_ids``).
:func:`validate_critic_reply` parses it with :func:`json.loads` only (never ``eval``),
checks every field, keeps the ranked IDs that name existing reachable candidates (the
first valid one is executed first) and records every problem it found. If nothing
valid remains (unparseable, not an object, missing or empty ranking, only unknown IDs)
the deterministic fail-safe ranks the candidates by proposal score, best first, and
the decision says why.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from tograsp.core.records import Decision, Descriptor

__all__ = ["CriticReply", "critic_json_schema", "validate_critic_reply", "best_score_decision", "load_json_reply"]

_TEXT_FIELDS = ("functional_constraint", "kinematic_analysis", "reasoning")
_FENCE = re.compile(r"^```(?:json)?\s*\n(?P<body>.*)\n```$", re.DOTALL)


@dataclass(frozen=True)
class CriticReply:
    """A validated critic reply.

    Attributes
    ----------
    decision : Decision
        The ranking to execute; a fallback decision when the reply was unusable.
    problems : tuple of str
        Everything that was wrong with the reply (dropped IDs, missing fields ...).
    raw : str
        The reply exactly as received.
    """

    decision: Decision
    problems: tuple[str, ...]
    raw: str

    @property
    def fell_back(self) -> bool:
        """True when the deterministic fallback replaced the reply."""
        return self.decision.fallback_reason is not None


def critic_json_schema(candidate_ids: Sequence[int]) -> dict[str, Any]:
    """JSON Schema of the ranked-output reply, with the IDs restricted to ``candidate_ids``.

    Suitable for an OpenAI-compatible ``response_format={"type": "json_schema", ...}``.
    """
    return {
        "type": "object",
        "additionalProperties": False,
        "required": ["functional_constraint", "kinematic_analysis", "ranked_ids", "reasoning"],
        "properties": {
            "functional_constraint": {"type": "string"},
            "kinematic_analysis": {"type": "string"},
            "ranked_ids": {"type": "array", "minItems": 1, "uniqueItems": True,
                           "items": {"type": "integer", "enum": [int(i) for i in candidate_ids]}},
            "reasoning": {"type": "string"},
        },
    }


def best_score_decision(descriptors: Sequence[Descriptor], reason: str | None, source: str) -> Decision:
    """The deterministic fail-safe: every candidate, best proposal score first (ties by ID)."""
    ranked = tuple(d.id for d in sorted(descriptors, key=lambda d: (-d.score, d.id)))
    return Decision(ranked, ranked[0] if ranked else None,
                    functional_constraint="", kinematic_analysis="candidates ranked by proposal score",
                    reasoning="deterministic fallback: the reachable candidate with the highest proposal score",
                    source=source, fallback_reason=reason)


def load_json_reply(raw: str) -> tuple[bool, Any, list[str]]:
    """Parse a model's reply with :func:`json.loads` only (a surrounding code fence is tolerated and noted).

    Returns
    -------
    (parsed, value, problems)
        Whether it parsed, the JSON value (None if not), and what was noted.
    """
    problems: list[str] = []
    text = raw.strip()
    fenced = _FENCE.match(text)
    if fenced:
        text = fenced.group("body").strip()
        problems.append("reply was wrapped in a code fence; its content was parsed")
    try:
        return True, json.loads(text), problems
    except json.JSONDecodeError as exc:
        problems.append(f"reply is not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})")
        return False, None, problems


def validate_critic_reply(raw: str, descriptors: Sequence[Descriptor], source: str = "vlm") -> CriticReply:
    """Validate a critic reply against the reachable candidates; fall back deterministically.

    Parameters
    ----------
    raw : str
        The model's reply text.
    descriptors : sequence of Descriptor
        The reachable candidates the critic was shown (their IDs are the only valid ones).
    source : str
        Who answered (``"vlm:<model>"``); the fallback's source is ``"fallback:best-score"``.

    Returns
    -------
    CriticReply
    """
    allowed = {d.id for d in descriptors}
    parsed, data, problems = load_json_reply(raw if isinstance(raw, str) else "")
    if not isinstance(raw, str):
        problems.append(f"reply is a {type(raw).__name__}, not text")

    def fallback(reason: str) -> CriticReply:
        problems.append(reason)
        return CriticReply(best_score_decision(descriptors, "; ".join(problems), "fallback:best-score"),
                           tuple(problems), raw if isinstance(raw, str) else repr(raw))

    if not parsed:
        return fallback("no usable reply")
    if not isinstance(data, dict):
        return fallback(f"reply is a JSON {type(data).__name__}, expected an object")
    texts = {}
    for name in _TEXT_FIELDS:
        value = data.get(name)
        if not isinstance(value, str):
            problems.append(f"'{name}' missing or not a string")
            value = ""
        texts[name] = value
    extra = sorted(set(data) - set(_TEXT_FIELDS) - {"ranked_ids", "selected_id"})
    if extra:
        problems.append(f"unexpected keys {extra} ignored")
    if "ranked_ids" in data:
        ids = data["ranked_ids"]
        if not isinstance(ids, list):
            return fallback("'ranked_ids' is not a list")
    elif "selected_id" in data:
        ids = [data["selected_id"]]
    else:
        return fallback("neither 'ranked_ids' nor 'selected_id' given")
    ranked: list[int] = []
    for item in ids:
        if isinstance(item, bool) or not isinstance(item, int):
            problems.append(f"ID {item!r} is not an integer; dropped")
        elif item not in allowed:
            problems.append(f"ID {item} is not a reachable candidate (valid: {sorted(allowed)}); dropped")
        elif item in ranked:
            problems.append(f"ID {item} repeated; later mention dropped")
        else:
            ranked.append(item)
    if not ranked:
        return fallback("no valid candidate ID in the reply")
    decision = Decision(tuple(ranked), ranked[0], texts["functional_constraint"], texts["kinematic_analysis"],
                        texts["reasoning"], source)
    return CriticReply(decision, tuple(problems), raw)
