"""Records, frames and geometry, errors, configuration and the backend registry.

Every stage imports :mod:`tograsp.core` and nothing of the other stages.
"""

from tograsp.core.errors import (
    BackendNotFoundError,
    BackendUnavailableError,
    ConfigError,
    ExecutionError,
    FileFormatError,
    InputError,
    ModelReplyError,
    ToGraspError,
    WorkspaceError,
)
from tograsp.core.grasps import APPROACH_AXIS, CLOSING_AXIS, GraspSet
from tograsp.core.observation import CameraIntrinsics, Observation
from tograsp.core.records import Candidates, Decision, Descriptor, SceneGroundTruth, TaskSpec

__all__ = [
    "APPROACH_AXIS",
    "CLOSING_AXIS",
    "BackendNotFoundError",
    "BackendUnavailableError",
    "CameraIntrinsics",
    "Candidates",
    "ConfigError",
    "Decision",
    "Descriptor",
    "ExecutionError",
    "FileFormatError",
    "GraspSet",
    "InputError",
    "ModelReplyError",
    "Observation",
    "SceneGroundTruth",
    "TaskSpec",
    "ToGraspError",
    "WorkspaceError",
]
