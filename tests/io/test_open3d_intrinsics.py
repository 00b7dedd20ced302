"""Open3D PinholeCameraIntrinsic JSON, column-major matrix."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tograsp.core.errors import FileFormatError, InputError
from tograsp.core.observation import CameraIntrinsics
from tograsp.io.open3d_intrinsics import load_open3d_intrinsics, save_open3d_intrinsics


def test_golden_file_is_column_major(data_dir):
    raw = json.loads((data_dir / "open3d_intrinsics.json").read_text())
    # The golden file itself: cx, cy at indices 6 and 7 (column-major), zeros at 2 and 5.
    assert raw["intrinsic_matrix"][6] == 321.1 and raw["intrinsic_matrix"][7] == 238.4
    assert raw["intrinsic_matrix"][2] == 0.0 and raw["intrinsic_matrix"][5] == 0.0


def test_load_golden_puts_fx_fy_cx_cy_in_place(data_dir):
    intrinsics = load_open3d_intrinsics(data_dir / "open3d_intrinsics.json", frame_id="cam")
    assert intrinsics.fx == 615.3
    assert intrinsics.fy == 617.9
    assert intrinsics.cx == 321.1
    assert intrinsics.cy == 238.4
    np.testing.assert_array_equal(intrinsics.K, [[615.3, 0.0, 321.1], [0.0, 617.9, 238.4], [0.0, 0.0, 1.0]])
    assert (intrinsics.width, intrinsics.height) == (640, 480)
    assert intrinsics.frame_id == "cam" and intrinsics.distortion.size == 0


def test_save_writes_column_major(tmp_path):
    K = [[615.3, 0.5, 321.1], [0.0, 617.9, 238.4], [0.0, 0.0, 1.0]]  # with skew 0.5
    path = save_open3d_intrinsics(tmp_path / "o3d.json", CameraIntrinsics(K, 640, 480))
    raw = json.loads(path.read_text())
    assert raw == {"width": 640, "height": 480,
                   "intrinsic_matrix": [615.3, 0.0, 0.0, 0.5, 617.9, 0.0, 321.1, 238.4, 1.0]}
    np.testing.assert_array_equal(load_open3d_intrinsics(path).K, K)


def test_row_major_list_is_detected(tmp_path):
    path = tmp_path / "row_major.json"
    path.write_text(json.dumps({"width": 640, "height": 480,
                                "intrinsic_matrix": [615.3, 0, 321.1, 0, 617.9, 238.4, 0, 0, 1]}))
    with pytest.raises(FileFormatError, match="looks row-major"):
        load_open3d_intrinsics(path)


def test_bad_files(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"width": 640, "intrinsic_matrix": [1, 0, 0, 0, 1, 0, 0, 0, 1]}))
    with pytest.raises(FileFormatError, match="a key 'height'"):
        load_open3d_intrinsics(path)
    path.write_text(json.dumps({"width": 640, "height": 480, "intrinsic_matrix": [1, 0, 0, 0, 1, 0]}))
    with pytest.raises(FileFormatError, match="9 numbers"):
        load_open3d_intrinsics(path)
    path.write_text(json.dumps({"width": 640.5, "height": 480, "intrinsic_matrix": [1, 0, 0, 0, 1, 0, 0, 0, 1]}))
    with pytest.raises(FileFormatError, match="'width'.*positive integer"):
        load_open3d_intrinsics(path)
    path.write_text(json.dumps({"width": 640, "height": 480, "intrinsic_matrix": [0, 0, 0, 0, 1, 0, 0, 0, 1]}))
    with pytest.raises(FileFormatError, match="fx > 0"):
        load_open3d_intrinsics(path)
    path.write_text("{not json")
    with pytest.raises(FileFormatError, match="valid JSON"):
        load_open3d_intrinsics(path)


def test_distortion_is_not_dropped_silently(tmp_path):
    K = [[615.3, 0.0, 321.1], [0.0, 617.9, 238.4], [0.0, 0.0, 1.0]]
    distorted = CameraIntrinsics(K, 640, 480, distortion=[0.1, 0, 0, 0, 0], distortion_model="plumb_bob")
    with pytest.raises(InputError, match="drop_distortion=True"):
        save_open3d_intrinsics(tmp_path / "d.json", distorted)
    path = save_open3d_intrinsics(tmp_path / "d.json", distorted, drop_distortion=True)
    assert load_open3d_intrinsics(path).fx == 615.3
