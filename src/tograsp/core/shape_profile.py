"""The shape-profile record: an object's footprint width and height, slice by slice along its length.

Measured by :func:`tograsp.perception.profile.shape_profile` (see that module for how and why), kept
by experiences (:attr:`tograsp.memory.experience.Experience.shape_profile`) and compared by
recognition (:func:`tograsp.memory.recognition.recognise_target`) with :func:`profile_distance`.
Which end comes first is arbitrary (a principal axis has no sign), so the distance compares both
orders and keeps the nearer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tograsp.core._arrays import frozen, set_field
from tograsp.core.errors import InputError, describe
from tograsp.core.geometry import check_finite

__all__ = ["ShapeProfile", "profile_distance"]


@dataclass(frozen=True, eq=False)
class ShapeProfile:
    """The footprint profile of one object (see the module docstring); base frame, metres.

    Attributes
    ----------
    length_m : float
        Extent along the footprint's principal axis (1st-99th percentile), > 0.
    widths_m : numpy.ndarray of float64, shape (B,)
        Per slice along the axis, the extent across it (5th-95th percentile), >= 0.
    heights_m : numpy.ndarray of float64, shape (B,)
        Per slice, the 95th-percentile height above the table, >= 0 (0 where unseen).
    """

    length_m: float
    widths_m: NDArray[np.float64]
    heights_m: NDArray[np.float64]

    def __post_init__(self) -> None:
        length = float(check_finite(self.length_m, "ShapeProfile.length_m", ()))
        if length <= 0:
            raise InputError(describe("ShapeProfile.length_m", "a length > 0 m", length))
        set_field(self, "length_m", length)
        widths = check_finite(self.widths_m, "ShapeProfile.widths_m", (None,)).astype(np.float64)
        heights = check_finite(self.heights_m, "ShapeProfile.heights_m", (len(widths),)).astype(np.float64)
        if len(widths) < 1 or (widths < 0).any() or (heights < 0).any():
            smallest = float(min(widths.min(), heights.min())) if len(widths) else None
            raise InputError(describe("ShapeProfile.widths_m, heights_m", "at least one slice, none negative",
                                      f"{len(widths)} slices, smallest value {smallest}"))
        set_field(self, "widths_m", frozen(widths))
        set_field(self, "heights_m", frozen(heights))

    @property
    def bins(self) -> int:
        """Number of slices."""
        return len(self.widths_m)

    def as_vector(self) -> NDArray[np.float32]:
        """``[length_m, widths_m..., heights_m...]``, shape (1 + 2B,), float32 (how an experience stores it)."""
        return np.concatenate([[self.length_m], self.widths_m, self.heights_m]).astype(np.float32)

    @classmethod
    def from_vector(cls, vector: NDArray[np.floating]) -> ShapeProfile:
        """The profile :meth:`as_vector` wrote.

        Raises
        ------
        InputError
            For a vector that is not ``1 + 2B`` long with B >= 1, or holds bad values.
        """
        v = np.asarray(vector, np.float64).ravel()
        if len(v) < 3 or len(v) % 2 != 1:
            raise InputError(describe("shape profile vector", "[length, B widths, B heights] with B >= 1",
                                      f"{len(v)} values"))
        bins = (len(v) - 1) // 2
        return cls(float(v[0]), v[1:1 + bins], v[1 + bins:])


def profile_distance(a: ShapeProfile, b: ShapeProfile) -> float:
    """How far two profiles are apart, metres: the root mean square over the slices of the width and height
    differences, with the lengths' difference as one more slice's, the nearer of ``b``'s two orders.

    Raises
    ------
    InputError
        When the profiles have different numbers of slices.
    """
    if a.bins != b.bins:
        raise InputError(describe("profiles", "the same number of slices", f"{a.bins} and {b.bins}",
                                  "Measure both with the same bins."))
    best = np.inf
    for widths, heights in ((b.widths_m, b.heights_m), (b.widths_m[::-1], b.heights_m[::-1])):
        squares = float(np.mean((a.widths_m - widths) ** 2 + (a.heights_m - heights) ** 2))
        best = min(best, squares)
    return float(np.sqrt(best + (a.length_m - b.length_m) ** 2 / a.bins))
