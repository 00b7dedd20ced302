"""Bulk export and import: round trips, duplicates skipped, bad lines named by number, nothing half imported.

Every test with a store runs against the SQLite and the PostgreSQL store (the ``backend`` fixture).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from tests.memory.helpers import FakeImage, FakeText, experience, profile, unit
from tests.memory.test_store import assert_same, crop
from tograsp.core.errors import FileFormatError, InputError
from tograsp.memory.retrieval import Recaller, compare_recalls
from tograsp.memory.transfer import (
    EXPERIENCES_FILE,
    experience_from_json,
    experience_to_json,
    export_experiences,
    import_experiences,
)

RGB = np.zeros((8, 8, 3), np.uint8)
MASK = np.ones((8, 8), bool)


def filled(backend, name: str, n: int = 5) -> list:
    """The store ``name`` with ``n`` experiences, the even ones with a crop, every third a profile; returns them."""
    rng = np.random.default_rng(0)
    made = []
    with backend.open(name) as store:
        for k in range(n):
            e = experience(instruction=f"Task {k % 2} — ünïcode\u2028line", part_cue=f"cue {k}",
                           text_embedding=rng.standard_normal(7).astype(np.float32),
                           image_embedding=rng.standard_normal(5).astype(np.float32),
                           elongation=float(rng.uniform(0.5, 5)), created_utc=f"2024-01-0{1 + k % 3}T00:00:00+00:00",
                           shape_profile=profile(0.1 + k / 10) if k % 3 == 0 else np.zeros(0, np.float32))
            store.add(e, object_crop=crop() if k % 2 == 0 else None)
            made.append(e)
    return made


def test_export_then_import_gives_the_same_store(backend, tmp_path):
    made = filled(backend, "a")
    with backend.open("a", read_only=True) as source:
        report = export_experiences(source, tmp_path / "out")
        assert (report.experiences, report.crops, report.missing_crops) == (5, 3, ())
        lines = (tmp_path / "out" / EXPERIENCES_FILE).read_text(encoding="utf-8").splitlines()
        assert len(lines) == 5 and json.loads(lines[0])["crop"].startswith("crops/")
        written = {d["part_cue"]: d.get("shape_profile") for d in map(json.loads, lines)}
        assert written == {"cue 0": profile(0.1).tolist(), "cue 1": None, "cue 2": None,  # left out: not measured
                           "cue 3": profile(0.4).tolist(), "cue 4": None}
        with backend.open("b") as target:
            done = import_experiences(target, tmp_path / "out", batch_size=2)
            assert (done.lines, done.imported, done.skipped_duplicates, done.crops) == (5, 5, 0, 3)
            assert [e.experience_id for e in target.all()] == [e.experience_id for e in source.all()]
            for e in made:
                assert_same(target.get(e.experience_id), e)  # shape_profile included, bit for bit
                if source.image_path(e.experience_id) is None:
                    assert target.image_path(e.experience_id) is None
                else:
                    from PIL import Image

                    np.testing.assert_array_equal(np.asarray(Image.open(target.image_path(e.experience_id))), crop())
            assert target.check().ok
            text, image = FakeText(vectors={"q": unit(1.0)}), FakeImage()
            a = Recaller(source, text, image).recall("q", "hammer", RGB, MASK, "elongated", 4.0)
            b = Recaller(target, text, image).recall("q", "hammer", RGB, MASK, "elongated", 4.0)
            assert compare_recalls(a, b) == ()
            again = import_experiences(target, tmp_path / "out")  # everything is there already
            assert (again.imported, again.skipped_duplicates, again.crops) == (0, 5, 0)
            assert len(target) == 5


def test_an_interrupted_import_is_finished_by_importing_again(backend, tmp_path):
    filled(backend, "a", 6)
    with backend.open("a") as source:
        export_experiences(source, tmp_path / "out")
    with backend.open("b") as target:
        lines = (tmp_path / "out" / EXPERIENCES_FILE).read_text(encoding="utf-8").splitlines(keepends=True)
        (tmp_path / "part").mkdir()
        (tmp_path / "part" / EXPERIENCES_FILE).write_text("".join(lines[:2]) + "\n\n", encoding="utf-8")
        shutil.copytree(tmp_path / "out" / "crops", tmp_path / "part" / "crops")
        first = import_experiences(target, tmp_path / "part")
        assert (first.lines, first.imported) == (2, 2)  # blank lines are not experiences
        rest = import_experiences(target, tmp_path / "out")
        assert (rest.imported, rest.skipped_duplicates) == (4, 2) and len(target) == 6 and target.check().ok


def test_a_line_repeating_an_id_is_skipped(backend, tmp_path):
    e = experience(text_embedding=unit(0.3))
    (tmp_path / "in").mkdir()
    line = json.dumps(experience_to_json(e))
    other = json.dumps({**experience_to_json(e), "part_cue": "changed"})
    (tmp_path / "in" / EXPERIENCES_FILE).write_text(f"{line}\n{other}\n", encoding="utf-8")
    with backend.fresh() as store:
        report = import_experiences(store, tmp_path / "in")
        assert (report.lines, report.imported, report.skipped_duplicates) == (2, 1, 1)
        assert store.get(e.experience_id).part_cue == e.part_cue  # the first line wins


def write_lines(folder, *lines) -> None:
    folder.mkdir(exist_ok=True)
    (folder / EXPERIENCES_FILE).write_text("".join(f"{line}\n" for line in lines), encoding="utf-8")


def good(**changes) -> str:
    return json.dumps({**experience_to_json(experience()), **changes})


@pytest.mark.parametrize(("line", "match"), [
    ("{not json", r"line 2: line: expected one JSON object, got text that is not JSON \(Expecting property name"),
    ("[1, 2]", r"line 2: line: expected a JSON object, got list"),
    (json.dumps({"instruction": "x"}), r"line 2: fields: expected \[.*, got missing \['experience_id'"),
    (good(colour="red"), r"line 2: fields: expected .*got unknown \['colour'\]"),
    (good(part_role="hold"), r"line 2: Experience.part_role: expected 'grasp', 'avoid' or 'object', got 'hold'"),
    (good(instruction=7), r"line 2: instruction: expected a string, got int 7"),
    (good(elongation="4"), r"line 2: elongation: expected a finite number, got str '4'"),
    (good(elongation=-1.0), r"line 2: Experience.elongation: expected a ratio > 0"),
    (good(text_embedding=[]), r"line 2: text_embedding: expected a non-empty list of numbers, got an empty list"),
    (good(text_embedding=[1, "a"]), r"line 2: text_embedding: expected a non-empty list of numbers"),
    (good(image_embedding=[1e39]), r"line 2: image_embedding: expected finite float32 values"),
    (good(shape_profile="wide"), r"line 2: shape_profile: expected a list of numbers, got str 'wide'"),
    (good(shape_profile=[0.2, True, 0.1]), r"line 2: shape_profile: expected a list of numbers, got a list with"),
    (good(shape_profile=[0.2, 0.01]), r"line 2: shape profile vector: expected \[length, B widths, B heights\] "
                                      r"with B >= 1, got 2 values"),
    (good(shape_profile=[0.2, -0.01, 0.03]), r"line 2: ShapeProfile.widths_m, heights_m: expected at least one "
                                             r"slice, none negative"),
    (good(crop="../elsewhere.png"), r"line 2: crop: expected a path inside the folder"),
    (good(crop="/etc/passwd"), r"line 2: crop: expected a path inside the folder"),
    (good(crop="crops/absent.png"), r"line 2: crop: expected an existing PNG file, got no file .*absent.png"),
    (good(crop="crops/not.png"), r"line 2: crop: expected a PNG file, got .*not.png"),
    (good(crop=5), r"line 2: crop: expected a path relative to the folder, or null, got int 5"),
    (good(experience_id="a/b", crop="crops/ok.png"), r"line 2: experience_id: expected letters, digits"),
])
def test_a_bad_line_is_named_by_its_number_and_nothing_is_imported(backend, tmp_path, line, match):
    folder = tmp_path / "in"
    write_lines(folder, good(), line, good())
    (folder / "crops").mkdir()
    (folder / "crops" / "not.png").write_bytes(b"GIF89a not a png")
    from PIL import Image

    Image.fromarray(crop()).save(folder / "crops" / "ok.png")
    with backend.open("m") as store:
        with pytest.raises(FileFormatError, match=r"1 of 3 line\(s\) are not experiences.*nothing was imported.*"
                                                  + match):
            import_experiences(store, folder)
        assert len(store) == 0 and store.check().ok


def test_every_bad_line_is_listed(backend, tmp_path):
    write_lines(tmp_path / "in", *(["{"] * 25), good())
    with backend.fresh() as store, \
            pytest.raises(FileFormatError, match=r"25 of 26 line\(s\).*line 1: .*line 20: .*and 5 more bad line"):
        import_experiences(store, tmp_path / "in")


def test_a_folder_without_an_export_is_refused(backend, tmp_path):
    with backend.fresh() as store:
        with pytest.raises(InputError, match="expected a folder holding experiences.jsonl, got no such folder"):
            import_experiences(store, tmp_path / "absent")
        with pytest.raises(InputError, match="got no experiences.jsonl in it.*tograsp memory export"):
            import_experiences(store, tmp_path)
        (tmp_path / "in").mkdir()
        (tmp_path / "in" / EXPERIENCES_FILE).write_bytes(b'{"a": 1}\n\xff\xfe\n')
        with pytest.raises(FileFormatError, match="line 2: expected UTF-8 text"):
            import_experiences(store, tmp_path / "in")


def test_export_refuses_a_file_or_an_earlier_export_and_leaves_out_a_lost_crop(backend, tmp_path):
    made = filled(backend, "a", 3)
    (tmp_path / "file").write_text("x")
    with backend.open("a") as store:
        with pytest.raises(InputError, match="expected a folder .or the name of a new one., got a file"):
            export_experiences(store, tmp_path / "file")
        backend.lose_crop("a", store, made[0].experience_id)
        report = export_experiences(store, tmp_path / "out")
        assert report.missing_crops == (made[0].experience_id,) and report.crops == 1
        with pytest.raises(InputError, match="expected a folder without experiences.jsonl, got one that holds an "
                                             "export already"):
            export_experiences(store, tmp_path / "out")
        assert not list((tmp_path / "out").glob(".*.tmp"))
    with backend.fresh() as empty:
        assert export_experiences(empty, tmp_path / "empty").experiences == 0
        assert (tmp_path / "empty" / EXPERIENCES_FILE).read_text() == ""


def test_json_of_an_experience_round_trips_bit_for_bit():
    e = experience(text_embedding=np.array([0.1, 1 / 3, -2.5e-38, 3.4e38], np.float32), elongation=1.1,
                   shape_profile=np.array([1 / 3, 0.1, 1e-7, 0.0, 2.5e-38], np.float32))
    data = experience_to_json(e, "crops/x.png")
    assert data["shape_profile"] == [float(v) for v in e.shape_profile]
    back, crop_path = experience_from_json(json.loads(json.dumps(data)))
    assert_same(back, e)
    assert crop_path == "crops/x.png"
    plain = experience()
    assert "shape_profile" not in experience_to_json(plain)  # not measured: the line an older tograsp reads
    assert_same(experience_from_json(json.loads(json.dumps(experience_to_json(plain))))[0], plain)
    assert len(experience_from_json({**experience_to_json(plain), "shape_profile": []})[0].shape_profile) == 0


def test_an_export_by_an_older_tograsp_without_profiles_imports_with_empty_ones(backend, tmp_path):
    old = experience(part_cue="head", text_embedding=unit(0.4))
    line = {"experience_id": old.experience_id, "created_utc": old.created_utc, "source": old.source,
            "instruction": old.instruction, "action": old.action, "target_object": old.target_object,
            "part_cue": old.part_cue, "part_role": old.part_role, "object_shape": old.object_shape,
            "elongation": old.elongation, "reasoning": old.reasoning, "text_embedder": old.text_embedder,
            "image_embedder": old.image_embedder, "text_embedding": old.text_embedding.tolist(),
            "image_embedding": old.image_embedding.tolist(), "crop": None}  # every key the previous version wrote
    measured = experience(part_cue="blade", shape_profile=profile())
    write_lines(tmp_path / "in", json.dumps(line), json.dumps(experience_to_json(measured)))
    with backend.fresh() as store:
        report = import_experiences(store, tmp_path / "in")
        assert (report.lines, report.imported) == (2, 2)
        back = store.get(old.experience_id)
        assert_same(back, old)
        assert back.shape_profile.dtype == np.float32 and back.shape_profile.shape == (0,) and back.profile is None
        assert_same(store.get(measured.experience_id), measured)
        np.testing.assert_array_equal(store.get(measured.experience_id).shape_profile, profile())


def test_a_crop_linked_from_outside_the_folder_is_refused(backend, tmp_path):
    from PIL import Image

    Image.fromarray(crop()).save(tmp_path / "outside.png")
    folder = tmp_path / "in"
    write_lines(folder, good(crop="crops/link.png"))
    (folder / "crops").mkdir()
    (folder / "crops" / "link.png").symlink_to(tmp_path / "outside.png")
    with backend.fresh() as store:
        with pytest.raises(FileFormatError, match="expected a path inside the folder"):
            import_experiences(store, folder)
