"""The reply models: strict-mode schemas, validation from the same model, duplicates and wrong types recorded."""

from __future__ import annotations

import copy
import json
from typing import Any

import numpy as np
import pytest
from openai.lib._pydantic import _ensure_strict_json_schema, to_strict_json_schema

from tograsp.core.errors import InputError
from tograsp.core.records import Candidates, Descriptor
from tograsp.reasoning.critic import vlm_critic
from tograsp.reasoning.critic_reply import critic_json_schema, validate_critic_reply
from tograsp.reasoning.parse import parse_instruction
from tograsp.reasoning.reply_models import (
    CriticChoice,
    CriticRanking,
    ObjectChoiceReply,
    PartChoiceReply,
    TaskParseReply,
    reply_json_schema,
    validate_reply,
)
from tograsp.reasoning.vlm_client import ReplayClient
from tograsp.reasoning.vlm_reasoner import (
    object_json_schema,
    parse_json_schema,
    parts_json_schema,
    vlm_parse,
    vlm_select_object,
    vlm_select_parts,
)

MODELS = (CriticRanking, CriticChoice, TaskParseReply, ObjectChoiceReply, PartChoiceReply)
ID_LISTS = ([1], [1, 2, 3, 4, 5], [7, 3, 12], list(range(1, 41)))
IMAGE = np.zeros((8, 8, 3), np.uint8)

#: The keywords the generated schemas may use: what OpenAI's strict mode accepts and needs, nothing more.
ALLOWED_KEYWORDS = {"type", "enum", "items", "properties", "required", "additionalProperties", "description"}


def assert_strict(schema: Any, path: str = "$") -> None:
    """Walk a JSON schema and assert OpenAI's strict structured-output rules at every node."""
    assert isinstance(schema, dict), f"{path}: a schema is an object"
    assert set(schema) <= ALLOWED_KEYWORDS, f"{path}: keywords {sorted(set(schema) - ALLOWED_KEYWORDS)}"
    kind = schema.get("type")
    assert kind in ("object", "array", "string", "integer", "number", "boolean"), f"{path}: type {kind!r}"
    if kind == "object":
        assert schema.get("additionalProperties") is False, f"{path}: additionalProperties must be false"
        properties = schema.get("properties")
        assert isinstance(properties, dict) and properties, f"{path}: an object lists its properties"
        assert schema.get("required") == list(properties), f"{path}: every property is required"
        for name, sub in properties.items():
            assert_strict(sub, f"{path}.{name}")
    else:
        assert not {"properties", "required", "additionalProperties"} & set(schema), f"{path}: object keywords"
    if kind == "array":
        assert_strict(schema.get("items"), f"{path}[]")
    else:
        assert "items" not in schema, f"{path}: items outside an array"
    if "enum" in schema:
        values = schema["enum"]
        assert kind == "integer" and values, f"{path}: a non-empty enum of integers"
        assert all(type(v) is int for v in values) and len(set(values)) == len(values), f"{path}: enum {values}"
    if "description" in schema:
        assert isinstance(schema["description"], str) and schema["description"], f"{path}: description"


def _schemas():
    yield "parse", parse_json_schema()
    for ids in ID_LISTS:
        yield f"critic{ids[:3]}", critic_json_schema(ids)
        yield f"choice{ids[:3]}", reply_json_schema(CriticChoice, ids)
        yield f"object{ids[:3]}", object_json_schema(ids)
        yield f"parts{ids[:3]}", parts_json_schema(ids)


# -- (a) the schemas are what OpenAI's strict mode accepts -----------------------------------------------------------

@pytest.mark.parametrize(("name", "schema"), list(_schemas()), ids=[name for name, _ in _schemas()])
def test_every_generated_schema_follows_the_strict_rules(name, schema):
    assert_strict(schema)
    assert "uniqueItems" not in json.dumps(schema) and "default" not in json.dumps(schema)
    # openai's own strictifier has nothing left to add or change
    assert _ensure_strict_json_schema(copy.deepcopy(schema), path=(), root=copy.deepcopy(schema)) == schema


_OLD_RANKED = {"type": "array", "minItems": 1, "uniqueItems": True, "items": {"type": "integer", "enum": [1, 2]}}


