"""The VLM replies as pydantic models: one definition gives the JSON schema sent and validates what comes back.

Every reasoning step asks an OpenAI-compatible model for one JSON object. Each object
is a pydantic model here; :func:`reply_json_schema` turns a model into the JSON schema
of the request (with the candidate IDs of this call as an ``enum``) and
:func:`validate_reply` checks the parsed reply against the same model. The schemas use
only what OpenAI's strict structured-output mode accepts: ``type``, ``enum``,
``items``, ``properties``, ``required`` (every property), ``additionalProperties:
false`` and ``description``; no ``uniqueItems``, no ``minItems``, no defaults, no
titles. What the schema cannot say, validation enforces and records:

* an entry of a list that has the wrong type, or an ID that is not one of this call's
  candidates, is dropped and the drop is recorded as a problem;
* duplicate IDs (and duplicate part names) are removed, and the removal is recorded
  (``"duplicate IDs [3] removed from ranked_ids"``);
* a list that must not be empty (the critic's ranking, the parts to grasp) fails
  validation when nothing valid is left;
* a decision-bearing field of the wrong type (``"action": 5``, ``"ranked_ids": "2,4"``)
  fails validation; nothing is coerced with ``str`` or ``int``;
* the free-text explanations (reasoning, rationale ...) are recorded as problems when
  missing or not text and left empty, since a ranking without its explanation is still
  a ranking; unexpected keys are recorded and ignored.

A failed validation gives ``reply=None`` and the problems; the caller then takes its
deterministic fallback (rules, best proposal score) and records why. Replies are read
with :func:`json.loads` only (:func:`load_json_reply`), never ``eval``.

Example::

    schema = reply_json_schema(PartChoiceReply, [1, 2, 3])  # -> response_format's schema
    parsed, data, problems = load_json_reply(reply_text)
    check = validate_reply(PartChoiceReply, data, [1, 2, 3])
    if check.reply is None: ...  # fall back, with check.problems as the reason
"""

from __future__ import annotations

import copy
import json
import operator
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar, Generic, TypeVar

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    GetJsonSchemaHandler,
    ValidationError,
    ValidationInfo,
    ValidatorFunctionWrapHandler,
    field_validator,
    model_validator,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema, PydanticCustomError

from tograsp.core.errors import InputError, describe

__all__ = [
    "CandidateId",
    "VLMReply",
    "CriticRanking",
    "CriticChoice",
    "TaskParseReply",
    "ObjectChoiceReply",
    "PartChoiceReply",
    "ReplyCheck",
    "reply_json_schema",
    "validate_reply",
    "load_json_reply",
]

#: Marks, inside a generated schema, an integer that must be one of the candidate IDs; replaced by their ``enum``.
_CANDIDATE_MARK = "x-tograsp-candidate-id"
_FENCE = re.compile(r"^```(?:json)?\s*\n(?P<body>.*)\n```$", re.DOTALL)
_SHOWN_CHARS = 60

#: Plain words for the pydantic errors a wrong-typed reply gives.
_ERROR_WORDS = {
    "missing": "missing",
    "string_type": "not a string",
    "int_type": "not an integer",
    "list_type": "not a list",
}
_JSON_KINDS = {dict: "object", list: "array", str: "string", int: "number", float: "number", bool: "boolean",
               type(None): "null"}


