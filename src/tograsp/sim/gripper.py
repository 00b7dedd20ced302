"""MJCF of the floating parallel-jaw gripper, built from :class:`tograsp.core.gripper.GripperGeometry`.

The hand is a free body with gravity compensation, welded to a mocap target that
the staged routine moves; its frame *is* the library's grasp frame (x approach,
y closing, origin at the fingertip centre), so a grasp pose is commanded as is.
Each finger is a box on a slide joint along the closing axis (joint value = how far
the finger moved inwards from the fully open position), driven by a position
actuator whose force is limited to the gripper's grip force; a joint equality
couples the two fingers like the Franka hand.
"""

from __future__ import annotations

from dataclasses import dataclass

from tograsp.core.gripper import Box, GripperGeometry

__all__ = ["GripperSimConfig", "gripper_mjcf", "GRIPPER_GEOM_GROUP"]

#: Geom group of the gripper; it is hidden in rendered images.
GRIPPER_GEOM_GROUP = 3


@dataclass(frozen=True)
class GripperSimConfig:
    """Physical parameters of the simulated gripper that the geometry does not fix.

    Attributes
    ----------
    hand_mass_kg : float
        Mass of the palm body (gravity-compensated, so it only matters for dynamics).
    finger_mass_kg : float
        Mass of each finger.
    finger_friction : tuple of float
        MuJoCo (sliding, torsional, rolling) friction of the finger pads. No gripper datasheet states a
        friction coefficient (the Franka Hand's gives travel and force only): 1.2 sliding is the upper end
        of rubber and polyurethane pads on dry plastic, wood and steel (0.5-1.2, engineering friction
        tables); the torsional 0.02 m is above what a real pad's contact patch of a few millimetres gives
        (``(2/3) mu a`` = 3-6 mm). Measured (docs/benchmarks.md, hold model section): at 0.005 m the tune
        split's hammers still held 19 of 20 in groups B and D, so the protocol's outcomes do not hinge on
        it. The hold model (:class:`tograsp.grasping.hold.HoldConfig`) defaults to these values.
    finger_condim : int
        Contact dimensionality of the fingers (4 adds torsional friction).
    finger_solimp : tuple of float
        MuJoCo solver impedance (dmin, dmax, width m) of the finger contacts. Near 1 over a
        0.5 mm width: under the 70 N grip force the default impedance (0.9, 0.95, 1 mm), mixed
        with the object's, let a pad sink several millimetres into the object, deeper than a
        tool lying flat stands above the fingertips (a 7.6 mm comb taken with the tips 4.6 mm
        above the table), so the contact turned vertical and the pads rode over the tool
        instead of squeezing it. Real pads deform by well under a millimetre at that force.
    finger_priority : int
        MuJoCo contact priority of the fingers: above the objects' (0), so the fingers' own
        solref, solimp and friction govern every pad contact rather than a mix with the
        object's parameters.
    actuator_kp : float
        Position gain of the finger actuators, N/m (the force saturates at ``grip_force_n``).
    finger_armature : float
        Reflected inertia of each finger drive, kg; it also stiffens the finger's contacts and joint limit.
    finger_damping : float
        Viscous damping of the finger joints, N s/m (limits the closing speed to about grip_force / damping).
    weld_solref : tuple of float
        Solver reference (time constant s, damping ratio) of the hand-to-target weld.
    park_position : tuple of float
        Where the hand waits, out of the way, when no trial runs (metres, world frame).
    """

    hand_mass_kg: float = 0.7
    finger_mass_kg: float = 0.03
    finger_friction: tuple[float, float, float] = (1.2, 0.02, 0.0001)
    finger_condim: int = 4
    finger_solimp: tuple[float, float, float] = (0.99, 0.99, 0.0005)
    finger_priority: int = 1
    actuator_kp: float = 4000.0
    finger_armature: float = 1.0
    finger_damping: float = 250.0
    weld_solref: tuple[float, float] = (0.01, 1.0)
    park_position: tuple[float, float, float] = (0.0, 0.0, 1.5)


def _f(values: tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def gripper_mjcf(geometry: GripperGeometry, config: GripperSimConfig = GripperSimConfig()) -> dict[str, str]:
    """MJCF fragments of the gripper.

    Returns
    -------
    dict
        ``"worldbody"``, ``"equality"``, ``"actuator"`` and ``"contact"`` XML fragments.
    """
    left, right, palm = geometry.boxes(geometry.max_width_m)
    travel = (geometry.max_width_m - geometry.min_width_m) / 2
    park = _f(config.park_position)
    g = GRIPPER_GEOM_GROUP
    fr = _f(config.finger_friction)
    fmass = config.finger_mass_kg

    def finger(side: str, box: Box, axis: str) -> str:
        return (
            f'<body name="gripper_{side}" gravcomp="1">'
            f'<joint name="gripper_{side}_slide" type="slide" axis="{axis}" range="0 {travel:.6g}" limited="true" '
            f'damping="{config.finger_damping:.6g}" armature="{config.finger_armature:.6g}" solreflimit="0.005 1"/>'
            f'<geom name="gripper/{side}_finger" type="box" pos="{_f(box.center)}" size="{_f(box.half_extents)}" '
            f'mass="{fmass:.6g}" friction="{fr}" condim="{config.finger_condim}" group="{g}" '
            f'rgba="0.2 0.2 0.22 1" solref="0.005 1" solimp="{_f(config.finger_solimp)}" '
            f'priority="{config.finger_priority:d}"/>'
            f'</body>'
        )

    worldbody = (
        f'<body name="gripper_target" mocap="true" pos="{park}"/>'
        f'<body name="gripper_hand" pos="{park}" gravcomp="1">'
        f'<freejoint name="gripper_free"/>'
        f'<geom name="gripper/palm" type="box" pos="{_f(palm.center)}" size="{_f(palm.half_extents)}" '
        f'mass="{config.hand_mass_kg:.6g}" group="{g}" rgba="0.9 0.9 0.92 1"/>'
        + finger("left", left, "0 1 0") + finger("right", right, "0 -1 0") + "</body>"
    )
    equality = (
        f'<weld name="gripper_weld" body1="gripper_target" body2="gripper_hand" solref="{_f(config.weld_solref)}"/>'
        f'<joint name="gripper_coupling" joint1="gripper_left_slide" joint2="gripper_right_slide" '
        f'polycoef="0 1 0 0 0" solref="0.005 1"/>'
    )
    force = geometry.grip_force_n
    actuator = "".join(
        f'<position name="gripper_{side}_act" joint="gripper_{side}_slide" kp="{config.actuator_kp:.6g}" '
        f'ctrlrange="-0.01 {travel + 0.03:.6g}" forcerange="{-force:.6g} {force:.6g}"/>'
        for side in ("left", "right")
    )
    contact = '<exclude body1="gripper_left" body2="gripper_right"/>'
    return {"worldbody": worldbody, "equality": equality, "actuator": actuator, "contact": contact}
