"""The experience stores: round trips, persistence, crops, refusing foreign databases, durability.

Every test that takes the ``backend`` fixture runs twice: against the SQLite store and against the
PostgreSQL store on a real server (tests/memory/conftest.py). The others are about what only a
SQLite file has (its folder, its permissions, crop files beside it, version 1, ``:memory:``).
"""

from __future__ import annotations

import dataclasses
import os
import re
import sqlite3

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.memory.helpers import experience, profile, unit
from tests.memory.store_backends import open_store
from tograsp.core.errors import FileFormatError, InputError
from tograsp.memory.experience import OBJECT_CUE, Experience
from tograsp.memory.store import SCHEMA_VERSION, ExperienceStore, StoreCheck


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


def test_add_get_all_len_delete_round_trip(backend):
    first = experience(created_utc="2024-01-02T00:00:00+00:00", elongation=4.0123456789012345,
                       text_embedding=np.array([0.1, -0.2, 0.3], np.float32) / np.float32(0.374165738))
    second = experience(instruction="Pour water from the kettle", action="pour", target_object="kettle",
                        part_cue="handle-like protrusion", part_role="avoid", object_shape="upright", elongation=1.1,
                        reasoning="", source="oracle:simulator", created_utc="2024-01-01T00:00:00+00:00",
                        image_embedding=np.linspace(-1, 1, 7, dtype=np.float32))
    with backend.open("sub/memory") as store:  # SQLite: the folder is created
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
    assert backend.exists("sub/memory")


def test_same_creation_time_keeps_insertion_order(backend):
    with backend.fresh() as store:
        ids = [store.add(experience(created_utc="2024-05-05T10:00:00+00:00", part_cue=f"cue {k}")) for k in range(5)]
        assert [e.experience_id for e in store.all()] == ids


def test_duplicate_id_is_rejected_and_the_first_kept(backend):
    original = experience(experience_id="abc123")
    with backend.fresh() as store:
        store.add(original)
        with pytest.raises(InputError, match=r"experience_id: expected an ID not yet in the store, got 'abc123'"):
            store.add(experience(experience_id="abc123", part_cue="top"))
        assert len(store) == 1 and store.get("abc123").part_cue == original.part_cue


def test_unknown_id_says_how_to_see_the_ids(backend):
    with backend.fresh() as store:
        store.add(experience())
        with pytest.raises(InputError, match=r"one of the 1 stored IDs, got 'nope'\. `tograsp memory list` shows them"):
            store.get("nope")


def test_add_rejects_what_is_not_an_experience(backend):
    with backend.fresh() as store, pytest.raises(InputError, match="expected an Experience, got dict"):
        store.add({"instruction": "x"})  # type: ignore[arg-type]


def test_object_crop_is_written_as_png_and_deleted_with_its_experience(backend):
    from PIL import Image

    e = experience()
    with backend.open() as store:
        assert store.images_dir == backend.images_dir()  # SQLite: <stem>_images beside the file
        assert store.image_path(e.experience_id) is None
        store.add(e, object_crop=crop())
        png = store.image_path(e.experience_id)
        assert png == backend.images_dir() / f"{e.experience_id}.png" and png.is_file()
        np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")), crop())  # lossless
        without = store.add(experience())
        assert store.image_path(without) is None
        store.delete(e.experience_id)
        assert not png.exists() and store.image_path(e.experience_id) is None


def test_reopening_the_file_keeps_the_data(backend):
    e = experience()
    with backend.open() as store:
        store.add(e, object_crop=crop())
    with backend.open(location=str(backend.location())) as again:  # SQLite: a str path works as well
        assert len(again) == 1
        assert_same(again.get(e.experience_id), e)
        assert again.image_path(e.experience_id) is not None
        again.add(experience())
    with backend.open() as third:
        assert len(third) == 2
    with backend.raw() as db:
        assert db.execute("SELECT value FROM meta WHERE key = 'schema_version'") == [(backend.version,)]
        (blob,), = db.execute("SELECT text_embedding FROM experiences WHERE experience_id = ?", (e.experience_id,))
    assert blob == np.asarray(e.text_embedding, "<f4").tobytes()  # little-endian float32, nothing pickled


