"""Grasp convention conversions at the I/O boundary: graspnetAPI and Contact-GraspNet.

The library's grasp frame (see :mod:`tograsp.core.grasps`): x = approach, y =
closing, z = x cross y, origin at the fingertip centre, ``depth_m`` = insertion
depth with ``surface_point = centre - depth_m * approach``.

graspnetAPI 17-column layout
----------------------------
One row per grasp, ``[score, width, height, depth, R (9, row-major), t (3), object_id]``
with approach ``R[:, 0]``, closing ``R[:, 1]`` and ``t`` the grasp point on the
object's surface; the jaws close on ``t + depth * R[:, 0]``. Hence the library
pose has rotation ``R`` and origin ``t + depth * R[:, 0]``. Units are metres.

Contact-GraspNet
----------------
Pose columns ``[baseline (closing), approach x baseline, approach]`` and origin at
the hand base, ``hand_depth_m`` (0.1034 m for the Franka hand) behind the
fingertip centre: ``t_cgn = centre - hand_depth_m * approach``. Hence
``R_cgn = [y_lib, z_lib, x_lib]`` and ``R_lib = [z_cgn, x_cgn, y_cgn]``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.core.geometry import check_finite, check_transforms
from tograsp.core.grasps import APPROACH_AXIS, GraspSet
from tograsp.io._files import PathLike, as_path, existing_file, in_file, load_npy

__all__ = [
    "GRASPNET_COLUMNS",
    "FRANKA_HAND_DEPTH_M",
    "graspset_from_graspnet_array",
    "graspset_to_graspnet_array",
    "graspset_from_contact_graspnet",
    "graspset_to_contact_graspnet",
    "save_graspnet_npy",
    "load_graspnet_npy",
]

logger = logging.getLogger(__name__)

#: Number of columns of a graspnetAPI grasp array.
GRASPNET_COLUMNS = 17
#: Distance in metres from the Franka hand base to the fingertip centre (Contact-GraspNet's default).
FRANKA_HAND_DEPTH_M = 0.1034

_CGN_TO_LIB = [2, 0, 1]  # R_lib[:, k] = R_cgn[:, _CGN_TO_LIB[k]]
_LIB_TO_CGN = [1, 2, 0]  # R_cgn[:, k] = R_lib[:, _LIB_TO_CGN[k]]


def _check_graspset(grasps: object, name: str = "grasps") -> GraspSet:
    if not isinstance(grasps, GraspSet):
        raise InputError(describe(name, "a tograsp.core.GraspSet", type(grasps).__name__,
                                  "Build one with GraspSet(poses, widths_m, ...) or a graspset_from_* function."))
    return grasps


def _check_hand_depth(hand_depth_m: float) -> float:
    try:
        value = float(hand_depth_m)
    except (TypeError, ValueError) as exc:
        raise InputError(describe("hand_depth_m", "a distance >= 0 in metres", repr(hand_depth_m))) from exc
    if not np.isfinite(value) or value < 0:
        raise InputError(describe("hand_depth_m", "a finite distance >= 0 in metres", value,
                                  "Use 0.1034 for the Franka hand (Contact-GraspNet's default)."))
    return value


def graspset_from_graspnet_array(array: ArrayLike, frame: str = "camera_optical_frame") -> GraspSet:
    """Convert a graspnetAPI ``(N, 17)`` grasp array to a :class:`GraspSet`.

    Parameters
    ----------
    array : array_like, shape (N, 17)
        Rows ``[score, width, height, depth, R (9, row-major), t (3), object_id]``;
        lengths in metres, ``t`` is the surface grasp point in ``frame``.
    frame : str, optional
        Name of the frame the grasps are expressed in (graspnetAPI: the camera frame).

    Returns
    -------
    GraspSet
        Poses with rotation ``R`` and origin ``t + depth * R[:, 0]`` (fingertip centre).

    Raises
    ------
    InputError
        If the array is not (N, 17), not finite, a rotation is not orthonormal,
        a width/height/depth is negative or an object id is not an integer.
    """
    rows = check_finite(array, "graspnet_array", (None, GRASPNET_COLUMNS))
    n = len(rows)
    rotations = rows[:, 4:13].reshape(n, 3, 3)
    surface = rows[:, 13:16]
    depths = rows[:, 3]
    poses = np.zeros((n, 4, 4))
    poses[:, :3, :3] = rotations
    poses[:, :3, 3] = surface + depths[:, None] * rotations[:, :, APPROACH_AXIS]
    poses[:, 3, 3] = 1.0
    check_transforms(poses, "rotation R (columns 4:13) of graspnet_array row")
    return GraspSet(poses, widths_m=rows[:, 1], depths_m=depths, scores=rows[:, 0], heights_m=rows[:, 2],
                    object_ids=rows[:, 16], frame=frame)


def graspset_to_graspnet_array(grasps: GraspSet) -> NDArray[np.float64]:
    """Convert a :class:`GraspSet` to a graspnetAPI ``(N, 17)`` float64 array.

    Parameters
    ----------
    grasps : GraspSet
        Grasps in any frame; the array is expressed in that same frame.

    Returns
    -------
    numpy.ndarray of float64, shape (N, 17)
        Rows ``[score, width, height, depth, R (9, row-major), t (3), object_id]``
        with ``t = centre - depth * approach`` (the surface grasp point).
    """
    grasps = _check_graspset(grasps)
    n = len(grasps)
    rows = np.zeros((n, GRASPNET_COLUMNS))
    rows[:, 0] = grasps.scores
    rows[:, 1] = grasps.widths_m
    rows[:, 2] = grasps.heights_m
    rows[:, 3] = grasps.depths_m
    rows[:, 4:13] = grasps.poses[:, :3, :3].reshape(n, 9)
    rows[:, 13:16] = grasps.surface_points
    rows[:, 16] = grasps.object_ids
    return rows


def graspset_from_contact_graspnet(
    poses_cgn: ArrayLike,
    widths_m: ArrayLike,
    scores: ArrayLike,
    *,
    hand_depth_m: float = FRANKA_HAND_DEPTH_M,
    depths_m: ArrayLike | None = None,
    object_ids: ArrayLike | None = None,
    frame: str = "camera_optical_frame",
) -> GraspSet:
    """Convert Contact-GraspNet hand poses to a :class:`GraspSet`.

    Parameters
    ----------
    poses_cgn : array_like, shape (N, 4, 4)
        ``T_frame_from_hand`` with columns ``[closing (baseline), approach x closing,
        approach]`` and the origin at the hand base.
    widths_m : array_like, shape (N,)
        Predicted jaw openings in metres.
    scores : array_like, shape (N,)
        Contact-GraspNet confidences.
    hand_depth_m : float, optional
        Distance in metres from the hand base to the fingertip centre along the
        approach (0.1034 for the Franka hand).
    depths_m : array_like, shape (N,), optional
        Insertion depths in metres (Contact-GraspNet has none; default 0).
    object_ids : array_like of int, shape (N,), optional
        Segment / object id per grasp (default -1, unknown).
    frame : str, optional
        Name of the frame the poses are expressed in.

    Returns
    -------
    GraspSet
        Rotation ``[z_cgn, x_cgn, y_cgn]`` and origin ``t_cgn + hand_depth_m * z_cgn``.
    """
    hand_depth = _check_hand_depth(hand_depth_m)
    cgn = check_transforms(poses_cgn, "poses_cgn")
    poses = np.zeros_like(cgn)
    poses[:, :3, :3] = cgn[:, :3, _CGN_TO_LIB]
    poses[:, :3, 3] = cgn[:, :3, 3] + hand_depth * cgn[:, :3, 2]
    poses[:, 3, 3] = 1.0
    return GraspSet(poses, widths_m=widths_m, depths_m=depths_m, scores=scores, object_ids=object_ids,
                    frame=frame)


def graspset_to_contact_graspnet(grasps: GraspSet, *, hand_depth_m: float = FRANKA_HAND_DEPTH_M
                                 ) -> NDArray[np.float64]:
    """Convert a :class:`GraspSet` to Contact-GraspNet hand poses.

    Parameters
    ----------
    grasps : GraspSet
        Grasps in any frame.
    hand_depth_m : float, optional
        Distance in metres from the hand base to the fingertip centre (0.1034 for Franka).

    Returns
    -------
    numpy.ndarray of float64, shape (N, 4, 4)
        ``T_frame_from_hand`` with columns ``[closing, approach x closing, approach]``
        and origin ``centre - hand_depth_m * approach``. Widths and scores are
        ``grasps.widths_m`` and ``grasps.scores``, unchanged.
    """
    grasps = _check_graspset(grasps)
    hand_depth = _check_hand_depth(hand_depth_m)
    out = np.zeros((len(grasps), 4, 4))
    out[:, :3, :3] = grasps.poses[:, :3, _LIB_TO_CGN]
    out[:, :3, 3] = grasps.centers - hand_depth * grasps.approach
    out[:, 3, 3] = 1.0
    return out


def save_graspnet_npy(path: PathLike, grasps: GraspSet) -> Path:
    """Write grasps as a graspnetAPI ``.npy`` file, shape (N, 17), float64.

    The file is written exactly at ``path`` (no ``.npy`` suffix is appended) and
    loads with ``graspnetAPI.GraspGroup().from_npy(path)``. Returns the path written.
    """
    rows = graspset_to_graspnet_array(grasps)
    p = as_path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("wb") as handle:
        np.save(handle, rows, allow_pickle=False)
    logger.debug("wrote %d grasps to %s", len(rows), p)
    return p


def load_graspnet_npy(path: PathLike, frame: str = "camera_optical_frame") -> GraspSet:
    """Read a graspnetAPI ``.npy`` grasp file, shape (N, 17), into a :class:`GraspSet`.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.npy`` file (no pickle).
    frame : str, optional
        Name of the frame the grasps are expressed in (graspnetAPI: the camera frame).

    Raises
    ------
    FileFormatError
        If the file is missing, not a numeric ``.npy`` array, not (N, 17), or
        holds invalid rows.
    """
    p = existing_file(path, "graspnet grasp file", "a .npy array of shape (N, 17)")
    array = load_npy(p, "graspnet grasp file")
    if array.ndim != 2 or array.shape[1] != GRASPNET_COLUMNS:
        raise FileFormatError(describe(f"graspnet grasp file '{p}'", "an array of shape (N, 17)",
                                       f"shape {array.shape}",
                                       "Rows are [score, width, height, depth, R(9), t(3), object_id]."))
    try:
        grasps = graspset_from_graspnet_array(array, frame=frame)
    except InputError as exc:
        raise in_file(p, exc) from exc
    logger.debug("read %d grasps from %s", len(grasps), p)
    return grasps
