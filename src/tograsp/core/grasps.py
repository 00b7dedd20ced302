"""Batches of 6-DoF parallel-jaw grasps and the library's grasp frame.

The grasp frame (stated once; I/O converts to other conventions)
----------------------------------------------------------------
* x axis: **approach**, from the palm towards the fingertips.
* y axis: **closing**, the line along which the two jaws move towards each other.
* z axis: ``x cross y`` (right-handed); the fingers' thickness lies along it.
* origin: the **fingertip centre**, midway between the tips of the two open
  fingers. The object is held between the fingers, behind the origin.
* ``width_m``: jaw opening in metres at the grasp.
* ``depth_m``: insertion depth in metres, the distance along the approach from the
  grasp point on the object's surface (graspnetAPI's translation) to the origin.
* ``height_m``: finger thickness along z in metres (graspnetAPI's "height").

This is graspnetAPI's rotation (approach = ``R[:, 0]``, closing = ``R[:, 1]``), with
the origin moved from the surface grasp point ``t`` to the fingertips
``t + depth * approach``; see :mod:`tograsp.io.conventions` for conversions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tograsp.core._arrays import frozen, set_field
from tograsp.core.errors import InputError, describe
from tograsp.core.geometry import check_array, check_finite, check_transform, check_transforms

__all__ = ["APPROACH_AXIS", "CLOSING_AXIS", "GraspSet"]

#: Column of a grasp rotation that holds the approach direction.
APPROACH_AXIS = 0
#: Column of a grasp rotation that holds the closing direction.
CLOSING_AXIS = 1


def _per_grasp(value: ArrayLike, name: str, n: int, *, nonnegative: bool) -> NDArray[np.float64]:
    array = check_finite(value, name, (None,))
    if len(array) != n:
        raise InputError(describe(name, f"{n} entries (one per pose)", f"{len(array)} entries"))
    if nonnegative and np.any(array < 0):
        raise InputError(describe(name, "values >= 0 (metres)", f"min {float(array.min()):g}"))
    return frozen(array)


@dataclass(frozen=True, eq=False)
class GraspSet:
    """A batch of N parallel-jaw grasps in one frame (see the module docstring).

    Attributes
    ----------
    poses : numpy.ndarray, shape (N, 4, 4)
        ``T_frame_from_grasp`` for each grasp, in the library's grasp frame.
    widths_m : numpy.ndarray, shape (N,)
        Jaw opening at the grasp in metres.
    depths_m : numpy.ndarray, shape (N,)
        Insertion depth in metres (surface grasp point to fingertip centre).
    scores : numpy.ndarray, shape (N,)
        Proposal quality, higher is better; its scale is the proposer's.
    heights_m : numpy.ndarray, shape (N,)
        Finger thickness in metres (default 0.02, graspnetAPI's value).
    object_ids : numpy.ndarray of int64, shape (N,)
        The object each grasp belongs to; -1 when unknown.
    frame : str
        Name of the frame the poses are expressed in.
    """

    poses: NDArray[np.float64]
    widths_m: NDArray[np.float64]
    depths_m: NDArray[np.float64] | None = None
    scores: NDArray[np.float64] | None = None
    heights_m: NDArray[np.float64] | None = None
    object_ids: NDArray[np.int64] | None = None
    frame: str = "camera_optical_frame"

    def __post_init__(self) -> None:
        poses = check_transforms(self.poses, "poses")
        n = len(poses)
        set_field(self, "poses", frozen(poses))
        set_field(self, "widths_m", _per_grasp(self.widths_m, "widths_m", n, nonnegative=True))
        defaults = {"depths_m": 0.0, "scores": 0.0, "heights_m": 0.02}
        for name, default in defaults.items():
            value = getattr(self, name)
            value = np.full(n, default) if value is None else value
            set_field(self, name, _per_grasp(value, name, n, nonnegative=name != "scores"))
        ids = np.full(n, -1) if self.object_ids is None else self.object_ids
        ids = check_array(ids, "object_ids", (n,), np.float64)
        if not np.all(ids == np.round(ids)):
            raise InputError(describe("object_ids", "integers", ids[:5].tolist()))
        set_field(self, "object_ids", frozen(ids.astype(np.int64)))

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @classmethod
    def empty(cls, frame: str = "camera_optical_frame") -> GraspSet:
        """A set with no grasps in ``frame``."""
        return cls(np.zeros((0, 4, 4)), np.zeros(0), frame=frame)

    @property
    def centers(self) -> NDArray[np.float64]:
        """(N, 3) fingertip centres in metres, in ``frame``."""
        return self.poses[:, :3, 3].copy()

    @property
    def approach(self) -> NDArray[np.float64]:
        """(N, 3) unit approach directions, in ``frame``."""
        return self.poses[:, :3, APPROACH_AXIS].copy()

    @property
    def closing(self) -> NDArray[np.float64]:
        """(N, 3) unit closing directions, in ``frame``."""
        return self.poses[:, :3, CLOSING_AXIS].copy()

    @property
    def surface_points(self) -> NDArray[np.float64]:
        """(N, 3) grasp points on the object's surface: ``centre - depth * approach``."""
        return self.centers - self.depths_m[:, None] * self.approach

    def subset(self, indices: Sequence[int] | NDArray[np.integer] | NDArray[np.bool_]) -> GraspSet:
        """A new set with the grasps at ``indices`` (integer indices or a bool mask), in that order."""
        index = np.asarray(indices)
        if index.dtype != np.bool_:
            index = index.astype(np.int64)
        return GraspSet(self.poses[index], self.widths_m[index], self.depths_m[index], self.scores[index],
                        self.heights_m[index], self.object_ids[index], self.frame)

    def transformed(self, T_new_from_frame: ArrayLike, new_frame: str) -> GraspSet:
        """Express the grasps in another frame: ``T_new_from_grasp = T_new_from_frame @ pose``."""
        transform = check_transform(T_new_from_frame, "T_new_from_frame")
        return GraspSet(transform @ self.poses, self.widths_m, self.depths_m, self.scores,
                        self.heights_m, self.object_ids, new_frame)

    def sorted_by_score(self) -> GraspSet:
        """A new set ordered by descending score (stable for ties)."""
        return self.subset(np.argsort(-self.scores, kind="stable"))

    def pregrasp_poses(self, retreat_m: float) -> NDArray[np.float64]:
        """(N, 4, 4) poses moved back by ``retreat_m`` metres along each approach."""
        if not np.isfinite(retreat_m) or retreat_m < 0:
            raise InputError(describe("retreat_m", "a distance >= 0 in metres", retreat_m))
        poses = self.poses.copy()
        poses[:, :3, 3] -= retreat_m * self.poses[:, :3, APPROACH_AXIS]
        return poses

    @staticmethod
    def concatenate(sets: Sequence[GraspSet]) -> GraspSet:
        """Join several sets of the same frame into one."""
        if not sets:
            raise InputError(describe("sets", "at least one GraspSet", "an empty sequence"))
        frames = {s.frame for s in sets}
        if len(frames) != 1:
            raise InputError(describe("sets", "grasp sets in one frame", sorted(frames),
                                      "Transform them to a common frame with GraspSet.transformed first."))
        return GraspSet(
            np.concatenate([s.poses for s in sets]), np.concatenate([s.widths_m for s in sets]),
            np.concatenate([s.depths_m for s in sets]), np.concatenate([s.scores for s in sets]),
            np.concatenate([s.heights_m for s in sets]), np.concatenate([s.object_ids for s in sets]),
            sets[0].frame,
        )
