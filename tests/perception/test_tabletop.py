"""Tabletop segmentation on ray-cast scenes."""

from __future__ import annotations

import numpy as np

from tests.grasping.scenes import Box, Cylinder, look_at, render
from tograsp.perception.tabletop import TabletopSegmenter, segment_tabletop

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
T = look_at([0.0, -0.25, 0.7], [0.0, 0.0, 0.0])


def _true_mask(shapes):
    return np.abs(render(shapes, T, K).depth_m - render([], T, K).depth_m) > 1e-4


def test_two_objects_are_two_masks_largest_first():
    big, small = Box((-0.08, 0.0, 0.04), (0.03, 0.05, 0.04)), Cylinder((0.08, 0.02), 0.02, 0.06)
    obs = render([big, small], T, K)
    result = segment_tabletop(obs)
    assert len(result.objects) == 2
    assert result.objects.ids.tolist() == [1, 2]
    for mask, shape in zip(result.objects.masks, (big, small), strict=True):
        truth = _true_mask([shape])
        iou = (mask & truth).sum() / (mask | truth).sum()
        assert iou > 0.85, iou
    assert result.objects.masks[0].sum() > result.objects.masks[1].sum()
    normal_world = T[:3, :3] @ result.table.normal
    np.testing.assert_allclose(normal_world, [0, 0, 1], atol=0.01)


def test_empty_table_has_no_objects():
    result = TabletopSegmenter().segment(render([], T, K))
    assert len(result.objects) == 0 and result.table is not None and not result.above_table.any()


def test_thin_objects_and_depth_holes_are_part_of_the_mask():
    from tograsp.core.observation import Observation

    blade = Box((0.0, 0.0, 0.003), (0.08, 0.012, 0.003))  # 6 mm high, like a knife blade
    obs = render([blade], T, K)
    truth = _true_mask([blade])
    depth = obs.depth_m.copy()
    v, u = np.nonzero(truth)
    holes = np.random.default_rng(0).random(len(v)) < 0.3  # a shiny surface: 30 % invalid pixels
    depth[v[holes], u[holes]] = 0.0
    noisy = Observation(obs.rgb, depth, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame)
    mask = segment_tabletop(noisy).objects.masks[0]
    iou = (mask & truth).sum() / (mask | truth).sum()
    assert iou > 0.85, iou
    assert not (mask & ~truth & noisy.valid_depth).any()  # valid table pixels are never added


def test_objects_mask_drops_debris():
    from tograsp.core.observation import Observation

    box = Box((0.0, 0.0, 0.03), (0.03, 0.03, 0.03))
    obs = render([box], T, K)
    depth = obs.depth_m.copy()
    depth[10:13, 10:13] -= 0.02  # a 3x3 speck of depth noise 2 cm above the table
    noisy = Observation(obs.rgb, depth, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame)
    result = segment_tabletop(noisy)
    assert result.above_table[11, 11] and not result.objects_mask[11, 11]
    np.testing.assert_array_equal(result.objects_mask, result.objects.masks[0])


# ---------------------------------------------------------------------------- found by the fuzz suite (bench fuzz)


def test_a_plane_through_the_camera_is_not_a_table():
    from tograsp.core.observation import Observation

    obs = render([Box((0.0, 0.0, 0.04), (0.03, 0.05, 0.04))], T, K)
    noise = np.random.default_rng(3).uniform(0.0, 2.0, obs.depth_m.shape).astype(np.float32)
    result = segment_tabletop(Observation(obs.rgb, noise, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame))
    # pixels along one image line fit a plane through the camera's centre at any depth: never a table
    assert result.table is None or abs(result.table.offset) >= 0.05
    assert len(result.objects) == 0 or result.table is not None
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    edge_on = segment_tabletop(Observation(obs.rgb, noise, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame),
                               TabletopSegmenterConfig(min_table_distance_m=0.0)).table
    assert edge_on is not None and abs(edge_on.offset) < 0.05  # what the check refuses


