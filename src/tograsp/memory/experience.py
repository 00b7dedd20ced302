"""The experience record: one human correction of a part choice (Hi-RAGrasp 2.4-2.5).

A person looked at the numbered part candidates of an object for a task, saw the
reasoner pick the wrong one (or none), and pointed at the right one. The experience
keeps what is needed to reuse that judgement on a new scene: the task text, what the
object looked like (an image embedding and the crop on disk), its geometry (shape
class and elongation, for the activation gate), which **cue** the right part carried
(so the choice transfers to other views and instances, where IDs differ) and the
person's reason.

A correction may also name only the object ("this is the hammer", ``part_role="object"``,
``part_cue`` :data:`OBJECT_CUE`): the person pointed at the object candidate the instruction
meant. Such an experience teaches recognition in clutter (its image is an exemplar of
``target_object``) and says nothing about parts, so part recall never returns it.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core._arrays import frozen, set_field
from tograsp.core.errors import InputError, describe
from tograsp.core.geometry import check_finite
from tograsp.core.shape_profile import ShapeProfile

__all__ = ["OBJECT_CUE", "PART_ROLES", "Experience", "new_experience_id"]

#: What an experience says about its part: grasp it, keep it free, or (``"object"``) only which object it is.
PART_ROLES: tuple[str, ...] = ("grasp", "avoid", "object")
#: The ``part_cue`` of an object-only experience (``part_role="object"``).
OBJECT_CUE = "whole object"


def new_experience_id() -> str:
    """A fresh random experience ID (32 hex digits)."""
    return uuid.uuid4().hex


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


@dataclass(frozen=True, eq=False)
class Experience:
    """One stored correction.

    Attributes
    ----------
    instruction : str
        The task sentence the correction was made for.
    action : str
        The parsed task verb (``""`` when unknown).
    target_object : str
        The object's name as the person or reasoner gave it.
    part_cue : str
        Label of the part candidate the person chose (``"wide thick end"``); :data:`OBJECT_CUE` for an
        object-only experience.
    part_role : {"grasp", "avoid", "object"}
        Whether the chosen part is where to grasp, or a part to keep free; ``"object"``: the person
        named only which object candidate is ``target_object`` (recognition uses it, part recall does not).
    object_shape : {"elongated", "upright"}
        Shape class of the object (the activation gate compares it).
    elongation : float
        Footprint length / width of the object (> 0).
    text_embedding : numpy.ndarray of float32, shape (D,)
        Unit vector of ``instruction`` by ``text_embedder``.
    text_embedder : str
        Name of the text embedder.
    image_embedding : numpy.ndarray of float32, shape (E,)
        Unit vector of the object by ``image_embedder``.
    image_embedder : str
        Name of the image embedder.
    reasoning : str
        The person's reason, in words.
    experience_id : str
        Stable ID (random hex by default).
    created_utc : str
        ISO-8601 creation time.
    source : str
        Who made it (``"human"``, ``"oracle:simulator"`` for benchmark corrections).
    shape_profile : numpy.ndarray of float32, shape (1 + 2B,) or (0,)
        The object's footprint profile as :meth:`tograsp.core.shape_profile.ShapeProfile.as_vector`
        wrote it (length, B slice widths, B slice heights, metres), which recognition compares with
        candidates' profiles; empty (the default) when it was not measured (no depth, or an experience
        older than profiles).
    """

    instruction: str
    action: str
    target_object: str
    part_cue: str
    part_role: Literal["grasp", "avoid", "object"]
    object_shape: Literal["elongated", "upright"]
    elongation: float
    text_embedding: NDArray[np.float32]
    text_embedder: str
    image_embedding: NDArray[np.float32]
    image_embedder: str
    reasoning: str = ""
    experience_id: str = field(default_factory=new_experience_id)
    created_utc: str = field(default_factory=_now)
    source: str = "human"
    shape_profile: NDArray[np.float32] = field(default_factory=lambda: np.zeros(0, np.float32))

    def __post_init__(self) -> None:
        for name in ("instruction", "target_object", "part_cue", "text_embedder", "image_embedder", "experience_id",
                     "source"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise InputError(describe(f"Experience.{name}", "a non-empty string", repr(value)))
        for name in ("action", "reasoning", "created_utc"):
            if not isinstance(getattr(self, name), str):
                raise InputError(describe(f"Experience.{name}", "a string", repr(getattr(self, name))))
        if self.part_role not in PART_ROLES:
            raise InputError(describe("Experience.part_role", "'grasp', 'avoid' or 'object'", repr(self.part_role)))
        if (self.part_role == "object") != (self.part_cue == OBJECT_CUE):
            raise InputError(describe("Experience.part_cue", f"{OBJECT_CUE!r} exactly when part_role is 'object'",
                                      f"part_role {self.part_role!r} with part_cue {self.part_cue!r}"))
        if self.object_shape not in ("elongated", "upright"):
            raise InputError(describe("Experience.object_shape", "'elongated' or 'upright'", repr(self.object_shape)))
        elongation = float(check_finite(self.elongation, "Experience.elongation", ()))
        if elongation <= 0:
            raise InputError(describe("Experience.elongation", "a ratio > 0", elongation))
        set_field(self, "elongation", elongation)
        for name in ("text_embedding", "image_embedding"):
            vector = check_finite(getattr(self, name), f"Experience.{name}", (None,)).astype(np.float32)
            if len(vector) == 0:
                raise InputError(describe(f"Experience.{name}", "a non-empty vector", "an empty one"))
            set_field(self, name, frozen(vector))
        profile = check_finite(self.shape_profile, "Experience.shape_profile", (None,)).astype(np.float32)
        if len(profile):
            ShapeProfile.from_vector(profile)  # refuses a vector that is not a profile
        set_field(self, "shape_profile", frozen(profile))

    @property
    def profile(self) -> ShapeProfile | None:
        """``shape_profile`` as a :class:`~tograsp.core.shape_profile.ShapeProfile` (None when not measured)."""
        return ShapeProfile.from_vector(self.shape_profile) if len(self.shape_profile) else None
