"""Simulated tabletop world (MuJoCo): part-labelled objects, RGB-D rendering, physical grasp execution.

Importing :mod:`tograsp.sim` is light; MuJoCo is imported when a world, renderer
or file loader is first used (``pip install 'tograsp[sim]'``). ``MUJOCO_GL``
defaults to ``egl`` with OSMesa as the fallback, and ``OPENBLAS_NUM_THREADS`` to 1.

Main entry points: :class:`SimWorld` (``from_seed``, ``render``, ``execute``),
:func:`generate_object`, :func:`load_object_file`, :class:`TrialOutcome`,
:func:`render_scene_to_dir` and :func:`run_sim_benchmark`.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "GeomSpec": "objects", "PartSpec": "objects", "ObjectSpec": "objects", "generate_object": "objects",
    "object_families": "objects", "FAMILIES": "objects",
    "CameraConfig": "camera", "default_cameras": "camera",
    "DepthNoiseConfig": "noise", "apply_depth_noise": "noise",
    "GripperSimConfig": "gripper",
    "TrialOutcome": "outcome", "GRIPPER_LINKS": "outcome",
    "TableConfig": "world", "SceneConfig": "world", "WorldConfig": "world", "RenderResult": "world",
    "SimWorld": "world", "scene_objects": "world",
    "ExecutionConfig": "execution", "execute_grasp": "execution", "check_grasp_pose": "execution",
    "load_object_file": "assets", "load_part_map": "assets",
    "SimCommandConfig": "commands", "render_scene_to_dir": "commands", "run_sim_benchmark": "commands",
    "random_grasp": "commands",
    "gl_backend": "_backend", "load_mujoco": "_backend",
    "SimRobot": "robot",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'tograsp.sim' has no attribute {name!r}")
    return getattr(importlib.import_module(f"tograsp.sim.{module}"), name)


def __dir__() -> list[str]:
    return __all__