@pytest.mark.parametrize("bad", [
    {"type": "object", "additionalProperties": False, "required": ["ids"], "properties": {"ids": _OLD_RANKED}},
    {"type": "object", "required": ["a"], "properties": {"a": {"type": "string"}}},
    {"type": "object", "additionalProperties": False, "required": [], "properties": {"a": {"type": "string"}}},
    {"type": "object", "additionalProperties": False, "required": ["a"],
     "properties": {"a": {"type": "string", "default": ""}}},
    {"type": "object", "additionalProperties": False, "required": ["a"],
     "properties": {"a": {"type": "array", "items": {"type": "object", "properties": {"b": {"type": "string"}},
                                                     "required": ["b"]}}}},
    {"type": "object", "additionalProperties": False, "required": ["a"],
     "properties": {"a": {"type": "integer", "enum": []}}},
])
def test_the_checker_refuses_what_strict_mode_refuses(bad):
    with pytest.raises(AssertionError):
        assert_strict(bad)


@pytest.mark.parametrize("model", MODELS, ids=[m.__name__ for m in MODELS])
def test_the_models_are_strict_as_defined(model):
    """The openai package's to_strict_json_schema leaves the model's own schema unchanged: nothing was optional."""
    assert to_strict_json_schema(model) == model.model_json_schema()


def test_the_candidate_ids_become_the_enum_wherever_the_model_names_a_candidate():
    parts = parts_json_schema([3, 1, 3, 2])
    assert parts["properties"]["grasp_ids"]["items"]["enum"] == [3, 1, 2]  # shown order, repeats dropped
    assert parts["properties"]["avoid_ids"]["items"]["enum"] == [3, 1, 2]
    assert object_json_schema([4, 5])["properties"]["object_id"]["enum"] == [4, 5]
    assert reply_json_schema(CriticChoice, np.array([2, 9]))["properties"]["selected_id"]["enum"] == [2, 9]
    assert critic_json_schema([1, 2]) == reply_json_schema(CriticRanking, [1, 2])
    assert parse_json_schema()["properties"]["grasp_parts"] == {
        "description": "Parts the hand should take, most preferred first.", "type": "array",
        "items": {"type": "string"}}
    assert critic_json_schema([1]) is not critic_json_schema([1])  # a fresh dict every call
    with pytest.raises(InputError, match="candidate_ids"):
        critic_json_schema([1, 2.5])


def test_schema_and_validation_come_from_the_same_fields():
    for model in MODELS:
        schema = reply_json_schema(model, [1, 2])
        assert schema["required"] == list(model.model_fields)


# -- (b) duplicates are removed and recorded ---------------------------------------------------------------------------

SCORES = {1: 0.575, 2: 0.364, 3: 0.232, 4: 0.065, 5: 0.038}


def _descriptors():
    return [Descriptor(i, (100.0 + i, 50.0), s, 10.0, "neutral", 0.1, "middle") for i, s in SCORES.items()]


def _critic(**fields):
    base = {"functional_constraint": "keep the opening clear", "kinematic_analysis": "side grasps",
            "ranked_ids": [2, 4, 3], "reasoning": "ID 1 blocks the opening"}
    base.update(fields)
    return json.dumps(base)


def test_duplicate_critic_ids_are_removed_and_recorded():
    reply = validate_critic_reply(_critic(ranked_ids=[3, 2, 3, 5, 2, 3]), _descriptors(), "vlm:test")
    assert not reply.fell_back and reply.decision.ranked_ids == (3, 2, 5) and reply.decision.selected_id == 3
    assert reply.problems == ("duplicate IDs [3, 2] removed from ranked_ids",)


def test_duplicate_critic_ids_reach_the_record_through_vlm_critic():
    raw = _critic(ranked_ids=[4, 4, 1])
    client = ReplayClient([raw], name="vlm:test")
    result = vlm_critic(client, "Pour water from the mug.", None, _descriptors(),
                        [{"id": d.id, "score": d.score} for d in _descriptors()], None)
    assert result.decision.ranked_ids == (4, 1) and result.decision.fallback_reason is None
    assert "duplicate IDs [4] removed from ranked_ids" in result.problems
    sent = client.requests[0]["schema"]
    assert sent == critic_json_schema([1, 2, 3, 4, 5]) and "uniqueItems" not in json.dumps(sent)


