"""Camera configuration, intrinsics and the MuJoCo <-> optical frame conversion.

MuJoCo cameras look along their local -z with y up; the library's optical frame
looks along +z with x right and y down (REP-103). The two differ by a rotation of
pi about x: ``R_mj_from_optical = diag(1, -1, -1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import InputError, describe

__all__ = ["CameraConfig", "R_MJCAM_FROM_OPTICAL", "look_at_rotation", "default_cameras"]

#: Rotation taking optical-frame vectors to MuJoCo-camera-frame vectors (and back: it is its own inverse).
R_MJCAM_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraConfig:
    """A fixed camera of the world.

    Attributes
    ----------
    name : str
        Camera name (``"overhead"``, ``"angled"``); the optical frame is ``"<name>_optical_frame"``.
    position : tuple of float
        Camera centre (x, y, z) in metres in the base/world frame.
    look_at : tuple of float
        Point the optical axis passes through, metres, base frame.
    up_hint : tuple of float
        A world direction that appears "up" in the image (must not be parallel to the view).
    width, height : int
        Image size in pixels (default 640 x 480).
    fovy_deg : float
        Vertical field of view used when ``fx``/``fy`` are None.
    fx, fy : float or None
        Focal lengths in pixels; None derives them from ``fovy_deg`` (square pixels).
    cx, cy : float or None
        Principal point in pixels; None puts it at ``(W/2, H/2)`` (see :meth:`K`).
    """

    name: str
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up_hint: tuple[float, float, float] = (0.0, 0.0, 1.0)
    width: int = 640
    height: int = 480
    fovy_deg: float = 55.0
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise InputError(describe("CameraConfig.width/height", "positive pixel counts", (self.width, self.height)))
        if not 1.0 < self.fovy_deg < 170.0:
            raise InputError(describe("CameraConfig.fovy_deg", "a field of view in (1, 170) degrees", self.fovy_deg))
        look_at_rotation(self.position, self.look_at, self.up_hint)  # validates the geometry

    def K(self) -> NDArray[np.float64]:
        """(3, 3) row-major intrinsics in pixels.

        The principal point defaults to ``(W/2, H/2)``, the convention in which a
        pixel's centre sits at integer + 0.5 (as MuJoCo's renderer does).
        """
        fy = self.fy if self.fy is not None else self.height / 2 / math.tan(math.radians(self.fovy_deg) / 2)
        fx = self.fx if self.fx is not None else fy
        cx = self.cx if self.cx is not None else self.width / 2
        cy = self.cy if self.cy is not None else self.height / 2
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    def R_base_from_optical(self) -> NDArray[np.float64]:
        """(3, 3) rotation of the optical frame in the base frame."""
        return look_at_rotation(self.position, self.look_at, self.up_hint)


def look_at_rotation(position: object, target: object, up_hint: object) -> NDArray[np.float64]:
    """Rotation (columns x right, y down, z forward) of an optical frame at ``position`` looking at ``target``.

    Raises
    ------
    InputError
        If the view direction is zero or parallel to ``up_hint``.
    """
    p, t, up = (np.asarray(v, float).reshape(3) for v in (position, target, up_hint))
    z = t - p
    if not np.all(np.isfinite(z)) or np.linalg.norm(z) < 1e-9:
        raise InputError(describe("camera look_at", "a point different from the camera position", t.tolist()))
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:
        raise InputError(describe("camera up_hint", "a direction not parallel to the view", up.tolist()))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def default_cameras(width: int = 640, height: int = 480) -> tuple[CameraConfig, ...]:
    """The fixed cameras over the default table (centre x = 0.5 m).

    ``overhead`` looks straight down; ``angled`` looks down at about 50 degrees from the robot's
    left (the protocol's camera); ``angled_far`` is its mirror image through the table's centre,
    looking back from the far right corner, so that it sees the sides the first one cannot (a
    second fixed camera of a cell, for :func:`tograsp.pipeline.select_grasp_views`).
    """
    return (
        CameraConfig("overhead", (0.5, 0.0, 0.6), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0), width, height, 50.0),
        CameraConfig("angled", (0.05, 0.35, 0.55), (0.5, 0.0, 0.03), (0.0, 0.0, 1.0), width, height, 50.0),
        CameraConfig("angled_far", (0.95, -0.35, 0.55), (0.5, 0.0, 0.03), (0.0, 0.0, 1.0), width, height, 50.0),
    )
