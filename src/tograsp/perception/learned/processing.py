"""Pre- and post-processing of the learned perception backends, in numpy (no torchvision, no processor).

Each function follows the image processor that the model's weights were trained with, as its
model card and the Hugging Face ``transformers`` image processors define it; they are
re-implemented here so that the backends need only the tokenizer from ``transformers``:

OWLv2 (``google/owlv2-base-patch16-ensemble``, :func:`owlv2_pixels`)
    rescale to [0, 1]; pad the bottom and the right to a square (grey 0.5, as the original
    OWL-ViT v2 code pads); resize to the vision tower's ``image_size`` (960) with a Gaussian
    anti-aliasing filter (sigma ``(factor - 1) / 2``) and linear interpolation (scikit-image's
    ``resize`` as the original uses it); normalise with the CLIP mean and std. Predicted boxes
    are relative to the padded square, so they scale back by its side (:func:`owlv2_boxes_to_pixels`).
Grounding DINO (``IDEA-Research/grounding-dino-tiny``, :func:`grounding_dino_pixels`)
    resize (bilinear) so that the shorter side is 800 and the longer at most 1333
    (:func:`grounding_dino_resized_shape`); rescale to [0, 1]; normalise with the ImageNet mean
    and std; a single image needs no padding (its pixel mask is all ones). Predicted boxes are
    relative to the image (:func:`relative_boxes_to_pixels`).
SAM (``facebook/sam-vit-base``, :func:`sam_pixels`)
    resize (bilinear) so that the longest side is the vision tower's ``image_size`` (1024),
    rounding each side to the nearest pixel (:func:`sam_resized_shape`); rescale; normalise
    with the ImageNet mean and std; pad the bottom and the right with zeros to a square.
    Prompt points and boxes scale by the same factors (:func:`sam_coordinates`); low-resolution
    mask logits go back through the padded square, the crop and the original size
    (:class:`tograsp.perception.learned.sam.SamPredictor`).

Images are ``(H, W, 3)`` uint8 RGB; model inputs come back as ``(3, H', W')`` float32 in
channel-first order. Boxes are ``(N, 4)`` ``(x0, y0, x1, y1)`` in pixels, ``x`` along the image
columns (``u``), ``y`` along the rows (``v``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from tograsp.core.errors import InputError, describe

__all__ = [
    "CLIP_MEAN",
    "CLIP_STD",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "normalise",
    "owlv2_pixels",
    "owlv2_boxes_to_pixels",
    "grounding_dino_resized_shape",
    "grounding_dino_pixels",
    "grounding_dino_caption",
    "relative_boxes_to_pixels",
    "sam_resized_shape",
    "sam_pixels",
    "sam_coordinates",
    "cxcywh_to_xyxy",
    "clip_boxes",
    "box_iou",
    "box_nms",
    "mask_iou",
    "mask_nms",
    "stability_scores",
]

#: OpenAI CLIP normalisation (OWLv2).
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
#: ImageNet normalisation (SAM, Grounding DINO).
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _check_rgb(rgb: NDArray[np.uint8]) -> NDArray[np.uint8]:
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8 or 0 in image.shape[:2]:
        raise InputError(describe("rgb", "a (H, W, 3) uint8 image", f"{image.dtype} array of shape {image.shape}"))
    return image


def normalise(image01: NDArray[np.floating], mean: tuple[float, float, float], std: tuple[float, float, float]
              ) -> NDArray[np.float32]:
    """``(image - mean) / std`` per channel of an ``(H, W, 3)`` image in [0, 1], as ``(3, H, W)`` float32."""
    out = (np.asarray(image01, np.float64) - np.asarray(mean)) / np.asarray(std)
    return np.ascontiguousarray(out.transpose(2, 0, 1), dtype=np.float32)


def _resize_bilinear(rgb: NDArray[np.uint8], height: int, width: int) -> NDArray[np.uint8]:
    """PIL's bilinear resize of a uint8 image (antialiased when shrinking), as the processors do it."""
    if (height, width) == rgb.shape[:2]:
        return rgb
    return np.asarray(Image.fromarray(rgb).resize((width, height), Image.Resampling.BILINEAR))


# --- OWLv2 -----------------------------------------------------------------------------------------


def _resize_antialiased(image: NDArray[np.float64], size: int) -> NDArray[np.float64]:
    """scikit-image's ``resize(image, (size, size), order=1, anti_aliasing=True)`` of an (S, S, 3) image."""
    from scipy import ndimage

    factors = np.array([image.shape[0] / size, image.shape[1] / size, 1.0])
    if np.allclose(factors, 1.0):
        return image
    sigma = np.maximum(0.0, (factors - 1.0) / 2.0)
    filtered = ndimage.gaussian_filter(image, sigma, cval=0, mode="mirror") if np.any(sigma > 0) else image
    out = ndimage.zoom(filtered, 1.0 / factors, order=1, mode="mirror", cval=0, grid_mode=True)
    out = np.asarray(out, np.float64)
    return np.clip(out, image.min(), image.max())


