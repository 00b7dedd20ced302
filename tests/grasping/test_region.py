"""Task-region filter: mask and slice-bounds tests, policies, recorded notes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tests.grasping.scenes import Box
from tograsp.core.errors import InputError
from tograsp.core.geometry import invert_transform, project_points, transform_points
from tograsp.core.grasps import GraspSet
from tograsp.grasping.region import RegionFilterConfig, filter_by_region


def _grasps_at(points_cam, frame):
    poses = np.repeat(np.eye(4)[None], len(points_cam), axis=0)
    poses[:, :3, 3] = points_cam
    return GraspSet(poses, np.full(len(points_cam), 0.04), frame=frame)


@pytest.fixture
def scene(overhead):
    obs = overhead([Box((0.0, 0.0, 0.03), (0.02, 0.08, 0.03))])
    object_mask = np.abs(obs.depth_m - overhead([]).depth_m) > 1e-4
    T_cam_from_world = invert_transform(obs.T_base_from_cam)
    # grasp centres 1 cm inside the top, at the two ends and the middle of the long box
    world = np.array([[0.0, -0.06, 0.05], [0.0, 0.0, 0.05], [0.0, 0.06, 0.05]])
    cam = transform_points(T_cam_from_world, world)
    uv, _ = project_points(cam, obs.K)
    region = np.zeros((obs.height, obs.width), bool)
    v0 = int(round(uv[0, 1]))  # the end nearest the camera is lowest in the image
    region[v0 - 12:v0 + 12, :] = True
    region &= object_mask  # the near end of the box
    return obs, _grasps_at(cam, obs.camera_frame), region, object_mask


@pytest.mark.parametrize("mode", ["mask", "slice_bounds", "near_points"])
def test_keeps_only_grasps_in_the_region(scene, mode):
    obs, grasps, region, _ = scene
    result = filter_by_region(grasps, obs, region, config=RegionFilterConfig(mode=mode))
    assert result.kept_indices.tolist() == [0]
    assert result.policy_applied is None
    assert "1 of 3" in result.note


def test_policies_when_too_few_survive(scene):
    obs, grasps, region, object_mask = scene
    dilated = filter_by_region(grasps, obs, region, config=RegionFilterConfig(min_survivors=2, max_dilation_px=80,
                                                                              dilation_step_px=20))
    assert dilated.policy_applied == "dilate" and len(dilated.grasps) >= 2 and dilated.dilation_px > 3
    assert "dilated" in dilated.note
    widened = filter_by_region(grasps, obs, region, object_mask,
                               RegionFilterConfig(min_survivors=3, policy="widen_to_object"))
    assert widened.policy_applied == "widen_to_object" and len(widened.grasps) == 3
    kept = filter_by_region(grasps, obs, region, config=RegionFilterConfig(min_survivors=3, policy="keep"))
    assert kept.policy_applied == "keep" and len(kept.grasps) == 1


def test_bad_input(scene):
    obs, grasps, region, _ = scene
    with pytest.raises(InputError, match="camera frame"):
        filter_by_region(grasps.transformed(obs.T_base_from_cam, "world"), obs, region)
    with pytest.raises(InputError, match="object mask"):
        filter_by_region(grasps, obs, region, config=RegionFilterConfig(policy="widen_to_object"))
    with pytest.raises(InputError, match="region_mask"):
        filter_by_region(grasps, obs, region[:10])


def test_near_points_keeps_a_centre_behind_the_region_that_projects_out_of_it(scene):
    obs, _, region, _ = scene
    _, points = obs.points_cam(region)
    lowest = points[np.argmax(points[:, 1])]  # the region point lowest in the image (largest y)
    centre = lowest + np.array([0.0, 0.03, 0.0])  # 3 cm further down in the image: out of the 24-px band
    grasps = _grasps_at(centre[None], obs.camera_frame)
    strict = RegionFilterConfig(min_survivors=0)
    assert filter_by_region(grasps, obs, region, config=replace(strict, mode="mask")).kept_indices.size == 0
    assert filter_by_region(grasps, obs, region, config=strict).kept_indices.tolist() == [0]  # near_points
    far = _grasps_at((lowest + np.array([0.0, 0.06, 0.0]))[None], obs.camera_frame)
    assert filter_by_region(far, obs, region, config=strict).kept_indices.size == 0


def _band_around(obs, centre_cam, object_mask, half_px=8):
    uv, _ = project_points(centre_cam[None], obs.K)
    v = int(round(uv[0, 1]))
    band = np.zeros((obs.height, obs.width), bool)
    band[v - half_px:v + half_px, :] = True
    return band & object_mask


@pytest.mark.parametrize("policy", ["dilate", "widen_to_object"])
def test_a_widening_policy_never_widens_onto_a_part_to_keep_free(scene, policy):
    obs, grasps, region, object_mask = scene
    avoid = _band_around(obs, grasps.centers[2], object_mask)  # the far end is a part to keep free
    cfg = RegionFilterConfig(min_survivors=3, policy=policy, max_dilation_px=120, dilation_step_px=20)
    without = filter_by_region(grasps, obs, region, object_mask, cfg)
    assert without.kept_indices.tolist() == [0, 1, 2] and without.excluded_by_avoid == 0
    result = filter_by_region(grasps, obs, region, object_mask, cfg, avoid_mask=avoid)
    assert 2 not in result.kept_indices.tolist() and 0 in result.kept_indices.tolist()
    assert result.policy_applied == policy and result.excluded_by_avoid >= 1
    assert "part to keep free: not kept" in result.note
    _, avoid_points = obs.points_cam(avoid)  # what stays is farther than the near distance from the avoided part
    for centre in result.grasps.centers[~np.isin(result.kept_indices, [0])]:
        assert np.linalg.norm(avoid_points - centre, axis=1).min() > cfg.near_distance_m


def test_the_avoid_mask_leaves_grasps_the_unwidened_test_keeps(scene):
    obs, grasps, region, object_mask = scene
    avoid = _band_around(obs, grasps.centers[1], object_mask)  # the middle is to keep free, but 0 lies in the region
    result = filter_by_region(grasps, obs, region, object_mask, RegionFilterConfig(), avoid_mask=avoid)
    assert result.kept_indices.tolist() == [0] and result.policy_applied is None and result.excluded_by_avoid == 0
    with pytest.raises(InputError, match="avoid_mask"):
        filter_by_region(grasps, obs, region, avoid_mask=avoid[:5])


# ---------------------------------------------------------------------------- the hand's clearance to kept-free parts


def _top_down_grasps(obs, world_points, width=0.04):
    """Top-down grasps (approach -z world, closing along world x) at ``world_points``, camera frame."""
    T_cam_from_world = invert_transform(obs.T_base_from_cam)
    R_world = np.column_stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # approach, closing, normal
    poses = np.repeat(np.eye(4)[None], len(world_points), axis=0)
    poses[:, :3, :3] = T_cam_from_world[:3, :3] @ R_world
    poses[:, :3, 3] = transform_points(T_cam_from_world, np.asarray(world_points, float))
    return GraspSet(poses, np.full(len(world_points), width), frame=obs.camera_frame)


def test_hand_clearance_measures_the_open_and_closed_fingers_to_the_kept_free_points(overhead):
    from tograsp.core.gripper import gripper_preset
    from tograsp.grasping.region import hand_clearance

    franka = gripper_preset("franka")
    part = Box((0.0, 0.0, 0.01), (0.01, 0.01, 0.01))  # the part to keep free, 2 cm cube
    obs = overhead([part])
    avoid = np.abs(obs.depth_m - overhead([]).depth_m) > 1e-4
    # fingertip centres beside the cube, at its height: the open fingers reach x = +-(stroke/2 + thickness)
    reach = franka.max_width_m / 2 + franka.finger_thickness_m
    far_x = reach + 0.01 + 0.05  # 5 cm beyond the open finger's outer face
    grasps = _top_down_grasps(obs, [[far_x, 0.0, 0.01], [0.0, 0.05, 0.01], [0.0, 0.0, 0.03]])
    distance = hand_clearance(grasps, obs, avoid, franka)
    assert distance[0] == pytest.approx(0.05, abs=0.006)  # the open finger's face to the cube's near side
    assert distance[1] == pytest.approx(0.05 - 0.01 - franka.finger_width_m / 2, abs=0.006)
    # 1 cm above the cube, closed to 4 cm: the fingers' lower inner edges are 1 cm out and 1 cm up from its top edges
    assert distance[2] == pytest.approx(np.hypot(0.01, 0.01), abs=0.004)
    empty = hand_clearance(grasps, obs, np.zeros_like(avoid), franka)
    assert np.isinf(empty).all()
    with pytest.raises(InputError, match="grasps.frame"):
        hand_clearance(replace(grasps, frame="world"), obs, avoid, franka)


@pytest.mark.parametrize(("field", "value"), [
    ("mode", "everywhere"), ("policy", "widen"), ("dilation_px", -1), ("dilation_px", 2.5), ("dilation_px", True),
    ("dilation_step_px", 0), ("max_dilation_px", -3), ("min_survivors", -1), ("near_distance_m", float("nan")),
    ("avoid_clearance_m", -0.01), ("avoid_part_clearance_m", 1.5), ("slice_margin_m", 2.0),
    ("depth_extension_m", "5 cm"),
])
def test_bad_region_filter_settings_are_refused_with_the_field_and_its_default(field, value):
    from tograsp.core.errors import ConfigError

    with pytest.raises(ConfigError, match=f"RegionFilterConfig.{field}") as caught:
        RegionFilterConfig(**{field: value})
    assert "default" in str(caught.value)
    RegionFilterConfig(**{field: getattr(RegionFilterConfig(), field)})  # the default itself is accepted


def test_hand_above_tells_which_grasps_have_their_hand_over_the_points():
    from tograsp.core.gripper import gripper_preset
    from tograsp.grasping.region import hand_above

    franka = gripper_preset("franka")
    down = np.column_stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # approach -z, closing along x
    level = np.column_stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # approach +x, closing along y
    poses = np.repeat(np.eye(4)[None], 3, axis=0)
    poses[0, :3, :3], poses[0, :3, 3] = down, (0.0, 0.0, 0.10)
    poses[1, :3, :3], poses[1, :3, 3] = level, (0.0, 0.60, 0.10)
    poses[2, :3, :3], poses[2, :3, 3] = down, (0.0, 0.30, 0.10)
    grasps = GraspSet(poses, np.full(3, 0.03), frame="base")
    spout = np.array([[0.0, 0.0, 0.02]])  # straight below the first hand's fingertips
    assert hand_above(grasps, spout, franka).tolist() == [True, False, False]
    assert hand_above(grasps, spout + [0.02, 0.60, 0.0], franka).tolist() == [False] * 3  # before the level tips
    # the level hand's palm sits behind its fingertips along -x: a point under it is covered
    behind = np.array([[-franka.finger_length_m - franka.palm_depth_m / 2, 0.60, 0.0]])
    assert hand_above(grasps, behind, franka).tolist() == [False, True, False]
    # the open fingers reach farther out than the closed ones: they count (they arrive open)
    beside = np.array([[franka.max_width_m / 2 + franka.finger_thickness_m / 2, 0.0, 0.0]])
    assert hand_above(grasps, beside, franka)[0]
    above = np.array([[0.0, 0.0, 0.5]])  # over the hand, not under it
    assert not hand_above(grasps, above, franka).any()
    assert not hand_above(grasps, np.zeros((0, 3)), franka).any()
    tilted_up = hand_above(grasps, spout, franka, up=np.array([1.0, 0.0, 0.0]))  # "up" along +x: nothing
    assert tilted_up.tolist() == [False, False, False]
