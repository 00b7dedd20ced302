"""Compact physical descriptors of grasp candidates for the critic (S1 III-C).

For each reachable grasp, in the robot base frame (z up):

* ``approach_tilt_deg``: angle between the approach and straight down (0 = top-down,
  90 = horizontal);
* ``arm_alignment``: the approach's horizontal direction against the radial direction
  from the robot base to the grasp. With ``c`` the cosine between them,
  ``c >= alignment_cos`` is ``"facing_outwards"`` (the hand points away from the
  base, as a reaching arm does), ``c <= -alignment_cos`` is ``"facing_inwards"``,
  anything else, or an approach whose horizontal part is shorter than
  ``min_horizontal``, is ``"neutral"``;
* ``z_m``: height of the fingertip centre above the table;
* ``z_tag``: the third of the object's height the centre lies in (lower, middle, upper);
* ``pixel_uv``: where the centre projects in the image;
* ``part_label``: the part the jaws hold. With ``label_by="contacts"`` (the default) it is
  the part of the visible point nearest to either pad's contact (each pad's centre:
  ``contact_offset_m`` behind the fingertips, half the grasp width to each side of the
  centre), if one lies within ``contact_distance_m``; otherwise, and with
  ``label_by="centre"``, the part candidate the centre projects into. A centre's pixel
  is biased: a side grasp's centre, on a round body's axis, projects onto the surface
  higher up (about 4 cm on a travel mug seen at an angle), and a grasp across a hollow
  object from above projects into its opening, while the pads touch the body.

Candidates are re-indexed with consecutive IDs from ``first_id`` in the given order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.geometry import depth_to_points, invert_transform, project_points, transform_points
from tograsp.core.grasps import GraspSet
from tograsp.core.observation import Observation
from tograsp.core.records import ArmAlignment, Candidates, Descriptor, HeightTag

__all__ = ["DescriptorConfig", "describe_grasps", "descriptor_table"]


@dataclass(frozen=True)
class DescriptorConfig:
    """Thresholds of the descriptors (see the module docstring).

    Attributes
    ----------
    alignment_cos : float
        Cosine between the approach's horizontal direction and the radial direction
        beyond which a grasp faces outwards (or, negated, inwards). 0.5 = 60 degrees.
    min_horizontal : float
        Length of the approach's horizontal part (unit approach) below which the
        alignment is ``"neutral"``; 0.1 is about 6 degrees of tilt.
    first_id : int
        ID of the first candidate.
    label_by : {"contacts", "centre"}
        How ``part_label`` is read (see the module docstring).
    contact_offset_m : float
        Distance of a pad's contact centre behind the fingertips along the approach: half
        the 20 mm a Franka pad touches with (its fingertip pads are 18-20 mm long).
    contact_distance_m : float
        Farthest a visible part point may lie from a pad's contact to name its part: a
        pad's half width (about 1 cm) plus the depth noise.
    """

    alignment_cos: float = 0.5
    min_horizontal: float = 0.1
    first_id: int = 1
    label_by: Literal["contacts", "centre"] = "contacts"
    contact_offset_m: float = 0.01
    contact_distance_m: float = 0.012

    def __post_init__(self) -> None:
        if self.label_by not in ("contacts", "centre"):
            raise ConfigError(describe("DescriptorConfig.label_by", "'contacts' or 'centre'", repr(self.label_by)))
        for name in ("contact_offset_m", "contact_distance_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < 1:
                raise ConfigError(describe(f"DescriptorConfig.{name}", "a distance in [0, 1) metres", repr(value)))


def describe_grasps(
    grasps_base: GraspSet,
    observation: Observation,
    table_z_m: float,
    object_top_z_m: float,
    parts: Candidates | None = None,
    config: DescriptorConfig | None = None,
) -> tuple[Descriptor, ...]:
    """Descriptors of grasps given in the base frame, IDs in input order.

    Parameters
    ----------
    grasps_base : GraspSet
        Grasps in ``observation.base_frame``.
    observation : Observation
        For projecting grasp centres into the image.
    table_z_m : float
        Height of the table surface in the base frame, metres.
    object_top_z_m : float
        Height of the object's top in the base frame, metres (> ``table_z_m``).
    parts : Candidates, optional
        Part masks; a grasp's ``part_label`` is the part its pads touch, or the part its
        centre projects into (the first one, if parts overlap; see the module docstring).
    config : DescriptorConfig, optional

    Returns
    -------
    tuple of Descriptor
    """
    cfg = config or DescriptorConfig()
    if grasps_base.frame != observation.base_frame:
        raise InputError(describe("grasps_base.frame", f"the base frame {observation.base_frame!r}",
                                  repr(grasps_base.frame),
                                  "Transform with grasps.transformed(observation.T_base_from_cam, base_frame)."))
    height = float(object_top_z_m) - float(table_z_m)
    if not np.isfinite(height) or height <= 0:
        raise InputError(describe("object_top_z_m", f"a height above table_z_m = {table_z_m}", object_top_z_m))
    centers = grasps_base.centers
    approach = grasps_base.approach
    tilt = np.degrees(np.arccos(np.clip(-approach[:, 2], -1.0, 1.0)))
    horizontal = approach[:, :2]
    horizontal_norm = np.linalg.norm(horizontal, axis=1)
    radial = centers[:, :2]
    radial_norm = np.linalg.norm(radial, axis=1)
    cos = np.einsum("ij,ij->i", horizontal, radial) / np.maximum(horizontal_norm * radial_norm, 1e-12)
    centers_cam = transform_points(invert_transform(observation.T_base_from_cam), centers)
    uv, _ = project_points(centers_cam, observation.K) if len(centers) else (np.zeros((0, 2)), None)
    fraction = (centers[:, 2] - table_z_m) / height
    contact_labels = (_contact_parts(grasps_base, observation, parts, cfg)
                      if parts is not None and cfg.label_by == "contacts" and len(grasps_base) else None)

    descriptors = []
    for i in range(len(grasps_base)):
        alignment: ArmAlignment
        if horizontal_norm[i] < cfg.min_horizontal or radial_norm[i] < 1e-9:
            alignment = "neutral"
        elif cos[i] >= cfg.alignment_cos:
            alignment = "facing_outwards"
        elif cos[i] <= -cfg.alignment_cos:
            alignment = "facing_inwards"
        else:
            alignment = "neutral"
        tag: HeightTag = "lower" if fraction[i] < 1 / 3 else "middle" if fraction[i] < 2 / 3 else "upper"
        u, v = (float(uv[i, 0]), float(uv[i, 1])) if np.all(np.isfinite(uv[i])) else (-1.0, -1.0)
        descriptors.append(Descriptor(
            id=cfg.first_id + i,
            pixel_uv=(u, v),
            score=float(grasps_base.scores[i]),
            approach_tilt_deg=float(tilt[i]),
            arm_alignment=alignment,
            z_m=float(centers[i, 2] - table_z_m),
            z_tag=tag,
            part_label=(contact_labels[i] if contact_labels is not None and contact_labels[i] is not None
                        else _part_at(parts, u, v)),
        ))
    return tuple(descriptors)


def _contact_parts(grasps_base: GraspSet, observation: Observation, parts: Candidates, cfg: DescriptorConfig
                   ) -> list[str | None]:
    """Per grasp, the part of the visible point nearest to either pad's contact (None: none near)."""
    from scipy.spatial import cKDTree

    valid = observation.valid_depth
    clouds, owners = [], []
    for k, mask in enumerate(parts.masks):
        points_cam = depth_to_points(observation.depth_m, observation.K, mask & valid)
        clouds.append(transform_points(observation.T_base_from_cam, points_cam))
        owners.append(np.full(len(points_cam), k))
    points = np.concatenate(clouds) if clouds else np.zeros((0, 3))
    if len(points) == 0:
        return [None] * len(grasps_base)
    owner = np.concatenate(owners)
    rotations = grasps_base.poses[:, :3, :3]
    contact = grasps_base.centers - cfg.contact_offset_m * rotations[:, :, 0]
    half = 0.5 * grasps_base.widths_m[:, None] * rotations[:, :, 1]
    tree = cKDTree(points)
    near = [tree.query(contact + sign * half, distance_upper_bound=cfg.contact_distance_m) for sign in (1.0, -1.0)]
    labels: list[str | None] = []
    for i in range(len(grasps_base)):
        (d_a, j_a), (d_b, j_b) = (near[0][0][i], near[0][1][i]), (near[1][0][i], near[1][1][i])
        if not (np.isfinite(d_a) or np.isfinite(d_b)):
            labels.append(None)
            continue
        j = j_a if d_a <= d_b else j_b
        labels.append(parts.labels[int(owner[int(j)])])
    return labels


