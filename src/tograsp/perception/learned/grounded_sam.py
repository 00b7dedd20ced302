"""``grounded-sam``: object candidates from an open-vocabulary detector and SAM (Hi-RAGrasp 2.1's GroundedSAM).

For one observation and the name of the target object (the parsed task's
``target_object``):

1. the table plane is found as the ``tabletop`` segmenter finds it (RANSAC; its clusters
   are kept as the fallback);
2. the detector (``owlv2`` or ``grounding-dino``, :mod:`~tograsp.perception.learned.detection`)
   boxes the object in the RGB image;
3. each box prompts SAM (:class:`~tograsp.perception.learned.sam.SamPredictor`); the mask is
   clipped to the box grown by ``box_margin_px`` and loses the pixels whose depth lies on the
   table plane; masks with fewer than ``min_object_pixels`` valid-depth pixels are dropped and
   near-duplicates (mask IoU above ``dedup_iou``) merged into the better-scored one;
4. the masks are numbered object candidates (``kind="object"``, best detector score first,
   labelled with the object name, method ``"grounded-sam:<detector>+sam"``).

When there is no object name (the instruction was not parsed before this stage), the detector
finds nothing above its threshold, or no SAM mask survives, the tabletop segmenter's
candidates are returned instead and :attr:`GroundedSegmentation.fallback_reason` says why; the
pipeline records it in the ``objects`` stage. A missing model folder or package is an error
(:class:`~tograsp.core.errors.BackendUnavailableError`), never a silent fallback.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, describe
from tograsp.core.observation import Observation
from tograsp.core.records import Candidates
from tograsp.perception.learned.detection import (
    Detections,
    GroundingDinoDetector,
    GroundingDinoDetectorConfig,
    OpenVocabularyDetector,
    Owlv2Detector,
    Owlv2DetectorConfig,
)
from tograsp.perception.learned.loading import check_common, check_count, check_fraction
from tograsp.perception.learned.processing import mask_nms
from tograsp.perception.learned.sam import SamPredictor
from tograsp.perception.tabletop import TabletopSegmentation, TabletopSegmenterConfig, segment_tabletop

__all__ = ["GroundedSamConfig", "GroundedSegmentation", "GroundedSamSegmenter", "box_mask"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class GroundedSamConfig:
    """Settings of the ``grounded-sam`` object segmenter (TOML: ``[backend_options.grounded-sam]``).

    Attributes
    ----------
    detector : {"owlv2", "grounding-dino"}
        The open-vocabulary detector.
    detector_dir : str or None
        The detector's folder (``save_pretrained`` of its model and tokenizer); None: its
        default folder under ``$TOGRASP_MODELS_DIR`` (``owlv2-base-patch16-ensemble`` or
        ``grounding-dino-tiny``; root ``~/.cache/tograsp/models``).
    sam_dir : str or None
        SAM's folder; None: ``$TOGRASP_MODELS_DIR/sam-vit-base``.
    device : str
        Torch device of both models (``"cpu"``).
    box_threshold : float or None
        The detector's score threshold in [0, 1]; None: its own default (OWLv2 0.1,
        Grounding DINO 0.35).
    text_threshold : float
        Grounding DINO's word-token threshold, in [0, 1].
    detector_nms_iou : float
        IoU above which the detector's worse overlapping box is dropped, in (0, 1].
    max_objects : int
        Most boxes (and so candidates) kept, best first.
    query_template : str
        OWLv2's prompt around the object name (``{}``).
    shortest_edge, longest_edge : int
        Grounding DINO's resize rule.
    multimask : bool
        False: SAM's single mask per box (its advice for an unambiguous prompt); True: the
        best of three by SAM's predicted IoU.
    mask_threshold : float
        SAM's logit threshold of a mask pixel.
    box_margin_px : int or None
        The mask is clipped to its box grown by this many pixels; None: not clipped.
    drop_table_pixels : bool
        Remove the mask's pixels whose depth lies on the table plane (a mask that leaks onto
        the table).
    min_object_pixels : int
        Masks with fewer valid-depth pixels are dropped.
    dedup_iou : float
        Masks overlapping a better-scored one by more than this IoU are dropped, in (0, 1].
    fallback : bool
        When nothing is found, return the tabletop candidates (True) or none (False); the
        reason is recorded either way.
    num_threads : int or None
        Torch intra-op threads during a call; None leaves torch's.
    tabletop : TabletopSegmenterConfig
        The table plane fit and the fallback's clustering.
    """

    detector: Literal["owlv2", "grounding-dino"] = "owlv2"
    detector_dir: str | None = None
    sam_dir: str | None = None
    device: str = "cpu"
    box_threshold: float | None = None
    text_threshold: float = 0.25
    detector_nms_iou: float = 0.5
    max_objects: int = 5
    query_template: str = "a photo of a {}"
    shortest_edge: int = 800
    longest_edge: int = 1333
    multimask: bool = False
    mask_threshold: float = 0.0
    box_margin_px: int | None = 8
    drop_table_pixels: bool = True
    min_object_pixels: int = 150
    dedup_iou: float = 0.8
    fallback: bool = True
    num_threads: int | None = None
    tabletop: TabletopSegmenterConfig = field(default_factory=TabletopSegmenterConfig)

    def __post_init__(self) -> None:
        owner = "GroundedSamConfig"
        if self.detector not in ("owlv2", "grounding-dino"):
            raise ConfigError(describe(f"{owner}.detector", "'owlv2' or 'grounding-dino'", repr(self.detector)))
        check_common(self.device, self.num_threads, owner)
        if self.box_threshold is not None:
            check_fraction(self.box_threshold, f"{owner}.box_threshold")
        check_fraction(self.text_threshold, f"{owner}.text_threshold")
        check_fraction(self.detector_nms_iou, f"{owner}.detector_nms_iou", low_open=True)
        check_fraction(self.dedup_iou, f"{owner}.dedup_iou", low_open=True)
        check_count(self.max_objects, f"{owner}.max_objects")
        check_count(self.min_object_pixels, f"{owner}.min_object_pixels")
        if self.box_margin_px is not None:
            check_count(self.box_margin_px, f"{owner}.box_margin_px", 0)
        if not np.isfinite(self.mask_threshold):
            raise ConfigError(describe(f"{owner}.mask_threshold", "a finite logit", self.mask_threshold))
        self.detector_config()  # the detector's own checks

    def detector_config(self) -> Owlv2DetectorConfig | GroundingDinoDetectorConfig:
        """The detector's own settings, from these."""
        if self.detector == "owlv2":
            return Owlv2DetectorConfig(
                model_dir=self.detector_dir, device=self.device, nms_iou=self.detector_nms_iou,
                max_detections=self.max_objects, query_template=self.query_template, num_threads=self.num_threads,
                **({} if self.box_threshold is None else {"score_threshold": self.box_threshold}))
        return GroundingDinoDetectorConfig(
            model_dir=self.detector_dir, device=self.device, text_threshold=self.text_threshold,
            nms_iou=self.detector_nms_iou, max_detections=self.max_objects, shortest_edge=self.shortest_edge,
            longest_edge=self.longest_edge, num_threads=self.num_threads,
            **({} if self.box_threshold is None else {"box_threshold": self.box_threshold}))


