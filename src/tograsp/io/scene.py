"""Scene files: one observation, optional ground truth and metadata in a compressed ``.npz``.

Layout (format version ``"tograsp-scene/1"``)
---------------------------------------------
Members of the archive (``numpy.savez_compressed``, loaded without pickle):

``rgb``               uint8 (H, W, 3), RGB.
``depth_m``           float32 (H, W), metres along the optical z axis; 0 / NaN invalid.
``K``                 float64 (3, 3), row-major intrinsics in pixels.
``T_base_from_cam``   float64 (4, 4), camera optical frame -> base frame.
``meta_json``         uint8 (B,), UTF-8 JSON object with ``format``, ``camera_frame``,
                      ``base_frame``, ``depth_scale``, ``depth_source``, ``ground_truth``
                      (``null`` or the name / role maps) and ``metadata`` (the user's).

Only when ground truth is saved:

``gt_instance_mask``     int32 (H, W), object id per pixel, 0 background.
``gt_part_mask``         int32 (H, W), part id per pixel (only if the ground truth has one).
``gt_object_ids``        int64 (M,), ids of the objects whose poses follow.
``gt_object_poses_base`` float64 (M, 4, 4), those objects' poses in the base frame.
"""

from __future__ import annotations

import json
import logging
import lzma
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.core.observation import Observation
from tograsp.core.records import SceneGroundTruth
from tograsp.io._files import PathLike, as_path, existing_file, in_file

__all__ = ["SCENE_FORMAT", "SceneFile", "save_scene", "load_scene"]

logger = logging.getLogger(__name__)

#: Format version written to and required in ``meta_json["format"]``.
SCENE_FORMAT = "tograsp-scene/1"

_REQUIRED = ("rgb", "depth_m", "K", "T_base_from_cam", "meta_json")
_LAYOUT = "an .npz with members " + ", ".join(_REQUIRED) + " written by tograsp.io.save_scene"


@dataclass(frozen=True, eq=False)
class SceneFile:
    """The contents of one scene file.

    Attributes
    ----------
    observation : Observation
        The RGB-D frame with its intrinsics and ``T_base_from_cam``.
    ground_truth : SceneGroundTruth or None
        Masks, names, roles and object poses (base frame), when the file has them.
    metadata : dict
        The user's JSON metadata, as saved (empty when none).
    """

    observation: Observation
    ground_truth: SceneGroundTruth | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.observation, Observation):
            raise InputError(describe("observation", "a tograsp.core.Observation", type(self.observation).__name__))
        if self.ground_truth is not None and not isinstance(self.ground_truth, SceneGroundTruth):
            raise InputError(describe("ground_truth", "a SceneGroundTruth or None",
                                      type(self.ground_truth).__name__))
        if not isinstance(self.metadata, Mapping):
            raise InputError(describe("metadata", "a mapping", type(self.metadata).__name__))


def _names_to_json(mapping: Mapping[int, str]) -> dict[str, str]:
    return {str(int(k)): str(v) for k, v in mapping.items()}


def _names_from_json(value: object, what: str, path: Path) -> dict[int, str]:
    if not isinstance(value, dict):
        raise FileFormatError(describe(f"meta_json {what} in '{path}'", "an object {id: name}", type(value).__name__))
    try:
        return {int(k): str(v) for k, v in value.items()}
    except ValueError as exc:
        raise FileFormatError(describe(f"meta_json {what} in '{path}'", "integer ids as keys",
                                       list(value)[:5])) from exc


