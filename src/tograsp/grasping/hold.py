"""Will a grasp hold? A quasi-static model of a parallel-jaw grasp at lift.

Per candidate, from the target's seen points and the gripper's datasheet figures (pure
functions, no simulator):

1. **Mass model** (:func:`estimate_mass`). The target's points (base frame, z up) are binned
   into vertical columns ``voxel_m`` on a side; each column is taken as solid from the table
   up to its highest point (a height field: what one view cannot see under a surface is
   assumed filled). A round body standing on the table is first completed by symmetry
   (:mod:`tograsp.grasping.completion`), so its hidden back counts. Each column weighs its
   volume times the density of the part its points belong to, and the mass is clipped to the
   object's catalogue mass range: the height field over-fills what lies on edge or stands on a
   raised head. This module takes the densities and the range as arguments; the pipeline reads
   them from the knowledge (:data:`tograsp.reasoning.knowledge.PART_DENSITIES`: a hammer's steel
   head, a knife's steel blade; ``SOLID_DENSITY_KG_M3`` for other solid parts;
   ``HOLLOW_DENSITY_KG_M3``, an empty vessel's effective density, for a container's body;
   ``MASS_KG``). The centre of mass is the columns' weighted centroid.
2. **Loads at lift** (:func:`predict_holds`). With ``r`` from the fingertip centre to the
   centre of mass and ``F = (0, 0, -m g)``, the gravity torque ``tau = r x F`` is split into
   its part about the closing axis (the object turns between the pads: torsion) and its part
   in the pads' plane (the object tips between them). The load itself, ``m g``, must be
   carried by the pads' sliding friction.
3. **Capacities**. Each jaw presses with the gripper's grip force ``N``
   (``GripperGeometry.grip_force_n``); two pads carry ``2 mu N`` along their faces, resist
   torsion with ``2 mu_t N`` (the soft-finger model: ``mu_t`` is a length, the torsional friction
   per newton of normal force; MuJoCo's torsional coefficient), and resist tipping in their plane
   with opposed friction forces ``w`` apart (a couple ``mu N w``, ``w`` the grasp width) plus the
   normal force shifted across each contact patch, ``2 N e`` with ``e`` the patch's half extent
   across the tipping axis (from the seen points between the jaws, at most half the pad).
4. **Contact tilt** (:func:`contact_tilt_deg`). A pad touches the object at the widest section
   between the jaws. A round section whose centre lies beyond the fingertips (a handle lying on
   the table taken above its axis) is met on its far flanks: the surface at each contact faces
   back towards the palm by ``theta``, ``sin(theta) = x_c / r`` (``x_c`` the centre's distance
   beyond the tips along the approach, ``r`` its radius), and the squeeze itself pushes the object
   out of the hand. Friction inside a cone of half-angle ``phi = atan(mu)`` about a normal tilted
   by ``theta`` leaves ``tan(phi - theta)`` of the grip force usable against a load (zero when
   ``theta >= phi``), so every friction capacity above is scaled by ``tan(phi - theta) / mu``.
   The section is cut across the part (:func:`contact_angles_deg`): where the seen points within
   ``axis_radius_m`` of the grasp are elongated (a handle, a shaft: :func:`local_axis`), it is
   the points within half a finger's width of the plane normal to that axis, else the points in
   the pads' slab; from the palm end of the pads to one finger length beyond the tips. A
   least-squares circle fitted to it counts when it fits within ``round_fit_rms_m`` and fits in
   the opening. Anything else (a flat side, a section too poorly seen to fit) gets ``theta = 0``:
   the model does not guess a tilt.
5. **Contact yaw**. Where the part has such an axis, a closing axis that is not normal to it
   (yawed by ``psi``, ``sin(psi) = |closing . axis|``) cannot lay a flat pad along the part: each
   pad meets it at one edge, and the squeeze turns the part between the pads with little of a
   patch to resist. The model does not resolve that contact; it adds ``psi`` to ``theta`` (an
   upper bound of the angle between the contact normal and the squeeze; the exact angle of a
   point contact, ``acos(cos theta cos psi)``, foresaw 12 drops on the tune split against 15),
   so the friction left is ``tan(phi - theta - psi) / mu``.
6. **Verdict**. The slip margin is the smallest capacity/load ratio; a grasp is predicted to
   hold when the margin is at least ``min_margin`` and at least ``min_jaw_points`` seen points
   of the target lie between the pads (jaws closing on nothing hold nothing).

Every quantity is a coarse estimate and says so: the model ranks and explains grasps, it does
not certify them. Frames and units: base frame (z up, the table's normal), metres, kilograms,
newtons, newton-metres.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.geometry import depth_to_points, transform_points
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import GripperGeometry
from tograsp.core.observation import Observation
from tograsp.core.records import Candidates

__all__ = ["HoldConfig", "MassEstimate", "HoldPrediction", "estimate_mass", "predict_holds", "densities_for",
           "target_hold_model", "contact_tilt_deg", "contact_angles_deg", "local_axis", "GRAVITY_M_S2", "MARGIN_CAP"]

#: Standard gravity, m/s^2.
GRAVITY_M_S2 = 9.80665
#: The contact tilt's section (:func:`contact_tilt_deg`): seen points up to this far outside the opening along the
#: closing axis still belong to it (about the depth noise at a handle's flank), metres.
SECTION_MARGIN_M = 0.003
#: Fewest seen points for a section's circle fit (a handle's flank seen over a few millimetres).
MIN_SECTION_POINTS = 20
#: A fitted circle counts only when its radius is at most this share of half the opening (the pads close on it;
#: the share allows the opening's margin to be measured short).
MAX_SECTION_RADIUS_SHARE = 1.2
#: Fewest seen points near a grasp for :func:`local_axis` to estimate the part's axis.
MIN_AXIS_POINTS = 30
#: The section across a local axis is cut only when the axis lies at least this far (sine of the angle) out of the
#: approach direction: an axis along the approach (a standing shaft taken from above) has no section to cut.
MIN_AXIS_SINE = 0.3
#: Largest margin reported (records and descriptors are JSON: a grasp with no load about an axis has an infinite
#: ratio there, and a margin this large says no more than "far from slipping").
MARGIN_CAP = 1000.0


@dataclass(frozen=True)
class HoldConfig:
    """Parameters of the hold model (see the module docstring).

    Attributes
    ----------
    friction_coefficient : float
        Sliding friction between pad and object. Default 1.2: the simulated pads'
        (``tograsp.sim.gripper.GripperSimConfig.finger_friction[0]``), inside the 0.5-1.2 of
        rubber or polyurethane pads on dry plastic, wood and steel (engineering friction tables).
        Set your robot's pads' figure for a real cell.
    torsional_friction_m : float
        Torsional friction per newton of normal force, metres (soft-finger model). Default
        0.02: the simulated pads' (``finger_friction[1]``). A real 20 mm pad pressed on a
        handle has a contact patch a few millimetres in radius, ``(2/3) mu a`` = 3-6 mm; the
        default is the simulator's, so the model predicts the simulated outcome (stated in
        the benchmark).
    voxel_m : float
        Side of the mass model's columns: the depth noise and the proposer's voxel (5 mm).
    default_density_kg_m3 : float or None
        Density of a part whose density is not known; None (the default) takes the caller's (the
        pipeline's, from the knowledge: :data:`~tograsp.reasoning.knowledge.HOLLOW_DENSITY_KG_M3` for
        an upright container, :data:`~tograsp.reasoning.knowledge.SOLID_DENSITY_KG_M3` otherwise).
    min_margin : float
        Least capacity/load ratio predicted to hold: 1 is the balance point of the model, with
        no allowance for its errors. A stated design choice (not fitted): the benchmark's
        confusion table measures it.
    min_jaw_points : int
        Fewest seen target points between the pads for the jaws to close on the object: a
        5 mm patch of 3 x 3 points. A stated design choice, measured by the confusion table.
    round_fit_rms_m : float or None
        Largest RMS residual, metres, of the circle fitted to the section between the jaws for it
        to count as round (step 4 of the module docstring: the contact tilt); None switches the
        tilt off. Default 1.5 mm, chosen on the tune split's every-candidate table (hammers,
        kettles, travel mugs, tune seeds 0-119; docs/benchmarks.md): 1 mm accepted almost no seen
        handle section (depth noise), 2 mm gave the same table as 1.5 mm.
    axis_radius_m : float or None
        Radius, metres, of the ball of seen points about the grasp centre whose principal axis is
        the part's local axis (:func:`local_axis`; steps 4 and 5 of the module docstring); None
        switches the local axis off (the section in the pads' slab, no yaw: the model before the
        yaw). Default 5 cm, chosen with ``axis_min_elongation`` on the tune split's every-candidate
        captures (1266 executions, 26 drops; docs/benchmarks.md): without the axis 11 drops were
        foreseen and no held grasp called a slip; with a ball of 3, 4, 5 and 6 cm, 12 / 14 / 15 / 14
        drops with 0 / 1 / 1 / 0 false slips (3 cm sees too little of a handle to find its axis).
    axis_min_elongation : float
        Least ratio of the ball's first to second principal standard deviation for it to have an
        axis. Default 2.5: on the same captures 2, 2.5, 3, 3.5 and 4 foresaw 14, 15, 15, 14 and 11
        drops (1, 1, 1, 0, 0 false slips), and of the two best 2.5 still finds the axis of a
        handle up to about 32 mm across (a lying round handle seen from above spreads ``r / sqrt 2``
        across, and 5 cm of it about 2.9 cm along: a ratio of 2.5 at ``r`` = 16 mm).
    """

    friction_coefficient: float = 1.2
    torsional_friction_m: float = 0.02
    voxel_m: float = 0.005
    default_density_kg_m3: float | None = None
    min_margin: float = 1.0
    min_jaw_points: int = 9
    round_fit_rms_m: float | None = 0.0015
    axis_radius_m: float | None = 0.05
    axis_min_elongation: float = 2.5

    def __post_init__(self) -> None:
        for name in ("friction_coefficient", "torsional_friction_m", "voxel_m", "default_density_kg_m3",
                     "min_margin", "round_fit_rms_m", "axis_radius_m", "axis_min_elongation"):
            value = getattr(self, name)
            if value is None and name in ("default_density_kg_m3", "round_fit_rms_m", "axis_radius_m"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise ConfigError(describe(f"HoldConfig.{name}", "a positive finite number", repr(value)))
        if self.axis_min_elongation < 1.0:
            raise ConfigError(describe("HoldConfig.axis_min_elongation", "a ratio >= 1 (1: every ball has an axis)",
                                       repr(self.axis_min_elongation)))
        if isinstance(self.min_jaw_points, bool) or not isinstance(self.min_jaw_points, int) \
                or self.min_jaw_points < 0:
            raise ConfigError(describe("HoldConfig.min_jaw_points", "an integer >= 0", repr(self.min_jaw_points)))


@dataclass(frozen=True)
class MassEstimate:
    """The target's estimated mass and centre of mass.

    Attributes
    ----------
    mass_kg : float
        Estimated mass, kilograms (> 0).
    com_m : tuple of float
        Centre of mass (x, y, z), base frame, metres.
    volume_m3 : float
        Volume of the height-field solid, cubic metres.
    how : str
        How the mass was found, in words (the densities used, and any clipping to the
        catalogue range).
    """

    mass_kg: float
    com_m: tuple[float, float, float]
    volume_m3: float
    how: str

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise InputError(describe("mass_kg", "a positive mass in kilograms", self.mass_kg))
        if len(self.com_m) != 3 or not all(math.isfinite(c) for c in self.com_m):
            raise InputError(describe("com_m", "three finite coordinates in metres", self.com_m))


@dataclass(frozen=True)
class HoldPrediction:
    """The hold model's verdict on one grasp (see the module docstring).

    Attributes
    ----------
    holds : bool
        Predicted to hold through the lift.
    margin : float
        Smallest capacity/load ratio (inf when no load applies).
    limiting : str
        Which capacity sets the margin: ``"sliding"``, ``"torsion"`` or ``"tipping"``;
        ``"contact"`` when too few points lie between the pads.
    com_offset_m : float
        Distance from the fingertip centre to the centre of mass, metres.
    load_n : float
        The object's weight, newtons.
    torsion_nm, tipping_nm : float
        Gravity torque about the closing axis and in the pads' plane, newton-metres.
    sliding_capacity_n, torsion_capacity_nm, tipping_capacity_nm : float
        What the pads can carry.
    jaw_points : int
        Seen target points between the pads.
    reason : str
        The verdict with the numbers that decided it.
    contact_tilt_deg : float
        How far the contact faces back towards the palm (step 4 of the module docstring),
        degrees in [0, 90); the friction capacities above already include it.
    contact_yaw_deg : float
        How far the closing axis lies out of the plane normal to the part's local axis (step 5),
        degrees in [0, 90]; 0 where the part has no axis. The capacities include it too.
    """

    holds: bool
    margin: float
    limiting: str
    com_offset_m: float
    load_n: float
    torsion_nm: float
    tipping_nm: float
    sliding_capacity_n: float
    torsion_capacity_nm: float
    tipping_capacity_nm: float
    jaw_points: int
    reason: str
    contact_tilt_deg: float = 0.0
    contact_yaw_deg: float = 0.0

    @property
    def reported_margin(self) -> float:
        """The margin capped at :data:`MARGIN_CAP`, a finite number for records."""
        return min(self.margin, MARGIN_CAP)

    def as_dict(self) -> dict[str, float | int | str | bool]:
        """JSON-ready fields (the margin as :attr:`reported_margin`)."""
        return {"holds": self.holds, "margin": round(self.reported_margin, 3), "limiting": self.limiting,
                "com_offset_m": round(self.com_offset_m, 4), "load_n": round(self.load_n, 3),
                "torsion_nm": round(self.torsion_nm, 4), "tipping_nm": round(self.tipping_nm, 4),
                "sliding_capacity_n": round(self.sliding_capacity_n, 2),
                "torsion_capacity_nm": round(self.torsion_capacity_nm, 4),
                "tipping_capacity_nm": round(self.tipping_capacity_nm, 4), "jaw_points": self.jaw_points,
                "contact_tilt_deg": round(self.contact_tilt_deg, 1), "contact_yaw_deg": round(self.contact_yaw_deg, 1),
                "reason": self.reason}


def estimate_mass(points_m: NDArray[np.float64], densities_kg_m3: NDArray[np.float64], table_z_m: float,
                  config: HoldConfig | None = None, mass_range_kg: tuple[float, float] | None = None,
                  density_note: str = "") -> MassEstimate:
    """Mass and centre of mass of a height-field solid over the table (see the module docstring).

    Parameters
    ----------
    points_m : numpy.ndarray, shape (N, 3)
        The target's points (seen, and completed where a round body was found), base frame, z up.
    densities_kg_m3 : numpy.ndarray, shape (N,)
        Density of the part each point belongs to.
    table_z_m : float
        Height of the table surface in the base frame.
    config : HoldConfig, optional
    mass_range_kg : (float, float), optional
        The object's catalogue mass range; the estimate is clipped to it.
    density_note : str
        Words on the densities used, for ``MassEstimate.how``.

    Raises
    ------
    InputError
        Without points above the table, or with mismatched shapes.
    """
    cfg = config or HoldConfig()
    pts = np.asarray(points_m, dtype=np.float64)
    rho = np.asarray(densities_kg_m3, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or rho.shape != (len(pts),):
        raise InputError(describe("points_m/densities_kg_m3", "(N, 3) points and (N,) densities",
                                  (pts.shape, rho.shape)))
    keep = np.all(np.isfinite(pts), axis=1) & np.isfinite(rho) & (rho > 0) & (pts[:, 2] > table_z_m)
    pts, rho = pts[keep], rho[keep]
    if not len(pts):
        raise InputError(describe("points_m", "at least one point above the table", 0,
                                  "The target's mask holds no valid depth above the table."))
    cells = np.floor(pts[:, :2] / cfg.voxel_m).astype(np.int64)
    keys, inverse = np.unique(cells, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    top = np.full(len(keys), -np.inf)
    np.maximum.at(top, inverse, pts[:, 2])
    density = np.zeros(len(keys))
    np.add.at(density, inverse, rho)
    density /= np.bincount(inverse, minlength=len(keys))
    height = top - table_z_m
    volume = height * cfg.voxel_m ** 2
    mass = volume * density
    centres = np.column_stack([(keys + 0.5) * cfg.voxel_m, table_z_m + height / 2])
    com = (centres * mass[:, None]).sum(axis=0) / mass.sum()
    total = float(mass.sum())
    how = f"height field of {len(keys)} columns, {total * 1000:.0f} g" + (f" ({density_note})" if density_note else "")
    if mass_range_kg is not None:
        low, high = mass_range_kg
        clipped = float(np.clip(total, low, high))
        if clipped != total:
            how += f", clipped to the catalogue range {low * 1000:.0f}-{high * 1000:.0f} g"
            total = clipped
    return MassEstimate(total, (float(com[0]), float(com[1]), float(com[2])), float(volume.sum()), how)


def local_axis(points_m: NDArray[np.float64], centre_m: NDArray[np.float64], radius_m: float,
               min_elongation: float) -> NDArray[np.float64] | None:
    """The principal axis of the seen points near a grasp: the part's local axis, where it has one.

    Parameters
    ----------
    points_m : numpy.ndarray, shape (N, 3)
        Seen points of the target (any frame; the axis comes back in it).
    centre_m : numpy.ndarray, shape (3,)
        The grasp centre, same frame.
    radius_m : float
        Points within this distance of ``centre_m`` are used.
    min_elongation : float
        Least ratio of the first to the second principal standard deviation.

    Returns
    -------
    numpy.ndarray, shape (3,), or None
        The unit axis (sign arbitrary); None when fewer than :data:`MIN_AXIS_POINTS` points lie in the
        ball or they are not elongated enough (a body's side, a blob).
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    near = pts[np.linalg.norm(pts - np.asarray(centre_m, dtype=np.float64), axis=1) <= radius_m]
    if len(near) < MIN_AXIS_POINTS:
        return None
    spread = near - near.mean(axis=0)
    values, vectors = np.linalg.eigh(spread.T @ spread / len(near))
    if values[2] <= 0 or values[2] < min_elongation ** 2 * max(float(values[1]), 0.0):
        return None
    return np.asarray(vectors[:, 2], dtype=np.float64)


def _yaw_deg(axis_local: NDArray[np.float64] | None) -> float:
    """The closing axis's angle out of the plane normal to ``axis_local`` (0 without an axis, or one too near the
    approach: see :func:`contact_angles_deg`)."""
    if axis_local is None:
        return 0.0
    axis = np.asarray(axis_local, dtype=np.float64) / np.linalg.norm(axis_local)
    if math.hypot(float(axis[1]), float(axis[2])) < MIN_AXIS_SINE:
        return 0.0
    return math.degrees(math.asin(min(abs(float(axis[1])), 1.0)))


def _section_tilt_deg(section: NDArray[np.float64], width_m: float, max_rms_m: float) -> float:
    """The tilt from a 2-D section (approach coordinate first, fingertips at 0; module docstring, step 4)."""
    if len(section) < MIN_SECTION_POINTS:
        return 0.0
    # algebraic circle fit: x^2 + y^2 = 2 a x + 2 b y + c, r^2 = c + a^2 + b^2
    design = np.column_stack([2 * section, np.ones(len(section))])
    (a, b, c), *_ = np.linalg.lstsq(design, (section ** 2).sum(axis=1), rcond=None)
    radius = math.sqrt(max(float(c + a * a + b * b), 0.0))
    if not 0.0 < radius <= MAX_SECTION_RADIUS_SHARE * width_m / 2 or a <= 0:
        return 0.0
    rms = float(np.sqrt(np.mean((np.hypot(section[:, 0] - a, section[:, 1] - b) - radius) ** 2)))
    if rms > max_rms_m:
        return 0.0
    return math.degrees(math.asin(min(float(a) / radius, 1.0)))


def contact_tilt_deg(local_points_m: NDArray[np.float64], width_m: float, gripper: GripperGeometry,
                     max_rms_m: float) -> float:
    """How far a grasp's contacts face back towards the palm, from the section in the pads' slab (step 4).

    The section is the seen points within half a finger's width across the jaws, within the opening (plus
    :data:`SECTION_MARGIN_M`) along the closing axis, from the palm end of the pads to one finger length beyond
    the tips, in the approach-closing plane. An algebraic least-squares circle (``x^2 + y^2 = 2 a x + 2 b y + c``)
    is fitted to it; with centre ``(a, b)`` beyond the tips (``a > 0``), radius ``r`` and an RMS residual within
    ``max_rms_m``, the tilt is ``asin(a / r)``. :func:`contact_angles_deg` cuts the section across the part's
    own axis where it has one.

    Parameters
    ----------
    local_points_m : numpy.ndarray, shape (N, 3)
        The target's seen points in the grasp frame (x approach, fingertips at x = 0; y closing; z across).
    width_m : float
        The grasp's opening.
    gripper : GripperGeometry
    max_rms_m : float
        Largest RMS residual of the fitted circle for the section to count as round.

    Returns
    -------
    float
        ``theta`` in degrees, [0, 90]; 0 when the section is not round, not seen well enough (fewer than
        :data:`MIN_SECTION_POINTS` points), or its centre does not lie beyond the fingertips.
    """
    pts = np.asarray(local_points_m, dtype=np.float64).reshape(-1, 3)
    section = pts[(np.abs(pts[:, 2]) <= gripper.finger_width_m / 2)
                  & (np.abs(pts[:, 1]) <= width_m / 2 + SECTION_MARGIN_M)
                  & (pts[:, 0] >= -gripper.finger_length_m) & (pts[:, 0] <= gripper.finger_length_m)][:, :2]
    return _section_tilt_deg(section, width_m, max_rms_m)


def contact_angles_deg(local_points_m: NDArray[np.float64], width_m: float, gripper: GripperGeometry,
                       max_rms_m: float, axis_local: NDArray[np.float64] | None = None) -> tuple[float, float]:
    """The contact tilt and yaw of a grasp (module docstring, steps 4 and 5).

    Parameters
    ----------
    local_points_m : numpy.ndarray, shape (N, 3)
        The target's seen points in the grasp frame (x approach, fingertips at x = 0; y closing; z across).
    width_m : float
        The grasp's opening.
    gripper : GripperGeometry
    max_rms_m : float
        Largest RMS residual of the section's circle for it to count as round.
    axis_local : numpy.ndarray, shape (3,), optional
        The part's local axis in the grasp frame (:func:`local_axis`), a unit vector. None, or an axis within
        ``asin(MIN_AXIS_SINE)`` of the approach: the section in the pads' slab (:func:`contact_tilt_deg`), no yaw.

    Returns
    -------
    (float, float)
        ``theta`` and ``psi`` in degrees. With an axis the section is the points within half a finger's width of
        the plane through the grasp centre normal to it, in that plane's coordinates (the approach direction
        with its component along the axis removed, and the axis crossed with it), within the opening (plus
        :data:`SECTION_MARGIN_M`) and one finger length either side of the tips; ``psi = asin(|axis_y|)``.
    """
    pts = np.asarray(local_points_m, dtype=np.float64).reshape(-1, 3)
    if axis_local is None:
        return contact_tilt_deg(pts, width_m, gripper, max_rms_m), 0.0
    axis = np.asarray(axis_local, dtype=np.float64) / np.linalg.norm(axis_local)
    along = np.array([1.0, 0.0, 0.0]) - axis[0] * axis  # the approach, made normal to the axis
    if np.linalg.norm(along) < MIN_AXIS_SINE:
        return contact_tilt_deg(pts, width_m, gripper, max_rms_m), 0.0
    along /= np.linalg.norm(along)
    sideways = np.cross(axis, along)
    yaw = _yaw_deg(axis)
    cut = pts[np.abs(pts @ axis) <= gripper.finger_width_m / 2]
    section = np.column_stack([cut @ along, cut @ sideways])
    section = section[(np.abs(section[:, 1]) <= width_m / 2 + SECTION_MARGIN_M)
                      & (np.abs(section[:, 0]) <= gripper.finger_length_m)]
    return _section_tilt_deg(section, width_m, max_rms_m), yaw


def predict_holds(grasps_base: GraspSet, target_points_m: NDArray[np.float64], mass: MassEstimate,
                  gripper: GripperGeometry, config: HoldConfig | None = None) -> tuple[HoldPrediction, ...]:
    """The hold model's verdict per grasp, in input order (see the module docstring).

    Parameters
    ----------
    grasps_base : GraspSet
        Candidates in the base frame (z up).
    target_points_m : numpy.ndarray, shape (N, 3)
        The target's seen points, base frame (for the points between the pads).
    mass : MassEstimate
    gripper : GripperGeometry
        Its grip force, finger length and finger width.
    config : HoldConfig, optional
    """
    cfg = config or HoldConfig()
    pts = np.asarray(target_points_m, dtype=np.float64).reshape(-1, 3)
    com = np.asarray(mass.com_m)
    load = mass.mass_kg * GRAVITY_M_S2
    force = np.array([0.0, 0.0, -load])
    grip = gripper.grip_force_n
    sliding_cap = 2 * cfg.friction_coefficient * grip
    torsion_cap = 2 * cfg.torsional_friction_m * grip
    out = []
    for pose, width in zip(grasps_base.poses, grasps_base.widths_m, strict=True):
        R, centre = pose[:3, :3], pose[:3, 3]
        local = (pts - centre) @ R  # grasp frame: x approach, y closing, z across
        between = ((local[:, 0] >= -gripper.finger_length_m) & (local[:, 0] <= 0.0)
                   & (np.abs(local[:, 1]) <= width / 2 + cfg.voxel_m)
                   & (np.abs(local[:, 2]) <= gripper.finger_width_m / 2))
        jaw = local[between]
        n_jaw = int(len(jaw))
        axis = (None if cfg.axis_radius_m is None
                else local_axis(pts, centre, cfg.axis_radius_m, cfg.axis_min_elongation))
        axis_local = None if axis is None else axis @ R
        if cfg.round_fit_rms_m is None:  # no tilt; the yaw still counts where the part has an axis
            tilt, yaw = 0.0, _yaw_deg(axis_local)
        else:
            tilt, yaw = contact_angles_deg(local, float(width), gripper, cfg.round_fit_rms_m, axis_local)
        # the friction usable against a load once the contact faces back by ``tilt`` and meets the part at a pad's
        # edge, yawed by ``yaw`` (module docstring, steps 4 and 5)
        usable = (math.tan(max(math.atan(cfg.friction_coefficient) - math.radians(tilt + yaw), 0.0))
                  / cfg.friction_coefficient)
        r = com - centre
        tau = np.cross(r, force) @ R  # torque in grasp axes
        torsion = abs(float(tau[1]))
        # tipping in the pads' plane: the two pads, ``width`` apart, resist it with opposed friction forces (a couple
        # mu N width) and with the normal force shifted across each contact patch (2 N e; e the patch's half extent
        # across the tipping axis: across z for a torque about the approach, along the approach for one about z)
        half_z = min(float(np.ptp(jaw[:, 2])) / 2 if n_jaw else 0.0, gripper.finger_width_m / 2)
        half_x = min(float(np.ptp(jaw[:, 0])) / 2 if n_jaw else 0.0, gripper.finger_length_m / 2)
        tip_x, tip_z = abs(float(tau[0])), abs(float(tau[2]))
        tipping = math.hypot(tip_x, tip_z)
        couple = usable * cfg.friction_coefficient * grip * float(width)
        cap_x, cap_z = couple + 2 * grip * half_z, couple + 2 * grip * half_x
        # the capacity along the load's own direction in the pads' plane (an ellipse through the two axes' capacities)
        tipping_cap = (tipping / math.hypot(tip_x / max(cap_x, 1e-9), tip_z / max(cap_z, 1e-9)) if tipping > 0
                       else min(cap_x, cap_z))
        slide_cap, twist_cap = usable * sliding_cap, usable * torsion_cap
        ratios = {"sliding": slide_cap / load if load > 0 else math.inf,
                  "torsion": twist_cap / torsion if torsion > 1e-12 else math.inf,
                  "tipping": tipping_cap / tipping if tipping > 1e-12 else math.inf}
        limiting = min(ratios, key=ratios.__getitem__)
        margin = ratios[limiting]
        offset = float(np.linalg.norm(r))
        if n_jaw < cfg.min_jaw_points:
            holds, limiting = False, "contact"
            reason = (f"{n_jaw} seen points between the pads, fewer than min_jaw_points {cfg.min_jaw_points}: "
                      "the jaws may close on nothing")
        else:
            holds = margin >= cfg.min_margin
            loads = {"sliding": f"weight {load:.2f} N vs {slide_cap:.0f} N of friction",
                     "torsion": f"torsion {torsion:.3f} N m vs {twist_cap:.3f} N m",
                     "tipping": f"tipping {tipping:.3f} N m vs {tipping_cap:.3f} N m"}[limiting]
            reason = (f"{'holds' if holds else 'slips'}: margin {min(margin, MARGIN_CAP):.2f} "
                      f"({'at least' if holds else 'below'} min_margin {cfg.min_margin:g}), {loads}, "
                      f"centre of mass {offset * 100:.1f} cm away")
            facing = [f"contacts face back {tilt:.0f} deg towards the palm (a round section centred beyond the "
                      "fingertips)"] if tilt > 0 else []
            facing += [f"the closing axis is yawed {yaw:.0f} deg off the part's axis (the pads meet it at an edge)"
                       ] if yaw >= 0.5 else []
            if facing:
                reason += f"; {' and '.join(facing)}: {usable:.2f} of the friction usable"
        out.append(HoldPrediction(holds, margin, limiting, offset, load, torsion, tipping, slide_cap, twist_cap,
                                  tipping_cap, n_jaw, reason, tilt, yaw))
    return tuple(out)


def densities_for(labels: NDArray[np.int64], part_densities: Mapping[int, tuple[str, float]],
                  default_kg_m3: float) -> tuple[NDArray[np.float64], str]:
    """Per-point density from each point's part.

    Parameters
    ----------
    labels : numpy.ndarray of int, shape (N,)
        Each point's part index (-1: no part).
    part_densities : mapping of int to (str, float)
        Part index -> (the part's name, its density in kg/m3), for the parts whose density is known.
    default_kg_m3 : float
        Density of every other point.

    Returns
    -------
    densities : numpy.ndarray, shape (N,)
    words : str
        The densities used, for :attr:`MassEstimate.how`.
    """
    out = np.full(len(labels), float(default_kg_m3))
    used: dict[str, float] = {}
    for index, (part, value) in part_densities.items():
        out[labels == index] = value
        used[part] = value
    words = ", ".join(f"{p} {v:g} kg/m3" for p, v in used.items())
    return out, (f"{words}; else {default_kg_m3:g} kg/m3" if words else f"{default_kg_m3:g} kg/m3 throughout")


def target_hold_model(observation: Observation, target_mask: NDArray[np.bool_], parts: Candidates | None,
                      part_densities: Mapping[int, tuple[str, float]], default_density_kg_m3: float,
                      mass_range_kg: tuple[float, float] | None, round_body: bool, table_z_m: float,
                      grasps_base: GraspSet, gripper: GripperGeometry, config: HoldConfig | None = None
                      ) -> tuple[MassEstimate, tuple[HoldPrediction, ...]] | None:
    """The hold model for the target seen in ``observation`` (see the module docstring).

    Parameters
    ----------
    observation : Observation
    target_mask : numpy.ndarray of bool, shape (H, W)
        The target object's pixels.
    parts : Candidates, optional
        Part masks of the target (a pixel in several takes the first).
    part_densities : mapping of int to (str, float)
        A part's index in ``parts`` -> (its name, its density in kg/m3), where known (the pipeline reads them
        from :data:`tograsp.reasoning.knowledge.PART_DENSITIES`).
    default_density_kg_m3 : float
        Density of the rest; ``config.default_density_kg_m3`` replaces it when set.
    mass_range_kg : (float, float) or None
        The object's catalogue mass range, to clip the estimate to.
    round_body : bool
        Whether the object may be a round body standing on the table (an upright container): its hidden back
        is then completed by symmetry where the slices are round.
    table_z_m : float
        Table height, base frame.
    grasps_base : GraspSet
        Candidates, base frame.
    gripper : GripperGeometry
    config : HoldConfig, optional

    Returns
    -------
    (MassEstimate, tuple of HoldPrediction) or None
        None when the mask holds no valid depth above the table.
    """
    from tograsp.core.pointcloud import Plane
    from tograsp.grasping.completion import completion_points, fit_round_bodies

    cfg = config or HoldConfig()
    valid = target_mask & observation.valid_depth
    if not valid.any():
        return None
    rows, cols = np.nonzero(valid)
    points = transform_points(observation.T_base_from_cam, depth_to_points(observation.depth_m, observation.K, valid))
    labels = np.full(len(points), -1, dtype=np.int64)
    if parts is not None:
        for k in range(len(parts)):
            hit = parts.masks[k][rows, cols] & (labels < 0)
            labels[hit] = k
    above = points[:, 2] > table_z_m
    points, labels = points[above], labels[above]
    if not len(points):
        return None
    default = cfg.default_density_kg_m3 if cfg.default_density_kg_m3 is not None else default_density_kg_m3
    density, note = densities_for(labels, part_densities, default)
    solid, solid_density = points, density
    if round_body:  # a round body's hidden back counts in its mass
        table = Plane(np.array([0.0, 0.0, 1.0]), -float(table_z_m))
        bodies = fit_round_bodies(points, np.zeros(len(points), dtype=np.int64), table, cfg.voxel_m)
        extra = [completion_points(body, cfg.voxel_m)[0] for body in bodies]
        if extra and sum(len(e) for e in extra):
            added = np.concatenate(extra)
            solid = np.vstack([points, added])
            solid_density = np.concatenate([density, np.full(len(added), default)])
            note += f"; {len(added)} points completed on a round body"
    mass = estimate_mass(solid, solid_density, table_z_m, cfg, mass_range_kg, note)
    return mass, predict_holds(grasps_base, points, mass, gripper, cfg)