@dataclass(frozen=True, eq=False)
class GroundedSegmentation(TabletopSegmentation):
    """A :class:`~tograsp.perception.tabletop.TabletopSegmentation` with what the detector found.

    Attributes
    ----------
    detections : Detections or None
        The detector's boxes (None when it was not asked: no object name).
    fallback_reason : str or None
        Why the candidates are the tabletop segmenter's (or none), in words; None when they are SAM's.
    source : str
        Who made the candidates: ``"grounded-sam"``, ``"tabletop"`` (the fallback) or ``"none"``
        (nothing found and ``fallback`` off).
    """

    detections: Detections | None = None
    fallback_reason: str | None = None
    source: str = "grounded-sam"


def box_mask(box_xyxy: NDArray[np.floating], shape: tuple[int, int], margin_px: int = 0) -> NDArray[np.bool_]:
    """(H, W) mask of the pixels whose centre lies in the box grown by ``margin_px``."""
    h, w = shape
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    cols = np.arange(w) + 0.5
    rows = np.arange(h) + 0.5
    in_x = (cols >= x0 - margin_px) & (cols <= x1 + margin_px)
    in_y = (rows >= y0 - margin_px) & (rows <= y1 + margin_px)
    mask: NDArray[np.bool_] = in_y[:, None] & in_x[None, :]
    return mask


