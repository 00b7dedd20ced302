"""ROS camera_info YAML: file layout, ROS 1 and ROS 2 message echoes."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from tograsp.core.errors import FileFormatError, InputError
from tograsp.core.observation import CameraIntrinsics
from tograsp.io.camera_info import load_camera_info, save_camera_info


def test_file_layout_golden(data_dir):
    intrinsics = load_camera_info(data_dir / "camera_info_file.yaml")
    assert (intrinsics.width, intrinsics.height) == (640, 480)
    assert (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy) == (615.3, 617.9, 321.1, 238.4)
    np.testing.assert_array_equal(intrinsics.K, [[615.3, 0, 321.1], [0, 617.9, 238.4], [0, 0, 1]])
    np.testing.assert_array_equal(intrinsics.distortion, [0.11, -0.25, 0.0012, -0.0021, 0.05])
    assert intrinsics.distortion_model == "plumb_bob"
    assert intrinsics.frame_id == "camera_optical_frame"  # camera_name is not a TF frame


def test_file_layout_frame_override(data_dir):
    intrinsics = load_camera_info(data_dir / "camera_info_file.yaml", frame_id="d435_color_optical_frame")
    assert intrinsics.frame_id == "d435_color_optical_frame"


def test_ros2_echo_golden(data_dir):
    intrinsics = load_camera_info(data_dir / "camera_info_ros2_echo.yaml")
    assert (intrinsics.width, intrinsics.height) == (848, 480)
    np.testing.assert_array_equal(intrinsics.K, [[425.7, 0, 422.3], [0, 424.9, 241.6], [0, 0, 1]])
    np.testing.assert_array_equal(intrinsics.distortion, [0.5, -0.1, 0.001, -0.002, 0.003, 0.9, -0.2, 0.01])
    assert intrinsics.distortion_model == "rational_polynomial"
    assert intrinsics.frame_id == "camera_color_optical_frame"


def test_ros1_echo_golden(data_dir):
    intrinsics = load_camera_info(data_dir / "camera_info_ros1_echo.yaml")
    assert (intrinsics.width, intrinsics.height) == (1280, 720)
    assert (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy) == (912.5, 911.8, 641.2, 362.7)
    np.testing.assert_array_equal(intrinsics.distortion, np.zeros(5))
    assert intrinsics.frame_id == "kinect_rgb_optical_frame"


def test_save_writes_file_layout_and_round_trips(tmp_path):
    K = [[615.3, 0.0, 321.1], [0.0, 617.9, 238.4], [0.0, 0.0, 1.0]]
    original = CameraIntrinsics(K, 640, 480, distortion=[0.1, -0.2, 0.0, 0.0, 0.03], distortion_model="plumb_bob")
    path = save_camera_info(tmp_path / "sub" / "cam.yaml", original, camera_name="d435")
    raw = yaml.safe_load(path.read_text())
    assert raw["image_width"] == 640 and raw["image_height"] == 480 and raw["camera_name"] == "d435"
    assert raw["camera_matrix"] == {"rows": 3, "cols": 3, "data": [615.3, 0.0, 321.1, 0.0, 617.9, 238.4,
                                                                  0.0, 0.0, 1.0]}
    assert raw["distortion_coefficients"]["cols"] == 5
    assert raw["projection_matrix"]["data"] == [615.3, 0.0, 321.1, 0.0, 0.0, 617.9, 238.4, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert raw["rectification_matrix"]["data"] == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    back = load_camera_info(path)
    np.testing.assert_array_equal(back.K, original.K)
    np.testing.assert_array_equal(back.distortion, original.distortion)
    assert back.distortion_model == "plumb_bob"


def test_save_needs_intrinsics(tmp_path):
    with pytest.raises(InputError, match="CameraIntrinsics"):
        save_camera_info(tmp_path / "c.yaml", np.eye(3))


def _write(tmp_path, text, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_fx_not_positive(tmp_path):
    # An uncalibrated camera publishes K = 0.
    path = _write(tmp_path, "height: 480\nwidth: 640\nk: [0, 0, 0, 0, 0, 0, 0, 0, 0]\nd: []\n")
    with pytest.raises(FileFormatError, match=r"bad.yaml.*expected fx > 0 and fy > 0, got fx = 0, fy = 0"):
        load_camera_info(path)
    path = _write(tmp_path, "image_width: 640\nimage_height: 480\n"
                  "camera_matrix: {rows: 3, cols: 3, data: [-615.3, 0, 321.1, 0, 617.9, 238.4, 0, 0, 1]}\n",
                  "neg.yaml")
    with pytest.raises(FileFormatError, match="fx = -615.3"):
        load_camera_info(path)


def test_bad_layouts(tmp_path):
    with pytest.raises(FileFormatError, match="rows \\* cols == len\\(data\\)"):
        load_camera_info(_write(tmp_path, "image_width: 640\nimage_height: 480\n"
                                "camera_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0]}\n"))
    with pytest.raises(FileFormatError, match="'image_height'.*a positive integer"):
        load_camera_info(_write(tmp_path, "image_width: 640\n"
                                "camera_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\n"))
    with pytest.raises(FileFormatError, match="9 numbers"):
        load_camera_info(_write(tmp_path, "height: 4\nwidth: 4\nK: [1, 0, 0, 0, 1, 0]\n"))
    with pytest.raises(FileFormatError, match="camera_calibration_parsers YAML"):
        load_camera_info(_write(tmp_path, "foo: 1\n"))
    with pytest.raises(FileFormatError, match="YAML mapping"):
        load_camera_info(_write(tmp_path, "- 1\n- 2\n"))
    with pytest.raises(FileFormatError, match="valid YAML"):
        load_camera_info(_write(tmp_path, "a: [1, 2\n"))
    with pytest.raises(FileFormatError, match="no such file"):
        load_camera_info(tmp_path / "missing.yaml")
