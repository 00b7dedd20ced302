"""Stage-kind registries and third-party backends through entry points."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from tograsp.backends import STAGE_KINDS, build_registries, registry
from tograsp.core.errors import BackendNotFoundError


def test_every_stage_kind_has_a_registry():
    built = build_registries(load_entry_points=False)
    assert set(built) == set(STAGE_KINDS)
    assert registry("grasp_proposer").kind == "grasp_proposer"
    with pytest.raises(BackendNotFoundError, match="stage kind"):
        registry("teleporter")


def _plugin(tmp_path, entry_points: str) -> None:
    dist = tmp_path / "tograsp_plugin_demo-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: tograsp-plugin-demo\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(entry_points)
    (tmp_path / "tograsp_plugin_demo.py").write_text("def make():\n    return 'plugged in'\n")


def test_entry_point_backend_is_registered_and_bad_ones_skipped(tmp_path):
    _plugin(tmp_path, textwrap.dedent("""
        [tograsp.backends]
        grasp_proposer.demo = tograsp_plugin_demo:make
        nonsense = tograsp_plugin_demo:make
        teleporter.fast = tograsp_plugin_demo:make
    """))
    code = textwrap.dedent(f"""
        import json, sys
        sys.path.insert(0, {str(tmp_path)!r})
        from tograsp.backends import build_registries
        regs = build_registries()
        reg = regs["grasp_proposer"]
        print(json.dumps({{"names": reg.names(), "made": reg.create("demo"), "origin": reg.entry("demo").origin}}))
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    result = json.loads(done.stdout)
    assert "demo" in result["names"]
    assert result["made"] == "plugged in"
    assert "tograsp-plugin-demo" in result["origin"]
    assert "nonsense" in done.stderr and "teleporter.fast" in done.stderr


def test_every_available_builtin_backend_loads():
    built = build_registries(load_entry_points=False)
    loaded = []
    for kind, reg in built.items():
        for name in reg.names():
            entry = reg.entry(name)
            if entry.availability().available:
                assert callable(reg.load(name)), (kind, name)
                loaded.append(f"{kind}.{name}")
            else:
                assert entry.install_hint(), (kind, name)
    assert {"grasp_proposer.antipodal", "object_segmenter.tabletop"} <= set(loaded)
