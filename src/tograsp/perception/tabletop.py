"""Offline default object segmentation: table plane + Euclidean clusters of what stands on it.

Honest about what it is: purely geometric, no recognition. It finds the dominant
plane (the table) by RANSAC, keeps the points standing on it, clusters them by
distance and returns one numbered mask per cluster, largest first, labelled
``"object 1"``, ``"object 2"`` ... A recogniser or a VLM names them later.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import (
    binary_closing,
    binary_dilation,
    binary_fill_holes,
    find_objects,
    grey_dilation,
    uniform_filter,
)
from scipy.ndimage import label as cc_label
from scipy.spatial import cKDTree

from tograsp.core.errors import ConfigError, describe
from tograsp.core.observation import Observation
from tograsp.core.pointcloud import Plane, euclidean_clusters, fit_plane_ransac
from tograsp.core.records import Candidates

__all__ = ["TabletopSegmenterConfig", "TabletopSegmentation", "segment_tabletop", "grow_thin_parts",
           "find_flat_objects",
           "TabletopSegmenter"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TabletopSegmenterConfig:
    """Settings of the tabletop segmenter. Distances in metres.

    Attributes
    ----------
    voxel_size_m : float
        Voxel edge for clustering (pixels inherit their voxel's label).
    table_distance_m : float
        RANSAC inlier distance of the table plane.
    min_height_m : float
        Pixels higher than this above the plane are object pixels (thin blades and combs
        are only a few millimetres high).
    max_height_m : float
        Points higher above the table than this are ignored (arms, walls).
    ransac_iterations : int
        Plane hypotheses.
    ransac_sample : int
        Points sampled for the plane fit.
    cluster_tolerance_m : float
        Points closer than this join one object.
    min_object_pixels : int
        Smaller clusters are dropped, unless they are an object's fragment (``fragment_gap_m``).
    fragment_gap_m : float
        A cluster too small to be an object joins the object whose mask it touches in the image
        (within 2 px) when its nearest point lies at most this far from that object's in 3D: a
        dark handle whose junction the sensor lost, seen in front of its body, is a few pixels
        but a centimetre of depth away. Twice ``cluster_tolerance_m`` by default (a stated
        choice, not fitted: what is farther in depth behind or in front of an object is another
        thing); 0 turns it off. Own tune split 156 -> 157 of 180 (an espresso cup's handle, cut
        off its body by the sensor's dropout, was dropped as debris and the hang declined),
        robosuite 127 -> 128 of 160.
    fill_invalid_px : int
        Closing radius in pixels used to add the invalid-depth pixels (holes, speckle on
        dark or shiny parts) that an object's mask encloses; 0 turns it off. Pixels with
        valid depth are never added.
    max_objects : int
        Most candidates returned (largest first).
    seed : int
        Random seed of the plane fit.
    min_table_distance_m : float
        The table plane must pass at least this far from the camera's centre. A plane
        through the centre is seen edge-on, never as a surface; in a depth image of noise,
        the pixels along one image line fit such a plane, whatever their depths.
    split : bool
        Split clusters of touching objects (see :func:`split_cluster`).
    split_jump_m : float
        Depth jump between neighbouring pixels that cuts the surface.
    split_smooth_px : int
        Half size of the box filter on inverse depth before the concavity is read.
    split_scale_px : int
        Pixel offset over which concavity is read.
    split_concavity : float
        Valley depth over half-chord above which a pixel is a concave fold.
    split_min_piece_px : int
        Pieces smaller than this are never objects of their own.
    split_ground_m : float
        A piece stands alone only if its lowest points are within this of the table.
    split_min_convex_px : int
        Adjacent pieces joined by at least this many continuous, non-concave pixel contacts merge...
    split_convex_fraction : float
        ... when these are at least this fraction of all their continuous contacts (chosen on
        the tune split, ``tograsp bench clutter --split tune --instances-only``: 0.5 found
        196/225 instances, 0.65 and 0.8 198/225).
    split_part_fraction : float
        A piece that does not reach the table (a handle, a spout) joins the neighbour it
        touches most, unless it holds more than this fraction of that neighbour's pixels.
    thin_parts : bool
        Recover an object's parts too thin to stand above ``min_height_m`` (a steel blade, a
        fork's tines, 1-3 mm): see :func:`grow_thin_parts`.
    thin_ring_m : tuple of float
        (inner, outer) distance from an object's mask of the ring of table pixels whose colour
        is the table's, there (the local table model: median chromaticity and brightness).
    thin_chroma_k : float
        A pixel differs from the table when its chromaticity is farther than this many robust
        deviations (MAD) of the ring's ...
    thin_chroma_min : float
        ... and at least this far (chromaticity units, r/(r+g+b), g/(r+g+b)), ...
    thin_brighter : float
        ... or it is brighter than the ring's median (the whole free table's, where that is
        brighter: a ring in another object's shadow) by this factor. Darker pixels of the
        table's chromaticity are shadows, never object.
    thin_grow_m : float
        Farthest an object grows over differing table pixels (geodesic, metres at the table).
    thin_seed_m : float
        Growth starts only at an object's pixels this low above the table: a thin part rests
        beside the object's low parts, never below a tall object's silhouette edge (pixels of
        the object's colour and the table's depth there are mixed pixels).
    thin_rise_m : float
        A table-band pixel also differs from the table, whatever its colour, when the mean height
        of the free table-band pixels in a ``thin_rise_window_m`` window around it stands at
        least this far above the ring's median height (and ``thin_rise_k`` standard errors of
        that mean, from the ring's robust height spread): a steel blade that mirrors the table,
        or a fork the table's own colour, still rises 1-4 mm, where a shadow lies at the
        table's height. 0 turns it off. 1 mm (``flat_min_rise_m``'s value), chosen on the own
        tune split (``tograsp bench objects --set own --split tune``): 0 / 1 / 1.5 / 2 mm ->
        155 / 156 / 156 / 155 of 180 task-valid (a knife whose steel blade mirrored the table,
        its handle alone split into two ends, now held by the handle); robosuite development
        set 126 / 127 (0.5 and 1 mm) / 126 (2 mm) of 160.
    thin_rise_window_m : float
        Side of that window, metres at the object's depth (a few pixels: narrower than a blade,
        wide enough to average the depth noise down).
    thin_rise_k : float
        Standard errors of the window mean the rise must also exceed (a noisier sensor needs
        more rise).
    flat_objects : bool
        Also find objects lying wholly within the table's height band (stamped cutlery 2-3 mm
        thick), by colour and a measured rise: see :func:`find_flat_objects`.
    flat_window_m : float
        Side of the window (metres at the table) whose table pixels give the local table colour.
    flat_min_rise_m : float
        A flat object's median height above the table must be at least this (a label, a
        printed pattern or wood grain is the table's own colour change, with no rise).
    flat_min_extent_m, flat_max_extent_m : float
        Metres a flat object's longest side spans at least (smaller specks are debris) and at
        most (a tablecloth or a tray is part of the support, not a thing to grasp).
    """

    voxel_size_m: float = 0.005
    table_distance_m: float = 0.008
    min_height_m: float = 0.004
    max_height_m: float = 0.5
    ransac_iterations: int = 200
    ransac_sample: int = 20000
    cluster_tolerance_m: float = 0.012
    min_object_pixels: int = 150
    fragment_gap_m: float = 0.024
    fill_invalid_px: int = 2
    max_objects: int = 12
    seed: int = 0
    min_table_distance_m: float = 0.05
    split: bool = False
    split_jump_m: float = 0.008
    split_smooth_px: int = 2
    split_scale_px: int = 4
    split_concavity: float = 0.3
    split_min_piece_px: int = 250
    split_ground_m: float = 0.012
    split_min_convex_px: int = 6
    split_part_fraction: float = 0.7
    split_convex_fraction: float = 0.65
    thin_parts: bool = True
    thin_ring_m: tuple[float, float] = (0.01, 0.04)
    thin_chroma_k: float = 4.0
    thin_chroma_min: float = 0.02
    thin_brighter: float = 1.3
    thin_grow_m: float = 0.25
    thin_seed_m: float = 0.02
    thin_rise_m: float = 0.001
    thin_rise_window_m: float = 0.006
    thin_rise_k: float = 4.0
    flat_objects: bool = True
    flat_window_m: float = 0.08
    flat_min_rise_m: float = 0.001
    flat_min_extent_m: float = 0.03
    flat_max_extent_m: float = 0.5

    def __post_init__(self) -> None:
        for name, low, high in (("ransac_iterations", 1, 10_000), ("ransac_sample", 3, 10**8),
                                ("min_object_pixels", 1, 2**31 - 1), ("fill_invalid_px", 0, 100),
                                ("max_objects", 1, 10_000), ("seed", 0, 2**63 - 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise ConfigError(describe(f"TabletopSegmenterConfig.{name}", f"an integer in [{low}, {high}]",
                                           repr(value)))
        for name, positive in (("voxel_size_m", True), ("table_distance_m", True), ("min_height_m", False),
                               ("max_height_m", True), ("cluster_tolerance_m", True),
                               ("min_table_distance_m", False), ("fragment_gap_m", False)):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
                    or value < 0 or (positive and value == 0)):
                raise ConfigError(describe(f"TabletopSegmenterConfig.{name}",
                                           f"a finite distance {'> 0' if positive else '>= 0'} in metres",
                                           repr(value)))
        for name in ("thin_chroma_k", "thin_chroma_min", "thin_brighter", "thin_grow_m", "thin_seed_m",
                     "thin_rise_m", "thin_rise_window_m", "thin_rise_k",
                     "flat_window_m", "flat_min_rise_m", "flat_min_extent_m", "flat_max_extent_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < 1e3:
                raise ConfigError(describe(f"TabletopSegmenterConfig.{name}", "a finite number in [0, 1000)",
                                           repr(value)))
        ring = self.thin_ring_m
        if (not isinstance(ring, (tuple, list)) or len(ring) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in ring)
                or not 0 <= ring[0] < ring[1] <= 1.0):
            raise ConfigError(describe("TabletopSegmenterConfig.thin_ring_m", "(inner, outer) metres, "
                                       "0 <= inner < outer <= 1", repr(ring)))
        if self.max_height_m <= self.min_height_m:
            raise ConfigError(describe("TabletopSegmenterConfig.min_height_m, max_height_m", "min < max",
                                       f"({self.min_height_m!r}, {self.max_height_m!r})"))


@dataclass(frozen=True, eq=False)
class TabletopSegmentation:
    """Object candidates and the table they stand on.

    Attributes
    ----------
    objects : Candidates
        ``kind="object"`` masks, IDs from 1, largest first.
    table : Plane or None
        The table plane in the camera frame (None when none was found).
    above_table : numpy.ndarray of bool, shape (H, W)
        Every pixel standing on the table (union of all clusters and small debris).
    """

    objects: Candidates
    table: Plane | None
    above_table: NDArray[np.bool_]

    @property
    def objects_mask(self) -> NDArray[np.bool_]:
        """(H, W) union of the object candidates: what stands on the table, without debris and depth noise."""
        if len(self.objects) == 0:
            return np.zeros_like(self.above_table)
        union: NDArray[np.bool_] = np.any(self.objects.masks, axis=0)
        return union


def segment_tabletop(observation: Observation, config: TabletopSegmenterConfig | None = None) -> TabletopSegmentation:
    """Segment the objects standing on the table; see the module docstring."""
    cfg = config or TabletopSegmenterConfig()
    rng = np.random.default_rng(cfg.seed)
    h, w = observation.height, observation.width
    pixels, points = observation.points_cam()
    empty = Candidates(np.zeros((0, h, w), bool), (), np.zeros(0), (), kind="object")
    if len(points) < 3:
        return TabletopSegmentation(empty, None, np.zeros((h, w), bool))
    sample = points if len(points) <= cfg.ransac_sample else points[rng.choice(len(points), cfg.ransac_sample,
                                                                               replace=False)]
    table = fit_plane_ransac(sample, cfg.table_distance_m, cfg.ransac_iterations, rng)
    if table is not None and abs(table.offset) < cfg.min_table_distance_m:
        logger.warning("tabletop segmenter: the dominant plane passes %.3f m from the camera, seen edge-on: not a "
                       "table", abs(table.offset))
        table = None
    if table is None:
        logger.warning("tabletop segmenter: no table plane found; no objects")
        return TabletopSegmentation(empty, None, np.zeros((h, w), bool))
    height = table.signed_distance(points)
    standing = (height > cfg.min_height_m) & (height < cfg.max_height_m)
    above = np.zeros((h, w), bool)
    above[pixels[standing, 0], pixels[standing, 1]] = True
    height_image = np.full((h, w), np.nan)
    height_image[pixels[:, 0], pixels[:, 1]] = height
    masks_arr = _standing_objects(observation, pixels[standing], points[standing], height[standing], cfg)
    if cfg.thin_parts and len(masks_arr):
        masks_arr = grow_thin_parts(observation, masks_arr, height_image, cfg)
    sources = ["tabletop-clusters"] * len(masks_arr)
    if cfg.flat_objects:
        flat = find_flat_objects(observation, masks_arr, height_image, cfg)
        if len(flat):
            above |= flat.any(axis=0)
            masks_arr = np.concatenate([masks_arr, flat])
            sources += ["tabletop-flat"] * len(flat)
            order = np.argsort(-masks_arr.sum(axis=(1, 2)), kind="stable")[: cfg.max_objects]
            masks_arr, sources = masks_arr[order], [sources[i] for i in order]
    if not len(masks_arr):
        return TabletopSegmentation(empty, table, above)
    n = len(masks_arr)
    candidates = Candidates(masks_arr, tuple(f"object {i + 1}" for i in range(n)), np.ones(n),
                            tuple(sources), kind="object")
    return TabletopSegmentation(candidates, table, above)


def _standing_objects(observation: Observation, obj_pixels: NDArray[np.int64], obj_points: NDArray[np.float64],
                      obj_height: NDArray[np.float64], cfg: TabletopSegmenterConfig) -> NDArray[np.bool_]:
    """(N, H, W) masks of the clusters of points standing above the table band, largest first."""
    h, w = observation.height, observation.width
    if len(obj_points) == 0:
        return np.zeros((0, h, w), bool)
    cells = np.floor(obj_points / cfg.voxel_size_m).astype(np.int64)
    _, first, inverse = np.unique(cells, axis=0, return_index=True, return_inverse=True)
    labels_voxel = euclidean_clusters(_voxel_means(obj_points, inverse.reshape(-1), len(first)),
                                      cfg.cluster_tolerance_m, 1)
    labels_pixel = labels_voxel[inverse.reshape(-1)]
    if cfg.split:
        labels_pixel = _split_clusters(observation, obj_pixels, obj_points, obj_height, labels_pixel, cfg)
    invalid = ~observation.valid_depth
    if cfg.fragment_gap_m > 0:
        labels_pixel = _join_fragments(obj_pixels, obj_points, labels_pixel, (h, w), cfg)
    masks, scores = [], []
    for label in range(int(labels_pixel.max()) + 1):
        selected = labels_pixel == label
        count = int(selected.sum())
        if count < cfg.min_object_pixels:
            continue
        mask = np.zeros((h, w), bool)
        mask[obj_pixels[selected, 0], obj_pixels[selected, 1]] = True
        if cfg.fill_invalid_px > 0:
            mask = _fill_invalid(mask, invalid, cfg.fill_invalid_px)
        masks.append(mask)
        scores.append(count)
    order = np.argsort(-np.asarray(scores, dtype=float), kind="stable")[: cfg.max_objects]
    if not len(order):
        return np.zeros((0, h, w), bool)
    return np.stack([masks[i] for i in order])


def _join_fragments(pixels: NDArray[np.int64], points: NDArray[np.float64], labels: NDArray[np.int64],
                    shape: tuple[int, int], cfg: TabletopSegmenterConfig) -> NDArray[np.int64]:
    """Relabel each cluster under ``min_object_pixels`` that is an object's fragment as that object.

    A fragment touches the object's pixels in the image (2 px) and its nearest point lies within
    ``fragment_gap_m`` of the object's; of several such objects, the one it touches most.
    """
    valid = labels >= 0
    if not valid.any():
        return labels
    counts = np.bincount(labels[valid])
    is_big = counts >= cfg.min_object_pixels
    if is_big.all() or not is_big.any():
        return labels
    big_image = np.full(shape, -1, np.int64)
    big_pixel = valid & is_big[np.where(valid, labels, 0)]
    big_image[pixels[big_pixel, 0], pixels[big_pixel, 1]] = labels[big_pixel]
    small_idx = np.flatnonzero(valid & ~big_pixel)
    rows, cols = pixels[small_idx, 0], pixels[small_idx, 1]
    pairs = []
    for dr in range(-2, 3):  # the big clusters within 2 px of each fragment pixel
        for dc in range(-2, 3):
            r, c = rows + dr, cols + dc
            inside = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
            neighbour = np.full(len(small_idx), -1, np.int64)
            neighbour[inside] = big_image[r[inside], c[inside]]
            hit = neighbour >= 0
            pairs.append(np.stack([labels[small_idx[hit]], neighbour[hit]], axis=1))
    touching = np.concatenate(pairs)
    if not len(touching):
        return labels
    combos, touches = np.unique(touching, axis=0, return_counts=True)  # sorted by fragment
    order = np.argsort(labels, kind="stable")  # each label's points, without a pass over all points per label
    starts = np.searchsorted(labels[order], np.arange(len(counts) + 1))
    members = {int(k): order[starts[k]:starts[k + 1]] for k in np.unique(combos)}
    result = labels.copy()
    trees: dict[int, cKDTree] = {}
    bounds = np.flatnonzero(np.diff(combos[:, 0], prepend=-1, append=-1))
    for first, last in zip(bounds[:-1], bounds[1:], strict=True):
        fragment, own = int(combos[first, 0]), members[int(combos[first, 0])]
        for target in combos[first:last, 1][np.argsort(-touches[first:last], kind="stable")]:
            if int(target) not in trees:
                trees[int(target)] = cKDTree(points[members[int(target)]])
            tree = trees[int(target)]
            gap = float(tree.query(points[own], distance_upper_bound=cfg.fragment_gap_m * 1.0001)[0].min())
            if gap <= cfg.fragment_gap_m:
                result[own] = int(target)
                logger.debug("tabletop: a %d-pixel fragment %d joins cluster %d (%.1f mm away)", len(own),
                             fragment, int(target), gap * 1000)
                break
    return result


def _chromaticity(rgb: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(H, W, 2) chromaticity r/(r+g+b), g/(r+g+b) and (H, W) brightness (mean of the channels, 1-256)."""
    values = rgb.astype(np.float64) + 1.0
    total = values.sum(axis=-1)
    return values[..., :2] / total[..., None], total / 3.0


