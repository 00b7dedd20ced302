"""The embedding index: its contents, kept in step with the store, and recall through it equal to the linear scan.

The tests that take ``backend`` run against the SQLite and the PostgreSQL store (tests/memory/conftest.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.memory.helpers import FakeImage, FakeText, experience, unit
from tograsp.core.errors import ConfigError, InputError
from tograsp.memory.embedders import cosine
from tograsp.memory.index import EmbeddingIndex, task_key
from tograsp.memory.retrieval import Recaller, RetrievalConfig, compare_recalls
from tograsp.memory.store import ExperienceStore

RGB = np.zeros((8, 8, 3), np.uint8)
MASK = np.ones((8, 8), bool)


def fresh(store: ExperienceStore, kind: str, embedder: str) -> EmbeddingIndex:
    """The index a new store object on the same data builds (the reference of an updated one)."""
    index = EmbeddingIndex(kind, embedder)
    mark = "?" if isinstance(store, ExperienceStore) else "%s"  # sqlite3 or psycopg, on the store's connection
    rows = store._db.execute(f"SELECT rowid, {kind}_embedding, instruction FROM experiences WHERE {kind}_embedder = "
                             f"{mark} ORDER BY rowid", (embedder,)).fetchall()
    if rows:
        index._append([r[0] for r in rows], [np.frombuffer(bytes(r[1]), "<f4") for r in rows],
                      [r[2] for r in rows] if kind == "text" else None)
    return index


def assert_same_index(a: EmbeddingIndex, b: EmbeddingIndex) -> None:
    np.testing.assert_array_equal(a.rowids, b.rowids)
    np.testing.assert_array_equal(a.matrix, b.matrix)
    if a.kind == "text":  # codes may be numbered differently; the grouping must be the same
        pairs = set(zip(a.task_codes.tolist(), b.task_codes.tolist(), strict=True))
        assert len(pairs) == len(set(a.task_codes.tolist())) == len(set(b.task_codes.tolist()))


# ---------------------------------------------------------------------------------------- the index itself


def test_the_index_holds_normalised_rows_in_row_order_as_one_float32_matrix(backend):
    with backend.fresh() as store:
        vectors = [np.array([3.0, 4.0], np.float32), np.array([0.0, 0.0], np.float32), unit(0.5)]
        for k, v in enumerate(vectors):
            store.add(experience(text_embedding=v, instruction=f"  Task {k % 2} "))
        store.add(experience(text_embedder="other", text_embedding=unit(1.0)))
        index = store.embedding_index("text", "fake-text")
        assert len(index) == 3 and index.dim == 2 and index.kind == "text" and index.embedder == "fake-text"
        assert index.matrix.dtype == np.float32 and index.matrix.flags.c_contiguous
        assert not index.matrix.flags.writeable and not index.rowids.flags.writeable
        np.testing.assert_allclose(index.matrix, [[0.6, 0.8], [0.0, 0.0], unit(0.5)], atol=1e-7)
        assert list(index.rowids) == sorted(index.rowids)
        assert index.task_codes[0] == index.task_codes[2] != index.task_codes[1]  # " Task 0 " and " Task 0 "
        assert index.task_code("task 0") == index.task_codes[0] and index.task_code("nothing") == -1
        np.testing.assert_allclose(index.scores(np.array([1.0, 0.0], np.float32)), [0.6, 0.0, 0.5], atol=1e-7)
        np.testing.assert_array_equal(index.scores(np.zeros(2, np.float32)), 0.0)
        np.testing.assert_array_equal(index.scores(np.ones(3, np.float32)), 0.0)  # another length: 0, as cosine
        assert list(index.positions([index.rowids[2], 999])) == [2, -1]
        assert store.embedding_index("text", "nobody").rowids.size == 0
        with pytest.raises(InputError, match="embedding kind: expected 'text' or 'image', got 'audio'"):
            store.embedding_index("audio", "fake-text")


def test_scores_stay_within_their_error_bounds_of_the_exact_cosine(backend):
    rng = np.random.default_rng(3)
    with backend.fresh() as store:
        vectors = rng.standard_normal((300, 384)).astype(np.float32) * rng.uniform(0.1, 10, (300, 1)).astype(np.float32)
        store.add_many(experience(text_embedding=v) for v in vectors)
        index = store.embedding_index("text", "fake-text")
        for _ in range(5):
            query = rng.standard_normal(384).astype(np.float32)
            exact = np.array([cosine(query, v) for v in vectors])
            assert np.abs(index.scores(query) - exact).max() <= index.score_error
            gathered = index.scores_at(np.arange(len(index)), query)
            assert np.abs(gathered - exact).max() <= index.gathered_error < 1e-6


def test_rows_of_another_length_are_kept_aside_and_score_like_cosine(backend):
    with backend.fresh() as store:
        store.add(experience(text_embedding=np.array([1.0, 0.0, 0.0], np.float32)))
        for s in (0.2, 0.4):
            store.add(experience(text_embedding=unit(s)))
        index = store.embedding_index("text", "fake-text")
        assert index.dim == 2 and index.odd_rows == 1
        np.testing.assert_allclose(index.scores(np.array([1.0, 0.0], np.float32)), [0.0, 0.2, 0.4], atol=1e-7)
        np.testing.assert_allclose(index.scores(np.array([2.0, 0.0, 0.0], np.float32)), [1.0, 0.0, 0.0], atol=1e-7)
        np.testing.assert_allclose(index.scores_at([0, 2], np.array([1.0, 0.0, 0.0])), [1.0, 0.0], atol=1e-7)
        store.delete(store.experience_at(int(index.rowids[0])).experience_id)
        assert index.odd_rows == 0 and len(index) == 2


def test_the_index_follows_this_stores_adds_and_deletes_without_being_built_again(backend):
    with backend.open("m") as store:
        first = [store.add(experience(text_embedding=unit(s), instruction=f"task {k}"), object_crop=None)
                 for k, s in enumerate((0.1, 0.5, 0.9))]
        texts, images = store.embedding_index("text", "fake-text"), store.embedding_index("image", "fake-image")
        store.add(experience(text_embedding=unit(0.3), instruction="TASK 1"))
        store.add_many([experience(text_embedding=unit(0.7)), experience(text_embedder="other")])
        assert store.delete(first[1]) and not store.delete("absent")
        assert store.embedding_index("text", "fake-text") is texts  # updated in place
        assert store.embedding_index("image", "fake-image") is images
        assert len(texts) == 4 and len(images) == 5
        assert_same_index(texts, fresh(store, "text", "fake-text"))
        assert_same_index(images, fresh(store, "image", "fake-image"))
        for _ in range(40):  # growth past the allocated capacity
            store.add(experience(text_embedding=unit(0.2)))
        assert_same_index(texts, fresh(store, "text", "fake-text"))
        for e in store.all():
            store.delete(e.experience_id)
        assert len(texts) == 0 and len(images) == 0
        store.add(experience(text_embedding=np.ones(5, np.float32)))  # a new length once empty
        assert texts.dim == 5 and len(texts) == 1 and store.embedding_index("text", "fake-text") is texts


def test_a_change_by_another_connection_makes_the_index_be_built_again(backend):
    with backend.open("shared") as ours, backend.open("shared") as theirs:
        kept = ours.add(experience(text_embedding=unit(0.9), part_cue="ours"))
        recaller = Recaller(ours, FakeText(), FakeImage())
        texts = ours.embedding_index("text", "fake-text")
        assert ours.embedding_index("text", "fake-text") is texts  # nothing changed: the same index
        theirs.add(experience(text_embedding=unit(0.99), image_embedding=unit(0.99), part_cue="theirs"))
        again = ours.embedding_index("text", "fake-text")
        # SQLite builds it again; PostgreSQL brings the same index up to date (the rows added and deleted since)
        assert (again is not texts if backend.name == "sqlite" else again is texts) and len(again) == 2
        r = recaller.recall("Sweep", "hammer", RGB, MASK, "elongated", 4.0)
        assert r.experience is not None and r.experience.part_cue == "theirs"
        theirs.delete(r.experience.experience_id)
        ours.add(experience(text_embedding=unit(0.95), image_embedding=unit(0.95), part_cue="ours again"))
        r = recaller.recall("Sweep", "hammer", RGB, MASK, "elongated", 4.0)
        assert r.experience.part_cue == "ours again" and len(r.candidates) == 2
        assert {c["experience_id"] for c in r.candidates} >= {kept}
        assert_same_index(ours.embedding_index("text", "fake-text"), fresh(ours, "text", "fake-text"))


def test_rows_and_experiences_are_read_by_row_number(backend):
    with backend.fresh() as store:
        e = experience()
        store.add(e)
        (rowid,) = store.embedding_index("text", "fake-text").rowids.tolist()
        assert store.experience_at(rowid).experience_id == e.experience_id
        (target, vector), = store.fields([rowid, 12345], ("target_object", "image_embedding")).values()
        assert target == "hammer" and vector.dtype == np.float32
        with pytest.raises(InputError, match="expected the row number of a stored experience, got 99"):
            store.experience_at(99)
        with pytest.raises(InputError, match="columns: expected some of"):
            store.fields([rowid], ("rowid; DROP TABLE experiences",))


def test_search_is_checked():
    assert RetrievalConfig().search == "index"
    with pytest.raises(ConfigError, match="RetrievalConfig.search: expected 'index' or 'scan', got 'fast'"):
        RetrievalConfig(search="fast")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------- index == linear scan


class VectorText(FakeText):
    """A text embedder returning a settable vector for any text."""

    def __init__(self, name: str = "fake-text") -> None:
        super().__init__(name)
        self.vector = unit(1.0)

    def embed(self, texts: list[str]) -> np.ndarray:
        return np.stack([self.vector for _ in texts]).astype(np.float32)


def both(store, text, image, config, query) -> tuple:
    """The indexed and the scanned recall of one query."""
    instruction, target, shape, elongation = query
    indexed = Recaller(store, text, image, config).recall(instruction, target, RGB, MASK, shape, elongation)
    scanned = Recaller(store, text, image, dataclasses.replace(config, search="scan")).recall(
        instruction, target, RGB, MASK, shape, elongation)
    return indexed, scanned


def coarse(rng: np.random.Generator, size: int, dim: int) -> np.ndarray:
    """Vectors with entries from a few values: many exact ties and scores exactly on thresholds."""
    return rng.choice(np.array([-1.0, 0.0, 0.0, 0.5, 1.0], np.float32), size=(size, dim))


def random_store(store: ExperienceStore, rng: np.random.Generator, n: int, dim: int, image_dim: int,
                 vectors=None) -> None:
    """Experiences with repeated, case- and space-varied instructions, tied times, other embedders, odd rows."""
    instructions = ["Sweep the table", "sweep the table ", "SWEEP THE TABLE", "Pour the water", "pour the water",
                    "Cut the bread", "Hang the cup"]
    texts = coarse(rng, n, dim) if vectors is None else vectors(n, dim)
    images = coarse(rng, n, image_dim) if vectors is None else vectors(n, image_dim)
    items = []
    for i in range(n):
        text_embedder = "fake-text" if rng.random() < 0.85 else "other-text"
        image_embedder = "fake-image" if rng.random() < 0.85 else "other-image"
        image = images[i] if rng.random() > 0.05 else np.ones(image_dim + 1, np.float32)  # an odd length
        items.append(experience(
            instruction=str(rng.choice(instructions)), text_embedding=texts[i], text_embedder=text_embedder,
            image_embedding=image, image_embedder=image_embedder, target_object=str(rng.choice(["hammer", "mug"])),
            object_shape=str(rng.choice(["elongated", "upright"])), elongation=float(rng.choice([1.0, 1.2, 2.0, 4.0])),
            created_utc=f"2024-01-0{int(rng.integers(1, 4))}T00:00:00+00:00", part_cue=f"cue {i}"))
    store.add_many(items, batch_size=17)


@pytest.mark.parametrize("seed", range(6))
def test_recall_through_the_index_equals_the_linear_scan_on_random_stores(backend, seed):
    rng = np.random.default_rng(seed)
    dim, image_dim = 3, 4
    with backend.fresh() as store:
        random_store(store, rng, int(rng.integers(20, 120)), dim, image_dim)
        text, image = VectorText(), FakeImage()
        configs = [RetrievalConfig(), RetrievalConfig(text_threshold=0.5, image_threshold=0.5, instance_threshold=0.2,
                                                      gate_threshold=0.1, label_mismatch_weight=1.0),
                   RetrievalConfig(text_threshold=0.0, image_threshold=0.0, instance_threshold=1.0)]
        levels = set()
        for k in range(60):
            text.vector = coarse(rng, 1, dim)[0] if k % 7 else np.zeros(dim, np.float32)
            image.vector = coarse(rng, 1, image_dim)[0]
            query = ("a task", str(rng.choice(["hammer", "mug"])), str(rng.choice(["elongated", "upright"])),
                     float(rng.choice([1.0, 1.2, 4.0])))
            for config in configs:
                indexed, scanned = both(store, text, image, config, query)
                assert compare_recalls(indexed, scanned) == (), (k, config)
                levels.add(indexed.level)
            if k % 20 == 19:  # the index follows the store's changes
                victim = store.all()[int(rng.integers(len(store)))]
                store.delete(victim.experience_id)
                store.add(dataclasses.replace(victim, experience_id=f"again-{k}"))
        assert levels == {"none", "task", "object", "instance"}


def test_recall_through_the_index_equals_the_linear_scan_with_real_sized_embeddings(backend):
    rng = np.random.default_rng(11)
    dim, image_dim = 384, 336

    def vectors(n, d):
        base = rng.standard_normal((4, d)).astype(np.float32)  # a few look-alikes, as repeated tasks give
        return (base[rng.integers(0, 4, n)] + 0.3 * rng.standard_normal((n, d))).astype(np.float32)

    with backend.fresh() as store:
        random_store(store, rng, 400, dim, image_dim, vectors)
        stored = store.all()
        text, image = VectorText(), FakeImage()
        config = RetrievalConfig(text_threshold=0.8, image_threshold=0.8, instance_threshold=0.3)
        levels = set()
        for _ in range(40):
            near = stored[int(rng.integers(len(stored)))]
            text.vector = (near.text_embedding + 0.05 * rng.standard_normal(dim)).astype(np.float32)
            image.vector = (near.image_embedding[:image_dim] + 0.2 * rng.standard_normal(image_dim)).astype(np.float32)
            query = ("a task", near.target_object, near.object_shape, near.elongation * 1.1)
            indexed, scanned = both(store, text, image, config, query)
            assert compare_recalls(indexed, scanned) == ()
            levels.add(indexed.level)
        assert "instance" in levels


def test_index_and_scan_agree_on_every_threshold_boundary(backend):
    @settings(max_examples=60)
    @given(texts=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=8),
           images=st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8),
           query=st.floats(-1.0, 1.0), threshold=st.sampled_from([0.0, 0.5, 0.6, 0.7, 0.9]))
    def agree(texts, images, query, threshold):
        with backend.fresh() as store:  # emptied for every example
            for k, (t, i) in enumerate(zip(texts, images[: len(texts)], strict=True)):
                store.add(experience(text_embedding=unit(abs(t)), image_embedding=unit(abs(i)),
                                     instruction=f"task {k % 2}", created_utc=f"2024-01-0{1 + k % 3}"))
            text, image = VectorText(), FakeImage(vector=unit(abs(query)))
            config = RetrievalConfig(text_threshold=threshold, image_threshold=threshold)
            indexed, scanned = both(store, text, image, config, ("x", "hammer", "elongated", 4.0))
            assert compare_recalls(indexed, scanned) == ()

    agree()


def test_compare_recalls_names_the_differences(backend):
    with backend.fresh() as store:
        a, b = experience(text_embedding=unit(0.9)), experience(text_embedding=unit(0.9), elongation=4.4)
        store.add_many([a, b])
        r = Recaller(store, FakeText(), FakeImage()).recall("x", "hammer", RGB, MASK, "elongated", 4.0)
        assert compare_recalls(r, r) == ()
        moved = dataclasses.replace(r, text_similarity=r.text_similarity + 1e-3, candidates=r.candidates[::-1])
        found = compare_recalls(r, moved)
        assert any(f.startswith("text_similarity") for f in found) and "candidates: different experiences or order" \
            in found
        assert compare_recalls(r, dataclasses.replace(r, text_similarity=r.text_similarity + 1e-7)) == ()
        other = dataclasses.replace(r, experience=b)
        assert any(f.startswith("experience.") for f in compare_recalls(r, other))


def test_task_key_is_the_grouping_of_the_scan():
    assert task_key("  Sweep THE table\n") == "sweep the table"
    assert len({task_key(s) for s in ("a", "A ", " a", "\ta\n")}) == 1


def test_near_ties_below_the_float32_error_are_decided_as_the_scan_decides(backend):
    # variants of one vector a few float32 ulps apart, each its own task: their order is below the error of the
    # float32 product, so the index must recompute them exactly to pick the scan's best task and image
    rng = np.random.default_rng(5)
    dim = 384
    base = rng.standard_normal((3, dim)).astype(np.float32)
    with backend.fresh() as store:
        items = []
        for b, vector in enumerate(base):
            for v in range(6):
                jiggled = vector.copy()
                picks = rng.choice(dim, 8, replace=False)
                jiggled[picks] = np.nextafter(jiggled[picks], np.float32(np.inf) if v % 2 else np.float32(-np.inf))
                items.append(experience(instruction=f"task {b}-{v % 3}", text_embedding=jiggled,
                                        image_embedding=jiggled[:336], elongation=4.0, part_cue=f"{b}-{v}"))
        store.add_many(items)
        text, image = VectorText(), FakeImage()
        flips = 0
        for _ in range(60):
            b = int(rng.integers(3))
            text.vector = (base[b] + 0.01 * rng.standard_normal(dim)).astype(np.float32)
            image.vector = (base[b][:336] + 0.01 * rng.standard_normal(336)).astype(np.float32)
            indexed, scanned = both(store, text, image, RetrievalConfig(), ("x", "hammer", "elongated", 4.0))
            assert compare_recalls(indexed, scanned) == ()
            approx = store.embedding_index("text", "fake-text").scores(text.vector)
            exact = [cosine(text.vector, e.text_embedding) for e in sorted(store.all(), key=lambda e: e.part_cue)]
            flips += int(np.argmax(approx) != np.argmax(exact))
        assert flips  # the float32 product alone would have chosen another task


def test_scores_exactly_on_a_threshold_pass_as_in_the_scan(backend):
    rng = np.random.default_rng(8)
    dim = 384
    with backend.fresh() as store:
        base = rng.standard_normal(dim).astype(np.float32)
        items = [experience(text_embedding=(base + 0.5 * rng.standard_normal(dim)).astype(np.float32),
                            image_embedding=(base[:336] + 0.5 * rng.standard_normal(336)).astype(np.float32),
                            target_object=str(rng.choice(["hammer", "mallet"]))) for _ in range(30)]
        store.add_many(items)
        text, image = VectorText(), FakeImage()
        differ = 0
        for k in range(30):
            text.vector = (base + 0.4 * rng.standard_normal(dim)).astype(np.float32)
            image.vector = (base[:336] + 0.4 * rng.standard_normal(336)).astype(np.float32)
            best = max(cosine(text.vector, e.text_embedding) for e in items)
            weight = (0.5, 1.0)[k % 2]
            sims = [cosine(image.vector, e.image_embedding) * (1.0 if e.target_object == "hammer" else weight)
                    for e in items]
            top = int(np.argmax(sims))  # only this exemplar reaches the image threshold, and exactly
            config = RetrievalConfig(text_threshold=best if k % 3 else 0.0, label_mismatch_weight=weight,
                                     image_threshold=sims[top])
            indexed, scanned = both(store, text, image, config, ("x", "hammer", "elongated", 4.0))
            assert compare_recalls(indexed, scanned) == ()
            assert indexed.level == "instance" and indexed.experience.experience_id == items[top].experience_id
            index = store.embedding_index("image", "fake-image")
            factor = 1.0 if items[top].target_object == "hammer" else weight
            differ += int(index.scores_at([top], image.vector)[0] * factor < sims[top])
        assert differ  # the float products alone would have left some of them below the threshold
