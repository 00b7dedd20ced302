"""Frames, rigid transforms, rotations and the camera model.

Conventions (stated once for the whole library)
-----------------------------------------------
* SI units: metres and radians.
* A transform ``T_a_from_b`` is a (4, 4) homogeneous matrix that maps points
  expressed in frame ``b`` to frame ``a``: ``p_a = T_a_from_b @ p_b``.
* Quaternions are scalar-last, ``quat_xyzw``, unit norm.
* The camera optical frame is z forward, x right, y down (REP-103). ``K`` is the
  row-major 3x3 intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``; pixel
  ``(u, v)`` is column ``u``, row ``v``, with integer values at pixel centres.
* Depth images hold metres along the optical z axis; 0 and NaN mean invalid.

The ``check_*`` functions validate and return a cleaned ``float64`` (or ``bool``)
array, or raise :class:`~tograsp.core.errors.InputError` with a message that says
what was expected, what arrived and how to fix it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from tograsp.core.errors import InputError, describe

__all__ = [
    "ORTHONORMAL_ATOL",
    "check_array",
    "check_finite",
    "check_rotation",
    "check_transform",
    "check_transforms",
    "check_intrinsics",
    "MAX_INTRINSIC_PX",
    "MAX_TRANSLATION_M",
    "check_depth",
    "check_rgb",
    "check_mask",
    "make_transform",
    "invert_transform",
    "transform_points",
    "pose_to_position_quat",
    "position_quat_to_pose",
    "rotation_from_axis_angle",
    "rotation_from_euler",
    "rotation_to_euler",
    "angle_between_rotations",
    "depth_to_points",
    "depth_to_pixels_and_points",
    "project_points",
]

#: Absolute tolerance on ``R.T @ R - I`` and ``det(R) - 1`` for a rotation matrix.
ORTHONORMAL_ATOL = 1e-6


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"


def check_array(
    value: ArrayLike,
    name: str,
    shape: tuple[int | None, ...] | None = None,
    dtype: Any = np.float64,
) -> NDArray[Any]:
    """Convert ``value`` to an array of ``dtype`` and check its shape.

    Parameters
    ----------
    value : array_like
        The input.
    name : str
        Name used in the error message.
    shape : tuple of int or None, optional
        Required shape; ``None`` entries match any length.
    dtype : numpy dtype, optional
        Target dtype (default float64).

    Returns
    -------
    numpy.ndarray
        A new array (never a view of ``value``).

    Raises
    ------
    InputError
        If ``value`` cannot be converted or has the wrong shape.
    """
    source_dtype = getattr(value, "dtype", None)
    if source_dtype is not None and np.dtype(source_dtype).kind in "cOUSVMm" and np.dtype(dtype).kind in "biuf":
        raise InputError(describe(name, f"a real-valued array convertible to {np.dtype(dtype).name}",
                                  f"dtype {np.dtype(source_dtype)}", "Complex, object, string and time arrays are "
                                  "refused: pass the real numbers."))
    try:
        array = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(
            describe(name, f"an array convertible to {np.dtype(dtype).name}", type(value).__name__,
                     "Pass a numpy array or a nested list of numbers.")
        ) from exc
    if shape is not None:
        ok = array.ndim == len(shape) and all(
            want is None or have == want for have, want in zip(array.shape, shape, strict=True)
        )
        if not ok:
            raise InputError(
                describe(name, f"shape {_shape_text(shape)}", f"shape {array.shape}",
                         "Check the array's layout (rows, columns, batch axis first).")
            )
    return array


def check_finite(value: ArrayLike, name: str, shape: tuple[int | None, ...] | None = None) -> NDArray[np.float64]:
    """Like :func:`check_array` for float64, and reject NaN and infinity."""
    array = check_array(value, name, shape)
    if not np.all(np.isfinite(array)):
        bad = int(np.count_nonzero(~np.isfinite(array)))
        raise InputError(
            describe(name, "finite values", f"{bad} NaN or infinite entries",
                     "Remove invalid entries before calling; NaN is only allowed in depth images.")
        )
    return array


def check_rotation(value: ArrayLike, name: str = "R", atol: float = ORTHONORMAL_ATOL) -> NDArray[np.float64]:
    """Check a (3, 3) rotation matrix: finite, orthonormal, determinant +1.

    Raises
    ------
    InputError
        If the matrix is not a proper rotation within ``atol``.
    """
    rotation = check_finite(value, name, (3, 3))
    error = float(np.max(np.abs(rotation.T @ rotation - np.eye(3))))
    if error > atol:
        raise InputError(
            describe(name, f"an orthonormal rotation matrix (|R^T R - I| <= {atol:g})",
                     f"|R^T R - I| = {error:.3g}",
                     "Re-orthonormalise it, e.g. with scipy.spatial.transform.Rotation.from_matrix.")
        )
    det = float(np.linalg.det(rotation))
    if abs(det - 1.0) > atol:
        raise InputError(
            describe(name, "a proper rotation (det = +1)", f"det = {det:.3g}",
                     "A reflection swaps handedness; flip one axis.")
        )
    return rotation


def check_transform(value: ArrayLike, name: str = "T", atol: float = ORTHONORMAL_ATOL) -> NDArray[np.float64]:
    """Check a (4, 4) homogeneous rigid transform.

    Raises
    ------
    InputError
        If it is not finite, the rotation block is not a proper rotation, the last
        row is not ``[0, 0, 0, 1]``, or the translation is beyond :data:`MAX_TRANSLATION_M`.
    """
    transform = check_finite(value, name, (4, 4))
    check_rotation(transform[:3, :3], f"{name}[:3, :3]", atol)
    if not np.allclose(transform[3], [0.0, 0.0, 0.0, 1.0], atol=atol):
        raise InputError(
            describe(f"{name}[3]", "[0, 0, 0, 1]", transform[3].tolist(),
                     "Pass a homogeneous rigid transform, not a projection.")
        )
    _check_translation(transform[None], name)
    return transform


#: Largest translation accepted in a rigid transform, in metres: a robot's frames lie within a few metres of
#: each other, and squared distances of far larger values overflow.
MAX_TRANSLATION_M = 1e6


def _check_translation(transforms: NDArray[np.float64], name: str) -> None:
    largest = float(np.abs(transforms[:, :3, 3]).max()) if len(transforms) else 0.0
    if largest > MAX_TRANSLATION_M:
        raise InputError(describe(f"{name} translation", f"metres within {MAX_TRANSLATION_M:g} of the origin",
                                  f"a component of {largest:g}", "Translations are in metres; check the units "
                                  "and the calibration."))


def check_transforms(value: ArrayLike, name: str = "poses", atol: float = ORTHONORMAL_ATOL) -> NDArray[np.float64]:
    """Check a batch (N, 4, 4) of rigid transforms, vectorised."""
    transforms = check_finite(value, name, (None, 4, 4))
    rotations = transforms[:, :3, :3]
    gram = np.einsum("nji,njk->nik", rotations, rotations)
    error = np.max(np.abs(gram - np.eye(3)), axis=(1, 2)) if len(transforms) else np.zeros(0)
    det = np.linalg.det(rotations) if len(transforms) else np.zeros(0)
    bad = np.flatnonzero((error > atol) | (np.abs(det - 1.0) > atol))
    if bad.size:
        i = int(bad[0])
        raise InputError(
            describe(f"{name}[{i}][:3, :3]", f"an orthonormal rotation with det +1 (tol {atol:g})",
                     f"|R^T R - I| = {error[i]:.3g}, det = {det[i]:.3g} ({bad.size} bad poses)",
                     "Re-orthonormalise the rotations before building the batch.")
        )
    last = transforms[:, 3, :]
    if len(transforms) and not np.allclose(last, [0.0, 0.0, 0.0, 1.0], atol=atol):
        raise InputError(describe(f"{name}[:, 3]", "[0, 0, 0, 1] in every pose", "another last row",
                                  "Pass homogeneous rigid transforms."))
    _check_translation(transforms, name)
    return transforms


#: Largest focal length or principal-point coordinate accepted in K, in pixels (a 4096-pixel camera's is ~3000).
MAX_INTRINSIC_PX = 1e7


def check_intrinsics(value: ArrayLike, name: str = "K") -> NDArray[np.float64]:
    """Check a row-major (3, 3) pinhole intrinsic matrix.

    Requires ``fx > 0``, ``fy > 0``, zero entries below the diagonal,
    ``K[2] == [0, 0, 1]`` and a skew ``|K[0, 1]|`` of at most a tenth of ``fx``: the
    sensors of real cameras have (nearly) zero skew (Hartley and Zisserman, *Multiple View
    Geometry*, 2nd ed., section 6.2.4), so a large one is a wrong matrix, not a camera.
    And pixel units: ``fx >= 1``, ``fy >= 1`` and no entry beyond :data:`MAX_INTRINSIC_PX`
    (a sub-pixel focal length back-projects a depth image to astronomic distances).
    """
    intrinsics = check_finite(value, name, (3, 3))
    fx, fy = intrinsics[0, 0], intrinsics[1, 1]
    if fx <= 0 or fy <= 0:
        raise InputError(
            describe(name, "fx > 0 and fy > 0", f"fx = {fx:g}, fy = {fy:g}",
                     "K is row-major [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]; a column-major "
                     "(Open3D) matrix must be transposed first.")
        )
    if not np.allclose(intrinsics[2], [0.0, 0.0, 1.0]) or intrinsics[1, 0] != 0.0:
        raise InputError(
            describe(name, "last row [0, 0, 1] and K[1, 0] == 0", intrinsics.tolist(),
                     "K is row-major; transpose a column-major matrix.")
        )
    if abs(intrinsics[0, 1]) > 0.1 * fx:
        raise InputError(describe(name, "a skew K[0, 1] of at most fx / 10", f"{intrinsics[0, 1]:g} with fx = {fx:g}",
                                  "Real cameras have (nearly) zero skew; check the calibration file."))
    largest = float(np.abs(intrinsics[:2]).max())
    if fx < 1.0 or fy < 1.0 or largest > MAX_INTRINSIC_PX:
        # a sub-pixel focal length puts the points of a 100 m depth at astronomic (or infinite) distances
        raise InputError(describe(name, f"pixel intrinsics: fx, fy >= 1 and every entry within {MAX_INTRINSIC_PX:g}",
                                  f"fx = {fx:g}, fy = {fy:g}, largest |entry| {largest:g}",
                                  "K is in pixels of this image; scale a normalised (unit-focal) or metric matrix "
                                  "by the image size first."))
    return intrinsics


def check_depth(value: ArrayLike, name: str = "depth_m") -> NDArray[np.float32]:
    """Check an (H, W) depth image in metres; 0 and NaN mark invalid pixels.

    Returns a float32 copy with invalid pixels (0, NaN, negative is rejected)
    kept as they are.

    Raises
    ------
    InputError
        On a wrong shape, infinities or negative depth.
    """
    depth = check_array(value, name, (None, None), np.float32)
    finite = np.isfinite(depth)
    if np.any(np.isinf(depth)):
        raise InputError(describe(name, "finite depth or NaN for invalid pixels", "infinite values",
                                  "Replace infinities with 0 or NaN."))
    if np.any(depth[finite] < 0):
        raise InputError(describe(name, "depth >= 0 m", f"min {float(np.nanmin(depth)):g}",
                                  "Depth is the distance along the optical z axis; it cannot be negative."))
    if np.nanmax(depth, initial=0.0) > 100.0:
        raise InputError(describe(name, "depth in metres (<= 100 m)", f"max {float(np.nanmax(depth)):g}",
                                  "Divide raw depth by its scale (for example 1000 for millimetres)."))
    return depth


def check_rgb(value: ArrayLike, name: str = "rgb") -> NDArray[np.uint8]:
    """Check an (H, W, 3) uint8 colour image (RGB channel order)."""
    array = np.asarray(value)
    if array.dtype != np.uint8:
        raise InputError(describe(name, "dtype uint8", f"dtype {array.dtype}",
                                  "Convert with (image * 255).round().astype(np.uint8) for float images in [0, 1]."))
    return check_array(array, name, (None, None, 3), np.uint8)


def check_mask(value: ArrayLike, name: str, shape: tuple[int | None, ...] = (None, None)) -> NDArray[np.bool_]:
    """Check a boolean mask (any integer 0/1 or bool input)."""
    array = np.asarray(value)
    if array.dtype != np.bool_:
        if not np.issubdtype(array.dtype, np.integer) or (array.size and (array.min() < 0 or array.max() > 1)):
            raise InputError(describe(name, "a boolean mask (bool or 0/1 integers)", f"dtype {array.dtype}",
                                      "Threshold the image, e.g. mask = labels == k."))
    return check_array(array, name, shape, np.bool_)


def make_transform(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> NDArray[np.float64]:
    """Build a (4, 4) transform from a (3, 3) rotation and a (3,) translation in metres."""
    transform = np.eye(4)
    if rotation is not None:
        transform[:3, :3] = check_rotation(rotation, "rotation")
    if translation is not None:
        transform[:3, 3] = check_finite(translation, "translation", (3,))
    return transform


def invert_transform(transform: ArrayLike) -> NDArray[np.float64]:
    """Invert a rigid transform (or a batch (..., 4, 4)) exactly, using R^T."""
    t = np.asarray(transform, dtype=np.float64)
    rotation_t = np.swapaxes(t[..., :3, :3], -1, -2)
    inverse = np.zeros_like(t)
    inverse[..., :3, :3] = rotation_t
    inverse[..., :3, 3] = -np.einsum("...ij,...j->...i", rotation_t, t[..., :3, 3])
    inverse[..., 3, 3] = 1.0
    return inverse


def transform_points(transform: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Apply a (4, 4) transform to (N, 3) points and return (N, 3) points."""
    t = np.asarray(transform, dtype=np.float64)
    p = check_array(points, "points", (None, 3))
    return p @ t[:3, :3].T + t[:3, 3]


