"""An object's shape profile: its footprint's width and its height, slice by slice along its length.

Size alone (length, widest section, taper; :class:`tograsp.perception.parts.ObjectGeometry`)
tells a knife, a fork, a comb and a spoon apart poorly: they lie flat, about as long and as
narrow. Their **profiles** differ: a fork widens at its tines, a spoon at its bowl, a knife's
blade is thinner than its handle, a comb is an even strip. A taught object (a correction saying
"this is the knife") keeps the profile of the candidate it was taught on, and recognition in
clutter (:func:`tograsp.memory.recognition.recognise_target`) compares a candidate's profile with
it, as it compares their looks.

The profile is measured in the base frame on the object's visible depth points, heights above
the table plane: the footprint's principal axis (the points' ``x, y`` about their mean) runs from
the 1st to the 99th percentile of the points along it (``length_m``), cut into ``bins`` equal
slices; each slice's width is the 5th-95th percentile extent of its points across the axis and
its height their 95th-percentile height above the table (0 for a slice with fewer than 3
points: a gap the camera does not see). Absolute sizes, in metres: a taught profile is one
object's, and a smaller or larger one of the same family differs by a few millimetres a slice.

Which end comes first is arbitrary (the axis has no sign), so :func:`profile_distance` compares
both orders and keeps the nearer. A single view sees about half of a round body: profiles of
standing objects say little, those of lying tools most.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import InputError, describe
from tograsp.core.geometry import transform_points
from tograsp.core.observation import Observation
from tograsp.core.shape_profile import ShapeProfile, profile_distance

__all__ = ["DEFAULT_BINS", "ShapeProfile", "shape_profile", "measured_profile", "profile_distance"]

#: Slices of a profile by default (6, 10 and 16 recognised 38-39 of the 45 targets (42 isolated) of the clutter
#: benchmark's tune split alike, docs/benchmarks.md).
DEFAULT_BINS = 10
#: Fewest points of a slice for its width and height to be measured.
_MIN_SLICE_POINTS = 3


def shape_profile(observation: Observation, mask: NDArray[np.bool_], table_z_m: float,
                  bins: int = DEFAULT_BINS, min_points: int = 20) -> ShapeProfile:
    """The :class:`ShapeProfile` of the object in ``mask`` (see the module docstring).

    Parameters
    ----------
    observation : Observation
        The RGB-D frame (its depth and ``T_base_from_cam``).
    mask : numpy.ndarray of bool, shape (H, W)
        The object's pixels.
    table_z_m : float
        Height of the table plane in the base frame, metres.
    bins : int
        Slices along the axis (>= 1).
    min_points : int
        Fewest valid depth points to measure a profile.

    Raises
    ------
    InputError
        For fewer than ``min_points`` valid depth points, a footprint without length, or ``bins`` < 1.
    """
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise InputError(describe("bins", "an integer >= 1", repr(bins)))
    _, points_cam = observation.points_cam(observation.check_mask(mask))
    if len(points_cam) < max(min_points, 3):
        raise InputError(describe("mask", f"at least {max(min_points, 3)} pixels of valid depth", len(points_cam),
                                  "A profile needs the object's depth; isolate a larger part of it."))
    points = transform_points(observation.T_base_from_cam, points_cam)
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    heights = points[:, 2] - float(table_z_m)
    _, vectors = np.linalg.eigh(np.cov(xy.T))
    along, across = xy @ vectors[:, 1], xy @ vectors[:, 0]
    low, high = np.percentile(along, [1, 99])
    if not high - low > 1e-4:
        raise InputError(describe("mask", "an object with a footprint at least 0.1 mm long",
                                  f"{max(high - low, 0.0) * 1000:.3f} mm"))
    index = np.clip(((along - low) / (high - low) * bins).astype(np.int64), 0, bins - 1)
    widths, tops = np.zeros(bins), np.zeros(bins)
    for k in range(bins):
        inside = index == k
        if np.count_nonzero(inside) >= _MIN_SLICE_POINTS:
            lo, hi = np.percentile(across[inside], [5, 95])
            widths[k] = hi - lo
            tops[k] = max(float(np.percentile(heights[inside], 95)), 0.0)
    return ShapeProfile(float(high - low), widths, tops)


def measured_profile(observation: Observation, mask: NDArray[np.bool_], table_z_m: float | None,
                     bins: int = DEFAULT_BINS) -> ShapeProfile | None:
    """:func:`shape_profile`, or None where it cannot be measured (no table height, too little depth): what a
    correction keeps with its experience and what recognition compares, where a missing profile only means
    that the shape cue is not weighed."""
    if table_z_m is None:
        return None
    try:
        return shape_profile(observation, mask, table_z_m, bins)
    except InputError:
        return None
