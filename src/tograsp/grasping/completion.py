"""Symmetry completion of round bodies seen from one side.

A single RGB-D view sees the front of a cup, a can or a kettle; its back is hidden. A side
grasp across such a body needs a jaw on that hidden back, so a proposer that only trusts
seen points can only close across the visible width, facing the camera, even when that
side is the one the task keeps free (a mug's handle). Bodies of revolution standing on the
table are common enough on a tabletop to be worth the one assumption this module makes:
**a cluster whose horizontal cross-sections are circles about one vertical axis continues
as that circle where it is hidden**.

:func:`fit_round_bodies` tests that assumption per object cluster, with scale-free tests
only (no size of any object family enters):

1. the cluster is cut into horizontal slices ``slice_height_m`` thick (two voxels);
2. each slice with enough points gets a circle fitted by least squares (Kasa's algebraic
   fit), refitted twice without the points off the circle by more than
   ``max(2.5 rms, voxel / 2)`` (a handle, a spout) and, given normals, without the points whose
   surface faces the axis (the far inner wall of a cup, seen through its opening);
3. a slice is round when its inliers are at least ``min_inlier_fraction`` of its points,
   the circle explains them within ``max_residual`` of its radius or ``residual_floor_voxels``
   of a voxel, whichever is larger (rms), and they cover at least ``min_arc_deg`` of it (a
   flat face, or a box's corner, is not a circle seen over a quarter turn);
4. the body is round when most slices (``min_round_fraction``) are, and their centres share
   one vertical axis within ``max_axis_offset`` of the radius.

:func:`completion_points` then places points on each round slice where nothing was seen (at
voxel spacing, outward normals), and :meth:`RoundBody.shadows` tells the proposer's
free-space check that a finger behind the body, but outside it, is in the body's own shadow
rather than inside unknown matter.

Frames and units: points in the camera frame (metres); ``up`` is the table's unit normal
(towards the camera side); heights are measured from the table plane.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, describe
from tograsp.core.pointcloud import Plane

__all__ = ["RoundBodyConfig", "RoundBody", "fit_round_bodies", "completion_points"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RoundBodyConfig:
    """Tests of :func:`fit_round_bodies` (see the module docstring).

    Attributes
    ----------
    slice_height_m : float
        Thickness of a horizontal slice; two 5 mm voxels, so a slice holds a ring of voxels.
    min_slice_points : int
        Fewest points a slice needs before a circle is fitted to it (a circle has 3 unknowns).
    max_residual : float
        Largest rms distance of a slice's inliers from its circle, as a fraction of the radius.
        Measured on the own tune split (seeds 0-5 of each family, angled camera, 5 mm voxels):
        the median slice of cups, mugs, travel mugs, bottles, thermoses and pots lay at
        0.006-0.040 of the radius, of boxes at 0.11-0.14, of hammers above 0.34 (kettles
        0.04-0.24: faceted and tapered). 0.05 lies in that gap, near its round side, so a faceted
        body is not forced round.
    residual_floor_voxels : float
        The least rms residual allowed, in voxels, whatever the radius: averaged voxels scatter
        about a true circle by a fixed fraction of a voxel, which is a larger fraction of a small
        radius than of a large one, so a relative test alone refuses small round bodies. Measured
        with 5 mm voxels (median slice per object, the same views as ``max_residual``): round
        bodies of the own tune split 0.66-1.72 mm (mugs, cups, travel mugs, thermoses, bottles,
        pots), boxes 3.0-4.2 mm, kettles 2.1 mm and more; on the robosuite development set the
        can 0.75 mm, the low-poly (faceted) bottle 1.3 mm (0.057 of its 25 mm radius: refused
        by the relative test alone), the milk carton 2.5 mm, the bread 2.7 mm. 0.4 voxel (2 mm)
        lies in the middle of the gap between 1.72 and 2.5 mm.
    min_arc_deg : float
        Least angle of the circle the inliers must cover (the circle minus its largest gap):
        the fit of a shorter arc is poorly conditioned. A design choice (a single view sees about
        160 degrees of a body's outside), not fitted.
    min_inlier_fraction : float
        Least share of a slice's outward-facing points (all, without normals) on its circle; a
        design choice, not fitted.
    min_round_fraction : float
        Least share of the fitted slices that must be round for the body to be completed; a
        design choice (most of it), not fitted.
    max_axis_offset : float
        Largest horizontal distance of a round slice's centre from the body's axis, as a
        fraction of that slice's radius; a design choice, not fitted.
    max_radius_m : float
        Largest radius completed: a wall wider than 60 cm is a table edge or a room, not an object.
    """

    slice_height_m: float = 0.01
    min_slice_points: int = 8
    max_residual: float = 0.05
    residual_floor_voxels: float = 0.4
    min_arc_deg: float = 100.0
    min_inlier_fraction: float = 0.6
    min_round_fraction: float = 0.6
    max_axis_offset: float = 0.15
    max_radius_m: float = 0.3

    def __post_init__(self) -> None:
        def refuse(name: str, expected: str) -> ConfigError:
            return ConfigError(describe(f"RoundBodyConfig.{name}", expected, repr(getattr(self, name)),
                                        f"The default is {getattr(RoundBodyConfig, name)!r}."))

        points = self.min_slice_points
        if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 3 <= points <= 1_000_000:
            raise refuse("min_slice_points", "an integer in [3, 1000000] (a circle has 3 unknowns)")
        for name, low, open_low, high in (
                ("slice_height_m", 0.0, True, 1.0), ("max_residual", 0.0, True, 1.0),
                ("residual_floor_voxels", 0.0, False, 10.0),
                ("min_arc_deg", 0.0, False, 360.0), ("min_inlier_fraction", 0.0, False, 1.0),
                ("min_round_fraction", 0.0, False, 1.0), ("max_axis_offset", 0.0, False, 10.0),
                ("max_radius_m", 0.0, True, 10.0)):
            value = getattr(self, name)
            number = isinstance(value, (int, float, np.floating)) and not isinstance(value, bool)
            if not (number and (low < value if open_low else low <= value) and value <= high):
                raise refuse(name, f"a number in {'(' if open_low else '['}{low:g}, {high:g}]")


@dataclass(frozen=True, eq=False)
class RoundBody:
    """A body of revolution about a vertical axis, fitted to one cluster.

    Attributes
    ----------
    axis_point : numpy.ndarray, shape (3,)
        Where the axis meets the table plane, camera frame, metres.
    up : numpy.ndarray, shape (3,)
        The axis direction (the table's normal), unit.
    heights_m : numpy.ndarray, shape (S,)
        Heights above the table of the round slices' middles, increasing.
    radii_m : numpy.ndarray, shape (S,)
        The radius at each of those heights.
    slice_height_m : float
        Thickness of a slice.
    seen_angles : tuple of numpy.ndarray
        Per slice, the angles (radians, in the body's plane axes) of the points seen on the circle.
    label : int
        The cluster label the body was fitted to.
    top_m : float
        Height of the cluster's highest point: above the last round slice (a rim, a lid seen
        with the inside of the opening) the body is taken to keep that slice's radius up to here.
    """

    axis_point: NDArray[np.float64]
    up: NDArray[np.float64]
    heights_m: NDArray[np.float64]
    radii_m: NDArray[np.float64]
    slice_height_m: float
    seen_angles: tuple[NDArray[np.float64], ...]
    label: int
    top_m: float = 0.0

    @property
    def highest_m(self) -> float:
        """The body's height: its cluster's top, or the last round slice's upper edge if that is higher."""
        return max(self.top_m, float(self.heights_m[-1]) + self.slice_height_m / 2)

    @property
    def plane_axes(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Two unit vectors spanning the horizontal plane (the angles' 0 and 90 degrees)."""
        return _plane_axes(self.up)

    def cylindrical(self, points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(radial distance from the axis, height above the table) of ``points`` (N, 3)."""
        rel = np.asarray(points, dtype=np.float64) - self.axis_point
        height = rel @ self.up
        radial = np.linalg.norm(rel - height[..., None] * self.up, axis=-1)
        return radial, height

    def radius_at(self, height_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """The radius at each height: the nearest round slice's beyond them, NaN below the table or above the top."""
        h = np.asarray(height_m, dtype=np.float64)
        top = self.highest_m
        inside = (h >= 0.0) & (h <= top)
        radius = np.interp(h, self.heights_m, self.radii_m)
        return np.where(inside, radius, np.nan)

    def shadows(self, samples: NDArray[np.float64], occluders: NDArray[np.float64], tolerance_m: float
                ) -> NDArray[np.bool_]:
        """True where a sample hidden behind ``occluders`` is in this body's own shadow.

        A sample is in the shadow when the surface that hides it (the seen point at its
        pixel, ``occluders``) belongs to this body, that is lies on or within it up to
        ``tolerance_m`` (its wall, its top, the inside of its opening), and the sample itself is
        outside the body (farther from the axis than the radius at its height, or above or
        below the body): the space behind a round body and outside it.
        """
        radial_o, height_o = self.cylindrical(occluders)
        top = self.highest_m
        within = (height_o >= -tolerance_m) & (height_o <= top + tolerance_m)
        on_body = within & (radial_o <= self.radius_at(np.clip(height_o, 0.0, top)) + tolerance_m)
        radial_s, height_s = self.cylindrical(samples)
        radius_s = self.radius_at(height_s)
        outside = ~(radial_s < radius_s)  # NaN radius (above or below the body) counts as outside
        return on_body & outside


def _plane_axes(up: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(up, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(up, e1)


def _fit_circle(xy: NDArray[np.float64]) -> tuple[NDArray[np.float64], float] | None:
    """Least-squares circle (Kasa) through 2-D points: (centre, radius), or None when degenerate."""
    design = np.column_stack([2 * xy, np.ones(len(xy))])
    target = (xy ** 2).sum(axis=1)
    solution, _, rank, _ = np.linalg.lstsq(design, target, rcond=None)
    if rank < 3:
        return None
    centre = solution[:2]
    squared = solution[2] + centre @ centre
    if not np.isfinite(squared) or squared <= 0:
        return None
    return centre, float(np.sqrt(squared))


def _arc_covered(angles: NDArray[np.float64]) -> float:
    """Angle of the circle (radians) covered by points at ``angles``: 2 pi minus the largest gap."""
    if len(angles) < 2:
        return 0.0
    ordered = np.sort(np.mod(angles, 2 * np.pi))
    gaps = np.diff(np.concatenate([ordered, ordered[:1] + 2 * np.pi]))
    return float(2 * np.pi - gaps.max())


def _round_slice(xy: NDArray[np.float64], voxel_m: float, cfg: RoundBodyConfig,
                 normals_xy: NDArray[np.float64] | None = None):
    """(centre, radius, inlier mask) of a slice whose points are a circle seen over an arc, else None.

    ``normals_xy`` (N, 2), the horizontal part of each point's surface normal: a point whose
    surface faces the circle's centre is an inside wall, never an inlier.
    """
    inliers = np.ones(len(xy), bool)
    fit = None
    for _ in range(3):
        if inliers.sum() < cfg.min_slice_points:
            return None
        fit = _fit_circle(xy[inliers])
        if fit is None:
            return None
        centre, radius = fit
        offsets = xy - centre
        residual = np.abs(np.linalg.norm(offsets, axis=1) - radius)
        rms = float(np.sqrt(np.mean(residual[inliers] ** 2)))
        inliers = residual <= max(2.5 * rms, voxel_m / 2)
        outside = np.ones(len(xy), bool) if normals_xy is None else (offsets * normals_xy).sum(axis=1) >= 0
        inliers &= outside
    assert fit is not None
    centre, radius = fit
    if not (2 * voxel_m <= radius <= cfg.max_radius_m) or not inliers.any() \
            or inliers.sum() < cfg.min_inlier_fraction * outside.sum():  # no inlier: every point faced the centre
        return None
    residual = np.abs(np.linalg.norm(xy[inliers] - centre, axis=1) - radius)
    if np.sqrt(np.mean(residual ** 2)) > max(cfg.max_residual * radius, cfg.residual_floor_voxels * voxel_m):
        return None
    rel = xy[inliers] - centre
    if _arc_covered(np.arctan2(rel[:, 1], rel[:, 0])) < np.deg2rad(cfg.min_arc_deg):
        return None
    return centre, radius, inliers


def fit_round_bodies(points: NDArray[np.float64], labels: NDArray[np.int64], table: Plane, voxel_m: float,
                     config: RoundBodyConfig | None = None, normals: NDArray[np.float64] | None = None
                     ) -> list[RoundBody]:
    """The clusters of ``points`` that are round bodies standing on ``table``.

    Parameters
    ----------
    points : numpy.ndarray, shape (N, 3)
        Object points above the table, camera frame, metres.
    labels : numpy.ndarray of int, shape (N,)
        Cluster label per point (-1: noise, ignored).
    table : Plane
        The table plane; its normal is the bodies' axis direction.
    voxel_m : float
        The points' spacing (voxel size), metres.
    config : RoundBodyConfig, optional
    normals : numpy.ndarray, shape (N, 3), optional
        Unit surface normals per point: with them an inside wall seen through an opening is
        told from the outside wall (see :func:`_round_slice`).

    Returns
    -------
    list of RoundBody
        One per cluster that passed every test, in label order.
    """
    cfg = config or RoundBodyConfig()
    up = np.asarray(table.normal, dtype=np.float64)
    e1, e2 = _plane_axes(up)
    height = table.signed_distance(points)
    # the foot of the camera's origin on the table: an origin for the plane coordinates
    origin = -table.offset * up
    rel = points - origin
    xy_all = np.column_stack([rel @ e1, rel @ e2])
    nxy_all = None if normals is None else np.column_stack([normals @ e1, normals @ e2])
    bodies = []
    for label in np.unique(labels[labels >= 0]):
        members = labels == label
        h, xy = height[members], xy_all[members]
        nxy = None if nxy_all is None else nxy_all[members]
        lowest = float(h.min())
        index = np.floor((h - lowest) / cfg.slice_height_m).astype(np.int64)
        fitted, round_slices = 0, []
        for k in np.unique(index):
            in_slice = index == k
            if in_slice.sum() < cfg.min_slice_points:
                continue
            fitted += 1
            found = _round_slice(xy[in_slice], voxel_m, cfg, None if nxy is None else nxy[in_slice])
            if found is not None:
                round_slices.append((lowest + (k + 0.5) * cfg.slice_height_m, *found, xy[in_slice]))
        if not fitted or len(round_slices) < max(2, cfg.min_round_fraction * fitted):
            continue
        axis_xy = np.median(np.array([s[1] for s in round_slices]), axis=0)
        agreeing = [s for s in round_slices if np.linalg.norm(s[1] - axis_xy) <= cfg.max_axis_offset * s[2]]
        if len(agreeing) < max(2, cfg.min_round_fraction * fitted):
            continue
        heights, radii, seen = [], [], []
        for mid, _, _, inliers, slice_xy in agreeing:
            offsets = slice_xy[inliers] - axis_xy
            radial = np.linalg.norm(offsets, axis=1)
            heights.append(mid)
            radii.append(float(np.median(radial)))
            seen.append(np.arctan2(offsets[:, 1], offsets[:, 0]))
        axis_point = origin + axis_xy[0] * e1 + axis_xy[1] * e2
        bodies.append(RoundBody(axis_point=axis_point, up=up, heights_m=np.asarray(heights),
                                radii_m=np.asarray(radii), slice_height_m=cfg.slice_height_m,
                                seen_angles=tuple(seen), label=int(label), top_m=float(h.max())))
        logger.debug("round body: cluster %d, %d of %d slices round, radius %.3f-%.3f m", label, len(agreeing),
                     fitted, min(radii), max(radii))
    return bodies


def completion_points(body: RoundBody, voxel_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points and outward normals on the parts of ``body``'s round slices that were not seen.

    On every slice, at heights one voxel apart and angles one voxel of arc apart, a point is
    placed where no seen point lies within two voxels of arc; above the last round slice, up
    to the body's top, the last slice's radius and seen arc continue.

    Returns
    -------
    points, normals : numpy.ndarray, shape (M, 3)
        Camera frame; normals are unit and point away from the axis.
    """
    e1, e2 = body.plane_axes
    points, normals = [], []
    rows = max(1, int(round(body.slice_height_m / voxel_m)))
    slices = list(zip(body.heights_m, body.radii_m, body.seen_angles, strict=True))
    mid = body.heights_m[-1] + body.slice_height_m
    while mid - body.slice_height_m / 2 < body.top_m:  # above the last round slice, up to the top
        slices.append((mid, body.radii_m[-1], body.seen_angles[-1]))
        mid += body.slice_height_m
    for mid, radius, seen in slices:
        count = max(8, int(np.ceil(2 * np.pi * radius / voxel_m)))
        angles = np.arange(count) * (2 * np.pi / count)
        gap = np.abs(np.angle(np.exp(1j * (angles[:, None] - seen[None, :])))).min(axis=1)
        hidden = angles[gap > 2 * voxel_m / radius]
        if not len(hidden):
            continue
        radial = np.cos(hidden)[:, None] * e1 + np.sin(hidden)[:, None] * e2
        for row in range(rows):
            h = mid - body.slice_height_m / 2 + (row + 0.5) * body.slice_height_m / rows
            if h > body.top_m:
                break
            points.append(body.axis_point + h * body.up + radius * radial)
            normals.append(radial)
    if not points:
        empty = np.empty((0, 3))
        return empty, empty
    return np.concatenate(points), np.concatenate(normals)