def test_a_shape_profile_round_trips_and_one_not_measured_reads_back_empty(backend):
    measured = experience(part_cue="head", shape_profile=profile(bins=4), created_utc="2024-01-01")
    plain = experience(part_cue="handle", created_utc="2024-01-02")
    bulk = experience(part_cue="bulk", shape_profile=profile(0.18, bins=10), created_utc="2024-01-03")
    assert len(measured.shape_profile) == 9 and len(plain.shape_profile) == 0
    with backend.open("profiles") as store:
        store.add(measured)
        store.add(plain)
        store.add_many([bulk])
        for e in (measured, plain, bulk):
            assert_same(store.get(e.experience_id), e)
        back = store.get(measured.experience_id)
        np.testing.assert_array_equal(back.shape_profile, profile(bins=4))
        assert back.profile is not None and back.profile.bins == 4 and store.get(plain.experience_id).profile is None
        assert [len(e.shape_profile) for e in store.all()] == [9, 0, 21]
        assert [len(e.shape_profile) for e in store.iterate()] == [9, 0, 21]
        with store.reading():
            index = store.embedding_index("text", "fake-text")
            rows = store.fields(index.rowids, ("experience_id", "shape_profile", "elongation"))
            by_id = {values[0]: (rowid, values[1]) for rowid, values in rows.items()}
            assert set(by_id) == {measured.experience_id, plain.experience_id, bulk.experience_id}
            for e in (measured, plain, bulk):
                rowid, vector = by_id[e.experience_id]
                assert isinstance(vector, np.ndarray) and vector.dtype == np.float32
                np.testing.assert_array_equal(vector, e.shape_profile)
                assert_same(store.experience_at(rowid), e)
    with backend.open("profiles", read_only=True) as again:  # persisted
        assert_same(again.get(bulk.experience_id), bulk)
    with backend.raw("profiles") as db:
        stored = dict(db.execute("SELECT experience_id, shape_profile FROM experiences"))
    assert stored[measured.experience_id] == np.asarray(profile(bins=4), "<f4").tobytes()  # little-endian float32
    assert stored[plain.experience_id] == b""  # not measured: an empty blob


def test_fields_refuses_a_column_the_table_does_not_have(backend):
    with backend.fresh() as store, pytest.raises(InputError, match=r"columns: expected some of \[.*'shape_profile'\]"):
        store.fields([1], ("shape",))


def test_a_file_that_is_not_sqlite_is_refused(tmp_path):
    path = tmp_path / "notes.sqlite"
    path.write_text("these are my notes, not a database\n" * 20)
    with pytest.raises(FileFormatError, match=r"expected a SQLite database written by tograsp, got an unreadable"):
        ExperienceStore(path)
    assert path.read_text().startswith("these are my notes")


def _database_of_version(backend, name: str, version: str) -> None:
    with backend.raw(name) as db:
        db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        db.execute("INSERT INTO meta VALUES ('schema_version', ?)", (version,))


def test_another_schema_version_is_refused(backend):
    _database_of_version(backend, "future", "99")
    with pytest.raises(FileFormatError, match=rf"expected schema version {re.escape(backend.expected_version)}, "
                                              r"got version 99\. Use a tograsp version"):
        backend.open("future")


def test_a_refused_database_is_left_unchanged(backend):
    _database_of_version(backend, "future", "99")
    before = backend.tables("future")
    with pytest.raises(FileFormatError):
        backend.open("future")
    assert backend.tables("future") == before == {"meta"}


def test_a_foreign_sqlite_database_is_refused(backend):
    with backend.raw("music") as db:
        db.execute("CREATE TABLE songs (title TEXT)")
        db.execute("INSERT INTO songs VALUES ('Blue in Green')")
    try:
        with pytest.raises(FileFormatError, match="tograsp"):
            backend.open("music").close()
    finally:
        assert backend.tables("music") == {"songs"}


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


def test_any_valid_experience_round_trips_exactly(backend):
    with backend.fresh() as store:  # one store; every example adds an experience of its own ID

        @settings(max_examples=30)
        @given(instruction=_text, cue=_text, reasoning=st.text(max_size=40), elongation=st.floats(1e-3, 1e3),
               vector=st.lists(st.floats(-1e6, 1e6, width=32), min_size=1, max_size=16))
        def round_trip(instruction, cue, reasoning, elongation, vector):
            e = experience(instruction=instruction, part_cue=cue, reasoning=reasoning, elongation=elongation,
                           text_embedding=np.array(vector, np.float32), image_embedding=unit(0.3))
            store.add(e)
            assert_same(store.get(e.experience_id), e)

        round_trip()
        with_nul = experience(instruction="a\x00b", part_cue="\ue000\x00\ue0000", reasoning="\x00")
        store.add(with_nul)  # PostgreSQL text cannot hold U+0000: the store escapes it, reversibly
        assert_same(store.get(with_nul.experience_id), with_nul)


# -- durability: creation, concurrency, kills, permissions, crops written before the row commits