def owlv2_pixels(rgb: NDArray[np.uint8], image_size: int, pad_value: float = 0.5) -> NDArray[np.float32]:
    """OWLv2's model input: rescale, pad to a square, resize to ``image_size``, CLIP-normalise.

    Parameters
    ----------
    rgb : numpy.ndarray of uint8, shape (H, W, 3)
    image_size : int
        Side of the square the vision tower takes (``vision_config.image_size``, 960).
    pad_value : float
        Value in [0, 1] of the padding added at the bottom and the right (0.5: grey).

    Returns
    -------
    numpy.ndarray of float32, shape (3, image_size, image_size)
    """
    image = _check_rgb(rgb).astype(np.float64) / 255.0
    h, w = image.shape[:2]
    side = max(h, w)
    padded = np.full((side, side, 3), float(pad_value))
    padded[:h, :w] = image
    return normalise(_resize_antialiased(padded, int(image_size)), CLIP_MEAN, CLIP_STD)


def cxcywh_to_xyxy(boxes: NDArray[np.floating]) -> NDArray[np.float64]:
    """``(cx, cy, w, h)`` boxes to ``(x0, y0, x1, y1)``, shape (N, 4)."""
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    half = b[:, 2:] / 2.0
    return np.concatenate([b[:, :2] - half, b[:, :2] + half], axis=1)


def clip_boxes(boxes_xyxy: NDArray[np.floating], height: int, width: int) -> NDArray[np.float64]:
    """Boxes clipped to the image ``[0, width] x [0, height]``."""
    b = np.asarray(boxes_xyxy, np.float64).reshape(-1, 4).copy()
    b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0.0, float(width))
    b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0.0, float(height))
    return b


def owlv2_boxes_to_pixels(boxes_cxcywh: NDArray[np.floating], height: int, width: int) -> NDArray[np.float64]:
    """OWLv2's relative boxes (of the padded square) to pixel ``(x0, y0, x1, y1)`` boxes, clipped to the image."""
    side = float(max(height, width))
    return clip_boxes(cxcywh_to_xyxy(boxes_cxcywh) * side, height, width)


def relative_boxes_to_pixels(boxes_cxcywh: NDArray[np.floating], height: int, width: int) -> NDArray[np.float64]:
    """Boxes relative to the image (Grounding DINO) to pixel ``(x0, y0, x1, y1)`` boxes, clipped to the image."""
    scale = np.array([width, height, width, height], np.float64)
    return clip_boxes(cxcywh_to_xyxy(boxes_cxcywh) * scale, height, width)


# --- Grounding DINO --------------------------------------------------------------------------------


def grounding_dino_resized_shape(height: int, width: int, shortest_edge: int = 800, longest_edge: int = 1333
                                 ) -> tuple[int, int]:
    """``(height, width)`` with the shorter side ``shortest_edge`` unless the longer would pass ``longest_edge``.

    The DETR-family rule (``transformers.image_transforms.get_size_with_aspect_ratio``).
    """
    if height < 1 or width < 1 or shortest_edge < 1 or longest_edge < shortest_edge:
        raise InputError(describe("image size / edges", "positive sizes with longest_edge >= shortest_edge",
                                  (height, width, shortest_edge, longest_edge)))
    size = shortest_edge
    raw: float | None = None
    short, long = float(min(height, width)), float(max(height, width))
    if long / short * size > longest_edge:
        raw = longest_edge * short / long
        size = int(round(raw))
    if (height <= width and height == size) or (width <= height and width == size):
        return height, width
    if width < height:
        return int((raw if raw is not None else size) * height / width), size
    return size, int((raw if raw is not None else size) * width / height)


def grounding_dino_pixels(rgb: NDArray[np.uint8], shortest_edge: int = 800, longest_edge: int = 1333
                          ) -> NDArray[np.float32]:
    """Grounding DINO's model input: bilinear resize (:func:`grounding_dino_resized_shape`), ImageNet-normalise.

    Returns
    -------
    numpy.ndarray of float32, shape (3, H', W')
    """
    image = _check_rgb(rgb)
    h, w = grounding_dino_resized_shape(image.shape[0], image.shape[1], shortest_edge, longest_edge)
    return normalise(_resize_bilinear(image, h, w).astype(np.float64) / 255.0, IMAGENET_MEAN, IMAGENET_STD)


def grounding_dino_caption(query: str) -> str:
    """The caption Grounding DINO was trained on: lower case, one phrase ending with ``"."``."""
    text = " ".join(str(query).lower().split()).rstrip(".").strip()
    if not text:
        raise InputError(describe("query", "the name of the object to find", repr(query)))
    return text + "."