def test_segmenter_settings_are_checked():
    import pytest

    from tograsp.core.errors import ConfigError
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    for name, value in (("ransac_iterations", 10**20), ("fill_invalid_px", 10**20), ("max_objects", 0),
                        ("voxel_size_m", 0.0), ("cluster_tolerance_m", float("nan")), ("seed", -1),
                        ("min_height_m", True)):
        with pytest.raises(ConfigError, match=f"TabletopSegmenterConfig.{name}"):
            TabletopSegmenterConfig(**{name: value})
    with pytest.raises(ConfigError, match="min < max"):
        TabletopSegmenterConfig(min_height_m=0.2, max_height_m=0.1)


# ---------------------------------------------------------------------------- thin parts below the depth threshold


def _knife_scene(blade_colour, shadow: bool = False):
    """A 12 mm handle with a 2 mm blade beside it (below ``min_height_m``), the blade painted ``blade_colour``."""
    from tograsp.core.observation import Observation

    handle = Box((-0.04, 0.0, 0.006), (0.04, 0.01, 0.006))
    blade = Box((0.06, 0.0, 0.001), (0.06, 0.008, 0.001))
    obs = render([handle, blade], T, K)
    rgb = np.empty_like(obs.rgb)
    rgb[...] = (150, 120, 160)  # the table
    rgb += np.random.default_rng(0).integers(0, 4, rgb.shape, dtype=np.uint8)  # sensor noise
    handle_px, blade_px = _true_mask([handle]), _true_mask([blade]) & ~_true_mask([handle])
    rgb[handle_px] = (90, 50, 30)
    rgb[blade_px] = blade_colour
    if shadow:  # the handle's shadow: the table's colour, darker, on the far side from the blade
        rows, cols = np.nonzero(handle_px)
        rgb[rows.min() - 12: rows.min(), cols.min(): cols.max()] = (90, 72, 96)
        rgb[handle_px] = (90, 50, 30)
    return Observation(rgb, obs.depth_m, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame), handle_px, blade_px


def test_a_blade_of_another_colour_than_the_table_joins_its_handle():
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    obs, handle_px, blade_px = _knife_scene((200, 200, 205))
    without = segment_tabletop(obs, TabletopSegmenterConfig(thin_parts=False, flat_objects=False)).objects.masks[0]
    mask = segment_tabletop(obs).objects.masks[0]
    assert (without & blade_px).sum() < 0.05 * blade_px.sum()  # the depth threshold misses the 2 mm blade
    truth = handle_px | blade_px
    assert (mask & truth).sum() / (mask | truth).sum() > 0.85
    assert (mask & blade_px).sum() > 0.8 * blade_px.sum()


def _with_depth_noise(obs, sigma_m: float, seed: int = 2):
    from tograsp.core.observation import Observation

    noise = np.random.default_rng(seed).normal(0.0, sigma_m, obs.depth_m.shape)
    return Observation(obs.rgb, (obs.depth_m + noise).astype(np.float32), obs.K, obs.T_base_from_cam,
                       base_frame=obs.base_frame)


def test_the_table_colour_and_shadows_are_never_grown_over_by_colour():
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    obs, handle_px, blade_px = _knife_scene((150, 120, 160), shadow=True)  # a blade the colour of the table
    mask = segment_tabletop(obs, TabletopSegmenterConfig(thin_rise_m=0.0)).objects.masks[0]
    assert (mask & blade_px).sum() < 0.05 * blade_px.sum()  # by appearance alone a table-coloured part stays lost
    assert (mask & ~handle_px).sum() < 0.05 * handle_px.sum()  # the darker shadow is not object


def test_a_blade_the_colour_of_the_table_joins_its_handle_by_its_rise_and_its_shadow_does_not():
    obs, handle_px, blade_px = _knife_scene((150, 120, 160), shadow=True)
    mask = segment_tabletop(_with_depth_noise(obs, 0.001)).objects.masks[0]  # 1 mm depth noise, a 2 mm blade
    assert (mask & blade_px).sum() > 0.7 * blade_px.sum()
    assert (mask & ~handle_px & ~blade_px).sum() < 0.05 * handle_px.sum()  # the shadow lies at the table's height


