"""Parallel-jaw gripper geometry shared by the proposer, the overlay and the simulator.

Every box is given in the library's grasp frame (see :mod:`tograsp.core.grasps`):
x approach (palm -> fingertips), y closing, z = x cross y, origin at the
fingertip centre. Fingers end at x = 0 and extend back to x = -finger_length_m;
the palm sits behind them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import InputError, describe

__all__ = ["Box", "GripperGeometry", "GRIPPER_PRESETS", "gripper_preset"]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the grasp frame.

    Attributes
    ----------
    name : str
        ``"left_finger"``, ``"right_finger"`` or ``"palm"``.
    center : tuple of float
        Centre (x, y, z) in metres, grasp frame.
    half_extents : tuple of float
        Half sizes along x, y, z in metres.
    """

    name: str
    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]


@dataclass(frozen=True)
class GripperGeometry:
    """Dimensions of a two-finger parallel-jaw gripper, in metres.

    Attributes
    ----------
    name : str
        Preset or user name.
    max_width_m : float
        Largest jaw opening (the stroke).
    min_width_m : float
        Smallest opening the jaws reach when closed on nothing.
    finger_length_m : float
        Length of each finger along the approach, from the palm face to the tip.
    finger_thickness_m : float
        Size of each finger along the closing axis.
    finger_width_m : float
        Size of each finger along z (across the closing plane).
    palm_depth_m, palm_span_m, palm_height_m : float
        Size of the palm (hand body) along approach, closing and z.
    tcp_from_base_m : float
        Distance along the approach from the hand's mounting flange to the
        fingertip centre (0.1034 m for the Franka hand).
    grip_force_n : float
        Continuous grip force of each jaw in newtons (used by the simulator).
    """

    name: str
    max_width_m: float
    min_width_m: float
    finger_length_m: float
    finger_thickness_m: float
    finger_width_m: float
    palm_depth_m: float
    palm_span_m: float
    palm_height_m: float
    tcp_from_base_m: float
    grip_force_n: float

    def __post_init__(self) -> None:
        for name in ("max_width_m", "finger_length_m", "finger_thickness_m", "finger_width_m",
                     "palm_depth_m", "palm_span_m", "palm_height_m", "tcp_from_base_m", "grip_force_n"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise InputError(describe(name, "a positive finite number (metres or newtons)", value))
        if not 0 <= self.min_width_m < self.max_width_m:
            raise InputError(describe("min_width_m", f"0 <= min_width_m < max_width_m = {self.max_width_m}",
                                      self.min_width_m))
        if self.palm_span_m < self.max_width_m + 2 * self.finger_thickness_m - 1e-9:
            raise InputError(describe("palm_span_m", "at least max_width_m + 2 * finger_thickness_m",
                                      self.palm_span_m, "The fingers must fit on the palm when open."))

    def check_width(self, width_m: float) -> float:
        """Return ``width_m`` if the gripper can open that far, else raise :class:`InputError`."""
        if not np.isfinite(width_m) or not 0 <= width_m <= self.max_width_m:
            raise InputError(describe("width_m", f"an opening in [0, {self.max_width_m}] m for {self.name}",
                                      width_m))
        return float(width_m)

    def boxes(self, width_m: float) -> tuple[Box, Box, Box]:
        """Finger and palm boxes in the grasp frame for a jaw opening of ``width_m``.

        Returns
        -------
        tuple of Box
            ``(left_finger, right_finger, palm)``; the left finger lies at -y.
        """
        width = self.check_width(width_m)
        half_len = self.finger_length_m / 2
        finger_half = (half_len, self.finger_thickness_m / 2, self.finger_width_m / 2)
        offset = width / 2 + self.finger_thickness_m / 2
        palm_x = -self.finger_length_m - self.palm_depth_m / 2
        return (
            Box("left_finger", (-half_len, -offset, 0.0), finger_half),
            Box("right_finger", (-half_len, offset, 0.0), finger_half),
            Box("palm", (palm_x, 0.0, 0.0), (self.palm_depth_m / 2, self.palm_span_m / 2, self.palm_height_m / 2)),
        )

    def box_corners(self, width_m: float) -> NDArray[np.float64]:
        """(3, 8, 3) corners of the left finger, right finger and palm boxes, grasp frame, metres."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return np.stack([np.asarray(b.center) + signs * np.asarray(b.half_extents) for b in self.boxes(width_m)])


#: Built-in gripper presets. Dimensions are approximate public figures; the figures a datasheet states:
#:
#: * ``franka``: the Franka Hand (Franka Emika Panda datasheet and manual): 80 mm travel (40 mm a finger),
#:   70 N continuous grasp force (140 N maximum), flange to TCP 103.4 mm (libfranka's default
#:   end-effector frame). The finger and palm boxes are approximations, not datasheet values.
#: * ``robotiq_2f85``: the Robotiq 2F-85 (its datasheet): 85 mm stroke, grip force adjustable from 20 to
#:   235 N (100 N here, a chosen setting); the 145 mm TCP offset is the one commonly configured for it.
#: * ``graspnet``: the gripper model of the GraspNet-1Billion evaluation, up to 10 cm wide; a model, not a
#:   product, so its force is nominal.
GRIPPER_PRESETS: dict[str, GripperGeometry] = {
    "franka": GripperGeometry("franka", max_width_m=0.08, min_width_m=0.0, finger_length_m=0.054,
                              finger_thickness_m=0.012, finger_width_m=0.02, palm_depth_m=0.05,
                              palm_span_m=0.2, palm_height_m=0.06, tcp_from_base_m=0.1034, grip_force_n=70.0),
    "robotiq_2f85": GripperGeometry("robotiq_2f85", max_width_m=0.085, min_width_m=0.0, finger_length_m=0.04,
                                    finger_thickness_m=0.01, finger_width_m=0.022, palm_depth_m=0.06,
                                    palm_span_m=0.14, palm_height_m=0.07, tcp_from_base_m=0.145,
                                    grip_force_n=100.0),
    "graspnet": GripperGeometry("graspnet", max_width_m=0.1, min_width_m=0.0, finger_length_m=0.06,
                                finger_thickness_m=0.01, finger_width_m=0.02, palm_depth_m=0.02,
                                palm_span_m=0.12, palm_height_m=0.02, tcp_from_base_m=0.12, grip_force_n=50.0),
}


def gripper_preset(name: str) -> GripperGeometry:
    """Look up a gripper preset by name.

    Raises
    ------
    InputError
        If ``name`` is not a preset; the message lists the choices.
    """
    try:
        return GRIPPER_PRESETS[name]
    except KeyError:
        raise InputError(describe("gripper", f"one of {sorted(GRIPPER_PRESETS)}", repr(name),
                                  "Or build a GripperGeometry with your own dimensions.")) from None
