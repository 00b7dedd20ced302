"""Non-maximum suppression of grasps, treating the 180-degree flip about the approach as one grasp."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import InputError, describe
from tograsp.core.grasps import GraspSet

__all__ = ["grasp_rotation_distance", "nms_order", "grasp_nms"]

_FLIP = np.diag([1.0, -1.0, -1.0])  # 180 degrees about the approach (x) axis


def grasp_rotation_distance(R_a: NDArray[np.float64], R_b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle in radians between grasp rotations, the same for a grasp and its flip.

    Parameters
    ----------
    R_a : numpy.ndarray, shape (3, 3)
    R_b : numpy.ndarray, shape (M, 3, 3)

    Returns
    -------
    numpy.ndarray, shape (M,)
        ``min(angle(R_a, R_b), angle(R_a, R_b @ Rx(pi)))`` in [0, pi].
    """
    rel = np.einsum("ji,mjk->mik", R_a, R_b)  # R_a^T R_b
    trace = np.trace(rel, axis1=1, axis2=2)
    trace_flip = np.trace(rel @ _FLIP, axis1=1, axis2=2)
    cos = (np.maximum(trace, trace_flip) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def nms_order(grasps: GraspSet) -> NDArray[np.int64]:
    """Indices sorted by descending score; ties broken by the pose values, so input order never matters."""
    keys = [grasps.poses.reshape(len(grasps), -1)[:, i] for i in range(15, -1, -1)]
    return np.lexsort(keys + [-grasps.scores]).astype(np.int64)


def grasp_nms(grasps: GraspSet, distance_m: float = 0.03, angle_deg: float = 30.0) -> NDArray[np.int64]:
    """Greedy NMS: keep the best grasp, drop those within ``distance_m`` *and* ``angle_deg`` of it, repeat.

    Parameters
    ----------
    grasps : GraspSet
    distance_m : float
        Fingertip-centre distance below which two grasps may be duplicates.
    angle_deg : float
        Rotation distance (flip-invariant) below which two grasps may be duplicates.

    Returns
    -------
    numpy.ndarray of int64
        Indices of the kept grasps, best first. Applying NMS to the kept set keeps
        all of it (idempotent), and the result does not depend on input order.
    """
    if distance_m < 0 or not 0 <= angle_deg <= 180:
        raise InputError(describe("distance_m/angle_deg", "distance >= 0 and angle in [0, 180]",
                                  (distance_m, angle_deg)))
    order = nms_order(grasps)
    centers = grasps.poses[order, :3, 3]
    rotations = grasps.poses[order, :3, :3]
    angle_rad = np.deg2rad(angle_deg)
    suppressed = np.zeros(len(order), bool)
    kept: list[int] = []
    for i in range(len(order)):
        if suppressed[i]:
            continue
        kept.append(i)
        rest = np.arange(i + 1, len(order))
        rest = rest[~suppressed[rest]]
        if rest.size == 0:
            continue
        close = np.linalg.norm(centers[rest] - centers[i], axis=1) < distance_m
        if close.any():
            near = rest[close]
            similar = grasp_rotation_distance(rotations[i], rotations[near]) < angle_rad
            suppressed[near[similar]] = True
    return order[np.asarray(kept, dtype=np.int64)]
