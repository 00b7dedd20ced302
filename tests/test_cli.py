"""The command line: doctor, errors, exit codes."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest

from tograsp.backends import STAGE_KINDS
from tograsp.cli import main
from tograsp.diagnostics import vlm_endpoint_status


def test_doctor_json_lists_every_stage_kind(capsys):
    assert main(["doctor", "--json", "--no-render-check"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["backends"]) == set(STAGE_KINDS)
    for kind, info in report["backends"].items():
        assert info["description"], kind
        for row in info["backends"]:
            assert isinstance(row["available"], bool)
    assert report["extras"]["dev"]["available"] is True
    assert report["rendering"] == {"skipped": "--no-render-check"}


def test_doctor_never_prints_the_key(monkeypatch, capsys):
    monkeypatch.setenv("TOGRASP_VLM_API_KEY", "sk-secret-value-123")
    monkeypatch.setenv("TOGRASP_VLM_MODEL", "qwen2.5-vl")
    monkeypatch.setenv("TOGRASP_VLM_BASE_URL", "http://127.0.0.1:9/v1")
    for args in (["doctor", "--json", "--no-render-check"], ["doctor", "--no-render-check"]):
        assert main(args) == 0
        out = capsys.readouterr().out
        assert "sk-secret-value-123" not in out
        assert "qwen2.5-vl" in out
    status = vlm_endpoint_status({"OPENAI_API_KEY": "k", "TOGRASP_VLM_MODEL": "m"})
    assert status["configured"] and status["api_key"] == "set" and status["base_url"] is None
    assert not vlm_endpoint_status({})["configured"]


def test_doctor_render_check_runs(capsys):
    pytest.importorskip("mujoco")
    assert main(["doctor", "--json"]) == 0
    rendering = json.loads(capsys.readouterr().out)["rendering"]
    assert set(rendering) >= {"egl", "osmesa", "usable"}
    assert rendering["usable"] in ("egl", "osmesa"), rendering


def test_console_entry_and_module_run():
    done = subprocess.run([sys.executable, "-m", "tograsp", "doctor", "--json", "--no-render-check"],
                          capture_output=True, text=True, check=True)
    assert json.loads(done.stdout)["tograsp"]
    bad = subprocess.run([sys.executable, "-m", "tograsp", "nosuchcommand"], capture_output=True, text=True)
    assert bad.returncode == 2 and "invalid choice" in bad.stderr


def test_demo_then_select_on_its_scene_file(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from tograsp.core.decision_record import read_jsonl
    from tograsp.core.geometry import check_transform

    demo_dir, select_dir = tmp_path / "demo", tmp_path / "select"
    assert main(["demo", "--task", "hammer_nail", "--out", str(demo_dir), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["decision_source"] in ("rule", "fallback:best-score")  # the full system by default
    assert {"parts.png", "overlay.png", "selection.json", "decisions.jsonl"} <= set(summary["files"])
    code = main(["select", str(demo_dir / "scene.npz"), "Use the hammer to hit the nail.", "--out", str(select_dir),
                 "--group", "A", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert code == (0 if result["ranked_grasps"] else 1)
    assert result["decision"]["source"] == "geometric:best-score"
    written = json.loads((select_dir / "selection.json").read_text())
    assert [g["candidate_id"] for g in written["ranked_grasps"]] == result["decision"]["ranked_ids"]
    for grasp in written["ranked_grasps"]:
        check_transform(grasp["T_base_from_grasp"], "grasp")
        check_transform(grasp["T_base_from_pregrasp"], "pregrasp")
    (record,) = list(read_jsonl(select_dir / "decisions.jsonl"))
    assert record.instruction == "Use the hammer to hit the nail."
    assert (select_dir / "config.resolved.json").is_file() and (select_dir / "overlay.png").is_file()
    # the run keeps the scene it read, so the folder alone can be corrected or replayed
    assert "scene.npz" in result["files"]
    assert (select_dir / "scene.npz").read_bytes() == (demo_dir / "scene.npz").read_bytes()
    assert main(["select", str(demo_dir / "scene.npz"), "Use the hammer to hit the nail.", "--out", str(demo_dir),
                 "--json"]) in (0, 1)  # into the folder of the scene it reads: nothing copied over itself
    assert "scene.npz" not in json.loads(capsys.readouterr().out)["files"]


def test_select_reports_a_bad_scene_file(tmp_path, capsys):
    bad = tmp_path / "scene.npz"
    bad.write_bytes(b"not a zip")
    assert main(["select", str(bad), "pick up the box", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "FileFormatError" in err and "save_scene" in err  # says what was expected


def test_memory_commands_store_and_find_a_correction(tmp_path, capsys):
    pytest.importorskip("mujoco")
    run, db = tmp_path / "run", str(tmp_path / "memory.db")
    assert main(["demo", "--task", "sweep_with_hammer_head", "--seed", "100", "--out", str(run), "--json"]) == 0
    capsys.readouterr()
    base = ["memory", "--db", db, "--json"]
    assert main([*base, "add", "--from", str(run), "--part", "1", "--reason", "the head sweeps",
                 "--text-embedder", "hashing"]) == 0
    added = json.loads(capsys.readouterr().out)
    assert added["reasoning"] == "the head sweeps" and added["text_embedder"].startswith("hashing")
    assert main([*base, "list"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["experience_id"] == added["experience_id"]
    assert main([*base, "show", added["experience_id"]]) == 0
    assert json.loads(capsys.readouterr().out)["image"].endswith(".png")
    assert main([*base, "search", "sweep the hammer", "--text-embedder", "hashing"]) == 0
    (hit,) = json.loads(capsys.readouterr().out)
    assert hit["experience_id"] == added["experience_id"] and 0 < hit["similarity"] <= 1
    assert main([*base, "add", "--from", str(run), "--part", "99", "--reason", "x",
                 "--text-embedder", "hashing"]) == 2  # not a candidate ID: a typed error
    assert main([*base, "delete", added["experience_id"]]) == 0
    assert main([*base, "list"]) == 0 and json.loads(capsys.readouterr().out.splitlines()[-1]) == []


def test_memory_add_object_stores_what_the_object_is(tmp_path, capsys):
    pytest.importorskip("mujoco")
    run, db = tmp_path / "run", str(tmp_path / "memory.db")
    assert main(["demo", "--task", "hammer_nail", "--seed", "1", "--out", str(run), "--json"]) == 0
    capsys.readouterr()
    base = ["memory", "--db", db, "--json"]
    assert main([*base, "add", "--from", str(run), "--object", "1", "--reason", "this is the hammer",
                 "--text-embedder", "hashing"]) == 0
    added = json.loads(capsys.readouterr().out)
    assert (added["part_role"], added["part_cue"], added["target_object"]) == ("object", "whole object", "hammer")
    assert main([*base, "add", "--from", str(run), "--object", "1", "--name", "mallet", "--reason", "or a mallet",
                 "--text-embedder", "hashing"]) == 0
    assert json.loads(capsys.readouterr().out)["target_object"] == "mallet"
    assert main([*base, "add", "--from", str(run), "--object", "7", "--reason", "x",
                 "--text-embedder", "hashing"]) == 2  # not an object candidate: a typed error
    assert "candidate_id: expected one of [1], got 7" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a part or an object, not both
        main([*base, "add", "--from", str(run), "--object", "1", "--part", "1", "--reason", "x"])
    assert main([*base, "list"]) == 0
    assert [row["part_role"] for row in json.loads(capsys.readouterr().out)] == ["object", "object"]
    assert added["image_embedder"].startswith("colour-shape")  # the default image embedder
    assert main([*base, "add", "--from", str(run), "--object", "1", "--reason", "x", "--text-embedder", "hashing",
                 "--image-embedder", "no-such-embedder"]) == 2  # a typed error naming the registered ones
    assert "colour-shape" in capsys.readouterr().err


def test_memory_add_and_select_take_another_image_embedder(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from tograsp.backends import registry
    from tograsp.core.decision_record import read_jsonl

    if not registry("image_embedder").entry("efficientnet-lite0").availability().available:
        pytest.skip("tograsp[efficientnet] is not installed")
    scene, db = tmp_path / "scene", str(tmp_path / "memory.db")
    assert main(["sim", "render", "--seed", "7", "--task", "kettle", "--clutter", "--camera", "angled",
                 "--out", str(scene)]) == 0
    instruction, first = "Pour water from the kettle.", tmp_path / "first"
    assert main(["select", str(scene / "scene.npz"), instruction, "--out", str(first)]) in (0, 1)
    capsys.readouterr()
    for candidate, name in ((1, "kettle"), (2, "cup")):  # objects.png of this scene: the kettle, then a cup
        assert main(["memory", "--db", db, "--json", "add", "--from", str(first), "--object", str(candidate),
                     "--name", name, "--reason", f"this is the {name}", "--text-embedder", "hashing",
                     "--image-embedder", "efficientnet-lite0"]) == 0
        assert json.loads(capsys.readouterr().out)["image_embedder"].startswith("efficientnet-lite0")

    def objects_stage(embedder):
        out = tmp_path / embedder
        assert main(["select", str(scene / "scene.npz"), instruction, "--out", str(out), "--memory", db,
                     "--text-embedder", "hashing", "--image-embedder", embedder]) in (0, 1)
        (record,) = read_jsonl(out / "decisions.jsonl")
        return record.stage("objects")

    taught = objects_stage("efficientnet-lite0")
    assert taught.backend.endswith("experience:efficientnet-lite0-axis") and taught.output["recognised_by"]
    assert taught.output["target_id"] == 1
    other = objects_stage("colour-shape")  # the store holds no experience of this embedder
    assert "no stored experience shows a kettle (image embedder colour-shape" in other.output["recognition"]
    assert other.output["recognised_by"] is None

def test_select_with_a_second_scene_decides_on_it_when_the_first_offers_no_grasp(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from tograsp.io.scene import save_scene
    from tograsp.sim.world import SceneConfig, SimWorld

    with SimWorld.from_seed(6, "kettle", scene=SceneConfig(family="kettle", split="tune")) as world:
        for camera in ("angled", "angled_far"):  # the kettle's handle faces away from the first camera
            rendered = world.render(camera)
            save_scene(tmp_path / f"{camera}.npz", rendered.observation, rendered.ground_truth)
    first, second = str(tmp_path / "angled.npz"), str(tmp_path / "angled_far.npz")
    instruction = "Pour water from the kettle."
    assert main(["select", first, instruction, "--out", str(tmp_path / "one"), "--json"]) == 1  # no grasp
    alone = json.loads(capsys.readouterr().out)
    assert alone["ranked_grasps"] == [] and alone["notes"] == []
    assert main(["select", first, instruction, "--also-scene", second, "--out", str(tmp_path / "two"), "--json"]) == 0
    both = json.loads(capsys.readouterr().out)
    assert both["ranked_grasps"] and both["notes"][-1] == "decided on view 2 of 2 (angled_far_optical_frame)"
    assert main(["select", first, instruction, "--also-scene", str(tmp_path / "missing.npz"),
                 "--out", str(tmp_path / "three")]) == 2  # a scene that is not there: a typed error


def test_the_readme_toml_example_is_a_valid_pipeline_config():
    import re
    import tomllib
    from pathlib import Path

    from tograsp.core.config import config_from_mapping
    from tograsp.pipeline import PipelineConfig

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    (block,) = re.findall(r"```toml\n(.*?)```", readme, flags=re.DOTALL)
    config = config_from_mapping(PipelineConfig, tomllib.loads(block))
    assert config.proposer == "contact_graspnet"
    assert config.backend_config("grasp_proposer", "contact_graspnet") == {"device": "cpu"}


def test_memory_check_reports_and_repairs_a_lost_crop(tmp_path, capsys):
    pytest.importorskip("mujoco")
    run, db = tmp_path / "run", tmp_path / "memory.db"
    assert main(["demo", "--task", "hammer_nail", "--seed", "1", "--out", str(run), "--json"]) == 0
    capsys.readouterr()
    base = ["memory", "--db", str(db), "--json"]
    assert main([*base, "add", "--from", str(run), "--part", "1", "--reason", "test", "--text-embedder",
                 "hashing"]) == 0
    capsys.readouterr()
    assert main([*base, "check"]) == 0
    assert json.loads(capsys.readouterr().out)["missing_crops"] == []
    crops = [p for p in tmp_path.rglob("*.png") if p.parent != run]
    assert crops, "the store keeps the object crop as a file"
    crops[0].unlink()
    assert main([*base, "check"]) == 1
    assert len(json.loads(capsys.readouterr().out)["missing_crops"]) == 1
    assert main([*base, "check", "--repair"]) == 0
    capsys.readouterr()
    assert main([*base, "check"]) == 0


def test_memory_export_and_import_round_trip_through_the_command_line(tmp_path, capsys):
    import numpy as np

    from tests.memory.helpers import experience
    from tograsp.memory.store import ExperienceStore

    source, target, folder = tmp_path / "a.db", tmp_path / "b.db", tmp_path / "export"
    made = [experience(part_cue=f"cue {k}", created_utc=f"2024-01-0{k + 1}") for k in range(3)]
    with ExperienceStore(source) as store:
        store.add(made[0], object_crop=np.full((4, 6, 3), 200, np.uint8))
        store.add_many(made[1:])
    assert main(["memory", "export", "--db", str(source), "--out", str(folder), "--json"]) == 0
    exported = json.loads(capsys.readouterr().out)
    assert (exported["experiences"], exported["crops"]) == (3, 1)
    assert main(["memory", "import", "--db", str(target), str(folder)]) == 0  # --db after the subcommand
    assert capsys.readouterr().out.startswith("imported 3 of 3 experience(s) (1 crop(s))")
    assert main(["memory", "--db", str(target), "--json", "import", str(folder)]) == 0  # or before it
    assert json.loads(capsys.readouterr().out)["skipped_duplicates"] == 3
    with ExperienceStore(target, read_only=True) as store:
        assert [e.experience_id for e in store.all()] == [e.experience_id for e in made]
        assert store.image_path(made[0].experience_id) is not None and store.check().ok
    assert main(["memory", "export", "--db", str(tmp_path / "absent.db"), "--out", str(tmp_path / "x")]) == 2
    assert "expected an existing database file" in capsys.readouterr().err and not (tmp_path / "absent.db").exists()
    (folder / "experiences.jsonl").write_text("{}\n", encoding="utf-8")
    assert main(["memory", "import", "--db", str(target), str(folder)]) == 2
    assert "FileFormatError" in capsys.readouterr().err


def test_bench_memory_scale_reports_each_size(capsys):
    assert main(["bench", "memory-scale", "--sizes", "30,60", "--queries", "4", "--linear-max", "30", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    small, large = result["sizes"]
    assert (small["experiences"], large["experiences"]) == (30, 60)
    assert small["identical_to_linear_scan"] is True and large["linear_scan_ms"] is None
    assert main(["bench", "memory-scale", "--sizes", "30", "--queries", "2"]) == 0
    assert "recall median" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["bench", "memory-scale", "--sizes", "ten"])


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bench_on_a_terminal_shows_its_progress_and_stays_quiet_otherwise():
    import logging

    from tograsp.cli import bench_progress, build_parser

    parser = build_parser()
    text = parser.parse_args(["bench", "protocol", "--trials", "1"])
    assert bench_progress(text, io.StringIO()) is None  # a pipe or a file: quiet
    assert bench_progress(parser.parse_args(["bench", "protocol", "--json"]), _Terminal()) is None
    assert bench_progress(parser.parse_args(["-v", "bench", "protocol"]), _Terminal()) is None  # -v shows them anyway
    assert bench_progress(parser.parse_args(["doctor"]), _Terminal()) is None
    terminal = _Terminal()
    handler = bench_progress(text, terminal)
    bench_logger = logging.getLogger("tograsp.bench")
    try:
        assert handler is not None
        logging.getLogger("tograsp.bench.protocol").info("pour_kettle group D seed %d: held True", 1000)
        assert "tograsp bench: pour_kettle group D seed 1000: held True" in terminal.getvalue()
    finally:
        bench_logger.removeHandler(handler)
        bench_logger.propagate = True
        bench_logger.setLevel(logging.NOTSET)
