"""Symmetry completion of round bodies, on ray-cast scenes whose true geometry is known."""

from __future__ import annotations

import numpy as np
import pytest

from tests.grasping.scenes import Box, Cylinder, Prism, look_at, render
from tograsp.core.config import config_from_mapping
from tograsp.core.errors import ConfigError
from tograsp.core.gripper import gripper_preset
from tograsp.core.pointcloud import estimate_normals, euclidean_clusters, fit_plane_ransac, voxel_downsample
from tograsp.grasping.antipodal import AntipodalConfig, propose_antipodal
from tograsp.grasping.completion import RoundBodyConfig, completion_points, fit_round_bodies

VOXEL = 0.005
FRANKA = gripper_preset("franka")


@pytest.fixture
def angled(camera_K):
    """Render shapes from a camera 0.6 m in front of the table and 0.45 m above it (about 37 degrees down)."""

    def make(shapes):
        return render(shapes, look_at([0.0, -0.6, 0.45], [0.0, 0.0, 0.04]), camera_K)

    return make


def _clusters(observation):
    """The voxelised object points above the table, their labels and normals, and the table (camera frame)."""
    _, points = observation.points_cam()
    cloud, _, _ = voxel_downsample(points, VOXEL)
    table = fit_plane_ransac(cloud, 0.004, 200, np.random.default_rng(0))
    above = cloud[table.signed_distance(cloud) > 0.004]
    labels = euclidean_clusters(above, 0.012, 15)
    return above, labels, estimate_normals(above, 12), table


def _world(observation, points_cam):
    T = observation.T_base_from_cam
    return points_cam @ T[:3, :3].T + T[:3, 3]


def test_an_upright_cylinder_is_fitted_with_its_axis_and_radius(angled):
    cylinder = Cylinder((0.02, 0.01), 0.032, 0.09)
    obs = angled([cylinder])
    points, labels, normals, table = _clusters(obs)
    bodies = fit_round_bodies(points, labels, table, VOXEL, normals=normals)
    assert len(bodies) == 1
    body = bodies[0]
    axis_world = _world(obs, body.axis_point[None])[0]
    np.testing.assert_allclose(axis_world[:2], cylinder.center_xy, atol=0.003)
    assert abs(axis_world[2]) < 0.003  # the axis point lies on the table
    np.testing.assert_allclose(body.radii_m, cylinder.radius, atol=0.003)
    assert body.top_m == pytest.approx(cylinder.height, abs=0.006)
    assert np.isnan(body.radius_at(np.array([-0.01, cylinder.height + 0.02]))).all()


def test_boxes_seen_on_one_or_two_faces_are_not_round(angled):
    face_on = Box((-0.12, 0.0, 0.05), (0.03, 0.03, 0.05))
    corner = Box((0.14, 0.02, 0.05), (0.025, 0.04, 0.05))  # beside the camera's axis: two side faces seen
    obs = angled([face_on, corner])
    points, labels, normals, table = _clusters(obs)
    assert labels.max() == 1
    assert fit_round_bodies(points, labels, table, VOXEL, normals=normals) == []


def test_the_completion_lies_on_the_hidden_back_of_the_body(angled):
    cylinder = Cylinder((0.0, 0.0), 0.03, 0.08)
    obs = angled([cylinder])
    points, labels, normals, table = _clusters(obs)
    (body,) = fit_round_bodies(points, labels, table, VOXEL, normals=normals)
    added, outward = completion_points(body, VOXEL)
    assert len(added) > 50
    world = _world(obs, added)
    radial = np.linalg.norm(world[:, :2] - cylinder.center_xy, axis=1)
    np.testing.assert_allclose(radial, cylinder.radius, atol=0.004)
    assert world[:, 2].min() > 0 and world[:, 2].max() <= cylinder.height + 1e-3
    # on the far side from the camera (which stands at y = -0.6), with normals pointing away from the axis
    assert np.median(world[:, 1]) > 0.01
    normals_world = outward @ obs.T_base_from_cam[:3, :3].T
    np.testing.assert_allclose(np.linalg.norm(outward, axis=1), 1.0, atol=1e-9)
    assert (np.einsum("ij,ij->i", normals_world[:, :2], world[:, :2]) > 0).all()
    # a seen point is never duplicated: every added point is more than half a voxel from the seen ones
    gap = np.linalg.norm(added[:, None, :] - points[None, :, :], axis=2).min(axis=1)
    assert gap.min() > VOXEL / 2


def test_only_the_space_outside_the_body_is_in_its_shadow(angled):
    cylinder = Cylinder((0.0, 0.0), 0.03, 0.08)
    obs = angled([cylinder])
    points, labels, normals, table = _clusters(obs)
    (body,) = fit_round_bodies(points, labels, table, VOXEL, normals=normals)
    T_cam_from_world = np.linalg.inv(obs.T_base_from_cam)

    def cam(p):
        p = np.atleast_2d(np.asarray(p, float))
        return p @ T_cam_from_world[:3, :3].T + T_cam_from_world[:3, 3]

    front = cam([0.0, -0.03, 0.04])  # the seen surface that hides the back
    behind_outside, behind_inside = cam([0.0, 0.045, 0.04]), cam([0.0, 0.02, 0.04])
    assert body.shadows(behind_outside, front, 0.01).all()
    assert not body.shadows(behind_inside, front, 0.01).any()
    elsewhere = cam([0.2, -0.1, 0.05])  # hidden by something that is not this body
    assert not body.shadows(behind_outside, elsewhere, 0.01).any()


