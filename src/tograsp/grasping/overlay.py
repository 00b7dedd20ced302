"""The numbered candidate overlay the critic sees: IDs at grasp pixels and small projected grippers."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from PIL import Image, ImageDraw, ImageFont

from tograsp.core.errors import InputError, describe
from tograsp.core.geometry import check_rgb, invert_transform, project_points
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import GripperGeometry
from tograsp.core.observation import Observation
from tograsp.core.records import Descriptor

__all__ = ["draw_candidate_overlay", "gripper_skeleton", "overlay_crop_box"]

_PALETTE = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240),
            (240, 50, 230), (210, 245, 60), (250, 190, 212), (0, 128, 128), (220, 190, 255), (170, 110, 40)]


def gripper_skeleton(gripper: GripperGeometry, width_m: float) -> NDArray[np.float64]:
    """(6, 3) points of a gripper drawing in the grasp frame.

    Order: left tip, left base, right base, right tip, palm centre, approach tail.
    """
    w = min(max(width_m, 0.0), gripper.max_width_m) / 2
    fl = gripper.finger_length_m
    return np.array([[0.0, -w, 0.0], [-fl, -w, 0.0], [-fl, w, 0.0], [0.0, w, 0.0], [-fl, 0.0, 0.0],
                     [-fl - 0.04, 0.0, 0.0]])


def _label_position(u: float, v: float, r: float, placed: list[tuple[float, float, float]],
                    size: tuple[int, int]) -> tuple[float, float]:
    """A label centre near (u, v) that overlaps no placed label and stays in the image (first free of a spiral)."""
    w, h = size
    for distance in (1.6 * r, 2.6 * r, 3.6 * r, 4.8 * r, 6.0 * r):
        for angle in np.deg2rad([-45, -135, 45, 135, -90, 90, 0, 180, -20, -160, 20, 160]):
            cx, cy = u + distance * np.cos(angle), v + distance * np.sin(angle)
            if not (r <= cx <= w - r and r <= cy <= h - r):
                continue
            if all((cx - px) ** 2 + (cy - py) ** 2 >= (r + pr + 2) ** 2 for px, py, pr in placed):
                return float(cx), float(cy)
    return float(np.clip(u + 1.6 * r, r, w - r)), float(np.clip(v - 1.6 * r, r, h - r))


def overlay_crop_box(
    points_uv: NDArray[np.float64], image_size: tuple[int, int], margin_px: float = 60.0, min_width_px: float = 200.0
) -> tuple[int, int, int, int]:
    """A crop ``(u0, v0, u1, v1)`` of the image's aspect ratio around ``points_uv`` (N, 2), inside the image.

    Used to zoom the overlay on small objects: the crop holds every point with
    ``margin_px`` to spare and is at least ``min_width_px`` wide.
    """
    w, h = image_size
    pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return 0, 0, w, h
    lo, hi = pts.min(axis=0) - margin_px, pts.max(axis=0) + margin_px
    aspect = w / h
    width = max(hi[0] - lo[0], (hi[1] - lo[1]) * aspect, min_width_px)
    width = min(width, w)
    height = width / aspect
    cu, cv = (lo + hi) / 2
    u0 = int(round(np.clip(cu - width / 2, 0, w - width)))
    v0 = int(round(np.clip(cv - height / 2, 0, h - height)))
    return u0, v0, int(round(u0 + width)), int(round(v0 + height))


def _near_view(uv: NDArray[np.float64], size: tuple[int, int]) -> bool:
    """Whether the (N, 2) view pixels lie within one view size of the view.

    PIL rasterises a line pixel by pixel: a projection far outside the image (a huge focal
    length, a gripper next to the camera's plane) would take minutes to draw, for nothing seen.
    """
    w, h = size
    return bool(np.all(np.isfinite(uv)) and np.all((uv >= [-w, -h]) & (uv <= [2 * w, 2 * h])))


def draw_candidate_overlay(
    observation: Observation,
    grasps_base: GraspSet,
    descriptors: Sequence[Descriptor],
    gripper: GripperGeometry,
    highlight_id: int | None = None,
    font_size: int = 15,
    crop: tuple[int, int, int, int] | None = None,
) -> NDArray[np.uint8]:
    """Draw each candidate's gripper and its ID on the RGB image.

    Parameters
    ----------
    observation : Observation
        Image and calibration.
    grasps_base : GraspSet
        The described grasps in the base frame, in descriptor order.
    descriptors : sequence of Descriptor
        One per grasp; the ID drawn is ``descriptor.id``.
    gripper : GripperGeometry
        Drawn at each grasp's width.
    highlight_id : int, optional
        A candidate drawn thicker, with a ring (the selected one).
    font_size : int
        Label size in pixels (15 is readable at 640x480).
    crop : tuple of int, optional
        ``(u0, v0, u1, v1)`` region of the image to zoom to (see :func:`overlay_crop_box`);
        it is scaled back to the image's size, and drawn at that scale. The descriptors'
        ``pixel_uv`` stay in full-image pixels: ``u_overlay = (u - u0) * W / (u1 - u0)``,
        ``v_overlay = (v - v0) * H / (v1 - v0)``.

    Returns
    -------
    numpy.ndarray of uint8, shape (H, W, 3)
    """
    if len(descriptors) != len(grasps_base):
        raise InputError(describe("descriptors", f"{len(grasps_base)} (one per grasp)", len(descriptors)))
    image = Image.fromarray(check_rgb(observation.rgb))
    full_w, full_h = image.size
    u0, v0, u1, v1 = crop if crop is not None else (0, 0, full_w, full_h)
    if not (0 <= u0 < u1 <= full_w and 0 <= v0 < v1 <= full_h):
        raise InputError(describe("crop", f"(u0, v0, u1, v1) inside the {full_w}x{full_h} image", crop))
    scale = np.array([full_w / (u1 - u0), full_h / (v1 - v0)])
    if crop is not None:
        image = image.crop((u0, v0, u1, v1)).resize((full_w, full_h), Image.Resampling.BICUBIC)

    def to_view(uv: ArrayLike) -> NDArray[np.float64]:
        return (np.asarray(uv, dtype=np.float64) - [u0, v0]) * scale

    # Dim the background a little so coloured marks stand out.
    image = Image.blend(image, Image.new("RGB", image.size, (255, 255, 255)), 0.25)
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=font_size)
    T_cam_from_base = invert_transform(observation.T_base_from_cam)
    order = sorted(range(len(descriptors)), key=lambda i: descriptors[i].id == highlight_id)
    for i in order:  # grippers first, labels on top
        d = descriptors[i]
        colour = _PALETTE[(d.id - 1) % len(_PALETTE)]
        skeleton = gripper_skeleton(gripper, float(grasps_base.widths_m[i]))
        pose_cam = T_cam_from_base @ grasps_base.poses[i]
        uv, in_front = project_points(skeleton @ pose_cam[:3, :3].T + pose_cam[:3, 3], observation.K)
        if in_front.all() and _near_view(to_view(uv), image.size):
            uv = to_view(uv)
            line = 3 if d.id == highlight_id else 1
            draw.line([tuple(p) for p in uv[:4]], fill=colour, width=line)
            draw.line([tuple(uv[4]), tuple(uv[5])], fill=colour, width=line)
    placed: list[tuple[float, float, float]] = []
    for i in sorted(range(len(descriptors)), key=lambda i: (descriptors[i].id != highlight_id, descriptors[i].id)):
        d = descriptors[i]
        if d.pixel_uv[0] < 0 or d.pixel_uv[1] < 0 or not _near_view(to_view(d.pixel_uv)[None], image.size):
            continue
        u, v = to_view(d.pixel_uv)
        colour = _PALETTE[(d.id - 1) % len(_PALETTE)]
        selected = d.id == highlight_id
        text = str(d.id)
        box = draw.textbbox((0, 0), text, font=font)
        tw, th = box[2] - box[0], box[3] - box[1]
        r = max(tw, th) / 2 + 4
        cx, cy = _label_position(u, v, r, placed, image.size)
        placed.append((cx, cy, r))
        draw.line([(u, v), (cx, cy)], fill=colour, width=1)
        draw.ellipse([u - 2, v - 2, u + 2, v + 2], fill=colour)
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], fill=colour,
                     outline=(0, 0, 0) if selected else (255, 255, 255), width=3 if selected else 1)
        draw.text((cx - tw / 2 - box[0], cy - th / 2 - box[1]), text, fill=(255, 255, 255), font=font,
                  stroke_width=1, stroke_fill=(0, 0, 0))
    return np.asarray(image, dtype=np.uint8)
