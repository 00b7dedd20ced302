"""GraspSet: validation, frame changes, subsets, pre-grasps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tograsp.core.errors import InputError
from tograsp.core.geometry import make_transform
from tograsp.core.grasps import GraspSet


def _random_set(n: int, seed: int = 0) -> GraspSet:
    rng = np.random.default_rng(seed)
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = rng.uniform(-0.5, 0.5, (n, 3))
    return GraspSet(poses, rng.uniform(0, 0.08, n), rng.uniform(0, 0.03, n), rng.uniform(0, 1, n),
                    object_ids=rng.integers(0, 4, n), frame="cam")


def test_defaults_fill_optional_fields():
    grasps = GraspSet(np.eye(4)[None], [0.04])
    assert grasps.depths_m.tolist() == [0.0]
    assert grasps.heights_m.tolist() == [0.02]
    assert grasps.object_ids.tolist() == [-1]
    assert len(GraspSet.empty()) == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"widths_m": [0.04, 0.05]}, "1 entries"),
        ({"widths_m": [-0.01]}, ">= 0"),
        ({"widths_m": [np.nan]}, "NaN"),
        ({"widths_m": [0.04], "object_ids": [1.5]}, "integers"),
    ],
)
def test_rejects_bad_per_grasp_arrays(kwargs, match):
    with pytest.raises(InputError, match=match):
        GraspSet(np.eye(4)[None], **kwargs)


def test_rejects_non_orthonormal_pose():
    pose = np.eye(4)[None].copy()
    pose[0, :3, :3] = [[1, 0.2, 0], [0, 1, 0], [0, 0, 1]]
    with pytest.raises(InputError, match="orthonormal"):
        GraspSet(pose, [0.04])


def test_axes_and_surface_points():
    R = Rotation.from_euler("y", 90, degrees=True).as_matrix()  # approach = x_grasp -> -z
    grasps = GraspSet(make_transform(R, [0.1, 0.2, 0.3])[None], [0.05], [0.02])
    np.testing.assert_allclose(grasps.approach[0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(grasps.closing[0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(grasps.surface_points[0], [0.1, 0.2, 0.32], atol=1e-12)
    pre = grasps.pregrasp_poses(0.1)
    np.testing.assert_allclose(pre[0, :3, 3], [0.1, 0.2, 0.4], atol=1e-12)
    with pytest.raises(InputError, match="retreat_m"):
        grasps.pregrasp_poses(-0.1)


@given(st.integers(1, 20), st.integers(0, 1000))
def test_transformed_round_trip_and_subset(n, seed):
    grasps = _random_set(n, seed)
    T = make_transform(Rotation.random(random_state=seed + 1).as_matrix(), [0.3, -0.2, 0.9])
    moved = grasps.transformed(T, "base")
    assert moved.frame == "base"
    back = moved.transformed(np.linalg.inv(T), "cam")
    np.testing.assert_allclose(back.poses, grasps.poses, atol=1e-9)
    order = grasps.sorted_by_score()
    assert np.all(np.diff(order.scores) <= 0)
    picked = grasps.subset([n - 1, 0])
    np.testing.assert_array_equal(picked.widths_m, grasps.widths_m[[n - 1, 0]])


def test_concatenate_requires_one_frame():
    a, b = _random_set(2), _random_set(3, 1)
    assert len(GraspSet.concatenate([a, b])) == 5
    with pytest.raises(InputError, match="one frame"):
        GraspSet.concatenate([a, b.transformed(np.eye(4), "base")])
