"""benchmarks/run.sh reproduces every committed result and says what it was measured with."""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "run.sh"


def test_every_committed_result_has_its_command_in_the_script():
    named = set(re.findall(r"^\s*run (\w+) ", SCRIPT.read_text(), flags=re.MULTILINE))
    committed = {path.stem for path in (ROOT / "docs" / "results").glob("*.json")}
    assert committed <= named, f"docs/results files without a command in benchmarks/run.sh: {committed - named}"


def test_a_subset_runs_and_writes_its_provenance(tmp_path):
    env = {**os.environ, "ONLY": "sentences"}
    subprocess.run(["bash", str(SCRIPT), str(tmp_path)], check=True, cwd=ROOT, env=env, capture_output=True,
                   timeout=300)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["PROVENANCE.json", "sentences.json"]
    result = json.loads((tmp_path / "sentences.json").read_text())
    assert "config" in result or "overall" in result
    provenance = json.loads((tmp_path / "PROVENANCE.json").read_text())
    assert re.fullmatch(r"[0-9a-f]{40}|unknown", provenance["commit"])
    assert provenance["packages"]["numpy"] and provenance["machine"]["python"]
    assert provenance["commands"] == ["sentences: tograsp bench sentences --split all --json"]