def grow_thin_parts(observation: Observation, masks: NDArray[np.bool_], height_m: NDArray[np.float64],
                    config: TabletopSegmenterConfig | None = None) -> NDArray[np.bool_]:
    """Grow object masks over the table pixels of their own colour: parts too thin for the depth threshold.

    A steel blade or a fork's tines (1-3 mm) lie within the table's height band, so the
    depth threshold leaves them out and the object looks shorter than it is. Around each
    object, a ring of table pixels (``thin_ring_m``) gives the local table colour (median
    chromaticity and brightness, robust to the few object pixels in it). Table-height pixels
    that differ from it (chromaticity beyond ``thin_chroma_k`` MADs and ``thin_chroma_min``,
    or brighter by ``thin_brighter`` than the ring or the whole free table, whichever is
    brighter) and are connected to the object's low pixels (within ``thin_seed_m`` of the
    table) join it, out to ``thin_grow_m``; an object's shadow
    (darker, the table's chromaticity) does not, nor do pixels within 2 px of its taller
    pixels (its silhouette's mixed pixels), nor the holes an object's mask encloses (the
    table seen through a nut's hole or a handle's loop would read as an open container's
    floor). Objects grow together, one pixel ring at a time, so a pixel joins the nearest
    object whose table model it differs from. A part the colour of the table (or a steel blade
    mirroring it, darker like a shadow) joins by its rise instead (``thin_rise_m``): the mean
    height of the free table-band pixels around it stands above the ring's, where a shadow's
    does not.

    Parameters
    ----------
    observation : Observation
        The frame (``rgb``, depth for the metric scale, ``K``).
    masks : numpy.ndarray of bool, shape (N, H, W)
        The objects, disjoint.
    height_m : numpy.ndarray of float, shape (H, W)
        Height of each pixel above the table plane, metres (NaN without valid depth). Pixels
        from ``-table_distance_m`` to ``min_height_m`` are the table's.
    config : TabletopSegmenterConfig, optional

    Returns
    -------
    numpy.ndarray of bool, shape (N, H, W)
        The grown masks (each a superset of its input), disjoint.
    """
    cfg = config or TabletopSegmenterConfig()
    n, h, w = masks.shape
    with np.errstate(invalid="ignore"):
        near_table = (height_m >= -cfg.table_distance_m) & (height_m <= cfg.min_height_m)
        low = height_m <= cfg.thin_seed_m
    if n == 0 or not near_table.any():
        return masks
    chroma, brightness = _chromaticity(observation.rgb)
    union = masks.any(axis=0)
    # beside an object's taller pixels lies its silhouette edge (mixed pixels), never a thin part of it; what
    # an object encloses (a nut's hole, a handle's loop) is the table seen through it, never a part lying out
    holes = np.zeros((h, w), bool)
    for k in range(n):
        holes |= binary_fill_holes(masks[k]) & ~masks[k]
    free = near_table & ~union & ~binary_dilation(union & ~low, iterations=2) & ~holes
    fx = float(observation.K[0, 0])
    depth = np.where(observation.valid_depth, observation.depth_m, np.nan)
    # a ring in another object's shadow is darker than the table: brighter than the ring is not yet brighter
    # than the table, so the lit table around the shadow never reads as a bright part
    lit_table = float(np.median(brightness[free])) if free.any() else 0.0
    differs = np.zeros((n, h, w), bool)
    steps = 0
    size = max(h, w)  # no ring or reach wider than the image (a near-zero depth would make them unbounded)
    for k in range(n):
        z = float(np.nanmedian(depth[masks[k]])) if np.isfinite(depth[masks[k]]).any() else np.nan
        if not np.isfinite(z) or z <= 0:
            continue
        inner, outer = (max(int(round(min(r * fx / z, size))), 1) for r in cfg.thin_ring_m)
        rows, cols = np.nonzero(masks[k])
        r0, r1 = max(rows.min() - outer - 1, 0), min(rows.max() + outer + 2, h)
        c0, c1 = max(cols.min() - outer - 1, 0), min(cols.max() + outer + 2, w)
        window = masks[k, r0:r1, c0:c1]
        ring = (binary_dilation(window, iterations=outer) & ~binary_dilation(window, iterations=inner)
                & free[r0:r1, c0:c1])
        if ring.sum() < 30:
            continue
        ring_chroma = chroma[r0:r1, c0:c1][ring]
        centre = np.median(ring_chroma, axis=0)
        spread = float(np.linalg.norm(1.4826 * np.median(np.abs(ring_chroma - centre), axis=0)))
        threshold = max(cfg.thin_chroma_k * spread, cfg.thin_chroma_min)
        table_brightness = max(float(np.median(brightness[r0:r1, c0:c1][ring])), lit_table)
        reach = int(math.ceil(min(cfg.thin_grow_m * fx / z, size)))  # growth stays within the box grown by this
        g0, g1 = max(rows.min() - reach, 0), min(rows.max() + reach + 1, h)
        e0, e1 = max(cols.min() - reach, 0), min(cols.max() + reach + 1, w)
        differs[k, g0:g1, e0:e1] = free[g0:g1, e0:e1] & (
            (np.linalg.norm(chroma[g0:g1, e0:e1] - centre, axis=-1) > threshold)
            | (brightness[g0:g1, e0:e1] > cfg.thin_brighter * table_brightness))
        ring_heights = height_m[r0:r1, c0:c1][ring]
        ring_heights = ring_heights[np.isfinite(ring_heights)]
        if cfg.thin_rise_m > 0 and len(ring_heights) >= 30:
            level = float(np.median(ring_heights))
            differs[k, g0:g1, e0:e1] |= _rises(height_m[g0:g1, e0:e1], free[g0:g1, e0:e1], level,
                                               _robust_spread(ring_heights - level), fx / z, cfg)
        steps = max(steps, reach)
    if not differs.any():
        return masks
    labels = np.zeros((h, w), np.int64)
    for k in range(n):
        labels[masks[k] & low] = k + 1
    candidates: NDArray[np.bool_] = np.asarray(differs.any(axis=0), bool)
    for _ in range(steps):
        reach = grey_dilation(labels, size=(3, 3))
        new = candidates & (labels == 0) & (reach > 0)
        if not new.any():
            break
        rows, cols = np.nonzero(new)
        accepted = differs[reach[rows, cols] - 1, rows, cols]
        if not accepted.any():
            break
        labels[rows[accepted], cols[accepted]] = reach[rows[accepted], cols[accepted]]
        candidates[rows[accepted], cols[accepted]] = False
    grown: NDArray[np.bool_] = masks | ((labels[None] == np.arange(1, n + 1)[:, None, None]) & free)
    return grown