@dataclass(frozen=True)
class _CandidateIdMark:
    """Annotated metadata: the integer names one of the candidates; its schema gets their IDs as ``enum``."""

    def __get_pydantic_json_schema__(self, core_schema: CoreSchema, handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        schema = handler(core_schema)
        schema[_CANDIDATE_MARK] = True
        return schema


#: An integer that must be one of the candidate IDs of the call (an ``enum`` in the schema, checked in validation).
CandidateId = Annotated[int, _CandidateIdMark()]


@dataclass(frozen=True)
class _Checks:
    """The validation context: this call's candidate IDs, and the problems the validators record."""

    candidate_ids: tuple[int, ...] = ()
    problems: list[str] = field(default_factory=list)


def _checks(info: ValidationInfo) -> _Checks:
    context = info.context
    return context if isinstance(context, _Checks) else _Checks()  # without context no ID is a candidate


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= _SHOWN_CHARS else text[:_SHOWN_CHARS - 3] + "..."


def _json_kind(value: object) -> str:
    return _JSON_KINDS.get(type(value), type(value).__name__)


class VLMReply(BaseModel):
    """Base of the reply models: strict types, no extra keys in the schema, frozen.

    Subclasses name their free-text explanation fields in ``explanation_fields`` (left
    empty, with a recorded problem, when missing or not text) and say what their IDs
    are in ``candidate_noun`` (``"a part candidate"``), for the recorded problems.
    """

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    explanation_fields: ClassVar[tuple[str, ...]] = ()
    candidate_noun: ClassVar[str] = "a candidate"

    @model_validator(mode="before")
    @classmethod
    def _tidy(cls, data: Any, info: ValidationInfo) -> Any:
        """Refuse a non-object; record and drop unexpected keys; empty explanations that are not text."""
        if not isinstance(data, dict):
            raise PydanticCustomError("reply_type", "reply is a JSON {kind}, expected an object",
                                      {"kind": _json_kind(data)})
        checks = _checks(info)
        unexpected = sorted(str(key) for key in data if key not in cls.model_fields)
        if unexpected:
            checks.problems.append(f"unexpected keys {unexpected} ignored")
        tidy = {key: value for key, value in data.items() if key in cls.model_fields}
        for name in cls.explanation_fields:
            if not isinstance(tidy.get(name), str):
                checks.problems.append(f"{name}: missing or not a string; left empty")
                tidy[name] = ""
        return tidy

    @classmethod
    def _candidate_list(cls, value: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo,
                        exclude: Sequence[int] = ()) -> list[int]:
        """Keep the entries that are candidate IDs, first mention first; record every drop and repeat."""
        if not isinstance(value, list):
            return list(handler(value))  # raises the list_type error
        checks = _checks(info)
        name = info.field_name
        kept: list[int] = []
        repeated: list[int] = []
        for item in value:
            try:
                (number,) = handler([item])
            except ValidationError:
                checks.problems.append(f"{name}: {_show(item)} is not an integer; dropped")
                continue
            if number not in checks.candidate_ids:
                checks.problems.append(f"{name}: ID {number} is not {cls.candidate_noun} "
                                       f"(valid: {list(checks.candidate_ids)}); dropped")
            elif number in kept:
                repeated.append(number)
            else:
                kept.append(number)
        if repeated:
            checks.problems.append(f"duplicate IDs {list(dict.fromkeys(repeated))} removed from {name}")
        both = [number for number in kept if number in exclude]
        if both:
            checks.problems.append(f"{name}: IDs {both} are also chosen to grasp; dropped here")
        return [number for number in kept if number not in exclude]

    @classmethod
    def _text_list(cls, value: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo,
                   exclude: Sequence[str] = ()) -> list[str]:
        """Keep the non-empty strings, stripped and lower case, first mention first; record drops and repeats."""
        if not isinstance(value, list):
            return list(handler(value))
        checks = _checks(info)
        name = info.field_name
        kept: list[str] = []
        repeated: list[str] = []
        for item in value:
            try:
                (text,) = handler([item])
            except ValidationError:
                text = ""
            text = text.strip().lower()
            if not text:
                checks.problems.append(f"{name}: {_show(item)} is not a non-empty string; dropped")
            elif text in kept:
                repeated.append(text)
            else:
                kept.append(text)
        if repeated:
            checks.problems.append(f"duplicate entries {list(dict.fromkeys(repeated))} removed from {name}")
        both = [text for text in kept if text in exclude]
        if both:
            checks.problems.append(f"parts both grasped and avoided {sorted(both)}; kept as grasp")
        return [text for text in kept if text not in exclude]

    @classmethod
    def _one_candidate(cls, number: int, info: ValidationInfo) -> int:
        allowed = _checks(info).candidate_ids
        if number not in allowed:
            raise PydanticCustomError("not_a_candidate", "ID {number} is not {noun} (valid: {valid})",
                                      {"number": number, "noun": cls.candidate_noun, "valid": str(list(allowed))})
        return number


_FunctionalConstraint = Annotated[str, Field(description="What the task needs kept free.")]
_KinematicAnalysis = Annotated[str, Field(description="How the candidate descriptors were read.")]
_Reasoning = Annotated[str, Field(description="Why this answer.")]


class CriticRanking(VLMReply):
    """The critic's ranked reply (S1 III-E): the candidate IDs, most preferred first, and why."""

    explanation_fields = ("functional_constraint", "kinematic_analysis", "reasoning")
    candidate_noun = "a reachable candidate"

    functional_constraint: _FunctionalConstraint
    kinematic_analysis: _KinematicAnalysis
    ranked_ids: list[CandidateId] = Field(
        description="Candidate IDs, most preferred first, each at most once; leave out rejected ones.")
    reasoning: _Reasoning

    @field_validator("ranked_ids", mode="wrap")
    @classmethod
    def _ranked(cls, value: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo) -> list[int]:
        kept = cls._candidate_list(value, handler, info)
        if not kept:
            raise PydanticCustomError("no_candidate", "no valid candidate ID")
        return kept


class CriticChoice(VLMReply):
    """The critic's single-choice reply: one candidate ID (``selected_id``) instead of a ranking."""

    explanation_fields = ("functional_constraint", "kinematic_analysis", "reasoning")
    candidate_noun = "a reachable candidate"

    functional_constraint: _FunctionalConstraint
    kinematic_analysis: _KinematicAnalysis
    selected_id: CandidateId = Field(description="The candidate ID to execute.")
    reasoning: _Reasoning

    @field_validator("selected_id", mode="after")
    @classmethod
    def _candidate(cls, value: int, info: ValidationInfo) -> int:
        return cls._one_candidate(value, info)


class TaskParseReply(VLMReply):
    """The parsed instruction (S2 2.1): action, target object, parts to grasp and to keep free.

    ``action`` and ``target_object`` come back stripped and lower case and must not be
    empty; the part names likewise, without repeats, and no part is both grasped and
    avoided (it is kept as grasp).
    """

    explanation_fields = ("rationale",)

    action: str = Field(description="The task verb, lower case.")
    target_object: str = Field(description="The object to grasp.")
    grasp_parts: list[str] = Field(description="Parts the hand should take, most preferred first.")
    avoid_parts: list[str] = Field(description="Functional parts that must stay free for the task.")
    rationale: str = Field(description="One sentence.")

    @field_validator("action", "target_object", mode="after")
    @classmethod
    def _word(cls, value: str) -> str:
        text = value.strip().lower()
        if not text:
            raise PydanticCustomError("empty", "empty")
        return text

    @field_validator("grasp_parts", mode="wrap")
    @classmethod
    def _grasp(cls, value: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo) -> list[str]:
        return cls._text_list(value, handler, info)

    @field_validator("avoid_parts", mode="wrap")
    @classmethod
    def _avoid(cls, value: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo) -> list[str]:
        return cls._text_list(value, handler, info, exclude=info.data.get("grasp_parts", ()))


class ObjectChoiceReply(VLMReply):
    """The coarse stage's choice (S2 2.1): the number of the target object."""

    explanation_fields = ("reasoning",)
    candidate_noun = "an object candidate"

    object_id: CandidateId = Field(description="The target object's number.")
    reasoning: _Reasoning

    @field_validator("object_id", mode="after")
    @classmethod
    def _candidate(cls, value: int, info: ValidationInfo) -> int:
        return cls._one_candidate(value, info)


class PartChoiceReply(VLMReply):
    """The fine stage's Set-of-Marks choice (S2 2.2): part numbers to grasp (at least one) and to keep free.

    An ID both grasped and avoided is kept as grasp.
    """

    explanation_fields = ("reasoning",)
    candidate_noun = "a part candidate"

    grasp_ids: list[CandidateId] = Field(description="Candidate numbers to grasp, at least one, each at most once.")
    avoid_ids: list[CandidateId] = Field(description="Candidate numbers to keep free, each at most once.")
    reasoning: _Reasoning

    @field_validator("grasp_ids", mode="wrap")
    @classmethod
    def _grasp(cls, value: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo) -> list[int]:
        kept = cls._candidate_list(value, handler, info)
        if not kept:
            raise PydanticCustomError("no_candidate", "no valid candidate number to grasp")
        return kept

    @field_validator("avoid_ids", mode="wrap")
    @classmethod
    def _avoid(cls, value: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo) -> list[int]:
        return cls._candidate_list(value, handler, info, exclude=info.data.get("grasp_ids", ()))


R = TypeVar("R", bound=VLMReply)


@dataclass(frozen=True)
class ReplyCheck(Generic[R]):
    """The outcome of :func:`validate_reply`.

    Attributes
    ----------
    reply : VLMReply or None
        The validated reply; None when it failed validation (the caller falls back).
    problems : tuple of str
        Everything that was wrong, in the order found: drops, removed duplicates, emptied
        explanations, and for a failed reply the reasons it failed.
    """

    reply: R | None
    problems: tuple[str, ...]


def _candidate_enum(candidate_ids: Sequence[int]) -> list[int]:
    ids: list[int] = []
    for value in candidate_ids:
        try:
            if isinstance(value, bool):
                raise TypeError("a bool is not an ID")
            ids.append(operator.index(value))  # int and numpy integers; not float, str or bool
        except TypeError as exc:
            raise InputError(describe("candidate_ids", "a sequence of integer IDs", _show(list(candidate_ids)),
                                      "Pass the candidates' IDs, e.g. [d.id for d in descriptors].")) from exc
    return list(dict.fromkeys(ids))


def _finish(node: Any, ids: list[int], root: bool) -> Any:
    """Drop titles (and the root's docstring description); put the candidate IDs where the mark is."""
    if isinstance(node, list):
        return [_finish(item, ids, False) for item in node]
    if not isinstance(node, dict):
        return node
    out: dict[str, Any] = {}
    for key, value in node.items():
        if (key == "title" and isinstance(value, str)) or (root and key == "description"):
            continue
        if key == _CANDIDATE_MARK:
            out["enum"] = list(ids)
            continue
        # property names are data, not keywords: a field called "title" keeps its schema
        out[key] = ({name: _finish(sub, ids, False) for name, sub in value.items()} if key == "properties"
                    else _finish(value, ids, False))
    return out


def reply_json_schema(model: type[VLMReply], candidate_ids: Sequence[int] = ()) -> dict[str, Any]:
    """The JSON schema of ``model`` for one request, the candidate IDs as ``enum``; OpenAI strict mode accepts it.

    Parameters
    ----------
    model : type of VLMReply
        The reply model (:class:`CriticRanking`, :class:`PartChoiceReply` ...).
    candidate_ids : sequence of int
        The IDs the reply may name, in the order shown to the model (repeats are
        dropped). Ignored by models without IDs (:class:`TaskParseReply`).

    Returns
    -------
    dict
        A fresh schema: ``type``, ``properties``, ``required`` (every property),
        ``additionalProperties: false``, ``items``, ``enum`` and ``description`` only.

    Raises
    ------
    InputError
        When ``candidate_ids`` holds something that is not an integer.
    """
    ids = _candidate_enum(candidate_ids)
    schema: dict[str, Any] = _finish(copy.deepcopy(model.model_json_schema()), ids, True)
    return schema


def validate_reply(model: type[R], data: object, candidate_ids: Sequence[int] = ()) -> ReplyCheck[R]:
    """Validate a parsed reply (the :func:`json.loads` result) against ``model``; record every problem.

    Parameters
    ----------
    model : type of VLMReply
        The reply model the request's schema came from.
    data : object
        The parsed JSON value.
    candidate_ids : sequence of int
        The only IDs the reply may name.

    Returns
    -------
    ReplyCheck
        Never raises for a bad reply: a failed validation is ``reply=None`` with its problems.
    """
    checks = _Checks(tuple(_candidate_enum(candidate_ids)))
    try:
        reply = model.model_validate(data, context=checks)
    except ValidationError as exc:
        return ReplyCheck(None, (*checks.problems, *_error_problems(exc)))
    return ReplyCheck(reply, tuple(checks.problems))


def _error_problems(exc: ValidationError) -> list[str]:
    """One plain sentence per pydantic error: ``"action: not a string (got 5)"``."""
    problems = []
    for error in exc.errors(include_url=False):
        where = ".".join(str(part) for part in error["loc"])
        words = _ERROR_WORDS.get(error["type"])
        if words is None:
            text = error["msg"]
        elif error["type"] == "missing":
            text = words
        else:
            text = f"{words} (got {_show(error['input'])})"
        problems.append(f"{where}: {text}" if where else text)
    return problems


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
    except RecursionError:
        problems.append("reply is not usable JSON (nested too deeply to read); expected one flat JSON object")
    except ValueError as exc:  # an integer literal longer than Python converts (4300 digits)
        problems.append(f"reply is not usable JSON ({_show(str(exc))}); expected IDs as small integers")
    return False, None, problems
