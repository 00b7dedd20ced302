"""The experience record: every field checked, arrays frozen."""

from __future__ import annotations

import re
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

from tests.memory.helpers import experience, unit
from tograsp.core.errors import InputError
from tograsp.memory.experience import Experience, new_experience_id


def test_a_valid_experience_keeps_its_fields():
    e = experience(elongation=3)
    assert e.instruction == "Sweep the hammer across the table" and e.part_cue == "wide thick end"
    assert isinstance(e.elongation, float) and e.elongation == 3.0
    assert e.text_embedding.dtype == np.float32 and e.image_embedding.dtype == np.float32
    np.testing.assert_array_equal(e.text_embedding, unit(0.9))
    assert re.fullmatch(r"[0-9a-f]{32}", e.experience_id)
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", e.created_utc)
    assert experience().experience_id != e.experience_id
    assert new_experience_id() != new_experience_id()


def test_experience_arrays_are_read_only_copies():
    source = np.array([0.6, 0.8], np.float64)
    e = experience(text_embedding=source)
    source[0] = 5.0
    np.testing.assert_allclose(e.text_embedding, [0.6, 0.8], atol=1e-7)  # copied (and cast to float32)
    for array in (e.text_embedding, e.image_embedding):
        assert not array.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    with pytest.raises(FrozenInstanceError):
        e.part_cue = "top"  # type: ignore[misc]


@pytest.mark.parametrize(("overrides", "match"), [
    ({"instruction": ""}, r"Experience\.instruction: expected a non-empty string"),
    ({"instruction": "   "}, r"Experience\.instruction: expected a non-empty string"),
    ({"target_object": ""}, r"Experience\.target_object: expected a non-empty string"),
    ({"part_cue": " "}, r"Experience\.part_cue: expected a non-empty string"),
    ({"text_embedder": ""}, r"Experience\.text_embedder: expected a non-empty string"),
    ({"image_embedder": None}, r"Experience\.image_embedder: expected a non-empty string, got None"),
    ({"experience_id": ""}, r"Experience\.experience_id: expected a non-empty string"),
    ({"source": ""}, r"Experience\.source: expected a non-empty string"),
    ({"action": None}, r"Experience\.action: expected a string, got None"),
    ({"reasoning": 3}, r"Experience\.reasoning: expected a string, got 3"),
    ({"part_role": "hold"}, r"Experience\.part_role: expected 'grasp', 'avoid' or 'object', got 'hold'"),
    ({"part_role": "object"}, r"Experience\.part_cue: expected 'whole object' exactly when part_role is 'object'"),
    ({"part_cue": "whole object"}, r"Experience\.part_cue: expected 'whole object' exactly when part_role is "
                                   r"'object', got part_role 'grasp' with part_cue 'whole object'"),
    ({"object_shape": "round"}, r"Experience\.object_shape: expected 'elongated' or 'upright', got 'round'"),
    ({"elongation": 0.0}, r"Experience\.elongation: expected a ratio > 0, got 0\.0"),
    ({"elongation": -2.0}, r"Experience\.elongation: expected a ratio > 0"),
    ({"elongation": float("nan")}, r"Experience\.elongation: expected finite values"),
    ({"elongation": float("inf")}, r"Experience\.elongation: expected finite values"),
    ({"text_embedding": np.zeros(0)}, r"Experience\.text_embedding: expected a non-empty vector"),
    ({"image_embedding": []}, r"Experience\.image_embedding: expected a non-empty vector"),
    ({"text_embedding": np.array([0.5, np.nan])}, r"Experience\.text_embedding: expected finite values"),
    ({"image_embedding": np.array([np.inf, 0.0])}, r"Experience\.image_embedding: expected finite values"),
    ({"text_embedding": np.ones((2, 2))}, r"Experience\.text_embedding"),
])
def test_experience_rejects_bad_fields(overrides, match):
    with pytest.raises(InputError, match=match):
        experience(**overrides)


def test_experience_needs_its_required_fields():
    with pytest.raises(TypeError, match="missing"):
        Experience(instruction="x")  # type: ignore[call-arg]