def save_scene(
    path: PathLike,
    observation: Observation,
    ground_truth: SceneGroundTruth | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write an observation (and optional ground truth) to a compressed ``.npz`` scene file.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; written exactly there (no suffix is appended), parents created.
    observation : Observation
        The frame to save.
    ground_truth : SceneGroundTruth, optional
        Ground truth of the same image size.
    metadata : mapping, optional
        JSON-serialisable user metadata (seed, object set, simulator version ...).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        If an argument has the wrong type, the ground truth's size differs from
        the image's, or the metadata is not JSON-serialisable.
    """
    p = as_path(path)
    if not isinstance(observation, Observation):
        raise InputError(describe("observation", "a tograsp.core.Observation", type(observation).__name__))
    if ground_truth is not None and not isinstance(ground_truth, SceneGroundTruth):
        raise InputError(describe("ground_truth", "a SceneGroundTruth or None", type(ground_truth).__name__))
    if metadata is not None and not isinstance(metadata, Mapping):
        raise InputError(describe("metadata", "a JSON-serialisable mapping or None", type(metadata).__name__))
    members: dict[str, np.ndarray] = {
        "rgb": observation.rgb,
        "depth_m": observation.depth_m,
        "K": observation.K,
        "T_base_from_cam": observation.T_base_from_cam,
    }
    gt_meta: dict[str, Any] | None = None
    if ground_truth is not None:
        image_shape = (observation.height, observation.width)
        if ground_truth.instance_mask.shape != image_shape:
            raise InputError(describe("ground_truth.instance_mask", f"the image size {image_shape}",
                                      f"shape {ground_truth.instance_mask.shape}"))
        members["gt_instance_mask"] = ground_truth.instance_mask
        if ground_truth.part_mask is not None:
            members["gt_part_mask"] = ground_truth.part_mask
        ids = sorted(ground_truth.object_poses_base)
        members["gt_object_ids"] = np.asarray(ids, dtype=np.int64)
        members["gt_object_poses_base"] = (np.stack([ground_truth.object_poses_base[i] for i in ids])
                                           if ids else np.zeros((0, 4, 4)))
        gt_meta = {
            "object_names": _names_to_json(ground_truth.object_names),
            "part_names": _names_to_json(ground_truth.part_names),
            "part_roles": _names_to_json(ground_truth.part_roles),
            "has_part_mask": ground_truth.part_mask is not None,
        }
    meta = {
        "format": SCENE_FORMAT,
        "camera_frame": observation.camera_frame,
        "base_frame": observation.base_frame,
        "depth_scale": None if observation.depth_scale is None else float(observation.depth_scale),
        "depth_source": observation.depth_source,
        "ground_truth": gt_meta,
        "metadata": dict(metadata or {}),
    }
    try:
        meta_text = json.dumps(meta, allow_nan=False, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise InputError(describe("metadata", "JSON-serialisable values (str, number, bool, None, list, dict)",
                                  f"an error ({exc})", "Convert numpy values with .tolist() or float().")) from exc
    members["meta_json"] = np.frombuffer(meta_text.encode("utf-8"), dtype=np.uint8)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("wb") as handle:
        # mypy matches **members against numpy's keyword `allow_pickle: bool` too; every member is an array.
        np.savez_compressed(handle, **cast("dict[str, Any]", members))
    logger.debug("wrote scene %s (%dx%d, ground truth: %s)", p, observation.width, observation.height,
                 ground_truth is not None)
    return p


#: Default largest image a scene file may hold, in pixels (4096 x 4096): a 16-megapixel frame is already
#: larger than any RGB-D camera's depth image; a bigger one is almost surely a mistake or a hostile file.
MAX_PIXELS = 4096 * 4096

#: Largest meta_json member in bytes.
_MAX_META_BYTES = 4 * 1024 * 1024

#: Element kinds a scene array may have: bool, unsigned and signed integers, real floats.
_ARRAY_KINDS = "buif"

#: The members that hold one small matrix, and the most values read for one.
_MATRICES = {"K": "3 x 3", "T_base_from_cam": "4 x 4"}
_MATRIX_VALUES = 64

#: Largest decompressed size of an image-sized member per pixel of max_pixels: a float64 depth or int64 mask.
_BYTES_PER_PIXEL = 8

#: What reading a hostile archive can raise: zlib.error for corrupt deflate data, lzma.LZMAError for a corrupt LZMA
#: member, RuntimeError for an encrypted one (NotImplementedError, a subclass, for an unsupported compression).
_READ_ERRORS = (ValueError, OSError, EOFError, zipfile.BadZipFile, OverflowError, MemoryError, RecursionError,
                KeyError, TypeError, zlib.error, lzma.LZMAError, RuntimeError)


def _member_header(archive: Any, name: str, path: Path) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of an .npz member from its .npy header, without reading its data."""
    try:
        with archive.zip.open(f"{name}.npy") as handle:
            version = np.lib.format.read_magic(handle)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
    except _READ_ERRORS as exc:
        raise FileFormatError(describe(f"member '{name}' of scene file '{path}'", "a readable .npy header",
                                       f"an error ({exc})", "The file may be truncated or hostile; write it "
                                       "again with tograsp.io.save_scene.")) from exc
    return tuple(int(n) for n in shape), np.dtype(dtype)


def _check_member_size(archive: Any, name: str, path: Path, max_pixels: int) -> None:
    """Refuse a member whose dtype is not numeric or whose decompressed size exceeds the image limit."""
    shape, dtype = _member_header(archive, name, path)
    if name == "meta_json":
        if dtype != np.uint8 or len(shape) != 1 or shape[0] > _MAX_META_BYTES:
            raise FileFormatError(describe(f"meta_json in '{path}'", f"1-D uint8 JSON of at most {_MAX_META_BYTES} "
                                           "bytes", f"dtype {dtype}, shape {shape}"))
        return
    if dtype.kind not in _ARRAY_KINDS or dtype.itemsize > 8:
        raise FileFormatError(describe(f"member '{name}' of scene file '{path}'", "a bool, integer or real float "
                                       "array", f"dtype {dtype}", "Complex, object and string arrays are refused."))
    if len(shape) > 4:
        raise FileFormatError(describe(f"member '{name}' of scene file '{path}'", "at most 4 dimensions", shape))
    elements = int(np.prod(shape, dtype=object)) if shape else 1
    limit = max_pixels * 16  # (H, W, 3) images and (M, 4, 4) poses fit well inside 16 values per pixel
    if elements > limit:
        raise FileFormatError(describe(f"member '{name}' of scene file '{path}'",
                                       f"at most {max_pixels} pixels (max_pixels)", f"shape {shape}",
                                       "Downsample the frame, or pass a larger max_pixels to load_scene."))
    if name in _MATRICES and elements > _MATRIX_VALUES:
        raise FileFormatError(describe(f"member '{name}' of scene file '{path}'",
                                       f"a small matrix ({_MATRICES[name]}), at most {_MATRIX_VALUES} values",
                                       f"shape {shape}", "Write scene files with tograsp.io.save_scene."))
    nbytes = elements * dtype.itemsize
    if nbytes > max_pixels * _BYTES_PER_PIXEL:
        # a few kB of deflate can inflate to gigabytes: refused from the header, before anything is inflated
        raise FileFormatError(describe(f"member '{name}' of scene file '{path}'",
                                       f"at most {max_pixels * _BYTES_PER_PIXEL} bytes decompressed "
                                       f"({_BYTES_PER_PIXEL} per pixel of max_pixels)",
                                       f"shape {shape} of {dtype} ({nbytes} bytes)",
                                       "Downsample the frame, or pass a larger max_pixels to load_scene."))


def _member(archive: Any, name: str, path: Path, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    if name not in archive.files:
        raise FileFormatError(describe(f"scene file '{path}'", f"a member '{name}'",
                                       f"members {sorted(archive.files)}",
                                       f"Write scene files with tograsp.io.save_scene ({_LAYOUT})."))
    _check_member_size(archive, name, path, max_pixels)
    try:
        return archive[name]
    except _READ_ERRORS as exc:
        raise FileFormatError(describe(f"member '{name}' of scene file '{path}'", "a readable numeric array",
                                       f"an error ({exc})", "The file may be truncated; write it again.")) from exc


def _read_meta(archive: Any, path: Path) -> dict[str, Any]:
    raw = _member(archive, "meta_json", path)
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise FileFormatError(describe(f"meta_json in '{path}'", "a 1-D uint8 array of UTF-8 JSON",
                                       f"dtype {raw.dtype}, shape {raw.shape}"))
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError, ValueError) as exc:
        raise FileFormatError(describe(f"meta_json in '{path}'", "UTF-8 JSON", f"an error ({exc})")) from exc
    if not isinstance(meta, dict):
        raise FileFormatError(describe(f"meta_json in '{path}'", "a JSON object", type(meta).__name__))
    if meta.get("format") != SCENE_FORMAT:
        raise FileFormatError(describe(f"scene file '{path}'", f"format version '{SCENE_FORMAT}'",
                                       repr(meta.get("format")),
                                       "This file was written by another program or a newer tograsp; "
                                       "upgrade tograsp or convert the file."))
    return meta


def load_scene(path: PathLike, *, max_pixels: int = MAX_PIXELS) -> SceneFile:
    """Read a scene file written by :func:`save_scene`.

    Every member's header is checked before its data is read: numeric dtypes only, ``K``
    and ``T_base_from_cam`` small matrices, and no array larger than ``max_pixels``
    images' worth (8 bytes per pixel decompressed), so a small hostile file cannot
    decompress into gigabytes.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.npz`` scene file (loaded without pickle).
    max_pixels : int
        Largest image (H x W) accepted; default :data:`MAX_PIXELS`.

    Returns
    -------
    SceneFile
        Observation, ground truth (or None) and user metadata.

    Raises
    ------
    FileFormatError
        If the file is missing, not an ``.npz`` archive, truncated, of another
        format version, lacks a member (named in the message) or holds invalid
        arrays.
    """
    p = existing_file(path, "scene file", _LAYOUT)
    try:
        archive = np.load(p, allow_pickle=False)
    except _READ_ERRORS as exc:
        raise FileFormatError(describe(f"scene file '{p}'", _LAYOUT, f"an unreadable file ({exc})",
                                       "The file may be truncated or not a scene file.")) from exc
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise FileFormatError(describe(f"scene file '{p}'", _LAYOUT, "a single .npy array"))
    with archive:
        meta = _read_meta(archive, p)
        arrays = {name: _member(archive, name, p, max_pixels) for name in _REQUIRED if name != "meta_json"}
        height, width = (arrays["rgb"].shape[:2] if arrays["rgb"].ndim >= 2 else (0, 0))
        if height * width > max_pixels:
            raise FileFormatError(describe(f"scene file '{p}'", f"an image of at most {max_pixels} pixels",
                                           f"{width} x {height}", "Downsample it, or raise max_pixels."))
        gt_meta = meta.get("ground_truth")
        gt_arrays: dict[str, np.ndarray] = {}
        if gt_meta is not None:
            if not isinstance(gt_meta, dict):
                raise FileFormatError(describe(f"meta_json ground_truth in '{p}'", "an object or null",
                                               type(gt_meta).__name__))
            names = ["gt_instance_mask", "gt_object_ids", "gt_object_poses_base"]
            if gt_meta.get("has_part_mask"):
                names.append("gt_part_mask")
            gt_arrays = {name: _member(archive, name, p, max_pixels) for name in names}
    depth_scale = meta.get("depth_scale")
    if depth_scale is not None and (isinstance(depth_scale, bool) or not isinstance(depth_scale, (int, float))):
        raise FileFormatError(describe(f"meta_json depth_scale in '{p}'", "a number or null", repr(depth_scale)))
    user_metadata = meta.get("metadata") or {}
    if not isinstance(user_metadata, dict):
        raise FileFormatError(describe(f"meta_json metadata in '{p}'", "an object", type(user_metadata).__name__))
    try:
        observation = Observation(
            rgb=arrays["rgb"], depth_m=arrays["depth_m"], K=arrays["K"],
            T_base_from_cam=arrays["T_base_from_cam"],
            camera_frame=str(meta.get("camera_frame", "camera_optical_frame")),
            base_frame=str(meta.get("base_frame", "base_link")),
            depth_scale=None if depth_scale is None else float(depth_scale),
            depth_source=None if meta.get("depth_source") is None else str(meta["depth_source"]),
        )
        ground_truth = None
        if gt_meta is not None:
            ids = gt_arrays["gt_object_ids"]
            poses = gt_arrays["gt_object_poses_base"]
            if ids.ndim != 1 or poses.shape != (len(ids), 4, 4):
                raise FileFormatError(describe(f"gt_object_ids / gt_object_poses_base in '{p}'",
                                               "shapes (M,) and (M, 4, 4)", f"{ids.shape} and {poses.shape}"))
            ground_truth = SceneGroundTruth(
                instance_mask=gt_arrays["gt_instance_mask"],
                part_mask=gt_arrays.get("gt_part_mask"),
                object_names=_names_from_json(gt_meta.get("object_names", {}), "object_names", p),
                part_names=_names_from_json(gt_meta.get("part_names", {}), "part_names", p),
                part_roles=_names_from_json(gt_meta.get("part_roles", {}), "part_roles", p),
                object_poses_base={int(i): pose for i, pose in zip(ids, poses, strict=True)},
            )
            image_shape = (observation.height, observation.width)
            if ground_truth.instance_mask.shape != image_shape:
                raise FileFormatError(describe(f"gt_instance_mask in '{p}'", f"the image size {image_shape}",
                                               f"shape {ground_truth.instance_mask.shape}"))
    except FileFormatError:
        raise
    except InputError as exc:
        raise in_file(p, exc) from exc
    logger.debug("read scene %s (ground truth: %s)", p, ground_truth is not None)
    return SceneFile(observation, ground_truth, dict(user_metadata))
