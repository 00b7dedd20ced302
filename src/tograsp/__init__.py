"""tograsp: task-oriented 6-DoF grasp selection from one RGB-D view.

Importing the package loads numpy and scipy only; heavier backends (torch,
MuJoCo, Open3D, model weights) are imported when a backend that needs them is
first used.
"""

from tograsp.core import (
    Candidates,
    Decision,
    Descriptor,
    GraspSet,
    Observation,
    SceneGroundTruth,
    TaskSpec,
    ToGraspError,
)

__version__ = "0.1.0"

__all__ = [
    "Candidates",
    "Decision",
    "Descriptor",
    "GraspSet",
    "Observation",
    "SceneGroundTruth",
    "TaskSpec",
    "ToGraspError",
    "__version__",
]
