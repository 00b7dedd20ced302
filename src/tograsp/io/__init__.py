"""Readers and writers at the I/O boundary.

Every format's own conventions (column-major matrices, other grasp frames, raw
depth units) are converted here, so that the rest of the library only sees the
records of :mod:`tograsp.core`.

* :mod:`~tograsp.io.conventions` - graspnetAPI 17-column arrays and ``.npy`` files,
  Contact-GraspNet hand poses.
* :mod:`~tograsp.io.scene` - tograsp scene files (``.npz``).
* :mod:`~tograsp.io.camera_info` - ROS camera_info YAML.
* :mod:`~tograsp.io.open3d_intrinsics` - Open3D pinhole intrinsics JSON.
* :mod:`~tograsp.io.handeye` - easy_handeye YAML and 4x4 transform files.
* :mod:`~tograsp.io.graspnet1b` - one frame of a GraspNet-1Billion scene.
"""

from tograsp.io.camera_info import load_camera_info, save_camera_info
from tograsp.io.conventions import (
    FRANKA_HAND_DEPTH_M,
    graspset_from_contact_graspnet,
    graspset_from_graspnet_array,
    graspset_to_contact_graspnet,
    graspset_to_graspnet_array,
    load_graspnet_npy,
    save_graspnet_npy,
)
from tograsp.io.graspnet1b import GRASPNET1B_CAMERAS, graspnet1b_frame_dir, load_graspnet1b_frame
from tograsp.io.handeye import HandEyeCalibration, load_handeye, load_transform, save_handeye
from tograsp.io.open3d_intrinsics import load_open3d_intrinsics, save_open3d_intrinsics
from tograsp.io.scene import SCENE_FORMAT, SceneFile, load_scene, save_scene

__all__ = [
    "FRANKA_HAND_DEPTH_M",
    "GRASPNET1B_CAMERAS",
    "SCENE_FORMAT",
    "HandEyeCalibration",
    "SceneFile",
    "graspnet1b_frame_dir",
    "graspset_from_contact_graspnet",
    "graspset_from_graspnet_array",
    "graspset_to_contact_graspnet",
    "graspset_to_graspnet_array",
    "load_camera_info",
    "load_graspnet1b_frame",
    "load_graspnet_npy",
    "load_handeye",
    "load_open3d_intrinsics",
    "load_scene",
    "load_transform",
    "save_camera_info",
    "save_graspnet_npy",
    "save_handeye",
    "save_open3d_intrinsics",
    "save_scene",
]
