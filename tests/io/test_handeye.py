"""easy_handeye YAML and 4x4 transform files."""

from __future__ import annotations

import numpy as np
import pytest

from tograsp.core.errors import FileFormatError, InputError
from tograsp.io.handeye import HandEyeCalibration, load_handeye, load_transform, save_handeye

# Golden eye-on-base: 180 deg about (1, -1, 0)/sqrt(2): x_cam = -y_base, y_cam = -x_base, z_cam = -z_base.
EYE_ON_BASE = np.array([
    [0.0, -1.0, 0.0, 0.52],
    [-1.0, 0.0, 0.0, -0.18],
    [0.0, 0.0, -1.0, 0.91],
    [0.0, 0.0, 0.0, 1.0],
])
# Golden eye-in-hand: 90 deg about z, offset (0.05, -0.032, 0.06) in the hand frame.
EYE_IN_HAND = np.array([
    [0.0, -1.0, 0.0, 0.05],
    [1.0, 0.0, 0.0, -0.032],
    [0.0, 0.0, 1.0, 0.06],
    [0.0, 0.0, 0.0, 1.0],
])


def test_eye_on_base_golden(data_dir):
    calib = load_handeye(data_dir / "handeye_eye_on_base.yaml")
    assert calib.eye_in_hand is False
    assert calib.parent_frame == "panda_link0" and calib.base_frame == "panda_link0"
    assert calib.camera_frame == "camera_color_optical_frame"
    assert calib.effector_frame == "panda_hand" and calib.marker_frame == "aruco_marker_frame"
    np.testing.assert_allclose(calib.T_parent_from_cam, EYE_ON_BASE, atol=1e-12)
    np.testing.assert_allclose(calib.T_base_from_cam(), EYE_ON_BASE, atol=1e-12)
    with pytest.raises(InputError, match="None for an eye-on-base calibration"):
        calib.T_base_from_cam(np.eye(4))


def test_eye_in_hand_golden(data_dir):
    calib = load_handeye(data_dir / "handeye_eye_in_hand.yaml")
    assert calib.eye_in_hand is True
    assert calib.parent_frame == "panda_hand" and calib.camera_frame == "wrist_camera_optical_frame"
    assert calib.base_frame == "panda_link0"
    np.testing.assert_allclose(calib.T_parent_from_cam, EYE_IN_HAND, atol=1e-12)
    with pytest.raises(InputError, match="T_base_from_effector: expected the pose of 'panda_hand'"):
        calib.T_base_from_cam()
    T_base_from_effector = np.eye(4)
    T_base_from_effector[:3, 3] = [0.3, 0.0, 0.5]
    expected = np.array([
        [0.0, -1.0, 0.0, 0.35],
        [1.0, 0.0, 0.0, -0.032],
        [0.0, 0.0, 1.0, 0.56],
        [0.0, 0.0, 0.0, 1.0],
    ])
    np.testing.assert_allclose(calib.T_base_from_cam(T_base_from_effector), expected, atol=1e-12)
    with pytest.raises(InputError, match="T_base_from_effector"):
        calib.T_base_from_cam(np.zeros((4, 4)))


@pytest.mark.parametrize("name", ["handeye_eye_on_base.yaml", "handeye_eye_in_hand.yaml"])
def test_save_round_trip(data_dir, tmp_path, name):
    calib = load_handeye(data_dir / name)
    back = load_handeye(save_handeye(tmp_path / name, calib))
    np.testing.assert_allclose(back.T_parent_from_cam, calib.T_parent_from_cam, atol=1e-12)
    assert (back.parent_frame, back.camera_frame, back.eye_in_hand, back.base_frame, back.effector_frame,
            back.marker_frame) == (calib.parent_frame, calib.camera_frame, calib.eye_in_hand, calib.base_frame,
                                   calib.effector_frame, calib.marker_frame)