def _robust_spread(values: NDArray[np.float64]) -> float:
    """Standard deviation estimated from the median absolute deviation (about zero) of ``values``."""
    return 1.4826 * float(np.median(np.abs(values))) if len(values) else 0.0


def _rises(height_m: NDArray[np.float64], free: NDArray[np.bool_], level_m: float | NDArray[np.float64],
           spread_m: float, px_per_m: float, cfg: TabletopSegmenterConfig) -> NDArray[np.bool_]:
    """Free table-band pixels whose neighbourhood stands above the local table: a thin part's rise.

    The mean height of the free pixels in a ``thin_rise_window_m`` window must exceed the table's
    level (a number, or one per pixel) by ``thin_rise_m`` and by ``thin_rise_k`` standard errors
    of such a mean (``spread_m``, the table's height noise, over the root of the window's pixel count).
    """
    side = max(int(round(cfg.thin_rise_window_m * px_per_m)), 3)
    usable = free & np.isfinite(height_m)
    weight = uniform_filter(usable.astype(np.float64), side, mode="constant")
    total = uniform_filter(np.where(usable, height_m, 0.0), side, mode="constant")
    count = weight * side * side
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / np.maximum(weight, 1e-12)
        needed = np.maximum(cfg.thin_rise_m, cfg.thin_rise_k * spread_m / np.sqrt(np.maximum(count, 1.0)))
        rises: NDArray[np.bool_] = (usable & (count >= 0.5 * side * side) & (mean - level_m >= needed)
                                    & (height_m > level_m))
    return rises


