"""The hold model: a height-field mass model and the pads' capacities against the loads at lift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tograsp.core.errors import ConfigError, InputError
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import gripper_preset
from tograsp.grasping.hold import (
    GRAVITY_M_S2,
    HoldConfig,
    MassEstimate,
    contact_angles_deg,
    contact_tilt_deg,
    densities_for,
    estimate_mass,
    local_axis,
    predict_holds,
)

FRANKA = gripper_preset("franka")


def box_points(lo, hi, step=0.0025):
    """Points filling the top face of an axis-aligned box from ``lo`` to ``hi`` (the surface one camera sees)."""
    xs = np.arange(lo[0] + step / 2, hi[0], step)
    ys = np.arange(lo[1] + step / 2, hi[1], step)
    x, y = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, hi[2])])


def top_down(centre, closing, width=0.03):
    """A top-down grasp at ``centre`` closing along the horizontal unit ``closing``."""
    x = np.array([0.0, 0.0, -1.0])
    y = np.asarray(closing, dtype=float) / np.linalg.norm(closing)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    pose[:3, 3] = centre
    return GraspSet(pose[None], np.array([width]), frame="base_link")


def test_a_box_weighs_its_volume_times_its_density_with_its_centre_in_the_middle():
    points = box_points((0.40, -0.05, 0.0), (0.50, 0.05, 0.04))
    mass = estimate_mass(points, np.full(len(points), 1000.0), 0.0, HoldConfig(voxel_m=0.01))
    assert mass.volume_m3 == pytest.approx(0.1 * 0.1 * 0.04, rel=1e-6)
    assert mass.mass_kg == pytest.approx(0.4, rel=1e-6)
    assert mass.com_m == pytest.approx((0.45, 0.0, 0.02), abs=1e-6)


def test_a_dense_part_pulls_the_centre_of_mass_towards_it_and_the_catalogue_range_clips_the_mass():
    handle = box_points((0.30, -0.01, 0.0), (0.50, 0.01, 0.02))
    head = box_points((0.50, -0.05, 0.0), (0.53, 0.05, 0.03))
    points = np.vstack([handle, head])
    labels = np.concatenate([np.zeros(len(handle), int), np.ones(len(head), int)])
    density, note = densities_for(labels, {1: ("head", 7850.0)}, 800.0)
    assert set(density[labels == 1]) == {7850.0} and set(density[labels == 0]) == {800.0}
    assert "head 7850" in note
    uniform = estimate_mass(points, np.full(len(points), 800.0), 0.0)
    weighted = estimate_mass(points, density, 0.0)
    assert weighted.com_m[0] > uniform.com_m[0] + 0.03  # towards the steel head
    clipped = estimate_mass(points, density, 0.0, mass_range_kg=(0.2, 0.5))
    assert weighted.mass_kg > 0.5 and clipped.mass_kg == 0.5 and "clipped" in clipped.how
    assert clipped.com_m == weighted.com_m


def test_torsion_decides_between_a_grasp_at_the_centre_of_mass_and_one_far_along_the_handle():
    cfg = HoldConfig(friction_coefficient=1.0, torsional_friction_m=0.005, min_margin=1.0)
    rod = box_points((0.20, -0.01, 0.0), (0.60, 0.01, 0.02))
    mass = MassEstimate(1.0, (0.40, 0.0, 0.01), 1e-4, "given")
    capacity = 2 * 0.005 * FRANKA.grip_force_n  # 0.7 N m
    lever = capacity / (1.0 * GRAVITY_M_S2)  # 7.1 cm: where the weight's torque equals the capacity
    near = top_down((0.40 + 0.5 * lever, 0.0, 0.015), (0, 1, 0), 0.02)
    far = top_down((0.40 + 1.5 * lever, 0.0, 0.015), (0, 1, 0), 0.02)
    (held,) = predict_holds(near, rod, mass, FRANKA, cfg)
    (slips,) = predict_holds(far, rod, mass, FRANKA, cfg)
    assert held.holds and held.limiting == "torsion" and held.margin == pytest.approx(2.0, rel=0.02)
    assert not slips.holds and slips.margin == pytest.approx(2 / 3, rel=0.02)
    assert slips.torsion_nm == pytest.approx(GRAVITY_M_S2 * 1.5 * lever, rel=0.02)
    assert "slips" in slips.reason and "torsion" in slips.reason and "min_margin 1" in slips.reason
    assert held.jaw_points >= cfg.min_jaw_points


def test_tipping_in_the_pads_plane_is_resisted_by_the_friction_couple_and_the_patch():
    # a side grasp closing vertically on a horizontal bar, the centre of mass 10 cm further along the approach:
    # gravity tips the bar about the grasp's z axis (across the fingers)
    bar = np.stack(np.meshgrid(np.arange(0.390, 0.4001, 0.001), np.arange(-0.03, 0.03, 0.002),
                               np.arange(0.085, 0.1151, 0.0025), indexing="ij"), axis=-1).reshape(-1, 3)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # x approach, y closing (up), z
    pose[:3, 3] = (0.40, 0.0, 0.10)
    width = 0.03
    grasp = GraspSet(pose[None], np.array([width]), frame="base_link")
    mass = MassEstimate(1.0, (0.50, 0.0, 0.10), 1e-4, "given")
    (verdict,) = predict_holds(grasp, bar, mass, FRANKA)
    grip, mu = FRANKA.grip_force_n, HoldConfig().friction_coefficient
    capacity = mu * grip * width + 2 * grip * 0.005  # the couple, and the 1 cm patch behind the fingertips
    assert verdict.tipping_nm == pytest.approx(0.1 * GRAVITY_M_S2, rel=1e-6) and verdict.torsion_nm < 1e-9
    assert verdict.tipping_capacity_nm == pytest.approx(capacity, rel=1e-6)
    assert verdict.limiting == "tipping" and verdict.margin == pytest.approx(capacity / (0.1 * GRAVITY_M_S2))


def test_the_weight_beyond_the_pads_sliding_friction_slips():
    rod = box_points((0.39, -0.01, 0.0), (0.41, 0.01, 0.02))
    grasp = top_down((0.40, 0.0, 0.015), (0, 1, 0), 0.02)
    capacity = 2 * 1.2 * FRANKA.grip_force_n
    heavy = MassEstimate(1.5 * capacity / GRAVITY_M_S2, (0.40, 0.0, 0.01), 1e-5, "given")
    (verdict,) = predict_holds(grasp, rod, heavy, FRANKA)
    assert not verdict.holds and verdict.limiting == "sliding" and verdict.margin == pytest.approx(2 / 3)


def test_jaws_closing_beside_the_object_are_predicted_not_to_hold():
    rod = box_points((0.20, -0.01, 0.0), (0.60, 0.01, 0.02))
    mass = MassEstimate(0.2, (0.40, 0.0, 0.01), 1e-4, "given")
    beside = top_down((0.40, 0.10, 0.015), (1, 0, 0), 0.02)
    (verdict,) = predict_holds(beside, rod, mass, FRANKA)
    assert not verdict.holds and verdict.limiting == "contact" and verdict.jaw_points == 0
    assert "fewer than min_jaw_points" in verdict.reason
    assert math.isfinite(verdict.as_dict()["margin"])


def test_bad_input_and_configuration_get_typed_errors():
    with pytest.raises(InputError, match="above the table"):
        estimate_mass(np.array([[0.0, 0.0, -0.01]]), np.array([800.0]), 0.0)
    with pytest.raises(InputError, match="densities"):
        estimate_mass(np.zeros((3, 3)), np.zeros(2), 0.0)
    with pytest.raises(InputError, match="mass_kg"):
        MassEstimate(0.0, (0.0, 0.0, 0.0), 0.0, "")
    for bad in ({"friction_coefficient": 0.0}, {"torsional_friction_m": -1.0}, {"min_margin": float("nan")},
                {"min_jaw_points": -1}, {"default_density_kg_m3": 0.0}, {"axis_radius_m": 0.0},
                {"axis_min_elongation": 0.5}):
        with pytest.raises(ConfigError):
            HoldConfig(**bad)


def test_the_default_pad_friction_is_the_simulated_pads_so_the_model_predicts_the_simulator():
    from tograsp.sim.gripper import GripperSimConfig

    sliding, torsional, _ = GripperSimConfig().finger_friction
    assert (HoldConfig().friction_coefficient, HoldConfig().torsional_friction_m) == (sliding, torsional)


def lying_rod_points(radius, axis_z, length=0.2, step=0.001, seed=0, noise=0.0):
    """The upper half of a rod lying along base y (axis at height ``axis_z``, x = 0.4): what a camera above sees."""
    rng = np.random.default_rng(seed)
    angles = np.arange(0.0, math.pi + 1e-9, step / radius)  # 0 .. 180 deg over the top
    ys = np.arange(-length / 2, length / 2, step)
    a, y = np.meshgrid(angles, ys, indexing="ij")
    pts = np.column_stack([0.4 + radius * np.cos(a).ravel(), y.ravel(), axis_z + radius * np.sin(a).ravel()])
    return pts + rng.normal(0.0, noise, pts.shape)


def in_grasp_frame(points, grasps):
    pose = grasps.poses[0]
    return (points - pose[:3, 3]) @ pose[:3, :3]


@pytest.mark.parametrize("above_axis", [0.0, 0.004, 0.008])
def test_a_round_section_centred_beyond_the_fingertips_tilts_the_contacts_by_asin_of_its_offset(above_axis):
    radius, axis_z = 0.015, 0.015
    rod = lying_rod_points(radius, axis_z, noise=0.0003)
    grasp = top_down((0.40, 0.0, axis_z + above_axis), (1, 0, 0), 2 * radius + 0.006)
    tilt = contact_tilt_deg(in_grasp_frame(rod, grasp), 2 * radius + 0.006, FRANKA, 0.0015)
    assert tilt == pytest.approx(math.degrees(math.asin(above_axis / radius)), abs=1.5)


def test_a_flat_sided_section_or_a_centre_behind_the_tips_gets_no_tilt():
    bar = np.vstack([box_points((0.385, -0.1, 0.0), (0.415, 0.1, 0.03)),  # the top face and both vertical sides
                     *[np.column_stack([np.full(400, x), np.repeat(np.linspace(-0.1, 0.1, 20), 20),
                                        np.tile(np.linspace(0.0, 0.03, 20), 20)]) for x in (0.385, 0.415)]])
    grasp = top_down((0.40, 0.0, 0.02), (1, 0, 0), 0.036)
    assert contact_tilt_deg(in_grasp_frame(bar, grasp), 0.036, FRANKA, 0.0015) == 0.0
    rod = lying_rod_points(0.015, 0.015)
    below_axis = top_down((0.40, 0.0, 0.010), (1, 0, 0), 0.036)  # tips below the axis: the section holds it in
    assert contact_tilt_deg(in_grasp_frame(rod, below_axis), 0.036, FRANKA, 0.0015) == 0.0


def test_pads_closing_high_on_a_lying_handle_are_predicted_to_slip_where_the_same_grasp_at_its_axis_holds():
    radius, axis_z = 0.015, 0.015
    rod = lying_rod_points(radius, axis_z)
    mass = MassEstimate(0.8, (0.40, 0.06, 0.015), 1e-4, "given")  # a hammer: its head 6 cm along the handle
    width = 2 * radius + 0.006
    (level,) = predict_holds(top_down((0.40, 0.0, axis_z), (1, 0, 0), width), rod, mass, FRANKA)
    (high,) = predict_holds(top_down((0.40, 0.0, axis_z + 0.012), (1, 0, 0), width), rod, mass, FRANKA)
    assert level.holds and level.contact_tilt_deg < 2.0
    phi = math.atan(HoldConfig().friction_coefficient)
    assert high.contact_tilt_deg == pytest.approx(math.degrees(math.asin(0.8)), abs=2.0)  # 53 deg: beyond the cone
    assert high.torsion_capacity_nm == 0.0 and high.sliding_capacity_n == 0.0
    (middle,) = predict_holds(top_down((0.40, 0.0, axis_z + 0.006), (1, 0, 0), width), rod, mass, FRANKA)
    usable = math.tan(phi - math.radians(middle.contact_tilt_deg)) / math.tan(phi)  # 24 deg: part of the cone left
    assert 0.2 < usable < 0.6
    assert middle.torsion_capacity_nm == pytest.approx(usable * level.torsion_capacity_nm, rel=1e-6)
    assert not high.holds and "face back" in high.reason and "of the friction usable" in high.reason
    (off,) = predict_holds(top_down((0.40, 0.0, axis_z + 0.012), (1, 0, 0), width), rod, mass, FRANKA,
                           HoldConfig(round_fit_rms_m=None))
    assert off.holds and off.contact_tilt_deg == 0.0


def test_the_local_axis_of_a_lying_handle_is_along_it_and_a_blob_or_a_sparse_patch_has_none():
    rod = lying_rod_points(0.015, 0.015, noise=0.0003)  # a 30 mm handle: elongated 2.7 times in a 5 cm ball
    axis = local_axis(rod, np.array([0.40, 0.0, 0.02]), 0.05, 2.5)
    assert axis is not None and abs(axis[1]) > 0.99  # the rod lies along base y
    blob = np.vstack([box_points((0.36, -0.04, 0.0), (0.44, 0.04, 0.06)),  # a cube's top and two sides
                      box_points((0.36, -0.04, 0.0), (0.44, 0.04, 0.06))[:, [0, 2, 1]]])
    assert local_axis(blob, np.array([0.40, 0.0, 0.03]), 0.05, 2.5) is None
    assert local_axis(rod, np.array([0.40, 0.0, 0.02]), 0.05, 3.0) is None  # not elongated enough for 3
    assert local_axis(rod, np.array([0.40, 0.0, 0.02]), 0.002, 2.5) is None  # too few points in the ball


@pytest.mark.parametrize("yaw_deg", [0.0, 10.0, 20.0])
def test_a_closing_axis_turned_off_square_to_a_handle_reads_its_yaw_and_the_tilt_across_the_handle(yaw_deg):
    radius, axis_z, above_axis = 0.015, 0.015, 0.006
    rod = lying_rod_points(radius, axis_z, noise=0.0003)
    yaw = math.radians(yaw_deg)
    width = 2 * radius / math.cos(yaw) + 0.006  # the slanted cut across the rod is wider
    grasp = top_down((0.40, 0.0, axis_z + above_axis), (math.cos(yaw), math.sin(yaw), 0.0), width)
    local = in_grasp_frame(rod, grasp)
    axis_local = np.array([0.0, 1.0, 0.0]) @ grasp.poses[0][:3, :3]
    tilt, measured_yaw = contact_angles_deg(local, width, FRANKA, 0.0015, axis_local)
    assert measured_yaw == pytest.approx(yaw_deg, abs=0.01)
    assert tilt == pytest.approx(math.degrees(math.asin(above_axis / radius)), abs=1.5)
    assert contact_angles_deg(local, width, FRANKA, 0.0015) == (contact_tilt_deg(local, width, FRANKA, 0.0015), 0.0)
    along_approach = np.array([1.0, 0.05, 0.0])  # a shaft standing under a top-down grasp: no section across it
    assert contact_angles_deg(local, width, FRANKA, 0.0015, along_approach)[1] == 0.0


def test_a_yawed_grasp_on_a_lying_handle_loses_friction_the_square_one_keeps_and_says_so():
    radius, axis_z = 0.015, 0.015
    rod = lying_rod_points(radius, axis_z, noise=0.0003)
    mass = MassEstimate(1.0, (0.40, 0.10, 0.015), 1e-4, "given")  # a 1 kg hammer, its centre of mass 10 cm away
    centre = (0.40, 0.0, axis_z + 0.004)
    (square,) = predict_holds(top_down(centre, (1, 0, 0), 0.036), rod, mass, FRANKA)
    yaw = math.radians(15.0)
    (yawed,) = predict_holds(top_down(centre, (math.cos(yaw), math.sin(yaw), 0.0), 0.038), rod, mass, FRANKA)
    assert square.contact_yaw_deg < 2.0 and yawed.contact_yaw_deg == pytest.approx(15.0, abs=2.0)
    phi = math.atan(HoldConfig().friction_coefficient)

    def usable(p):
        return math.tan(phi - math.radians(p.contact_tilt_deg + p.contact_yaw_deg)) / math.tan(phi)

    assert yawed.torsion_capacity_nm == pytest.approx(usable(yawed) / usable(square) * square.torsion_capacity_nm,
                                                      rel=0.02)
    assert square.holds and not yawed.holds  # 1.7 x the torsion square to the handle, 0.9 x turned 15 deg
    assert "yawed 15 deg off the part's axis" in yawed.reason and "yawed" not in square.reason
    (off,) = predict_holds(top_down(centre, (math.cos(yaw), math.sin(yaw), 0.0), 0.038), rod, mass, FRANKA,
                           HoldConfig(axis_radius_m=None))
    assert off.contact_yaw_deg == 0.0 and off.margin > yawed.margin
    assert yawed.as_dict()["contact_yaw_deg"] == pytest.approx(yawed.contact_yaw_deg, abs=0.05)
