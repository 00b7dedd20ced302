"""``sam-parts``: SAM part candidates inside an object mask (the Semantic-SAM-like proposer of Hi-RAGrasp 2.2).

For one object mask (Set-of-Marks' part stage):

1. the image is cropped to the mask's bounding box grown by ``crop_margin`` (SAM then sees
   the object at its full input resolution) and embedded once;
2. a ``points_per_side`` x ``points_per_side`` grid over the mask's bounding box gives the
   point prompts that fall on the mask (up to ``max_points``, evenly spread; a thin mask
   too sparse for the grid is sampled on its own pixels);
3. each point yields SAM's three nested masks (multimask output: whole, part, subpart);
   a mask is kept when SAM's predicted IoU is at least ``pred_iou_threshold`` and its
   stability score at least ``stability_threshold``; it is clipped to the object mask and
   kept when it covers between ``min_part_fraction`` and ``max_part_fraction`` of it with at
   least ``parts.min_part_points`` valid-depth pixels;
4. greedy non-maximum suppression on mask IoU (``nms_iou``) keeps the ``max_parts`` best
   (score = predicted IoU x stability);
5. each part is labelled with the **geometric part cue** (:mod:`tograsp.perception.parts`,
   computed on the same mask) that it mostly lies in (share of its valid pixels at least
   ``label_overlap``), e.g. ``"handle-like protrusion"`` or ``"narrow thin end"``, so the
   reasoner's cue matching and Set-of-Marks work unchanged; otherwise ``"segment N"``.

When no SAM mask survives, the geometric cues' own candidates are returned
(``geometric_fallback``) and :attr:`SamParts.fallback_reason` says why (the pipeline records it).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, describe
from tograsp.core.geometry import transform_points
from tograsp.core.observation import Observation
from tograsp.core.records import Candidates
from tograsp.perception.learned.loading import check_common, check_count, check_fraction
from tograsp.perception.learned.processing import mask_nms
from tograsp.perception.learned.sam import SamPredictor
from tograsp.perception.parts import GeometricParts, PartCue, PartsConfig, geometric_parts

__all__ = ["SamPartsConfig", "SamParts", "SamPartProposer", "grid_points"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SamPartsConfig:
    """Settings of the ``sam-parts`` part proposer (TOML: ``[backend_options.sam-parts]``).

    Attributes
    ----------
    sam_dir : str or None
        SAM's folder (``save_pretrained`` of ``facebook/sam-vit-base``); None:
        ``$TOGRASP_MODELS_DIR/sam-vit-base`` (root ``~/.cache/tograsp/models``).
    device : str
        Torch device (``"cpu"``).
    points_per_side : int
        Grid of point prompts over the object's bounding box, per side (>= 1).
    max_points : int
        Most point prompts (evenly spread over the grid points on the mask).
    pred_iou_threshold : float
        Least SAM-predicted IoU of a kept mask, in [0, 1] (SAM's automatic mask generator uses 0.88).
    stability_threshold : float
        Least stability score, in [0, 1] (the generator uses 0.95).
    stability_offset : float
        Logit offset of the stability score's two thresholds (1.0 as SAM).
    mask_threshold : float
        SAM's logit threshold of a mask pixel.
    nms_iou : float
        Masks overlapping a better one by more than this IoU are dropped, in (0, 1] (SAM: 0.7).
    min_part_fraction, max_part_fraction : float
        A part covers at least / at most this share of the object's pixels (a larger one is the
        whole object, not a part), in [0, 1].
    max_parts : int
        Most part candidates.
    crop_margin : float
        The crop around the object's bounding box grows by this share of its size on each side (>= 0).
    label_overlap : float
        Share of a part's valid pixels inside a geometric cue's mask for it to take that cue's
        label, in (0, 1].
    geometric_fallback : bool
        With no surviving SAM mask, return the geometric cues' candidates (True) or none.
    num_threads : int or None
        Torch intra-op threads during a call; None leaves torch's.
    parts : PartsConfig
        The geometric cues that label the parts (and the object's shape reading); its
        ``first_id`` numbers the candidates and ``min_part_points`` is the least number of
        valid-depth pixels of a part.
    """

    sam_dir: str | None = None
    device: str = "cpu"
    points_per_side: int = 8
    max_points: int = 32
    pred_iou_threshold: float = 0.7
    stability_threshold: float = 0.8
    stability_offset: float = 1.0
    mask_threshold: float = 0.0
    nms_iou: float = 0.7
    min_part_fraction: float = 0.03
    max_part_fraction: float = 0.9
    max_parts: int = 8
    crop_margin: float = 0.25
    label_overlap: float = 0.5
    geometric_fallback: bool = True
    num_threads: int | None = None
    parts: PartsConfig = field(default_factory=PartsConfig)

    def __post_init__(self) -> None:
        owner = "SamPartsConfig"
        check_common(self.device, self.num_threads, owner)
        for name in ("points_per_side", "max_points", "max_parts"):
            check_count(getattr(self, name), f"{owner}.{name}")
        for name in ("pred_iou_threshold", "stability_threshold", "min_part_fraction", "max_part_fraction"):
            check_fraction(getattr(self, name), f"{owner}.{name}")
        for name in ("nms_iou", "label_overlap"):
            check_fraction(getattr(self, name), f"{owner}.{name}", low_open=True)
        if self.min_part_fraction >= self.max_part_fraction:
            raise ConfigError(describe(f"{owner}.min_part_fraction/max_part_fraction", "min < max",
                                       (self.min_part_fraction, self.max_part_fraction)))
        for name in ("stability_offset", "crop_margin"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(describe(f"{owner}.{name}", "a finite number >= 0", value))
        if not np.isfinite(self.mask_threshold):
            raise ConfigError(describe(f"{owner}.mask_threshold", "a finite logit", self.mask_threshold))


@dataclass(frozen=True, eq=False)
class SamParts(GeometricParts):
    """:class:`~tograsp.perception.parts.GeometricParts` made by SAM, with the fallback (if any).

    Attributes
    ----------
    fallback_reason : str or None
        Why the candidates are the geometric cues' (or none); None when they are SAM's.
    prompts : int
        Point prompts decoded.
    """

    fallback_reason: str | None = None
    prompts: int = 0


def grid_points(mask: NDArray[np.bool_], points_per_side: int, max_points: int) -> NDArray[np.int64]:
    """``(N, 2)`` pixel points ``(x, y)`` of a grid over ``mask``'s bounding box that fall on the mask.

    A mask too thin for the grid is sampled on its own pixels; at most ``max_points``
    points, evenly spread (deterministic).
    """
    v, u = np.nonzero(mask)
    if not len(u):
        return np.zeros((0, 2), np.int64)
    n = int(points_per_side)
    us = np.floor(u.min() + (np.arange(n) + 0.5) * (u.max() - u.min() + 1) / n).astype(np.int64)
    vs = np.floor(v.min() + (np.arange(n) + 0.5) * (v.max() - v.min() + 1) / n).astype(np.int64)
    gu, gv = np.meshgrid(us, vs)
    on = mask[gv.ravel(), gu.ravel()]
    points = np.stack([gu.ravel()[on], gv.ravel()[on]], axis=1)
    if len(points) < min(n, max_points):  # thin mask: its own pixels, evenly along their order
        take = np.unique(np.linspace(0, len(u) - 1, min(len(u), min(n * n, max_points))).round().astype(np.int64))
        points = np.stack([u[take], v[take]], axis=1)
    if len(points) > max_points:
        points = points[np.unique(np.linspace(0, len(points) - 1, max_points).round().astype(np.int64))]
    return points.astype(np.int64)


def _crop_box(mask: NDArray[np.bool_], margin: float) -> tuple[int, int, int, int]:
    """``(v0, v1, u0, u1)`` (end exclusive) of the mask's bounding box grown by ``margin`` of its size."""
    v, u = np.nonzero(mask)
    h, w = mask.shape
    dv, du = (v.max() - v.min() + 1) * margin, (u.max() - u.min() + 1) * margin
    return (max(0, int(v.min() - dv)), min(h, int(np.ceil(v.max() + 1 + dv))),
            max(0, int(u.min() - du)), min(w, int(np.ceil(u.max() + 1 + du))))


def _plan_minor_extent(xy: NDArray[np.float64]) -> float:
    """5th-95th percentile extent of plan points across their principal axis (metres)."""
    if len(xy) < 3:
        return 0.0
    centred = xy - xy.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov(centred.T))
    across = centred @ vecs[:, 0]
    low, high = np.percentile(across, [5, 95])
    return float(high - low)