def pose_to_position_quat(pose: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Split a (4, 4) pose into a (3,) position in metres and a (4,) ``quat_xyzw``.

    The quaternion is canonicalised to ``w >= 0`` (q and -q are the same rotation).
    """
    transform = check_transform(pose, "pose")
    quat_xyzw = Rotation.from_matrix(transform[:3, :3]).as_quat()
    if quat_xyzw[3] < 0:
        quat_xyzw = -quat_xyzw
    return transform[:3, 3].copy(), quat_xyzw


def position_quat_to_pose(position: ArrayLike, quat_xyzw: ArrayLike) -> NDArray[np.float64]:
    """Build a (4, 4) pose from a (3,) position and a (4,) unit ``quat_xyzw``.

    Raises
    ------
    InputError
        If the quaternion norm differs from 1 by more than 1e-3 (a typo or a
        wxyz/xyzw mix-up is more likely than rounding).
    """
    q = check_finite(quat_xyzw, "quat_xyzw", (4,))
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        raise InputError(describe("quat_xyzw", "a unit quaternion (x, y, z, w)", f"norm {norm:.4g}",
                                  "Normalise it; check the component order (xyzw, scalar last)."))
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_quat(q / norm).as_matrix()
    pose[:3, 3] = check_finite(position, "position", (3,))
    return pose


def rotation_from_axis_angle(axis: ArrayLike, angle_rad: float) -> NDArray[np.float64]:
    """(3, 3) rotation of ``angle_rad`` about the (3,) ``axis`` (normalised here)."""
    a = check_finite(axis, "axis", (3,))
    norm = float(np.linalg.norm(a))
    if norm < 1e-12:
        raise InputError(describe("axis", "a non-zero 3-vector", a.tolist()))
    return Rotation.from_rotvec(a / norm * float(angle_rad)).as_matrix()


def rotation_from_euler(seq: str, angles_rad: ArrayLike) -> NDArray[np.float64]:
    """(3, 3) rotation from Euler angles in radians; ``seq`` as in scipy (e.g. ``"xyz"``)."""
    return Rotation.from_euler(seq, check_finite(angles_rad, "angles_rad", (len(seq),))).as_matrix()


def rotation_to_euler(rotation: ArrayLike, seq: str) -> NDArray[np.float64]:
    """Euler angles in radians of a (3, 3) rotation; ``seq`` as in scipy."""
    return Rotation.from_matrix(check_rotation(rotation, "rotation")).as_euler(seq)


def angle_between_rotations(a: ArrayLike, b: ArrayLike) -> float:
    """Geodesic angle in radians between two (3, 3) rotations, in [0, pi]."""
    relative = check_rotation(a, "a").T @ check_rotation(b, "b")
    cos = (np.trace(relative) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _valid_depth_mask(depth: NDArray[np.float32], mask: ArrayLike | None) -> NDArray[np.bool_]:
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        valid &= check_mask(mask, "mask", depth.shape)
    return valid


def depth_to_pixels_and_points(
    depth_m: ArrayLike, K: ArrayLike, mask: ArrayLike | None = None
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Back-project valid depth pixels to 3D points in the camera optical frame.

    Parameters
    ----------
    depth_m : array_like, shape (H, W)
        Depth in metres; 0 and NaN are invalid and skipped.
    K : array_like, shape (3, 3)
        Row-major intrinsics.
    mask : array_like of bool, shape (H, W), optional
        Only pixels inside the mask are kept.

    Returns
    -------
    pixels_vu : numpy.ndarray of int64, shape (N, 2)
        Row ``v`` and column ``u`` of each valid pixel, in row-major scan order.
    points_cam : numpy.ndarray of float64, shape (N, 3)
        The points in metres, camera optical frame.
    """
    depth = check_depth(depth_m)
    intrinsics = check_intrinsics(K)
    valid = _valid_depth_mask(depth, mask)
    v, u = np.nonzero(valid)
    z = depth[v, u].astype(np.float64)
    fx, fy = intrinsics[0, 0], intrinsics[1, 1]
    cx, cy, skew = intrinsics[0, 2], intrinsics[1, 2], intrinsics[0, 1]
    y = (v - cy) / fy * z
    x = (u - cx - skew * y / z) / fx * z
    return np.stack([v, u], axis=1).astype(np.int64), np.stack([x, y, z], axis=1)


def depth_to_points(depth_m: ArrayLike, K: ArrayLike, mask: ArrayLike | None = None) -> NDArray[np.float64]:
    """Back-project valid depth to (N, 3) camera-frame points; see :func:`depth_to_pixels_and_points`."""
    return depth_to_pixels_and_points(depth_m, K, mask)[1]


def project_points(points_cam: ArrayLike, K: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Project (N, 3) camera-frame points to pixels.

    Returns
    -------
    uv : numpy.ndarray, shape (N, 2)
        Sub-pixel ``(u, v)`` coordinates; NaN for points with ``z <= 0``.
    in_front : numpy.ndarray of bool, shape (N,)
        True where the point lies in front of the camera (``z > 0``).
    """
    points = check_finite(points_cam, "points_cam", (None, 3))
    intrinsics = check_intrinsics(K)
    z = points[:, 2]
    in_front = z > 0
    uv = np.full((len(points), 2), np.nan)
    homogeneous = points[in_front] @ intrinsics.T
    uv[in_front] = homogeneous[:, :2] / homogeneous[:, 2:3]
    return uv, in_front
