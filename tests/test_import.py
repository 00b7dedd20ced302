"""Importing tograsp is light and has no side effects."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("torch", "mujoco", "open3d", "transformers", "cv2", "sklearn")


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return done.stdout


def test_import_loads_no_heavy_module():
    code = (
        "import sys, json, os\n"
        "before = dict(os.environ)\n"
        "import tograsp, tograsp.core, tograsp.io, tograsp.backends, tograsp.cli, tograsp.diagnostics\n"
        f"print(json.dumps({{'heavy': [m for m in {HEAVY!r} if m in sys.modules], "
        "'env_changed': sorted(set(os.environ.items()) ^ set(before.items()))}))\n"
    )
    result = json.loads(_run(code))
    assert result["heavy"] == []
    assert result["env_changed"] == []


def test_import_configures_no_logging_handlers():
    code = "import logging, tograsp\n"
    code += "print(len(logging.getLogger().handlers), len(logging.getLogger('tograsp').handlers))"
    assert _run(code).split() == ["0", "0"]