def test_record_validation():
    with pytest.raises(InputError, match="base_frame: expected the parent frame 'world'"):
        HandEyeCalibration(np.eye(4), "world", "cam", eye_in_hand=False, base_frame="panda_link0")
    with pytest.raises(InputError, match="eye_in_hand: expected True or False"):
        HandEyeCalibration(np.eye(4), "world", "cam", eye_in_hand="yes")
    with pytest.raises(InputError, match="orthonormal"):
        HandEyeCalibration(np.diag([2.0, 1.0, 1.0, 1.0]), "world", "cam", eye_in_hand=False)
    calib = HandEyeCalibration(np.eye(4), "hand", "cam", eye_in_hand=True)
    assert calib.effector_frame == "hand" and calib.base_frame is None
    assert not calib.T_parent_from_cam.flags.writeable


def _yaml(tmp_path, transformation, eye_on_hand="false"):
    path = tmp_path / "he.yaml"
    path.write_text(f"eye_on_hand: {eye_on_hand}\nrobot_base_frame: base\nrobot_effector_frame: hand\n"
                    f"tracking_base_frame: cam\ntracking_marker_frame: marker\ntransformation: {transformation}\n")
    return path


def test_bad_handeye_files(tmp_path):
    with pytest.raises(FileFormatError, match="unit quaternion"):
        load_handeye(_yaml(tmp_path, "{x: 0, y: 0, z: 0, qx: 0, qy: 0, qz: 0, qw: 2}"))
    with pytest.raises(FileFormatError, match=r"missing \['qw'\]"):
        load_handeye(_yaml(tmp_path, "{x: 0, y: 0, z: 0, qx: 0, qy: 0, qz: 0}"))
    with pytest.raises(FileFormatError, match="'transformation.x'.*a number"):
        load_handeye(_yaml(tmp_path, "{x: a, y: 0, z: 0, qx: 0, qy: 0, qz: 0, qw: 1}"))
    with pytest.raises(FileFormatError, match="'eye_on_hand'.*true or false"):
        load_handeye(_yaml(tmp_path, "{x: 0, y: 0, z: 0, qx: 0, qy: 0, qz: 0, qw: 1}", eye_on_hand="maybe"))
    path = tmp_path / "nokey.yaml"
    path.write_text("eye_on_hand: false\ntracking_base_frame: cam\n")
    with pytest.raises(FileFormatError, match="a key 'transformation'"):
        load_handeye(path)


def test_load_transform_text_golden(data_dir):
    T = load_transform(data_dir / "T_base_from_cam.txt", "T_base_from_cam")
    np.testing.assert_array_equal(T, [[0, -1, 0, 0.4], [-1, 0, 0, 0.1], [0, 0, -1, 0.6], [0, 0, 0, 1]])
    assert T.dtype == np.float64


def test_load_transform_npy_and_errors(tmp_path):
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    np.save(tmp_path / "T.npy", T)
    np.testing.assert_array_equal(load_transform(tmp_path / "T.npy"), T)
    np.save(tmp_path / "T34.npy", T[:3])
    with pytest.raises(FileFormatError, match=r"expected a \(4, 4\) matrix T, got shape \(3, 4\)"):
        load_transform(tmp_path / "T34.npy")
    (tmp_path / "scaled.txt").write_text("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    with pytest.raises(FileFormatError, match="orthonormal"):
        load_transform(tmp_path / "scaled.txt")
    (tmp_path / "words.txt").write_text("one two\n")
    with pytest.raises(FileFormatError, match="4 rows of 4 numbers"):
        load_transform(tmp_path / "words.txt")
    with pytest.raises(FileFormatError, match="no such file"):
        load_transform(tmp_path / "missing.txt")


def test_empty_frame_name_in_file(tmp_path):
    path = tmp_path / "noname.yaml"
    path.write_text("eye_on_hand: false\nrobot_base_frame: ''\ntracking_base_frame: cam\n"
                    "transformation: {x: 0, y: 0, z: 0, qx: 0, qy: 0, qz: 0, qw: 1}\n")
    with pytest.raises(FileFormatError, match="'robot_base_frame'.*a non-empty frame name"):
        load_handeye(path)
