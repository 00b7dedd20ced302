"""The command line: doctor, errors, exit codes."""

from __future__ import annotations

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


def test_select_reports_a_bad_scene_file(tmp_path, caplog):
    bad = tmp_path / "scene.npz"
    bad.write_bytes(b"not a zip")
    assert main(["select", str(bad), "pick up the box", "--out", str(tmp_path / "o")]) == 2
    assert "FileFormatError" in caplog.text and "save_scene" in caplog.text  # says what was expected
