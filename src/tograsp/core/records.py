"""Records passed between the pipeline's stages: task, candidates, descriptors, decisions.

All are frozen dataclasses checked on construction. Arrays are made read-only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core._arrays import frozen, set_field
from tograsp.core.errors import InputError, describe
from tograsp.core.geometry import check_array, check_finite, check_transform

__all__ = [
    "PartSelection",
    "ArmAlignment",
    "HeightTag",
    "TaskSpec",
    "Candidates",
    "Descriptor",
    "Decision",
    "SceneGroundTruth",
]

#: Largest candidate ID: IDs are small numbers drawn on an image (and must fit an int32).
_MAX_ID = 2**31 - 1

ArmAlignment = Literal["facing_outwards", "facing_inwards", "neutral"]
HeightTag = Literal["upper", "middle", "lower"]
_ARM_ALIGNMENTS = ("facing_outwards", "facing_inwards", "neutral")
_HEIGHT_TAGS = ("upper", "middle", "lower")
_HOLD_LIMITS = ("sliding", "torsion", "tipping", "contact")


def _check_text(value: object, name: str, *, allow_empty: bool = True) -> str:
    if not isinstance(value, str) or (not allow_empty and not value.strip()):
        raise InputError(describe(name, "a non-empty string" if not allow_empty else "a string", repr(value)))
    return value


def _check_texts(value: object, name: str) -> tuple[str, ...]:
    if isinstance(value, str) or not hasattr(value, "__iter__"):
        raise InputError(describe(name, "a sequence of strings (not one string)", repr(value),
                                  f"Write {name}=('handle',) for a single entry."))
    items = tuple(value)  # type: ignore[arg-type]
    for i, item in enumerate(items):
        _check_text(item, f"{name}[{i}]", allow_empty=False)
    return items


def _check_unit_interval(value: object, name: str) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InputError(describe(name, "a number in [0, 1]", repr(value))) from exc
    if not 0.0 <= number <= 1.0:
        raise InputError(describe(name, "a number in [0, 1]", number))
    return number


def _check_label_image(value: object, name: str, shape: tuple[int | None, ...]) -> NDArray[np.int32]:
    array = np.asarray(value)
    if array.dtype.kind == "f" and not np.all(array == np.round(array)):
        raise InputError(describe(name, "integer labels per pixel", f"fractional values in a {array.dtype} image"))
    return check_array(array, name, shape, np.int32)


@dataclass(frozen=True)
class TaskSpec:
    """A parsed instruction (Hi-RAGrasp 2.1).

    Attributes
    ----------
    instruction : str
        The sentence as the user gave it.
    action : str
        The task verb, lower case (``"pour"``, ``"hammer"``, ``"cut"``).
    target_object : str
        The object to grasp (``"travel mug"``).
    grasp_parts : tuple of str
        Parts the gripper should take, most preferred first (``("handle",)``).
    avoid_parts : tuple of str
        Functional parts that must stay free (``("opening", "lid")``).
    rationale : str
        Free-text reason given by the reasoner.
    source : str
        Which reasoner produced it (``"rule"``, ``"vlm:gpt-4o"``, ``"replay"``).
    confidence : float
        In [0, 1], the reasoner's own confidence.
    """

    instruction: str
    action: str
    target_object: str
    grasp_parts: tuple[str, ...] = ()
    avoid_parts: tuple[str, ...] = ()
    rationale: str = ""
    source: str = "unknown"
    confidence: float = 1.0

    def __post_init__(self) -> None:
        _check_text(self.instruction, "instruction")
        _check_text(self.action, "action", allow_empty=False)
        _check_text(self.target_object, "target_object", allow_empty=False)
        set_field(self, "grasp_parts", _check_texts(self.grasp_parts, "grasp_parts"))
        set_field(self, "avoid_parts", _check_texts(self.avoid_parts, "avoid_parts"))
        overlap = set(self.grasp_parts) & set(self.avoid_parts)
        if overlap:
            raise InputError(describe("avoid_parts", "parts disjoint from grasp_parts", sorted(overlap)))
        _check_text(self.rationale, "rationale")
        _check_text(self.source, "source", allow_empty=False)
        set_field(self, "confidence", _check_unit_interval(self.confidence, "confidence"))


@dataclass(frozen=True, eq=False)
class Candidates:
    """Numbered mask candidates (objects or parts) with consecutive IDs.

    The same record serves the coarse stage (object candidates) and the fine
    stage (part candidates); the IDs are the numbers drawn on the marks overlay.

    Attributes
    ----------
    masks : numpy.ndarray of bool, shape (N, H, W)
        One mask per candidate, in image pixels.
    labels : tuple of str, length N
        A label per candidate (``"mug"``, ``"handle"``, ``"part 3"``).
    scores : numpy.ndarray, shape (N,)
        Confidence of the method in each candidate, in [0, 1].
    methods : tuple of str, length N
        The method that made each candidate (``"depth-clusters"``, ``"ghs"``).
    first_id : int
        ID of the first candidate; the others follow consecutively (default 1).
    kind : str
        ``"object"`` or ``"part"``.
    """

    masks: NDArray[np.bool_]
    labels: tuple[str, ...]
    scores: NDArray[np.float64]
    methods: tuple[str, ...]
    first_id: int = 1
    kind: Literal["object", "part"] = "part"

    def __post_init__(self) -> None:
        masks = np.asarray(self.masks)
        if masks.dtype != np.bool_:
            raise InputError(describe("masks", "a bool array (N, H, W)", f"dtype {masks.dtype}"))
        masks = check_array(masks, "masks", (None, None, None), np.bool_)
        n = len(masks)
        set_field(self, "masks", frozen(masks))
        labels = _check_texts(self.labels, "labels")
        methods = _check_texts(self.methods, "methods")
        if len(labels) != n or len(methods) != n:
            raise InputError(describe("labels/methods", f"{n} entries each (one per mask)",
                                      f"{len(labels)} labels and {len(methods)} methods"))
        set_field(self, "labels", labels)
        set_field(self, "methods", methods)
        scores = check_finite(self.scores, "scores", (n,))
        if np.any((scores < 0) | (scores > 1)):
            raise InputError(describe("scores", "values in [0, 1]", scores.tolist()))
        set_field(self, "scores", frozen(scores))
        if (isinstance(self.first_id, bool) or not isinstance(self.first_id, (int, np.integer))
                or not 0 <= self.first_id <= _MAX_ID - n):
            raise InputError(describe("first_id", f"an integer in [0, {_MAX_ID - n}] (IDs up to {_MAX_ID})",
                                      self.first_id, "Number candidates from 1, as drawn on the overlay."))
        set_field(self, "first_id", int(self.first_id))
        if self.kind not in ("object", "part"):
            raise InputError(describe("kind", "'object' or 'part'", repr(self.kind)))

    def __len__(self) -> int:
        return int(self.masks.shape[0])

    @property
    def ids(self) -> NDArray[np.int64]:
        """(N,) consecutive candidate IDs starting at ``first_id``."""
        return np.arange(self.first_id, self.first_id + len(self), dtype=np.int64)

    def index_of(self, candidate_id: int) -> int:
        """Position of ``candidate_id`` in the arrays.

        Raises
        ------
        InputError
            If the ID is not one of :attr:`ids` (a model may not invent IDs).
        """
        index = int(candidate_id) - self.first_id
        if not 0 <= index < len(self):
            raise InputError(describe("candidate_id", f"one of {self.ids.tolist()}", candidate_id))
        return index

    def mask_of(self, candidate_id: int) -> NDArray[np.bool_]:
        """The (H, W) mask of one candidate by its ID."""
        return self.masks[self.index_of(candidate_id)]


@dataclass(frozen=True)
class Descriptor:
    """Compact physical description of one reachable grasp candidate (S1 III-C).

    Attributes
    ----------
    id : int
        Consecutive candidate ID, as drawn on the overlay.
    pixel_uv : tuple of float
        ``(u, v)`` pixel of the grasp's fingertip centre in the image.
    score : float
        Proposal score.
    approach_tilt_deg : float
        Angle in degrees between the approach direction and straight down
        (0 = top-down, 90 = horizontal), in [0, 180].
    arm_alignment : {"facing_outwards", "facing_inwards", "neutral"}
        Approach direction against the radial direction from the robot base.
    z_m : float
        Height of the fingertip centre above the table in metres.
    z_tag : {"upper", "middle", "lower"}
        Which third of the object's height the grasp lies in.
    part_label : str or None
        The part the grasp centre falls in, when parts are known.
    keep_free_clearance_m : float or None
        Least distance, metres, from the hand (both fingers open and closed, and the palm) to
        the seen points of the parts the task keeps free
        (:func:`tograsp.grasping.region.hand_clearance`); None when no part is kept free or
        none is seen.
    predicted_hold : bool or None
        The hold model's verdict (:mod:`tograsp.grasping.hold`); None when it did not run.
    hold_margin : float or None
        Its smallest capacity/load ratio (>= 0; capped at 1000), None when it did not run.
    hold_limiting : str or None
        What sets the margin: ``"sliding"``, ``"torsion"``, ``"tipping"`` or ``"contact"``
        (too few seen points between the pads).
    com_offset_m : float or None
        Distance from the fingertip centre to the estimated centre of mass, metres.
    contact_tilt_deg : float or None
        How far the pads' contacts face back towards the palm (a round section centred beyond
        the fingertips; :func:`tograsp.grasping.hold.contact_tilt_deg`), degrees in [0, 90];
        0 where no such section is seen, None when the hold model did not run. The hold
        margin already includes it.
    contact_yaw_deg : float or None
        How far the closing axis lies out of the plane normal to the grasped part's local axis
        (the pads meet the part at an edge; :func:`tograsp.grasping.hold.contact_angles_deg`),
        degrees in [0, 90]; 0 where the part has no axis, None when the hold model did not run.
        The hold margin already includes it.
    covers : tuple of str
        Labels of the part candidates to keep free that the hand lies above (a ray up from one
        of their seen points meets it: :func:`tograsp.grasping.region.hand_above`); empty when
        it covers none or no part is kept free.
    """

    id: int
    pixel_uv: tuple[float, float]
    score: float
    approach_tilt_deg: float
    arm_alignment: ArmAlignment
    z_m: float
    z_tag: HeightTag
    part_label: str | None = None
    keep_free_clearance_m: float | None = None
    predicted_hold: bool | None = None
    hold_margin: float | None = None
    hold_limiting: str | None = None
    com_offset_m: float | None = None
    covers: tuple[str, ...] = ()
    contact_tilt_deg: float | None = None
    contact_yaw_deg: float | None = None

    def __post_init__(self) -> None:
        set_field(self, "covers", _check_texts(self.covers, "covers"))
        if not isinstance(self.id, (int, np.integer)) or self.id < 0:
            raise InputError(describe("id", "an integer >= 0", self.id))
        set_field(self, "id", int(self.id))
        uv = check_finite(self.pixel_uv, "pixel_uv", (2,))
        set_field(self, "pixel_uv", (float(uv[0]), float(uv[1])))
        for name in ("score", "z_m"):
            set_field(self, name, float(check_finite(getattr(self, name), name, ())))
        tilt = float(check_finite(self.approach_tilt_deg, "approach_tilt_deg", ()))
        if not 0.0 <= tilt <= 180.0:
            raise InputError(describe("approach_tilt_deg", "an angle in [0, 180] degrees", tilt))
        set_field(self, "approach_tilt_deg", tilt)
        if self.arm_alignment not in _ARM_ALIGNMENTS:
            raise InputError(describe("arm_alignment", f"one of {_ARM_ALIGNMENTS}", repr(self.arm_alignment)))
        if self.z_tag not in _HEIGHT_TAGS:
            raise InputError(describe("z_tag", f"one of {_HEIGHT_TAGS}", repr(self.z_tag)))
        if self.keep_free_clearance_m is not None:
            clearance = float(check_finite(self.keep_free_clearance_m, "keep_free_clearance_m", ()))
            if clearance < 0:
                raise InputError(describe("keep_free_clearance_m", "a distance >= 0 in metres, or None", clearance))
            set_field(self, "keep_free_clearance_m", clearance)
        if self.predicted_hold is not None:
            set_field(self, "predicted_hold", bool(self.predicted_hold))
        for name in ("hold_margin", "com_offset_m"):
            value = getattr(self, name)
            if value is not None:
                number = float(check_finite(value, name, ()))
                if number < 0:
                    raise InputError(describe(name, "a number >= 0, or None", number))
                set_field(self, name, number)
        if self.hold_limiting not in (None, *_HOLD_LIMITS):
            raise InputError(describe("hold_limiting", f"one of {_HOLD_LIMITS} or None", repr(self.hold_limiting)))
        for name in ("contact_tilt_deg", "contact_yaw_deg"):
            value = getattr(self, name)
            if value is not None:
                angle = float(check_finite(value, name, ()))
                if not 0.0 <= angle <= 90.0:
                    raise InputError(describe(name, "an angle in [0, 90] degrees, or None", angle))
                set_field(self, name, angle)


@dataclass(frozen=True)
class Decision:
    """The critic's choice among candidate IDs (S1 III-E).

    Attributes
    ----------
    ranked_ids : tuple of int
        Candidate IDs, most preferred first; no duplicates.
    selected_id : int or None
        The ID to execute first (the first of ``ranked_ids``), None if nothing is acceptable.
    functional_constraint : str
        The task requirement that must be preserved.
    kinematic_analysis : str
        How the descriptors were read.
    reasoning : str
        Why this order.
    source : str
        Who decided (``"vlm:<model>"``, ``"rule"``, ``"fallback:best-score"``).
    fallback_reason : str or None
        Set when a deterministic fallback replaced an invalid reply, with the reason.
    """

    ranked_ids: tuple[int, ...]
    selected_id: int | None
    functional_constraint: str = ""
    kinematic_analysis: str = ""
    reasoning: str = ""
    source: str = "unknown"
    fallback_reason: str | None = None

    def __post_init__(self) -> None:
        ids = tuple(int(i) for i in self.ranked_ids)
        if len(set(ids)) != len(ids):
            raise InputError(describe("ranked_ids", "distinct candidate IDs", list(ids)))
        set_field(self, "ranked_ids", ids)
        if self.selected_id is not None:
            if not ids or int(self.selected_id) != ids[0]:
                raise InputError(describe("selected_id", "the first of ranked_ids", self.selected_id))
            set_field(self, "selected_id", int(self.selected_id))
        elif ids:
            raise InputError(describe("selected_id", f"{ids[0]} (the first ranked ID)", None))
        for name in ("functional_constraint", "kinematic_analysis", "reasoning"):
            _check_text(getattr(self, name), name)
        _check_text(self.source, "source", allow_empty=False)

    def check_ids(self, allowed: set[int] | frozenset[int]) -> None:
        """Raise :class:`InputError` if any ranked ID is not in ``allowed``."""
        unknown = [i for i in self.ranked_ids if i not in allowed]
        if unknown:
            raise InputError(describe("ranked_ids", f"IDs among {sorted(allowed)}", unknown,
                                      "The critic may only choose candidates that the geometry produced."))


@dataclass(frozen=True)
class PartSelection:
    """The reasoner's choice among part candidates.

    Attributes
    ----------
    grasp_ids : tuple of int
        Candidates that form the task (grasp) region; empty when the region falls back.
    avoid_ids : tuple of int
        Candidates of functional parts to keep free.
    region_ids : tuple of int
        Candidates whose union is the region handed to the proposer.
    reasoning : str
        Why, in words.
    source : str
        Who chose (``"rule"``, ``"vlm:<model>"``, ``"experience:<id>"``).
    fallback_reason : str or None
        Set when the grasp part was not found and a wider region was used.
    """

    grasp_ids: tuple[int, ...]
    avoid_ids: tuple[int, ...]
    region_ids: tuple[int, ...]
    reasoning: str
    source: str = "rule"
    fallback_reason: str | None = None


@dataclass(frozen=True, eq=False)
class SceneGroundTruth:
    """Simulator or data-set ground truth for one frame; only the evaluation may read it.

    Attributes
    ----------
    instance_mask : numpy.ndarray of int32, shape (H, W)
        Object id per pixel; 0 is background (table and nothing).
    part_mask : numpy.ndarray of int32, shape (H, W)
        Global part id per pixel; 0 is no part.
    object_names : Mapping[int, str]
        Object id -> object name (``{1: "travel_mug"}``).
    part_names : Mapping[int, str]
        Part id -> ``"<object name>/<part name>"``.
    part_roles : Mapping[int, str]
        Part id -> ``"grasp"``, ``"functional"`` or ``"neutral"``.
    object_poses_base : Mapping[int, numpy.ndarray]
        Object id -> (4, 4) pose in the base frame.
    """

    instance_mask: NDArray[np.int32]
    part_mask: NDArray[np.int32] | None = None
    object_names: Mapping[int, str] = field(default_factory=dict)
    part_names: Mapping[int, str] = field(default_factory=dict)
    part_roles: Mapping[int, str] = field(default_factory=dict)
    object_poses_base: Mapping[int, NDArray[np.float64]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        instance = _check_label_image(self.instance_mask, "instance_mask", (None, None))
        set_field(self, "instance_mask", frozen(instance))
        if self.part_mask is not None:
            part = _check_label_image(self.part_mask, "part_mask", instance.shape)
            set_field(self, "part_mask", frozen(part))
        set_field(self, "object_names", {int(k): str(v) for k, v in self.object_names.items()})
        set_field(self, "part_names", {int(k): str(v) for k, v in self.part_names.items()})
        set_field(self, "part_roles", {int(k): str(v) for k, v in self.part_roles.items()})
        poses = {int(k): frozen(check_transform(v, f"object_poses_base[{k}]"))
                 for k, v in self.object_poses_base.items()}
        set_field(self, "object_poses_base", poses)