class GroundedSamSegmenter:
    """The ``grounded-sam`` object segmenter (see the module docstring).

    Models load on the first :meth:`segment` (or :meth:`load`), once per instance; through
    :func:`tograsp.backends.backend_instance` one instance per configuration serves the process.

    Parameters
    ----------
    config : GroundedSamConfig, optional
    """

    name = "grounded-sam"
    config_type = GroundedSamConfig
    #: The pipeline passes the parsed target object's name to :meth:`segment` as ``query``.
    takes_query = True

    def __init__(self, config: GroundedSamConfig | None = None) -> None:
        self.config = config or GroundedSamConfig()
        if not isinstance(self.config, GroundedSamConfig):
            raise ConfigError(describe("config", "a GroundedSamConfig", type(self.config).__name__))
        detector_config = self.config.detector_config()
        self.detector: OpenVocabularyDetector = (
            Owlv2Detector(detector_config, "detector_dir") if isinstance(detector_config, Owlv2DetectorConfig)
            else GroundingDinoDetector(detector_config, "detector_dir"))
        self.sam = SamPredictor(self.config.sam_dir, self.config.device, "sam_dir", self.config.num_threads)

    def load(self) -> None:
        """Load the detector and SAM now.

        Raises
        ------
        BackendUnavailableError
            Without torch/transformers or a model folder (the message says what to install or download).
        """
        load = getattr(self.detector, "load", None)
        if load is not None:
            load()
        self.sam.load()

    def segment(self, observation: Observation, query: str | None = None) -> GroundedSegmentation:
        """Object candidates of ``query`` in one observation (the tabletop's, recorded, when none are found).

        Parameters
        ----------
        observation : Observation
        query : str or None
            The object's name (``"mug"``); None or empty: the tabletop candidates, with the reason.

        Returns
        -------
        GroundedSegmentation
        """
        cfg = self.config
        base = segment_tabletop(observation, cfg.tabletop)
        text = (query or "").strip()
        if not text:
            return self._fall_back(base, None, "no object name to look for (the instruction was not parsed before "
                                               "the objects stage)")
        detections = self.detector.detect(observation.rgb, text)
        if len(detections) == 0:
            return self._fall_back(base, detections, f"{detections.detector} found no {text!r} scoring >= "
                                                     f"{detections.threshold:.2f} (best {detections.best_score:.2f})")
        candidates = self._masks(observation, base, detections)
        if candidates is None:
            return self._fall_back(base, detections, f"SAM's masks of the {len(detections)} {detections.detector} "
                                                     f"box(es) of {text!r} held fewer than {cfg.min_object_pixels} "
                                                     "valid depth pixels off the table each")
        logger.info("grounded-sam: %d candidate(s) of %r", len(candidates), text)
        return GroundedSegmentation(candidates, base.table, base.above_table, detections, None, "grounded-sam")

    def _masks(self, observation: Observation, base: TabletopSegmentation, detections: Detections
               ) -> Candidates | None:
        cfg = self.config
        embedding = self.sam.embed(observation.rgb)
        decoded = self.sam.predict(embedding, boxes_xyxy=detections.boxes_xyxy, multimask=cfg.multimask,
                                   mask_threshold=cfg.mask_threshold)
        best = np.argmax(decoded.predicted_iou, axis=1)
        masks = decoded.masks[np.arange(len(best)), best]
        shape = (observation.height, observation.width)
        valid = observation.valid_depth
        on_table = (valid & ~base.above_table) if (cfg.drop_table_pixels and base.table is not None) else \
            np.zeros(shape, bool)
        kept, scores = [], []
        for box, score, mask in zip(detections.boxes_xyxy, detections.scores, masks, strict=True):
            m = mask & ~on_table
            if cfg.box_margin_px is not None:
                m &= box_mask(box, shape, cfg.box_margin_px)
            if int((m & valid).sum()) >= cfg.min_object_pixels:
                kept.append(m)
                scores.append(float(score))
        if not kept:
            return None
        stack, score_arr = np.stack(kept), np.asarray(scores)
        order = mask_nms(stack, score_arr, cfg.dedup_iou)
        n = len(order)
        method = f"grounded-sam:{detections.detector}+sam"
        return Candidates(stack[order], (detections.query,) * n, np.clip(score_arr[order], 0.0, 1.0), (method,) * n,
                          kind="object")

    def _fall_back(self, base: TabletopSegmentation, detections: Detections | None, why: str
                   ) -> GroundedSegmentation:
        if self.config.fallback:
            reason = f"grounded-sam: {why}; the tabletop segmenter's {len(base.objects)} candidate(s) instead"
            objects, source = base.objects, "tabletop"
        else:
            reason = f"grounded-sam: {why}; no candidates (fallback off)"
            objects = Candidates(np.zeros((0,) + base.above_table.shape, bool), (), np.zeros(0), (), kind="object")
            source = "none"
        logger.warning("%s", reason)
        return GroundedSegmentation(objects, base.table, base.above_table, detections, reason, source)
