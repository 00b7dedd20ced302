"""What only the PostgreSQL store does: a fleet of writer processes, other processes' writes reaching recall,
crops in the database, the server's errors, ``--db postgresql://``.

The store's shared behaviour is tested on both stores by the rest of tests/memory (the ``backend``
fixture); these tests need the session's PostgreSQL server (tests/memory/conftest.py).
"""

from __future__ import annotations

import json
import multiprocessing
import socket
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.memory.helpers import FakeImage, FakeText, experience, unit
from tests.memory.test_index import assert_same_index
from tests.memory.test_store import assert_same, crop
from tograsp.core.errors import BackendUnavailableError, FileFormatError, InputError
from tograsp.memory.retrieval import Recaller

RGB = np.zeros((8, 8, 3), np.uint8)
MASK = np.ones((8, 8), bool)
SWEEP = "Sweep the hammer across the table"


def _context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def _pg(url: str, **kwargs):
    from tograsp.memory.pg_store import PostgresExperienceStore

    return PostgresExperienceStore(url, **kwargs)


def _run(target, *args, timeout: float = 120) -> None:
    """Run ``target(*args, errors)`` in a child process; fail with the child's error."""
    ctx = _context()
    errors = ctx.Queue()
    process = ctx.Process(target=_reporting, args=(target, args, errors))
    process.start()
    process.join(timeout)
    assert process.exitcode is not None, "child process hung"
    assert process.exitcode == 0, errors.get(timeout=5) if not errors.empty() else process.exitcode


def _reporting(target, args, errors) -> None:
    try:
        target(*args)
    except BaseException as exc:  # reported to the parent
        errors.put(f"{type(exc).__name__}: {exc}")
        raise SystemExit(1) from None


# ---------------------------------------------------------------------------------------- a fleet of writers


def _plan(n: int) -> list[tuple[list[int], bool]]:
    """A writer's steps: (numbers of the experiences, with crops) - single adds, every 3rd with a crop, and
    add_many batches of 3."""
    steps, i = [], 0
    while i < n:
        if i % 5 == 4:
            steps.append((list(range(i, min(i + 3, n))), False))
            i += 3
        else:
            steps.append(([i], i % 3 == 0))
            i += 1
    return steps


def _writer(url: str, cache: str, tag: str, n: int, barrier, errors, delete_every: int = 0) -> None:
    """Child process: after the others are ready, add ``n`` experiences (:func:`_plan`), deleting every
    ``delete_every``-th one right after adding it."""
    try:
        barrier.wait(timeout=60)
        with _pg(url, crop_cache=cache, busy_timeout_s=60) as store:
            for numbers, with_crop in _plan(n):
                made = [experience(experience_id=f"{tag}-{i}", instruction=f"task {i % 4}",
                                   text_embedding=unit((i % 10) / 10)) for i in numbers]
                if len(made) == 1:
                    store.add(made[0], object_crop=crop() if with_crop else None)
                else:
                    assert len(store.add_many(made, batch_size=2).added) == len(made)
                for i in numbers:
                    if delete_every and i % delete_every == delete_every - 1:
                        assert store.delete(f"{tag}-{i}")
    except BaseException as exc:
        errors.put(f"{tag}: {type(exc).__name__}: {exc}")
        raise SystemExit(1) from None


def _start_writers(url: str, cache: str, writers: int, n: int, delete_every: int = 0):
    ctx = _context()
    barrier, errors = ctx.Barrier(writers), ctx.Queue()
    processes = [ctx.Process(target=_writer, args=(url, cache, f"w{k}", n, barrier, errors, delete_every))
                 for k in range(writers)]
    for p in processes:
        p.start()
    return processes, errors


def _join(processes, errors) -> None:
    for p in processes:
        p.join(180)
    assert all(p.exitcode is not None for p in processes), "a writer hung"
    problems = [errors.get(timeout=5) for p in processes if p.exitcode != 0]
    assert not problems, problems