_V1_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE experiences (
    experience_id TEXT PRIMARY KEY, created_utc TEXT NOT NULL, source TEXT NOT NULL, instruction TEXT NOT NULL,
    action TEXT NOT NULL, target_object TEXT NOT NULL, part_cue TEXT NOT NULL,
    part_role TEXT NOT NULL CHECK (part_role IN ('grasp', 'avoid')),
    object_shape TEXT NOT NULL CHECK (object_shape IN ('elongated', 'upright')), elongation REAL NOT NULL,
    reasoning TEXT NOT NULL, text_embedder TEXT NOT NULL, text_embedding BLOB NOT NULL,
    image_embedder TEXT NOT NULL, image_embedding BLOB NOT NULL
);
CREATE INDEX experiences_by_action ON experiences (action);
"""


def _fork_or_spawn():
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def _create_and_add(kind: str, path: str, options: dict, barrier, errors, tag: str) -> None:
    """Child process: wait for the others, then create (or open) the store and add one experience."""
    try:
        barrier.wait(timeout=30)
        with open_store(kind, path, **options) as store:
            store.add(experience(part_cue=f"cue {tag}"), object_crop=crop())
    except BaseException as exc:  # reported to the parent, which fails the test with it
        errors.put(f"{tag}: {type(exc).__name__}: {exc}")
        raise SystemExit(1) from None


def _killed_at(path: str, hook: str, with_crop: bool, kind: str = "sqlite", options: dict | None = None) -> None:
    """Child process: die (no clean-up, like SIGKILL) when the store of ``kind`` reaches ``hook``."""
    import tograsp.memory.store as module

    if kind == "postgres":
        import tograsp.memory.pg_store as module  # type: ignore[no-redef]

    def die(*args, **kwargs):
        os._exit(3)

    if hook == "os.fsync":
        module.os.fsync = die  # type: ignore[assignment]
    else:
        setattr(module, hook, die)
    with open_store(kind, path, **(options or {})) as store:
        store.add(experience(), object_crop=crop() if with_crop else None)
    os._exit(0)


def _run_child(target, *args) -> int:
    process = _fork_or_spawn().Process(target=target, args=args)
    process.start()
    process.join(60)
    assert process.exitcode is not None, "child process hung"
    return process.exitcode


def test_processes_creating_the_same_new_store_at_once_all_succeed(backend):
    ctx = _fork_or_spawn()
    writers, rounds = 3, 10
    for r in range(rounds):
        name = f"race{r}"
        path = backend.location(name)
        barrier, errors = ctx.Barrier(writers), ctx.Queue()
        processes = [ctx.Process(target=_create_and_add, args=(backend.name, path, backend.options(name), barrier,
                                                               errors, f"{r}.{k}"))
                     for k in range(writers)]
        for p in processes:
            p.start()
        for p in processes:
            p.join(60)
        problems = [errors.get(timeout=5) for p in processes if p.exitcode != 0]
        assert not problems, problems
        assert backend.tables(name) == backend.expected_tables
        with backend.raw(name) as db:
            assert db.execute("SELECT value FROM meta") == [(backend.version,)]  # one version row
        with backend.open(name) as store:
            assert len(store) == writers and store.check().ok
            assert all(store.image_path(e.experience_id) is not None for e in store.all())


def test_a_writer_waits_for_another_and_gives_up_with_a_clear_error(backend):
    import threading

    backend.open("busy").close()
    with backend.hold_write_lock("busy") as other:  # another process holds the write lock
        with backend.open("busy", busy_timeout_s=0.2) as store, \
                pytest.raises(InputError, match=r"\(add an experience\): expected a database no other process keeps "
                                                r"locked for more than 0.2 s"):
            store.add(experience())
        with backend.open("busy", busy_timeout_s=10) as store:
            assert backend.busy_timeout_ms(store) == 10000
            threading.Timer(0.3, other.release).start()
            store.add(experience())  # waits for the other writer instead of failing
            assert len(store) == 1
    with pytest.raises(InputError, match="busy_timeout_s: expected a time > 0"):
        backend.open("busy", busy_timeout_s=0)


def test_a_process_killed_while_creating_the_store_leaves_nothing_half_made(backend):
    path = backend.location("killed")
    # died between schema and version row
    assert _run_child(_killed_at, path, "_write_version", False, backend.name, backend.options("killed")) == 3
    if backend.name == "postgres":
        assert backend.tables("killed") == set()  # the server rolled the creating transaction back
    with backend.open("killed") as store:  # the schema was rolled back with the transaction: created afresh
        assert len(store) == 0 and store.check().ok
    assert backend.tables("killed") == backend.expected_tables


@pytest.mark.parametrize("statements", [_V1_SCHEMA, _V1_SCHEMA.split(";")[0]], ids=["all-tables", "meta-only"])
def test_a_creation_interrupted_by_an_older_version_is_finished_on_opening(tmp_path, caplog, statements):
    path = tmp_path / "half.sqlite"
    db = sqlite3.connect(path)
    db.executescript(statements)  # what the old, non-transactional creation left when it was killed
    db.close()
    with pytest.raises(FileFormatError, match="creation was interrupted.*Open it for writing once"):
        ExperienceStore(path, read_only=True)
    taught = experience(part_role="object", part_cue=OBJECT_CUE, shape_profile=profile())
    with caplog.at_level("WARNING", logger="tograsp.memory.store"), ExperienceStore(path) as store:
        store.add(experience(), object_crop=crop())
        store.add(taught)  # the old tables were made again as this version makes them: 'object', shape_profile
        assert len(store) == 2
    assert "finishing a creation that was interrupted" in caplog.text
    with ExperienceStore(path) as again:
        assert len(again) == 2 and again.check().ok
        assert_same(again.get(taught.experience_id), taught)
    assert sqlite3.connect(path).execute("SELECT value FROM meta").fetchall() == [(str(SCHEMA_VERSION),)]


def test_tograsp_tables_with_rows_but_no_version_are_refused_unchanged(backend):
    with backend.open("edited") as store:
        store.add(experience())
    with backend.raw("edited") as db:
        db.execute("DELETE FROM meta")
    with pytest.raises(FileFormatError, match="tograsp's tables with rows but no schema version.*another program"):
        backend.open("edited")
    with backend.raw("edited") as db:
        assert db.execute("SELECT COUNT(*) FROM experiences") == [(1,)]
        assert db.execute("SELECT COUNT(*) FROM meta") == [(0,)]


def test_a_folder_as_the_database_path_is_refused(tmp_path):
    with pytest.raises(InputError, match=r"expected a database file \(or the name of a new one\), got a folder\. "
                                         r"Give a file inside it"):
        ExperienceStore(tmp_path)
    with pytest.raises(InputError, match="got a folder"):
        ExperienceStore(tmp_path, read_only=True)
    (tmp_path / "plain").write_text("x")
    with pytest.raises(InputError, match="expected a path inside a folder, got .*plain, which is a file"):
        ExperienceStore(tmp_path / "plain" / "memory.sqlite")


def _deny_writes(monkeypatch, denied) -> None:
    """Make ``os.access`` answer as for a user who may not write ``denied`` (tests may run as root)."""
    real = os.access

    def access(path, mode, *args, **kwargs):
        if os.path.abspath(path) == os.path.abspath(denied) and mode & os.W_OK:
            return False
        return real(path, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)


def test_a_read_only_file_is_refused_for_writing_and_readable_read_only(backend, monkeypatch):
    with backend.open("shared") as store:
        kept = store.add(experience(), object_crop=crop())
    # SQLite: a file this user may not write; PostgreSQL: a role that may only read the tables
    path, refusal = backend.deny_writes("shared", monkeypatch)
    with pytest.raises(InputError, match=refusal):
        backend.open("shared", location=path)
    with backend.open("shared", location=path, read_only=True) as store:
        assert store.read_only and len(store) == 1 and store.image_path(kept) is not None
        assert store.check().ok
        for write in (lambda: store.add(experience()), lambda: store.delete(kept), store.repair):
            with pytest.raises(InputError, match="expected a store opened for writing.*got one opened read-only"):
                write()
    absent, refusal = backend.missing_read_only()
    with pytest.raises(InputError, match=refusal):
        backend.open("absent", location=str(absent), read_only=True)
    if backend.name == "sqlite":
        with pytest.raises(InputError, match="read_only: expected False for an in-memory store"):
            ExperienceStore(":memory:", read_only=True)


def test_a_read_only_folder_is_refused_with_the_reason(tmp_path, monkeypatch):
    folder = tmp_path / "readonly"
    folder.mkdir()
    with ExperienceStore(folder / "old.sqlite") as store:
        store.add(experience())
    _deny_writes(monkeypatch, folder)
    for name in ("new.sqlite", "old.sqlite"):  # neither created nor written: SQLite needs its journal beside it
        with pytest.raises(InputError, match=r"expected a folder this user can write \(SQLite writes its journal.*"
                                             r"got read-only folder"):
            ExperienceStore(folder / name)
    assert not (folder / "new.sqlite").exists()
    with ExperienceStore(folder / "old.sqlite", read_only=True) as store:
        assert len(store) == 1


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root may write read-only files")
def test_real_read_only_permissions_give_typed_errors(tmp_path):
    folder = tmp_path / "locked"
    folder.mkdir()
    path = folder / "m.sqlite"
    ExperienceStore(path).close()
    path.chmod(0o444)
    try:
        with pytest.raises(InputError, match="read-only file"):
            ExperienceStore(path)
        path.chmod(0o644)
        folder.chmod(0o555)
        with pytest.raises(InputError, match="read-only folder"):
            ExperienceStore(folder / "new.sqlite")
        with ExperienceStore(path, read_only=True) as store:
            assert len(store) == 0
    finally:
        folder.chmod(0o755)
        path.chmod(0o644)


def test_a_failure_while_writing_the_crop_leaves_no_row_and_no_file(backend, monkeypatch):
    with backend.open() as store:
        refusal = backend.fail_crop_writes("memory", monkeypatch)  # a full disk, for the file or the server
        with pytest.raises(InputError, match=refusal):
            store.add(experience(), object_crop=crop())
        monkeypatch.undo()
        backend.allow_crop_writes("memory")
        assert len(store) == 0
        assert backend.crop_leftovers() == []  # no crop, no temporary file
        assert store.check().ok
        with pytest.raises(InputError, match="object_crop: expected a non-empty"):
            store.add(experience(), object_crop=np.zeros((4, 4), np.float64))  # type: ignore[arg-type]
        assert len(store) == 0


def test_a_duplicate_id_does_not_overwrite_the_stored_crop(backend, tmp_path):
    from PIL import Image

    with backend.open("m") as store:
        store.add(experience(experience_id="same"), object_crop=crop())
        with pytest.raises(InputError, match="an ID not yet in the store"):
            store.add(experience(experience_id="same"), object_crop=np.zeros((5, 5, 3), np.uint8))
        np.testing.assert_array_equal(np.asarray(Image.open(store.image_path("same")).convert("RGB")), crop())
        with pytest.raises(InputError, match="to name the crop file, got '../escape'"):
            store.add(experience(experience_id="../escape"), object_crop=crop())
        assert len(store) == 1 and not (tmp_path / "escape.png").exists()


@pytest.mark.parametrize("hook, leftover", [("os.fsync", r"\.[0-9a-f]{32}\.png\.[0-9a-f]{12}\.tmp"),
                                            ("_fsync_folder", r"[0-9a-f]{32}\.png")],
                         ids=["while-writing-the-crop", "after-the-rename-before-the-commit"])
def test_a_process_killed_while_adding_leaves_no_row_and_repair_removes_the_file(tmp_path, hook, leftover):
    import re

    path = tmp_path / "memory.sqlite"
    ExperienceStore(path).close()
    assert _run_child(_killed_at, str(path), hook, True) == 3
    with ExperienceStore(path) as store:
        assert len(store) == 0  # the row never committed
        found = store.check()
        assert not found.ok and len(found.orphan_files) == 1 and re.fullmatch(leftover, found.orphan_files[0])
        assert store.repair() == found
        assert store.check().ok and list((tmp_path / "memory_images").iterdir()) == []


def test_check_reports_and_repair_fixes_missing_damaged_and_orphan_crops(tmp_path, caplog):
    path = tmp_path / "memory.sqlite"
    images = tmp_path / "memory_images"
    with ExperienceStore(path) as store:
        lost, cut, intact = (store.add(experience(part_cue=f"cue {k}"), object_crop=crop()) for k in range(3))
        plain = store.add(experience())
        assert store.check() == StoreCheck(experiences=4, crops=3)
        (images / f"{lost}.png").unlink()
        data = (images / f"{cut}.png").read_bytes()
        (images / f"{cut}.png").write_bytes(data[: len(data) // 2])
        (images / "stray.png").write_bytes(data)
        (images / ".partial.png.abc.tmp").write_bytes(b"half")
        found = store.check()
        assert found == StoreCheck(experiences=4, crops=3, missing_crops=(lost,), damaged_crops=(cut,),
                                   orphan_files=(".partial.png.abc.tmp", "stray.png"))
        assert not found.ok and found.as_dict()["missing_crops"] == [lost]
        assert store.check() == found and (images / "stray.png").exists()  # checking changes nothing
        with caplog.at_level("WARNING", logger="tograsp.memory.store"):
            assert store.repair() == found
        assert "kept without it" in caplog.text and "removed 2 orphan file(s)" in caplog.text
        assert store.check() == StoreCheck(experiences=4, crops=1)
        assert len(store) == 4  # the experiences are kept
        assert store.image_path(lost) is None and store.image_path(cut) is None and store.image_path(plain) is None
        assert store.image_path(intact) is not None
        assert sorted(p.name for p in images.iterdir()) == [f"{intact}.png"]
        assert store.repair().ok  # nothing left to do


def test_a_version_1_store_is_upgraded_and_its_crops_registered(tmp_path):
    path = tmp_path / "old.sqlite"
    good, cut = experience(part_cue="good"), experience(part_cue="cut")
    db = sqlite3.connect(path)
    db.executescript(_V1_SCHEMA)
    db.execute("INSERT INTO meta VALUES ('schema_version', '1')")
    for e in (good, cut):
        db.execute("INSERT INTO experiences VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                   (e.experience_id, e.created_utc, e.source, e.instruction, e.action, e.target_object, e.part_cue,
                    e.part_role, e.object_shape, e.elongation, e.reasoning, e.text_embedder,
                    np.asarray(e.text_embedding, "<f4").tobytes(), e.image_embedder,
                    np.asarray(e.image_embedding, "<f4").tobytes()))
    db.commit()
    db.close()
    images = tmp_path / "old_images"
    images.mkdir()
    from PIL import Image

    Image.fromarray(crop()).save(images / f"{good.experience_id}.png")
    data = (images / f"{good.experience_id}.png").read_bytes()
    (images / f"{cut.experience_id}.png").write_bytes(data[:40])  # truncated by a kill under version 1
    with ExperienceStore(path, read_only=True) as old:  # read as it is
        assert len(old) == 2 and old.image_path(good.experience_id) is not None
        assert old.check().damaged_crops == (cut.experience_id,)
    with ExperienceStore(path) as store:
        assert_same(store.get(good.experience_id), good)
        assert store.image_path(good.experience_id) is not None and store.image_path(cut.experience_id) is None
        assert store.check().orphan_files == (f"{cut.experience_id}.png",)
        store.repair()
        assert store.check() == StoreCheck(experiences=2, crops=1)
    db = sqlite3.connect(path)
    assert db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == (str(SCHEMA_VERSION),)
    db.close()


def _insert_raw(db, e: Experience, rowid: int) -> None:
    db.execute("INSERT INTO experiences (rowid, experience_id, created_utc, source, instruction, action, "
               "target_object, part_cue, part_role, object_shape, elongation, reasoning, text_embedder, "
               "text_embedding, image_embedder, image_embedding) VALUES (" + ", ".join("?" * 16) + ")",
               (rowid, e.experience_id, e.created_utc, e.source, e.instruction, e.action, e.target_object, e.part_cue,
                e.part_role, e.object_shape, e.elongation, e.reasoning, e.text_embedder,
                np.asarray(e.text_embedding, "<f4").tobytes(), e.image_embedder,
                np.asarray(e.image_embedding, "<f4").tobytes()))


def test_a_version_2_store_is_upgraded_to_take_object_only_experiences_keeping_its_rows(tmp_path):
    path = tmp_path / "v2.sqlite"
    old = experience(part_cue="head")
    db = sqlite3.connect(path)
    db.executescript(_V1_SCHEMA + "CREATE TABLE crops (experience_id TEXT PRIMARY KEY, sha256 TEXT NOT NULL, "
                                  "size_bytes INTEGER NOT NULL);")
    db.execute("INSERT INTO meta VALUES ('schema_version', '2')")
    _insert_raw(db, old, 7)
    db.commit()
    with pytest.raises(sqlite3.IntegrityError, match="CHECK constraint failed"):  # what version 2 allows
        _insert_raw(db, experience(part_role="object", part_cue=OBJECT_CUE), 8)
    db.close()
    with ExperienceStore(path, read_only=True) as reader:  # read as it is, not changed
        assert_same(reader.get(old.experience_id), old)
    db = sqlite3.connect(path)
    assert db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == ("2",)
    db.close()
    taught = experience(part_role="object", part_cue=OBJECT_CUE, reasoning="this is the hammer",
                        shape_profile=profile())
    with ExperienceStore(path) as store:
        assert_same(store.get(old.experience_id), old)
        assert len(store.get(old.experience_id).shape_profile) == 0
        store.add(taught)
        assert_same(store.get(taught.experience_id), taught)
        assert store.rowids_of_role("grasp").tolist() == [7]  # the row number the index knows it by is kept
    db = sqlite3.connect(path)
    assert db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == (str(SCHEMA_VERSION),)
    indexes = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'index'")}
    assert {"experiences_by_action", "experiences_by_role"} <= indexes
    db.close()


#: What version 3 made: version 1's tables with 'object' allowed, ``crops``, the index by role (no shape_profile).
_V3_SCHEMA = (_V1_SCHEMA.replace("CHECK (part_role IN ('grasp', 'avoid'))",
                                 "CHECK (part_role IN ('grasp', 'avoid', 'object'))")
              + "CREATE TABLE crops (experience_id TEXT PRIMARY KEY, sha256 TEXT NOT NULL, "
                "size_bytes INTEGER NOT NULL);"
                "CREATE INDEX experiences_by_role ON experiences (part_role);")


def _columns(path) -> list[str]:
    db = sqlite3.connect(path)
    try:
        return [row[1] for row in db.execute("PRAGMA table_info(experiences)")]
    finally:
        db.close()


def test_a_version_3_store_is_upgraded_to_hold_shape_profiles_keeping_its_rows(tmp_path):
    path = tmp_path / "v3.sqlite"
    part, taught = experience(part_cue="head"), experience(part_role="object", part_cue=OBJECT_CUE)
    db = sqlite3.connect(path)
    db.executescript(_V3_SCHEMA)
    db.execute("INSERT INTO meta VALUES ('schema_version', '3')")
    _insert_raw(db, part, 5)
    _insert_raw(db, taught, 9)  # version 3 allows object-only experiences
    db.commit()
    db.close()
    assert "shape_profile" not in _columns(path)
    with ExperienceStore(path, read_only=True) as reader:  # read as it is, every experience without a profile
        assert_same(reader.get(part.experience_id), part)
        assert [len(e.shape_profile) for e in reader.all()] == [0, 0]
        with reader.reading():
            rows = reader.fields([5, 9], ("shape_profile", "experience_id"))
        assert {r: (len(v[0]), v[0].dtype, v[1]) for r, v in rows.items()} == {
            5: (0, np.float32, part.experience_id), 9: (0, np.float32, taught.experience_id)}
        assert_same(reader.experience_at(9), taught)
    db = sqlite3.connect(path)
    assert db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == ("3",)  # not changed
    db.close()
    assert "shape_profile" not in _columns(path)
    measured = experience(part_cue="blade", shape_profile=profile())
    with ExperienceStore(path) as store:
        assert_same(store.get(part.experience_id), part)
        assert_same(store.get(taught.experience_id), taught)
        assert store.rowids_of_role("grasp").tolist() == [5] and store.rowids_of_role("object").tolist() == [9]
        store.add(measured)
        assert_same(store.get(measured.experience_id), measured)
        with store.reading():
            profiles = store.fields(store.embedding_index("text", "fake-text").rowids, ("shape_profile",))
        assert sorted((r, len(v[0])) for r, v in profiles.items()) == [(5, 0), (9, 0), (10, 9)]
    db = sqlite3.connect(path)
    assert db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == (str(SCHEMA_VERSION),)
    assert db.execute("SELECT rowid, shape_profile FROM experiences WHERE rowid < 10 ORDER BY rowid").fetchall() == [
        (5, b""), (9, b"")]
    indexes = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'index'")}
    assert {"experiences_by_action", "experiences_by_role"} <= indexes
    db.close()
    assert _columns(path)[-1] == "shape_profile" and SCHEMA_VERSION == 4
    with ExperienceStore(path, read_only=True) as reader:  # the upgraded file, read-only: the column itself
        assert_same(reader.get(measured.experience_id), measured)


def test_a_version_3_store_with_the_new_column_is_refused_unchanged(tmp_path):
    path = tmp_path / "odd.sqlite"
    with ExperienceStore(path) as store:
        store.add(experience())
    db = sqlite3.connect(path)
    db.execute("UPDATE meta SET value = '3'")  # says version 3, has version 4's columns: another program's doing
    db.commit()
    db.close()
    for read_only in (True, False):
        with pytest.raises(FileFormatError, match="expected a tograsp experience database"):
            ExperienceStore(path, read_only=read_only)
    assert sqlite3.connect(path).execute("SELECT value FROM meta").fetchall() == [("3",)]


def test_an_object_only_experience_is_stored_and_found_by_its_role(backend):
    part = experience()
    taught = experience(part_role="object", part_cue=OBJECT_CUE, target_object="hammer", reasoning="this one")
    with backend.open("m") as store:
        store.add(part, crop())
        store.add(taught, crop())
        assert_same(store.get(taught.experience_id), taught)
        with store.reading():
            rows = store.rowids_of_role("object")
            assert [v[0] for v in store.fields(rows, ("experience_id",)).values()] == [taught.experience_id]
            assert len(store.rowids_of_role("grasp")) == 1 and len(store.rowids_of_role("avoid")) == 0


def test_a_postgres_version_1_store_is_upgraded_by_its_owner_and_read_as_it_is_by_others(pg_backend, monkeypatch):
    old = experience(part_cue="head")
    with pg_backend.open("v1") as store:
        store.add(old)
    with pg_backend.raw("v1") as raw:  # what version 1 made
        raw.execute("ALTER TABLE experiences DROP COLUMN shape_profile")
        raw.execute("ALTER TABLE experiences DROP CONSTRAINT experiences_part_role_check")
        raw.execute("ALTER TABLE experiences ADD CHECK (part_role IN ('grasp', 'avoid'))")
        raw.execute("DROP INDEX experiences_by_role")
        raw.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    reader_url, _ = pg_backend.deny_writes("v1", monkeypatch)
    with open_store("postgres", reader_url, read_only=True, **pg_backend.options("v1")) as reader:
        assert_same(reader.get(old.experience_id), old)
    with pg_backend.raw("v1") as raw:
        assert raw.execute("SELECT value FROM meta WHERE key = 'schema_version'") == [("1",)]
        role = reader_url.split("//")[1].split(":")[0]
        raw.execute(f'GRANT INSERT, DELETE ON ALL TABLES IN SCHEMA public TO "{role}"')
    with pytest.raises(InputError, match=r"expected a role that owns the table experiences, to upgrade the store "
                                         r"from schema version 1, got role .* which does not"):
        open_store("postgres", reader_url, **pg_backend.options("v1"))
    taught = experience(part_role="object", part_cue=OBJECT_CUE, shape_profile=profile())
    with pg_backend.open("v1") as store:
        assert_same(store.get(old.experience_id), old)
        store.add(taught)
        assert_same(store.get(taught.experience_id), taught)
    with pg_backend.raw("v1") as raw:  # through version 2 to the current one, in one transaction
        assert raw.execute("SELECT value FROM meta WHERE key = 'schema_version'") == [(pg_backend.version,)]
        assert pg_backend.version == "3"


def test_a_postgres_version_2_store_gets_shape_profiles_from_its_owner_and_is_read_as_it_is_by_others(
        pg_backend, monkeypatch):
    old, taught = experience(part_cue="head"), experience(part_role="object", part_cue=OBJECT_CUE)
    with pg_backend.open("v2") as store:
        store.add(old)
        store.add(taught)
        with store.reading():
            rows = store.fields(store.embedding_index("text", "fake-text").rowids, ("experience_id",))
        rowids = {values[0]: rowid for rowid, values in rows.items()}  # ID -> row number
    assert len(rowids) == 2
    with pg_backend.raw("v2") as raw:  # what version 2 made
        raw.execute("ALTER TABLE experiences DROP COLUMN shape_profile")
        raw.execute("UPDATE meta SET value = '2' WHERE key = 'schema_version'")
    reader_url, _ = pg_backend.deny_writes("v2", monkeypatch)
    with open_store("postgres", reader_url, read_only=True, **pg_backend.options("v2")) as reader:
        assert_same(reader.get(old.experience_id), old)
        assert [len(e.shape_profile) for e in reader.all()] == [0, 0]
        with reader.reading():
            rows = reader.fields(list(rowids.values()), ("experience_id", "shape_profile"))
        assert {v[0]: (r, len(v[1]), v[1].dtype) for r, v in rows.items()} == {
            i: (r, 0, np.float32) for i, r in rowids.items()}
    with pg_backend.raw("v2") as raw:
        assert raw.execute("SELECT value FROM meta WHERE key = 'schema_version'") == [("2",)]
        role = reader_url.split("//")[1].split(":")[0]
        raw.execute(f'GRANT INSERT, DELETE ON ALL TABLES IN SCHEMA public TO "{role}"')
    with pytest.raises(InputError, match=r"expected a role that owns the table experiences, to upgrade the store "
                                         r"from schema version 2, got role .* which does not"):
        open_store("postgres", reader_url, **pg_backend.options("v2"))
    measured = experience(part_cue="blade", shape_profile=profile())
    with pg_backend.open("v2") as store:
        assert_same(store.get(old.experience_id), old)
        assert_same(store.get(taught.experience_id), taught)
        assert {store.experience_at(r).experience_id: r for r in rowids.values()} == rowids  # row numbers kept
        store.add(measured)
        assert_same(store.get(measured.experience_id), measured)
    with pg_backend.raw("v2") as raw:
        assert raw.execute("SELECT value FROM meta WHERE key = 'schema_version'") == [(pg_backend.version,)]
        assert dict(raw.execute("SELECT experience_id, shape_profile FROM experiences")) == {
            old.experience_id: b"", taught.experience_id: b"",
            measured.experience_id: np.asarray(profile(), "<f4").tobytes()}


# ---------------------------------------------------------------------------------------- bulk adds


def test_add_many_stores_in_batches_with_crops_and_skips_duplicates_when_asked(backend):
    from tograsp.memory.store import BulkAdd

    with backend.open("m") as store:
        made = [experience(part_cue=f"cue {k}", created_utc=f"2024-01-01T00:00:0{k}+00:00") for k in range(7)]
        result = store.add_many([(e, crop() if k % 3 == 0 else None) for k, e in enumerate(made)], batch_size=3)
        assert result == BulkAdd(tuple(e.experience_id for e in made), ())
        assert [e.experience_id for e in store.all()] == list(result.added)
        assert store.check() == StoreCheck(experiences=7, crops=3)
        again = store.add_many(iter([made[0], experience(part_cue="new"), made[0]]), skip_existing=True)
        assert len(again.added) == 1 and again.skipped == (made[0].experience_id, made[0].experience_id)
        assert len(store) == 8
        assert store.add_many([]) == BulkAdd()


def test_add_many_keeps_the_batches_before_a_failing_one_and_nothing_of_it(backend):
    with backend.open("m") as store:
        first = experience(experience_id="first")
        items = [(first, crop()), (experience(), crop()), (experience(), crop()), (experience(experience_id="first"),
                                                                                   crop())]
        with pytest.raises(InputError, match="experience_id: expected an ID not yet in the store, got 'first'"):
            store.add_many(items, batch_size=2)
        assert len(store) == 2 and store.check() == StoreCheck(experiences=2, crops=2)  # the second batch left nothing
        with pytest.raises(InputError, match="add_many item: expected an Experience or an .Experience, crop. pair"):
            store.add_many([(experience(), None, None)])  # type: ignore[list-item]
        with pytest.raises(InputError, match="experience: expected an Experience, got str"):
            store.add_many(["not one"])  # type: ignore[list-item]
        with pytest.raises(InputError, match="batch_size: expected an integer >= 1, got 0"):
            store.add_many([experience()], batch_size=0)
        assert len(store) == 2


def test_iterate_reads_every_experience_oldest_first(backend):
    with backend.fresh() as store:
        store.add_many([experience(created_utc=f"2024-01-0{k}") for k in (3, 1, 2)])
        assert [e.created_utc for e in store.iterate()] == ["2024-01-01", "2024-01-02", "2024-01-03"]