def _parts(labels=("lower body", "upper body", "top", "handle-like protrusion", "spout-like protrusion")):
    masks = np.zeros((len(labels), 8, 8), bool)
    for i in range(len(labels)):
        masks[i, i] = True
    return Candidates(masks, tuple(labels), np.ones(len(labels)), ("geometric-cues",) * len(labels))


def test_duplicate_part_ids_are_removed_and_recorded():
    reply = json.dumps({"grasp_ids": [4, 2, 4, 4], "avoid_ids": [5, 5], "reasoning": "handle and body"})
    step = vlm_select_parts(ReplayClient([reply], name="vlm:test"), None, "Pour.", _parts(), IMAGE)
    assert step.fallback_reason is None
    assert step.result.grasp_ids == (4, 2) and step.result.avoid_ids == (5,)
    assert step.problems == ("duplicate IDs [4] removed from grasp_ids", "duplicate IDs [5] removed from avoid_ids")


def test_duplicate_part_names_are_removed_and_recorded():
    reply = json.dumps({"action": "pour", "target_object": "kettle", "grasp_parts": ["Handle", "handle "],
                        "avoid_parts": ["spout", "lid", "spout"], "rationale": "keep the spout free"})
    step = vlm_parse(ReplayClient([reply], name="vlm:test"), "Pour tea from the kettle.")
    assert step.fallback_reason is None
    assert step.result.grasp_parts == ("handle",) and step.result.avoid_parts == ("spout", "lid")
    assert step.problems == ("duplicate entries ['handle'] removed from grasp_parts",
                             "duplicate entries ['spout'] removed from avoid_parts")


# -- (c) wrong types are problems and lead to the fallback -------------------------------------------------------------

@pytest.mark.parametrize(("fields", "problem"), [
    ({"action": 5}, "action: not a string (got 5)"),
    ({"target_object": ["mug"]}, "target_object: not a string (got ['mug'])"),
    ({"action": None}, "action: not a string (got None)"),
    ({"grasp_parts": "handle"}, "grasp_parts: not a list (got 'handle')"),
    ({"avoid_parts": {"lid": True}}, "avoid_parts: not a list"),
    ({"action": "   "}, "action: empty"),
])
def test_a_wrong_typed_parse_reply_falls_back_to_the_rules(fields, problem):
    reply = {"action": "pour", "target_object": "mug", "grasp_parts": ["rim"], "avoid_parts": [], "rationale": "r"}
    reply.update(fields)
    raw = json.dumps(reply)
    step = vlm_parse(ReplayClient([raw], name="vlm:test"), "Pour water from the mug.")
    assert step.result == parse_instruction("Pour water from the mug.")  # the rule parser's task, not str(5)
    assert step.result.source == "rule"
    assert any(p.startswith(problem) for p in step.problems), step.problems
    assert problem in step.fallback_reason and step.fallback_reason.endswith("the rule parser answered")
    assert step.raw_replies == (raw,)


def test_a_missing_parse_field_falls_back():
    step = vlm_parse(ReplayClient([json.dumps({"action": "pour", "target_object": "mug"})]), "Pour from the mug.")
    assert step.result.source == "rule"
    assert "grasp_parts: missing" in step.problems and "avoid_parts: missing" in step.problems


def test_wrong_entries_inside_lists_are_dropped_not_stringified():
    reply = json.dumps({"action": "pour", "target_object": "mug", "grasp_parts": ["handle", 3, "", None],
                        "avoid_parts": [["opening"]], "rationale": 7})
    step = vlm_parse(ReplayClient([reply], name="vlm:test"), "Pour water from the mug.")
    task = step.result
    assert task.source == "vlm:test" and task.grasp_parts == ("handle",) and task.avoid_parts == ()
    assert task.rationale == ""
    assert "grasp_parts: 3 is not a non-empty string; dropped" in step.problems
    assert "avoid_parts: ['opening'] is not a non-empty string; dropped" in step.problems
    assert "rationale: missing or not a string; left empty" in step.problems


@pytest.mark.parametrize(("ranked", "problem"), [
    ("2,4", "ranked_ids: not a list (got '2,4')"),
    ({"2": 1}, "ranked_ids: not a list"),
    ([2.0, "4"], "ranked_ids: no valid candidate ID"),
    ([True, False], "ranked_ids: no valid candidate ID"),
])
def test_wrong_typed_critic_ids_fall_back_to_the_best_score(ranked, problem):
    reply = validate_critic_reply(_critic(ranked_ids=ranked), _descriptors())
    assert reply.fell_back and reply.decision.ranked_ids == (1, 2, 3, 4, 5)
    assert reply.decision.source == "fallback:best-score" and problem in reply.decision.fallback_reason


