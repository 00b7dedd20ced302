"""Human-in-the-loop correction (Hi-RAGrasp 2.4): turn "part N is the right one" into a stored experience.

The person sees the numbered part candidates (``parts.png``), and names the candidate(s)
that the task should grasp (or keep free) with a reason. :func:`make_experience` builds
the :class:`~tograsp.memory.experience.Experience` from that choice and the object it
was made on: the chosen candidates' cue (not their numbers, which change from view to
view): the label of one candidate, or the words that the labels of several share
("lower body" + "upper body" -> "body"), the object's shape class and elongation, and
the text and image embeddings.

In clutter the person may instead name which numbered object candidate (``objects.png``) the
instruction meant ("this is the hammer"): :func:`make_object_experience` builds the
object-only experience (``part_role="object"``) from that candidate, which later runs use to
recognise the object among candidates (:meth:`tograsp.memory.retrieval.Recaller.recognise`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import InputError, describe
from tograsp.core.geometry import check_mask, check_rgb
from tograsp.core.records import Candidates
from tograsp.core.shape_profile import ShapeProfile
from tograsp.memory.embedders import ImageEmbedder, TextEmbedder
from tograsp.memory.experience import OBJECT_CUE, Experience

__all__ = ["make_experience", "make_object_experience", "object_crop", "shared_cue"]


#: The tint of a corrected part on a stored crop (what a VLM is told to look for in the exemplar's image).
MARK_RGB = (0, 200, 0)


def object_crop(rgb: NDArray[np.uint8], mask: NDArray[np.bool_], margin_px: int = 8,
                marked: NDArray[np.bool_] | None = None) -> NDArray[np.uint8]:
    """The object's bounding box (plus a margin) cut out of ``rgb``, background whitened.

    ``marked`` (the corrected part, (H, W) bool) is tinted half-way to :data:`MARK_RGB` on the object.
    """
    image = check_rgb(rgb)
    m = check_mask(mask, "mask", image.shape[:2])
    if not m.any():
        raise InputError(describe("mask", "a non-empty object mask", "an empty mask"))
    v, u = np.nonzero(m)
    top, bottom = max(v.min() - margin_px, 0), min(v.max() + margin_px + 1, image.shape[0])
    left, right = max(u.min() - margin_px, 0), min(u.max() + margin_px + 1, image.shape[1])
    crop = image[top:bottom, left:right].copy()
    inside = m[top:bottom, left:right]
    if marked is not None:
        part = check_mask(marked, "marked", image.shape[:2])[top:bottom, left:right] & inside
        crop[part] = (0.5 * crop[part] + 0.5 * np.asarray(MARK_RGB)).astype(np.uint8)
    crop[~inside] = 255
    return crop


def shared_cue(labels: list[str] | tuple[str, ...]) -> str:
    """The cue of several chosen candidates: the words all their labels share, in the first label's order.

    Raises
    ------
    InputError
        For no labels, or labels that share no word (choose them one at a time).
    """
    if not labels:
        raise InputError(describe("labels", "at least one chosen part label", "none"))
    common = set(labels[0].split()).intersection(*(set(label.split()) for label in labels[1:]))
    words = [w for w in labels[0].split() if w in common]
    if not words:
        raise InputError(describe("chosen parts", "candidates whose labels share a word (one cue)", list(labels),
                                  "Choose one candidate, or candidates of one kind (e.g. both body bands)."))
    return " ".join(words)


def make_experience(instruction: str, action: str, target_object: str, parts: Candidates,
                    chosen_id: int | tuple[int, ...] | list[int],
                    rgb: NDArray[np.uint8], object_mask: NDArray[np.bool_], object_shape: str, elongation: float,
                    text_embedder: TextEmbedder, image_embedder: ImageEmbedder, reasoning: str = "",
                    part_role: Literal["grasp", "avoid"] = "grasp", source: str = "human",
                    shape_profile: ShapeProfile | None = None) -> Experience:
    """Build the experience of one correction.

    Parameters
    ----------
    instruction, action, target_object : str
        The task as given and parsed.
    parts : Candidates
        The part candidates the person saw (their labels are geometric cues).
    chosen_id : int or sequence of int
        The ID(s) the person named; each must be one of ``parts.ids``.
    rgb : numpy.ndarray of uint8, shape (H, W, 3)
        The image the parts were shown on.
    object_mask : numpy.ndarray of bool, shape (H, W)
        The object's mask (for the image embedding).
    object_shape : {"elongated", "upright"}
    elongation : float
        As measured by the part cues.
    text_embedder, image_embedder
        The embedders the store will be searched with.
    reasoning : str
        The person's reason.
    part_role : {"grasp", "avoid"}
    source : str
    shape_profile : ShapeProfile, optional
        The object's footprint profile (:func:`tograsp.perception.profile.shape_profile`), kept so that
        recognition can compare candidates' shapes with it; None: not measured.

    Raises
    ------
    InputError
        If an ID is not a candidate ID (the message lists them), or several chosen
        candidates share no cue word.
    """
    ids = [chosen_id] if isinstance(chosen_id, (int, np.integer)) else list(chosen_id)
    labels = [parts.labels[parts.index_of(i)] for i in ids]
    return Experience(
        instruction=instruction, action=action, target_object=target_object, part_cue=shared_cue(labels),
        part_role=part_role, object_shape=object_shape, elongation=elongation,  # type: ignore[arg-type]
        text_embedding=text_embedder.embed([instruction])[0], text_embedder=text_embedder.name,
        image_embedding=image_embedder.embed(rgb, object_mask), image_embedder=image_embedder.name,
        reasoning=reasoning, source=source, shape_profile=_profile_vector(shape_profile))


def make_object_experience(instruction: str, action: str, target_object: str, rgb: NDArray[np.uint8],
                           object_mask: NDArray[np.bool_], object_shape: str, elongation: float,
                           text_embedder: TextEmbedder, image_embedder: ImageEmbedder, reasoning: str = "",
                           source: str = "human", shape_profile: ShapeProfile | None = None) -> Experience:
    """Build the object-only experience "the object in ``object_mask`` is the ``target_object``".

    Parameters
    ----------
    instruction, action : str
        The task as given and parsed.
    target_object : str
        The object's name (what the instruction called it, or what the person says it is).
    rgb : numpy.ndarray of uint8, shape (H, W, 3)
    object_mask : numpy.ndarray of bool, shape (H, W)
        The object candidate the person pointed at.
    object_shape : {"elongated", "upright"}
    elongation : float
        As measured on that candidate.
    text_embedder, image_embedder
        The embedders the store will be searched with.
    reasoning : str
        The person's reason.
    source : str
    shape_profile : ShapeProfile, optional
        The candidate's footprint profile (see :func:`make_experience`).

    Raises
    ------
    InputError
        For an empty mask or a blank name.
    """
    mask = check_mask(object_mask, "object_mask", check_rgb(rgb).shape[:2])
    if not mask.any():
        raise InputError(describe("object_mask", "the pixels of the object named", "an empty mask"))
    return Experience(
        instruction=instruction, action=action, target_object=target_object, part_cue=OBJECT_CUE,
        part_role="object", object_shape=object_shape, elongation=elongation,  # type: ignore[arg-type]
        text_embedding=text_embedder.embed([instruction])[0], text_embedder=text_embedder.name,
        image_embedding=image_embedder.embed(rgb, mask), image_embedder=image_embedder.name,
        reasoning=reasoning, source=source, shape_profile=_profile_vector(shape_profile))


def _profile_vector(profile: ShapeProfile | None) -> NDArray[np.float32]:
    return profile.as_vector() if profile is not None else np.zeros(0, np.float32)