def test_four_concurrent_writer_processes_store_every_experience_exactly_once(pg_backend, tmp_path):
    url, n = pg_backend.location("fleet"), 100
    with pg_backend.open("fleet") as reader:  # created before; a reader follows the writers meanwhile
        texts = reader.embedding_index("text", "fake-text")
        processes, errors = _start_writers(url, str(tmp_path / "writers"), 4, n)
        seen = []
        while any(p.is_alive() for p in processes):
            seen.append(len(reader.embedding_index("text", "fake-text")))
        _join(processes, errors)
        assert seen == sorted(seen)  # rows only arrive
        ids = [e.experience_id for e in reader.all()]
        expected = {f"w{k}-{i}" for k in range(4) for i in range(n)}
        assert len(ids) == len(set(ids)) == 4 * n and set(ids) == expected  # nothing lost, nothing twice
        with pg_backend.raw("fleet") as db:
            assert db.execute("SELECT count(*), count(DISTINCT rowid), count(DISTINCT experience_id) "
                              "FROM experiences") == [(4 * n, 4 * n, 4 * n)]
        crops = 4 * sum(with_crop for _, with_crop in _plan(n))
        assert reader.check().ok and reader.check().crops == crops > 0
        assert reader.embedding_index("text", "fake-text") is texts and len(texts) == 4 * n  # followed, not rebuilt
        with pg_backend.open("fleet") as fresh:
            assert_same_index(texts, fresh.embedding_index("text", "fake-text"))


def test_an_index_followed_through_concurrent_adds_and_deletes_equals_a_fresh_one(pg_backend, tmp_path):
    url, n = pg_backend.location("churn"), 30
    with pg_backend.open("churn") as reader:
        reader.add(experience(experience_id="before"))
        texts, images = reader.embedding_index("text", "fake-text"), reader.embedding_index("image", "fake-image")
        recaller = Recaller(reader, FakeText(), FakeImage())
        processes, errors = _start_writers(url, str(tmp_path / "writers"), 4, n, delete_every=3)
        while any(p.is_alive() for p in processes):
            recaller.recall(SWEEP, "hammer", RGB, MASK, "elongated", 4.0)  # never reads a row that is gone
            reader.add(experience(part_cue="the reader's own"))  # its own writes interleaved with the fleet's
        _join(processes, errors)
        with pg_backend.open("churn") as fresh:
            assert_same_index(reader.embedding_index("text", "fake-text"), fresh.embedding_index("text", "fake-text"))
            assert_same_index(reader.embedding_index("image", "fake-image"),
                              fresh.embedding_index("image", "fake-image"))
            assert len(reader) == len(fresh) == len(texts) == len(images)
        left = {e.experience_id for e in reader.all() if e.experience_id.startswith("w")}
        assert left == {f"w{k}-{i}" for k in range(4) for i in range(n) if i % 3 != 2}


# ---------------------------------------------------------------------------------------- other processes


def _add_one(url: str, cache: str, experience_id: str, similarity: float) -> None:
    with _pg(url, crop_cache=cache) as store:
        store.add(experience(experience_id=experience_id, text_embedding=unit(similarity),
                             image_embedding=unit(similarity), part_cue=f"from {experience_id}"),
                  object_crop=crop())


def _delete_one(url: str, cache: str, experience_id: str) -> None:
    with _pg(url, crop_cache=cache) as store:
        assert store.delete(experience_id)


def test_another_processes_add_is_seen_by_the_first_processes_next_recall(pg_backend, tmp_path):
    url, cache = pg_backend.location("shared"), str(tmp_path / "other")
    with pg_backend.open("shared") as store:
        recaller = Recaller(store, FakeText(), FakeImage())
        assert recaller.recall(SWEEP, "hammer", RGB, MASK, "elongated", 4.0).level == "none"
        texts = store.embedding_index("text", "fake-text")
        assert store.pending_changes() == 0 and not store.wait_for_change(0.05)
        _run(_add_one, url, cache, "theirs", 0.95)
        assert store.wait_for_change(10)  # NOTIFY: woken by the other process's commit
        assert store.pending_changes() == 1 and store.pending_changes() == 0
        r = recaller.recall(SWEEP, "hammer", RGB, MASK, "elongated", 4.0)
        assert r.level == "instance" and r.experience.experience_id == "theirs"
        assert store.embedding_index("text", "fake-text") is texts and len(texts) == 1
        np.testing.assert_array_equal(np.asarray(__import__("PIL.Image").Image.open(store.image_path("theirs"))),
                                      crop())  # its crop came through the database
        store.add(experience(experience_id="ours", text_embedding=unit(0.9), image_embedding=unit(0.9)))
        _run(_delete_one, url, cache, "theirs")
        r = recaller.recall(SWEEP, "hammer", RGB, MASK, "elongated", 4.0)  # without waiting for the notification
        assert r.level == "instance" and r.experience.experience_id == "ours" and len(r.candidates) == 1
        assert len(texts) == 1


