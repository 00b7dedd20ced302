"""Grasp NMS: flip equivalence, idempotence, order independence."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tograsp.core.grasps import GraspSet
from tograsp.grasping.nms import grasp_nms, grasp_rotation_distance


def _set(n: int, seed: int, spread: float = 0.05) -> GraspSet:
    rng = np.random.default_rng(seed)
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = rng.uniform(-spread, spread, (n, 3))
    scores = rng.integers(0, 5, n) / 4.0  # many ties on purpose
    return GraspSet(poses, np.full(n, 0.04), scores=scores)


def test_flip_about_approach_is_the_same_grasp():
    R = Rotation.from_euler("xyz", [0.3, 0.2, 0.1]).as_matrix()
    flipped = R @ np.diag([1.0, -1.0, -1.0])
    assert grasp_rotation_distance(R, flipped[None])[0] < 1e-7
    poses = np.repeat(np.eye(4)[None], 2, axis=0)
    poses[0, :3, :3], poses[1, :3, :3] = R, flipped
    assert len(grasp_nms(GraspSet(poses, [0.04, 0.04], scores=[0.9, 0.8]))) == 1
    other = Rotation.from_euler("z", 60, degrees=True).as_matrix() @ R
    poses[1, :3, :3] = other
    assert len(grasp_nms(GraspSet(poses, [0.04, 0.04], scores=[0.9, 0.8]))) == 2


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 40), st.integers(0, 10_000))
def test_nms_is_idempotent_and_order_independent(n, seed):
    grasps = _set(n, seed)
    kept = grasp_nms(grasps)
    once = grasps.subset(kept)
    assert len(grasp_nms(once)) == len(once)
    permutation = np.random.default_rng(seed + 1).permutation(n)
    shuffled = grasps.subset(permutation)
    kept_shuffled = shuffled.subset(grasp_nms(shuffled))
    np.testing.assert_array_equal(kept_shuffled.poses, once.poses)


def test_nms_keeps_best_first_and_respects_distance():
    poses = np.repeat(np.eye(4)[None], 3, axis=0)
    poses[1, 0, 3] = 0.01  # near 0, same rotation -> suppressed
    poses[2, 0, 3] = 0.1  # far -> kept
    grasps = GraspSet(poses, [0.04] * 3, scores=[0.5, 0.9, 0.7])
    assert grasp_nms(grasps).tolist() == [1, 2]
