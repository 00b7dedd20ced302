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
