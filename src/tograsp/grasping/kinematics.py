"""Arm feasibility: Denavit-Hartenberg forward kinematics and numeric inverse kinematics.

The reachability gate (:mod:`tograsp.grasping.reachability`) is a cheap box test; this
module answers the harder question the structured-critic paper leaves open ("execution
feasibility": large wrist rotations, workspace limits, whole-arm constraints): can a
given arm actually put its tool at the grasp *and* at the pre-grasp above it, with
every joint inside its limits? Only numpy and scipy are used.

Frames and conventions
----------------------
* ``base_link`` (:attr:`ArmModel.base_frame`): the robot base frame the grasps are
  expressed in (z up). ``T_base_from_arm_base`` places the first DH frame in it.
* DH frames: standard DH (``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``) or, with
  ``modified_dh=True``, Craig's modified DH (``A_i = Rx(alpha_{i-1}) Tx(a_{i-1})
  Rz(theta_i) Tz(d_i)``, the row ``i`` of :attr:`ArmModel.a_m` / ``alpha_rad`` then holds
  ``a_{i-1}`` / ``alpha_{i-1}``). ``theta_i = q_i + theta_offset_i``.
* flange: the tool mounting flange, ``T_last_from_flange`` after the last DH frame;
  z points out of the flange.
* TCP (tool) frame: **z approach** (palm -> fingertips), **y closing**, ``x = y cross z``,
  origin at the fingertip centre. ``T_flange_from_tcp`` places it on the flange; the
  identity means "the TCP is the flange". :func:`flange_from_tcp` builds it from a
  gripper's ``tcp_from_base_m`` (see :class:`tograsp.core.gripper.GripperGeometry`).
* The library grasp frame (:mod:`tograsp.core.grasps`) is **x approach**, y closing,
  origin at the fingertip centre. It differs from the TCP frame by a fixed rotation,
  :data:`T_GRASP_FROM_TCP` (TCP z = grasp x, TCP y = grasp y, TCP x = -grasp z), so
  ``T_base_from_tcp = T_base_from_grasp @ T_GRASP_FROM_TCP`` and
  ``T_base_from_flange = T_base_from_tcp @ inv(T_flange_from_tcp)``.
* Joint vectors ``q`` are in radians, shape ``(n,)``; joints are numbered from 1 in
  messages ("joint 3 at limit").
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.geometry import check_finite, check_transform, invert_transform
from tograsp.core.grasps import GraspSet

__all__ = [
    "T_GRASP_FROM_TCP",
    "ArmModel",
    "IKConfig",
    "IKResult",
    "ArmFeasibilityConfig",
    "FeasibilityResult",
    "ARM_PRESETS",
    "arm_preset",
    "flange_from_tcp",
    "tcp_poses_from_grasps",
    "flange_poses_from_grasps",
    "forward_kinematics",
    "jacobian",
    "solve_ik",
    "check_arm_feasibility",
]

logger = logging.getLogger(__name__)

#: ``T_grasp_from_tcp``: the TCP frame (z approach, y closing) in the library grasp frame
#: (x approach, y closing). Pure rotation; both origins are the fingertip centre.
T_GRASP_FROM_TCP: NDArray[np.float64] = np.array(
    [[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
T_GRASP_FROM_TCP.flags.writeable = False

_PIN_ATOL = 1e-9
_MAX_DAMPING = 1e6


def _readonly(array: NDArray) -> NDArray:
    array.flags.writeable = False
    return array


def _rot_z(angle_rad: float) -> NDArray[np.float64]:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    transform = np.eye(4)
    transform[:2, :2] = [[c, -s], [s, c]]
    return transform


def _trans_z(d_m: float) -> NDArray[np.float64]:
    transform = np.eye(4)
    transform[2, 3] = d_m
    return transform


# ----------------------------------------------------------------------------------------------------------------------
# Arm model
# ----------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ArmModel:
    """A serial arm of n revolute joints described by DH parameters.

    Attributes
    ----------
    name : str
        Preset or user name.
    a_m : numpy.ndarray, shape (n,)
        Link lengths in metres (standard DH: ``a_i``; modified DH: ``a_{i-1}``).
    d_m : numpy.ndarray, shape (n,)
        Link offsets along z in metres.
    alpha_rad : numpy.ndarray, shape (n,)
        Link twists in radians (standard DH: ``alpha_i``; modified DH: ``alpha_{i-1}``).
    theta_offset_rad : numpy.ndarray, shape (n,)
        Added to the joint angle: ``theta_i = q_i + theta_offset_i`` (radians).
    joint_lower_rad, joint_upper_rad : numpy.ndarray, shape (n,)
        Joint limits in radians, ``lower < upper``.
    modified_dh : bool
        False for standard (distal) DH, True for Craig's modified (proximal) DH.
    T_base_from_arm_base : numpy.ndarray, shape (4, 4)
        Mount: the arm's first DH frame in :attr:`base_frame` (identity when the grasps'
        base frame is the arm's own base).
    T_last_from_flange : numpy.ndarray, shape (4, 4)
        Fixed transform from the last DH frame to the flange (Panda: 0.107 m along z).
    T_flange_from_tcp : numpy.ndarray, shape (4, 4)
        The tool: the TCP frame (z approach, y closing, origin at the fingertip centre)
        in the flange frame; identity = no tool. See :func:`flange_from_tcp`.
    base_frame : str
        Name of the frame :attr:`T_base_from_arm_base` maps into; grasps must be in it.
    source : str
        Where the numbers come from (provenance for the decision record).
    """

    name: str
    a_m: NDArray[np.float64]
    d_m: NDArray[np.float64]
    alpha_rad: NDArray[np.float64]
    theta_offset_rad: NDArray[np.float64]
    joint_lower_rad: NDArray[np.float64]
    joint_upper_rad: NDArray[np.float64]
    modified_dh: bool = False
    T_base_from_arm_base: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    T_last_from_flange: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    T_flange_from_tcp: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    base_frame: str = "base_link"
    source: str = ""

    def __post_init__(self) -> None:
        a = check_finite(self.a_m, "a_m", (None,))
        n = len(a)
        if n < 1:
            raise InputError(describe("a_m", "at least one joint", "an empty array"))
        arrays = {"a_m": a}
        for name in ("d_m", "alpha_rad", "theta_offset_rad", "joint_lower_rad", "joint_upper_rad"):
            value = check_finite(getattr(self, name), name, (None,))
            if len(value) != n:
                raise InputError(describe(name, f"{n} entries (one per joint, like a_m)", f"{len(value)} entries",
                                          "Give every DH column and both limit vectors for every joint."))
            arrays[name] = value
        bad = np.flatnonzero(arrays["joint_lower_rad"] >= arrays["joint_upper_rad"])
        if bad.size:
            i = int(bad[0])
            upper = arrays["joint_upper_rad"][i]
            raise InputError(describe(f"joint_lower_rad[{i}]", f"< joint_upper_rad[{i}] = {upper:g}",
                                      arrays["joint_lower_rad"][i], "Limits are (lower, upper) in radians."))
        for name, value in arrays.items():
            object.__setattr__(self, name, _readonly(value))
        for name in ("T_base_from_arm_base", "T_last_from_flange", "T_flange_from_tcp"):
            object.__setattr__(self, name, _readonly(check_transform(getattr(self, name), name)))

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return int(len(self.a_m))

    def with_tool(self, T_flange_from_tcp: ArrayLike) -> ArmModel:
        """A copy of the arm with another tool (``T_flange_from_tcp``, (4, 4))."""
        return dataclasses.replace(self, T_flange_from_tcp=np.asarray(T_flange_from_tcp, dtype=float))

    def with_mount(self, T_base_from_arm_base: ArrayLike, base_frame: str | None = None) -> ArmModel:
        """A copy of the arm mounted at ``T_base_from_arm_base`` (4, 4) in ``base_frame``."""
        return dataclasses.replace(self, T_base_from_arm_base=np.asarray(T_base_from_arm_base, dtype=float),
                                   base_frame=self.base_frame if base_frame is None else base_frame)


def _deg(values: list[float]) -> NDArray[np.float64]:
    return np.deg2rad(np.asarray(values, dtype=float))


def _ur5e() -> ArmModel:
    pi = np.pi
    return ArmModel(
        name="ur5e",
        a_m=np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]),
        d_m=np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]),
        alpha_rad=np.array([pi / 2, 0.0, 0.0, pi / 2, -pi / 2, 0.0]),
        theta_offset_rad=np.zeros(6),
        joint_lower_rad=np.full(6, -2 * pi),
        joint_upper_rad=np.full(6, 2 * pi),
        source="Universal Robots, 'DH parameters for calculations of kinematics and dynamics' (UR5e, standard DH); "
               "limits +-360 deg on every joint (the elbow is further limited by self-collision, not modelled).",
    )


def _tm5_700() -> ArmModel:
    pi = np.pi
    return ArmModel(
        name="tm5_700",
        a_m=np.array([0.0, 0.329, 0.3115, 0.0, 0.0, 0.0]),
        d_m=np.array([0.1452, 0.0, 0.0, -0.1223, 0.106, 0.1144]),
        alpha_rad=np.array([-pi / 2, 0.0, 0.0, pi / 2, pi / 2, 0.0]),
        theta_offset_rad=np.array([0.0, -pi / 2, 0.0, pi / 2, 0.0, 0.0]),
        joint_lower_rad=_deg([-270, -180, -155, -180, -180, -270]),
        joint_upper_rad=_deg([270, 180, 155, 180, 180, 270]),
        source="Techman TM5-700, standard DH approximated from public data sheets and community models "
               "(d1 0.1451-0.1452, d4 -0.1222..-0.1223, d6 0.1132-0.1144 in different sources); "
               "not verified against the controller's calibrated kinematics.",
    )


def _panda() -> ArmModel:
    pi = np.pi
    return ArmModel(
        name="panda",
        a_m=np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]),
        d_m=np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]),
        alpha_rad=np.array([0.0, -pi / 2, pi / 2, pi / 2, -pi / 2, pi / 2, pi / 2]),
        theta_offset_rad=np.zeros(7),
        joint_lower_rad=np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]),
        joint_upper_rad=np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]),
        modified_dh=True,
        T_last_from_flange=_trans_z(0.107),
        source="Franka Emika, 'Robot and interface specifications' (modified DH, Craig); flange d = 0.107 m.",
    )


#: Built-in arms: ``"ur5e"``, ``"tm5_700"`` (approximate) and ``"panda"`` (7-DoF, modified DH).
ARM_PRESETS: dict[str, ArmModel] = {"ur5e": _ur5e(), "tm5_700": _tm5_700(), "panda": _panda()}


def arm_preset(name: str) -> ArmModel:
    """Look up an arm preset by name.

    Raises
    ------
    InputError
        If ``name`` is not a preset; the message lists the choices.
    """
    try:
        return ARM_PRESETS[name]
    except KeyError:
        raise InputError(describe("arm", f"one of {sorted(ARM_PRESETS)}", repr(name),
                                  "Or build an ArmModel from your robot's DH table.")) from None


# ----------------------------------------------------------------------------------------------------------------------
# Tool / grasp frame helpers
# ----------------------------------------------------------------------------------------------------------------------


def flange_from_tcp(tcp_from_base_m: float, flange_yaw_rad: float = 0.0) -> NDArray[np.float64]:
    """``T_flange_from_tcp`` for a gripper mounted on the flange.

    Parameters
    ----------
    tcp_from_base_m : float
        Distance in metres along the flange z axis from the flange to the fingertip
        centre (:attr:`GripperGeometry.tcp_from_base_m`).
    flange_yaw_rad : float, optional
        Rotation of the gripper about the flange z axis: the angle from the flange y
        axis to the gripper's closing axis (Franka hand: ``-pi / 4``).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ``Rz(flange_yaw_rad) @ Tz(tcp_from_base_m)``.
    """
    if not np.isfinite(tcp_from_base_m) or tcp_from_base_m < 0:
        raise InputError(describe("tcp_from_base_m", "a distance >= 0 in metres", tcp_from_base_m,
                                  "Use GripperGeometry.tcp_from_base_m of your gripper."))
    if not np.isfinite(flange_yaw_rad):
        raise InputError(describe("flange_yaw_rad", "a finite angle in radians", flange_yaw_rad))
    return _rot_z(float(flange_yaw_rad)) @ _trans_z(float(tcp_from_base_m))


def tcp_poses_from_grasps(poses: ArrayLike) -> NDArray[np.float64]:
    """Convert library grasp poses (x approach) to TCP poses (z approach).

    Parameters
    ----------
    poses : array_like, shape (4, 4) or (N, 4, 4)
        ``T_frame_from_grasp`` in the library grasp frame.

    Returns
    -------
    numpy.ndarray, same shape
        ``T_frame_from_tcp = T_frame_from_grasp @ T_GRASP_FROM_TCP`` (same origin).
    """
    array = np.asarray(poses, dtype=np.float64)
    if array.shape[-2:] != (4, 4) or array.ndim not in (2, 3):
        raise InputError(describe("poses", "shape (4, 4) or (N, 4, 4)", f"shape {array.shape}"))
    return array @ T_GRASP_FROM_TCP


def flange_poses_from_grasps(poses: ArrayLike, tcp_from_base_m: float,
                             flange_yaw_rad: float = 0.0) -> NDArray[np.float64]:
    """The flange poses that put a gripper's fingertip centre on the given grasps.

    Parameters
    ----------
    poses : array_like, shape (4, 4) or (N, 4, 4)
        ``T_base_from_grasp`` in the library grasp frame (x approach, y closing).
    tcp_from_base_m : float
        Flange-to-fingertip-centre distance in metres (``GripperGeometry.tcp_from_base_m``).
    flange_yaw_rad : float, optional
        Gripper rotation about the flange z axis (see :func:`flange_from_tcp`).

    Returns
    -------
    numpy.ndarray, same shape
        ``T_base_from_flange = T_base_from_grasp @ T_GRASP_FROM_TCP @ inv(T_flange_from_tcp)``:
        the flange sits ``tcp_from_base_m`` behind the fingertip centre along the approach.
    """
    return tcp_poses_from_grasps(poses) @ invert_transform(flange_from_tcp(tcp_from_base_m, flange_yaw_rad))


# ----------------------------------------------------------------------------------------------------------------------
# Forward kinematics and Jacobian
# ----------------------------------------------------------------------------------------------------------------------


def _dh_batch(arm: ArmModel, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """(B, n, 4, 4) joint transforms for joint vectors q (B, n)."""
    theta = q + arm.theta_offset_rad
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(arm.alpha_rad), np.sin(arm.alpha_rad)
    a, d = arm.a_m, arm.d_m
    out = np.zeros(q.shape + (4, 4))
    out[..., 3, 3] = 1.0
    if arm.modified_dh:
        out[..., 0, 0], out[..., 0, 1], out[..., 0, 3] = ct, -st, a
        out[..., 1, 0], out[..., 1, 1], out[..., 1, 2], out[..., 1, 3] = st * ca, ct * ca, -sa, -sa * d
        out[..., 2, 0], out[..., 2, 1], out[..., 2, 2], out[..., 2, 3] = st * sa, ct * sa, ca, ca * d
    else:
        out[..., 0, 0], out[..., 0, 1], out[..., 0, 2], out[..., 0, 3] = ct, -st * ca, st * sa, a * ct
        out[..., 1, 0], out[..., 1, 1], out[..., 1, 2], out[..., 1, 3] = st, ct * ca, -ct * sa, a * st
        out[..., 2, 1], out[..., 2, 2], out[..., 2, 3] = sa, ca, d
    return out


def _fk_batch(arm: ArmModel, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """TCP poses (B, 4, 4) and geometric Jacobians (B, 6, n) in the base frame."""
    joints = _dh_batch(arm, q)
    b, n = q.shape
    frames = np.empty((b, n + 1, 4, 4))
    frames[:, 0] = arm.T_base_from_arm_base
    for i in range(n):
        frames[:, i + 1] = frames[:, i] @ joints[:, i]
    tcp = frames[:, n] @ (arm.T_last_from_flange @ arm.T_flange_from_tcp)
    axis_frames = frames[:, 1:] if arm.modified_dh else frames[:, :-1]
    z = axis_frames[:, :, :3, 2]
    origins = axis_frames[:, :, :3, 3]
    jac = np.empty((b, 6, n))
    jac[:, :3] = np.cross(z, tcp[:, None, :3, 3] - origins).transpose(0, 2, 1)
    jac[:, 3:] = z.transpose(0, 2, 1)
    return tcp, jac


def _check_q(arm: ArmModel, q: ArrayLike, name: str = "q") -> NDArray[np.float64]:
    array = check_finite(q, name)
    if array.ndim not in (1, 2) or array.shape[-1] != arm.n_joints:
        raise InputError(describe(name, f"shape ({arm.n_joints},) or (B, {arm.n_joints}) for {arm.name}",
                                  f"shape {array.shape}", "Give one angle in radians per joint."))
    return array


def forward_kinematics(arm: ArmModel, q: ArrayLike) -> NDArray[np.float64]:
    """Pose of the TCP (the flange when the arm has no tool) in the base frame.

    Parameters
    ----------
    arm : ArmModel
        The arm.
    q : array_like, shape (n,) or (B, n)
        Joint angles in radians (limits are not checked here).

    Returns
    -------
    numpy.ndarray, shape (4, 4) or (B, 4, 4)
        ``T_base_from_tcp = T_base_from_arm_base @ A_1 ... A_n @ T_last_from_flange @ T_flange_from_tcp``.
    """
    array = _check_q(arm, q)
    tcp, _ = _fk_batch(arm, np.atleast_2d(array))
    return tcp[0] if array.ndim == 1 else tcp


def jacobian(arm: ArmModel, q: ArrayLike) -> NDArray[np.float64]:
    """Geometric Jacobian of the TCP in the base frame.

    Parameters
    ----------
    arm : ArmModel
        The arm.
    q : array_like, shape (n,)
        Joint angles in radians.

    Returns
    -------
    numpy.ndarray, shape (6, n)
        Rows 0-2: linear velocity of the TCP origin (m/rad); rows 3-5: angular
        velocity (rad/rad), both in the base frame.
    """
    array = _check_q(arm, q)
    if array.ndim != 1:
        raise InputError(describe("q", f"shape ({arm.n_joints},)", f"shape {array.shape}"))
    _, jac = _fk_batch(arm, array[None])
    return jac[0]


# ----------------------------------------------------------------------------------------------------------------------
# Inverse kinematics
# ----------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IKConfig:
    """Settings of the damped least-squares (Levenberg-Marquardt) IK solver.

    Attributes
    ----------
    max_iterations : int
        Iterations of the batched solver (all seeds step together).
    position_tolerance_m : float
        Largest TCP position error in metres that counts as success (default 1 mm).
    orientation_tolerance_rad : float
        Largest TCP rotation error (angle of ``R_target R^T``) in radians that counts as success.
    n_restarts : int
        Random seeds tried besides the first one (``q_seed``, or the joint-range centre).
    seed : int
        Seed of the random generator for the restart seeds; the same call always gives
        the same answer.
    damping : float
        Initial Levenberg-Marquardt damping lambda (adapted per seed).
    orientation_weight_m : float
        Metres per radian: weight of the rotation error against the position error in
        the least-squares cost.
    max_step_rad : float
        Largest change of any joint in one iteration, in radians.
    joint_limit_margin_rad : float
        Solutions are kept this far (radians) inside every joint limit.
    """

    max_iterations: int = 150
    position_tolerance_m: float = 1e-3
    orientation_tolerance_rad: float = 0.01
    n_restarts: int = 7
    seed: int = 0
    damping: float = 1e-2
    orientation_weight_m: float = 0.2
    max_step_rad: float = 0.5
    joint_limit_margin_rad: float = 0.0

    def __post_init__(self) -> None:
        for name, minimum in (("max_iterations", 1), ("n_restarts", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
                raise ConfigError(describe(f"IKConfig.{name}", f"an integer >= {minimum}", repr(value)))
        for name in ("position_tolerance_m", "orientation_tolerance_rad", "damping", "orientation_weight_m",
                     "max_step_rad"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(describe(f"IKConfig.{name}", "a positive finite number", repr(value)))
        if not np.isfinite(self.joint_limit_margin_rad) or self.joint_limit_margin_rad < 0:
            raise ConfigError(describe("IKConfig.joint_limit_margin_rad", "an angle >= 0 in radians",
                                       repr(self.joint_limit_margin_rad)))


@dataclass(frozen=True, eq=False)
class IKResult:
    """Outcome of one IK solve.

    Attributes
    ----------
    success : bool
        True only if both residuals are within the tolerances of the config used.
    q : numpy.ndarray, shape (n,)
        The best joint vector found (radians, inside the limits); meaningful as a
        solution only when ``success``.
    position_residual_m : float
        TCP position error of ``q`` in metres.
    orientation_residual_rad : float
        TCP rotation error of ``q`` in radians.
    iterations : int
        Solver iterations run (warm-start and restart rounds together).
    reason : str or None
        Why it failed (None on success), e.g.
        ``"IK did not converge (position residual 4.2 mm > 1 mm); joint 3 at limit"``.
    """

    success: bool
    q: NDArray[np.float64]
    position_residual_m: float
    orientation_residual_rad: float
    iterations: int
    reason: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", _readonly(np.array(self.q, dtype=np.float64)))


def _pose_error(tcp: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    """(B, 6) error [p_target - p, rotvec(R_target R^T)] in the base frame."""
    error = np.empty((len(tcp), 6))
    error[:, :3] = target[:3, 3] - tcp[:, :3, 3]
    error[:, 3:] = Rotation.from_matrix(target[:3, :3] @ tcp[:, :3, :3].transpose(0, 2, 1)).as_rotvec()
    return error


def _limits(arm: ArmModel, margin: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lower, upper = arm.joint_lower_rad + margin, arm.joint_upper_rad - margin
    if np.any(lower >= upper):
        raise ConfigError(describe("IKConfig.joint_limit_margin_rad",
                                   f"less than half the narrowest joint range of {arm.name}", margin))
    return lower, upper


def _seeds(arm: ArmModel, q_seed: NDArray[np.float64] | None, config: IKConfig,
           lower: NDArray[np.float64], upper: NDArray[np.float64]) -> NDArray[np.float64]:
    # Random seeds cover one turn per joint: more is the same configuration modulo 2 pi.
    low, high = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    low, high = np.where(low < high, low, lower), np.where(low < high, high, upper)
    first = np.clip(q_seed, lower, upper) if q_seed is not None else (low + high) / 2
    rng = np.random.default_rng(config.seed)
    return np.vstack([first[None], rng.uniform(low, high, (config.n_restarts, arm.n_joints))])


def _failure_reason(position_m: float, orientation_rad: float, q: NDArray[np.float64],
                    lower: NDArray[np.float64], upper: NDArray[np.float64], config: IKConfig) -> str:
    parts = []
    if position_m > config.position_tolerance_m:
        parts.append(f"position residual {position_m * 1e3:.1f} mm > {config.position_tolerance_m * 1e3:g} mm")
    if orientation_rad > config.orientation_tolerance_rad:
        parts.append(f"orientation residual {orientation_rad:.3f} rad > {config.orientation_tolerance_rad:g} rad")
    reason = f"IK did not converge ({', '.join(parts)})"
    pinned = np.flatnonzero((np.abs(q - lower) <= _PIN_ATOL) | (np.abs(q - upper) <= _PIN_ATOL)) + 1
    if pinned.size:
        joints = ", ".join(str(int(j)) for j in pinned)
        reason += f"; joint{'s' if pinned.size > 1 else ''} {joints} at limit"
    return reason


def solve_ik(arm: ArmModel, T_base_from_target: ArrayLike, q_seed: ArrayLike | None = None,
             config: IKConfig | None = None) -> IKResult:
    """Joint angles that put the arm's TCP on a target pose.

    Damped least squares (Levenberg-Marquardt with per-seed adaptive damping) on the
    6-D pose error ``[p_target - p, rotvec(R_target R^T)]`` (base frame), run on
    ``1 + n_restarts`` deterministic seeds at once (the first is ``q_seed`` or the centre
    of the joint ranges, the rest are drawn from ``config.seed``); every step is clamped
    to the joint limits (shrunk by ``joint_limit_margin_rad``). It stops as soon as one
    seed is within both tolerances. With ``q_seed`` the warm start is solved alone first
    and the random seeds run only if it fails. Success is never reported with a residual
    above tolerance.

    Parameters
    ----------
    arm : ArmModel
        The arm (its tool ``T_flange_from_tcp`` defines which frame is placed).
    T_base_from_target : array_like, shape (4, 4)
        Desired ``T_base_from_tcp`` in ``arm.base_frame``, metres.
    q_seed : array_like, shape (n,), optional
        Warm start in radians (clipped into the limits). If it does not converge on its
        own, the converged restart closest to ``q_seed`` is returned.
    config : IKConfig, optional
        Solver settings.

    Returns
    -------
    IKResult
        The solution or the best failed attempt, with its residuals and the reason.

    Raises
    ------
    InputError
        If the target is not a rigid transform or ``q_seed`` has the wrong shape.
    """
    config = config or IKConfig()
    target = check_transform(T_base_from_target, "T_base_from_target", atol=1e-5)
    seed_vector = None
    if q_seed is not None:
        seed_vector = _check_q(arm, q_seed, "q_seed")
        if seed_vector.ndim != 1:
            raise InputError(describe("q_seed", f"shape ({arm.n_joints},)", f"shape {seed_vector.shape}"))
    lower, upper = _limits(arm, config.joint_limit_margin_rad)
    seeds = _seeds(arm, seed_vector, config, lower, upper)
    iterations = 0
    if seed_vector is not None:
        # Warm start alone first, so that a nearby solution (the same arm branch) wins
        # over a random seed that happens to converge in fewer iterations.
        q, error, cost, iterations = _levenberg_marquardt(arm, target, seeds[:1], config, lower, upper)
        if _converged(error, config).any():
            return IKResult(True, q[0], *_residuals(error[0]), iterations)
        seeds = seeds[1:]
        if not len(seeds):
            reason = _failure_reason(*_residuals(error[0]), q[0], lower, upper, config)
            return IKResult(False, q[0], *_residuals(error[0]), iterations, reason)
        warm = (q, error, cost)
    q, error, cost, more = _levenberg_marquardt(arm, target, seeds, config, lower, upper)
    iterations += more
    if seed_vector is not None:
        q, error, cost = (np.concatenate([a, b]) for a, b in zip(warm, (q, error, cost), strict=True))

    converged = np.flatnonzero(_converged(error, config))
    if converged.size:
        if seed_vector is not None:
            best = int(converged[np.argmin(np.linalg.norm(q[converged] - seed_vector, axis=1))])
        else:
            best = int(converged[np.argmin(cost[converged])])
        return IKResult(True, q[best], *_residuals(error[best]), iterations)
    best = int(np.argmin(cost))
    reason = _failure_reason(*_residuals(error[best]), q[best], lower, upper, config)
    logger.debug("IK for %s failed after %d iterations: %s", arm.name, iterations, reason)
    return IKResult(False, q[best], *_residuals(error[best]), iterations, reason)


def _converged(error: NDArray[np.float64], config: IKConfig) -> NDArray[np.bool_]:
    return ((np.linalg.norm(error[:, :3], axis=1) <= config.position_tolerance_m)
            & (np.linalg.norm(error[:, 3:], axis=1) <= config.orientation_tolerance_rad))


def _residuals(error: NDArray[np.float64]) -> tuple[float, float]:
    return float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))


def _levenberg_marquardt(arm: ArmModel, target: NDArray[np.float64], seeds: NDArray[np.float64], config: IKConfig,
                         lower: NDArray[np.float64], upper: NDArray[np.float64]
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]:
    """Batched damped least squares from seeds (B, n); returns q, error (B, 6), cost (B,), iterations.

    Stops when any seed is within tolerance, all seeds have stalled, or after
    ``config.max_iterations``.
    """
    q = seeds.copy()
    weights = np.array([1.0, 1.0, 1.0] + [config.orientation_weight_m] * 3)
    eye = np.eye(arm.n_joints)
    tcp, jac = _fk_batch(arm, q)
    error = _pose_error(tcp, target)
    cost = np.sum((weights * error) ** 2, axis=1)
    damping = np.full(len(q), config.damping)
    iterations = 0
    while iterations < config.max_iterations:
        if _converged(error, config).any() or np.all(damping >= _MAX_DAMPING):
            break
        iterations += 1
        weighted_jac = weights[None, :, None] * jac
        hessian = weighted_jac.transpose(0, 2, 1) @ weighted_jac
        gradient = np.einsum("bji,bj->bi", weighted_jac, weights * error)
        step = np.linalg.solve(hessian + damping[:, None, None] * eye, gradient[..., None])[..., 0]
        largest = np.max(np.abs(step), axis=1, keepdims=True)
        step *= np.minimum(1.0, config.max_step_rad / np.maximum(largest, 1e-12))
        q_new = np.clip(q + step, lower, upper)
        tcp_new, jac_new = _fk_batch(arm, q_new)
        error_new = _pose_error(tcp_new, target)
        cost_new = np.sum((weights * error_new) ** 2, axis=1)
        accept = cost_new < cost
        q[accept], jac[accept] = q_new[accept], jac_new[accept]
        error[accept], cost[accept] = error_new[accept], cost_new[accept]
        damping = np.where(accept, np.maximum(damping * 0.3, 1e-9), np.minimum(damping * 4.0, _MAX_DAMPING))
    return q, error, cost, iterations


# ----------------------------------------------------------------------------------------------------------------------
# Grasp feasibility
# ----------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmFeasibilityConfig:
    """Settings of :func:`check_arm_feasibility`.

    Attributes
    ----------
    ik : IKConfig
        Solver settings, used for the grasp and the pre-grasp.
    pregrasp_offset_m : float
        The pre-grasp is the grasp moved back by this many metres along -approach.
    flange_yaw_rad : float
        Gripper rotation about the flange z axis (see :func:`flange_from_tcp`); used
        only when a ``gripper_tcp_from_base_m`` is given.
    max_joint_change_rad : float or None
        If set, a grasp whose pre-grasp solution differs from the grasp solution by
        more than this in any joint (a wrist flip during the straight approach) is
        rejected. None: no limit.
    """

    ik: IKConfig = field(default_factory=IKConfig)
    pregrasp_offset_m: float = 0.10
    flange_yaw_rad: float = 0.0
    max_joint_change_rad: float | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.pregrasp_offset_m) or self.pregrasp_offset_m < 0:
            raise ConfigError(describe("ArmFeasibilityConfig.pregrasp_offset_m", "a distance >= 0 in metres",
                                       repr(self.pregrasp_offset_m)))
        if not np.isfinite(self.flange_yaw_rad):
            raise ConfigError(describe("ArmFeasibilityConfig.flange_yaw_rad", "a finite angle in radians",
                                       repr(self.flange_yaw_rad)))
        change = self.max_joint_change_rad
        if change is not None and (not np.isfinite(change) or change <= 0):
            raise ConfigError(describe("ArmFeasibilityConfig.max_joint_change_rad", "a positive angle or None",
                                       repr(change)))


@dataclass(frozen=True, eq=False)
class FeasibilityResult:
    """Per-grasp arm feasibility of a GraspSet.

    Attributes
    ----------
    feasible : numpy.ndarray of bool, shape (N,)
        True where both the grasp and its pre-grasp have an IK solution within tolerance
        (and within ``max_joint_change_rad`` of each other when set).
    reasons : tuple of (str or None)
        Per grasp, why it is infeasible (None where feasible), prefixed with
        ``"grasp: "`` or ``"pre-grasp: "``.
    grasp_q, pregrasp_q : numpy.ndarray, shape (N, n)
        Joint solutions in radians (best attempt where the solve failed; NaN for a
        pre-grasp that was not tried because its grasp failed).
    grasp_position_residual_m, grasp_orientation_residual_rad : numpy.ndarray, shape (N,)
        Residuals of the grasp solve (metres, radians).
    pregrasp_position_residual_m, pregrasp_orientation_residual_rad : numpy.ndarray, shape (N,)
        Residuals of the pre-grasp solve; NaN where it was not tried.
    arm_name : str
        The arm checked.
    """

    feasible: NDArray[np.bool_]
    reasons: tuple[str | None, ...]
    grasp_q: NDArray[np.float64]
    pregrasp_q: NDArray[np.float64]
    grasp_position_residual_m: NDArray[np.float64]
    grasp_orientation_residual_rad: NDArray[np.float64]
    pregrasp_position_residual_m: NDArray[np.float64]
    pregrasp_orientation_residual_rad: NDArray[np.float64]
    arm_name: str

    def __post_init__(self) -> None:
        n = len(self.feasible)
        if len(self.reasons) != n:
            raise InputError(describe("reasons", f"{n} entries", f"{len(self.reasons)} entries"))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                if len(value) != n:
                    raise InputError(describe(f.name, f"{n} rows (one per grasp)", f"shape {value.shape}"))
                object.__setattr__(self, f.name, _readonly(value.copy()))

    def __len__(self) -> int:
        return int(len(self.feasible))


def check_arm_feasibility(grasps: GraspSet, arm: ArmModel, gripper_tcp_from_base_m: float | None = None,
                          config: ArmFeasibilityConfig | None = None,
                          q_seed: ArrayLike | None = None) -> FeasibilityResult:
    """Check that an arm can reach every grasp and its pre-grasp.

    For each grasp the TCP target is ``T_base_from_grasp @ T_GRASP_FROM_TCP``; the IK is
    solved for it (seeded with ``q_seed``), then for the pre-grasp (the grasp moved back
    ``pregrasp_offset_m`` along -approach), warm-started from the grasp solution.

    Parameters
    ----------
    grasps : GraspSet
        Grasps in ``arm.base_frame`` (library grasp frame, metres).
    arm : ArmModel
        The arm. Its tool ``T_flange_from_tcp`` is used unless ``gripper_tcp_from_base_m``
        is given.
    gripper_tcp_from_base_m : float, optional
        Flange-to-fingertip-centre distance of the gripper in metres
        (``GripperGeometry.tcp_from_base_m``); sets the tool to
        ``flange_from_tcp(gripper_tcp_from_base_m, config.flange_yaw_rad)``. The arm
        must then have no tool of its own.
    config : ArmFeasibilityConfig, optional
        Settings.
    q_seed : array_like, shape (n,), optional
        Joint angles to start the grasp solves from (e.g. the robot's current state).

    Returns
    -------
    FeasibilityResult
        Per-grasp verdicts, residuals, solutions and reasons.

    Raises
    ------
    InputError
        If the grasps are not in the arm's base frame, or both the arm and the caller
        define a tool.
    """
    config = config or ArmFeasibilityConfig()
    if not isinstance(grasps, GraspSet):
        raise InputError(describe("grasps", "a GraspSet", type(grasps).__name__))
    if grasps.frame != arm.base_frame:
        raise InputError(describe("grasps.frame", f"{arm.base_frame!r} (the base frame of arm {arm.name})",
                                  repr(grasps.frame),
                                  f"Transform them first: grasps.transformed(T_base_from_cam, {arm.base_frame!r})."))
    if gripper_tcp_from_base_m is not None:
        if not np.allclose(arm.T_flange_from_tcp, np.eye(4)):
            raise InputError(describe("gripper_tcp_from_base_m", "None when the arm already has a tool",
                                      gripper_tcp_from_base_m,
                                      "Either set ArmModel.T_flange_from_tcp or pass the gripper's offset, not both."))
        arm = arm.with_tool(flange_from_tcp(gripper_tcp_from_base_m, config.flange_yaw_rad))
    n, dof = len(grasps), arm.n_joints
    targets = tcp_poses_from_grasps(grasps.poses)
    pre_targets = tcp_poses_from_grasps(grasps.pregrasp_poses(config.pregrasp_offset_m))

    feasible = np.zeros(n, dtype=bool)
    reasons: list[str | None] = []
    grasp_q, pre_q = np.full((n, dof), np.nan), np.full((n, dof), np.nan)
    residuals = np.full((4, n), np.nan)
    for i in range(n):
        result = solve_ik(arm, targets[i], q_seed, config.ik)
        grasp_q[i] = result.q
        residuals[0, i], residuals[1, i] = result.position_residual_m, result.orientation_residual_rad
        if not result.success:
            reasons.append(f"grasp: {result.reason}")
            continue
        pre = solve_ik(arm, pre_targets[i], result.q, config.ik)
        pre_q[i] = pre.q
        residuals[2, i], residuals[3, i] = pre.position_residual_m, pre.orientation_residual_rad
        if not pre.success:
            reasons.append(f"pre-grasp: {pre.reason}")
            continue
        change = np.abs(pre.q - result.q)
        if config.max_joint_change_rad is not None and change.max() > config.max_joint_change_rad:
            joint = int(np.argmax(change)) + 1
            reasons.append(f"pre-grasp: joint {joint} moves {change.max():.2f} rad from the grasp solution "
                           f"> max {config.max_joint_change_rad:g} rad")
            continue
        feasible[i] = True
        reasons.append(None)
    logger.info("arm feasibility (%s): %d of %d grasps feasible", arm.name, int(feasible.sum()), n)
    return FeasibilityResult(feasible, tuple(reasons), grasp_q, pre_q, residuals[0], residuals[1],
                             residuals[2], residuals[3], arm.name)
