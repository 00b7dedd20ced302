"""Analytic RGB-D scenes for grasping tests: a table with boxes, upright cylinders and polygonal prisms.

Depth is ray-cast exactly (no simulator), so tests know the true geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tograsp.core.observation import Observation


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in the world (table) frame, metres."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]


@dataclass(frozen=True)
class Cylinder:
    """Upright cylinder standing on the table, metres."""

    center_xy: tuple[float, float]
    radius: float
    height: float


@dataclass(frozen=True)
class Prism:
    """Upright right prism on the table whose section is a regular polygon, metres.

    ``sides`` corners on a circle of ``radius`` (the circumradius) about ``center_xy``, the first
    at ``phase`` radians from the world x axis: a faceted body of revolution (a low-poly mesh).
    """

    center_xy: tuple[float, float]
    radius: float
    height: float
    sides: int
    phase: float = 0.0

    def half_spaces(self) -> tuple[np.ndarray, np.ndarray]:
        """(normals (F, 3), offsets (F,)) of the faces: a point x is inside when normals @ x <= offsets."""
        angles = self.phase + (np.arange(self.sides) + 0.5) * 2 * np.pi / self.sides
        apothem = self.radius * np.cos(np.pi / self.sides)
        sides = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(self.sides)])
        offsets = apothem + sides[:, :2] @ np.asarray(self.center_xy, float)
        normals = np.vstack([sides, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
        return normals, np.concatenate([offsets, [self.height, 0.0]])


def look_at(eye, target) -> np.ndarray:
    """T_world_from_cam for an optical-frame camera at ``eye`` looking at ``target`` (world z up)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def render(shapes, T_world_from_cam, K, size=(480, 640), table=True) -> Observation:
    """Ray-cast depth (metres along optical z) of shapes on the table plane z = 0."""
    h, w = size
    v, u = np.mgrid[0:h, 0:w]
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], axis=-1)
    R, origin = T_world_from_cam[:3, :3], T_world_from_cam[:3, 3]
    rays = rays_cam.reshape(-1, 3) @ R.T  # world directions with optical z = 1
    t_best = np.full(len(rays), np.inf)
    if table:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -origin[2] / rays[:, 2]
        t_best = np.where((t > 0) & np.isfinite(t), t, t_best)
    for shape in shapes:
        if isinstance(shape, Box):
            lo = np.asarray(shape.center) - shape.half
            hi = np.asarray(shape.center) + shape.half
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = (lo - origin) / rays, (hi - origin) / rays
            t_near = np.nanmax(np.minimum(t1, t2), axis=1)
            t_far = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (t_near <= t_far) & (t_near > 0)
        elif isinstance(shape, Prism):  # a convex polyhedron: the ray's interval inside every half-space
            normals, offsets = shape.half_spaces()
            with np.errstate(divide="ignore", invalid="ignore"):
                along = rays @ normals.T  # (R, F)
                t_face = (offsets - origin @ normals.T) / along
            t_near = np.where(along < 0, t_face, -np.inf).max(axis=1)
            t_far = np.where(along > 0, t_face, np.inf).min(axis=1)
            parallel_outside = ((np.abs(along) < 1e-12) & (origin @ normals.T > offsets)).any(axis=1)
            hit = (t_near <= t_far) & (t_near > 0) & ~parallel_outside
        else:
            c = np.asarray(shape.center_xy)
            o, d = origin[:2] - c, rays[:, :2]
            a = (d * d).sum(1)
            b = 2 * (d @ o)
            disc = b * b - 4 * a * (o @ o - shape.radius ** 2)
            sq = np.sqrt(np.maximum(disc, 0))
            t_side = (-b - sq) / (2 * a)
            z_side = origin[2] + t_side * rays[:, 2]
            side = (disc >= 0) & (t_side > 0) & (z_side >= 0) & (z_side <= shape.height)
            t_top = (shape.height - origin[2]) / rays[:, 2]
            p_top = origin[:2] + t_top[:, None] * d
            top = (np.linalg.norm(p_top - c, axis=1) <= shape.radius) & (t_top > 0)
            t_near = np.where(top, t_top, np.where(side, t_side, np.inf))
            hit = top | side
        t_best = np.where(hit & (t_near < t_best), t_near, t_best)
    depth = np.where(np.isfinite(t_best), t_best, 0.0).reshape(h, w).astype(np.float32)  # optical z since ray z = 1
    rgb = np.full((h, w, 3), 128, np.uint8)
    return Observation(rgb, depth, K, T_world_from_cam, base_frame="world")