def test_a_read_transaction_sees_one_state_while_others_write(pg_backend, tmp_path):
    url = pg_backend.location("snap")
    with pg_backend.open("snap") as store:
        store.add(experience())
        with store.reading():
            index = store.embedding_index("text", "fake-text")
            _run(_add_one, url, str(tmp_path / "other"), "during", 0.5)
            assert len(store) == 1 and len(index) == 1 and len(store.all()) == 1  # the snapshot
            assert len(list(store.iterate())) == 1
            with pytest.raises(InputError, match="no read transaction of this store open.*Finish reading"):
                store.add(experience())
        assert len(store) == 2 and len(store.embedding_index("text", "fake-text")) == 2


def test_two_processes_creating_the_store_at_once_both_succeed(pg_backend):
    ctx = _context()
    for r in range(5):
        name = f"create{r}"
        url = pg_backend.location(name)
        barrier, errors = ctx.Barrier(2), ctx.Queue()
        from tests.memory.test_store import _create_and_add

        processes = [ctx.Process(target=_create_and_add, args=("postgres", url, pg_backend.options(name), barrier,
                                                               errors, f"{r}.{k}")) for k in range(2)]
        for p in processes:
            p.start()
        for p in processes:
            p.join(60)
        problems = [errors.get(timeout=5) for p in processes if p.exitcode != 0]
        assert not problems, problems
        with pg_backend.raw(name) as db:
            assert db.execute("SELECT key, value FROM meta") == [("schema_version", pg_backend.version)]
            assert db.execute("SELECT count(*) FROM experiences") == [(2,)]
        assert pg_backend.tables(name) == pg_backend.expected_tables


def _add_batches_and_die(url: str, cache: str) -> None:
    """Child process: add two batches, dying (like SIGKILL) after the second one's rows, before its commit."""
    import os

    from tograsp.memory.pg_store import PostgresExperienceStore

    real, calls = PostgresExperienceStore._notify, []

    def notify(self, payload):
        calls.append(payload)
        if len(calls) == 2:
            os._exit(3)
        real(self, payload)

    PostgresExperienceStore._notify = notify  # type: ignore[method-assign]
    with _pg(url, crop_cache=cache) as store:
        store.add_many([(experience(experience_id=f"e{k}"), crop()) for k in range(4)], batch_size=2)
    os._exit(0)


def test_a_process_killed_before_its_commit_leaves_nothing_of_the_batch(pg_backend, tmp_path):
    url = pg_backend.location("killed")
    pg_backend.open("killed").close()
    ctx = _context()
    process = ctx.Process(target=_add_batches_and_die, args=(url, str(tmp_path / "c")))
    process.start()
    process.join(60)
    assert process.exitcode == 3
    with pg_backend.open("killed") as store:
        assert sorted(e.experience_id for e in store.all()) == ["e0", "e1"]  # the first batch, whole
        assert store.check() == store.check().__class__(experiences=2, crops=2)
        assert store.read_crop("e0") is not None and store.read_crop("e2") is None
    assert pg_backend.crop_leftovers("killed") == []


# ---------------------------------------------------------------------------------------- crops in the database