def find_flat_objects(observation: Observation, masks: NDArray[np.bool_], height_m: NDArray[np.float64],
                      config: TabletopSegmenterConfig | None = None) -> NDArray[np.bool_]:
    """Objects lying wholly within the table's height band, found by colour and confirmed by their rise.

    Stamped cutlery 2-3 mm thick never stands above ``min_height_m``, so the depth clusters
    miss it whole (:func:`grow_thin_parts` only extends an object that was found). Here each
    table pixel is compared with the local table colour: the mean chromaticity and brightness
    of the table pixels in a ``flat_window_m`` window around it (normalised box filters, a
    second pass without the pixels the first found different). Pixels whose chromaticity
    differs by more than ``thin_chroma_k`` robust deviations of the whole table's (and at
    least ``thin_chroma_min``), or that are brighter by ``thin_brighter``, form connected
    pieces. A piece is an object when it has ``min_object_pixels``, spans from
    ``flat_min_extent_m`` to ``flat_max_extent_m`` and its median height stands at least
    ``flat_min_rise_m`` above the table pixels around it: a printed pattern, a label or the
    grain of a wooden top changes the colour with no rise; a shadow is darker, not another
    colour. Pixels within 3 px of a found object are its silhouette edge, never a flat object.

    Parameters
    ----------
    observation : Observation
        The frame (``rgb``, depth, ``K``).
    masks : numpy.ndarray of bool, shape (N, H, W)
        The objects already found (never overlapped).
    height_m : numpy.ndarray of float, shape (H, W)
        Height of each pixel above the table plane, metres (NaN without valid depth).
    config : TabletopSegmenterConfig, optional

    Returns
    -------
    numpy.ndarray of bool, shape (M, H, W)
        One mask per flat object, largest first (M may be 0).
    """
    cfg = config or TabletopSegmenterConfig()
    h, w = observation.height, observation.width
    none = np.zeros((0, h, w), bool)
    with np.errstate(invalid="ignore"):
        near_table = (height_m >= -cfg.table_distance_m) & (height_m <= cfg.min_height_m)
    taken = masks.any(axis=0) if len(masks) else np.zeros((h, w), bool)
    free = near_table & ~binary_dilation(taken, iterations=3) if taken.any() else near_table
    if free.sum() < max(cfg.min_object_pixels, 100):
        return none
    depth = np.where(observation.valid_depth, observation.depth_m, np.nan)
    z_table = float(np.nanmedian(depth[free]))
    fx, fy = float(observation.K[0, 0]), float(observation.K[1, 1])
    if not np.isfinite(z_table) or z_table <= 0:
        return none
    window = int(np.clip(np.nan_to_num(cfg.flat_window_m * fx / z_table, nan=3.0), 3, max(h, w)))
    chroma, brightness = _chromaticity(observation.rgb)
    channels = np.concatenate([chroma, brightness[..., None]], axis=-1)
    weight = free.astype(np.float64)
    differs = np.zeros((h, w), bool)
    finite_height = np.isfinite(height_m)
    heights = np.where(finite_height, height_m, 0.0)
    for _ in range(2):
        total = uniform_filter(weight, window, mode="constant")
        support = total > 0.2
        local = np.stack([uniform_filter(channels[..., c] * weight, window, mode="constant")
                          for c in range(3)], axis=-1) / np.maximum(total, 1e-9)[..., None]
        distance = np.linalg.norm(chroma - local[..., :2], axis=-1)
        spread = _robust_spread(distance[free & ~differs])
        threshold = max(cfg.thin_chroma_k * spread, cfg.thin_chroma_min)
        found_now = free & support & ((distance > threshold) | (brightness > cfg.thin_brighter * local[..., 2]))
        if cfg.thin_rise_m > 0:  # a piece the table's colour (steel mirroring it) still rises: see grow_thin_parts
            height_weight = weight * finite_height
            height_total = uniform_filter(height_weight, window, mode="constant")
            level = uniform_filter(heights * height_weight, window, mode="constant") / np.maximum(height_total, 1e-9)
            height_support = height_total > 0.2
            table_pixels = free & ~differs & finite_height & height_support
            found_now |= height_support & support & _rises(
                height_m, free, level, _robust_spread((height_m - level)[table_pixels]), fx / z_table, cfg)
        differs = found_now
        weight = (free & ~differs).astype(np.float64)
    if differs.sum() < cfg.min_object_pixels:
        return none
    pieces, count = cc_label(binary_dilation(differs, iterations=1))
    pieces[~differs] = 0
    sizes = np.bincount(pieces.ravel(), minlength=count + 1)
    cx, cy = float(observation.K[0, 2]), float(observation.K[1, 2])
    pad = 7  # the ring of table pixels around a piece (below) lies within 6 px of it
    found: list[NDArray[np.bool_]] = []
    for k, box in enumerate(find_objects(pieces), start=1):
        if box is None or sizes[k] < cfg.min_object_pixels:
            continue
        r0, r1 = max(box[0].start - pad, 0), min(box[0].stop + pad, h)
        c0, c1 = max(box[1].start - pad, 0), min(box[1].stop + pad, w)
        piece = pieces[r0:r1, c0:c1] == k
        rows, cols = np.nonzero(piece)
        z = depth[r0:r1, c0:c1][piece]
        xyz = np.stack([(cols + c0 - cx) * z / fx, (rows + r0 - cy) * z / fy, z], axis=1)[np.isfinite(z)]
        if len(xyz) < cfg.min_object_pixels:
            continue
        centred = xyz - xyz.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        extent = float(np.ptp(centred @ axis))
        if not cfg.flat_min_extent_m <= extent <= cfg.flat_max_extent_m:
            continue
        local_free = free[r0:r1, c0:c1] & ~differs[r0:r1, c0:c1]
        around = binary_dilation(piece, iterations=6) & ~binary_dilation(piece, iterations=2) & local_free
        if around.sum() < 20:
            continue
        local_height = height_m[r0:r1, c0:c1]
        rise = float(np.nanmedian(local_height[piece]) - np.nanmedian(local_height[around]))
        if rise < cfg.flat_min_rise_m:
            continue
        mask = np.zeros((h, w), bool)
        mask[r0:r1, c0:c1] = piece
        found.append(mask)
    if not found:
        return none
    stacked = np.stack(found)
    order = np.argsort(-stacked.sum(axis=(1, 2)), kind="stable")
    result: NDArray[np.bool_] = stacked[order]
    return result


