"""GraspNet-1Billion frame reader, on a tiny synthetic scene folder."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.io
from PIL import Image

from tograsp.core.errors import FileFormatError, InputError
from tograsp.io.graspnet1b import graspnet1b_frame_dir, load_graspnet1b_frame

H, W = 6, 8
K = np.array([[631.5, 0.0, 3.7], [0.0, 630.2, 2.4], [0.0, 0.0, 1.0]])
SCENE, CAMERA, FRAME = 3, "realsense", 1

# camera 0 in the table frame: 0.6 m above the table, looking down (180 deg about x)
CAM0_WRT_TABLE = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 0.6], [0, 0, 0, 1.0]])
# frame 1's camera in the frame-0 camera: 90 deg about z, 0.1 m along x
CAM1_IN_CAM0 = np.array([[0.0, -1.0, 0, 0.1], [1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
# cam0_wrt_table @ camera_poses[1], composed by hand
T_TABLE_FROM_CAM1 = np.array([
    [0.0, -1.0, 0.0, 0.1],
    [-1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, -1.0, 0.6],
    [0.0, 0.0, 0.0, 1.0],
])


def make_scene(root, *, label=True, frame=FRAME):
    folder = root / "scenes" / f"scene_{SCENE:04d}" / CAMERA
    for sub in ("rgb", "depth", "label", "meta"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    rgb = np.arange(H * W * 3, dtype=np.uint8).reshape(H, W, 3)
    Image.fromarray(rgb).save(folder / "rgb" / f"{frame:04d}.png")
    depth = np.full((H, W), 1000, dtype=np.uint16)
    depth[0, 0] = 0
    depth[2, 5] = 523
    depth[5, 7] = 65535
    Image.fromarray(depth).save(folder / "depth" / f"{frame:04d}.png")
    if label:
        labels = np.zeros((H, W), dtype=np.uint8)
        labels[1:3, 1:4] = 3
        labels[4:, 5:] = 17
        Image.fromarray(labels).save(folder / "label" / f"{frame:04d}.png")
    poses = np.zeros((3, 4, 2))
    poses[:, :3, 0] = np.eye(3)
    poses[:, 3, 0] = [0.0, 0.0, 0.5]  # object 3 at 0.5 m in front of the camera
    poses[:, :3, 1] = np.eye(3)
    poses[:, 3, 1] = [0.05, 0.0, 0.4]
    scipy.io.savemat(folder / "meta" / f"{frame:04d}.mat",
                     {"intrinsic_matrix": K, "factor_depth": np.array([[1000.0]]),
                      "cls_indexes": np.array([[3, 17]]), "poses": poses})
    np.save(folder / "camera_poses.npy", np.stack([np.eye(4), CAM1_IN_CAM0]))
    np.save(folder / "cam0_wrt_table.npy", CAM0_WRT_TABLE)
    return folder, rgb


def test_load_frame(tmp_path):
    folder, rgb = make_scene(tmp_path)
    assert graspnet1b_frame_dir(tmp_path, SCENE, CAMERA) == folder
    obs, gt = load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
    np.testing.assert_array_equal(obs.rgb, rgb)
    assert obs.depth_m.dtype == np.float32
    assert obs.depth_m[0, 0] == 0.0 and not obs.valid_depth[0, 0]
    assert obs.depth_m[1, 1] == np.float32(1.0)
    assert obs.depth_m[2, 5] == np.float32(0.523)
    assert obs.depth_m[5, 7] == np.float32(65.535)
    np.testing.assert_array_equal(obs.K, [[631.5, 0.0, 3.7], [0.0, 630.2, 2.4], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(obs.T_base_from_cam, T_TABLE_FROM_CAM1, atol=1e-15)
    assert obs.base_frame == "table" and obs.camera_frame == "realsense_optical_frame"
    assert obs.depth_scale == 1000.0 and obs.depth_source == "graspnet-1billion:realsense"

    assert gt is not None
    assert gt.instance_mask[1, 1] == 3 and gt.instance_mask[5, 7] == 17 and gt.instance_mask[0, 0] == 0
    assert int(np.count_nonzero(gt.instance_mask == 3)) == 6
    assert gt.object_names == {3: "graspnet_002", 17: "graspnet_016"}
    # object 3 at (0, 0, 0.5) in camera 1 -> table: (0.1, 0, 0.6 - 0.5), rotation of the camera
    np.testing.assert_allclose(gt.object_poses_base[3], [[0.0, -1.0, 0.0, 0.1], [-1.0, 0.0, 0.0, 0.0],
                                                         [0.0, 0.0, -1.0, 0.1], [0.0, 0.0, 0.0, 1.0]], atol=1e-15)
    # object 17 at (0.05, 0, 0.4): x_table = 0.1 - 0 = 0.1, y_table = -0.05, z_table = 0.2
    np.testing.assert_allclose(gt.object_poses_base[17][:3, 3], [0.1, -0.05, 0.2], atol=1e-15)


def test_base_frame_name_and_frame_zero(tmp_path):
    make_scene(tmp_path, frame=0)
    obs, _ = load_graspnet1b_frame(tmp_path, SCENE, CAMERA, 0, base_frame="world", camera_frame="cam")
    np.testing.assert_allclose(obs.T_base_from_cam, CAM0_WRT_TABLE, atol=1e-15)
    assert obs.base_frame == "world" and obs.camera_frame == "cam"


def test_no_label_gives_no_ground_truth(tmp_path):
    make_scene(tmp_path, label=False)
    obs, gt = load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
    assert gt is None and obs.height == H and obs.width == W


def test_missing_files_name_the_path(tmp_path):
    folder, _ = make_scene(tmp_path)
    depth_path = folder / "depth" / "0001.png"
    depth_path.unlink()
    with pytest.raises(FileFormatError, match=re.escape(f"a file at '{depth_path}'")):
        load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
    make_scene(tmp_path)
    (folder / "camera_poses.npy").unlink()
    with pytest.raises(FileFormatError, match=r"camera poses.*camera_poses\.npy.*Expected layout"):
        load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
    with pytest.raises(FileFormatError, match=re.escape(str(tmp_path / "scenes" / "scene_0004" / "kinect"))):
        load_graspnet1b_frame(tmp_path, 4, "kinect", 0)


def test_bad_arguments(tmp_path):
    make_scene(tmp_path)
    with pytest.raises(InputError, match=r"camera: expected one of \('realsense', 'kinect'\)"):
        load_graspnet1b_frame(tmp_path, SCENE, "zed", FRAME)
    with pytest.raises(InputError, match="scene_id: expected an integer >= 0"):
        load_graspnet1b_frame(tmp_path, -1, CAMERA, FRAME)
    make_scene(tmp_path, frame=2)
    with pytest.raises(InputError, match=r"frame: expected a frame in \[0, 1\], got 2"):
        load_graspnet1b_frame(tmp_path, SCENE, CAMERA, 2)


def test_malformed_files(tmp_path):
    folder, _ = make_scene(tmp_path)
    Image.fromarray(np.zeros((H, W), dtype=np.uint8)).save(folder / "depth" / "0001.png")
    with pytest.raises(FileFormatError, match="16-bit single-channel PNG"):
        load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
    make_scene(tmp_path)
    scipy.io.savemat(folder / "meta" / "0001.mat", {"intrinsic_matrix": K})
    with pytest.raises(FileFormatError, match="a variable 'factor_depth'"):
        load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
    (folder / "meta" / "0001.mat").write_text("garbage")
    with pytest.raises(FileFormatError, match="MATLAB .mat file"):
        load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
    make_scene(tmp_path)
    np.save(folder / "camera_poses.npy", np.zeros((2, 3, 4)))
    with pytest.raises(FileFormatError, match=r"shape \(F, 4, 4\)"):
        load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
    make_scene(tmp_path)
    Image.fromarray(np.zeros((H, W + 1), dtype=np.uint8)).save(folder / "label" / "0001.png")
    with pytest.raises(FileFormatError, match=r"label image.*expected the image size \(6, 8\)"):
        load_graspnet1b_frame(tmp_path, SCENE, CAMERA, FRAME)
