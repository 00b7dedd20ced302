"""Recognising a named object among candidates by its nearest taught exemplars."""

from __future__ import annotations

import numpy as np
import pytest

from tograsp.core.errors import ConfigError, InputError
from tograsp.memory.recognition import RecognitionConfig, recognise_target


def _unit(*rows):
    v = np.asarray(rows, float)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


EXEMPLARS = _unit([1, 0, 0], [0.9, 0.1, 0], [0, 1, 0], [0, 0, 1])
NAMES = ("hammer", "hammer", "knife", "spoon")


def test_the_target_is_the_candidate_nearest_its_exemplars_among_those_labelled_with_it():
    candidates = _unit([0.1, 1, 0], [1, 0.2, 0], [0.6, 0.1, 0.8])
    found = recognise_target(candidates, EXEMPLARS, NAMES, "hammer")
    assert found.labels == ("knife", "hammer", "spoon")
    assert found.chosen == 1 and found.exemplar == 1  # the second hammer exemplar is the nearer one
    assert "candidate 2" in found.reason
    # the third candidate is fairly hammer-like (0.6) but nearer to the spoon: never the hammer
    assert found.target_similarity[2] > 0.55


def test_no_candidate_labelled_with_the_target_is_no_choice_with_the_reason():
    candidates = _unit([0, 1, 0], [0, 0.2, 1])
    found = recognise_target(candidates, EXEMPLARS, NAMES, "hammer")
    assert found.chosen is None and "no candidate is nearer to a hammer exemplar" in found.reason


def test_a_similarity_threshold_declines_a_weak_match():
    candidates = _unit([0.6, 0.5, 0.5])
    assert recognise_target(candidates, EXEMPLARS, NAMES, "hammer").chosen == 0
    strict = recognise_target(candidates, EXEMPLARS, NAMES, "hammer", RecognitionConfig(min_similarity=0.9))
    assert strict.chosen is None and "below the 0.90 required" in strict.reason


def test_bad_input_is_refused():
    with pytest.raises(InputError, match="Teach the object first"):
        recognise_target(_unit([1, 0, 0]), EXEMPLARS, NAMES, "fork")
    with pytest.raises(InputError, match="embeddings with M names"):
        recognise_target(np.zeros((1, 2)), EXEMPLARS, NAMES, "hammer")
    with pytest.raises(ConfigError, match="min_similarity"):
        RecognitionConfig(min_similarity=2.0)
    empty = recognise_target(np.zeros((0, 3)), EXEMPLARS, NAMES, "hammer")
    assert empty.chosen is None and empty.labels == ()


def test_exemplar_ids_name_the_exemplar_that_recognised_the_target():
    candidates = _unit([1, 0.2, 0])
    found = recognise_target(candidates, EXEMPLARS, NAMES, "hammer", ids=("a", "b", "c", "d"))
    assert found.exemplar == 1 and found.exemplar_id == "b" and "exemplar b" in found.reason
    assert recognise_target(candidates, EXEMPLARS, NAMES, "hammer").exemplar_id is None
    with pytest.raises(InputError, match="M ids"):
        recognise_target(candidates, EXEMPLARS, NAMES, "hammer", ids=("a",))