def _fill_invalid(mask: NDArray[np.bool_], invalid: NDArray[np.bool_], radius_px: int) -> NDArray[np.bool_]:
    """Add to ``mask`` the invalid-depth pixels it encloses (holes, speckle on shiny parts); valid pixels never."""
    grown = binary_fill_holes(binary_closing(mask, iterations=radius_px))
    return mask | (grown & invalid)


def _voxel_means(points: NDArray[np.float64], inverse: NDArray[np.int64], count: int) -> NDArray[np.float64]:
    sums = np.stack([np.bincount(inverse, weights=points[:, i], minlength=count) for i in range(3)], axis=1)
    return sums / np.bincount(inverse, minlength=count)[:, None]


class TabletopSegmenter:
    """The tabletop segmenter as a backend object.

    Parameters
    ----------
    config : TabletopSegmenterConfig, optional
    """

    name = "tabletop"
    #: The settings :func:`tograsp.backends.backend_instance` builds it from.
    config_type = TabletopSegmenterConfig

    def __init__(self, config: TabletopSegmenterConfig | None = None) -> None:
        self.config = config or TabletopSegmenterConfig()

    def segment(self, observation: Observation) -> TabletopSegmentation:
        """Object candidates of one observation."""
        return segment_tabletop(observation, self.config)