def test_crops_live_in_the_database_and_any_cache_serves_them(pg_backend, tmp_path, caplog):
    import shutil

    e = experience()
    with pg_backend.open() as store:
        store.add(e, object_crop=crop())
        first = store.image_path(e.experience_id)
        data = first.read_bytes()
        shutil.rmtree(store.images_dir)  # the cache is not the store
        assert store.image_path(e.experience_id) == first and first.read_bytes() == data
        first.write_bytes(b"changed on disk")  # a cache file that differs is written again
        assert store.image_path(e.experience_id).read_bytes() == data
    with pg_backend.open(crop_cache=str(tmp_path / "another robot")) as elsewhere:
        assert elsewhere.read_crop(e.experience_id) == data
        assert elsewhere.image_path(e.experience_id).parent == tmp_path / "another robot"
    with pg_backend.raw() as db:
        ((stored, size),) = db.execute("SELECT png, size_bytes FROM crops")
        assert stored == data and size == len(data)
        db.execute("UPDATE crops SET png = ?", (data[:-10],))  # damaged by something other than tograsp
    with pg_backend.open() as store:
        found = store.check()
        assert not found.ok and found.damaged_crops == (e.experience_id,) and found.missing_crops == ()
        with caplog.at_level("WARNING", logger="tograsp.memory.pg_store"):
            assert store.read_crop(e.experience_id) is None and store.image_path(e.experience_id) is None
        assert "is damaged" in caplog.text
        assert store.repair() == found
        assert store.check().ok and store.check().crops == 0 and len(store) == 1  # the experience is kept


def test_the_default_crop_cache_is_a_folder_per_store_under_the_user_cache(pg_backend, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    with _pg(pg_backend.location("a")) as a, _pg(pg_backend.location("b")) as b:
        assert a.images_dir.parent == b.images_dir.parent == tmp_path / "xdg" / "tograsp" / "postgres"
        assert a.images_dir != b.images_dir


# ---------------------------------------------------------------------------------------- errors


def _closed_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(("url", "match"), [
    ("postgresql://", r"got no database name\. Name the database after the host"),
    ("postgresql://someone@localhost", r"got no database name"),
    ("postgresql://someone@localhost:port/db", r"expected a port number 1-65535 after the host, got 'port'"),
    ("postgresql://someone@localhost:99999/db", r"expected a port number 1-65535"),
    ("postgresql://someone@localhost/db?colour=blue",
     r"expected a URL postgresql://.*got a URL libpq cannot read \(invalid URI query parameter: \"colour\"\)\."),
    ("postgresql://someone@local%zzhost/db", r"expected a URL postgresql://"),
])
def test_a_bad_url_is_refused_before_connecting(url, match):
    pytest.importorskip("psycopg")
    with pytest.raises(InputError, match=match):
        _pg(url)


def test_a_url_that_is_not_postgresql_is_refused_naming_both_stores():
    from tograsp.backends import experience_store_backend, open_experience_store

    pytest.importorskip("psycopg")
    with pytest.raises(InputError, match=r"PostgreSQL store URL: expected a URL postgresql://\[user\[:password\]@\]"
                                         r"host\[:port\]/dbname, got 'memory.db'\. A SQLite store is a file path"):
        _pg("memory.db")
    with pytest.raises(InputError, match=r"expected a SQLite file path or a postgresql://user@host/dbname URL, got "
                                         r"a mysql:// URL"):
        open_experience_store("mysql://someone@host/db")
    assert experience_store_backend("postgresql://u@h/db") == experience_store_backend("POSTGRES://u@h/d") == \
        "postgres"
    assert experience_store_backend("memory.db") == experience_store_backend(":memory:") == "sqlite"


def test_the_correction_page_refuses_a_postgresql_url_instead_of_making_a_file(tmp_path, capsys, monkeypatch):
    from tograsp.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["memory", "--db", "postgresql://someone@localhost/db", "serve", "--from", str(tmp_path)]) == 2
    assert "memory serve --db: expected a SQLite file, got a PostgreSQL URL" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_no_server_says_how_to_check_it():
    pytest.importorskip("psycopg")
    port = _closed_port()
    with pytest.raises(InputError, match=rf"expected a PostgreSQL server answering at 127\.0\.0\.1 port {port}, got "
                                         rf"no connection \(.*\)\. Start the server .*pg_isready -h 127\.0\.0\.1 "
                                         rf"-p {port}"):
        _pg(f"postgresql://someone:secret@127.0.0.1:{port}/db", connect_timeout_s=2)


def test_a_refused_login_and_a_missing_database_name_the_fix_and_never_the_password(pg_cluster):
    url = pg_cluster.url("postgres", password="not-the-password")
    with pytest.raises(InputError, match=r"expected a login the server accepts for role 'tograsp', got a refusal "
                                         r"\(.*password authentication failed.*\)\. Check the user and password") as e:
        _pg(url)
    assert "not-the-password" not in str(e.value) and "***" in str(e.value)
    with pytest.raises(InputError, match=r"expected an existing database 'no_such_db', got none on the server.*"
                                         r"Create it \(createdb -h 127\.0\.0\.1 -p \d+ -U tograsp no_such_db\)"):
        _pg(pg_cluster.url("no_such_db"))