# --- SAM -------------------------------------------------------------------------------------------


def sam_resized_shape(height: int, width: int, longest_edge: int) -> tuple[int, int]:
    """``(height, width)`` scaled so that the longest side is ``longest_edge`` (each rounded to the nearest pixel)."""
    if height < 1 or width < 1 or longest_edge < 1:
        raise InputError(describe("image size / longest_edge", "positive sizes", (height, width, longest_edge)))
    scale = longest_edge / max(height, width)
    return int(height * scale + 0.5), int(width * scale + 0.5)


def sam_pixels(rgb: NDArray[np.uint8], image_size: int) -> tuple[NDArray[np.float32], tuple[int, int]]:
    """SAM's model input: bilinear resize to longest side ``image_size``, ImageNet-normalise, zero-pad to a square.

    Returns
    -------
    pixels : numpy.ndarray of float32, shape (3, image_size, image_size)
    resized_hw : tuple of int
        The image's size inside the padded square (``(H', W')``, before padding).
    """
    image = _check_rgb(rgb)
    h, w = sam_resized_shape(image.shape[0], image.shape[1], int(image_size))
    normalised = normalise(_resize_bilinear(image, h, w).astype(np.float64) / 255.0, IMAGENET_MEAN, IMAGENET_STD)
    pixels = np.zeros((3, int(image_size), int(image_size)), np.float32)
    pixels[:, :h, :w] = normalised
    return pixels, (h, w)


def sam_coordinates(xy: NDArray[np.floating], original_hw: tuple[int, int], resized_hw: tuple[int, int]
                    ) -> NDArray[np.float64]:
    """Pixel coordinates ``(..., 2)`` (x, y) of the original image in the resized image's frame.

    Boxes ``(N, 4)`` scale the same way (pass them reshaped to ``(N, 2, 2)``).
    """
    out = np.asarray(xy, np.float64).copy()
    out[..., 0] *= resized_hw[1] / original_hw[1]
    out[..., 1] *= resized_hw[0] / original_hw[0]
    return out


# --- boxes and masks -------------------------------------------------------------------------------


def box_iou(a: NDArray[np.floating], b: NDArray[np.floating]) -> NDArray[np.float64]:
    """(N, M) intersection over union of ``(x0, y0, x1, y1)`` boxes (0 for empty boxes)."""
    a, b = np.asarray(a, np.float64).reshape(-1, 4), np.asarray(b, np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0.0, None), axis=2)
    area_a = np.prod(np.clip(a[:, 2:] - a[:, :2], 0.0, None), axis=1)
    area_b = np.prod(np.clip(b[:, 2:] - b[:, :2], 0.0, None), axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def _greedy_nms(iou: NDArray[np.float64], scores: NDArray[np.floating], threshold: float) -> NDArray[np.int64]:
    order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
    keep: list[int] = []
    suppressed = np.zeros(len(order), bool)
    for i in order:
        if suppressed[i]:
            continue
        keep.append(int(i))
        suppressed |= iou[i] > threshold
    return np.asarray(keep, np.int64)


def box_nms(boxes: NDArray[np.floating], scores: NDArray[np.floating], iou_threshold: float) -> NDArray[np.int64]:
    """Indices of the boxes kept by greedy non-maximum suppression, best score first."""
    return _greedy_nms(box_iou(boxes, boxes), scores, iou_threshold)


def mask_iou(a: NDArray[np.bool_], b: NDArray[np.bool_]) -> NDArray[np.float64]:
    """(N, M) intersection over union of ``(N, H, W)`` and ``(M, H, W)`` bool masks (0 for two empty masks)."""
    fa = np.asarray(a, bool).reshape(len(a), -1).astype(np.float32)
    fb = np.asarray(b, bool).reshape(len(b), -1).astype(np.float32)
    inter = (fa @ fb.T).astype(np.float64)
    union = fa.sum(1)[:, None] + fb.sum(1)[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def mask_nms(masks: NDArray[np.bool_], scores: NDArray[np.floating], iou_threshold: float) -> NDArray[np.int64]:
    """Indices of the masks kept by greedy non-maximum suppression on mask IoU, best score first."""
    if len(masks) == 0:
        return np.zeros(0, np.int64)
    return _greedy_nms(mask_iou(masks, masks), scores, iou_threshold)


def stability_scores(logits: NDArray[np.floating], threshold: float, offset: float) -> NDArray[np.float64]:
    """SAM's stability score per mask: ``|logits > t + offset| / |logits > t - offset|`` over the last two axes."""
    x = np.asarray(logits)
    high = (x > threshold + offset).sum(axis=(-2, -1)).astype(np.float64)
    low = (x > threshold - offset).sum(axis=(-2, -1)).astype(np.float64)
    return np.divide(high, low, out=np.zeros_like(high), where=low > 0)
