"""Geometry helpers: round trips (hypothesis), projections, validators."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tograsp.core.errors import InputError
from tograsp.core.geometry import (
    angle_between_rotations,
    check_depth,
    check_intrinsics,
    check_rgb,
    check_rotation,
    check_transform,
    check_transforms,
    depth_to_pixels_and_points,
    invert_transform,
    make_transform,
    pose_to_position_quat,
    position_quat_to_pose,
    project_points,
    rotation_from_axis_angle,
    transform_points,
)

finite = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)
quaternions = st.tuples(finite, finite, finite, finite).filter(lambda q: np.linalg.norm(q) > 1e-3)


def _pose(position, quat) -> np.ndarray:
    q = np.asarray(quat) / np.linalg.norm(quat)
    return position_quat_to_pose(position, q)


@given(st.tuples(finite, finite, finite), quaternions)
def test_pose_quat_round_trip(position, quat):
    pose = _pose(position, quat)
    p, q = pose_to_position_quat(pose)
    np.testing.assert_allclose(p, position, atol=1e-12)
    assert q[3] >= 0
    np.testing.assert_allclose(position_quat_to_pose(p, q), pose, atol=1e-9)
    # the same rotation as the input quaternion, up to sign
    qn = np.asarray(quat) / np.linalg.norm(quat)
    assert min(np.abs(q - qn).max(), np.abs(q + qn).max()) < 1e-9


points3 = st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=5)


@given(st.tuples(finite, finite, finite), quaternions, points3)
def test_invert_transform_undoes_transform(position, quat, points):
    pose = _pose(position, quat)
    pts = np.asarray(points)
    back = transform_points(invert_transform(pose), transform_points(pose, pts))
    np.testing.assert_allclose(back, pts, atol=1e-9)
    np.testing.assert_allclose(invert_transform(pose), np.linalg.inv(pose), atol=1e-9)


def test_quaternion_is_scalar_last():
    pose = position_quat_to_pose([0, 0, 0], [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    np.testing.assert_allclose(pose[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


@settings(max_examples=50)
@given(
    st.integers(8, 40), st.integers(8, 40),
    st.floats(20.0, 400.0), st.floats(20.0, 400.0), st.floats(-5.0, 45.0), st.floats(-5.0, 45.0),
    st.integers(0, 2**31 - 1),
)
def test_depth_to_cloud_to_pixels_returns_original_pixels(h, w, fx, fy, cx, cy, seed):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.2, 3.0, (h, w)).astype(np.float32)
    depth[rng.random((h, w)) < 0.2] = 0.0
    depth[rng.random((h, w)) < 0.1] = np.nan
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    pixels_vu, points = depth_to_pixels_and_points(depth, K)
    valid = np.isfinite(depth) & (depth > 0)
    assert len(points) == int(valid.sum())
    uv, in_front = project_points(points, K)
    assert in_front.all()
    np.testing.assert_allclose(uv[:, 0], pixels_vu[:, 1], atol=1e-6)
    np.testing.assert_allclose(uv[:, 1], pixels_vu[:, 0], atol=1e-6)
    np.testing.assert_allclose(points[:, 2], depth[valid], rtol=1e-6)


def test_depth_to_points_known_pixel_and_mask():
    K = np.array([[100.0, 0, 2.0], [0, 50.0, 1.0], [0, 0, 1]])
    depth = np.zeros((3, 5), np.float32)
    depth[2, 4] = 2.0
    depth[0, 0] = 1.0
    mask = np.zeros((3, 5), bool)
    mask[2, 4] = True
    pixels, points = depth_to_pixels_and_points(depth, K, mask)
    assert pixels.tolist() == [[2, 4]]
    np.testing.assert_allclose(points, [[(4 - 2) / 100 * 2, (2 - 1) / 50 * 2, 2.0]])


def test_project_points_marks_points_behind_camera():
    K = np.array([[100.0, 0, 2.0], [0, 50.0, 1.0], [0, 0, 1]])
    uv, in_front = project_points([[0, 0, 1.0], [0, 0, -1.0]], K)
    assert in_front.tolist() == [True, False]
    assert np.isnan(uv[1]).all()
    np.testing.assert_allclose(uv[0], [2.0, 1.0])


@pytest.mark.parametrize(
    ("matrix", "match"),
    [
        (np.full((3, 3), np.nan), "finite values"),
        (np.eye(4), r"shape \(3, 3\)"),
        (np.diag([1.0, 1.0, 1.1]), "orthonormal"),
        (np.diag([1.0, 1.0, -1.0]), "det = \\+1"),
        ([[1, 0.1, 0], [0, 1, 0], [0, 0, 1]], "orthonormal"),
    ],
)
def test_check_rotation_rejects(matrix, match):
    with pytest.raises(InputError, match=match):
        check_rotation(matrix)


def test_check_transform_rejects_projection_row_and_nan():
    bad = np.eye(4)
    bad[3, 2] = 1.0
    with pytest.raises(InputError, match=r"\[0, 0, 0, 1\]"):
        check_transform(bad)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InputError, match="NaN"):
        check_transform(bad)


def test_check_transforms_names_the_bad_pose():
    poses = np.repeat(np.eye(4)[None], 3, axis=0)
    poses[2, :3, :3] *= 2
    with pytest.raises(InputError, match=r"poses\[2\]"):
        check_transforms(poses)
    with pytest.raises(InputError, match=r"shape \(N, 4, 4\)"):
        check_transforms(np.eye(4))


@pytest.mark.parametrize(
    ("K", "match"),
    [
        ([[0.0, 0, 10], [0, 100, 10], [0, 0, 1]], "fx > 0"),
        ([[-5.0, 0, 10], [0, 100, 10], [0, 0, 1]], "fx > 0"),
        ([[100.0, 0, 10], [0, -1, 10], [0, 0, 1]], "fy > 0"),
        ([[100.0, 0, 0], [0, 100, 0], [10, 10, 1]], "last row"),
        (np.eye(2), r"shape \(3, 3\)"),
        ([[100.0, 0, np.nan], [0, 100, 10], [0, 0, 1]], "NaN"),
    ],
)
def test_check_intrinsics_rejects(K, match):
    with pytest.raises(InputError, match=match):
        check_intrinsics(K)


def test_check_depth_and_rgb():
    with pytest.raises(InputError, match="metres"):
        check_depth(np.full((2, 2), 1500.0))
    with pytest.raises(InputError, match="negative"):
        check_depth(-np.ones((2, 2)))
    with pytest.raises(InputError, match="infinit"):
        check_depth(np.full((2, 2), np.inf))
    with pytest.raises(InputError, match="uint8"):
        check_rgb(np.zeros((2, 2, 3), np.float32))
    with pytest.raises(InputError, match=r"shape \(N, N, 3\)"):
        check_rgb(np.zeros((2, 2), np.uint8))
    assert np.isnan(check_depth(np.array([[np.nan, 1.0]]))[0, 0])


def test_rotation_helpers_agree_with_scipy():
    R = rotation_from_axis_angle([0, 0, 2.0], np.pi / 2)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    other = Rotation.from_euler("x", 0.3).as_matrix()
    assert angle_between_rotations(np.eye(3), other) == pytest.approx(0.3)
    T = make_transform(R, [1, 2, 3])
    np.testing.assert_allclose(transform_points(T, [[1, 0, 0]]), [[1, 3, 3]], atol=1e-12)
    with pytest.raises(InputError, match="non-zero"):
        rotation_from_axis_angle([0, 0, 0], 1.0)


def test_position_quat_rejects_non_unit_quaternion():
    with pytest.raises(InputError, match="unit quaternion"):
        position_quat_to_pose([0, 0, 0], [0, 0, 0, 2.0])


# ---------------------------------------------------------------------------- found by the fuzz suite (bench fuzz)


@pytest.mark.parametrize("fx, cx", [(0.5, 31.5), (5e-324, 31.5), (1e-12, 31.5), (1e12, 31.5), (60.0, 1e300)])
def test_intrinsics_must_be_in_pixels(fx, cx):
    from tograsp.core.geometry import check_intrinsics

    with pytest.raises(InputError, match="pixel intrinsics"):
        check_intrinsics([[fx, 0.0, cx], [0.0, fx, 23.5], [0.0, 0.0, 1.0]])
    check_intrinsics([[1.0, 0.0, -40.0], [0.0, 1.0, 900.0], [0.0, 0.0, 1.0]])  # odd, but pixels


@pytest.mark.parametrize("far", [1e154, -1e300, 2e6])
def test_a_translation_beyond_a_thousand_kilometres_is_refused(far):
    from tograsp.core.geometry import check_transform, check_transforms

    T = np.eye(4)
    T[0, 3] = far
    with pytest.raises(InputError, match="translation"):
        check_transform(T)
    with pytest.raises(InputError, match="translation"):
        check_transforms(np.stack([np.eye(4), T]))
    T[0, 3] = 999.0
    check_transform(T)


@pytest.mark.parametrize("iterations, distance", [(-1, 0.01), (0, 0.01), (True, 0.01), (10, float("nan")), (10, 0.0)])
def test_ransac_arguments_are_checked(iterations, distance):
    # found by the fuzz suite: antipodal.table_ransac_iterations = -1 crashed numpy deep in the proposer
    from tograsp.core.pointcloud import fit_plane_ransac

    points = np.random.default_rng(0).uniform(-1, 1, (100, 3)) * [1, 1, 0]
    with pytest.raises(InputError, match="iterations|distance_m"):
        fit_plane_ransac(points, distance, iterations, np.random.default_rng(0))
    assert fit_plane_ransac(points, 0.01, 10, np.random.default_rng(0)) is not None
