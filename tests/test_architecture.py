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
    return _imports_in(path.read_text(), str(path))


def _imports_in(source: str, filename: str = "<source>") -> set[str]:
    """The tograsp packages and top-level modules that ``source`` imports (absolute imports)."""
    tree = ast.parse(source, filename=filename)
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


#: top-level module -> the tograsp packages and modules it may import. Only pipeline.py composes the stages;
#: outputs, replay and the memory glue (corrections, hitl_web) sit on top of its results; cli may use anything.
TOP_LEVEL = {
    "__init__": {"core"},
    "__main__": {"cli"},
    "backends": {"core"},
    "diagnostics": {"core", "backends", "reasoning", "perception"},  # perception.learned: model folders
    "pipeline": {"core", "backends", "perception", "grasping", "reasoning", "execution", "memory"},
    "outputs": {"core", "grasping", "perception", "pipeline"},
    "replay": {"core", "io", "pipeline", "outputs", "reasoning", "memory"},
    "corrections": {"core", "io", "memory", "outputs", "perception"},  # perception: an object correction measures it
    "hitl_web": {"core", "memory", "outputs", "corrections"},
}
#: Modules that combine the stages; no stage package imports them.
COMBINING = {"pipeline", "outputs", "replay", "corrections", "hitl_web", "cli"}


def _violations(module: str, source: str) -> set[str]:
    """The tograsp imports of a top-level module that the layering does not allow."""
    return _imports_in(source) - TOP_LEVEL[module]


def test_every_top_level_module_is_in_the_layering_table():
    modules = {p.stem for p in SRC.glob("*.py")}
    assert modules - {"cli"} == set(TOP_LEVEL), "add the new top-level module to TOP_LEVEL with its allowed imports"


@pytest.mark.parametrize("module", sorted(TOP_LEVEL))
def test_top_level_modules_import_only_what_their_layer_allows(module):
    assert _violations(module, (SRC / f"{module}.py").read_text()) == set()


def test_the_layering_check_catches_outputs_importing_the_simulator():
    source = (SRC / "outputs.py").read_text()
    assert _violations("outputs", source + "\nfrom tograsp.sim.world import SimWorld\n") == {"sim"}
    assert _violations("outputs", source + "\n    import tograsp.bench.tasks\n".strip()) == {"bench"}


def test_no_package_imports_the_modules_that_combine_stages():
    for path in SRC.rglob("*.py"):
        if path.parent == SRC:
            continue
        package = path.relative_to(SRC).parts[0]
        imported = _tograsp_imports(path)
        allowed = COMBINING & {"pipeline", "outputs"} if package == "bench" else set()
        assert (imported & COMBINING) <= allowed, f"{path.relative_to(SRC)} imports {sorted(imported & COMBINING)}"
