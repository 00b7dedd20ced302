"""The numbered examples run as a user would run them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mujoco")
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_example_01_writes_overlay_and_table(tmp_path):
    done = subprocess.run([sys.executable, str(EXAMPLES / "01_propose_filter_describe.py"), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "overlay.png").is_file() and (tmp_path / "candidates.json").is_file()
    assert "reachable" in done.stdout


def test_example_02_runs_a_decision(tmp_path):
    done = subprocess.run([sys.executable, str(EXAMPLES / "02_decide_and_execute.py"), "--seed", "1"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "propose" in done.stdout and "candidate" in done.stdout


def test_example_03_explains_the_task_reasoning():
    # seed 1 draws a kettle with a side handle (seed 0 now draws a bail-handle kettle, whose handle arches over the
    # lid: not the radial protrusion this test reads)
    done = subprocess.run([sys.executable, str(EXAMPLES / "03_task_reasoning.py"), "--seed", "1"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "task: pour the kettle; grasp ('handle',)" in done.stdout
    assert "handle-like protrusion" in done.stdout and "ranked:" in done.stdout


def test_example_04_recalls_a_correction():
    pytest.importorskip("sentence_transformers")
    done = subprocess.run([sys.executable, str(EXAMPLES / "04_correct_and_recall.py")], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "stored: grasp the 'wide thick end'" in done.stdout and "geometry gate passed" in done.stdout
    share = int(done.stdout.split("task region on the head: ")[1].split("%")[0])
    assert share > 60


def test_example_05_lets_the_second_camera_decide():
    done = subprocess.run([sys.executable, str(EXAMPLES / "05_two_cameras.py"), "--seed", "6"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "view 1 (angled_optical_frame) offered no grasp" in done.stdout
    assert "decided on view 2 of 2 (angled_far_optical_frame)" in done.stdout and "candidate 1: held" in done.stdout