def test_depth_noise_alone_never_rises():
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    handle = Box((-0.04, 0.0, 0.006), (0.04, 0.01, 0.006))
    obs = render([handle], T, K)
    handle_px = _true_mask([handle])
    from tograsp.core.observation import Observation

    rgb = np.full_like(obs.rgb, (150, 120, 160))
    rgb[handle_px] = (90, 50, 30)
    plain = Observation(rgb, obs.depth_m, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame)
    off = TabletopSegmenterConfig(thin_rise_m=0.0)
    for sigma in (0.001, 0.002, 0.003):  # a noisier sensor needs more rise (thin_rise_k standard errors)
        noisy = _with_depth_noise(plain, sigma)
        # (at 2-3 mm the depth clusters themselves take in noise above min_height_m; the rise adds nothing)
        added = segment_tabletop(noisy).objects.masks[0] & ~segment_tabletop(noisy, off).objects.masks[0]
        assert added.sum() < 0.02 * handle_px.sum(), sigma
    low_k = TabletopSegmenterConfig(thin_rise_m=1e-4, thin_rise_k=0.0)  # no noise allowance: noise is grown over
    noisy = _with_depth_noise(plain, 0.001)
    added = segment_tabletop(noisy, low_k).objects.masks[0] & ~segment_tabletop(noisy, off).objects.masks[0]
    assert added.sum() > 0.05 * handle_px.sum()


def test_a_tall_object_does_not_grow_from_its_silhouette_edge():
    from tograsp.core.observation import Observation

    tall = Box((0.0, 0.0, 0.08), (0.03, 0.03, 0.08))
    obs = render([tall], T, K)
    truth = _true_mask([tall])
    rgb = np.full_like(obs.rgb, 140)
    rgb[binary_dilation_px(truth, 2)] = (30, 160, 40)  # colour bleeding 2 px past the silhouette (mixed pixels)
    coloured = Observation(rgb, obs.depth_m, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame)
    grown = segment_tabletop(coloured).objects.masks[0]
    plain = segment_tabletop(Observation(np.full_like(rgb, 140), obs.depth_m, obs.K, obs.T_base_from_cam,
                                         base_frame=obs.base_frame)).objects.masks[0]
    foot = binary_dilation_px(_true_mask([Box((0.0, 0.0, 0.01), (0.03, 0.03, 0.01))]), 4)  # its lowest 2 cm
    assert (grown & ~plain).any()  # the bleed beside the foot may join: the foot's pixels seed the growth
    assert not (grown & ~plain & ~foot).any()  # never beside the box's upper silhouette


def test_the_table_seen_through_a_ring_is_not_grown_over():
    from scipy.ndimage import binary_fill_holes

    from tograsp.core.observation import Observation

    # a nut-like square ring, 15 mm tall, 8 cm across with a 4 cm hole, and a 2 mm tab lying beside it
    sides = [Box((0.0, 0.03, 0.0075), (0.04, 0.01, 0.0075)), Box((0.0, -0.03, 0.0075), (0.04, 0.01, 0.0075)),
             Box((0.03, 0.0, 0.0075), (0.01, 0.02, 0.0075)), Box((-0.03, 0.0, 0.0075), (0.01, 0.02, 0.0075))]
    tab = Box((0.07, 0.0, 0.001), (0.03, 0.006, 0.001))
    obs = render([*sides, tab], T, K)
    ring = _true_mask(sides)
    hole = binary_fill_holes(ring) & ~ring
    tab_px = _true_mask([tab]) & ~ring
    rgb = np.full_like(obs.rgb, (150, 120, 160))
    rgb[ring], rgb[tab_px] = (60, 60, 60), (200, 200, 205)
    rgb[hole] = (60, 60, 60)  # dark inner faces and reflections: unlike the table, like the object
    painted = Observation(rgb, obs.depth_m, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame)
    mask = segment_tabletop(painted).objects.masks[0]
    assert hole.sum() > 200 and (mask & hole).sum() < 0.05 * hole.sum()
    assert (mask & tab_px).sum() > 0.8 * tab_px.sum()  # the growth itself works beside the ring