class SamPartProposer:
    """The ``sam-parts`` part proposer (see the module docstring).

    Parameters
    ----------
    config : SamPartsConfig, optional
    """

    name = "sam-parts"
    config_type = SamPartsConfig

    def __init__(self, config: SamPartsConfig | None = None) -> None:
        self.config = config or SamPartsConfig()
        if not isinstance(self.config, SamPartsConfig):
            raise ConfigError(describe("config", "a SamPartsConfig", type(self.config).__name__))
        self.sam = SamPredictor(self.config.sam_dir, self.config.device, "sam_dir", self.config.num_threads)

    def load(self) -> None:
        """Load SAM now (raises BackendUnavailableError naming what to install or download)."""
        self.sam.load()

    def propose_parts(self, observation: Observation, object_mask: NDArray[np.bool_], table_z_m: float) -> SamParts:
        """Numbered SAM part candidates of the object in ``object_mask``, labelled with the geometric cues.

        Parameters
        ----------
        observation : Observation
        object_mask : numpy.ndarray of bool, shape (H, W)
        table_z_m : float
            Height of the table in the base frame, metres.

        Returns
        -------
        SamParts

        Raises
        ------
        InputError
            If the mask holds fewer than ``3 * parts.min_part_points`` valid depth points (as the geometric cues).
        """
        cfg = self.config
        geometric = geometric_parts(observation, object_mask, table_z_m, cfg.parts)
        mask = observation.check_mask(object_mask)
        v0, v1, u0, u1 = _crop_box(mask, cfg.crop_margin)
        crop_mask = mask[v0:v1, u0:u1]
        points = grid_points(crop_mask, cfg.points_per_side, cfg.max_points)
        embedding = self.sam.embed(np.ascontiguousarray(observation.rgb[v0:v1, u0:u1]))
        decoded = self.sam.predict(embedding, points_xy=points.astype(np.float64), multimask=True,
                                   mask_threshold=cfg.mask_threshold, stability_offset=cfg.stability_offset)
        masks = decoded.masks.reshape((-1,) + crop_mask.shape) & crop_mask
        iou = decoded.predicted_iou.reshape(-1)
        stability = decoded.stability.reshape(-1)
        valid = observation.valid_depth[v0:v1, u0:u1]
        area = masks.reshape(len(masks), -1).sum(axis=1)
        object_area = max(int(crop_mask.sum()), 1)
        share = area / object_area
        keep = ((iou >= cfg.pred_iou_threshold) & (stability >= cfg.stability_threshold)
                & (share >= cfg.min_part_fraction) & (share <= cfg.max_part_fraction)
                & ((masks & valid).reshape(len(masks), -1).sum(axis=1) >= cfg.parts.min_part_points))
        index = np.flatnonzero(keep)
        scores = np.clip(iou[index], 0.0, 1.0) * np.clip(stability[index], 0.0, 1.0)
        order = index[mask_nms(masks[index], scores, cfg.nms_iou)][: cfg.max_parts] if len(index) else index
        if not len(order):
            return self._fall_back(geometric, len(points), f"SAM kept none of the {len(masks)} masks of its "
                                   f"{len(points)} point prompts (predicted IoU >= {cfg.pred_iou_threshold}, "
                                   f"stability >= {cfg.stability_threshold}, {cfg.min_part_fraction:.0%}-"
                                   f"{cfg.max_part_fraction:.0%} of the object)")
        full = np.zeros((len(order),) + mask.shape, bool)
        full[:, v0:v1, u0:u1] = masks[order]
        part_scores = np.clip(iou[order], 0.0, 1.0) * np.clip(stability[order], 0.0, 1.0)
        labels, cues = self._label(observation, full, geometric, table_z_m)
        candidates = Candidates(full, labels, part_scores, ("sam-parts",) * len(order), first_id=cfg.parts.first_id,
                                kind="part")
        logger.info("sam-parts: %d part(s) from %d point prompt(s): %s", len(order), len(points), list(labels))
        return SamParts(candidates, tuple(cues), geometric.shape, geometric.height_m, geometric.elongation,
                        geometric.reading, None, len(points))

    def _label(self, observation: Observation, masks: NDArray[np.bool_], geometric: GeometricParts,
               table_z_m: float) -> tuple[tuple[str, ...], list[PartCue]]:
        """Cue labels (or ``"segment N"``) and measured cues of the parts."""
        valid = observation.valid_depth
        cue_masks = geometric.candidates.masks
        labels: list[str] = []
        cues: list[PartCue] = []
        unnamed = 0
        for mask in masks:
            held = mask & valid
            count = max(int(held.sum()), 1)
            shares = (cue_masks & held).reshape(len(cue_masks), -1).sum(axis=1) / count if len(cue_masks) else \
                np.zeros(0)
            _, points = observation.points_cam(held)
            base = transform_points(observation.T_base_from_cam, points) if len(points) else np.zeros((0, 3))
            heights = base[:, 2] - float(table_z_m)
            height = float(np.percentile(heights, 95)) if len(heights) else 0.0
            extent = _plan_minor_extent(base[:, :2])
            if len(shares) and shares.max() >= self.config.label_overlap:
                cue = geometric.cues[int(np.argmax(shares))]
                label, tags = cue.label, cue.tags
            else:
                unnamed += 1
                label, tags = f"segment {unnamed}", ("segment",)
            labels.append(label)
            cues.append(PartCue(label, tags, extent, height, int(len(points))))
        return tuple(labels), cues

    def _fall_back(self, geometric: GeometricParts, prompts: int, why: str) -> SamParts:
        if self.config.geometric_fallback:
            reason = f"sam-parts: {why}; the geometric cues' {len(geometric.candidates)} candidate(s) instead"
            candidates, cues = geometric.candidates, geometric.cues
        else:
            reason = f"sam-parts: {why}; no part candidates (fallback off)"
            candidates = Candidates(np.zeros((0,) + geometric.candidates.masks.shape[1:], bool), (), np.zeros(0), (),
                                    first_id=self.config.parts.first_id, kind="part")
            cues = ()
        logger.warning("%s", reason)
        return SamParts(candidates, tuple(cues), geometric.shape, geometric.height_m, geometric.elongation,
                        geometric.reading, reason, prompts)
