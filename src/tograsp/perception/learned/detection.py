"""Open-vocabulary object detectors from local folders: OWLv2 and Grounding DINO (``transformers``).

A detector takes an RGB image and the name of the object to find (the parsed target
object, ``"mug"``) and returns :class:`Detections`: pixel boxes with scores, best first,
after the score threshold and box non-maximum suppression. Both follow their model cards:

* **OWLv2** (:class:`Owlv2Detector`): the query is put in the CLIP prompt template
  ``"a photo of a {}"``, tokenised to the text tower's 16 positions; the image is padded
  to a square, resized and CLIP-normalised (:func:`~.processing.owlv2_pixels`); each image
  patch predicts one box, scored ``sigmoid(logit)`` against the query; boxes are relative
  to the padded square.
* **Grounding DINO** (:class:`GroundingDinoDetector`): the caption is the lower-cased query
  ending with ``"."``, tokenised by the checkpoint's BERT tokenizer; the image is resized
  (shorter side 800, longer at most 1333) and ImageNet-normalised; each of the 900 queries
  predicts a box whose score is its largest token probability (``box_threshold``); as in
  the original ``predict``, a box is kept only if one of the caption's word tokens (not
  ``[CLS]``, ``[SEP]`` or ``"."``) passes ``text_threshold``.

Preprocessing is :mod:`tograsp.perception.learned.processing` (numpy, no torchvision); only the
tokenizer comes from ``transformers`` (``AutoTokenizer``, never a processor). Models are
loaded lazily, once per detector, from local files only.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.perception.learned.loading import (
    check_common,
    check_count,
    check_fraction,
    load_model,
    load_tokenizer,
    torch_threads,
)
from tograsp.perception.learned.processing import (
    box_nms,
    grounding_dino_caption,
    grounding_dino_pixels,
    owlv2_boxes_to_pixels,
    owlv2_pixels,
    relative_boxes_to_pixels,
)

__all__ = [
    "Detections",
    "OpenVocabularyDetector",
    "Owlv2DetectorConfig",
    "Owlv2Detector",
    "GroundingDinoDetectorConfig",
    "GroundingDinoDetector",
    "DETECTORS",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Detections:
    """Boxes of one object name in one image, best first.

    Attributes
    ----------
    boxes_xyxy : numpy.ndarray of float64, shape (N, 4)
        ``(x0, y0, x1, y1)`` in pixels of the input image (x along columns, y along rows),
        inside ``[0, W] x [0, H]``.
    scores : numpy.ndarray of float64, shape (N,)
        Detector confidence in [0, 1], descending.
    query : str
        The object name that was looked for.
    detector : str
        ``"owlv2"`` or ``"grounding-dino"``.
    image_hw : tuple of int
        ``(H, W)`` of the input image.
    threshold : float
        The score threshold that was applied.
    best_score : float
        The best score before the threshold (0 when the model predicted nothing), so a
        caller can say how far the best miss was.
    """

    boxes_xyxy: NDArray[np.float64]
    scores: NDArray[np.float64]
    query: str
    detector: str
    image_hw: tuple[int, int]
    threshold: float
    best_score: float

    def __post_init__(self) -> None:
        boxes = np.asarray(self.boxes_xyxy, np.float64)
        scores = np.asarray(self.scores, np.float64)
        if boxes.ndim != 2 or boxes.shape[1] != 4 or scores.shape != (len(boxes),):
            raise InputError(describe("Detections", "boxes (N, 4) and scores (N,)",
                                      f"boxes {boxes.shape} and scores {scores.shape}"))
        if not (np.all(np.isfinite(boxes)) and np.all((scores >= 0) & (scores <= 1))):
            raise InputError(describe("Detections", "finite boxes and scores in [0, 1]", scores.tolist()))
        h, w = self.image_hw
        if len(boxes) and (boxes[:, [0, 2]].min() < 0 or boxes[:, [0, 2]].max() > w or boxes[:, [1, 3]].min() < 0
                           or boxes[:, [1, 3]].max() > h):
            raise InputError(describe("Detections.boxes_xyxy", f"pixel boxes inside [0, {w}] x [0, {h}]",
                                      boxes.tolist()))
        object.__setattr__(self, "boxes_xyxy", boxes)
        object.__setattr__(self, "scores", scores)

    def __len__(self) -> int:
        return int(len(self.scores))

    def to_json(self) -> dict[str, Any]:
        """The detections as JSON-compatible values (boxes rounded to 0.1 px, scores to 1e-4)."""
        return {"detector": self.detector, "query": self.query, "threshold": self.threshold,
                "best_score": round(float(self.best_score), 4),
                "boxes_xyxy": np.round(self.boxes_xyxy, 1).tolist(), "scores": np.round(self.scores, 4).tolist()}


@runtime_checkable
class OpenVocabularyDetector(Protocol):
    """What :class:`~tograsp.perception.learned.grounded_sam.GroundedSamSegmenter` asks of a detector."""

    name: str

    def detect(self, rgb: NDArray[np.uint8], query: str) -> Detections:
        """Boxes of ``query`` in ``rgb``, best first."""
        ...


def _check_detector_settings(config: Any, owner: str, threshold_name: str) -> None:
    check_common(config.device, config.num_threads, owner)
    check_fraction(getattr(config, threshold_name), f"{owner}.{threshold_name}")
    check_fraction(config.nms_iou, f"{owner}.nms_iou", low_open=True)
    check_count(config.max_detections, f"{owner}.max_detections")


def _select(boxes: NDArray[np.float64], scores: NDArray[np.float64], keep: NDArray[np.bool_], nms_iou: float,
            most: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Boxes passing ``keep`` with a positive area, non-maximum suppressed, the ``most`` best."""
    keep = keep & (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
    boxes, scores = boxes[keep], scores[keep]
    order = box_nms(boxes, scores, nms_iou)[:most]
    return boxes[order], scores[order]


# --- OWLv2 ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Owlv2DetectorConfig:
    """Settings of :class:`Owlv2Detector`.

    Attributes
    ----------
    model_dir : str or None
        Folder saved with ``save_pretrained`` from ``google/owlv2-base-patch16-ensemble``
        (model and tokenizer); None: ``$TOGRASP_MODELS_DIR/owlv2-base-patch16-ensemble``
        (default root ``~/.cache/tograsp/models``).
    device : str
        Torch device (``"cpu"``; ``"cuda:0"`` where there is one).
    score_threshold : float
        Keep boxes whose score (sigmoid of the query logit) is at least this, in [0, 1];
        0.1 as in the ``transformers`` post-processing default.
    nms_iou : float
        Boxes overlapping a better one by more than this IoU are dropped, in (0, 1]
        (OWL-ViT's demo uses 0.3).
    max_detections : int
        Most boxes returned.
    query_template : str
        Prompt around the object name; must contain ``{}`` (the CLIP template of the model card).
    pad_value : float
        Grey level in [0, 1] of the padding to a square (0.5 as the original OWLv2 code and
        transformers 4; transformers 5's processor pads with 0).
    num_threads : int or None
        Torch intra-op threads during a detection (restored afterwards); None leaves torch's.
    """

    model_dir: str | None = None
    device: str = "cpu"
    score_threshold: float = 0.1
    nms_iou: float = 0.3
    max_detections: int = 10
    query_template: str = "a photo of a {}"
    pad_value: float = 0.5
    num_threads: int | None = None

    def __post_init__(self) -> None:
        _check_detector_settings(self, "Owlv2DetectorConfig", "score_threshold")
        if "{}" not in self.query_template:
            raise ConfigError(describe("Owlv2DetectorConfig.query_template", "a prompt with {} for the object name",
                                       repr(self.query_template)))
        check_fraction(self.pad_value, "Owlv2DetectorConfig.pad_value")


class Owlv2Detector:
    """OWLv2 open-vocabulary boxes (see the module docstring).

    Parameters
    ----------
    config : Owlv2DetectorConfig, optional
    setting : str
        Name of the setting that gave ``model_dir``, for messages (``"detector_dir"`` in ``grounded-sam``).
    """

    name = "owlv2"
    config_type = Owlv2DetectorConfig

    def __init__(self, config: Owlv2DetectorConfig | None = None, setting: str = "model_dir") -> None:
        self.config = config or Owlv2DetectorConfig()
        self.setting = setting
        self._model: Any = None
        self._tokenizer: Any = None
        self._lock = threading.Lock()

    def load(self) -> None:
        """Load the model and its tokenizer now (once).

        Raises
        ------
        BackendUnavailableError
            Without torch/transformers or without the folder (the message says what to install or download).
        """
        with self._lock:
            if self._model is None:
                self._tokenizer = load_tokenizer("owlv2", self.config.model_dir, self.setting)
                self._model = load_model("owlv2", self.config.model_dir, self.config.device, self.setting)

    def detect(self, rgb: NDArray[np.uint8], query: str) -> Detections:
        """Boxes of ``query`` in ``rgb`` (``(H, W, 3)`` uint8), best first."""
        text = str(query).strip()
        if not text:
            raise InputError(describe("query", "the name of the object to find", repr(query)))
        self.load()
        import torch

        model, cfg = self._model, self.config
        h, w = int(rgb.shape[0]), int(rgb.shape[1])
        length = int(model.config.text_config.max_position_embeddings)
        tokens = self._tokenizer([cfg.query_template.format(text)], padding="max_length", max_length=length,
                                 truncation=True, return_tensors="pt")
        pixels = torch.from_numpy(owlv2_pixels(rgb, int(model.config.vision_config.image_size), cfg.pad_value))
        with torch_threads(cfg.num_threads):
            out = model(input_ids=tokens["input_ids"].to(cfg.device),
                        attention_mask=tokens["attention_mask"].to(cfg.device),
                        pixel_values=pixels[None].to(cfg.device))
            scores = torch.sigmoid(out.logits[0, :, 0].double()).cpu().numpy()
            boxes_rel = out.pred_boxes[0].float().cpu().numpy()
        boxes = owlv2_boxes_to_pixels(boxes_rel, h, w)
        kept_boxes, kept_scores = _select(boxes, scores, scores >= cfg.score_threshold, cfg.nms_iou,
                                          cfg.max_detections)
        best = float(scores.max()) if len(scores) else 0.0
        logger.info("OWLv2: %d box(es) of %r (best score %.3f, threshold %.3f)", len(kept_scores), text, best,
                    cfg.score_threshold)
        return Detections(kept_boxes, kept_scores, text, self.name, (h, w), cfg.score_threshold, best)


# --- Grounding DINO -------------------------------------------------------------------------------


@dataclass(frozen=True)
class GroundingDinoDetectorConfig:
    """Settings of :class:`GroundingDinoDetector`.

    Attributes
    ----------
    model_dir : str or None
        Folder saved with ``save_pretrained`` from ``IDEA-Research/grounding-dino-tiny`` (or
        ``-base``), model and tokenizer; None: ``$TOGRASP_MODELS_DIR/grounding-dino-tiny``.
    device : str
        Torch device.
    box_threshold : float
        Keep boxes whose best token probability is at least this, in [0, 1] (0.35, the
        model card's example).
    text_threshold : float
        A kept box needs a word token of the caption with probability above this, in [0, 1] (0.25).
    nms_iou : float
        IoU above which a worse overlapping box is dropped, in (0, 1].
    max_detections : int
        Most boxes returned.
    shortest_edge, longest_edge : int
        Resize rule of the image processor (800, 1333).
    num_threads : int or None
        Torch intra-op threads during a detection; None leaves torch's.
    """

    model_dir: str | None = None
    device: str = "cpu"
    box_threshold: float = 0.35
    text_threshold: float = 0.25
    nms_iou: float = 0.5
    max_detections: int = 10
    shortest_edge: int = 800
    longest_edge: int = 1333
    num_threads: int | None = None

    def __post_init__(self) -> None:
        _check_detector_settings(self, "GroundingDinoDetectorConfig", "box_threshold")
        check_fraction(self.text_threshold, "GroundingDinoDetectorConfig.text_threshold")
        check_count(self.shortest_edge, "GroundingDinoDetectorConfig.shortest_edge", 16)
        check_count(self.longest_edge, "GroundingDinoDetectorConfig.longest_edge", self.shortest_edge)


class GroundingDinoDetector:
    """Grounding DINO open-vocabulary boxes (see the module docstring).

    Parameters
    ----------
    config : GroundingDinoDetectorConfig, optional
    setting : str
        Name of the setting that gave ``model_dir``, for messages.
    """

    name = "grounding-dino"
    config_type = GroundingDinoDetectorConfig

    def __init__(self, config: GroundingDinoDetectorConfig | None = None, setting: str = "model_dir") -> None:
        self.config = config or GroundingDinoDetectorConfig()
        self.setting = setting
        self._model: Any = None
        self._tokenizer: Any = None
        self._lock = threading.Lock()

    def load(self) -> None:
        """Load the model and its tokenizer now (once); raises as :meth:`Owlv2Detector.load`."""
        with self._lock:
            if self._model is None:
                self._tokenizer = load_tokenizer("grounding-dino", self.config.model_dir, self.setting)
                self._model = load_model("grounding-dino", self.config.model_dir, self.config.device, self.setting)

    def detect(self, rgb: NDArray[np.uint8], query: str) -> Detections:
        """Boxes of ``query`` in ``rgb`` (``(H, W, 3)`` uint8), best first."""
        caption = grounding_dino_caption(query)
        self.load()
        import torch

        model, cfg, tokenizer = self._model, self.config, self._tokenizer
        h, w = int(rgb.shape[0]), int(rgb.shape[1])
        tokens = tokenizer([caption], truncation=True, max_length=int(model.config.max_text_len),
                           return_tensors="pt")
        ids = tokens["input_ids"]
        pixels = torch.from_numpy(grounding_dino_pixels(rgb, cfg.shortest_edge, cfg.longest_edge))[None]
        special = {tokenizer.convert_tokens_to_ids(t) for t in (".", "?")} | set(tokenizer.all_special_ids)
        words = np.array([int(i) not in special for i in ids[0].tolist()])
        inputs = {"pixel_values": pixels.to(cfg.device), "input_ids": ids.to(cfg.device),
                  "attention_mask": tokens["attention_mask"].to(cfg.device),
                  "pixel_mask": torch.ones(pixels.shape[0], pixels.shape[2], pixels.shape[3], dtype=torch.long,
                                           device=cfg.device)}
        if "token_type_ids" in tokens:
            inputs["token_type_ids"] = tokens["token_type_ids"].to(cfg.device)
        with torch_threads(cfg.num_threads):
            out = model(**inputs)
            probs = torch.sigmoid(out.logits[0].double()).cpu().numpy()[:, : ids.shape[1]]
            boxes_rel = out.pred_boxes[0].float().cpu().numpy()
        scores = probs.max(axis=1) if probs.size else np.zeros(len(boxes_rel))
        phrase = (probs[:, words] > cfg.text_threshold).any(axis=1) if words.any() else np.zeros(len(scores), bool)
        boxes = relative_boxes_to_pixels(boxes_rel, h, w)
        kept_boxes, kept_scores = _select(boxes, scores, (scores >= cfg.box_threshold) & phrase, cfg.nms_iou,
                                          cfg.max_detections)
        best = float(scores.max()) if len(scores) else 0.0
        logger.info("Grounding DINO: %d box(es) of %r (best score %.3f, threshold %.3f)", len(kept_scores), caption,
                    best, cfg.box_threshold)
        return Detections(kept_boxes, kept_scores, str(query).strip(), self.name, (h, w), cfg.box_threshold, best)


#: Detector name -> (class, config class).
DETECTORS: dict[str, tuple[type, type]] = {
    "owlv2": (Owlv2Detector, Owlv2DetectorConfig),
    "grounding-dino": (GroundingDinoDetector, GroundingDinoDetectorConfig),
}