def test_the_lit_table_around_a_part_lying_in_a_shadow_is_not_grown_over():
    # clutter tune scene 73: a fork in a kettle's shadow grew over 70 000 px of lit table, each "brighter than
    # the table" by the shadowed ring's measure
    from tograsp.core.observation import Observation
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    obs, handle_px, blade_px = _knife_scene((200, 200, 205))
    # a shadow wider than the 4 cm ring (about 34 px here), which the blade's tip leaves into the lit table
    shadow = binary_dilation_px(handle_px | blade_px, 40)
    shadow[:, np.nonzero(blade_px)[1].max() - 8:] = False
    rgb = obs.rgb.copy()
    rgb[shadow & ~handle_px & ~blade_px] = (90, 72, 96)  # the table's colour at 60 % of its brightness
    shaded = Observation(rgb, obs.depth_m, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame)
    mask = segment_tabletop(shaded, TabletopSegmenterConfig(thin_rise_m=0.0, flat_objects=False)).objects.masks[0]
    assert (mask & ~shadow & ~blade_px).sum() == 0  # the lit table is the table
    assert (mask & blade_px).sum() > 0.8 * blade_px.sum()  # the blade, another colour, still joins


def binary_dilation_px(mask, px):
    from scipy.ndimage import binary_dilation

    return binary_dilation(mask, iterations=px)


def test_thin_growth_settings_are_checked():
    import pytest

    from tograsp.core.errors import ConfigError
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    for name, value in (("thin_chroma_k", -1.0), ("thin_grow_m", float("inf")), ("thin_seed_m", True),
                        ("thin_rise_m", -0.001), ("thin_rise_k", float("nan")),
                        ("thin_ring_m", (0.04, 0.01)), ("thin_ring_m", (0.01,))):
        with pytest.raises(ConfigError, match=f"TabletopSegmenterConfig.{name}"):
            TabletopSegmenterConfig(**{name: value})


def test_splitting_cuts_a_can_from_the_box_it_touches():
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    box, can = Box((-0.035, 0.0, 0.02), (0.035, 0.035, 0.02)), Cylinder((0.03, -0.01), 0.03, 0.12)
    obs = render([box, can], T, K)
    assert len(segment_tabletop(obs).objects) == 1  # touching: one Euclidean cluster
    split = segment_tabletop(obs, TabletopSegmenterConfig(split=True)).objects
    assert len(split) == 2
    for shape, other in ((box, can), (can, box)):
        truth = _true_mask([shape]) & ~_true_mask([other])
        assert max((m & truth).sum() / (m | truth).sum() for m in split.masks) > 0.7


def test_a_near_zero_depth_does_not_blow_up_the_growth_radii():
    # fuzz case scene:2771664734: subnormal depths made the ring's pixel radius overflow a C long
    from tograsp.core.observation import Observation
    from tograsp.perception.tabletop import grow_thin_parts

    obs, handle_px, blade_px = _knife_scene((200, 200, 205))
    for small in (1e-38, 1e-44):  # float32 subnormals: radii of 10**40 pixels and more
        depth = np.where(handle_px, small, obs.depth_m)
        tiny = Observation(obs.rgb, depth, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame)
        height = np.where(handle_px, 0.012, 0.0)
        grown = grow_thin_parts(tiny, handle_px[None], height)
        assert grown.shape == (1, *handle_px.shape) and (grown[0] >= handle_px).all()


# ---------------------------------------------------------------------------- objects lying within the table band


def _flat_scene(patch_colour, rise_m: float, half_xy=(0.06, 0.007), depth_noise_m: float = 0.001):
    """A patch on the table, ``rise_m`` high (0: a printed label), painted ``patch_colour``; noisy depth."""
    from tograsp.core.observation import Observation

    patch = Box((0.0, 0.0, rise_m / 2), (half_xy[0], half_xy[1], rise_m / 2))
    obs = render([patch] if rise_m > 0 else [], T, K)
    patch_px = _true_mask([Box((0.0, 0.0, 0.0005), (half_xy[0], half_xy[1], 0.0005))])
    rng = np.random.default_rng(1)
    rgb = np.empty_like(obs.rgb)
    rgb[...] = (150, 120, 160)
    rgb += rng.integers(0, 4, rgb.shape, dtype=np.uint8)
    rgb[patch_px] = patch_colour
    depth = (obs.depth_m + rng.normal(0.0, depth_noise_m, obs.depth_m.shape)).astype(np.float32)
    return Observation(rgb, depth, obs.K, obs.T_base_from_cam, base_frame=obs.base_frame), patch_px


