"""The reachability gate: radius, height, workspace box, pre-grasp, tilt, frame checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tograsp.core.config import config_from_mapping
from tograsp.core.errors import ConfigError, InputError, WorkspaceError
from tograsp.core.grasps import GraspSet
from tograsp.grasping.reachability import (
    GateResult,
    ReachabilityConfig,
    apply_gate,
    check_reachable,
    reachability_mask,
)

#: A top-down grasp rotation: approach (x) = -z, closing (y) = +y, z = x cross y = +x.
TOP_DOWN = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def _grasps(centers, rotation=TOP_DOWN, frame: str = "base_link") -> GraspSet:
    centers = np.asarray(centers, dtype=float)
    poses = np.repeat(np.eye(4)[None], len(centers), axis=0)
    poses[:, :3, :3] = rotation
    poses[:, :3, 3] = centers
    return GraspSet(poses, np.full(len(centers), 0.04), scores=np.linspace(1, 0, len(centers)), frame=frame)


def _on_radius(radius: float, z: float, angle: float = 0.7) -> list[float]:
    return [radius * np.cos(angle), radius * np.sin(angle), z]


def test_hand_made_grasps_pass_or_fail_at_known_radius_and_height():
    config = ReachabilityConfig()  # radius [0.2, 0.85], z [0, 0.6], box +-0.85 x +-0.85 x [0, 0.8]
    grasps = _grasps([
        _on_radius(0.50, 0.10),   # 0 inside
        _on_radius(0.93, 0.10),   # 1 too far
        _on_radius(0.10, 0.10),   # 2 too close to the base
        _on_radius(0.50, -0.02),  # 3 below the table
        _on_radius(0.50, 0.65),   # 4 too high
        _on_radius(0.20, 0.0),    # 5 exactly on the inner radius and the floor: bounds are inclusive
    ])
    result = reachability_mask(grasps, config)
    assert isinstance(result, GateResult)
    assert result.keep.tolist() == [True, False, False, False, False, True]
    assert result.reasons[0] is None and result.reasons[5] is None
    assert "planar distance 0.930 m > max 0.850 m" in result.reasons[1]
    assert "planar distance 0.100 m < min 0.200 m" in result.reasons[2]
    assert "height z -0.020 m < min 0.000 m" in result.reasons[3]
    assert "height z 0.650 m > max 0.600 m" in result.reasons[4]
    np.testing.assert_allclose(result.planar_distance_m, [0.5, 0.93, 0.1, 0.5, 0.5, 0.2])
    np.testing.assert_allclose(result.z_m, [0.1, 0.1, 0.1, -0.02, 0.65, 0.0], atol=1e-12)
    np.testing.assert_allclose(result.approach_tilt_deg, 0.0, atol=1e-6)
    assert result.indices.tolist() == [0, 5]


def test_workspace_box_and_pregrasp_are_checked():
    config = ReachabilityConfig(workspace_min_m=(0.0, -0.5, 0.0), workspace_max_m=(0.8, 0.5, 0.5),
                                pregrasp_offset_m=0.1)
    side = Rotation.from_euler("y", 0.0).as_matrix()  # approach along +x: pre-grasp is at smaller x
    grasps = GraspSet.concatenate([
        _grasps([[0.5, -0.6, 0.1]]),          # within radius, outside the box in y
        _grasps([[0.5, 0.0, 0.45]]),          # grasp inside, top-down pre-grasp at z 0.55 above the box
        _grasps([[0.05, 0.3, 0.2]], side),    # side grasp, pre-grasp at x = -0.05 behind the box
        _grasps([[0.5, 0.0, 0.3]]),           # fine
    ])
    result = reachability_mask(grasps, config)
    assert result.keep.tolist() == [False, False, False, True]
    assert result.reasons[0] == ("grasp y -0.600 m < workspace min -0.500 m; "
                                 "pre-grasp y -0.600 m < workspace min -0.500 m")
    assert result.reasons[1] == "pre-grasp z 0.550 m > workspace max 0.500 m"
    assert result.reasons[2] == "pre-grasp x -0.050 m < workspace min 0.000 m"
    kept, same = apply_gate(grasps, config)
    assert len(kept) == 1 and kept.frame == "base_link"
    np.testing.assert_allclose(kept.centers, [[0.5, 0.0, 0.3]])
    assert same.keep.tolist() == result.keep.tolist()


def test_several_violations_are_all_reported():
    result = reachability_mask(_grasps([[0.0, 1.2, 0.9]]))
    reason = result.reasons[0]
    for part in ("planar distance 1.200 m > max 0.850 m", "height z 0.900 m > max 0.600 m",
                 "grasp y 1.200 m > workspace max 0.850 m", "grasp z 0.900 m > workspace max 0.800 m"):
        assert part in reason


def test_approach_tilt_limit():
    tilted = Rotation.from_euler("y", np.radians(-50.0)).as_matrix() @ TOP_DOWN  # 50 deg from straight down
    grasps = GraspSet.concatenate([_grasps([_on_radius(0.5, 0.2)]), _grasps([_on_radius(0.5, 0.2)], tilted)])
    np.testing.assert_allclose(reachability_mask(grasps).approach_tilt_deg, [0.0, 50.0], atol=1e-9)
    assert reachability_mask(grasps).keep.tolist() == [True, True]
    limited = reachability_mask(grasps, ReachabilityConfig(max_approach_tilt_deg=45.0))
    assert limited.keep.tolist() == [True, False]
    assert limited.reasons[1] == "approach tilt 50.0 deg > max 45.0 deg"


def test_frame_mismatch_raises_with_the_fix():
    grasps = _grasps([_on_radius(0.5, 0.1)], frame="camera_optical_frame")
    with pytest.raises(InputError, match="grasps.frame: expected 'base_link'.*got 'camera_optical_frame'"):
        reachability_mask(grasps)
    with pytest.raises(InputError, match="transformed\\(T_base_from_cam, 'base_link'\\)"):
        apply_gate(grasps)
    with pytest.raises(InputError, match="expected a GraspSet"):
        reachability_mask(np.eye(4)[None])
    # A differently named base frame works when the config says so.
    assert reachability_mask(_grasps([_on_radius(0.5, 0.1)], frame="world"),
                             ReachabilityConfig(base_frame="world")).keep.all()


def test_empty_set():
    result = reachability_mask(GraspSet.empty("base_link"))
    assert len(result) == 0 and result.reasons == ()
    kept, _ = apply_gate(GraspSet.empty("base_link"))
    assert len(kept) == 0


def test_check_reachable_raises_workspace_error():
    check_reachable(_grasps([_on_radius(0.5, 0.1)]))
    with pytest.raises(WorkspaceError, match="grasp 1: .*planar distance 0.930 m > max 0.850 m"):
        check_reachable(_grasps([_on_radius(0.5, 0.1), _on_radius(0.93, 0.1)]))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_radius_m": 0.9}, "min_radius_m < max_radius_m"),
        ({"min_radius_m": -0.1}, "min_radius_m < max_radius_m"),
        ({"min_z_m": 1.0}, "min_z_m < max_z_m"),
        ({"max_z_m": float("nan")}, "finite number"),
        ({"workspace_min_m": (0.0, 0.0, 1.0)}, "workspace_min_m < workspace_max_m"),
        ({"workspace_max_m": (1.0, 1.0)}, "three finite numbers"),
        ({"max_approach_tilt_deg": 200.0}, "\\[0, 180\\]"),
        ({"pregrasp_offset_m": -0.01}, "pregrasp_offset_m"),
        ({"base_frame": ""}, "non-empty"),
    ],
)
def test_bad_config_is_rejected(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ReachabilityConfig(**kwargs)


def test_config_loads_from_a_mapping():
    config = config_from_mapping(ReachabilityConfig, {"max_radius_m": 0.7, "workspace_max_m": [0.7, 0.7, 0.6]})
    assert config.max_radius_m == 0.7 and config.workspace_max_m == (0.7, 0.7, 0.6)


coordinate = st.floats(-1.5, 1.5, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=1, max_size=20), st.integers(0, 2**31 - 1),
       st.floats(0.0, 0.3))
def test_gate_never_keeps_a_grasp_outside_the_workspace_box(centers, seed, offset):
    config = ReachabilityConfig(workspace_min_m=(-0.6, -0.7, 0.0), workspace_max_m=(0.8, 0.5, 0.5),
                                pregrasp_offset_m=offset)
    n = len(centers)
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = centers
    grasps = GraspSet(poses, np.full(n, 0.04), frame="base_link")
    kept, result = apply_gate(grasps, config)
    lower, upper = np.array(config.workspace_min_m), np.array(config.workspace_max_m)
    for points in (kept.centers, kept.pregrasp_poses(offset)[:, :3, 3]):
        assert np.all(points >= lower) and np.all(points <= upper)
    d = np.hypot(kept.centers[:, 0], kept.centers[:, 1])
    assert np.all((d >= config.min_radius_m) & (d <= config.max_radius_m))
    assert np.all((kept.centers[:, 2] >= config.min_z_m) & (kept.centers[:, 2] <= config.max_z_m))
    assert all((reason is None) == kept_flag for reason, kept_flag in zip(result.reasons, result.keep, strict=True))
    assert len(kept) == int(result.keep.sum())