def test_a_missing_driver_names_the_extra(monkeypatch):
    from tograsp.backends import build_registries, open_experience_store, reset_registries

    monkeypatch.setitem(sys.modules, "psycopg", None)
    with pytest.raises(BackendUnavailableError, match=r"pip install 'tograsp\[postgres\]'"):
        _pg("postgresql://someone@localhost/db")
    with pytest.raises(BackendUnavailableError, match=r"experience_store backend 'postgres'.*missing \['psycopg'\].*"
                                                      r"pip install 'tograsp\[postgres\]'"):
        build_registries(load_entry_points=False)["experience_store"].load("postgres")
    reset_registries()
    try:
        with pytest.raises(BackendUnavailableError, match=r"tograsp\[postgres\]"):
            open_experience_store("postgresql://someone@localhost/db")
    finally:
        reset_registries()


def test_a_database_not_in_utf8_and_a_missing_schema_are_refused(pg_backend, pg_cluster):
    with pg_cluster.connect() as admin:
        admin.execute("CREATE DATABASE t_ascii TEMPLATE template0 ENCODING 'SQL_ASCII' LC_COLLATE 'C' LC_CTYPE 'C'")
    try:
        with pytest.raises(InputError, match=r"expected a database in the UTF8 encoding, got encoding SQL_ASCII"):
            _pg(pg_cluster.url("t_ascii"))
    finally:
        pg_cluster.drop_database("t_ascii")
    url = pg_backend.location("schemas")
    with pytest.raises(InputError, match=r"expected a search_path naming an existing schema, got 'fleet'"):
        _pg(url + "?options=-csearch_path%3Dfleet")


def test_a_store_in_a_schema_of_its_own_shares_the_database(pg_backend, tmp_path):
    with pg_backend.raw("shared_db") as db:
        db.execute("CREATE TABLE songs (title TEXT)")  # another program's table
        db.execute("CREATE SCHEMA fleet")
    with pytest.raises(FileFormatError, match=r"got a schema with tables \['songs'\].*a schema, "
                                              r"options=-csearch_path=..."):
        pg_backend.open("shared_db")
    url = pg_backend.location("shared_db") + "?options=-csearch_path%3Dfleet"
    with _pg(url, crop_cache=str(tmp_path / "c")) as store:
        assert store.schema == "fleet"
        e = store.add(experience())
        assert store.channel.startswith("tograsp_")
    with _pg(url, crop_cache=str(tmp_path / "c"), read_only=True) as store:
        assert [x.experience_id for x in store.all()] == [e]
    with pg_backend.raw("shared_db") as db:
        assert {r[0] for r in db.execute("SELECT tablename FROM pg_tables WHERE schemaname = 'fleet'")} == \
            pg_backend.expected_tables
        assert db.execute("SELECT count(*) FROM songs") == [(0,)]


def test_a_role_that_may_not_create_tables_is_told_what_to_grant(pg_backend, pg_cluster):
    url = pg_backend.location("locked")
    role = f"c_{pg_backend._databases['locked']}"
    with pg_cluster.connect() as admin:
        admin.execute(f"CREATE ROLE \"{role}\" LOGIN PASSWORD 'pw'")
    pg_backend._roles.append(role)
    with pytest.raises(InputError, match=rf"expected a role that may create tables in schema public, got role "
                                         rf"'{role}' without that privilege\. Have the owner grant it \(GRANT CREATE "
                                         rf"ON SCHEMA public TO {role}\)"):
        _pg(pg_cluster.url(pg_backend._databases["locked"], role, "pw"))
    assert pg_backend.tables("locked") == set()
    del url