def _part_at(parts: Candidates | None, u: float, v: float) -> str | None:
    if parts is None:
        return None
    h, w = parts.masks.shape[1:]
    col, row = int(round(u)), int(round(v))
    if not (0 <= col < w and 0 <= row < h):
        return None
    hits = np.flatnonzero(parts.masks[:, row, col])
    return parts.labels[int(hits[0])] if hits.size else None


def descriptor_table(descriptors: tuple[Descriptor, ...]) -> list[dict]:
    """The descriptors as the JSON list the critic reads (height in cm, rounded for a prompt)."""
    return [
        {
            "id": d.id,
            "pixel_uv": [round(d.pixel_uv[0], 1), round(d.pixel_uv[1], 1)],
            "score": round(d.score, 3),
            "approach_tilt_deg": round(d.approach_tilt_deg, 1),
            "arm_alignment": d.arm_alignment,
            "z_height_cm": round(d.z_m * 100, 1),
            "z_tag": d.z_tag,
            "part": d.part_label,
            **({} if d.keep_free_clearance_m is None
               else {"keep_free_clearance_cm": round(d.keep_free_clearance_m * 100, 1)}),
            **({} if d.predicted_hold is None
               else {"predicted_hold": d.predicted_hold, "hold_margin": round(d.hold_margin or 0.0, 2),
                     "hold_limited_by": d.hold_limiting,
                     "com_distance_cm": None if d.com_offset_m is None else round(d.com_offset_m * 100, 1),
                     **({} if d.contact_tilt_deg is None else {"contact_tilt_deg": round(d.contact_tilt_deg, 1)}),
                     **({} if d.contact_yaw_deg is None else {"contact_yaw_deg": round(d.contact_yaw_deg, 1)})}),
            **({"covers": list(d.covers)} if d.covers else {}),
        }
        for d in descriptors
    ]
