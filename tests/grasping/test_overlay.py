"""The numbered candidate overlay: far-off projections are skipped, not rasterised."""

from __future__ import annotations

import time

import numpy as np

from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import gripper_preset
from tograsp.core.records import Descriptor
from tograsp.grasping.overlay import draw_candidate_overlay


def test_a_gripper_by_the_camera_plane_is_not_drawn_pixel_by_pixel(observation):
    # found by the fuzz suite: a projection billions of pixels long took PIL minutes to draw
    pose = np.eye(4)
    pose[:3, :3] = [[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]]  # approach (x) towards the camera
    pose[:3, 3] = [0.0, 0.0, 1e-9]
    grasps = GraspSet(np.repeat(pose[None], 10, axis=0), np.full(10, 0.06))
    far = [Descriptor(i, (2.4e9, 10.0), 0.5, 90.0, "neutral", 0.05, "middle") for i in range(1, 11)]
    near = [Descriptor(i, (20.0, 10.0), 0.5, 90.0, "neutral", 0.05, "middle") for i in range(1, 11)]
    started = time.perf_counter()
    for descriptors in (far, near):
        image = draw_candidate_overlay(observation, grasps, descriptors, gripper_preset("franka"), highlight_id=1)
        assert image.shape == observation.rgb.shape
    assert time.perf_counter() - started < 3  # was about 5 s a candidate