def test_a_robot_role_with_the_documented_grants_reads_and_writes(pg_backend, pg_cluster, tmp_path):
    pg_backend.open("granted").close()  # created by its owner
    database = pg_backend._databases["granted"]
    role = f"w_{database}"
    with pg_cluster.connect() as admin:
        admin.execute(f"CREATE ROLE \"{role}\" LOGIN PASSWORD 'pw'")
    pg_backend._roles.append(role)
    with pg_backend.raw("granted") as db:  # docs/postgres.md: what a robot's role needs
        db.execute(f'GRANT USAGE ON SCHEMA public TO "{role}"')
        db.execute(f'GRANT SELECT, INSERT, DELETE ON meta, experiences, crops, deletions TO "{role}"')
    with _pg(pg_cluster.url(database, role, "pw"), crop_cache=str(tmp_path / "c")) as store:
        kept = store.add(experience(), object_crop=crop())
        gone = store.add_many([experience(), experience()]).added[0]
        assert store.delete(gone) and store.repair().ok and len(store) == 2
        assert store.embedding_index("text", "fake-text").rowids.size == 2 and store.read_crop(kept)


def test_a_lost_connection_and_a_closed_store_give_typed_errors(pg_backend):
    store = pg_backend.open("dropped")
    kept = store.add(experience())
    with pg_backend.raw("dropped") as db:  # the server ends the store's session (a restart, a network cut)
        db.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = current_database() "
                   "AND application_name = 'tograsp'")
    with pytest.raises(InputError, match=r"\(add an experience\): expected a connection to the server that stays "
                                         r"open, got an error \(.*\)\. Check the server and the network"):
        store.add(experience())
    with pytest.raises(InputError, match=r"expected an open store, got one closed .*Open it again"):
        store.add(experience())
    with pytest.raises(InputError, match=r"\(read an experience\): expected a connection to the server"):
        store.get(kept)
    store.close()
    with pg_backend.open("dropped") as again:  # nothing was lost
        assert [e.experience_id for e in again.all()] == [kept]


def test_the_url_is_shown_without_its_password(pg_backend):
    with pg_backend.open() as store:
        assert pg_backend.cluster.password not in store.url + repr(store)
        assert store.url.startswith("postgresql://tograsp:***@127.0.0.1:")


# ---------------------------------------------------------------------------------------- text, and --db


@given(st.text())
def test_text_escaping_round_trips_and_leaves_ordinary_text_alone(text):
    from tograsp.memory.pg_store import _decode_text, _encode_text

    encoded = _encode_text(text)
    assert "\x00" not in encoded and _decode_text(encoded) == text
    if "\x00" not in text and "\ue000" not in text:
        assert encoded == text


def test_memory_commands_take_a_postgresql_url(pg_backend, tmp_path, capsys, monkeypatch):
    from tograsp.backends import registry
    from tograsp.cli import main

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert "postgres" in registry("experience_store").names()
    made = [experience(part_cue=f"cue {k}", created_utc=f"2024-01-0{k + 1}") for k in range(3)]
    with pg_backend.open("source") as store:
        store.add(made[0], object_crop=crop())
        store.add_many(made[1:])
    source, target, folder = pg_backend.location("source"), pg_backend.location("target"), tmp_path / "export"
    assert main(["memory", "export", "--db", source, "--out", str(folder), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["crops"] == 1
    assert main(["memory", "import", "--db", target, str(folder)]) == 0
    assert capsys.readouterr().out.startswith("imported 3 of 3 experience(s) (1 crop(s)) into postgresql://")
    assert main(["memory", "--db", target, "--json", "list"]) == 0
    assert [row["experience_id"] for row in json.loads(capsys.readouterr().out)] == [e.experience_id for e in made]
    assert main(["memory", "--db", target, "--json", "show", made[0].experience_id]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["image"].startswith(str(tmp_path / "xdg" / "tograsp" / "postgres"))
    assert main(["memory", "--db", target, "--json", "check"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    assert main(["memory", "--db", target, "--json", "delete", made[1].experience_id]) == 0
    capsys.readouterr()
    with pg_backend.open("target") as store:
        assert [e.experience_id for e in store.all()] == [made[0].experience_id, made[2].experience_id]
        assert_same(store.get(made[2].experience_id), made[2])
    wrong = pg_backend.cluster.url("target", password="wrong-password")
    assert main(["memory", "--db", wrong, "list"]) == 2
    err = capsys.readouterr().err
    assert "password authentication failed" in err and "wrong-password" not in err
