"""Antipodal proposer on ray-cast scenes with known geometry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.grasping.scenes import Box, Cylinder
from tograsp.core.errors import ConfigError, InputError
from tograsp.core.gripper import gripper_preset
from tograsp.grasping.antipodal import AntipodalConfig, AntipodalProposer, propose_antipodal

FRANKA = gripper_preset("franka")
MARGIN = AntipodalConfig().jaw_margin_m


def _world(result, observation):
    return result.grasps.transformed(observation.T_base_from_cam, "world")


def _inside_box(points, box: Box, shrink=0.002):
    lo = np.asarray(box.center) - box.half + shrink
    hi = np.asarray(box.center) + box.half - shrink
    return np.all((points > lo) & (points < hi), axis=-1)


def _hand_samples(grasps):
    """Points filling both fingers and the palm of every grasp, world frame: (N, S, 3)."""
    out = []
    for pose, width in zip(grasps.poses, grasps.widths_m, strict=True):
        boxes = FRANKA.boxes(width)
        pts = []
        for box in boxes:
            axes = [np.linspace(c - h, c + h, 5) for c, h in zip(box.center, box.half_extents, strict=True)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            pts.append(grid)
        local = np.concatenate(pts)
        out.append(local @ pose[:3, :3].T + pose[:3, 3])
    return np.asarray(out)


def _vertical(grasps, tol_deg=15.0):
    return np.degrees(np.arccos(np.clip(-grasps.approach[:, 2], -1, 1))) < tol_deg


def _closing_along(grasps, axis, tol_deg=20.0):
    cos = np.abs(grasps.closing @ np.asarray(axis, float))
    return np.degrees(np.arccos(np.clip(cos, 0, 1))) < tol_deg


def test_box_grasps_close_across_its_short_side(overhead):
    box = Box((0.0, 0.0, 0.03), (0.025, 0.06, 0.03))
    obs = overhead([box])
    result = propose_antipodal(obs)
    grasps = _world(result, obs)
    assert len(grasps) >= 5
    top_down_x = _vertical(grasps) & _closing_along(grasps, [1, 0, 0])
    assert top_down_x.any()
    np.testing.assert_allclose(grasps.widths_m[top_down_x], 0.05 + 2 * MARGIN, atol=0.006)
    # the long side (0.12 m) exceeds the 0.08 m stroke: never closed along it from above
    assert not (_vertical(grasps) & _closing_along(grasps, [0, 1, 0])).any()
    assert np.all(grasps.widths_m <= FRANKA.max_width_m)
    assert np.all((grasps.scores >= 0) & (grasps.scores <= 1))
    assert np.all(np.diff(grasps.scores) <= 1e-12)


def test_cylinder_top_down_width_matches_diameter(overhead):
    cylinder = Cylinder((0.0, 0.0), 0.03, 0.1)
    obs = overhead([cylinder])
    grasps = _world(propose_antipodal(obs), obs)
    down = _vertical(grasps)
    assert down.any()
    np.testing.assert_allclose(grasps.widths_m[down], 0.06 + 2 * MARGIN, atol=0.008)
    # grasp centres lie on the cylinder's axis side of its top, not beside it
    assert np.all(np.linalg.norm(grasps.centers[down, :2], axis=1) < 0.03)


def test_no_grasp_penetrates_the_table_or_a_neighbour(overhead):
    # a 1.15 cm gap, narrower than a finger
    boxes = [Box((-0.04, 0.0, 0.03), (0.02, 0.03, 0.03)), Box((0.0115, 0.0, 0.04), (0.02, 0.03, 0.04))]
    obs = overhead(boxes)
    result = propose_antipodal(obs)
    grasps = _world(result, obs)
    assert len(grasps) > 0
    assert result.stats["rejected"]["squeezes_neighbour"] > 0
    samples = _hand_samples(grasps)
    assert samples[..., 2].min() > -1e-3, "a hand reaches below the table"
    for box in boxes:
        assert not _inside_box(samples, box).any(), "a finger or the palm is inside an object"


def test_mask_guided_mode_seeds_only_in_the_region(overhead):
    left, right = Box((-0.1, 0.0, 0.03), (0.02, 0.02, 0.03)), Box((0.1, 0.0, 0.03), (0.02, 0.02, 0.03))
    obs = overhead([left, right])
    both = _world(propose_antipodal(obs), obs)
    assert (both.centers[:, 0] < 0).any() and (both.centers[:, 0] > 0).any()
    # region = pixels of the right box: project its top face centre and take the image half
    region = np.zeros((obs.height, obs.width), bool)
    region[:, obs.width // 2 + 40:] = True
    only_right = _world(propose_antipodal(obs, region), obs)
    assert len(only_right) > 0
    assert np.all(only_right.centers[:, 0] > 0.05)


def test_deterministic_for_a_seed(overhead):
    obs = overhead([Cylinder((0.02, 0.01), 0.025, 0.08)])
    a = propose_antipodal(obs, config=AntipodalConfig(seed=3)).grasps
    b = AntipodalProposer(AntipodalConfig(seed=3)).propose(obs)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.scores, b.scores)


def test_empty_scene_and_bad_input(overhead):
    obs = overhead([])
    result = propose_antipodal(obs)
    assert len(result.grasps) == 0 and result.table is not None
    with pytest.raises(InputError, match="at least one True pixel"):
        propose_antipodal(obs, np.zeros((obs.height, obs.width), bool))
    with pytest.raises(InputError, match=r"shape \(480, 640\)"):
        propose_antipodal(obs, np.ones((10, 10), bool))
    with pytest.raises(InputError, match="gripper"):
        AntipodalProposer(AntipodalConfig(gripper="three_finger"))


def test_table_plane_is_found_in_camera_frame(overhead):
    obs = overhead([Box((0.0, 0.0, 0.03), (0.025, 0.025, 0.03))])
    result = propose_antipodal(obs)
    normal_world = obs.T_base_from_cam[:3, :3] @ result.table.normal
    np.testing.assert_allclose(normal_world, [0, 0, 1], atol=0.01)
    assert result.stats["kept"] == len(result.grasps)


def test_a_tool_lying_flat_gets_top_down_grasps_above_the_table(overhead):
    # a 10 mm bar (a comb's grip): the shallowest fixed insertion (12 mm) would put the tips below the
    # table, so only the table-limited depth reaches it; that depth has no floor at the fixed depths
    bar = Box((0.0, 0.0, 0.005), (0.08, 0.012, 0.005))
    obs = overhead([bar])
    cfg = AntipodalConfig()
    grasps = _world(propose_antipodal(obs, None, cfg), obs)
    down = _vertical(grasps) & _closing_along(grasps, [0, 1, 0])
    assert down.any()
    tips = grasps.centers[down]  # the grasp frame's origin is the fingertip centre
    assert np.all(tips[:, 2] >= cfg.table_clearance_m - 1e-4)
    assert np.all(tips[:, 2] < 0.01)  # below the bar's top: the pads close on its sides


def test_the_object_height_threshold_follows_the_measured_table_noise(overhead):
    # a 4.5 mm flat piece (a spoon's handle) lies below the fixed 6 mm table margin; on a clean table
    # the measured spread of the table's heights is ~0 and the floor (2 mm) applies
    flat = Box((0.0, 0.0, 0.00225), (0.06, 0.012, 0.00225))
    obs = overhead([flat])
    measured = propose_antipodal(obs, None, AntipodalConfig())
    fixed = propose_antipodal(obs, None, AntipodalConfig(table_noise_sigmas=0.0))
    assert measured.stats["object_height_threshold_m"] == pytest.approx(AntipodalConfig().min_object_height_m)
    assert fixed.stats["object_height_threshold_m"] == pytest.approx(AntipodalConfig().table_distance_m)
    assert measured.stats["object_points"] > 20 and fixed.stats["object_points"] == 0


def test_a_region_lying_within_the_table_noise_keeps_its_points(overhead):
    # a 2.5 mm stamped handle under 1 mm depth noise: the measured noise threshold (~4 mm) hides it
    # from the whole-scene proposer, but a region the segmenter found by colour keeps its points
    from tograsp.core.observation import Observation

    flat = Box((0.0, 0.0, 0.00125), (0.06, 0.007, 0.00125))
    clean = overhead([flat])
    noisy_depth = clean.depth_m + np.random.default_rng(0).normal(0.0, 0.001, clean.depth_m.shape)
    obs = Observation(clean.rgb, noisy_depth.astype(np.float32), clean.K, clean.T_base_from_cam,
                      base_frame=clean.base_frame)
    region = np.abs(clean.depth_m - overhead([]).depth_m) > 1e-4
    whole = propose_antipodal(obs, None, AntipodalConfig())
    assert whole.stats["object_height_threshold_m"] > 0.0025 and len(whole.grasps) == 0
    kept = propose_antipodal(obs, region, AntipodalConfig())
    assert kept.stats["region_height_threshold_m"] < 0.002 and len(kept.grasps) > 0
    off = propose_antipodal(obs, region, AntipodalConfig(flat_region_fraction=0.0))
    assert "region_height_threshold_m" not in off.stats and len(off.grasps) == 0



def test_the_fingertips_go_lower_on_a_region_lying_flat(overhead):
    # a 2.5 mm stamped handle found by colour: the tips go down to flat_tip_height_m, so more pad
    # squeezes it than at the general clearance; a standing bar keeps the general clearance
    flat = Box((0.0, 0.0, 0.00125), (0.06, 0.007, 0.00125))
    obs = overhead([flat])
    region = np.abs(obs.depth_m - overhead([]).depth_m) > 1e-4
    table = AntipodalConfig(flat_region_fraction=0.5, table_noise_sigmas=0.0)  # the fixed margin: the region is flat
    low = propose_antipodal(obs, region, table)
    off = propose_antipodal(obs, region, dataclasses.replace(table, flat_tip_height_m=0.001))
    assert low.stats["fingertips_above_table_m"] == pytest.approx(0.0005)
    assert "fingertips_above_table_m" not in off.stats
    low_tips, off_tips = (_world(r, obs).centers[:, 2].min() for r in (low, off))
    assert low_tips == pytest.approx(0.0005, abs=2e-4) and off_tips >= 0.001 - 1e-4
    bar = Box((0.0, 0.0, 0.01), (0.06, 0.008, 0.01))
    standing = overhead([bar])
    upright = propose_antipodal(standing, np.abs(standing.depth_m - overhead([]).depth_m) > 1e-4, table)
    assert "fingertips_above_table_m" not in upright.stats
    assert _world(upright, standing).centers[:, 2].min() >= 0.001 - 1e-4

def test_a_body_near_the_stroke_is_taken_with_the_hand_fully_open(overhead):
    # 7.6 cm across: with 4 mm a jaw it needs 8.4 cm, more than the 8 cm stroke; fully open leaves 2 mm a jaw
    cylinder = Cylinder((0.0, 0.0), 0.038, 0.12)
    obs = overhead([cylinder])

    def across_the_axis(grasps):  # top-down, the jaws closing on a line within 5 mm of the axis (a diameter)
        closing = grasps.closing[:, :2] / np.linalg.norm(grasps.closing[:, :2], axis=1, keepdims=True)
        centre = grasps.centers[:, :2]
        offset = np.abs(closing[:, 0] * centre[:, 1] - closing[:, 1] * centre[:, 0])
        return _vertical(grasps) & (offset < 0.005)

    wide = _world(propose_antipodal(obs), obs)
    assert across_the_axis(wide).any()
    assert np.allclose(wide.widths_m[across_the_axis(wide)], FRANKA.max_width_m)
    strict = propose_antipodal(obs, None, AntipodalConfig(min_jaw_margin_m=AntipodalConfig().jaw_margin_m))
    assert not across_the_axis(_world(strict, obs)).any()  # the old rule: never closed across the body from above
    # a chord off the axis is shorter than the stroke: seen whole with the completed back, it may be taken
    chords = _vertical(wide) & ~across_the_axis(wide)
    assert np.all(wide.widths_m[chords] <= FRANKA.max_width_m)


# ------------------------------------------------------------------- settings (found by the fuzz suite, bench fuzz)

_NAN, _INF = float("nan"), float("inf")


def test_the_time_budget_stops_the_seeds_and_says_so(overhead):
    obs = overhead([Box((0.0, 0.0, 0.03), (0.025, 0.06, 0.03)), Cylinder((0.12, 0.0), 0.03, 0.1)])
    needy = AntipodalConfig(min_candidates=1000)  # would evaluate every seed
    full = propose_antipodal(obs, config=needy)
    hurried = propose_antipodal(obs, config=dataclasses.replace(needy, time_budget_s=1e-9))
    assert "trimmed" not in full.stats and full.stats["seeds"] > 1
    assert hurried.stats["seeds"] == 1  # the first seed always runs
    assert hurried.stats["trimmed"] == f"the 1e-09 s time budget ran out after 1 of {full.stats['seeds']} seeds"
    assert len(hurried.grasps) <= len(full.grasps)
    assert "trimmed" not in propose_antipodal(obs, config=dataclasses.replace(needy, time_budget_s=0.0)).stats


def test_a_cloud_with_too_many_voxels_is_averaged_in_larger_ones(overhead):
    obs = overhead([Box((0.0, 0.0, 0.03), (0.025, 0.06, 0.03))])
    plain = propose_antipodal(obs)
    coarse = propose_antipodal(obs, config=AntipodalConfig(max_voxels=1000))
    assert "downsampled" not in plain.stats and plain.stats["voxels"] > 1000
    assert coarse.stats["voxels"] <= 1000 and "averaged in" in coarse.stats["downsampled"]
    assert coarse.stats["points"] == plain.stats["points"]


def test_the_defaults_and_a_quarter_to_four_times_each_are_accepted():
    AntipodalConfig()
    for item in dataclasses.fields(AntipodalConfig):
        default = item.default
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            continue
        for factor in (0.25, 4.0):  # as the fuzz suite's valid_scaled cases scale them
            value = default * factor if default else factor
            value = max(1, round(value)) if isinstance(default, int) else value
            if item.name == "max_view_angle_deg":
                value = min(value, 180.0)  # an angle between two directions
            assert getattr(AntipodalConfig(**{item.name: value}), item.name) == value


def test_every_setting_is_checked():
    for item in dataclasses.fields(AntipodalConfig):
        with pytest.raises(ConfigError, match=rf"^AntipodalConfig\.{item.name}: expected .* \(the default is"):
            AntipodalConfig(**{item.name: "text" if item.name != "gripper" else 3})


@pytest.mark.parametrize("name, value", [
    ("seed", -1), ("seed", 2**63), ("seed", 1.0), ("num_seeds", -(2**63)), ("num_seeds", 0), ("num_seeds", 1_000_001),
    ("max_seeds", 0), ("max_seeds", 10**9), ("min_candidates", -1), ("max_grasps", 0), ("max_grasps", 2**63 - 1),
    ("table_ransac_iterations", 0), ("table_ransac_iterations", 10**20), ("normal_neighbours", 2),
    ("min_cluster_points", 0), ("min_support_points", -3), ("num_seeds", True),
    ("closing_angles_deg", ()), ("tilt_angles_deg", ()), ("insertion_depths_m", ()),
    ("insertion_depths_m", (_NAN, _NAN, _NAN)), ("insertion_depths_m", (-1.0, -1.0, -1.0)),
    ("tilt_angles_deg", (1e308, 1e308, 1e308)), ("closing_angles_deg", (0.0, _INF)), ("tilt_angles_deg", ("x",)),
    ("voxel_size_m", 0.0), ("voxel_size_m", 1e-300), ("voxel_size_m", _NAN), ("voxel_size_m", 1e308),
    ("max_range_m", _INF), ("max_range_m", -0.0), ("table_distance_m", -1e-9), ("table_noise_sigmas", -1.0),
    ("cluster_tolerance_m", 0.5), ("local_radius_m", 0.0), ("jaw_margin_m", 3.0), ("table_clearance_m", -_INF),
    ("max_view_angle_deg", 400.0), ("nms_angle_deg", 181.0), ("friction_coefficient", 3.0),
    ("friction_coefficient", 3**0.5), ("max_contact_offset", -0.5), ("occlusion_tolerance_m", 1e308),
    ("score_weights", (0.0,) * 6), ("score_weights", (-1.0,) * 6), ("score_weights", (_NAN,) * 6),
    ("score_weights", (1.0,) * 5), ("score_weights", (1e308,) * 6),
    ("gripper", "three_finger"), ("top_down", 1), ("time_budget_s", -1.0), ("time_budget_s", _INF),
    ("max_voxels", 10), ("max_voxels", 10**9),
])
def test_an_out_of_range_setting_is_a_config_error(name, value):
    with pytest.raises(ConfigError, match=rf"^AntipodalConfig\.{name}: expected .*, got .*the default is"):
        AntipodalConfig(**{name: value})


def test_too_many_hand_frames_per_seed_are_refused():
    many = tuple(float(a) for a in range(0, 180, 10))  # 18 closing angles: (3 + 1 + 2) * 18 * (3 + 1) = 432 rows
    assert AntipodalConfig(closing_angles_deg=many).closing_angles_deg == many
    with pytest.raises(ConfigError, match="at most 4096 .* got 6804 rows"):
        AntipodalConfig(tilt_angles_deg=tuple(float(a) for a in range(-85, 90, 10)), closing_angles_deg=many,
                        insertion_depths_m=tuple(0.004 * k for k in range(1, 18)))


def test_the_fuzz_reproducers_are_config_errors_through_a_mapping():
    from tograsp.core.config import config_from_mapping
    from tograsp.pipeline import PipelineConfig

    for settings in ({"seed": -1}, {"closing_angles_deg": []}, {"insertion_depths_m": [_NAN, _NAN, _NAN]},
                     {"num_seeds": -9223372036854775808}):
        with pytest.raises(ConfigError, match=rf"AntipodalConfig\.{next(iter(settings))}: expected"):
            config_from_mapping(PipelineConfig, {"antipodal": settings})
