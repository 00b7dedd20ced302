"""The offline default grasp proposer: antipodal and local-frame candidates with a collision check.

No learned weights. From an :class:`~tograsp.core.observation.Observation` (and
optionally a task-region mask) it:

1. back-projects valid depth and averages it in voxels;
2. fits the table plane (RANSAC) and keeps it as an analytic obstacle;
3. clusters the points above the table (objects) and estimates normals facing the camera;
   a cluster whose horizontal sections are circles about one vertical axis (a cup, a can,
   a kettle's body) gets its hidden back completed (:mod:`tograsp.grasping.completion`),
   and a cluster touching that completed back (a handle whose join is hidden) joins it;
4. samples seeds by farthest-point sampling (inside the region in mask-guided mode);
5. builds candidate hand frames per seed: approach along the inward normal, tilted about
   the surface's major axis, plus a straight top-down approach (and, on a completed round
   body, straight towards its axis, level and pitched down), each at several closing
   angles and insertion depths; the jaws centre on the object slice between them
   (local-frame candidates, so a single-view surface whose back is hidden still gets
   grasps);
6. rejects candidates whose fingers or palm, swept along the approach corridor, hit any
   scene point, that squeeze another object, that need more than the stroke, or whose hand
   would go below the table plane;
7. scores the rest in [0, 1] from contact antipodality, contact support, table
   clearance, width margin, distance to the object's centroid and enclosure (how much of
   the object's visible depth lies between the pads);
8. removes duplicates by NMS (3 cm, 30 deg, the 180-degree flip about the approach is the
   same grasp).

Mask-guided mode (the structured-critic paper): seeds only inside the region mask,
collisions against the whole scene. Deterministic for a given ``seed``.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from dataclasses import dataclass, field, fields, replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import GRIPPER_PRESETS, GripperGeometry, gripper_preset
from tograsp.core.observation import Observation
from tograsp.core.pointcloud import (
    Plane,
    estimate_normals,
    euclidean_clusters,
    farthest_point_sampling,
    fit_plane_ransac,
    voxel_downsample,
)
from tograsp.grasping.completion import RoundBody, RoundBodyConfig, completion_points, fit_round_bodies
from tograsp.grasping.nms import grasp_nms

__all__ = ["AntipodalConfig", "ProposalResult", "AntipodalProposer", "propose_antipodal"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class AntipodalConfig:
    """Settings of the antipodal proposer. Distances in metres, angles in degrees.

    Attributes
    ----------
    gripper : str
        Gripper preset name (see :data:`tograsp.core.gripper.GRIPPER_PRESETS`).
    voxel_size_m : float
        Edge of the voxels the cloud is averaged in.
    max_range_m : float
        Points farther from the camera are ignored.
    table_distance_m : float
        RANSAC inlier distance of the table plane, and the most a point may stand above the
        plane and still be table.
    table_noise_sigmas : float
        A point is an object point when it stands higher above the table than this many
        robust standard deviations of the table's own inlier heights (measured per frame:
        1.4826 times their median absolute deviation), however low that is
        (``min_object_height_m``) and at most ``table_distance_m``. A tool lying flat (a
        comb 3-14 mm thick, a spoon's 3-5 mm handle) stands lower than a fixed noise margin;
        on a clean table the measured spread lets it be seen. 0: ``table_distance_m`` alone.
    min_object_height_m : float
        The lowest height above the table plane an object point may have, whatever the noise.
    flat_region_fraction : float
        A region whose median height is below the noise threshold (an object lying flat, found
        by its colour) has its voxels taken as object from this fraction of that median (at
        least ``min_object_height_m / 2``; the noise threshold at most); 0 turns it off. Half:
        a stated choice, midway between the table (0) and the object's top, not fitted.
    table_ransac_iterations : int
        RANSAC hypotheses for the table plane.
    normal_neighbours : int
        Neighbours used for each point's PCA normal.
    cluster_tolerance_m : float
        Points closer than this belong to the same object cluster.
    min_cluster_points : int
        Smaller clusters are treated as noise (still obstacles, never seeds).
    num_seeds : int
        Seeds per batch, in farthest-point order.
    min_candidates : int
        Another batch of seeds is evaluated while fewer valid candidates (before NMS)
        than this were found, so thin parts of big objects (a kettle's spout) still get
        seeds without slowing easy scenes.
    max_seeds : int
        Most seeds evaluated in all batches.
    tilt_angles_deg : tuple of float
        Tilts of the approach away from the inward normal, about the surface's major axis.
    closing_angles_deg : tuple of float
        Rotations of the closing axis about the approach (0 = across the major axis).
    top_down : bool
        Also try a straight top-down approach (against the table normal) at every seed.
    insertion_depths_m : tuple of float
        How far the fingertips go past the first surface point.
    table_limited_depth : bool
        Also try, per hand frame, the deepest insertion the table allows (fingertips just
        above the table clearance): thin objects lying flat need the pads below their
        widest section.
    jaw_margin_m : float
        Free space left between each jaw and the object slice before closing.
    min_jaw_margin_m : float
        A slice too wide for ``jaw_margin_m`` on each side within the stroke may still be taken
        with the hand fully open, when that leaves at least this much free space per jaw (a
        travel mug 7.5 cm across in the 8 cm stroke: 2.5 mm a side). Such grasps are recorded
        at the full stroke. A stated design choice: about twice the depth noise of a body's
        fitted diameter; equal to ``jaw_margin_m`` turns it off.
    fingertip_margin_m : float
        Free space required beyond each fingertip along the approach (a finger may not
        rest its tip on a surface that continues under it).
    collision_margin_m : float
        Fingers and palm (its sides and the face the fingers stand on) are inflated by this
        much in the point collision check (the cloud is sampled every ``voxel_size_m``, so a
        box can slip between points).
    approach_corridor_m : float
        Length of the straight approach (pre-grasp retreat) swept by fingers and palm.
    table_clearance_m : float
        The closed hand and its approach must stay this far above the table plane.
    table_tip_margin_m : float
        The deepest insertion the table allows (``table_limited_depth``) leaves the lowest point
        of the open hand this much above ``table_clearance_m``. Both were chosen on the tune split
        of the generated objects (``tograsp bench objects --set own --split tune``, 20 trials per
        task, with ``flat_region_fraction`` 0.5 and the critic's ``min_height_m`` at their sum):
        1.5 + 1 mm (tips 2.5 mm up) gave 127 of 180 task-valid trials, 0.5 + 0.5 mm (1 mm) 146,
        0.3 + 0.1 mm (0.4 mm) 148; the 1 mm pair was kept, within two trials of the best with
        more room for error (cutlery 2-5 mm thick and combs are held only with the tips this low;
        earlier, 3 mm clearance gave 107 and 1.5 mm 117). On a robot this assumes the table plane
        is known to a fraction of a millimetre (the plane fitted to ~10^5 depth points is, for a
        camera without depth bias) and an arm repeatable to 0.1 mm (the Franka's datasheet), or a
        compliant descent that tolerates a light touch; raise both for a table known less well.
    flat_tip_height_m : float
        For a region lying flat (its median height below the noise threshold: stamped cutlery, a
        thin comb), the deepest insertion leaves the fingertips this far above the table instead of
        ``table_clearance_m + table_tip_margin_m`` (the closed hand then keeps
        ``min(table_clearance_m, flat_tip_height_m)``); at or above their sum it changes nothing.
        A pad squeezes a flat part only over the height between the tips and the part's top: on
        tune-split steel handles 3.8-4.9 mm thick (scoop 0 and 2, poke 0 and 2, cut 3 and 4),
        re-executing the same grasp at other heights held 2 of 6 with 0.8 mm of pad on the handle,
        4 with 1 mm and 5 with 1.5 mm, so a 2-3 mm handle (the thinnest stamped cutlery) needs the
        tips within about a millimetre of the table. Chosen on the tune split (scoop, cut, poke,
        comb, brush_oil, 20 trials each, the critic's ``min_height_m`` equal): 1 mm (off) 91 of 100,
        0.5 mm 93, 0.3 mm 93; 0.5 mm kept, tied with the lowest and further from the table.
    max_view_angle_deg : float
        Largest angle between the approach and the camera's viewing ray at the seed
        (larger means approaching from the unseen back of the object).
    occlusion_tolerance_m : float
        Space behind an observed surface is taken as occupied: a finger or palm sample
        point that lies more than this behind the depth image at its pixel is a collision
        (single-view free-space check; the hidden inside of an object is not sensed), unless the
        surface hiding it is a completed round body and the sample lies outside that body.
    complete_round_bodies : bool
        Complete the hidden back of clusters that are bodies of revolution standing on the
        table (:mod:`tograsp.grasping.completion`): their unseen arc is added as points for the
        width, collision and contact checks, so a side grasp may close across the body from any
        direction, not only facing the camera (a cup held on the side away from its handle).
    round_body : RoundBodyConfig
        The tests that decide what is round (scale-free; see :class:`RoundBodyConfig`).
    round_body_pitches_deg : tuple of float
        A seed on a completed round body also gets approaches straight towards the body's axis,
        pitched down from horizontal by each of these angles: 0 (a side grasp) and 20 degrees,
        which lifts the palm (``finger_length_m`` and more behind the tips) about 2.7 cm for the
        Franka, so a short cup can be held low without the palm reaching the table.
    min_support_points : int
        Fewest object points between the jaws.
    friction_coefficient : float
        Coulomb friction of finger pads on objects; the friction cone's half-angle is
        ``atan(friction_coefficient)``.
    visible_contact_slack_deg : float
        A contact whose normal (seen, or estimated from the held slice's contour when the
        side is hidden) lies more than this outside the friction cone rejects the grasp.
    max_contact_offset : float
        A jaw whose contact centre lies farther from the middle of its pad than this
        fraction of half the pad width rejects the grasp (edge-of-pad contact).
    local_radius_m : float
        Neighbourhood radius of the local surface frame at a seed.
    nms_distance_m, nms_angle_deg : float
        Duplicate thresholds of the NMS.
    max_grasps : int
        Most grasps returned (best first).
    score_weights : tuple of float
        Weights of (antipodality, support, table clearance, width margin, centroid distance,
        enclosure). Enclosure is the fraction of the object's visible extent along the
        approach, inside the jaws' window, that lies between the pads: fingertips that stop
        above a handle's widest section squeeze it out.
    seed : int
        Seed of the random generator (RANSAC, first farthest point).
    max_voxels : int
        Most voxels the proposer works on: a larger cloud (a high-resolution or wide view) is
        averaged again in voxels twice as large until it fits, and the stats say so
        (``downsampled``). 200 000 voxels of 5 mm cover 5 m^2 of surface.
    time_budget_s : float
        Most wall-clock seconds the seed evaluation may take (0: no budget). When it runs
        out, the seeds evaluated so far (at least one) give the grasps, and the stats say so
        (``trimmed``, recorded by the pipeline as the propose stage's fallback). 10 s is about
        50 times the time a tabletop scene takes on one core.

    Raises
    ------
    ConfigError
        When a field is out of its range: counts are integers with generous upper bounds
        (``num_seeds``, ``max_seeds``, ``max_grasps`` at most 1 000 000; ``seed`` in
        [0, 2**63 - 1]); distances and angles are finite and physical (voxels of 1 mm to
        1 m, margins and tolerances within 1 m, ``cluster_tolerance_m`` within 10 cm, angles
        between directions in [0, 180] degrees, ``friction_coefficient`` in [0, 1.73] so its
        cone stays inside the contact score's 60 degrees); the angle and depth lists are
        non-empty and finite, with at most 4096 (frame, depth) rows per seed (64 times the
        default); ``score_weights`` are >= 0 with a positive sum; ``gripper`` names a preset.
    """

    gripper: str = "franka"
    voxel_size_m: float = 0.005
    max_range_m: float = 2.5
    table_distance_m: float = 0.006
    table_noise_sigmas: float = 4.0
    min_object_height_m: float = 0.002
    flat_region_fraction: float = 0.5
    table_ransac_iterations: int = 200
    normal_neighbours: int = 12
    cluster_tolerance_m: float = 0.012
    min_cluster_points: int = 15
    num_seeds: int = 72
    min_candidates: int = 10
    max_seeds: int = 216
    tilt_angles_deg: tuple[float, ...] = (-45.0, 0.0, 45.0)
    closing_angles_deg: tuple[float, ...] = (0.0, 45.0, 90.0, 135.0)
    top_down: bool = True
    insertion_depths_m: tuple[float, ...] = (0.012, 0.028, 0.045)
    table_limited_depth: bool = True
    jaw_margin_m: float = 0.004
    min_jaw_margin_m: float = 0.002
    fingertip_margin_m: float = 0.01
    collision_margin_m: float = 0.003
    approach_corridor_m: float = 0.05
    table_clearance_m: float = 0.0005
    table_tip_margin_m: float = 0.0005
    flat_tip_height_m: float = 0.0005
    max_view_angle_deg: float = 100.0
    occlusion_tolerance_m: float = 0.012
    complete_round_bodies: bool = True
    round_body: RoundBodyConfig = field(default_factory=RoundBodyConfig)
    round_body_pitches_deg: tuple[float, ...] = (0.0, 20.0)
    min_support_points: int = 6
    friction_coefficient: float = 0.4
    visible_contact_slack_deg: float = 10.0
    max_contact_offset: float = 0.5
    local_radius_m: float = 0.02
    nms_distance_m: float = 0.03
    nms_angle_deg: float = 30.0
    max_grasps: int = 100
    score_weights: tuple[float, float, float, float, float, float] = (0.25, 0.1, 0.1, 0.1, 0.15, 0.3)
    seed: int = 0
    max_voxels: int = 200_000
    time_budget_s: float = 10.0

    def __post_init__(self) -> None:
        defaults = {f.name: f.default for f in fields(self)}

        def refuse(name: str, expected: str, value: object, fix: str = "Set it within that range") -> ConfigError:
            return ConfigError(describe(f"AntipodalConfig.{name}", expected, repr(value),
                                        f"{fix} (the default is {defaults[name]!r})."))

        def number(value: object) -> bool:
            return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))

        if not isinstance(self.gripper, str) or self.gripper not in GRIPPER_PRESETS:
            raise refuse("gripper", f"a gripper preset, one of {sorted(GRIPPER_PRESETS)}", self.gripper,
                         "Name one of the presets")
        # Counts: the lower bound is what the step needs, the upper one far beyond any use (a bound on work).
        for name, least, most in (("table_ransac_iterations", 1, 10_000), ("normal_neighbours", 3, 256),
                                  ("min_cluster_points", 1, 2**31 - 1), ("num_seeds", 1, 1_000_000),
                                  ("min_candidates", 0, 1_000_000), ("max_seeds", 1, 1_000_000),
                                  ("min_support_points", 1, 1_000_000), ("max_grasps", 1, 1_000_000),
                                  ("seed", 0, 2**63 - 1), ("max_voxels", 1_000, 10**8)):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and least <= value <= most):
                raise refuse(name, f"an integer in [{least}, {most}]", value)
        # Lengths in metres and angles in degrees; NaN and infinities fail the (finite) bounds.
        for name, low, open_low, high, unit in (
                ("voxel_size_m", 0.001, False, 1.0, "m"), ("max_range_m", 0.0, True, 100.0, "m"),
                ("table_distance_m", 0.0, True, 1.0, "m"), ("table_noise_sigmas", 0.0, False, 100.0, "sigmas"),
                ("min_object_height_m", 0.0, False, 1.0, "m"),
                ("flat_region_fraction", 0.0, False, 10.0, "times the median"),
                ("cluster_tolerance_m", 0.0, True, 0.1, "m"),
                ("jaw_margin_m", 0.0, False, 1.0, "m"), ("min_jaw_margin_m", 0.0, False, 1.0, "m"),
                ("fingertip_margin_m", 0.0, False, 1.0, "m"), ("collision_margin_m", 0.0, False, 1.0, "m"),
                ("approach_corridor_m", 0.0, False, 1.0, "m"), ("table_clearance_m", 0.0, False, 1.0, "m"),
                ("table_tip_margin_m", 0.0, False, 1.0, "m"),
                ("flat_tip_height_m", 0.0, False, 1.0, "m"),
                ("max_view_angle_deg", 0.0, False, 180.0, "degrees"),
                ("occlusion_tolerance_m", 0.0, False, 1.0, "m"), ("friction_coefficient", 0.0, False, 1.73, ""),
                ("visible_contact_slack_deg", 0.0, False, 180.0, "degrees"),
                ("max_contact_offset", 0.0, False, 2.0, "of half the pad width"),
                ("local_radius_m", 0.0, True, 0.5, "m"), ("nms_distance_m", 0.0, False, 1.0, "m"),
                ("nms_angle_deg", 0.0, False, 180.0, "degrees"), ("time_budget_s", 0.0, False, 86_400.0, "s")):
            value = getattr(self, name)
            if not (number(value) and (low < value if open_low else low <= value) and value <= high):
                interval = f"{'(' if open_low else '['}{low:g}, {high:g}]"
                raise refuse(name, f"a finite number in {interval}{' ' + unit if unit else ''}", value)
        if not isinstance(self.round_body, RoundBodyConfig):
            raise refuse("round_body", "a RoundBodyConfig", self.round_body, "Pass RoundBodyConfig(...)")
        for name in ("top_down", "table_limited_depth", "complete_round_bodies"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise refuse(name, "true or false", getattr(self, name), "Write true or false")
        for name, first, last, unit in (("tilt_angles_deg", -180.0, 180.0, "degrees"),
                                        ("round_body_pitches_deg", -90.0, 90.0, "degrees"),
                                        ("closing_angles_deg", -360.0, 360.0, "degrees"),
                                        ("insertion_depths_m", 0.0, 0.5, "m")):
            value = getattr(self, name)
            if not (isinstance(value, (tuple, list)) and value
                    and all(number(v) and first <= v <= last for v in value)):
                raise refuse(name, f"a non-empty array of finite numbers in [{first:g}, {last:g}] {unit}", value)
        rows = ((len(self.tilt_angles_deg) + bool(self.top_down)
                 + (len(self.round_body_pitches_deg) if self.complete_round_bodies else 0))
                * len(self.closing_angles_deg)
                * (len(self.insertion_depths_m) + bool(self.table_limited_depth)))
        if rows > 4096:
            raise ConfigError(describe(
                "AntipodalConfig.tilt_angles_deg, closing_angles_deg, insertion_depths_m",
                "at most 4096 (hand frame, insertion depth) rows per seed ((tilts + top_down + round bodies) * "
                "closing angles * (depths + table_limited_depth))", f"{rows} rows",
                "Use fewer angles or depths (the defaults give 96)."))
        weights = self.score_weights
        if not (isinstance(weights, (tuple, list)) and len(weights) == 6
                and all(number(v) and 0.0 <= v <= 1e6 for v in weights) and sum(weights) > 0):
            raise refuse("score_weights", "6 finite weights in [0, 1e6] with a positive sum", weights)


@dataclass(frozen=True, eq=False)
class ProposalResult:
    """Grasps and what the proposer saw.

    Attributes
    ----------
    grasps : GraspSet
        Proposed grasps in the camera frame, best first; ``object_ids`` are the
        proposer's cluster indices (0 = largest cluster).
    table : Plane or None
        The table plane in the camera frame, if one was found.
    stats : dict
        Counts (points, seeds, candidates, rejections by reason, kept) and timing.
    """

    grasps: GraspSet
    table: Plane | None
    stats: dict = field(default_factory=dict)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Row-wise cross product of (..., 3) arrays (faster than numpy.cross on small arrays)."""
    a, b = np.broadcast_arrays(a, b)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _rotate(v: NDArray[np.float64], axis: NDArray[np.float64], angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotate vectors ``v`` (..., 3) about unit axes ``axis`` (..., 3) by ``angles`` (...) (Rodrigues)."""
    cos, sin = np.cos(angles)[..., None], np.sin(angles)[..., None]
    dot = (v * axis).sum(axis=-1, keepdims=True)
    return v * cos + _cross(axis, v) * sin + axis * dot * (1 - cos)


def _hand_frames(normal, major, down, config: AntipodalConfig,
                 extra_approach: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """(O, 3, 3) rotations with columns (approach, closing, approach x closing) for one seed.

    ``extra_approach``, a unit vector, is one more approach direction (towards a round body's
    axis, see :func:`_evaluate_seeds`).
    """
    tilts = np.deg2rad(np.asarray(config.tilt_angles_deg, dtype=float))
    approaches = _rotate(np.tile(-normal, (len(tilts), 1)), np.tile(major, (len(tilts), 1)), tilts)
    if config.top_down and down is not None:
        approaches = np.vstack([approaches, down])
    if extra_approach is not None:
        approaches = np.vstack([approaches, extra_approach])
    approaches = _unit(approaches)
    c0 = _cross(approaches, major)
    degenerate = np.linalg.norm(c0, axis=1) < 1e-6
    if degenerate.any():
        helper = np.where(np.abs(approaches[degenerate, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        c0[degenerate] = _cross(approaches[degenerate], helper)
    c0 = _unit(c0)
    psi = np.deg2rad(np.asarray(config.closing_angles_deg, dtype=float))
    a = np.repeat(approaches, len(psi), axis=0)
    c = _rotate(np.repeat(c0, len(psi), axis=0), a, np.tile(psi, len(approaches)))
    return np.stack([a, c, _cross(a, c)], axis=2)


def _local_frame(points: NDArray[np.float64], center: NDArray[np.float64]):
    """Normal (towards the camera) and major tangent axis of a neighbourhood."""
    centred = points - points.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    normal, major = vecs[:, 0], vecs[:, 2]
    if normal @ (-center) < 0:
        normal = -normal
    return normal, major


def propose_antipodal(
    observation: Observation, region_mask: NDArray[np.bool_] | None = None, config: AntipodalConfig | None = None
) -> ProposalResult:
    """Propose grasps; see the module docstring for the method.

    Parameters
    ----------
    observation : Observation
        The RGB-D frame (only depth and K are used).
    region_mask : numpy.ndarray of bool, shape (H, W), optional
        Task region; seeds are drawn only from its pixels, collisions use the whole scene.
    config : AntipodalConfig, optional

    Returns
    -------
    ProposalResult
        Grasps in ``observation.camera_frame``.

    Raises
    ------
    InputError
        If the region mask has the wrong shape or is empty.
    """
    cfg = config or AntipodalConfig()
    gripper = gripper_preset(cfg.gripper)
    started = time.perf_counter()
    rng = np.random.default_rng(cfg.seed)
    stats: dict = {"rejected": Counter()}
    empty = GraspSet.empty(observation.camera_frame)

    region = None
    if region_mask is not None:
        region = observation.check_mask(region_mask, "region_mask")
        if not region.any():
            raise InputError(describe("region_mask", "at least one True pixel", "an empty mask",
                                      "Pass None to propose on the whole scene."))
    pixels, points = observation.points_cam()
    in_range = points[:, 2] < cfg.max_range_m
    pixels, points = pixels[in_range], points[in_range]
    in_region = np.ones(len(points), bool) if region is None else region[pixels[:, 0], pixels[:, 1]]
    voxel = cfg.voxel_size_m
    cloud, (cloud_region,), _ = voxel_downsample(points, voxel, in_region)
    while len(cloud) > cfg.max_voxels:
        voxel *= 2
        cloud, (cloud_region,), _ = voxel_downsample(points, voxel, in_region)
    if voxel != cfg.voxel_size_m:
        stats["downsampled"] = (f"{len(points)} points in more than {cfg.max_voxels} voxels of "
                                f"{cfg.voxel_size_m * 1000:g} mm: averaged in {voxel * 1000:g} mm voxels")
        logger.info("antipodal proposer: %s", stats["downsampled"])
    stats["points"] = int(len(points))
    stats["voxels"] = int(len(cloud))

    table = fit_plane_ransac(cloud, cfg.table_distance_m, cfg.table_ransac_iterations, rng)
    if table is not None:
        height = table.signed_distance(cloud)
        threshold = _object_height_threshold(height, cfg)
        stats["object_height_threshold_m"] = round(threshold, 5)
        above = height > threshold
        region_threshold = _region_height_threshold(height, cloud_region, threshold, cfg)
        if region_threshold < threshold:
            above |= cloud_region & (height > region_threshold)
            stats["region_height_threshold_m"] = round(region_threshold, 5)
            flat_cfg = _flat_region_config(cfg)
            if flat_cfg is not cfg:
                cfg = flat_cfg
                stats["fingertips_above_table_m"] = round(cfg.table_clearance_m + cfg.table_tip_margin_m, 5)
        down = -table.normal
    else:
        above = np.ones(len(cloud), bool)
        down = None
        logger.info("no table plane found; proposing without a table constraint")
    obstacles = cloud[above]
    obstacle_region = cloud_region[above]
    stats["object_points"] = int(len(obstacles))
    if len(obstacles) < cfg.min_support_points:
        stats["seconds"] = time.perf_counter() - started
        return ProposalResult(empty, table, _finish_stats(stats))

    labels = euclidean_clusters(obstacles, cfg.cluster_tolerance_m, cfg.min_cluster_points)
    normals = estimate_normals(obstacles, cfg.normal_neighbours)
    bodies: list[RoundBody] = []
    if cfg.complete_round_bodies and table is not None:
        bodies = fit_round_bodies(obstacles, labels, table, voxel, cfg.round_body, normals)
        added = [completion_points(body, voxel) for body in bodies]
        counts = [len(p) for p, _ in added]
        if sum(counts):
            labels, joined = _join_touching_clusters(obstacles, labels, bodies, [p for p, _ in added],
                                                     cfg.cluster_tolerance_m)
            obstacles = np.vstack([obstacles] + [p for p, _ in added])
            normals = np.vstack([normals] + [n for _, n in added])
            labels = np.concatenate([labels] + [np.full(c, b.label) for b, c in zip(bodies, counts, strict=True)])
            obstacle_region = np.concatenate([obstacle_region, np.zeros(sum(counts), bool)])
            if joined:
                stats["clusters_joined_to_round_bodies"] = joined
        stats["round_bodies"] = len(bodies)
        stats["completion_points"] = int(sum(counts))
    n_clusters = int(labels.max()) + 1 if (labels >= 0).any() else 0
    centroids = np.array([obstacles[labels == c].mean(axis=0) if (labels == c).any() else np.zeros(3)
                          for c in range(n_clusters)]).reshape(-1, 3)  # a label joined to a round body is empty
    seedable = np.flatnonzero(obstacle_region & (labels >= 0))
    stats["clusters"] = int(len(np.unique(labels[labels >= 0])))
    if seedable.size == 0:
        stats["seconds"] = time.perf_counter() - started
        return ProposalResult(empty, table, _finish_stats(stats))
    # Farthest-point order, evaluated in batches: later batches only run while too few grasps were found.
    all_seeds = seedable[farthest_point_sampling(obstacles[seedable], max(cfg.num_seeds, cfg.max_seeds), rng)]
    tree = cKDTree(obstacles)
    reach = float(np.hypot(gripper.palm_span_m / 2,
                           gripper.finger_length_m + gripper.palm_depth_m + cfg.approach_corridor_m
                           + max(cfg.insertion_depths_m)))

    poses: list[NDArray[np.float64]] = []
    widths: list[NDArray[np.float64]] = []
    depths: list[NDArray[np.float64]] = []
    scores: list[NDArray[np.float64]] = []
    objects: list[NDArray[np.int64]] = []
    used = 0
    deadline = started + cfg.time_budget_s if cfg.time_budget_s > 0 else None
    while used < len(all_seeds) and (used == 0 or sum(len(x) for x in scores) < cfg.min_candidates):
        batch = all_seeds[used:used + cfg.num_seeds]
        evaluated = _evaluate_seeds(batch, obstacles, normals, labels, centroids, tree, reach, down, table,
                                    observation, gripper, cfg, stats["rejected"], (poses, widths, depths, scores,
                                                                                   objects), deadline,
                                    {body.label: body for body in bodies})
        used += evaluated
        more = used < len(all_seeds) and sum(len(x) for x in scores) < cfg.min_candidates
        if evaluated < len(batch) or (more and deadline is not None and time.perf_counter() > deadline):
            stats["trimmed"] = f"the {cfg.time_budget_s:g} s time budget ran out after {used} of {len(all_seeds)} seeds"
            logger.warning("antipodal proposer: %s", stats["trimmed"])
            break
    stats["seeds"] = used
    stats["candidates_valid"] = int(sum(len(s) for s in scores))
    if not scores:
        stats["seconds"] = time.perf_counter() - started
        return ProposalResult(empty, table, _finish_stats(stats))
    grasps = GraspSet(np.concatenate(poses), np.concatenate(widths), np.concatenate(depths),
                      np.concatenate(scores), object_ids=np.concatenate(objects), frame=observation.camera_frame)
    kept = grasp_nms(grasps, cfg.nms_distance_m, cfg.nms_angle_deg)[: cfg.max_grasps]
    grasps = grasps.subset(kept)
    stats["kept"] = len(grasps)
    stats["seconds"] = time.perf_counter() - started
    logger.debug("antipodal proposer: %s", stats)
    return ProposalResult(grasps, table, _finish_stats(stats))


def _evaluate_seeds(seeds, obstacles, normals, labels, centroids, tree, reach, down, table, observation,
                    gripper: GripperGeometry, cfg: AntipodalConfig, rejected: Counter, out: tuple,
                    deadline: float | None = None, bodies: dict[int, RoundBody] | None = None) -> int:
    """Evaluate the hand frames of a batch of seeds; append valid grasps to the lists in ``out``.

    ``bodies`` maps a cluster label to its completed round body (see :mod:`tograsp.grasping.completion`).
    Returns how many seeds were evaluated: all of them, or, past ``deadline`` (a
    ``time.perf_counter`` value), those evaluated by then (at least one).
    """
    poses, widths, depths, scores, objects = out
    neighbourhoods = tree.query_ball_point(obstacles[seeds], reach)
    local = tree.query_ball_point(obstacles[seeds], cfg.local_radius_m)
    evaluated = 0
    for seed_index, nbr, loc in zip(seeds, neighbourhoods, local, strict=True):
        if deadline is not None and evaluated and time.perf_counter() > deadline:
            break
        evaluated += 1
        if len(loc) < 5:
            rejected["sparse_surface"] += 1
            continue
        center = obstacles[seed_index]
        normal, major = _local_frame(obstacles[loc], center)
        body = (bodies or {}).get(int(labels[seed_index]))
        frames = _hand_frames(normal, major, down, cfg,
                              None if body is None else _towards_axis(body, center, cfg.round_body_pitches_deg))
        nbr = np.asarray(nbr)
        result = _evaluate_frames(center, frames, obstacles[nbr], normals[nbr], labels[nbr] == labels[seed_index],
                                  centroids[labels[seed_index]], table, observation, gripper, cfg, rejected, body)
        if result is not None:
            for name, store in zip(("poses", "widths", "depths", "scores"), (poses, widths, depths, scores),
                                   strict=True):
                store.append(result[name])
            objects.append(np.full(len(result["scores"]), labels[seed_index]))
    return evaluated


def _join_touching_clusters(points: NDArray[np.float64], labels: NDArray[np.int64], bodies: list[RoundBody],
                            completions: list[NDArray[np.float64]], tolerance_m: float
                            ) -> tuple[NDArray[np.int64], int]:
    """Labels with every cluster that touches a round body's completed back relabelled as that body.

    A handle whose join to the wall is hidden is seen as a cluster of its own; within
    ``tolerance_m`` of the completed wall it is part of the same object (else a grasp on it
    would "squeeze" the wall as a neighbour). Returns the labels and how many clusters were joined.
    """
    result = labels.copy()
    joined = 0
    for body, added in zip(bodies, completions, strict=True):
        if not len(added):
            continue
        near, _ = cKDTree(added).query(points, distance_upper_bound=tolerance_m)
        touching = np.isfinite(near) & (result >= 0) & (result != body.label)
        for other in np.unique(result[touching]):
            result[result == other] = body.label
            joined += 1
    return result, joined


def _towards_axis(body: RoundBody, point: NDArray[np.float64], pitches_deg: tuple[float, ...]
                  ) -> NDArray[np.float64] | None:
    """(P, 3) unit approaches from ``point`` towards ``body``'s axis, pitched down by each angle (None on the axis).

    A round body's surface normal is radial; the normal estimated from a few voxels at its
    silhouette is not, so a seed on the body also gets these straight side approaches.
    """
    rel = body.axis_point - point
    horizontal = rel - (rel @ body.up) * body.up
    length = float(np.linalg.norm(horizontal))
    if length <= 1e-6 or not pitches_deg:
        return None
    pitch = np.deg2rad(np.asarray(pitches_deg, dtype=float))[:, None]
    return np.cos(pitch) * (horizontal / length) - np.sin(pitch) * body.up


def _finish_stats(stats: dict) -> dict:
    stats["rejected"] = dict(sorted(stats["rejected"].items()))
    stats.setdefault("kept", 0)
    return stats


def _evaluate_frames(
    center: NDArray[np.float64],
    frames: NDArray[np.float64],
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    same_object: NDArray[np.bool_],
    centroid: NDArray[np.float64],
    table: Plane | None,
    observation: Observation,
    gripper: GripperGeometry,
    cfg: AntipodalConfig,
    rejected: Counter,
    body: RoundBody | None = None,
) -> dict | None:
    """Evaluate every hand frame at one seed and every insertion depth; return the valid grasps."""
    ft = gripper.finger_thickness_m
    local = _to_hand_axes(points - center, frames)  # (O, k, 3) in hand axes
    local_normals = _to_hand_axes(normals, frames)
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    inflate = cfg.collision_margin_m
    slab = np.abs(z) < gripper.finger_width_m / 2 + inflate
    palm_slab = np.abs(z) < gripper.palm_height_m / 2 + inflate
    view_ok = np.einsum("oj,j->o", frames[:, :, 0], _unit(center)) > np.cos(np.deg2rad(cfg.max_view_angle_deg))
    front = slab & (np.abs(y) < gripper.max_width_m / 2 + ft) & same_object
    x0 = np.where(front, x, np.inf).min(axis=1)  # first surface point along the approach
    x_deep = np.where(front, x, -np.inf).max(axis=1)  # deepest visible object point in the jaws' window

    depth_options = [np.full(len(frames), d) for d in cfg.insertion_depths_m]
    if table is not None and cfg.table_limited_depth:
        depth_options.append(_table_limited_depth(center, frames, x0, table, gripper, cfg))
    # Every (frame, depth) pair is one row; checks run cheapest first and each later check
    # only sees the rows still in play.
    n_frames = len(frames)
    depth_all = np.concatenate(depth_options)
    frame_all = np.tile(np.arange(n_frames), len(depth_options))
    finite = np.isfinite(x0[frame_all])
    rejected["no_surface"] += int((~finite).sum())
    rejected["back_of_object"] += int((finite & ~view_ok[frame_all]).sum())
    candidate_rows = np.flatnonzero(finite & view_ok[frame_all])
    f = frame_all[candidate_rows]
    w = {"row": f, "depth": depth_all[candidate_rows]}
    w.update(x=x[f], y=y[f], z=z[f], slab=slab[f], palm_slab=palm_slab[f])
    w["x_tip"] = x0[f] + w["depth"]
    return _check_rows(w, frames, center, x0, x_deep, same_object, local_normals, centroid, table,
                       observation, gripper, cfg, rejected, body)


def _check_rows(w: dict, frames, center, x0, x_deep, same_object, local_normals, centroid, table: Plane | None,
                observation: Observation, gripper: GripperGeometry, cfg: AntipodalConfig,
                rejected: Counter, body: RoundBody | None = None) -> dict | None:
    """Run the collision, support and contact checks on candidate rows (frame, depth) and score the survivors.

    ``w`` holds per-row arrays (``row`` = frame index, ``depth``, the hand-axis coordinates
    ``x``, ``y``, ``z`` of the neighbourhood and the slab masks); rows are dropped as
    checks fail, cheapest checks first, and every rejection is counted by reason.
    """
    fl, ft = gripper.finger_length_m, gripper.finger_thickness_m
    inflate = cfg.collision_margin_m
    cone = np.arctan(cfg.friction_coefficient)
    slack = np.deg2rad(cfg.visible_contact_slack_deg)

    def keep(reason: str, ok: NDArray[np.bool_]) -> bool:
        rejected[reason] += int((~ok).sum())
        for key in w:
            w[key] = w[key][ok]
        return bool(len(w["row"]))

    X, Y, x_tip = w["x"], w["y"], w["x_tip"]
    w["in_jaws"] = w["slab"] & (X >= (x_tip - fl)[:, None]) & (X <= x_tip[:, None]) & (
        np.abs(Y) < gripper.max_width_m / 2)
    w["held"] = w["in_jaws"] & same_object
    w["support"] = w["held"].sum(axis=1)
    if not keep("low_support", w["support"] >= cfg.min_support_points):
        return None
    held, Y = w["held"], w["y"]
    w["y_min"] = np.where(held, Y, np.inf).min(axis=1)
    w["y_max"] = np.where(held, Y, -np.inf).max(axis=1)
    span = w["y_max"] - w["y_min"]
    w["width"] = span + 2 * cfg.jaw_margin_m
    near_stroke = (w["width"] > gripper.max_width_m) & (span + 2 * min(cfg.min_jaw_margin_m, cfg.jaw_margin_m)
                                                        <= gripper.max_width_m)
    w["width"] = np.where(near_stroke, gripper.max_width_m, w["width"])  # opened fully
    if not keep("too_wide", w["width"] <= gripper.max_width_m):
        return None
    if not keep("squeezes_neighbour", ~(w["in_jaws"] & ~same_object).any(axis=1)):
        return None
    X, Y, x_tip = w["x"], w["y"], w["x_tip"]
    yc = (w["y_min"] + w["y_max"]) / 2
    w["yc"] = yc
    # Fingers swept from the pre-grasp down to the grasp, on both sides of the slice.
    swept_x = (X >= (x_tip - fl - cfg.approach_corridor_m)[:, None]) & (
        X <= (x_tip + cfg.fingertip_margin_m)[:, None])
    yl = (yc - w["width"] / 2)[:, None]
    yr = (yc + w["width"] / 2)[:, None]
    finger_hit = (w["slab"] & swept_x & (((Y > yl - ft - inflate) & (Y < yl)) | ((Y > yr) & (
        Y < yr + ft + inflate)))).any(axis=1)
    if not keep("finger_collision", ~finger_hit):
        return None
    X, Y, x_tip, yc = w["x"], w["y"], w["x_tip"], w["yc"]
    palm_x = (X >= (x_tip - fl - gripper.palm_depth_m - cfg.approach_corridor_m)[:, None]) & (
        X < (x_tip - fl + inflate)[:, None])  # the palm's face inflated too: a rim beside the fingers' roots
    palm_hit = (w["palm_slab"] & palm_x & (np.abs(Y - yc[:, None]) < gripper.palm_span_m / 2 + inflate)
                ).any(axis=1)
    if not keep("palm_collision", ~palm_hit):
        return None
    rows = w["row"]
    hand_widths = np.clip(w["width"], 0.0, gripper.max_width_m)
    occluded = _behind_surface(center, frames[rows], w["x_tip"], w["yc"], hand_widths, observation, gripper,
                               cfg.occlusion_tolerance_m, body, 2 * cfg.voxel_size_m)
    if not keep("inside_occluded_space", ~occluded):
        return None
    rows = w["row"]
    w["table_distance"] = np.full(len(rows), np.inf)
    if table is not None:
        corners = _hand_corners(gripper, np.clip(w["width"], 0.0, gripper.max_width_m))  # (n, 24, 3)
        corners[..., 0] += w["x_tip"][:, None]
        corners[..., 1] += w["yc"][:, None]
        retreat = corners.copy()
        retreat[..., 0] -= cfg.approach_corridor_m
        both = np.concatenate([corners, retreat], axis=1)
        world = center + np.matmul(both, frames[rows].transpose(0, 2, 1))
        w["table_distance"] = table.signed_distance(world.reshape(-1, 3)).reshape(len(rows), -1).min(axis=1)
        if not keep("table_collision", w["table_distance"] >= cfg.table_clearance_m):
            return None
    rows = w["row"]
    (left_q, right_q), off_centre = _contact_alignment(local_normals[rows], w["held"], w["y"], w["z"],
                                                        w["y_min"], w["y_max"], cfg.voxel_size_m)
    w["left_q"], w["right_q"] = left_q, right_q
    bad_cone = np.zeros(len(rows), bool)
    for q in (left_q, right_q):
        bad_cone |= np.isfinite(q) & (np.arccos(np.clip(np.nan_to_num(q, nan=1.0), -1, 1)) > cone + slack)
    if not keep("non_antipodal_contact", ~bad_cone):
        return None
    # a jaw that touches the object only at the edge of its pad (an off-centre chord) tips it out
    off_centre = off_centre[~bad_cone]
    if not keep("edge_of_pad_contact", off_centre <= cfg.max_contact_offset * gripper.finger_width_m / 2):
        return None
    idx = w["row"]
    antipodal = 0.5 * (_contact_quality(w["left_q"], cone) + _contact_quality(w["right_q"], cone))
    # full enclosure only when the tips pass the deepest visible point (a handle's widest section) by 5 mm
    x_tip, yc = w["x_tip"], w["yc"]
    enclosure = np.clip((x_tip - x0[idx]) / (np.maximum(x_deep[idx] - x0[idx], 0.0) + 0.005), 0, 1)
    scores = _scores(antipodal, enclosure, w["support"], w["width"], w["table_distance"], frames[idx], center,
                     x0[idx], x_tip, yc, centroid, gripper, cfg)
    poses = np.repeat(np.eye(4)[None], len(idx), axis=0)
    poses[:, :3, :3] = frames[idx]
    tips_local = np.stack([x_tip, yc, np.zeros(len(idx))], axis=1)
    poses[:, :3, 3] = center + np.einsum("ojc,oc->oj", frames[idx], tips_local)
    return {"poses": poses, "widths": np.clip(w["width"], 0.0, gripper.max_width_m), "depths": w["depth"],
            "scores": scores}


def _object_height_threshold(height: NDArray[np.float64], cfg: AntipodalConfig) -> float:
    """The height above the table plane from which a voxel is an object point (see ``table_noise_sigmas``)."""
    if cfg.table_noise_sigmas <= 0:
        return cfg.table_distance_m
    inliers = height[np.abs(height) < cfg.table_distance_m]
    if len(inliers) < 50:
        return cfg.table_distance_m
    sigma = 1.4826 * float(np.median(np.abs(inliers - np.median(inliers))))
    return float(np.clip(cfg.table_noise_sigmas * sigma, cfg.min_object_height_m, cfg.table_distance_m))


def _region_height_threshold(height: NDArray[np.float64], in_region: NDArray[np.bool_], threshold: float,
                             cfg: AntipodalConfig) -> float:
    """The object-point height within the region: lower than ``threshold`` for a region lying flat.

    A region whose median height stays below the noise threshold is an object lying within the
    table's noise band (stamped cutlery, found by its colour): its voxels count as object from
    ``flat_region_fraction`` of that median (at least ``min_object_height_m / 2``).
    """
    if cfg.flat_region_fraction <= 0 or not in_region.any():
        return threshold
    median = float(np.median(height[in_region]))
    if median >= threshold or median <= 0:
        return threshold
    return min(max(cfg.flat_region_fraction * median, cfg.min_object_height_m / 2), threshold)


def _flat_region_config(cfg: AntipodalConfig) -> AntipodalConfig:
    """The config for a region lying flat: the fingertips go down to ``flat_tip_height_m`` above the table.

    A pad squeezes a flat part only over the height between the fingertips and the part's top;
    with the tips at the general clearance a 2-3 mm handle leaves less pad on it than holds
    (see ``flat_tip_height_m``).
    """
    if cfg.flat_tip_height_m >= cfg.table_clearance_m + cfg.table_tip_margin_m:
        return cfg
    clearance = min(cfg.table_clearance_m, cfg.flat_tip_height_m)
    return replace(cfg, table_clearance_m=clearance, table_tip_margin_m=cfg.flat_tip_height_m - clearance)


def _table_limited_depth(center, frames, x0, table: Plane, gripper: GripperGeometry,
                         cfg: AntipodalConfig) -> NDArray[np.float64]:
    """(O,) the deepest insertion that keeps the open hand above the table clearance (a per-frame depth)."""
    corners = _hand_corners(gripper, np.full(len(frames), gripper.max_width_m))
    corners[..., 0] += np.where(np.isfinite(x0), x0, 0.0)[:, None]
    world = center + np.matmul(corners, frames.transpose(0, 2, 1))
    height = table.signed_distance(world.reshape(-1, 3)).reshape(len(frames), -1).min(axis=1)
    rate = frames[:, :, 0] @ table.normal  # change of height per metre along the approach
    limit = gripper.finger_length_m * 0.9
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(rate < -1e-3, (height - cfg.table_clearance_m - cfg.table_tip_margin_m) / -rate, limit)
    # No floor at the fixed insertion depths: a tool lying flat (a comb, a spoon's handle) may stand
    # lower than the shallowest of them above the table, and only a shallow insertion keeps the tips
    # clear of the table there. A depth that leaves less than a millimetre of pad on the part is
    # still evaluated; the support and contact checks decide whether it holds anything.
    return np.clip(np.nan_to_num(depth, nan=0.0), 0.001, limit)


def _to_hand_axes(vectors: NDArray[np.float64], frames: NDArray[np.float64]) -> NDArray[np.float64]:
    """Express (k, 3) vectors in each of (O, 3, 3) hand frames: (O, k, 3), one BLAS matmul."""
    flat = vectors @ frames.transpose(1, 0, 2).reshape(3, -1)  # (k, O*3)
    return flat.reshape(len(vectors), len(frames), 3).transpose(1, 0, 2)


def _behind_surface(center, frames, x_tip, yc, widths, observation: Observation, gripper: GripperGeometry,
                    tolerance_m: float, body: RoundBody | None = None, body_tolerance_m: float = 0.01
                    ) -> NDArray[np.bool_]:
    """(O,) True where a finger or palm-face sample lies more than ``tolerance_m`` behind the depth image.

    With a completed round ``body``, a sample hidden by that body (its pixel's surface lies on
    the body within ``body_tolerance_m``) but outside it is in the body's shadow, not behind it.
    """
    fl, ft, fw = gripper.finger_length_m, gripper.finger_thickness_m, gripper.finger_width_m
    xs = np.array([-fl, -fl / 2, -0.002])
    zs = np.array([-0.4 * fw, 0.4 * fw])
    samples = []
    for side in (-1.0, 1.0):
        for offset in (0.0, ft):
            for xv in xs:
                for zv in zs:
                    samples.append((xv, side, offset, zv))
    table = np.asarray(samples)  # (S, 4): x, side, offset past the jaw face, z
    local = np.empty((len(frames), len(table), 3))
    local[..., 0] = x_tip[:, None] + table[:, 0]
    local[..., 1] = yc[:, None] + table[:, 1] * (widths[:, None] / 2 + table[:, 2])
    local[..., 2] = table[:, 3]
    points = center + np.matmul(local, frames.transpose(0, 2, 1))
    z = points[..., 2]
    K = observation.K
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.rint(K[0, 0] * points[..., 0] / z + K[0, 1] * points[..., 1] / z + K[0, 2])
        v = np.rint(K[1, 1] * points[..., 1] / z + K[1, 2])
    inside = (z > 0) & (u >= 0) & (u < observation.width) & (v >= 0) & (v < observation.height)
    ui = np.where(inside, u, 0).astype(np.int64)
    vi = np.where(inside, v, 0).astype(np.int64)
    surface = observation.depth_m[vi, ui]
    known = inside & np.isfinite(surface) & (surface > 0)
    behind = known & (z - surface > tolerance_m)
    if body is not None and behind.any():
        hidden = np.flatnonzero(behind.ravel())
        flat_points = points.reshape(-1, 3)[hidden]
        seen = flat_points * (surface.ravel()[hidden] / flat_points[:, 2])[:, None]  # the surface on the same ray
        shadow = body.shadows(flat_points, seen, body_tolerance_m)
        flags = behind.reshape(-1).copy()
        flags[hidden[shadow]] = False
        behind = flags.reshape(behind.shape)
    return behind.any(axis=1)


def _hand_corners(gripper: GripperGeometry, widths: NDArray[np.float64]) -> NDArray[np.float64]:
    """(O, 24, 3) corners of both fingers and the palm in hand axes, tips at x = 0, centred at y = 0."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    fl, ft, fw = gripper.finger_length_m, gripper.finger_thickness_m, gripper.finger_width_m
    n = len(widths)
    finger_half = np.array([fl / 2, ft / 2, fw / 2])
    palm_half = np.array([gripper.palm_depth_m / 2, gripper.palm_span_m / 2, gripper.palm_height_m / 2])
    left = np.zeros((n, 3))
    left[:, 0] = -fl / 2
    left[:, 1] = -(widths / 2 + ft / 2)
    right = left.copy()
    right[:, 1] *= -1
    palm = np.tile([-fl - gripper.palm_depth_m / 2, 0.0, 0.0], (n, 1))
    boxes = [c[:, None, :] + signs * half for c, half in ((left, finger_half), (right, finger_half),
                                                          (palm, palm_half))]
    return np.concatenate(boxes, axis=1)


#: A contact whose best normal is within 60 degrees of the closing axis is a visible side contact.
_VISIBLE_CONTACT_COS = 0.5
#: Score of a contact whose geometry could not be estimated (too few points): neither good nor bad.
_UNKNOWN_CONTACT_QUALITY = 0.3


def _contact_alignment(local_normals, held, y, z, y_min, y_max, voxel):
    """Cosine between each jaw's closing direction and the object's surface normal at that jaw.

    A side whose points are seen (normals within 60 degrees of the closing axis) uses
    the normals. A side that is not seen (single view: the top of a box, the rim of a
    cup) uses the contour of the held slice in the jaw plane: a line fitted to the
    slice's points at that jaw, whose slope against the finger's width axis is the
    in-plane angle of the contact normal (a flat side gives 0, an off-centre chord of
    a cylinder a large angle). NaN when neither can be estimated.

    Returns
    -------
    (left, right) : tuple of numpy.ndarray, shape (O,)
        The cosines (NaN when unknown).
    offset : numpy.ndarray, shape (O,)
        Largest distance, along the finger's width axis, of either jaw's contact centre
        from the pad's middle, metres.
    """
    band = voxel + 0.002
    ny = local_normals[..., 1]
    result = []
    offset = np.zeros(len(held))
    for sign, edge in ((-1.0, y_min), (1.0, y_max)):
        side = held & ((y < (edge + band)[:, None]) if sign < 0 else (y > (edge - band)[:, None]))
        q_normal = np.where(side, sign * ny, -1.0).max(axis=1)
        n = side.sum(axis=1)
        zs, ys = np.where(side, z, 0.0), np.where(side, y, 0.0)
        sz, sy = zs.sum(axis=1), ys.sum(axis=1)
        var = n * (zs * zs).sum(axis=1) - sz ** 2
        z_range = np.where(side, z, -np.inf).max(axis=1) - np.where(side, z, np.inf).min(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = (n * (zs * ys).sum(axis=1) - sz * sy) / var
        fitted = (n >= 4) & (z_range >= 2 * voxel) & (var > 0)
        slope = np.clip(np.nan_to_num(slope), -1e6, 1e6)  # a vertical contour: cosine ~0, without overflow
        q_contour = np.where(fitted, 1.0 / np.sqrt(1.0 + slope ** 2), np.nan)
        result.append(np.where(q_normal > _VISIBLE_CONTACT_COS, q_normal, q_contour))
        with np.errstate(divide="ignore", invalid="ignore"):
            offset = np.maximum(offset, np.abs(np.where(n > 0, sz / n, 0.0)))
    return (result[0], result[1]), offset


def _contact_quality(q: NDArray[np.float64], cone_rad: float) -> NDArray[np.float64]:
    """1 inside the friction cone, falling linearly to 0 at 60 degrees; unknown contacts get a neutral value."""
    angle = np.arccos(np.clip(np.nan_to_num(q, nan=1.0), -1.0, 1.0))
    quality = np.clip(1.0 - np.maximum(angle - cone_rad, 0.0) / (np.pi / 3 - cone_rad), 0.0, 1.0)
    return np.where(np.isfinite(q), quality, _UNKNOWN_CONTACT_QUALITY)


def _scores(antipodal, enclosure, support, width, table_distance, frames, center, x0, x_tip, yc, centroid,
            gripper: GripperGeometry, cfg: AntipodalConfig) -> NDArray[np.float64]:
    """Analytic score in [0, 1] of the surviving frames (all arrays already restricted to them)."""
    reference = 0.5 * gripper.finger_length_m * gripper.finger_width_m / cfg.voxel_size_m ** 2
    support_score = np.clip(support / reference, 0, 1)
    clearance = np.clip(table_distance / 0.01, 0, 1)
    width_score = np.clip((gripper.max_width_m - width) / (0.5 * gripper.max_width_m), 0, 1)
    held_center_local = np.stack([(x0 + x_tip) / 2, yc, np.zeros(len(yc))], axis=1)
    held_center = center + np.einsum("ojc,oc->oj", frames, held_center_local)
    centroid_score = np.exp(-np.linalg.norm(held_center - centroid, axis=1) / 0.05)
    parts = np.stack([antipodal, support_score, clearance, width_score, centroid_score, enclosure], axis=1)
    weights = np.asarray(cfg.score_weights, dtype=float)
    return np.clip(parts @ weights / weights.sum(), 0.0, 1.0)


class AntipodalProposer:
    """The antipodal proposer as a backend object (see :func:`propose_antipodal`).

    Parameters
    ----------
    config : AntipodalConfig, optional
    """

    name = "antipodal"
    #: The settings :func:`tograsp.backends.backend_instance` builds it from.
    config_type = AntipodalConfig

    def __init__(self, config: AntipodalConfig | None = None) -> None:
        if config is not None and not isinstance(config, AntipodalConfig):
            raise ConfigError(describe("config", "an AntipodalConfig", type(config).__name__))
        self.config = config or AntipodalConfig()
        gripper_preset(self.config.gripper)  # fail early on an unknown gripper

    def propose(self, observation: Observation, region_mask: NDArray[np.bool_] | None = None) -> GraspSet:
        """Grasps in the camera frame, best first."""
        return propose_antipodal(observation, region_mask, self.config).grasps

    def propose_with_stats(self, observation: Observation, region_mask: NDArray[np.bool_] | None = None
                           ) -> ProposalResult:
        """Grasps with the table plane and the proposer's counts, for the decision record."""
        return propose_antipodal(observation, region_mask, self.config)
