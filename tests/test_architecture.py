"""The layering rules of DESIGN.md, checked on the source: stages import core, not each other."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "tograsp"

#: package -> tograsp packages it may import besides itself and core
ALLOWED = {
    "core": set(),
    "io": set(),
    "perception": set(),
    "grasping": {"io"},  # graspnetAPI / Contact-GraspNet conversions live at the I/O boundary
    "execution": set(),
    "reasoning": set(),
    "memory": set(),
    "sim": {"io"},  # scene files
}


def _tograsp_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "tograsp" and len(parts) > 1:
                found.add(parts[1])
    return found


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_stage_imports_only_core_and_allowed(package):
    for path in (SRC / package).rglob("*.py"):
        imported = _tograsp_imports(path) - {package, "core"}
        assert imported <= ALLOWED[package], f"{path.relative_to(SRC)} imports tograsp.{sorted(imported)}"


def test_nothing_imports_the_cli_and_only_bench_reads_the_task_table():
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        if path.name != "__main__.py":
            assert "cli" not in _tograsp_imports(path), path
        if path.parent.name != "bench" and path.name != "cli.py":
            assert "bench.tasks" not in text and "from tograsp.bench" not in text, path