def test_critic_explanations_of_the_wrong_type_are_recorded_and_left_empty():
    reply = validate_critic_reply(_critic(reasoning=["x"], kinematic_analysis=None), _descriptors(), "vlm:test")
    assert not reply.fell_back and reply.decision.ranked_ids == (2, 4, 3)
    assert reply.decision.reasoning == "" and reply.decision.kinematic_analysis == ""
    assert "reasoning: missing or not a string; left empty" in reply.problems


def test_single_choice_critic_reply():
    ok = validate_critic_reply(json.dumps({"functional_constraint": "f", "kinematic_analysis": "k",
                                           "selected_id": 4, "reasoning": "r"}), _descriptors(), "vlm:test")
    assert ok.decision.ranked_ids == (4,) and ok.problems == ()
    for bad, problem in ((9, "selected_id: ID 9 is not a reachable candidate"), ("4", "selected_id: not an integer"),
                         (True, "selected_id: not an integer")):
        reply = validate_critic_reply(json.dumps({"selected_id": bad}), _descriptors())
        assert reply.fell_back and problem in reply.decision.fallback_reason


@pytest.mark.parametrize(("object_id", "problem"), [
    (7, "object_id: ID 7 is not an object candidate (valid: [1, 2, 3])"),
    ("2", "object_id: not an integer (got '2')"),
    (2.0, "object_id: not an integer (got 2.0)"),
    ([2], "object_id: not an integer"),
])
def test_a_wrong_object_id_takes_the_largest_object(object_id, problem):
    objects = _parts(("object", "object", "object"))
    raw = json.dumps({"object_id": object_id, "reasoning": "r"})
    step = vlm_select_object(ReplayClient([raw]), None, "Hammer the nail.", objects, IMAGE)
    assert step.result == 1 and "largest object" in step.fallback_reason
    assert any(p.startswith(problem) for p in step.problems), step.problems


def test_wrong_typed_part_ids_fall_back_to_the_rules():
    task = parse_instruction("Pour water from the kettle.")
    raw = json.dumps({"grasp_ids": "4", "avoid_ids": [], "reasoning": ""})
    step = vlm_select_parts(ReplayClient([raw]), task, task.instruction, _parts(), IMAGE)
    assert step.result.source == "rule" and step.result.grasp_ids == (4,)
    assert "grasp_ids: not a list (got '4')" in step.problems and "rule selection" in step.fallback_reason


def test_validate_reply_without_candidates_accepts_no_id_and_records_extra_keys():
    check = validate_reply(PartChoiceReply, {"grasp_ids": [1], "avoid_ids": [], "reasoning": "", "note": 1})
    assert check.reply is None
    assert check.problems == ("unexpected keys ['note'] ignored",
                              "grasp_ids: ID 1 is not a part candidate (valid: []); dropped",
                              "grasp_ids: no valid candidate number to grasp")
    good = validate_reply(PartChoiceReply, {"grasp_ids": [1], "avoid_ids": [1, 2], "reasoning": ""}, [1, 2])
    assert good.reply is not None and good.reply.avoid_ids == [2]
    assert good.problems == ("avoid_ids: IDs [1] are also chosen to grasp; dropped here",)
    assert validate_reply(TaskParseReply, [1]).problems == ("reply is a JSON array, expected an object",)


# ---------------------------------------------------------------------------- found by the fuzz suite (bench fuzz)


@pytest.mark.parametrize("raw, words", [("[" * 100000 + "]" * 100000, "nested too deeply"),
                                        ('{"ranked_ids": [' + "9" * 5000 + "]}", "small integers")])
def test_unreadable_json_is_a_recorded_problem_not_an_exception(raw, words):
    from tograsp.reasoning.reply_models import load_json_reply

    parsed, value, problems = load_json_reply(raw)
    assert (parsed, value) == (False, None) and words in problems[-1]
    descriptors = [Descriptor(i, (1.0, 1.0), 0.1 * i, 10.0, "neutral", 0.05, "middle") for i in (1, 2)]
    checked = validate_critic_reply(raw, descriptors)
    assert checked.fell_back and checked.decision.ranked_ids == (2, 1)