def test_a_small_faceted_body_is_round_by_the_voxel_floor_not_the_relative_test(angled):
    # a pentagonal prism 2.2 cm in circumradius (a low-poly mesh's bottle): its facets are more than 5 % of so
    # small a radius (the rms of its slices, 1-2 mm), but within the floor of 0.4 voxel (2 mm)
    prism = Prism((0.0, 0.0), 0.022, 0.08, 5, phase=0.3)
    points, labels, normals, table = _clusters(angled([prism]))
    assert fit_round_bodies(points, labels, table, VOXEL, RoundBodyConfig(residual_floor_voxels=0.0), normals) == []
    bodies = fit_round_bodies(points, labels, table, VOXEL, normals=normals)
    assert len(bodies) == 1
    assert np.median(bodies[0].radii_m) == pytest.approx(0.022 * (1 + np.cos(np.pi / 5)) / 2, abs=0.003)


def test_a_stricter_residual_turns_the_completion_off(angled):
    obs = angled([Cylinder((0.0, 0.0), 0.03, 0.08)])
    points, labels, normals, table = _clusters(obs)
    strict = RoundBodyConfig(max_residual=1e-6, residual_floor_voxels=0.0)
    assert fit_round_bodies(points, labels, table, VOXEL, strict, normals) == []


def _closing_along_view(grasps_world, observation, cylinder, tol_deg=30.0):
    """Side grasps (approach within 30 deg of horizontal) below the top whose jaws close along the line of sight."""
    eye = observation.T_base_from_cam[:3, 3]
    sight = np.array([*cylinder.center_xy, 0.04]) - eye
    sight[2] = 0.0
    sight /= np.linalg.norm(sight)
    side = np.abs(grasps_world.approach[:, 2]) < np.sin(np.deg2rad(30.0))
    along = np.abs(grasps_world.closing @ sight) > np.cos(np.deg2rad(tol_deg))
    below_top = grasps_world.centers[:, 2] < cylinder.height - 0.015  # where the back is hidden: no rim is seen
    return side & along & below_top


def test_completion_lets_the_jaws_close_across_the_hidden_back_without_entering_the_body(angled):
    cylinder = Cylinder((0.0, 0.0), 0.03, 0.1)
    obs = angled([cylinder])
    T = obs.T_base_from_cam
    without = propose_antipodal(obs, config=AntipodalConfig(complete_round_bodies=False))
    with_completion = propose_antipodal(obs)
    assert with_completion.stats["round_bodies"] == 1 and with_completion.stats["completion_points"] > 0
    assert "round_bodies" not in without.stats
    across_without = _closing_along_view(without.grasps.transformed(T, "world"), obs, cylinder)
    grasps = with_completion.grasps.transformed(T, "world")
    across = _closing_along_view(grasps, obs, cylinder)
    assert not across_without.any(), "without completion no jaw may close on the unseen back"
    assert across.any()
    # some across the diameter, the jaws open by their margins around it (a tilted jaw spans a longer section)
    diameter = 2 * cylinder.radius + 2 * AntipodalConfig().jaw_margin_m
    assert np.any(np.abs(grasps.widths_m[across] - diameter) < 0.006)
    assert np.all(grasps.widths_m <= FRANKA.max_width_m)
    for pose, width in zip(grasps.poses[across], grasps.widths_m[across], strict=True):
        for box in FRANKA.boxes(width):
            axes = [np.linspace(c - h, c + h, 5) for c, h in zip(box.center, box.half_extents, strict=True)]
            local = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            world = local @ pose[:3, :3].T + pose[:3, 3]
            radial = np.linalg.norm(world[:, :2] - cylinder.center_xy, axis=1)
            inside = (radial < cylinder.radius - 0.002) & (world[:, 2] > 0) & (world[:, 2] < cylinder.height)
            assert not inside.any(), "a finger or the palm is inside the cylinder"


@pytest.mark.parametrize(("field", "value"), [
    ("slice_height_m", 0.0), ("min_slice_points", 2), ("min_slice_points", 8.5), ("max_residual", float("nan")),
    ("min_arc_deg", 400.0), ("min_inlier_fraction", 1.5), ("min_round_fraction", -0.1), ("max_axis_offset", "a lot"),
    ("max_radius_m", True),
])
def test_bad_round_body_settings_are_refused_with_the_field_and_its_default(field, value):
    with pytest.raises(ConfigError, match=f"RoundBodyConfig.{field}") as caught:
        RoundBodyConfig(**{field: value})
    assert "default" in str(caught.value)


def test_the_round_body_settings_read_from_a_mapping_and_are_checked_there():
    config = config_from_mapping(AntipodalConfig, {"round_body": {"max_residual": 0.1}, "round_body_pitches_deg": [0]})
    assert config.round_body.max_residual == 0.1 and config.round_body_pitches_deg == (0.0,)
    with pytest.raises(ConfigError, match="round_body_pitches_deg"):
        AntipodalConfig(round_body_pitches_deg=(95.0,))
    with pytest.raises(ConfigError, match="RoundBodyConfig.min_arc_deg"):
        config_from_mapping(AntipodalConfig, {"round_body": {"min_arc_deg": -1}})

