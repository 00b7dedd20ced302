"""The retrieval cascade (task -> object -> instance) and the geometry activation gate, with exact similarities.

The fake embedders of :mod:`tests.memory.helpers` return (1, 0) for the query, and every stored
embedding is ``unit(s)``, so each similarity is exactly the ``s`` the test chose. Every test with a
store runs against the SQLite and the PostgreSQL store (the ``backend`` fixture).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.memory.helpers import FakeImage, FakeText, experience, unit
from tograsp.core.errors import ConfigError
from tograsp.memory.embedders import ImageEmbedder, TextEmbedder, cosine
from tograsp.memory.experience import OBJECT_CUE
from tograsp.memory.retrieval import Recall, Recaller, RetrievalConfig, instance_distance

RGB = np.zeros((8, 8, 3), np.uint8)
MASK = np.ones((8, 8), bool)
SWEEP = "Sweep the hammer across the table"


def recall(backend, *experiences, instruction=SWEEP, target="hammer", shape="elongated", elongation=4.0, config=None,
           text=None, image=None) -> Recall:
    """The recall from a new store holding ``experiences`` (of the ``backend`` fixture's kind)."""
    store = backend.fresh()
    for e in experiences:
        store.add(e)
    recaller = Recaller(store, text or FakeText(), image or FakeImage(), config)
    try:
        return recaller.recall(instruction, target, RGB, MASK, shape, elongation)
    finally:
        store.close()


def test_fakes_implement_the_protocols():
    assert isinstance(FakeText(), TextEmbedder) and isinstance(FakeImage(), ImageEmbedder)


def test_empty_store_stops_at_none(backend):
    r = recall(backend)
    assert (r.level, r.activated, r.experience) == ("none", False, None)
    assert r.text_similarity is r.image_similarity is r.instance_distance is None
    assert r.reason == "no experience embedded with fake-text in the store" and r.candidates == ()


def test_experiences_of_another_text_embedder_are_ignored(backend):
    r = recall(backend, experience(text_embedder="hashing-1024", text_embedding=unit(1.0)))
    assert (r.level, r.activated) == ("none", False)
    assert "no experience embedded with fake-text" in r.reason
    # the same experience embedded by the recaller's embedder is found
    assert recall(backend, experience(text_embedding=unit(1.0))).level == "instance"


def test_text_below_threshold_stops_at_none_and_names_the_threshold(backend):
    r = recall(backend, experience(text_embedding=unit(0.6)))
    assert (r.level, r.activated, r.experience) == ("none", False, None)
    assert r.text_similarity == pytest.approx(0.6, abs=1e-6)
    assert r.image_similarity is None and r.instance_distance is None
    assert "best 0.60" in r.reason and "< 0.7" in r.reason and SWEEP in r.reason
    assert recall(backend, experience(text_embedding=unit(0.6)),
                  config=RetrievalConfig(text_threshold=0.55)).level != "none"


def test_task_matched_but_image_below_threshold_stops_at_task(backend):
    r = recall(backend, experience(text_embedding=unit(0.9), image_embedding=unit(0.5)))
    assert (r.level, r.activated, r.experience) == ("task", False, None)
    assert r.text_similarity == pytest.approx(0.9, abs=1e-6)
    assert r.image_similarity == pytest.approx(0.5, abs=1e-6)
    assert "best 0.50 < 0.6" in r.reason and "matched (0.90)" in r.reason
    assert len(r.candidates) == 1 and r.candidates[0]["image"] == pytest.approx(0.5, abs=1e-6)


def test_another_image_embedder_counts_as_no_likeness(backend):
    r = recall(backend, experience(image_embedding=unit(1.0), image_embedder="other-image"))
    assert r.level == "task" and r.image_similarity == 0.0


def test_label_mismatch_weight_applies(backend):
    same = experience(image_embedding=unit(0.8))
    assert recall(backend, same).image_similarity == pytest.approx(0.8, abs=1e-6)
    r = recall(backend, experience(image_embedding=unit(0.8), target_object="mallet"))
    assert r.level == "task" and r.image_similarity == pytest.approx(0.4, abs=1e-6)  # 0.8 x 0.5 < 0.6
    r = recall(backend, experience(image_embedding=unit(0.8), target_object="mallet"),
               config=RetrievalConfig(label_mismatch_weight=1.0))
    assert r.level == "instance" and r.image_similarity == pytest.approx(0.8, abs=1e-6)


def test_other_shape_class_stops_at_object(backend):
    r = recall(backend, experience(object_shape="upright", elongation=4.0))
    assert (r.level, r.activated, r.experience) == ("object", False, None)
    assert r.instance_distance == math.inf and r.image_similarity == pytest.approx(0.9, abs=1e-6)
    assert "differ in geometry" in r.reason and "> 0.5" in r.reason


def test_too_different_elongation_stops_at_object(backend):
    r = recall(backend, experience(elongation=4.0 * math.exp(0.7)))
    assert r.level == "object" and not r.activated
    assert r.instance_distance == pytest.approx(0.7)
    assert "instance distance 0.70 > 0.5" in r.reason


def test_all_levels_pass_and_the_gate_opens_within_its_threshold(backend):
    e = experience(elongation=4.0 * math.exp(0.2))
    r = recall(backend, e)
    assert r.level == "instance" and r.activated
    assert r.experience is not None and r.experience.experience_id == e.experience_id
    assert r.experience.part_cue == "wide thick end"
    assert r.text_similarity == pytest.approx(0.9, abs=1e-6) and r.image_similarity == pytest.approx(0.9, abs=1e-6)
    assert r.instance_distance == pytest.approx(0.2)
    assert "geometry gate passed" in r.reason and e.experience_id[:8] in r.reason and "'wide thick end'" in r.reason


def test_retrieved_but_not_activated_between_gate_and_instance_thresholds(backend):
    e = experience(elongation=4.0 * math.exp(0.45))  # 0.35 < 0.45 <= 0.5
    r = recall(backend, e)
    assert r.level == "instance" and not r.activated
    assert r.experience is not None and r.experience.experience_id == e.experience_id  # recorded, not applied
    assert "geometry gate closed (0.45 > 0.35)" in r.reason
    assert recall(backend, e, config=RetrievalConfig(gate_threshold=0.5)).activated


def test_thresholds_are_inclusive(backend):
    # similarities of exactly the threshold pass (values chosen exactly representable)
    config = RetrievalConfig(text_threshold=0.5, image_threshold=0.5, instance_threshold=0.0, gate_threshold=0.0)
    r = recall(backend, experience(text_embedding=unit(0.5), image_embedding=unit(0.5), elongation=4.0), config=config)
    assert r.level == "instance" and r.activated and r.instance_distance == 0.0


def test_the_nearest_instance_of_the_best_task_wins(backend):
    far = experience(elongation=4.0 * math.exp(0.3), image_embedding=unit(0.99), part_cue="far")
    near = experience(elongation=4.0 * math.exp(0.1), image_embedding=unit(0.7), part_cue="near")
    unlike = experience(elongation=4.0, image_embedding=unit(0.2), part_cue="unlike")  # nearest, but not alike
    other_task = experience(instruction="Stir the soup with the hammer", text_embedding=unit(0.8), elongation=4.0,
                            image_embedding=unit(1.0), part_cue="other task")
    r = recall(backend, far, near, unlike, other_task)
    assert r.level == "instance" and r.experience.part_cue == "near"
    assert r.instance_distance == pytest.approx(0.1)
    assert {row["experience_id"] for row in r.candidates} == {far.experience_id, near.experience_id,
                                                              unlike.experience_id}  # only the best task's
    # equal distances: the more similar image wins
    twin = experience(elongation=near.elongation, image_embedding=unit(0.95), part_cue="twin")
    assert recall(backend, far, near, twin).experience.part_cue == "twin"


def test_best_task_is_the_most_similar_instruction_and_matches_case_insensitively(backend):
    best = experience(instruction="SWEEP the hammer across the table ", text_embedding=unit(0.95), part_cue="a")
    same_task = experience(text_embedding=unit(0.95), part_cue="b", elongation=4.0 * math.exp(0.05))
    worse = experience(instruction="Brush the table with the hammer", text_embedding=unit(0.85), part_cue="c")
    r = recall(backend, worse, same_task, best)
    assert r.level == "instance" and r.experience.part_cue == "a"  # distance 0 beats 0.05
    assert len(r.candidates) == 2


def test_ties_in_text_similarity_go_to_the_newest_task(backend):
    old = experience(instruction="old task", created_utc="2024-01-01T00:00:00+00:00", part_cue="old")
    new = experience(instruction="new task", created_utc="2024-06-01T00:00:00+00:00", part_cue="new")
    assert recall(backend, old, new).experience.part_cue == "new"
    assert recall(backend, new, old).experience.part_cue == "new"


def test_the_query_is_embedded_with_the_recallers_embedders(backend):
    text, image = FakeText(vectors={"Pour water": unit(0.0)}), FakeImage()
    r = recall(backend, experience(text_embedding=unit(1.0)), instruction="Pour water", text=text, image=image)
    assert text.calls == [["Pour water"]] and r.level == "none" and r.text_similarity == pytest.approx(0.0, abs=1e-6)
    assert image.calls == 0  # the cascade stopped before the image was needed
    recall(backend, experience(), text=text, image=image)
    assert image.calls == 1


def test_recall_reads_the_store_each_time(backend):
    store = backend.fresh()
    recaller = Recaller(store, FakeText(), FakeImage())
    assert recaller.recall(SWEEP, "hammer", RGB, MASK, "elongated", 4.0).level == "none"
    store.add(experience())
    assert recaller.recall(SWEEP, "hammer", RGB, MASK, "elongated", 4.0).level == "instance"
    np.testing.assert_array_equal(recaller.embed_object(RGB, MASK), unit(1.0))
    assert recaller.config == RetrievalConfig(image_threshold=0.6)  # an embedder without its own threshold
    store.close()


def test_the_object_threshold_is_the_image_embedders_own_unless_given(backend):
    from tograsp.memory.retrieval import resolve_image_threshold

    class Strict(FakeImage):
        retrieval_threshold = 0.99  # vectors on which 0.9 is not yet the same object

    similar = experience(image_embedding=unit(0.92), image_embedder="fake-image")  # cosine 0.92 to the query
    assert recall(backend, similar).level == "instance"  # 0.92 >= 0.6, the default's
    assert recall(backend, similar, image=Strict()).level == "task"  # 0.92 < 0.99
    assert recall(backend, similar, image=Strict(), config=RetrievalConfig(image_threshold=0.5)).level == "instance"
    assert resolve_image_threshold(RetrievalConfig(), Strict()).image_threshold == 0.99
    assert resolve_image_threshold(RetrievalConfig(image_threshold=0.3), Strict()).image_threshold == 0.3


# ---------------------------------------------------------------------------------------- instance distance


def test_instance_distance_basics():
    assert instance_distance("elongated", 4.0, "elongated", 4.0) == 0.0
    assert instance_distance("elongated", 2.0, "elongated", 4.0) == pytest.approx(math.log(2))
    assert instance_distance("elongated", 4.0, "elongated", 2.0) == pytest.approx(math.log(2))  # symmetric
    assert instance_distance("elongated", 4.0, "upright", 4.0) == math.inf
    assert instance_distance("upright", 0.0, "upright", 1.0) == math.inf
    assert instance_distance("upright", 1.0, "upright", -1.0) == math.inf


@given(st.floats(1e-3, 1e3), st.floats(1e-3, 1e3), st.floats(1e-3, 1e3))
def test_instance_distance_is_a_metric_on_one_shape_class(a, b, c):
    ab, bc, ac = (instance_distance("upright", x, "upright", y) for x, y in ((a, b), (b, c), (a, c)))
    assert ab >= 0 and ab == pytest.approx(instance_distance("upright", b, "upright", a))
    assert ac <= ab + bc + 1e-9
    assert instance_distance("upright", a, "upright", a) == 0.0


# ---------------------------------------------------------------------------------------- config


@pytest.mark.parametrize(("field", "value", "match"), [
    ("text_threshold", 1.5, r"RetrievalConfig\.text_threshold: expected a number in \[0, 1\], got 1\.5"),
    ("image_threshold", -0.1, r"RetrievalConfig\.image_threshold: expected a number in \[0, 1\]"),
    ("label_mismatch_weight", 2.0, r"RetrievalConfig\.label_mismatch_weight: expected a number in \[0, 1\]"),
    ("text_threshold", float("nan"), r"RetrievalConfig\.text_threshold"),
    ("instance_threshold", -1.0, r"RetrievalConfig\.instance_threshold: expected a distance >= 0, got -1\.0"),
    ("gate_threshold", float("nan"), r"RetrievalConfig\.gate_threshold: expected a distance >= 0"),
])
def test_retrieval_config_is_checked(field, value, match):
    with pytest.raises(ConfigError, match=match):
        RetrievalConfig(**{field: value})


def test_retrieval_config_defaults_follow_the_paper():
    config = RetrievalConfig()
    assert config.text_threshold == 0.7  # tau_LAN
    assert config.gate_threshold <= config.instance_threshold


# ---------------------------------------------------------------------------------------- properties


def test_cascade_level_follows_the_thresholds(backend):
    @settings(max_examples=200)
    @given(text=st.floats(0.0, 1.0), image=st.floats(0.0, 1.0), log_ratio=st.floats(-1.0, 1.0),
           same_shape=st.booleans(), same_label=st.booleans())
    def follows(text, image, log_ratio, same_shape, same_label):
        cfg = RetrievalConfig(image_threshold=0.6)  # FakeImage names no threshold of its own
        e = experience(text_embedding=unit(text), image_embedding=unit(image), elongation=4.0 * math.exp(log_ratio),
                       object_shape="elongated" if same_shape else "upright",
                       target_object="hammer" if same_label else "mallet")
        r = recall(backend, e)
        t = cosine(unit(1.0), unit(text))  # the float32 vectors' exact similarity, so boundaries agree
        i = cosine(unit(1.0), unit(image)) * (1.0 if same_label else cfg.label_mismatch_weight)
        d = abs(math.log(e.elongation / 4.0)) if same_shape else math.inf
        expected = ("none" if t < cfg.text_threshold else "task" if i < cfg.image_threshold
                    else "object" if d > cfg.instance_threshold else "instance")
        assert r.level == expected
        assert r.activated == (expected == "instance" and d <= cfg.gate_threshold)
        assert (r.experience is not None) == (expected == "instance")

    follows()


# ---------------------------------------------------------------------------- recognising the target among objects

class _ByColumn:
    """An ImageEmbedder whose vector for a mask is ``vectors[first column of the mask]``."""

    name = "fake-image"

    def __init__(self, vectors) -> None:
        self.vectors = vectors

    def embed(self, rgb, mask):
        return np.asarray(self.vectors[int(np.flatnonzero(mask.any(axis=0))[0])], np.float32)


def _candidates(n: int) -> np.ndarray:
    masks = np.zeros((n, 8, 8), bool)
    for i in range(n):
        masks[i, :, i] = True
    return masks


def _recognise(backend, experiences, vectors, target="hammer"):
    store = backend.fresh()
    for e in experiences:
        store.add(e)
    try:
        return Recaller(store, FakeText(), _ByColumn(vectors)).recognise(target, RGB, _candidates(len(vectors)))
    finally:
        store.close()


def test_the_stored_experiences_recognise_the_target_among_the_candidates(backend):
    hammer = experience(target_object="hammer", image_embedding=unit(1.0))
    knife = experience(target_object="knife", image_embedding=unit(0.0))
    found = _recognise(backend, [hammer, knife], [unit(0.1), unit(0.95), unit(0.3)])
    assert found.chosen == 1 and found.labels == ("knife", "hammer", "knife")
    assert found.exemplar_id == hammer.experience_id and hammer.experience_id in found.reason
    other = experience(target_object="hammer", image_embedding=unit(1.0), image_embedder="another-embedder")
    found = _recognise(backend, [other, knife], [unit(0.95), unit(0.1)])  # another embedder's image: no exemplar
    assert found.chosen is None and "no stored experience shows a hammer" in found.reason


def test_the_targets_exemplars_alone_recognise_nothing(backend):
    hammers = [experience(target_object="hammer", image_embedding=unit(1.0)) for _ in range(2)]
    found = _recognise(backend, hammers, [unit(0.1), unit(0.95)])
    assert found.chosen is None and "no other object taught" in found.reason
    assert found.probabilities.tolist() == [0.0, 0.0]  # one per candidate, as for every recognition
    knife = experience(target_object="knife", image_embedding=unit(0.0))
    found = _recognise(backend, [*hammers, knife], [unit(0.1), unit(0.1)])  # two knife-like look-alikes
    assert found.chosen is None and "no candidate clearly is the hammer" in found.reason
    # the choice is relative: of two knife-like candidates the less knife-like is the hammer when clearly so
    found = _recognise(backend, [*hammers, knife], [unit(0.1), unit(0.3)])
    assert found.labels == ("knife", "knife") and found.chosen == 1 and found.probabilities[1] > 0.6


@pytest.mark.parametrize("search", ["index", "scan"])
def test_object_only_experiences_are_never_recalled_for_parts(backend, search):
    config = RetrievalConfig(search=search)
    taught = experience(part_role="object", part_cue=OBJECT_CUE, elongation=4.0, text_embedding=unit(1.0),
                        image_embedding=unit(1.0), created_utc="2030-01-01T00:00:00+00:00")
    alone = recall(backend, taught, config=config)
    assert alone.level == "none" and alone.experience is None
    assert "no part experience embedded with fake-text" in alone.reason and "only object-only ones" in alone.reason
    part = experience(elongation=4.0 * math.exp(0.2))  # less like the query in text, image and shape, and older
    r = recall(backend, taught, part, config=config)
    assert r.activated and r.experience is not None and r.experience.experience_id == part.experience_id
    assert {row["experience_id"] for row in r.candidates} == {part.experience_id}


def test_an_object_only_experience_recognises_the_object_it_names(backend):
    hammer = experience(part_role="object", part_cue=OBJECT_CUE, target_object="hammer", image_embedding=unit(1.0))
    knife = experience(target_object="knife", image_embedding=unit(0.0))
    found = _recognise(backend, [hammer, knife], [unit(0.1), unit(0.95)])
    assert found.chosen == 1 and found.exemplar_id == hammer.experience_id
