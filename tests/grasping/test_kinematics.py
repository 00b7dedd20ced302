"""Arm kinematics: DH forward kinematics, Jacobian, damped least-squares IK, grasp feasibility."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tograsp.core.errors import ConfigError, InputError
from tograsp.core.geometry import angle_between_rotations, make_transform
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import gripper_preset
from tograsp.grasping.kinematics import (
    ARM_PRESETS,
    T_GRASP_FROM_TCP,
    ArmFeasibilityConfig,
    ArmModel,
    IKConfig,
    arm_preset,
    check_arm_feasibility,
    flange_from_tcp,
    flange_poses_from_grasps,
    forward_kinematics,
    jacobian,
    solve_ik,
    tcp_poses_from_grasps,
)

UR5E = ARM_PRESETS["ur5e"]


def _random_q(arm: ArmModel, rng: np.random.Generator, n: int) -> np.ndarray:
    low = np.maximum(arm.joint_lower_rad, -np.pi)
    high = np.minimum(arm.joint_upper_rad, np.pi)
    return rng.uniform(low, high, (n, arm.n_joints))


def _pose_errors(arm: ArmModel, q: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    reached = forward_kinematics(arm, q)
    return (float(np.linalg.norm(reached[:3, 3] - target[:3, 3])),
            float(angle_between_rotations(reached[:3, :3], target[:3, :3])))


# -- forward kinematics ---------------------------------------------------------------------------------------------


def test_ur5e_zero_configuration_matches_the_published_flange_position():
    # Standard UR DH at q = 0: x = a2 + a3, y = -(d4 + d6), z = d1 - d5, flange z along -y.
    pose = forward_kinematics(UR5E, np.zeros(6))
    np.testing.assert_allclose(pose[:3, 3], [-0.425 - 0.3922, -(0.1333 + 0.0996), 0.1625 - 0.0997], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_panda_zero_configuration_matches_franka_docs():
    # Franka's FK at q = 0: flange at (a7, 0, d1 + d3 + d5 - d_flange), pointing down.
    pose = forward_kinematics(ARM_PRESETS["panda"], np.zeros(7))
    np.testing.assert_allclose(pose[:3, 3], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_tm5_700_zero_configuration_is_the_upright_pose():
    pose = forward_kinematics(ARM_PRESETS["tm5_700"], np.zeros(6))
    np.testing.assert_allclose(pose[:3, 3], [0.0, -0.1223 - 0.1144, 0.1452 + 0.329 + 0.3115 + 0.106], atol=1e-12)


def test_batched_fk_equals_looped_fk_and_mount_and_tool_compose():
    rng = np.random.default_rng(1)
    q = _random_q(UR5E, rng, 5)
    batch = forward_kinematics(UR5E, q)
    assert batch.shape == (5, 4, 4)
    for i in range(5):
        np.testing.assert_allclose(batch[i], forward_kinematics(UR5E, q[i]), atol=1e-12)
    mount = make_transform(Rotation.from_euler("z", 0.7).as_matrix(), [0.3, -0.1, 0.75])
    tool = flange_from_tcp(0.15, 0.2)
    moved = UR5E.with_mount(mount, "world").with_tool(tool)
    assert moved.base_frame == "world"
    np.testing.assert_allclose(forward_kinematics(moved, q[0]), mount @ forward_kinematics(UR5E, q[0]) @ tool,
                               atol=1e-12)


@pytest.mark.parametrize("name", sorted(ARM_PRESETS))
def test_geometric_jacobian_matches_finite_differences(name):
    arm = ARM_PRESETS[name].with_tool(flange_from_tcp(0.12))
    q = _random_q(arm, np.random.default_rng(2), 1)[0]
    analytic = jacobian(arm, q)
    base = forward_kinematics(arm, q)
    step = 1e-6
    numeric = np.empty_like(analytic)
    for j in range(arm.n_joints):
        dq = np.zeros(arm.n_joints)
        dq[j] = step
        moved = forward_kinematics(arm, q + dq)
        numeric[:3, j] = (moved[:3, 3] - base[:3, 3]) / step
        numeric[3:, j] = Rotation.from_matrix(moved[:3, :3] @ base[:3, :3].T).as_rotvec() / step
    np.testing.assert_allclose(analytic, numeric, atol=1e-5)


# -- inverse kinematics ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ARM_PRESETS))
def test_ik_round_trip_recovers_reachable_poses(name):
    arm = ARM_PRESETS[name]
    config = IKConfig()
    for q_true in _random_q(arm, np.random.default_rng(3), 8):
        target = forward_kinematics(arm, q_true)
        result = solve_ik(arm, target, config=config)
        assert result.success, result.reason
        assert result.reason is None
        assert result.position_residual_m <= config.position_tolerance_m
        assert result.orientation_residual_rad <= config.orientation_tolerance_rad
        # Independent check through FK, not the solver's own bookkeeping.
        position, angle = _pose_errors(arm, result.q, target)
        assert position <= config.position_tolerance_m + 1e-12
        assert angle <= config.orientation_tolerance_rad + 1e-9
        assert np.all(result.q >= arm.joint_lower_rad) and np.all(result.q <= arm.joint_upper_rad)


def test_ik_warm_start_returns_the_seed_branch():
    q_true = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.4])
    result = solve_ik(UR5E, forward_kinematics(UR5E, q_true), q_seed=q_true + 0.05)
    assert result.success
    np.testing.assert_allclose(result.q, q_true, atol=1e-2)


def test_ik_is_deterministic():
    target = forward_kinematics(UR5E, np.array([0.1, -1.0, 1.2, -1.0, 0.5, 0.2]))
    first, second = solve_ik(UR5E, target), solve_ik(UR5E, target)
    np.testing.assert_array_equal(first.q, second.q)
    assert first.iterations == second.iterations


def test_target_two_metres_away_is_rejected_with_a_reason():
    target = make_transform(translation=[2.0, 0.0, 0.3])
    config = IKConfig()
    result = solve_ik(UR5E, target, config=config)
    assert not result.success
    assert result.position_residual_m > config.position_tolerance_m
    assert result.position_residual_m > 0.9  # reach is about 1 m from the shoulder
    assert "IK did not converge" in result.reason and "mm > 1 mm" in result.reason
    assert np.all(result.q >= UR5E.joint_lower_rad) and np.all(result.q <= UR5E.joint_upper_rad)


def test_joint_limits_are_respected_and_pinned_joints_reported():
    # Forbid the elbow from bending: UR5e joint 3 may only move in [-0.01, 0.01] rad.
    lower, upper = UR5E.joint_lower_rad.copy(), UR5E.joint_upper_rad.copy()
    lower[2], upper[2] = -0.01, 0.01
    arm = ArmModel("ur5e_stiff_elbow", UR5E.a_m, UR5E.d_m, UR5E.alpha_rad, UR5E.theta_offset_rad, lower, upper)
    target = forward_kinematics(UR5E, np.array([0.2, -1.0, 2.0, -1.0, -1.5, 0.0]))  # needs a bent elbow
    result = solve_ik(arm, target)
    assert not result.success
    assert lower[2] <= result.q[2] <= upper[2]
    assert "joint 3 at limit" in result.reason


def test_limit_margin_keeps_solutions_inside():
    config = IKConfig(joint_limit_margin_rad=0.1)
    arm = ARM_PRESETS["panda"]
    target = forward_kinematics(arm, np.array([0.0, 0.2, 0.0, -1.8, 0.0, 2.0, 0.7]))
    result = solve_ik(arm, target, config=config)
    assert result.success
    assert np.all(result.q >= arm.joint_lower_rad + 0.1 - 1e-12)
    assert np.all(result.q <= arm.joint_upper_rad - 0.1 + 1e-12)


@settings(max_examples=25, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-0.5, 1.5), st.integers(0, 10_000))
def test_success_is_never_reported_above_tolerance(x, y, z, seed):
    rotation = Rotation.random(random_state=seed).as_matrix()
    config = IKConfig(max_iterations=40, n_restarts=2)
    result = solve_ik(UR5E, make_transform(rotation, [x, y, z]), config=config)
    position, angle = _pose_errors(UR5E, result.q, make_transform(rotation, [x, y, z]))
    assert result.position_residual_m == pytest.approx(position, abs=1e-9)
    if result.success:
        assert position <= config.position_tolerance_m and angle <= config.orientation_tolerance_rad + 1e-9
    else:
        assert position > config.position_tolerance_m or angle > config.orientation_tolerance_rad - 1e-9
        assert result.reason


# -- bad input ------------------------------------------------------------------------------------------------------


def test_bad_ik_input_is_rejected():
    with pytest.raises(InputError, match="q_seed: expected shape \\(6,\\)"):
        solve_ik(UR5E, np.eye(4), q_seed=np.zeros(7))
    with pytest.raises(InputError, match="orthonormal"):
        solve_ik(UR5E, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(InputError, match="shape \\(4, 4\\)"):
        solve_ik(UR5E, np.eye(3))
    with pytest.raises(InputError, match="q: expected shape"):
        forward_kinematics(UR5E, np.zeros(3))
    with pytest.raises(ConfigError, match="max_iterations"):
        IKConfig(max_iterations=0)
    with pytest.raises(ConfigError, match="position_tolerance_m"):
        IKConfig(position_tolerance_m=-1.0)
    with pytest.raises(ConfigError, match="joint_limit_margin_rad"):
        solve_ik(ARM_PRESETS["panda"], np.eye(4), config=IKConfig(joint_limit_margin_rad=2.0))


def test_bad_arm_models_are_rejected():
    with pytest.raises(InputError, match="d_m: expected 6 entries"):
        ArmModel("x", UR5E.a_m, UR5E.d_m[:5], UR5E.alpha_rad, UR5E.theta_offset_rad,
                 UR5E.joint_lower_rad, UR5E.joint_upper_rad)
    with pytest.raises(InputError, match="joint_lower_rad\\[1\\]"):
        upper = UR5E.joint_upper_rad.copy()
        upper[1] = -7.0
        ArmModel("x", UR5E.a_m, UR5E.d_m, UR5E.alpha_rad, UR5E.theta_offset_rad, UR5E.joint_lower_rad, upper)
    with pytest.raises(InputError, match="one of \\['panda', 'tm5_700', 'ur5e'\\]"):
        arm_preset("ur10")
    with pytest.raises(ValueError, match="read-only"):
        UR5E.a_m[0] = 1.0


# -- grasp frame helpers and feasibility ----------------------------------------------------------------------------


def test_tcp_and_flange_poses_from_grasps():
    grasp = make_transform(Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix(), [0.5, 0.1, 0.2])
    tcp = tcp_poses_from_grasps(grasp)
    np.testing.assert_allclose(tcp[:3, 2], grasp[:3, 0])  # TCP z = grasp approach
    np.testing.assert_allclose(tcp[:3, 1], grasp[:3, 1])  # same closing axis
    np.testing.assert_allclose(tcp[:3, 3], grasp[:3, 3])  # same origin
    assert np.linalg.det(T_GRASP_FROM_TCP[:3, :3]) == pytest.approx(1.0)
    flange = flange_poses_from_grasps(grasp[None], 0.1034)[0]
    np.testing.assert_allclose(flange[:3, 3], grasp[:3, 3] - 0.1034 * grasp[:3, 0], atol=1e-12)
    with pytest.raises(InputError, match="tcp_from_base_m"):
        flange_from_tcp(-0.1)


def _grasps_from_joint_configs(arm: ArmModel, q: np.ndarray, tcp_from_base_m: float) -> GraspSet:
    tool_arm = arm.with_tool(flange_from_tcp(tcp_from_base_m))
    poses = forward_kinematics(tool_arm, q) @ np.linalg.inv(T_GRASP_FROM_TCP)
    return GraspSet(poses, np.full(len(q), 0.04), frame=arm.base_frame)


def test_feasibility_accepts_grasps_the_arm_can_reach_and_names_the_failing_stage():
    gripper = gripper_preset("robotiq_2f85")
    q = np.array([[0.3, -1.6, 1.6, -1.6, -1.57, 0.0], [-0.5, -1.2, 1.2, -1.5, -1.57, 0.3]])
    reachable = _grasps_from_joint_configs(UR5E, q, gripper.tcp_from_base_m)
    far = GraspSet(make_transform(translation=[2.0, 0.0, 0.2])[None], [0.04], frame="base_link")
    grasps = GraspSet.concatenate([reachable, far])
    result = check_arm_feasibility(grasps, UR5E, gripper.tcp_from_base_m)
    assert result.feasible.tolist() == [True, True, False]
    assert result.reasons[:2] == (None, None)
    assert result.reasons[2].startswith("grasp: IK did not converge")
    assert np.isnan(result.pregrasp_position_residual_m[2])
    assert np.all(result.grasp_position_residual_m[:2] <= 1e-3)
    assert np.all(result.pregrasp_position_residual_m[:2] <= 1e-3)
    assert result.grasp_q.shape == (3, 6) and len(result) == 3

    # A pre-grasp 3 m behind the grasp is out of reach while the grasp itself is not.
    far_back = check_arm_feasibility(reachable, UR5E, gripper.tcp_from_base_m,
                                     ArmFeasibilityConfig(pregrasp_offset_m=3.0))
    assert not far_back.feasible.any()
    assert all(r.startswith("pre-grasp: IK did not converge") for r in far_back.reasons)

    # A straight 10 cm approach moves the joints a little; a tiny allowance rejects it, naming the joint.
    strict = check_arm_feasibility(reachable, UR5E, gripper.tcp_from_base_m,
                                   ArmFeasibilityConfig(max_joint_change_rad=1e-4))
    assert not strict.feasible.any()
    assert all(re.fullmatch(r"pre-grasp: joint \d moves 0\.\d\d rad from the grasp solution > max 0\.0001 rad", r)
               for r in strict.reasons), strict.reasons
    change = np.abs(result.pregrasp_q[:2] - result.grasp_q[:2]).max(axis=1)
    assert np.all(change < 1.0)  # the warm start keeps the pre-grasp on the grasp's branch


def test_feasibility_checks_frame_and_tool():
    grasps = _grasps_from_joint_configs(UR5E, np.zeros((1, 6)), 0.1)
    with pytest.raises(InputError, match="grasps.frame: expected 'base_link'.*transformed\\(T_base_from_cam"):
        check_arm_feasibility(GraspSet(grasps.poses, grasps.widths_m, frame="camera_optical_frame"), UR5E, 0.1)
    with pytest.raises(InputError, match="not both"):
        check_arm_feasibility(grasps, UR5E.with_tool(flange_from_tcp(0.1)), 0.1)
    with pytest.raises(ConfigError, match="pregrasp_offset_m"):
        ArmFeasibilityConfig(pregrasp_offset_m=-0.1)
