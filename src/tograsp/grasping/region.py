"""Task-region filter: keep grasps whose centre lies in the task region (Hi-RAGrasp 2.8, S1 III-A).

Three tests of "inside", chosen by :attr:`RegionFilterConfig.mode`:

* ``"mask"``: the grasp's fingertip centre projects into the region mask (after a
  small dilation);
* ``"slice_bounds"``: the centre lies inside the axis-aligned bounds, in the camera
  frame, of the region's 3D point slice (Hi-RAGrasp), grown by a margin and extended
  away from the camera by ``depth_extension_m`` (a single view sees only the front of
  the region, while a grasp centre sits inside it);
* ``"near_points"``: the centre lies within ``near_distance_m`` of one of the region's
  3D points. A side grasp's centre sits on the axis of a round body, a body radius
  behind the visible surface; seen from above at an angle it projects onto the surface
  higher up (about 4 cm on a travel mug), out of a lower-body region, although it is at
  the region's height: this test is free of that bias and of the loose corners of
  bounds around a slanted part.

If fewer than ``min_survivors`` grasps pass, the configured policy is applied and
recorded (``"dilate"`` the mask step by step, ``"widen_to_object"``, or ``"keep"``
the few), never silently. A widening policy never widens onto a part the task keeps
free: with an ``avoid_mask``, a grasp that only the widened region admits is dropped when
its centre lies within ``near_distance_m`` of an avoided part's points, and the result
says how many were dropped.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_dilation

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.geometry import depth_to_points, project_points
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import Box, GripperGeometry
from tograsp.core.observation import Observation

__all__ = ["RegionFilterConfig", "RegionFilterResult", "filter_by_region", "hand_above", "hand_clearance"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RegionFilterConfig:
    """Settings of the task-region filter.

    Attributes
    ----------
    mode : {"mask", "slice_bounds", "near_points"}
        How "inside the region" is tested (see the module docstring).
    dilation_px : int
        Dilation of the region mask in pixels before the test (mask mode).
    slice_margin_m : float
        Margin added to the slice bounds on every side (slice_bounds mode).
    depth_extension_m : float
        How far the slice bounds extend away from the camera (slice_bounds mode).
    near_distance_m : float
        Largest distance from the centre to a region point (near_points mode); about the
        radius of the bodies to be grasped from the side. The dilate policy grows it
        with the mask (one pixel's footprint at the region's median depth per pixel).
    min_survivors : int
        Fewest grasps that must pass before the policy applies.
    policy : {"dilate", "widen_to_object", "keep"}
        What to do when too few pass: grow the mask by ``dilation_step_px`` up to
        ``max_dilation_px``; fall back to the object mask; or keep the survivors.
    dilation_step_px, max_dilation_px : int
        Steps and limit of the ``"dilate"`` policy.
    avoid_clearance_m : float
        A grasp whose hand (both fingers, open to the full stroke as on the approach and closed
        to the grasp width, and the palm, at the grasp pose) comes nearer than this to a seen
        point of a part the task keeps free is dropped (:func:`hand_clearance`; the pipeline
        applies it after the region test); 0 turns it off. 1 cm, chosen on the own tune split
        (``tograsp bench objects --set own --split tune``: 146/180 task-valid at 0, 1 and 2 cm)
        and the robosuite development set (the can handed over with its top clear: 12/20 at 0
        and 1 cm, 5/20 at 2 cm): the parts to keep free are the part candidates' cue bands (a
        "top" band), wider than the parts themselves, so 2 cm from them is more than the S1
        protocol's 2 cm from the part. Measured again with round bodies completed (the proposer's
        ``complete_round_bodies``): tune 151/180 at 1, 1.5 and 2 cm; robosuite 126/160 at 1 cm,
        116/160 at 2 cm (the can 20/20 -> 10/20); 1 cm kept.
    avoid_part_clearance_m : float
        The same for part candidates that are the part itself, not a height band of a body (a
        handle, a spout, a tool's blade or head; the pipeline tells them apart by the
        candidates' cue labels, :data:`~tograsp.perception.parts.BAND_CUES`): the S1 protocol's
        2 cm from the part plus 5 mm for its side the camera does not see (the seen points are
        the part's near face; a cup's or mug's handle is 5-16 mm thick). Chosen on the own tune
        split: 2 / 2.5 / 3 cm -> 154 / 155 / 155 of 180 task-valid (hanging an espresso cup
        whose hand came 19-20 mm from the handle at 2 cm: one held clear of it, one declined);
        robosuite 126/160 at 2 and 2.5 cm. 0 turns it off.
    """

    mode: Literal["mask", "slice_bounds", "near_points"] = "near_points"
    dilation_px: int = 3
    slice_margin_m: float = 0.005
    depth_extension_m: float = 0.05
    near_distance_m: float = 0.04
    min_survivors: int = 1
    policy: Literal["dilate", "widen_to_object", "keep"] = "dilate"
    dilation_step_px: int = 4
    max_dilation_px: int = 24
    avoid_clearance_m: float = 0.01
    avoid_part_clearance_m: float = 0.025

    def __post_init__(self) -> None:
        def refuse(name: str, expected: str) -> ConfigError:
            return ConfigError(describe(f"RegionFilterConfig.{name}", expected, repr(getattr(self, name)),
                                        f"The default is {getattr(RegionFilterConfig, name)!r}."))

        if self.mode not in ("mask", "slice_bounds", "near_points"):
            raise refuse("mode", "one of 'mask', 'slice_bounds', 'near_points'")
        if self.policy not in ("dilate", "widen_to_object", "keep"):
            raise refuse("policy", "one of 'dilate', 'widen_to_object', 'keep'")
        for name, low, high in (("dilation_px", 0, 10_000), ("min_survivors", 0, 1_000_000),
                                ("dilation_step_px", 1, 10_000), ("max_dilation_px", 0, 10_000)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
                raise refuse(name, f"an integer in [{low}, {high}]")
        for name in ("slice_margin_m", "depth_extension_m", "near_distance_m", "avoid_clearance_m",
                     "avoid_part_clearance_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not 0 <= value <= 1.0:
                raise refuse(name, "a distance in [0, 1] metres")  # NaN fails the comparison too


@dataclass(frozen=True, eq=False)
class RegionFilterResult:
    """What the filter kept and why.

    Attributes
    ----------
    grasps : GraspSet
        The surviving grasps, in the input's order.
    kept_indices : numpy.ndarray of int64
        Their indices in the input set.
    mode : str
        The test used.
    dilation_px : int
        The dilation finally used (mask mode).
    policy_applied : str or None
        The policy that ran because too few survived, if any.
    note : str
        One sentence for the decision record.
    excluded_by_avoid : int
        Grasps the widening policy would have added that lie within ``near_distance_m`` of a
        part to keep free (not kept).
    """

    grasps: GraspSet
    kept_indices: NDArray[np.int64]
    mode: str
    dilation_px: int
    policy_applied: str | None
    note: str
    excluded_by_avoid: int = 0


def _inside_mask(grasps: GraspSet, mask: NDArray[np.bool_], K: NDArray[np.float64], dilation: int) -> NDArray[np.bool_]:
    grown = binary_dilation(mask, iterations=dilation) if dilation > 0 else mask
    uv, in_front = project_points(grasps.centers, K)
    u = np.rint(np.nan_to_num(uv[:, 0], nan=-1)).astype(np.int64)
    v = np.rint(np.nan_to_num(uv[:, 1], nan=-1)).astype(np.int64)
    h, w = mask.shape
    inside = in_front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    result = np.zeros(len(grasps), bool)
    result[inside] = grown[v[inside], u[inside]]
    return result


def _inside_bounds(grasps: GraspSet, observation: Observation, mask: NDArray[np.bool_],
                   config: RegionFilterConfig) -> NDArray[np.bool_]:
    points = depth_to_points(observation.depth_m, observation.K, mask)
    if len(points) == 0:
        return np.zeros(len(grasps), bool)
    lo = points.min(axis=0) - config.slice_margin_m
    hi = points.max(axis=0) + config.slice_margin_m
    hi[2] += config.depth_extension_m
    c = grasps.centers
    return np.all((c >= lo) & (c <= hi), axis=1)


def _near_points(grasps: GraspSet, observation: Observation, mask: NDArray[np.bool_], distance_m: float
                 ) -> NDArray[np.bool_]:
    from scipy.spatial import cKDTree

    points = depth_to_points(observation.depth_m, observation.K, mask)
    if len(points) == 0 or len(grasps) == 0:
        return np.zeros(len(grasps), bool)
    nearest, _ = cKDTree(points).query(grasps.centers, distance_upper_bound=distance_m)
    return np.isfinite(nearest)


def filter_by_region(
    grasps: GraspSet,
    observation: Observation,
    region_mask: NDArray[np.bool_],
    object_mask: NDArray[np.bool_] | None = None,
    config: RegionFilterConfig | None = None,
    avoid_mask: NDArray[np.bool_] | None = None,
) -> RegionFilterResult:
    """Keep the grasps whose fingertip centre lies in the task region.

    Parameters
    ----------
    grasps : GraspSet
        Grasps in the observation's camera frame.
    observation : Observation
        The frame the region was segmented in.
    region_mask : numpy.ndarray of bool, shape (H, W)
        The task region (the part to grasp).
    object_mask : numpy.ndarray of bool, shape (H, W), optional
        The whole object, for the ``"widen_to_object"`` policy.
    config : RegionFilterConfig, optional
    avoid_mask : numpy.ndarray of bool, shape (H, W), optional
        The parts the task keeps free: a widening policy never keeps a grasp whose centre
        lies within ``near_distance_m`` of their points (grasps the unwidened test keeps are
        left as they are).

    Returns
    -------
    RegionFilterResult

    Raises
    ------
    InputError
        If the grasps are not in the camera frame, a mask has the wrong shape, or
        the ``"widen_to_object"`` policy has no object mask.
    """
    cfg = config or RegionFilterConfig()
    if grasps.frame != observation.camera_frame:
        raise InputError(describe("grasps.frame", f"the camera frame {observation.camera_frame!r}",
                                  repr(grasps.frame), "Filter before transforming grasps to the base frame."))
    region = observation.check_mask(region_mask, "region_mask")
    obj = None if object_mask is None else observation.check_mask(object_mask, "object_mask")
    avoid = None if avoid_mask is None else observation.check_mask(avoid_mask, "avoid_mask")
    if cfg.policy == "widen_to_object" and obj is None:
        raise InputError(describe("object_mask", "a mask for the 'widen_to_object' policy", None,
                                  "Pass the object mask, or choose policy 'dilate' or 'keep'."))

    region_depth = observation.depth_m[region & observation.valid_depth]
    metres_per_px = float(np.median(region_depth)) / float(observation.K[0, 0]) if len(region_depth) else 0.0

    def test(mask: NDArray[np.bool_], dilation: int) -> NDArray[np.bool_]:
        if cfg.mode == "mask":
            return _inside_mask(grasps, mask, observation.K, dilation)
        if cfg.mode == "near_points":
            grow = max(dilation - cfg.dilation_px, 0) * metres_per_px
            return _near_points(grasps, observation, mask, cfg.near_distance_m + grow)
        return _inside_bounds(grasps, observation, mask, cfg)

    dilation = cfg.dilation_px
    keep = test(region, dilation)
    first = keep
    near_avoid = (_near_points(grasps, observation, avoid, cfg.near_distance_m) if avoid is not None and avoid.any()
                  else np.zeros(len(grasps), bool))

    def widened(admitted: NDArray[np.bool_]) -> NDArray[np.bool_]:
        return first | (admitted & ~near_avoid)  # never widened onto a part to keep free

    policy_applied = None
    excluded = np.zeros(len(grasps), bool)
    note = f"{int(keep.sum())} of {len(grasps)} grasps lie in the task region ({cfg.mode}, dilation {dilation} px)"
    if keep.sum() < cfg.min_survivors and len(grasps) > 0:
        policy_applied = cfg.policy
        if cfg.policy == "dilate":
            while keep.sum() < cfg.min_survivors and dilation < cfg.max_dilation_px:
                dilation = min(dilation + cfg.dilation_step_px, cfg.max_dilation_px)
                admitted = test(binary_dilation(region, iterations=dilation) if cfg.mode == "slice_bounds"
                                else region, dilation)
                keep, excluded = widened(admitted), admitted & ~first & near_avoid
            note += f"; fewer than {cfg.min_survivors}, dilated to {dilation} px: {int(keep.sum())} kept"
        elif cfg.policy == "widen_to_object":
            assert obj is not None  # checked on entry: this policy raises without an object mask
            admitted = test(obj, cfg.dilation_px)
            keep, excluded = widened(admitted), admitted & ~first & near_avoid
            note += f"; fewer than {cfg.min_survivors}, widened to the object: {int(keep.sum())} kept"
        else:
            note += f"; fewer than {cfg.min_survivors}, kept as they are"
        if excluded.any():
            note += (f"; {int(excluded.sum())} more the widened region admits lie within "
                     f"{cfg.near_distance_m * 100:.0f} cm of a part to keep free: not kept")
        logger.info("task-region filter: %s", note)  # recorded as the filter stage's fallback
    kept = np.flatnonzero(keep).astype(np.int64)
    return RegionFilterResult(grasps.subset(kept), kept, cfg.mode, dilation, policy_applied, note,
                              int(excluded.sum()))


def _box_samples(center, half, spacing: float) -> NDArray[np.float64]:
    """Points filling an axis-aligned box (hand frame) on a grid no coarser than ``spacing``."""
    axes = [np.linspace(c - h, c + h, max(2, int(np.ceil(2 * h / spacing)) + 1)) for c, h in zip(center, half,
                                                                                                 strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _arriving_hand(gripper: GripperGeometry, width: float) -> tuple[Box, ...]:
    """The hand as it arrives and closes: both fingers open to the full stroke and at ``width``, and the palm."""
    return (*gripper.boxes(gripper.max_width_m)[:2], *gripper.boxes(float(np.clip(width, 0.0, gripper.max_width_m))))


def hand_clearance(grasps: GraspSet, observation: Observation, avoid_mask: NDArray[np.bool_],
                   gripper: GripperGeometry, spacing_m: float = 0.004) -> NDArray[np.float64]:
    """Least distance from each grasp's hand to the seen points of the parts to keep free, metres.

    The hand is the two fingers open to the full stroke (as they arrive) and closed to the
    grasp's width, and the palm, at the grasp pose, sampled every ``spacing_m``. One view sees
    the front of a part only, so a hand behind it may measure farther than it is.

    Parameters
    ----------
    grasps : GraspSet
        Grasps in the observation's camera frame.
    observation : Observation
    avoid_mask : numpy.ndarray of bool, shape (H, W)
        The parts to keep free.
    gripper : GripperGeometry
    spacing_m : float

    Returns
    -------
    numpy.ndarray of float, shape (N,)
        ``inf`` for every grasp when the mask has no valid depth.

    Raises
    ------
    InputError
        If the grasps are not in the camera frame or the mask has the wrong shape.
    """
    from scipy.spatial import cKDTree

    if grasps.frame != observation.camera_frame:
        raise InputError(describe("grasps.frame", f"the camera frame {observation.camera_frame!r}",
                                  repr(grasps.frame), "Measure before transforming grasps to the base frame."))
    avoid = observation.check_mask(avoid_mask, "avoid_mask")
    points = depth_to_points(observation.depth_m, observation.K, avoid)
    result = np.full(len(grasps), np.inf)
    if len(points) == 0 or len(grasps) == 0:
        return result
    tree = cKDTree(points)
    for i, (pose, width) in enumerate(zip(grasps.poses, grasps.widths_m, strict=True)):
        boxes = _arriving_hand(gripper, width)
        local = np.concatenate([_box_samples(b.center, b.half_extents, spacing_m) for b in boxes])
        distance, _ = tree.query(local @ pose[:3, :3].T + pose[:3, 3])
        result[i] = float(distance.min())
    return result


def hand_above(grasps: GraspSet, points: NDArray[np.float64], gripper: GripperGeometry,
               up: NDArray[np.float64] | None = None, max_points: int = 400) -> NDArray[np.bool_]:
    """Whether each grasp's hand lies above some of ``points``: a ray from a point straight up meets it.

    The hand is the two fingers open to the full stroke (as they arrive) and closed to the
    grasp's width, and the palm, at the grasp pose (the pre-grasp and the lift move it along
    the approach and up, over much the same ground). A part under the hand is covered from
    above: whatever leaves it (the pour from a spout, steam) meets the hand.

    Parameters
    ----------
    grasps : GraspSet
        Grasps in the frame of ``points`` (the base frame: z up, unless ``up`` says otherwise).
    points : numpy.ndarray, shape (P, 3)
        Seen points of a part, metres.
    gripper : GripperGeometry
    up : numpy.ndarray, shape (3,), optional
        The upward direction in that frame (default +z).
    max_points : int
        At most this many points are tested (evenly spaced in their order).

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
        False for every grasp when there are no points.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    result = np.zeros(len(grasps), bool)
    if len(pts) == 0 or len(grasps) == 0:
        return result
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(np.int64)]
    direction = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, np.float64) / np.linalg.norm(up)
    for i, (pose, width) in enumerate(zip(grasps.poses, grasps.widths_m, strict=True)):
        R, t = pose[:3, :3], pose[:3, 3]
        local_dir = R.T @ direction
        for box in _arriving_hand(gripper, width):
            half = np.asarray(box.half_extents)
            origin = (pts - (R @ np.asarray(box.center) + t)) @ R  # the points in the box's axes
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (-half - origin) / local_dir
                t2 = (half - origin) / local_dir
            parallel = np.abs(local_dir) < 1e-12
            low = np.where(parallel, np.where(np.abs(origin) <= half, -np.inf, np.inf), np.minimum(t1, t2))
            high = np.where(parallel, np.where(np.abs(origin) <= half, np.inf, -np.inf), np.maximum(t1, t2))
            enter, leave = low.max(axis=1), high.min(axis=1)
            if np.any(leave >= np.maximum(enter, 0.0)):
                result[i] = True
                break
    return result
