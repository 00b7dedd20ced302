"""Reader for one frame of a GraspNet-1Billion scene.

Layout under the data-set root (``NNNN`` is the zero-padded frame, 0-255)::

    scenes/scene_XXXX/<camera>/rgb/NNNN.png     8-bit RGB
    scenes/scene_XXXX/<camera>/depth/NNNN.png   uint16 raw depth, ``factor_depth`` units per metre, 0 invalid
    scenes/scene_XXXX/<camera>/label/NNNN.png   uint8 object ids (model index + 1), 0 background; optional
    scenes/scene_XXXX/<camera>/meta/NNNN.mat    intrinsic_matrix (3, 3), factor_depth (1, 1),
                                                 optional cls_indexes (1, M) and poses (3, 4, M)
    scenes/scene_XXXX/<camera>/camera_poses.npy (F, 4, 4): frame f's camera in the frame-0 camera
    scenes/scene_XXXX/<camera>/cam0_wrt_table.npy (4, 4): the frame-0 camera in the table frame

``<camera>`` is ``realsense`` or ``kinect``. The camera's pose in the table frame is
``T_table_from_cam = cam0_wrt_table @ camera_poses[frame]``. Object poses in
``meta`` (``poses[:, :, i]``, object ``cls_indexes[i]``) are in the camera frame.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.core.geometry import check_transform
from tograsp.core.observation import Observation
from tograsp.core.records import SceneGroundTruth
from tograsp.io._files import PathLike, as_path, in_file, load_npy

__all__ = ["GRASPNET1B_CAMERAS", "graspnet1b_frame_dir", "load_graspnet1b_frame"]

logger = logging.getLogger(__name__)

#: Camera folder names of GraspNet-1Billion.
GRASPNET1B_CAMERAS = ("realsense", "kinect")

_LAYOUT = ("<root>/scenes/scene_XXXX/<camera>/{rgb,depth,label}/NNNN.png, meta/NNNN.mat, "
           "camera_poses.npy and cam0_wrt_table.npy")


def _nonnegative_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise InputError(describe(name, "an integer >= 0", repr(value)))
    return int(value)


def graspnet1b_frame_dir(root: PathLike, scene_id: int, camera: str) -> Path:
    """The folder ``<root>/scenes/scene_XXXX/<camera>`` of one scene and camera."""
    scene = _nonnegative_int(scene_id, "scene_id")
    if camera not in GRASPNET1B_CAMERAS:
        raise InputError(describe("camera", f"one of {GRASPNET1B_CAMERAS}", repr(camera)))
    return as_path(root, "root") / "scenes" / f"scene_{scene:04d}" / camera


def _require(path: Path, what: str) -> Path:
    if not path.is_file():
        raise FileFormatError(describe(f"GraspNet-1Billion {what}", f"a file at '{path}'", "no such file",
                                       f"Expected layout: {_LAYOUT}."))
    return path


def _read_png(path: Path, what: str) -> tuple[NDArray[np.generic], str]:
    try:
        with Image.open(path) as image:
            mode = image.mode
            array = np.array(image)
    except (OSError, ValueError) as exc:
        raise FileFormatError(describe(f"GraspNet-1Billion {what} '{path}'", "a readable PNG image",
                                       f"an error ({exc})")) from exc
    return array, mode


def _read_rgb(path: Path) -> NDArray[np.uint8]:
    array, mode = _read_png(path, "rgb image")
    if mode == "RGBA":
        logger.debug("dropping the alpha channel of %s", path)
        array = array[..., :3]
    elif mode != "RGB":
        raise FileFormatError(describe(f"GraspNet-1Billion rgb image '{path}'", "an 8-bit RGB PNG", f"mode {mode}"))
    return np.ascontiguousarray(array, dtype=np.uint8)


def _read_depth_raw(path: Path) -> NDArray[np.float64]:
    array, mode = _read_png(path, "depth image")
    if mode not in ("I;16", "I;16B", "I;16L", "I") or array.ndim != 2:
        raise FileFormatError(describe(f"GraspNet-1Billion depth image '{path}'", "a 16-bit single-channel PNG",
                                       f"mode {mode}, shape {array.shape}",
                                       "Depth must be stored as uint16 raw units, not an 8-bit visualisation."))
    raw = array.astype(np.float64)
    if raw.size and (raw.min() < 0 or raw.max() > 65535):
        raise FileFormatError(describe(f"GraspNet-1Billion depth image '{path}'", "raw values in [0, 65535]",
                                       f"range [{raw.min():g}, {raw.max():g}]"))
    return raw


def _read_label(path: Path) -> NDArray[np.int32]:
    array, mode = _read_png(path, "label image")
    if mode not in ("L", "P", "I;16", "I;16B", "I;16L", "I") or array.ndim != 2:
        raise FileFormatError(describe(f"GraspNet-1Billion label image '{path}'", "a single-channel integer PNG",
                                       f"mode {mode}, shape {array.shape}"))
    return array.astype(np.int32)


def _read_meta(path: Path) -> dict[str, NDArray[np.float64]]:
    import scipy.io  # lazily: scipy.io pulls threadpoolctl, which edits the environment on import
    from scipy.io.matlab import MatReadError

    try:
        meta = scipy.io.loadmat(str(path))
    except (MatReadError, OSError, ValueError, TypeError, NotImplementedError) as exc:
        raise FileFormatError(describe(f"GraspNet-1Billion meta file '{path}'", "a MATLAB .mat file",
                                       f"{type(exc).__name__}: {exc}")) from exc
    out: dict[str, NDArray[np.float64]] = {}
    for key, shape in (("intrinsic_matrix", (3, 3)), ("factor_depth", None)):
        if key not in meta:
            raise FileFormatError(describe(f"GraspNet-1Billion meta file '{path}'", f"a variable '{key}'",
                                           f"variables {sorted(k for k in meta if not k.startswith('__'))}"))
        value = np.asarray(meta[key], dtype=np.float64)
        if shape is not None and value.shape != shape:
            raise FileFormatError(describe(f"'{key}' in '{path}'", f"shape {shape}", f"shape {value.shape}"))
        out[key] = value
    factor = out["factor_depth"]
    if factor.size != 1 or not np.isfinite(factor).all() or float(factor.reshape(-1)[0]) <= 0:
        raise FileFormatError(describe(f"'factor_depth' in '{path}'", "one positive number (raw units per metre)",
                                       factor.tolist()))
    for key in ("cls_indexes", "poses"):
        if key in meta:
            out[key] = np.asarray(meta[key], dtype=np.float64)
    return out


def load_graspnet1b_frame(
    root: PathLike,
    scene_id: int,
    camera: str,
    frame: int,
    *,
    base_frame: str = "table",
    camera_frame: str | None = None,
) -> tuple[Observation, SceneGroundTruth | None]:
    """Read one frame of a GraspNet-1Billion scene.

    Parameters
    ----------
    root : str or os.PathLike
        Data-set root (the folder that holds ``scenes/``).
    scene_id : int
        Scene number (``scene_0100`` is 100).
    camera : {"realsense", "kinect"}
        Which camera's stream.
    frame : int
        Frame number within the scene (0-255).
    base_frame : str, optional
        Name given to the table frame, the base frame of the observation.
    camera_frame : str, optional
        Name of the optical frame (default ``"<camera>_optical_frame"``).

    Returns
    -------
    observation : Observation
        RGB, depth in metres (``raw / factor_depth``, 0 kept invalid), row-major K,
        ``T_base_from_cam = cam0_wrt_table @ camera_poses[frame]``,
        ``depth_scale = factor_depth``, ``depth_source = "graspnet-1billion:<camera>"``.
    ground_truth : SceneGroundTruth or None
        The label image as the instance mask (ids = model index + 1), object names
        ``"graspnet_<model index:03d>"`` and, when ``meta`` has them, object poses in
        the table frame; None when the frame has no label image.

    Raises
    ------
    InputError
        On a bad argument or a frame beyond the scene's camera poses.
    FileFormatError
        If a required file is missing (the message names the full path and the
        layout) or malformed.
    """
    folder = graspnet1b_frame_dir(root, scene_id, camera)
    index = _nonnegative_int(frame, "frame")
    if not folder.is_dir():
        raise FileFormatError(describe("GraspNet-1Billion scene folder", f"a folder at '{folder}'", "no such folder",
                                       f"Expected layout: {_LAYOUT}."))
    name = f"{index:04d}"
    rgb = _read_rgb(_require(folder / "rgb" / f"{name}.png", "rgb image"))
    raw = _read_depth_raw(_require(folder / "depth" / f"{name}.png", "depth image"))
    meta_path = _require(folder / "meta" / f"{name}.mat", "meta file")
    meta = _read_meta(meta_path)
    poses_path = _require(folder / "camera_poses.npy", "camera poses")
    camera_poses = load_npy(poses_path, "GraspNet-1Billion camera poses")
    if camera_poses.ndim != 3 or camera_poses.shape[1:] != (4, 4):
        raise FileFormatError(describe(f"GraspNet-1Billion camera poses '{poses_path}'", "shape (F, 4, 4)",
                                       f"shape {camera_poses.shape}"))
    if index >= len(camera_poses):
        raise InputError(describe("frame", f"a frame in [0, {len(camera_poses) - 1}]", index,
                                  f"'{poses_path}' holds {len(camera_poses)} camera poses."))
    table_path = _require(folder / "cam0_wrt_table.npy", "table pose")
    cam0_wrt_table = load_npy(table_path, "GraspNet-1Billion table pose")
    try:
        T_table_from_cam0 = check_transform(cam0_wrt_table, "cam0_wrt_table")
        T_cam0_from_cam = check_transform(camera_poses[index], f"camera_poses[{index}]")
    except InputError as exc:
        raise in_file(folder, exc) from exc
    T_table_from_cam = T_table_from_cam0 @ T_cam0_from_cam
    factor_depth = float(meta["factor_depth"].reshape(-1)[0])
    depth_m = (raw / factor_depth).astype(np.float32)
    frame_name = camera_frame or f"{camera}_optical_frame"
    try:
        observation = Observation(rgb=rgb, depth_m=depth_m, K=meta["intrinsic_matrix"],
                                  T_base_from_cam=T_table_from_cam, camera_frame=frame_name,
                                  base_frame=base_frame, depth_scale=factor_depth,
                                  depth_source=f"graspnet-1billion:{camera}")
    except InputError as exc:
        raise in_file(folder, exc) from exc

    label_path = folder / "label" / f"{name}.png"
    if not label_path.is_file():
        logger.debug("no label image %s; returning no ground truth", label_path)
        return observation, None
    labels = _read_label(label_path)
    if labels.shape != depth_m.shape:
        raise FileFormatError(describe(f"GraspNet-1Billion label image '{label_path}'",
                                       f"the image size {depth_m.shape}", f"shape {labels.shape}"))
    ids = [int(i) for i in np.unique(labels) if i != 0]
    poses_base: dict[int, NDArray[np.float64]] = {}
    if "cls_indexes" in meta:
        cls = meta["cls_indexes"].reshape(-1)
        if not np.all(cls == np.round(cls)) or np.any(cls < 1):
            raise FileFormatError(describe(f"'cls_indexes' in '{meta_path}'", "integer ids >= 1",
                                           cls.tolist()))
        ids = sorted(set(ids) | {int(c) for c in cls})
        if "poses" in meta:
            poses = meta["poses"]
            if poses.shape != (3, 4, len(cls)):
                raise FileFormatError(describe(f"'poses' in '{meta_path}'", f"shape (3, 4, {len(cls)})",
                                               f"shape {poses.shape}"))
            for i, object_id in enumerate(cls):
                T_cam_from_object = np.vstack([poses[:, :, i], [0.0, 0.0, 0.0, 1.0]])
                poses_base[int(object_id)] = T_table_from_cam @ T_cam_from_object
    ground_truth = SceneGroundTruth(instance_mask=labels,
                                    object_names={i: f"graspnet_{i - 1:03d}" for i in ids},
                                    object_poses_base=poses_base)
    logger.debug("read GraspNet-1Billion %s frame %s (%d objects)", folder, name, len(ids))
    return observation, ground_truth