def _split_clusters(observation: Observation, pixels: NDArray[np.int64], points: NDArray[np.float64],
                    heights: NDArray[np.float64], labels: NDArray[np.int64], cfg: TabletopSegmenterConfig
                    ) -> NDArray[np.int64]:
    out = labels.copy()
    next_label = int(labels.max()) + 1
    depth = np.where(observation.valid_depth, observation.depth_m, 0.0).astype(np.float64)
    fx = float(observation.K[0, 0])
    for label in range(int(labels.max()) + 1):
        sel = np.flatnonzero(labels == label)
        if len(sel) < 2 * cfg.split_min_piece_px:
            continue
        sub = split_cluster(depth, pixels[sel], points[sel], heights[sel], fx, cfg)
        for k in range(1, int(sub.max()) + 1):
            out[sel[sub == k]] = next_label
            next_label += 1
    return out


def split_cluster(depth: NDArray[np.float64], pixels: NDArray[np.int64], points: NDArray[np.float64],
                  heights: NDArray[np.float64], fx: float, cfg: TabletopSegmenterConfig) -> NDArray[np.int64]:
    """Split one Euclidean cluster of touching objects into pieces, one per object.

    The cluster's depth image is cut where neighbouring pixels jump by more than
    ``split_jump_m`` (an occluding edge: the farther pixel is cut) and where the surface
    folds concavely (the box-smoothed inverse depth lies more than ``split_concavity``
    half-chords below the chord of its neighbours ``split_scale_px`` away, in four
    directions); the connected pieces of at least ``split_min_piece_px`` pixels seed a
    nearest-neighbour labelling of the rest. Pieces joined by enough continuous, convex
    contacts merge again (the convex connections of LCCP, Stein et al. 2014), and pieces that
    do not reach down to the table (a handle, a spout) join the neighbour they touch most.

    Parameters
    ----------
    depth : numpy.ndarray of float, shape (H, W)
        Depth image, metres, 0 where invalid.
    pixels : numpy.ndarray of int, shape (N, 2)
        (row, column) of the cluster's pixels.
    points : numpy.ndarray of float, shape (N, 3)
        Their points, metres (any one frame).
    heights : numpy.ndarray of float, shape (N,)
        Their heights above the table, metres.
    fx : float
        Focal length, pixels.
    cfg : TabletopSegmenterConfig

    Returns
    -------
    numpy.ndarray of int, shape (N,)
        Piece label 0..P-1 of each pixel (all 0 when the cluster is one object).
    """
    n = len(pixels)
    zero = np.zeros(n, np.int64)
    margin = cfg.split_scale_px + cfg.split_smooth_px + 2
    h, w = depth.shape
    v0, u0 = max(int(pixels[:, 0].min()) - margin, 0), max(int(pixels[:, 1].min()) - margin, 0)
    v1, u1 = min(int(pixels[:, 0].max()) + margin + 1, h), min(int(pixels[:, 1].max()) + margin + 1, w)
    pv, pu = pixels[:, 0] - v0, pixels[:, 1] - u0
    mask = np.zeros((v1 - v0, u1 - u0), bool)
    mask[pv, pu] = True
    z = np.where(mask, depth[v0:v1, u0:u1], 0.0)
    cut = np.zeros_like(mask)
    # depth jumps between 4-neighbours of the cluster
    for axis in (0, 1):
        a = np.diff(z, axis=axis)
        both = mask[:-1, :] & mask[1:, :] if axis == 0 else mask[:, :-1] & mask[:, 1:]
        far_second = both & (a > cfg.split_jump_m)  # the second pixel is the farther one: it is occluded
        far_first = both & (-a > cfg.split_jump_m)
        if axis == 0:
            cut[:-1, :] |= far_first
            cut[1:, :] |= far_second
        else:
            cut[:, :-1] |= far_first
            cut[:, 1:] |= far_second
    # concave folds: the smoothed inverse depth lies below the chord of its neighbours
    inv = np.where(mask, 1.0 / np.where(mask, z, 1.0), 0.0)
    size = 2 * cfg.split_smooth_px + 1
    weight = uniform_filter(mask.astype(float), size)
    smooth = np.where(mask, uniform_filter(inv, size) / np.maximum(weight, 1e-9), 0.0)
    s = cfg.split_scale_px
    concave = np.zeros(mask.shape)
    hh, ww = mask.shape
    for dv, du in ((0, 1), (1, 0), (1, 1), (1, -1)):
        ov, ou = dv * s, du * s
        # centre c = [s: -s]; left = c - o, right = c + o
        vs, us = slice(ov, hh - ov), slice(max(ou, -ou, 0), ww - max(ou, -ou, 0))
        lv, lu = slice(0, hh - 2 * ov), slice(max(ou, -ou, 0) - ou, ww - max(ou, -ou, 0) - ou)
        rv, ru = slice(2 * ov, hh), slice(max(ou, -ou, 0) + ou, ww - max(ou, -ou, 0) + ou)
        ok = mask[vs, us] & mask[lv, lu] & mask[rv, ru]
        c = smooth[vs, us]
        valley = (smooth[lv, lu] + smooth[rv, ru] - 2 * c) / 2  # inverse-depth sagitta, > 0 in a valley
        zc = np.where(ok, 1.0 / np.maximum(c, 1e-9), 0.0)
        ratio = np.where(ok, valley * zc * zc / (s * np.maximum(zc, 1e-9) / fx), 0.0)
        concave[vs, us] = np.maximum(concave[vs, us], ratio)
    cut |= mask & (concave > cfg.split_concavity)
    comp, count = cc_label(mask & ~cut)
    if count < 2:
        return zero
    sizes = np.bincount(comp.ravel(), minlength=count + 1)
    big = [k for k in range(1, count + 1) if sizes[k] >= cfg.split_min_piece_px]
    if len(big) < 2:
        return zero
    piece_of_pixel = comp[pv, pu]
    seeds = np.isin(piece_of_pixel, big)
    seed_index = {k: i for i, k in enumerate(big)}
    lab = np.full(n, -1, np.int64)
    lab[seeds] = [seed_index[k] for k in piece_of_pixel[seeds]]
    tree = cKDTree(points[seeds])
    _, nearest = tree.query(points[~seeds])
    lab[~seeds] = lab[seeds][nearest]
    # merge pieces joined by continuous, non-concave surface (LCCP's convex connections)
    img = np.full(mask.shape, -1, np.int64)
    img[pv, pu] = lab
    pts = np.zeros(mask.shape + (3,))
    pts[pv, pu] = points
    hmap = np.full(mask.shape, np.inf)
    hmap[pv, pu] = heights
    p = int(lab.max()) + 1
    contacts = np.zeros((p, p))
    convex = np.zeros((p, p))
    for dv, du in ((0, 1), (1, 0), (1, 1), (1, -1)):
        sa = (slice(0, mask.shape[0] - dv), slice(max(-du, 0), mask.shape[1] - max(du, 0)))
        sb = (slice(dv, mask.shape[0]), slice(max(du, 0), mask.shape[1] - max(-du, 0)))
        la, lb = img[sa], img[sb]
        pair = (la >= 0) & (lb >= 0) & (la != lb)
        if not pair.any():
            continue
        dist = np.linalg.norm(pts[sa][pair] - pts[sb][pair], axis=1)
        near = dist < cfg.split_jump_m
        flat = near & (np.maximum(concave[sa][pair], concave[sb][pair]) < cfg.split_concavity)
        ia, ib = la[pair], lb[pair]
        np.add.at(contacts, (ia, ib), near)
        np.add.at(convex, (ia, ib), flat)
    contacts, convex = contacts + contacts.T, convex + convex.T
    parent = list(range(p))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i in range(p):
        for j in range(i + 1, p):
            if convex[i, j] >= cfg.split_min_convex_px and convex[i, j] >= cfg.split_convex_fraction * contacts[i, j]:
                parent[find(i)] = find(j)
    roots = np.array([find(i) for i in range(p)])
    _, lab = np.unique(roots[lab], return_inverse=True)
    lab = lab.reshape(-1)
    # pieces that do not reach down to the table are parts of their neighbours (handles, spouts)
    valid = depth[v0:v1, u0:u1] > 0
    done: set[int] = set()
    while int(lab.max()) >= 1:
        p = int(lab.max()) + 1
        img[pv, pu] = lab
        sizes = np.bincount(lab, minlength=p)
        low = np.array([np.percentile(heights[lab == k], 2) for k in range(p)])
        floating = [int(k) for k in np.argsort(-low) if low[k] > cfg.split_ground_m and int(k) not in done]
        if not floating:
            break
        k = floating[0]
        own = img == k
        ring = binary_dilation(own, iterations=2) & ~own & valid
        others = img[ring]
        touching = np.bincount(others[others >= 0], minlength=p)
        touching[k] = 0
        target = int(np.argmax(touching))
        if touching[target] == 0 or sizes[k] > cfg.split_part_fraction * sizes[target]:
            done.add(k)
            continue
        lab[lab == k] = target
        _, lab = np.unique(lab, return_inverse=True)
        lab = lab.reshape(-1)
        done = set()
    return lab
