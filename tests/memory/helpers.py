"""Hand-made experiences and fake embedders whose similarities the tests control exactly."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tograsp.core.shape_profile import ShapeProfile
from tograsp.memory.experience import Experience


def unit(similarity: float) -> np.ndarray:
    """A 2-D float32 unit vector whose dot product with (1, 0) is ``similarity``."""
    return np.array([similarity, math.sqrt(max(1.0 - similarity**2, 0.0))], np.float32)


QUERY = unit(1.0)  # what the fake embedders return for the query


def profile(length_m: float = 0.31, bins: int = 4) -> np.ndarray:
    """A measured shape profile as an experience keeps it (:meth:`ShapeProfile.as_vector`: float32, (1 + 2 bins,))."""
    widths = np.linspace(0.012, 0.047, bins) + 1e-7 / 3
    heights = np.linspace(0.03, 0.0, bins) + 1 / 7000
    return ShapeProfile(length_m, widths, heights).as_vector()


def experience(**overrides: Any) -> Experience:
    """An experience with every field set (override any of them)."""
    fields: dict[str, Any] = dict(
        instruction="Sweep the hammer across the table", action="sweep", target_object="hammer",
        part_cue="wide thick end", part_role="grasp", object_shape="elongated", elongation=4.0,
        text_embedding=unit(0.9), text_embedder="fake-text", image_embedding=unit(0.9), image_embedder="fake-image",
        reasoning="the head does the sweeping", source="human")
    fields.update(overrides)
    return Experience(**fields)


class FakeText:
    """A TextEmbedder: every query text maps to :data:`QUERY` unless listed in ``vectors``."""

    def __init__(self, name: str = "fake-text", vectors: dict[str, np.ndarray] | None = None) -> None:
        self.name, self.vectors, self.calls = name, vectors or {}, []

    def embed(self, texts: list[str]) -> np.ndarray:
        self.calls.append(list(texts))
        return np.stack([self.vectors.get(t, QUERY) for t in texts]).astype(np.float32) if texts \
            else np.zeros((0, 2), np.float32)


class FakeImage:
    """An ImageEmbedder returning a fixed vector (:data:`QUERY` by default) for any object."""

    def __init__(self, name: str = "fake-image", vector: np.ndarray | None = None) -> None:
        self.name, self.vector, self.calls = name, QUERY if vector is None else vector, 0

    def embed(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        self.calls += 1
        return self.vector.copy()
