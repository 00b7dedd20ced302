"""graspnetAPI 17-column and Contact-GraspNet conversions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tograsp.core.errors import FileFormatError, InputError
from tograsp.core.grasps import GraspSet
from tograsp.io.conventions import (
    FRANKA_HAND_DEPTH_M,
    graspset_from_contact_graspnet,
    graspset_from_graspnet_array,
    graspset_to_contact_graspnet,
    graspset_to_graspnet_array,
    load_graspnet_npy,
    save_graspnet_npy,
)

# Rotation of 90 deg about z: approach R[:, 0] = +y, closing R[:, 1] = -x.
R_Z90 = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
ROW = [0.7, 0.05, 0.02, 0.01, *np.ravel(R_Z90), 0.1, 0.2, 0.3, 5.0]


# ---------------------------------------------------------------- strategies

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quaternions = st.tuples(finite, finite, finite, finite).filter(lambda q: np.linalg.norm(q) > 0.1)


@st.composite
def grasp_sets(draw: st.DrawFn, max_size: int = 6) -> GraspSet:
    n = draw(st.integers(0, max_size))
    quats = [draw(quaternions) for _ in range(n)]
    poses = np.tile(np.eye(4), (n, 1, 1))
    if n:
        q = np.array(quats)
        poses[:, :3, :3] = Rotation.from_quat(q / np.linalg.norm(q, axis=1, keepdims=True)).as_matrix()
    poses[:, :3, 3] = np.array([[draw(st.floats(-2, 2)) for _ in range(3)] for _ in range(n)]).reshape(n, 3)
    positive = st.floats(0.0, 0.2, allow_nan=False)
    return GraspSet(
        poses,
        widths_m=[draw(positive) for _ in range(n)],
        depths_m=[draw(positive) for _ in range(n)],
        scores=[draw(st.floats(-1, 1)) for _ in range(n)],
        heights_m=[draw(positive) for _ in range(n)],
        object_ids=[draw(st.integers(-1, 200)) for _ in range(n)],
        frame="camera_optical_frame",
    )


# ---------------------------------------------------------------- graspnetAPI

def test_graspnet_row_maps_to_fingertip_frame():
    grasps = graspset_from_graspnet_array([ROW], frame="cam")
    assert len(grasps) == 1 and grasps.frame == "cam"
    np.testing.assert_allclose(grasps.approach[0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(grasps.closing[0], [-1.0, 0.0, 0.0])
    # origin = t + depth * approach = (0.1, 0.2, 0.3) + 0.01 * (0, 1, 0)
    np.testing.assert_allclose(grasps.centers[0], [0.1, 0.21, 0.3], atol=1e-15)
    np.testing.assert_allclose(grasps.surface_points[0], [0.1, 0.2, 0.3], atol=1e-15)
    assert grasps.scores[0] == 0.7
    assert grasps.widths_m[0] == 0.05
    assert grasps.heights_m[0] == 0.02
    assert grasps.depths_m[0] == 0.01
    assert grasps.object_ids[0] == 5 and grasps.object_ids.dtype == np.int64


def test_graspnet_array_from_graspset_is_the_row():
    rows = graspset_to_graspnet_array(graspset_from_graspnet_array([ROW]))
    assert rows.shape == (1, 17) and rows.dtype == np.float64
    np.testing.assert_allclose(rows[0], ROW, atol=1e-15)


def test_graspnet_empty_array_gives_empty_set():
    grasps = graspset_from_graspnet_array(np.zeros((0, 17)))
    assert len(grasps) == 0
    assert graspset_to_graspnet_array(grasps).shape == (0, 17)


@settings(max_examples=60, deadline=None)
@given(grasp_sets())
def test_graspnet_round_trip(grasps: GraspSet):
    rows = graspset_to_graspnet_array(grasps)
    back = graspset_from_graspnet_array(rows, frame=grasps.frame)
    np.testing.assert_allclose(back.poses, grasps.poses, atol=1e-9, rtol=0)
    for name in ("widths_m", "depths_m", "scores", "heights_m"):
        np.testing.assert_allclose(getattr(back, name), getattr(grasps, name), atol=1e-12, rtol=0)
    np.testing.assert_array_equal(back.object_ids, grasps.object_ids)
    np.testing.assert_allclose(graspset_to_graspnet_array(back), rows, atol=1e-9, rtol=0)


def test_graspnet_wrong_shape():
    with pytest.raises(InputError, match=r"graspnet_array: expected shape \(N, 17\), got shape \(2, 16\)"):
        graspset_from_graspnet_array(np.zeros((2, 16)))
    with pytest.raises(InputError, match=r"shape \(N, 17\)"):
        graspset_from_graspnet_array(np.asarray(ROW))  # one grasp must be (1, 17)


def test_graspnet_non_orthonormal_rotation():
    bad = np.array([ROW, ROW])
    bad[1, 4:13] = np.ravel(2.0 * np.asarray(R_Z90))  # scaled, not a rotation
    with pytest.raises(InputError, match=r"row\[1\].*orthonormal"):
        graspset_from_graspnet_array(bad)


def test_graspnet_reflection_is_rejected():
    bad = np.array([ROW])
    bad[0, 4:13] = np.ravel(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InputError, match="det"):
        graspset_from_graspnet_array(bad)


def test_graspnet_nan_and_negative_width():
    bad = np.array([ROW])
    bad[0, 13] = np.nan
    with pytest.raises(InputError, match="finite"):
        graspset_from_graspnet_array(bad)
    bad = np.array([ROW])
    bad[0, 1] = -0.01
    with pytest.raises(InputError, match="widths_m"):
        graspset_from_graspnet_array(bad)


def test_graspnet_to_array_needs_a_graspset():
    with pytest.raises(InputError, match="expected a tograsp.core.GraspSet, got ndarray"):
        graspset_to_graspnet_array(np.zeros((1, 17)))


def test_graspnet_npy_round_trip(tmp_path):
    grasps = graspset_from_graspnet_array([ROW, ROW])
    path = tmp_path / "grasps.data"  # no .npy suffix: written exactly there
    save_graspnet_npy(path, grasps)
    assert path.is_file()
    raw = np.load(path, allow_pickle=False)
    assert raw.shape == (2, 17)
    np.testing.assert_allclose(raw[0], ROW, atol=1e-15)
    back = load_graspnet_npy(path, frame="kinect")
    assert back.frame == "kinect"
    np.testing.assert_allclose(back.poses, grasps.poses, atol=1e-15)


def test_graspnet_npy_float32_file(tmp_path):
    path = tmp_path / "f32.npy"
    np.save(path, np.array([ROW], dtype=np.float32))
    grasps = load_graspnet_npy(path)
    np.testing.assert_allclose(grasps.centers[0], [0.1, 0.21, 0.3], atol=1e-6)


def test_graspnet_npy_bad_files(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        load_graspnet_npy(tmp_path / "missing.npy")
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((3, 16)))
    with pytest.raises(FileFormatError, match=r"shape \(N, 17\), got shape \(3, 16\)"):
        load_graspnet_npy(wrong)
    pickled = tmp_path / "pickled.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(FileFormatError, match="no pickled objects"):
        load_graspnet_npy(pickled)
    bad_rows = tmp_path / "bad_rows.npy"
    row = np.array([ROW])
    row[0, 4] = 3.0
    np.save(bad_rows, row)
    with pytest.raises(FileFormatError, match="orthonormal"):
        load_graspnet_npy(bad_rows)


# ---------------------------------------------------------------- Contact-GraspNet

def test_contact_graspnet_columns_and_hand_offset_by_hand():
    # Library grasp: identity rotation -> approach +x, closing +y, z = +z; centre (0.1, 0.2, 0.3).
    pose = np.eye(4)
    pose[:3, 3] = [0.1, 0.2, 0.3]
    grasps = GraspSet(pose[None], widths_m=[0.04], scores=[0.9])
    cgn = graspset_to_contact_graspnet(grasps)
    expected = np.array([
        [0.0, 0.0, 1.0, 0.1 - 0.1034],   # x_cgn = closing (0,1,0); y_cgn = approach x closing (0,0,1);
        [1.0, 0.0, 0.0, 0.2],            # z_cgn = approach (1,0,0)
        [0.0, 1.0, 0.0, 0.3],
        [0.0, 0.0, 0.0, 1.0],
    ])
    np.testing.assert_allclose(cgn[0], expected, atol=1e-15)
    # origin sits 0.1034 m behind the fingertip centre along the approach
    np.testing.assert_allclose(grasps.centers[0] - cgn[0, :3, 3], 0.1034 * grasps.approach[0], atol=1e-15)


def test_contact_graspnet_build_6d_grasp_formula():
    # Contact-GraspNet's build_6d_grasp: R = [b, a x b, a], t = c + w/2 * b - gripper_depth * a,
    # with approach a, baseline b and the contact point c. The jaws close on c + w/2 * b.
    a = np.array([0.0, 0.0, -1.0])  # top-down
    b = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    c = np.array([0.4, -0.1, 0.05])
    w = 0.06
    cgn = np.eye(4)
    cgn[:3, :3] = np.stack([b, np.cross(a, b), a], axis=1)
    cgn[:3, 3] = c + w / 2 * b - 0.1034 * a
    grasps = graspset_from_contact_graspnet(cgn[None], [w], [0.8], frame="cam")
    np.testing.assert_allclose(grasps.approach[0], a, atol=1e-15)
    np.testing.assert_allclose(grasps.closing[0], b, atol=1e-15)
    np.testing.assert_allclose(grasps.centers[0], c + w / 2 * b, atol=1e-15)
    assert grasps.widths_m[0] == w and grasps.scores[0] == 0.8 and grasps.frame == "cam"
    assert grasps.depths_m[0] == 0.0 and grasps.object_ids[0] == -1


def test_contact_graspnet_custom_hand_depth_and_depths():
    pose = np.eye(4)
    grasps = graspset_from_contact_graspnet(pose[None], [0.02], [0.5], hand_depth_m=0.2, depths_m=[0.015],
                                            object_ids=[3])
    # z_cgn = (0, 0, 1) is the approach; the centre is 0.2 m ahead of the hand base
    np.testing.assert_allclose(grasps.centers[0], [0.0, 0.0, 0.2], atol=1e-15)
    assert grasps.depths_m[0] == 0.015 and grasps.object_ids[0] == 3
    back = graspset_to_contact_graspnet(grasps, hand_depth_m=0.2)
    np.testing.assert_allclose(back[0], pose, atol=1e-15)
    assert FRANKA_HAND_DEPTH_M == 0.1034


@settings(max_examples=60, deadline=None)
@given(grasp_sets(), st.floats(0.0, 0.3))
def test_contact_graspnet_round_trip(grasps: GraspSet, hand_depth_m: float):
    cgn = graspset_to_contact_graspnet(grasps, hand_depth_m=hand_depth_m)
    assert cgn.shape == (len(grasps), 4, 4)
    if len(grasps):
        np.testing.assert_allclose(np.linalg.det(cgn[:, :3, :3]), 1.0, atol=1e-9)
        np.testing.assert_allclose(cgn[:, :3, 2], grasps.approach, atol=1e-12)
        np.testing.assert_allclose(cgn[:, :3, 0], grasps.closing, atol=1e-12)
    back = graspset_from_contact_graspnet(cgn, grasps.widths_m, grasps.scores, hand_depth_m=hand_depth_m,
                                          depths_m=grasps.depths_m, object_ids=grasps.object_ids)
    np.testing.assert_allclose(back.poses, grasps.poses, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(back.widths_m, grasps.widths_m)
    np.testing.assert_array_equal(back.scores, grasps.scores)


def test_contact_graspnet_bad_input():
    with pytest.raises(InputError, match=r"poses_cgn: expected shape \(N, 4, 4\)"):
        graspset_from_contact_graspnet(np.eye(4), [0.02], [0.5])
    with pytest.raises(InputError, match="widths_m: expected 1 entries"):
        graspset_from_contact_graspnet(np.eye(4)[None], [0.02, 0.03], [0.5])
    with pytest.raises(InputError, match="hand_depth_m"):
        graspset_from_contact_graspnet(np.eye(4)[None], [0.02], [0.5], hand_depth_m=-0.1)
    sheared = np.eye(4)
    sheared[0, 1] = 0.5
    with pytest.raises(InputError, match="orthonormal"):
        graspset_from_contact_graspnet(sheared[None], [0.02], [0.5])
    with pytest.raises(InputError, match="GraspSet"):
        graspset_to_contact_graspnet(np.eye(4)[None])
