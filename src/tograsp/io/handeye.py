"""Hand-eye calibration files: easy_handeye YAML and plain 4x4 matrices.

easy_handeye layout::

    eye_on_hand: false
    robot_base_frame: panda_link0
    robot_effector_frame: panda_hand
    tracking_base_frame: camera_color_optical_frame
    tracking_marker_frame: aruco_marker
    transformation: {x: .., y: .., z: .., qx: .., qy: .., qz: .., qw: ..}

``transformation`` is the pose of ``tracking_base_frame`` (the camera) in its
parent frame, metres and a unit quaternion (scalar last), i.e. the transform
``T_parent_from_cam`` that maps camera points to the parent frame. The parent is
``robot_base_frame`` for an eye-on-base (fixed) camera and
``robot_effector_frame`` for an eye-in-hand (``eye_on_hand: true``) camera.

If ``tracking_base_frame`` is not the camera's *optical* frame (z forward,
x right, y down), compose the remaining link transform before building an
:class:`~tograsp.core.Observation`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from tograsp.core._arrays import frozen, set_field
from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.core.geometry import check_transform, pose_to_position_quat, position_quat_to_pose
from tograsp.io._files import PathLike, existing_file, in_file, load_npy, read_yaml_mapping, write_text

__all__ = ["HandEyeCalibration", "load_handeye", "save_handeye", "load_transform"]

logger = logging.getLogger(__name__)

_LAYOUT = ("an easy_handeye YAML with eye_on_hand, robot_base_frame, robot_effector_frame, "
           "tracking_base_frame, tracking_marker_frame and transformation: {x, y, z, qx, qy, qz, qw}")
_TRANSFORM_KEYS = ("x", "y", "z", "qx", "qy", "qz", "qw")


def _check_name(value: object, name: str, *, optional: bool = False) -> str | None:
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value.strip():
        raise InputError(describe(name, "a non-empty frame name", repr(value)))
    return value


@dataclass(frozen=True, eq=False)
class HandEyeCalibration:
    """A camera's pose in the robot frame it is fixed to.

    Attributes
    ----------
    T_parent_from_cam : numpy.ndarray, shape (4, 4)
        Maps points in ``camera_frame`` to ``parent_frame`` (metres).
    parent_frame : str
        The robot base frame (eye-on-base) or the end-effector frame (eye-in-hand).
    camera_frame : str
        The camera frame the calibration ends in (easy_handeye's ``tracking_base_frame``).
    eye_in_hand : bool
        True when the camera rides on the end effector.
    base_frame : str or None
        The robot base frame. Defaults to ``parent_frame`` for eye-on-base; for
        eye-in-hand it is provenance only (default None).
    effector_frame : str or None
        The end-effector frame. Defaults to ``parent_frame`` for eye-in-hand.
    marker_frame : str or None
        The calibration marker's frame (provenance only).
    """

    T_parent_from_cam: NDArray[np.float64]
    parent_frame: str
    camera_frame: str
    eye_in_hand: bool
    base_frame: str | None = None
    effector_frame: str | None = None
    marker_frame: str | None = None

    def __post_init__(self) -> None:
        set_field(self, "T_parent_from_cam", frozen(check_transform(self.T_parent_from_cam, "T_parent_from_cam")))
        _check_name(self.parent_frame, "parent_frame")
        _check_name(self.camera_frame, "camera_frame")
        if not isinstance(self.eye_in_hand, (bool, np.bool_)):
            raise InputError(describe("eye_in_hand", "True or False", repr(self.eye_in_hand)))
        set_field(self, "eye_in_hand", bool(self.eye_in_hand))
        for name in ("base_frame", "effector_frame", "marker_frame"):
            _check_name(getattr(self, name), name, optional=True)
        own = "effector_frame" if self.eye_in_hand else "base_frame"
        value = getattr(self, own)
        if value is None:
            set_field(self, own, self.parent_frame)
        elif value != self.parent_frame:
            kind = "eye-in-hand" if self.eye_in_hand else "eye-on-base"
            raise InputError(describe(own, f"the parent frame '{self.parent_frame}' of an {kind} calibration",
                                      repr(value), "Check eye_in_hand and the frame names."))

    def T_base_from_cam(self, T_base_from_effector: ArrayLike | None = None) -> NDArray[np.float64]:
        """The camera's pose in the robot base frame, (4, 4).

        Parameters
        ----------
        T_base_from_effector : array_like, shape (4, 4), optional
            The end effector's pose in the base frame at the moment the image was
            taken. Required for eye-in-hand; refused for eye-on-base, where the
            camera does not move with the effector.

        Returns
        -------
        numpy.ndarray, shape (4, 4)
            ``T_base_from_effector @ T_parent_from_cam`` (eye-in-hand) or
            ``T_parent_from_cam`` (eye-on-base).

        Raises
        ------
        InputError
            If the effector pose is missing for eye-in-hand, given for
            eye-on-base, or not a rigid transform.
        """
        if self.eye_in_hand:
            if T_base_from_effector is None:
                raise InputError(describe(
                    "T_base_from_effector", f"the pose of '{self.parent_frame}' in the base frame (4, 4)", None,
                    "An eye-in-hand camera moves with the effector; pass the effector pose read from the "
                    "robot at the moment of the image."))
            return check_transform(T_base_from_effector, "T_base_from_effector") @ self.T_parent_from_cam
        if T_base_from_effector is not None:
            raise InputError(describe(
                "T_base_from_effector", f"None for an eye-on-base calibration (camera fixed in '{self.parent_frame}')",
                "a pose", "Drop the argument, or load the eye-in-hand calibration if the camera is on the arm."))
        return np.array(self.T_parent_from_cam)


def _yaml_float(value: object, what: str, path: Path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FileFormatError(describe(f"'{what}' in hand-eye file '{path}'", "a number", repr(value),
                                       f"Expected layout: {_LAYOUT}."))
    return float(value)


def load_handeye(path: PathLike) -> HandEyeCalibration:
    """Read an easy_handeye calibration YAML.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file (``~/.ros/easy_handeye/<name>.yaml``).

    Returns
    -------
    HandEyeCalibration
        ``T_parent_from_cam`` from ``transformation``; parent = ``robot_effector_frame``
        if ``eye_on_hand`` else ``robot_base_frame``; camera = ``tracking_base_frame``.

    Raises
    ------
    FileFormatError
        If the file is missing, not YAML, lacks a key, or its quaternion is not unit.
    """
    p = existing_file(path, "hand-eye file", _LAYOUT)
    data = read_yaml_mapping(p, "hand-eye file")
    for key in ("eye_on_hand", "transformation", "tracking_base_frame"):
        if key not in data:
            raise FileFormatError(describe(f"hand-eye file '{p}'", f"a key '{key}'", f"keys {sorted(map(str, data))}",
                                           f"Expected layout: {_LAYOUT}."))
    eye_on_hand = data["eye_on_hand"]
    if not isinstance(eye_on_hand, bool):
        raise FileFormatError(describe(f"'eye_on_hand' in '{p}'", "true or false", repr(eye_on_hand)))
    parent_key = "robot_effector_frame" if eye_on_hand else "robot_base_frame"
    if parent_key not in data:
        raise FileFormatError(describe(f"hand-eye file '{p}'", f"a key '{parent_key}' (eye_on_hand: "
                                       f"{str(eye_on_hand).lower()})", f"keys {sorted(map(str, data))}"))
    for key in (parent_key, "tracking_base_frame"):
        if not isinstance(data[key], str) or not data[key].strip():
            raise FileFormatError(describe(f"'{key}' in '{p}'", "a non-empty frame name", repr(data[key])))
    transformation = data["transformation"]
    if not isinstance(transformation, dict):
        raise FileFormatError(describe(f"'transformation' in '{p}'", "a mapping {x, y, z, qx, qy, qz, qw}",
                                       repr(transformation)))
    missing = [key for key in _TRANSFORM_KEYS if key not in transformation]
    if missing:
        raise FileFormatError(describe(f"'transformation' in '{p}'", "keys x, y, z, qx, qy, qz, qw",
                                       f"missing {missing}"))
    v = {key: _yaml_float(transformation[key], f"transformation.{key}", p) for key in _TRANSFORM_KEYS}

    def frame(key: str) -> str | None:
        value = data.get(key)
        return None if value in (None, "") else str(value)

    try:
        pose = position_quat_to_pose([v["x"], v["y"], v["z"]], [v["qx"], v["qy"], v["qz"], v["qw"]])
        calibration = HandEyeCalibration(
            T_parent_from_cam=pose, parent_frame=data[parent_key],
            camera_frame=data["tracking_base_frame"], eye_in_hand=eye_on_hand,
            base_frame=frame("robot_base_frame"), effector_frame=frame("robot_effector_frame"),
            marker_frame=frame("tracking_marker_frame"),
        )
    except InputError as exc:
        raise in_file(p, exc) from exc
    logger.debug("read hand-eye %s (%s): %s <- %s", p, "eye-in-hand" if eye_on_hand else "eye-on-base",
                 calibration.parent_frame, calibration.camera_frame)
    return calibration


def save_handeye(path: PathLike, calibration: HandEyeCalibration) -> Path:
    """Write a :class:`HandEyeCalibration` as an easy_handeye YAML.

    Unknown optional frames are written as empty strings. Returns the path written.
    """
    if not isinstance(calibration, HandEyeCalibration):
        raise InputError(describe("calibration", "a HandEyeCalibration", type(calibration).__name__))
    position, quat_xyzw = pose_to_position_quat(calibration.T_parent_from_cam)
    document: dict[str, Any] = {
        "eye_on_hand": calibration.eye_in_hand,
        "robot_base_frame": calibration.base_frame or "",
        "robot_effector_frame": calibration.effector_frame or "",
        "tracking_base_frame": calibration.camera_frame,
        "tracking_marker_frame": calibration.marker_frame or "",
        "transformation": {
            "x": float(position[0]), "y": float(position[1]), "z": float(position[2]),
            "qx": float(quat_xyzw[0]), "qy": float(quat_xyzw[1]), "qz": float(quat_xyzw[2]),
            "qw": float(quat_xyzw[3]),
        },
    }
    p = write_text(path, yaml.safe_dump(document, sort_keys=False))
    logger.debug("wrote hand-eye %s", p)
    return p


def load_transform(path: PathLike, name: str = "T") -> NDArray[np.float64]:
    """Read a (4, 4) rigid transform from a ``.npy`` file or a whitespace-separated text file.

    Parameters
    ----------
    path : str or os.PathLike
        ``.npy`` (no pickle) or text (4 rows of 4 numbers; ``#`` comments allowed).
    name : str, optional
        Name of the transform in error messages (``"T_base_from_cam"``).

    Returns
    -------
    numpy.ndarray of float64, shape (4, 4)
        The validated transform.

    Raises
    ------
    FileFormatError
        If the file is missing, unreadable, not (4, 4) or not a rigid transform.
    """
    p = existing_file(path, f"transform file ({name})", "a 4x4 matrix as .npy or whitespace-separated text")
    if p.suffix.lower() == ".npy":
        matrix = load_npy(p, f"transform file ({name})")
    else:
        try:
            matrix = np.loadtxt(p, dtype=np.float64, ndmin=2)
        except ValueError as exc:
            raise FileFormatError(describe(f"transform file '{p}'", "4 rows of 4 numbers", f"an error ({exc})",
                                           "Separate numbers with spaces; save a .npy for binary data.")) from exc
    if matrix.shape != (4, 4):
        raise FileFormatError(describe(f"transform file '{p}'", f"a (4, 4) matrix {name}", f"shape {matrix.shape}",
                                       "Append the row [0, 0, 0, 1] to a (3, 4) matrix."))
    try:
        return check_transform(matrix, name)
    except InputError as exc:
        raise in_file(p, exc) from exc
