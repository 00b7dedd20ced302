"""Open3D ``PinholeCameraIntrinsic`` JSON files.

Layout (what ``open3d.io.write_pinhole_camera_intrinsic`` writes)::

    {"width": 640, "height": 480,
     "intrinsic_matrix": [fx, 0, 0, s, fy, 0, cx, cy, 1]}

``intrinsic_matrix`` holds the 3x3 matrix in **column-major** order (Eigen's
storage), so the principal point is at indices 6 and 7, not 2 and 5. The library's
``K`` is row-major; this module transposes at the boundary. The format has no
distortion model.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.core.observation import CameraIntrinsics
from tograsp.io._files import PathLike, existing_file, in_file, read_json_mapping, write_text

__all__ = ["load_open3d_intrinsics", "save_open3d_intrinsics"]

logger = logging.getLogger(__name__)

_LAYOUT = '{"width": W, "height": H, "intrinsic_matrix": [9 numbers, column-major]}'


def load_open3d_intrinsics(path: PathLike, *, frame_id: str = "camera_optical_frame") -> CameraIntrinsics:
    """Read an Open3D ``PinholeCameraIntrinsic`` JSON into :class:`CameraIntrinsics`.

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file.
    frame_id : str, optional
        Name of the optical frame (the format has none).

    Returns
    -------
    CameraIntrinsics
        Row-major ``K`` (3, 3) in pixels, ``width``, ``height``; no distortion.

    Raises
    ------
    FileFormatError
        If the file is missing, not JSON, lacks a key, or its matrix is not a
        valid column-major pinhole matrix (a row-major list is detected and named).
    """
    p = existing_file(path, "Open3D intrinsics", _LAYOUT)
    data = read_json_mapping(p, "Open3D intrinsics")
    for key in ("width", "height", "intrinsic_matrix"):
        if key not in data:
            raise FileFormatError(describe(f"Open3D intrinsics '{p}'", f"a key '{key}'", f"keys {sorted(data)}",
                                           f"Expected layout: {_LAYOUT}."))
    try:
        values = np.array(data["intrinsic_matrix"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FileFormatError(describe(f"'intrinsic_matrix' in '{p}'", "9 numbers",
                                       repr(data["intrinsic_matrix"]))) from exc
    if values.shape != (9,):
        raise FileFormatError(describe(f"'intrinsic_matrix' in '{p}'", "a flat list of 9 numbers (column-major)",
                                       f"shape {values.shape}"))
    K = values.reshape(3, 3, order="F")
    # Column-major: values[2] and values[5] are K[2, 0] and K[2, 1], always 0. A row-major
    # list [fx, 0, cx, 0, fy, cy, 0, 0, 1] puts cx, cy there and zeros at 6 and 7.
    if np.any(values[[2, 5]] != 0) and np.all(values[6:8] == 0) and values[8] == 1.0:
        raise FileFormatError(describe(f"'intrinsic_matrix' in '{p}'", "column-major [fx, 0, 0, s, fy, 0, cx, cy, 1]",
                                       values.tolist(),
                                       "The list looks row-major; Open3D stores the matrix column by column."))
    for key in ("width", "height"):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise FileFormatError(describe(f"'{key}' in '{p}'", "a positive integer (pixels)", repr(value)))
    try:
        intrinsics = CameraIntrinsics(K, data["width"], data["height"], frame_id=frame_id)
    except InputError as exc:
        raise in_file(p, exc) from exc
    logger.debug("read Open3D intrinsics %s: %dx%d", p, intrinsics.width, intrinsics.height)
    return intrinsics


def save_open3d_intrinsics(path: PathLike, intrinsics: CameraIntrinsics, *, drop_distortion: bool = False) -> Path:
    """Write :class:`CameraIntrinsics` as an Open3D ``PinholeCameraIntrinsic`` JSON.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; parent folders are created.
    intrinsics : CameraIntrinsics
        The calibration; ``K`` is written column-major.
    drop_distortion : bool, optional
        The format cannot hold distortion. With non-zero coefficients the call
        raises unless this is True (then they are dropped and a warning is logged).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        If ``intrinsics`` is not a :class:`CameraIntrinsics`, or it has non-zero
        distortion and ``drop_distortion`` is False.
    """
    if not isinstance(intrinsics, CameraIntrinsics):
        raise InputError(describe("intrinsics", "a tograsp.core.CameraIntrinsics", type(intrinsics).__name__))
    if np.any(intrinsics.distortion != 0):
        if not drop_distortion:
            raise InputError(describe("intrinsics.distortion", "no distortion (Open3D's pinhole has none)",
                                      intrinsics.distortion.tolist(),
                                      "Rectify the images first, or pass drop_distortion=True."))
        logger.warning("dropping distortion %s (%s) when writing Open3D intrinsics to %s",
                       intrinsics.distortion.tolist(), intrinsics.distortion_model, path)
    document = {
        "width": intrinsics.width,
        "height": intrinsics.height,
        "intrinsic_matrix": intrinsics.K.reshape(-1, order="F").tolist(),
    }
    p = write_text(path, json.dumps(document, indent=4) + "\n")
    logger.debug("wrote Open3D intrinsics %s", p)
    return p
