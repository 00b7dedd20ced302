"""The SQLite experience store: round trips, persistence, crops on disk, refusing foreign files."""

from __future__ import annotations

import dataclasses
import sqlite3

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.memory.helpers import experience, unit
from tograsp.core.errors import FileFormatError, InputError
from tograsp.memory.experience import Experience
from tograsp.memory.store import SCHEMA_VERSION, ExperienceStore


def assert_same(a: Experience, b: Experience) -> None:
    """Every field equal; embeddings bit for bit."""
    for f in dataclasses.fields(Experience):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert y.dtype == np.float32 and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert type(x) is type(y) and x == y, f.name


def tables(path) -> set[str]:
    db = sqlite3.connect(path)
    try:
        return {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    finally:
        db.close()


def crop() -> np.ndarray:
    image = np.full((12, 20, 3), 255, np.uint8)
    image[3:9, 4:16] = (180, 30, 20)
    image[0, 0] = (1, 2, 3)
    return image


def test_add_get_all_len_delete_round_trip(tmp_path):
    path = tmp_path / "sub" / "memory.sqlite"  # the folder is created
    first = experience(created_utc="2024-01-02T00:00:00+00:00", elongation=4.0123456789012345,
                       text_embedding=np.array([0.1, -0.2, 0.3], np.float32) / np.float32(0.374165738))
    second = experience(instruction="Pour water from the kettle", action="pour", target_object="kettle",
                        part_cue="handle-like protrusion", part_role="avoid", object_shape="upright", elongation=1.1,
                        reasoning="", source="oracle:simulator", created_utc="2024-01-01T00:00:00+00:00",
                        image_embedding=np.linspace(-1, 1, 7, dtype=np.float32))
    with ExperienceStore(path) as store:
        assert len(store) == 0 and store.all() == []
        assert store.add(first) == first.experience_id
        assert store.add(second) == second.experience_id
        assert len(store) == 2
        assert_same(store.get(first.experience_id), first)
        assert_same(store.get(second.experience_id), second)
        listed = store.all()
        assert [e.experience_id for e in listed] == [second.experience_id, first.experience_id]  # oldest first
        assert_same(listed[1], first)
        assert not store.get(first.experience_id).text_embedding.flags.writeable  # still a frozen record
        assert store.delete(first.experience_id) is True
        assert store.delete(first.experience_id) is False
        assert len(store) == 1 and [e.experience_id for e in store.all()] == [second.experience_id]
    assert path.is_file()


def test_same_creation_time_keeps_insertion_order():
    with ExperienceStore(":memory:") as store:
        ids = [store.add(experience(created_utc="2024-05-05T10:00:00+00:00", part_cue=f"cue {k}")) for k in range(5)]
        assert [e.experience_id for e in store.all()] == ids


def test_duplicate_id_is_rejected_and_the_first_kept():
    original = experience(experience_id="abc123")
    with ExperienceStore(":memory:") as store:
        store.add(original)
        with pytest.raises(InputError, match=r"experience_id: expected an ID not yet in the store, got 'abc123'"):
            store.add(experience(experience_id="abc123", part_cue="top"))
        assert len(store) == 1 and store.get("abc123").part_cue == original.part_cue


def test_unknown_id_says_how_to_see_the_ids():
    with ExperienceStore(":memory:") as store:
        store.add(experience())
        with pytest.raises(InputError, match=r"one of the 1 stored IDs, got 'nope'\. `tograsp memory list` shows them"):
            store.get("nope")


def test_add_rejects_what_is_not_an_experience():
    with ExperienceStore(":memory:") as store, pytest.raises(InputError, match="expected an Experience, got dict"):
        store.add({"instruction": "x"})  # type: ignore[arg-type]


def test_object_crop_is_written_as_png_and_deleted_with_its_experience(tmp_path):
    from PIL import Image

    path = tmp_path / "memory.sqlite"
    e = experience()
    with ExperienceStore(path) as store:
        assert store.images_dir == tmp_path / "memory_images"
        assert store.image_path(e.experience_id) is None
        store.add(e, object_crop=crop())
        png = store.image_path(e.experience_id)
        assert png == tmp_path / "memory_images" / f"{e.experience_id}.png" and png.is_file()
        np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")), crop())  # lossless
        without = store.add(experience())
        assert store.image_path(without) is None
        store.delete(e.experience_id)
        assert not png.exists() and store.image_path(e.experience_id) is None


def test_reopening_the_file_keeps_the_data(tmp_path):
    path = tmp_path / "memory.sqlite"
    e = experience()
    with ExperienceStore(path) as store:
        store.add(e, object_crop=crop())
    with ExperienceStore(str(path)) as again:  # a str path works as well
        assert len(again) == 1
        assert_same(again.get(e.experience_id), e)
        assert again.image_path(e.experience_id) is not None
        again.add(experience())
    with ExperienceStore(path) as third:
        assert len(third) == 2
    db = sqlite3.connect(path)
    assert db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == (str(SCHEMA_VERSION),)
    blob = db.execute("SELECT text_embedding FROM experiences WHERE experience_id = ?", (e.experience_id,)).fetchone()
    db.close()
    assert blob[0] == np.asarray(e.text_embedding, "<f4").tobytes()  # little-endian float32, nothing pickled


def test_a_file_that_is_not_sqlite_is_refused(tmp_path):
    path = tmp_path / "notes.sqlite"
    path.write_text("these are my notes, not a database\n" * 20)
    with pytest.raises(FileFormatError, match=r"expected a SQLite database written by tograsp, got an unreadable"):
        ExperienceStore(path)
    assert path.read_text().startswith("these are my notes")


def _database_of_version(path, version: str) -> None:
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
    db.execute("INSERT INTO meta VALUES ('schema_version', ?)", (version,))
    db.commit()
    db.close()


def test_another_schema_version_is_refused(tmp_path):
    path = tmp_path / "future.sqlite"
    _database_of_version(path, "99")
    with pytest.raises(FileFormatError, match=r"expected schema version 1, got version 99\. Use a tograsp version"):
        ExperienceStore(path)


def test_a_refused_database_is_left_unchanged(tmp_path):
    path = tmp_path / "future.sqlite"
    _database_of_version(path, "99")
    before = tables(path)
    with pytest.raises(FileFormatError):
        ExperienceStore(path)
    assert tables(path) == before


def test_a_foreign_sqlite_database_is_refused(tmp_path):
    path = tmp_path / "music.sqlite"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE songs (title TEXT)")
    db.execute("INSERT INTO songs VALUES ('Blue in Green')")
    db.commit()
    db.close()
    try:
        with pytest.raises(FileFormatError, match="tograsp"):
            ExperienceStore(path).close()
    finally:
        assert tables(path) == {"songs"}


def test_in_memory_store_works_without_images():
    with ExperienceStore(":memory:") as store:
        assert store.path is None and store.images_dir is None
        e = experience()
        store.add(e, object_crop=crop())  # nothing to write it to: ignored
        assert store.image_path(e.experience_id) is None
        assert_same(store.get(e.experience_id), e)
    with ExperienceStore(":memory:") as fresh:  # nothing shared between in-memory stores
        assert len(fresh) == 0


_text = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=40).filter(str.strip)


@settings(max_examples=30)
@given(instruction=_text, cue=_text, reasoning=st.text(max_size=40), elongation=st.floats(1e-3, 1e3),
       vector=st.lists(st.floats(-1e6, 1e6, width=32), min_size=1, max_size=16))
def test_any_valid_experience_round_trips_exactly(instruction, cue, reasoning, elongation, vector):
    e = experience(instruction=instruction, part_cue=cue, reasoning=reasoning, elongation=elongation,
                   text_embedding=np.array(vector, np.float32), image_embedding=unit(0.3))
    with ExperienceStore(":memory:") as store:
        store.add(e)
        assert_same(store.get(e.experience_id), e)