def test_a_stamped_steel_handle_lying_flat_is_found_by_colour_and_rise():
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    obs, truth = _flat_scene((190, 190, 195), 0.0025)  # 2.5 mm: within the table band (min_height 4 mm)
    assert len(segment_tabletop(obs, TabletopSegmenterConfig(flat_objects=False)).objects) == 0
    found = segment_tabletop(obs).objects
    assert len(found) == 1 and found.methods == ("tabletop-flat",)
    mask = found.masks[0]
    assert (mask & truth).sum() / (mask | truth).sum() > 0.8


def test_a_printed_label_a_speck_and_a_tablecloth_are_not_flat_objects():
    obs, _ = _flat_scene((190, 190, 195), 0.0)  # the same colour patch with no rise: a label
    assert len(segment_tabletop(obs).objects) == 0
    speck, _ = _flat_scene((190, 190, 195), 0.0025, half_xy=(0.008, 0.006))  # 16 mm: under flat_min_extent_m
    assert len(segment_tabletop(speck).objects) == 0
    cloth, _ = _flat_scene((190, 190, 195), 0.0025, half_xy=(0.3, 0.12))  # 60 cm: part of the support
    assert len(segment_tabletop(cloth).objects) == 0


def test_a_shadow_lying_on_the_table_is_not_a_flat_object():
    obs, _ = _flat_scene((90, 72, 96), 0.0)  # the table's chromaticity, darker, at the table's height: a shadow
    assert len(segment_tabletop(obs).objects) == 0
    assert len(segment_tabletop(_flat_scene((90, 72, 96), 0.0, depth_noise_m=0.0015)[0]).objects) == 0


def test_a_flat_piece_the_colour_of_the_table_is_found_by_its_rise():
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    # a 2 mm steel knife mirroring the table: its chromaticity, a little darker (as rendered), 1 mm depth noise
    obs, truth = _flat_scene((140, 112, 150), 0.002)
    assert len(segment_tabletop(obs, TabletopSegmenterConfig(thin_rise_m=0.0)).objects) == 0  # colour alone: lost
    found = segment_tabletop(obs).objects
    assert len(found) == 1 and found.methods == ("tabletop-flat",)
    mask = found.masks[0]
    assert (mask & truth).sum() / (mask | truth).sum() > 0.6
    assert (mask & ~truth).sum() < 0.15 * truth.sum()  # the window's smear stays at the edge


def test_flat_object_settings_are_checked():
    import pytest

    from tograsp.core.errors import ConfigError
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    for name, value in (("flat_window_m", -0.1), ("flat_min_rise_m", float("nan")), ("flat_max_extent_m", True)):
        with pytest.raises(ConfigError, match=f"TabletopSegmenterConfig.{name}"):
            TabletopSegmenterConfig(**{name: value})


# ---------------------------------------------------------------------------- fragments of an object


def _body_and_fragment(gap_m: float):
    """A 6 cm box and, ``gap_m`` in front of it (towards the camera), a small floating piece (a lost handle's end)."""
    body = Box((0.0, 0.0, 0.03), (0.03, 0.03, 0.03))
    piece = Box((0.0, -0.03 - gap_m - 0.004, 0.052), (0.005, 0.004, 0.006))
    obs = render([body, piece], T, K)
    piece_px = _true_mask([piece])
    return obs, _true_mask([body]) & ~piece_px, piece_px


def test_a_small_piece_just_in_front_of_an_object_is_its_fragment():
    from tograsp.perception.tabletop import TabletopSegmenterConfig

    obs, body_px, piece_px = _body_and_fragment(0.015)  # beyond the 12 mm cluster tolerance, touching in the image
    assert 20 < piece_px.sum() < 150
    alone = segment_tabletop(obs, TabletopSegmenterConfig(fragment_gap_m=0.0)).objects
    assert len(alone) == 1 and (alone.masks[0] & piece_px).sum() < 0.1 * piece_px.sum()  # dropped as debris
    joined = segment_tabletop(obs).objects
    assert len(joined) == 1 and (joined.masks[0] & piece_px).sum() > 0.9 * piece_px.sum()
    assert (joined.masks[0] & body_px).sum() > 0.95 * body_px.sum()


def test_a_small_piece_far_in_front_of_an_object_is_not_its_fragment():
    obs, _, piece_px = _body_and_fragment(0.05)  # 5 cm in front: it may touch the body in the image, not in space
    found = segment_tabletop(obs).objects
    assert len(found) == 1 and (found.masks[0] & piece_px).sum() < 0.1 * piece_px.sum()
