"""ROS ``sensor_msgs/CameraInfo`` YAML files.

Two layouts are read:

* the **file layout** of ``camera_calibration_parsers`` (what ``camera_calibration``
  and ``camera_info_manager`` write)::

      image_width: 640
      image_height: 480
      camera_name: camera
      camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
      distortion_model: plumb_bob
      distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, t1, t2, k3]}
      rectification_matrix: {rows: 3, cols: 3, data: [...]}
      projection_matrix: {rows: 3, cols: 4, data: [...]}

* the **message-echo layout** (``rostopic echo`` in ROS 1: ``height``, ``width``,
  ``distortion_model``, ``D``, ``K``, ``R``, ``P``; ``ros2 topic echo`` in ROS 2: the
  same with lower-case ``d``, ``k``, ``r``, ``p``), with ``header.frame_id``.

All matrices are row-major; ``K`` is in pixels. :func:`save_camera_info` writes
the file layout, with ``R = I`` and ``P = [K | 0]``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.core.observation import CameraIntrinsics
from tograsp.io._files import PathLike, existing_file, in_file, read_yaml_mapping, write_text

__all__ = ["load_camera_info", "save_camera_info"]

logger = logging.getLogger(__name__)

_LAYOUT = ("a camera_calibration_parsers YAML (image_width, image_height, camera_matrix: {rows, cols, data}, "
           "distortion_model, distortion_coefficients) or a CameraInfo message echo (height, width, K/k, D/d)")
_DEFAULT_FRAME = "camera_optical_frame"


def _matrix_block(data: Mapping[str, Any], key: str, rows: int, cols: int | None, path: Path) -> np.ndarray:
    """Read a ``{rows, cols, data}`` block of the file layout; ``cols=None`` accepts any."""
    block = data.get(key)
    if not isinstance(block, Mapping) or "data" not in block:
        raise FileFormatError(describe(f"'{key}' in camera_info '{path}'", "a mapping {rows, cols, data}",
                                       repr(block), f"Expected layout: {_LAYOUT}."))
    values = _numbers(block["data"], f"{key}.data", path)
    want_rows = block.get("rows", rows)
    want_cols = block.get("cols", cols if cols is not None else len(values))
    if not isinstance(want_rows, int) or not isinstance(want_cols, int) or want_rows * want_cols != len(values):
        raise FileFormatError(describe(f"'{key}' in camera_info '{path}'", "rows * cols == len(data)",
                                       f"rows {want_rows}, cols {want_cols}, {len(values)} values"))
    if want_rows != rows or (cols is not None and want_cols != cols):
        shape = f"({rows}, {cols if cols is not None else 'N'})"
        raise FileFormatError(describe(f"'{key}' in camera_info '{path}'", f"shape {shape}",
                                       f"({want_rows}, {want_cols})"))
    return values


def _numbers(value: object, what: str, path: Path) -> np.ndarray:
    if value is None:
        return np.zeros(0)
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise FileFormatError(describe(f"'{what}' in camera_info '{path}'", "a list of numbers", repr(value)))
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FileFormatError(describe(f"'{what}' in camera_info '{path}'", "a list of numbers",
                                       repr(value))) from exc
    if array.ndim != 1:
        raise FileFormatError(describe(f"'{what}' in camera_info '{path}'", "a flat list of numbers",
                                       f"shape {array.shape}"))
    return array


def _size(data: Mapping[str, Any], key: str, path: Path) -> int:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise FileFormatError(describe(f"'{key}' in camera_info '{path}'", "a positive integer (pixels)",
                                       repr(value), f"Expected layout: {_LAYOUT}."))
    return value


def _distortion_model(value: object) -> str:
    if value is None or value == "":
        return "none"
    return str(value)


def _parse_file_layout(data: Mapping[str, Any], path: Path, frame_id: str | None) -> CameraIntrinsics:
    width = _size(data, "image_width", path)
    height = _size(data, "image_height", path)
    K = _matrix_block(data, "camera_matrix", 3, 3, path).reshape(3, 3)
    distortion = (_matrix_block(data, "distortion_coefficients", 1, None, path)
                  if "distortion_coefficients" in data else np.zeros(0))
    if "rectification_matrix" in data:
        R = _matrix_block(data, "rectification_matrix", 3, 3, path).reshape(3, 3)
        if not np.allclose(R, np.eye(3)):
            logger.info("camera_info %s has a non-identity rectification matrix (stereo); "
                        "CameraIntrinsics keeps K and the distortion only", path)
    if "projection_matrix" in data:
        _matrix_block(data, "projection_matrix", 3, 4, path)
    return CameraIntrinsics(K, width, height, distortion=distortion,
                            distortion_model=_distortion_model(data.get("distortion_model")),
                            frame_id=frame_id or _DEFAULT_FRAME)


def _parse_echo_layout(data: Mapping[str, Any], path: Path, frame_id: str | None) -> CameraIntrinsics:
    width = _size(data, "width", path)
    height = _size(data, "height", path)
    k_key = "K" if "K" in data else "k"
    d_key = "D" if "D" in data else "d"
    K = _numbers(data.get(k_key), k_key, path)
    if K.shape != (9,):
        raise FileFormatError(describe(f"'{k_key}' in camera_info '{path}'", "9 numbers (row-major 3x3)",
                                       f"{K.size} numbers"))
    distortion = _numbers(data.get(d_key), d_key, path)
    header = data.get("header")
    header_frame = header.get("frame_id") if isinstance(header, Mapping) else None
    frame = frame_id or (str(header_frame) if header_frame else _DEFAULT_FRAME)
    return CameraIntrinsics(K.reshape(3, 3), width, height, distortion=distortion,
                            distortion_model=_distortion_model(data.get("distortion_model")), frame_id=frame)


def load_camera_info(path: PathLike, *, frame_id: str | None = None) -> CameraIntrinsics:
    """Read a ROS camera_info YAML (file layout or message echo) into :class:`CameraIntrinsics`.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file.
    frame_id : str, optional
        Optical frame name to use. Default: ``header.frame_id`` of a message echo;
        ``"camera_optical_frame"`` for the file layout (its ``camera_name`` names
        the camera, not a TF frame).

    Returns
    -------
    CameraIntrinsics
        Row-major ``K`` (3, 3) in pixels, image size, distortion coefficients (D,)
        and model name (``"none"`` when the file leaves it empty).

    Raises
    ------
    FileFormatError
        If the file is missing, not YAML, in neither layout, or holds an invalid
        ``K`` (for example ``fx <= 0``, as an uncalibrated camera publishes).
    """
    p = existing_file(path, "camera_info", _LAYOUT)
    data = read_yaml_mapping(p, "camera_info")
    try:
        if "camera_matrix" in data or "image_width" in data:
            intrinsics = _parse_file_layout(data, p, frame_id)
            layout = "file"
        elif any(key in data for key in ("K", "k")):
            intrinsics = _parse_echo_layout(data, p, frame_id)
            layout = "echo"
        else:
            raise FileFormatError(describe(f"camera_info '{p}'", _LAYOUT, f"keys {sorted(map(str, data))}"))
    except FileFormatError:
        raise
    except InputError as exc:
        raise in_file(p, exc) from exc
    logger.debug("read camera_info %s (%s layout): %dx%d", p, layout, intrinsics.width, intrinsics.height)
    return intrinsics


def save_camera_info(path: PathLike, intrinsics: CameraIntrinsics, *, camera_name: str = "camera") -> Path:
    """Write :class:`CameraIntrinsics` as a camera_calibration_parsers YAML (file layout).

    Parameters
    ----------
    path : str or os.PathLike
        Destination YAML file; parent folders are created.
    intrinsics : CameraIntrinsics
        The calibration; ``K`` is written row-major, the rectification is the
        identity and the projection ``[K | 0]``.
    camera_name : str, optional
        The ``camera_name`` field (``camera_info_manager`` compares it with the
        camera's name).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    if not isinstance(intrinsics, CameraIntrinsics):
        raise InputError(describe("intrinsics", "a tograsp.core.CameraIntrinsics", type(intrinsics).__name__))
    P = np.hstack([intrinsics.K, np.zeros((3, 1))])
    document = {
        "image_width": intrinsics.width,
        "image_height": intrinsics.height,
        "camera_name": str(camera_name),
        "camera_matrix": {"rows": 3, "cols": 3, "data": intrinsics.K.reshape(-1).tolist()},
        "distortion_model": intrinsics.distortion_model,
        "distortion_coefficients": {"rows": 1, "cols": int(intrinsics.distortion.size),
                                    "data": intrinsics.distortion.tolist()},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": np.eye(3).reshape(-1).tolist()},
        "projection_matrix": {"rows": 3, "cols": 4, "data": P.reshape(-1).tolist()},
    }
    p = write_text(path, yaml.safe_dump(document, sort_keys=False, default_flow_style=None))
    logger.debug("wrote camera_info %s", p)
    return p
