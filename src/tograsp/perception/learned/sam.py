"""SAM (Segment Anything) from a local folder: masks from point and box prompts.

:class:`SamPredictor` embeds an image once (:meth:`SamPredictor.embed`) and decodes any
number of prompts against the embedding (:meth:`SamPredictor.predict`). Preprocessing is
:func:`~tograsp.perception.learned.processing.sam_pixels` (longest side to the vision
tower's ``image_size``, ImageNet mean and std, zero padding to a square); the
low-resolution mask logits are upsampled (bilinear) to the padded square, cropped to the
resized image and upsampled to the input's size, then thresholded at ``mask_threshold``
(the post-processing of the original ``SamPredictor`` and of ``transformers``).
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import InputError, describe
from tograsp.perception.learned.loading import load_model, torch_threads
from tograsp.perception.learned.processing import sam_coordinates, sam_pixels, stability_scores

__all__ = ["SamEmbedding", "SamMasks", "SamPredictor"]

logger = logging.getLogger(__name__)

#: Prompts decoded per forward pass (bounds the memory of the full-resolution logits).
_CHUNK = 16


@dataclass(frozen=True, eq=False)
class SamEmbedding:
    """One image's SAM embedding.

    Attributes
    ----------
    embedding : torch.Tensor
        ``(1, C, h, w)`` image embedding on the model's device.
    original_hw : tuple of int
        ``(H, W)`` of the embedded image.
    resized_hw : tuple of int
        Its size inside the model's padded square.
    """

    embedding: Any
    original_hw: tuple[int, int]
    resized_hw: tuple[int, int]


@dataclass(frozen=True, eq=False)
class SamMasks:
    """Masks decoded from N prompts, K per prompt (K = 3 with multimask output, else 1).

    Attributes
    ----------
    masks : numpy.ndarray of bool, shape (N, K, H, W)
        In the embedded image's pixels.
    predicted_iou : numpy.ndarray of float64, shape (N, K)
        SAM's own estimate of each mask's IoU.
    stability : numpy.ndarray of float64, shape (N, K)
        Stability score of each mask's logits, in [0, 1].
    """

    masks: NDArray[np.bool_]
    predicted_iou: NDArray[np.float64]
    stability: NDArray[np.float64]


class SamPredictor:
    """SAM's image encoder and mask decoder from a local folder.

    Parameters
    ----------
    model_dir : str or None
        Folder saved with ``save_pretrained`` from ``facebook/sam-vit-base`` (or ``-large``,
        ``-huge``); None: ``$TOGRASP_MODELS_DIR/sam-vit-base``.
    device : str
        Torch device.
    setting : str
        Name of the setting that gave ``model_dir`` (for messages: ``"sam_dir"``).
    num_threads : int or None
        Torch intra-op threads during a call; None leaves torch's.
    """

    def __init__(self, model_dir: str | None, device: str = "cpu", setting: str = "sam_dir",
                 num_threads: int | None = None) -> None:
        self.model_dir, self.device, self.setting, self.num_threads = model_dir, device, setting, num_threads
        self._model: Any = None
        self._lock = threading.Lock()

    def load(self) -> None:
        """Load the model now (once).

        Raises
        ------
        BackendUnavailableError
            Without torch/transformers or without the folder (the message says what to install or download).
        """
        with self._lock:
            if self._model is None:
                self._model = load_model("sam", self.model_dir, self.device, self.setting)

    @property
    def image_size(self) -> int:
        """Side of the square the vision tower takes (1024 for the released checkpoints)."""
        self.load()
        return int(self._model.config.vision_config.image_size)

    def embed(self, rgb: NDArray[np.uint8]) -> SamEmbedding:
        """Embed ``rgb`` (``(H, W, 3)`` uint8)."""
        self.load()
        import torch

        pixels, resized = sam_pixels(rgb, self.image_size)
        with torch_threads(self.num_threads):
            embedding = self._model.get_image_embeddings(torch.from_numpy(pixels)[None].to(self.device))
        return SamEmbedding(embedding, (int(rgb.shape[0]), int(rgb.shape[1])), resized)

    def predict(self, embedding: SamEmbedding, *, points_xy: NDArray[np.floating] | None = None,
                boxes_xyxy: NDArray[np.floating] | None = None, multimask: bool = True,
                mask_threshold: float = 0.0, stability_offset: float = 1.0) -> SamMasks:
        """Decode one mask set per prompt: one foreground point each, or one box each (not both).

        Parameters
        ----------
        embedding : SamEmbedding
        points_xy : numpy.ndarray, shape (N, 2), optional
            Foreground points ``(x, y)`` in the embedded image's pixels.
        boxes_xyxy : numpy.ndarray, shape (N, 4), optional
            Boxes ``(x0, y0, x1, y1)`` in its pixels.
        multimask : bool
            Three masks per prompt (whole, part, subpart) or one.
        mask_threshold : float
            Logit threshold of a mask pixel (0 as SAM).
        stability_offset : float
            Offset of the stability score's two thresholds.

        Returns
        -------
        SamMasks
        """
        if (points_xy is None) == (boxes_xyxy is None):
            raise InputError(describe("SAM prompts", "points_xy or boxes_xyxy", "both or neither"))
        prompts = np.asarray(points_xy if points_xy is not None else boxes_xyxy, np.float64)
        width = 2 if points_xy is not None else 4
        if prompts.ndim != 2 or prompts.shape[1] != width or not np.all(np.isfinite(prompts)):
            raise InputError(describe("SAM prompts", f"a finite (N, {width}) array", f"shape {prompts.shape}"))
        self.load()
        k = 3 if multimask else 1
        h, w = embedding.original_hw
        if len(prompts) == 0:
            return SamMasks(np.zeros((0, k, h, w), bool), np.zeros((0, k)), np.zeros((0, k)))
        scaled = sam_coordinates(prompts.reshape(len(prompts), -1, 2), embedding.original_hw, embedding.resized_hw)
        masks, ious, stable = [], [], []
        with torch_threads(self.num_threads):
            for start in range(0, len(scaled), _CHUNK):
                logits, iou = self._decode(embedding, scaled[start:start + _CHUNK], points_xy is not None, multimask)
                masks.append(logits > mask_threshold)
                ious.append(iou)
                stable.append(stability_scores(logits, mask_threshold, stability_offset))
        return SamMasks(np.concatenate(masks), np.concatenate(ious), np.concatenate(stable))

    def _decode(self, embedding: SamEmbedding, prompts: NDArray[np.float64], points: bool, multimask: bool
                ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """Full-resolution logits (n, K, H, W) and predicted IoUs (n, K) of a chunk of prompts."""
        import torch
        import torch.nn.functional as F

        n = len(prompts)
        tensor = torch.as_tensor(prompts, dtype=torch.float32, device=self.device)
        if points:
            out = self._model(image_embeddings=embedding.embedding, input_points=tensor.reshape(1, n, 1, 2),
                              input_labels=torch.ones(1, n, 1, dtype=torch.long, device=self.device),
                              multimask_output=multimask)
        else:
            out = self._model(image_embeddings=embedding.embedding, input_boxes=tensor.reshape(1, n, 4),
                              multimask_output=multimask)
        low = out.pred_masks[0].float()  # (n, K, h0, w0)
        size = self.image_size
        up = F.interpolate(low, (size, size), mode="bilinear", align_corners=False)
        rh, rw = embedding.resized_hw
        up = F.interpolate(up[..., :rh, :rw], embedding.original_hw, mode="bilinear", align_corners=False)
        return up.cpu().numpy(), out.iou_scores[0].float().cpu().numpy().astype(np.float64)
