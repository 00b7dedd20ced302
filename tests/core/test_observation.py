"""Observation and CameraIntrinsics: validation, immutability, back-projection."""

from __future__ import annotations

import numpy as np
import pytest

from tograsp.core.errors import InputError
from tograsp.core.observation import CameraIntrinsics, Observation


def test_observation_is_read_only(observation):
    with pytest.raises(ValueError, match="read-only"):
        observation.depth_m[1, 1] = 3.0
    with pytest.raises(AttributeError):
        observation.K = np.eye(3)  # type: ignore[misc]


def test_observation_copies_its_inputs(K):
    depth = np.ones((4, 5), np.float32)
    obs = Observation(np.zeros((4, 5, 3), np.uint8), depth, K)
    depth[0, 0] = 7.0
    assert obs.depth_m[0, 0] == 1.0


def test_valid_depth_and_points(observation):
    valid = observation.valid_depth
    assert not valid[0].any() and not valid[:, 0].any()
    assert valid.sum() == 47 * 63
    pixels, points = observation.points_cam()
    assert points.shape == (47 * 63, 3)
    mask = np.zeros((48, 64), bool)
    mask[10:12, 20:23] = True
    pixels, points = observation.points_cam(mask)
    assert len(points) == 6
    assert set(map(tuple, pixels.tolist())) == {(v, u) for v in (10, 11) for u in (20, 21, 22)}


def test_observation_rejects_mismatched_sizes(K):
    with pytest.raises(InputError, match="rgb image's size"):
        Observation(np.zeros((4, 5, 3), np.uint8), np.ones((5, 4), np.float32), K)


def test_observation_rejects_bad_extrinsics(K):
    T = np.eye(4)
    T[:3, :3] = np.diag([1, 1, 2])
    with pytest.raises(InputError, match="T_base_from_cam"):
        Observation(np.zeros((4, 5, 3), np.uint8), np.ones((4, 5), np.float32), K, T)


def test_observation_rejects_bad_mask_and_depth_scale(observation, K):
    with pytest.raises(InputError, match=r"shape \(48, 64\)"):
        observation.points_cam(np.ones((4, 4), bool))
    with pytest.raises(InputError, match="depth_scale"):
        Observation(np.zeros((4, 5, 3), np.uint8), np.ones((4, 5), np.float32), K, depth_scale=-1.0)


def test_camera_intrinsics_properties_and_validation(K):
    intr = CameraIntrinsics(K, 64, 48)
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (60.0, 58.0, 31.5, 23.2)
    with pytest.raises(InputError, match="positive integer"):
        CameraIntrinsics(K, 0, 48)


def test_depth_scale_must_be_numeric_and_sizes_not_bool(K):
    with pytest.raises(InputError, match="depth_scale"):
        Observation(np.zeros((4, 5, 3), np.uint8), np.ones((4, 5), np.float32), K, depth_scale="mm")  # type: ignore[arg-type]
    obs = Observation(np.zeros((4, 5, 3), np.uint8), np.ones((4, 5), np.float32), K, depth_scale=1000)
    assert obs.depth_scale == 1000.0
    with pytest.raises(InputError, match="positive integer"):
        CameraIntrinsics(K, True, 48)  # type: ignore[arg-type]
