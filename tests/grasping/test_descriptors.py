"""Descriptors of hand-made poses and the numbered overlay."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.grasping.scenes import look_at
from tograsp.core.errors import InputError
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import gripper_preset
from tograsp.core.observation import Observation
from tograsp.core.records import Candidates
from tograsp.grasping.descriptors import describe_grasps, descriptor_table
from tograsp.grasping.overlay import draw_candidate_overlay


def _pose(approach, closing, position):
    a, c = np.asarray(approach, float), np.asarray(closing, float)
    a, c = a / np.linalg.norm(a), c / np.linalg.norm(c)
    T = np.eye(4)
    T[:3, :3] = np.stack([a, c, np.cross(a, c)], axis=1)
    T[:3, 3] = position
    return T


@pytest.fixture
def observation():
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    T = look_at([0.5, 0.0, 0.8], [0.5, 0.0, 0.0])  # overhead, robot base at the origin
    return Observation(np.full((480, 640, 3), 200, np.uint8), np.ones((480, 640), np.float32), K, T,
                       base_frame="base_link")


def test_hand_made_poses(observation):
    poses = np.stack([
        _pose([0, 0, -1], [0, 1, 0], [0.5, 0.0, 0.14]),     # top-down, upper third
        _pose([1, 0, 0], [0, 1, 0], [0.5, 0.0, 0.08]),      # horizontal, pointing away from the base
        _pose([-1, 0, -0.2], [0, 1, 0], [0.5, 0.0, 0.02]),  # towards the base, lower third
        _pose([0, 1, 0], [1, 0, 0], [0.5, 0.0, 0.08]),      # sideways: neutral
    ])
    grasps = GraspSet(poses, [0.04] * 4, scores=[0.9, 0.5, 0.4, 0.3], frame="base_link")
    parts = Candidates(np.stack([np.ones((480, 640), bool)]), ("body",), np.array([1.0]), ("test",))
    d = describe_grasps(grasps, observation, table_z_m=0.0, object_top_z_m=0.15, parts=parts)
    assert [x.id for x in d] == [1, 2, 3, 4]
    assert d[0].approach_tilt_deg == pytest.approx(0.0, abs=1e-6)
    assert d[1].approach_tilt_deg == pytest.approx(90.0)
    assert d[2].approach_tilt_deg == pytest.approx(90 - np.degrees(np.arctan(0.2)), abs=1e-6)
    assert [x.arm_alignment for x in d] == ["neutral", "facing_outwards", "facing_inwards", "neutral"]
    assert [x.z_tag for x in d] == ["upper", "middle", "lower", "middle"]
    assert d[0].z_m == pytest.approx(0.14)
    np.testing.assert_allclose(d[0].pixel_uv, [319.5, 239.5], atol=1e-6)  # straight below the camera
    assert d[0].part_label == "body"
    table = descriptor_table(d)
    assert table[0]["z_height_cm"] == 14.0 and table[1]["arm_alignment"] == "facing_outwards"
    assert "keep_free_clearance_cm" not in table[0]  # nothing kept free was measured
    measured = descriptor_table((dataclasses.replace(d[0], keep_free_clearance_m=0.0234),))
    assert measured[0]["keep_free_clearance_cm"] == 2.3
    assert "contact_tilt_deg" not in table[0]  # the hold model did not run
    slipping = dataclasses.replace(d[0], predicted_hold=False, hold_margin=0.4, hold_limiting="torsion",
                                   contact_tilt_deg=33.26, contact_yaw_deg=11.04)
    modelled = descriptor_table((slipping,))
    assert modelled[0]["contact_tilt_deg"] == 33.3 and modelled[0]["predicted_hold"] is False
    assert modelled[0]["contact_yaw_deg"] == 11.0


def test_descriptor_input_checks(observation):
    grasps = GraspSet(np.eye(4)[None], [0.04], frame="camera")
    with pytest.raises(InputError, match="base frame"):
        describe_grasps(grasps, observation, 0.0, 0.1)
    with pytest.raises(InputError, match="object_top_z_m"):
        describe_grasps(GraspSet(np.eye(4)[None], [0.04], frame="base_link"), observation, 0.1, 0.05)


def test_overlay_draws_ids_where_the_grasps_are(observation):
    rng = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    poses = np.repeat(np.eye(4)[None], 2, axis=0)
    poses[:, :3, :3] = rng  # approach straight down
    poses[0, :3, 3], poses[1, :3, 3] = [0.45, -0.05, 0.05], [0.55, 0.08, 0.05]
    grasps = GraspSet(poses, [0.05, 0.05], scores=[0.8, 0.6], frame="base_link")
    d = describe_grasps(grasps, observation, 0.0, 0.1)
    image = draw_candidate_overlay(observation, grasps, d, gripper_preset("franka"), highlight_id=2)
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    changed = np.any(image != image[0, 0], axis=2)
    for x in d:
        u, v = (int(round(c)) for c in x.pixel_uv)
        assert changed[v - 25:v + 25, u - 25:u + 25].sum() > 50  # a label and a gripper near the grasp
    assert not changed[:40, :40].any()  # and nothing in an empty corner
    with pytest.raises(InputError, match="one per grasp"):
        draw_candidate_overlay(observation, grasps, d[:1], gripper_preset("franka"))


def test_zoomed_overlay_keeps_labels_on_their_grasps(observation):
    from tograsp.grasping.overlay import overlay_crop_box

    rng = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    poses = np.repeat(np.eye(4)[None], 2, axis=0)
    poses[:, :3, :3] = rng
    poses[0, :3, 3], poses[1, :3, 3] = [0.48, -0.02, 0.05], [0.52, 0.02, 0.05]
    grasps = GraspSet(poses, [0.05, 0.05], scores=[0.8, 0.6], frame="base_link")
    d = describe_grasps(grasps, observation, 0.0, 0.1)
    uv = np.array([x.pixel_uv for x in d])
    crop = overlay_crop_box(uv, (640, 480), margin_px=40)
    u0, v0, u1, v1 = crop
    assert (u1 - u0) * 480 == pytest.approx((v1 - v0) * 640, abs=640)  # the image's aspect ratio
    assert np.all((uv >= [u0 + 40, v0 + 40]) & (uv <= [u1 - 40, v1 - 40]))
    image = draw_candidate_overlay(observation, grasps, d, gripper_preset("franka"), crop=crop)
    assert image.shape == (480, 640, 3)
    changed = np.any(image != image[0, 0], axis=2)
    scale = np.array([640 / (u1 - u0), 480 / (v1 - v0)])
    for u, v in (uv - [u0, v0]) * scale:
        assert changed[int(v) - 25:int(v) + 25, int(u) - 25:int(u) + 25].sum() > 50
    with pytest.raises(InputError, match="inside the 640x480 image"):
        draw_candidate_overlay(observation, grasps, d, gripper_preset("franka"), crop=(0, 0, 700, 480))


def test_the_part_label_is_the_part_the_pads_touch_not_the_one_behind_the_centre(observation):
    from tograsp.core.errors import ConfigError
    from tograsp.grasping.descriptors import DescriptorConfig

    # a body surface 3.5 cm above the table all round, and a raised top (10 cm) straight below the camera
    # where a grasp's centre projects: the centre's pixel says "top", the pads touch the body
    rows, cols = np.mgrid[0:480, 0:640]
    top = (rows - 239.5) ** 2 + (cols - 319.5) ** 2 < 10 ** 2
    depth = np.where(top, 0.70, 0.765).astype(np.float32)
    seen = Observation(observation.rgb, depth, observation.K, observation.T_base_from_cam, base_frame="base_link")
    parts = Candidates(np.stack([top, ~top]), ("top", "lower body"), np.array([1.0, 1.0]), ("test", "test"))
    across = _pose([0, 0, -1], [0, 1, 0], [0.5, 0.0, 0.03])  # top-down, pads 3 cm to each side, 4 cm high
    above = _pose([0, 0, -1], [0, 1, 0], [0.5, 0.0, 0.08])   # its pads 4.5 cm above the body: touch nothing seen
    grasps = GraspSet(np.stack([across, above]), [0.06, 0.06], frame="base_link")
    by_contacts = describe_grasps(grasps, seen, 0.0, 0.12, parts)
    by_centre = describe_grasps(grasps, seen, 0.0, 0.12, parts, DescriptorConfig(label_by="centre"))
    assert [d.part_label for d in by_contacts] == ["lower body", "top"]  # the second falls back to its centre
    assert [d.part_label for d in by_centre] == ["top", "top"]
    with pytest.raises(ConfigError, match="label_by"):
        DescriptorConfig(label_by="pads")
    with pytest.raises(ConfigError, match="contact_distance_m"):
        DescriptorConfig(contact_distance_m=-0.01)
