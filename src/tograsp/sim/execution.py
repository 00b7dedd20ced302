"""The staged grasp routine on the floating gripper, and its physical outcome.

Stages (S1 III-F): pre-grasp (the grasp pose moved back along its approach),
approach (straight along the approach to the grasp pose), close (the jaws squeeze
with the gripper's grip force), lift (straight up in the base frame), hold. The
outcome is read from contacts and body motion only (see :class:`TrialOutcome`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tograsp.core.errors import InputError, WorkspaceError, describe
from tograsp.core.geometry import check_transform
from tograsp.sim.outcome import GRIPPER_LINKS, TrialOutcome

if TYPE_CHECKING:
    from tograsp.sim.world import SimWorld

__all__ = ["ExecutionConfig", "check_grasp_pose", "execute_grasp"]


@dataclass(frozen=True)
class ExecutionConfig:
    """Timing and thresholds of the staged routine.

    Attributes
    ----------
    retreat_m : float
        Distance of the pre-grasp pose behind the grasp pose along the approach, metres.
    approach_s : float
        Duration of the straight approach, seconds.
    close_s : float
        Time given to the jaws to close, seconds.
    lift_m : float
        Height of the lift in the base frame, metres.
    lift_s : float
        Duration of the lift, seconds.
    hold_s : float
        Duration of the hold after the lift, seconds (at least 3 s for a verdict).
    open_margin_m : float
        The jaws open to the grasp width plus this margin (at most the stroke), metres.
    clearance_m : float
        A gripper link closer than this to a functional part counts as near it, metres.
    distance_range_m : float
        Distances are measured up to this range (larger ones are reported as this), metres.
    sample_every : int
        Distances and the "over" test are evaluated every this many physics steps.
    lift_fraction : float
        Fraction of ``lift_m`` the object must rise to count as lifted and held.
    """

    retreat_m: float = 0.10
    approach_s: float = 0.4
    close_s: float = 0.35
    lift_m: float = 0.15
    lift_s: float = 0.5
    hold_s: float = 3.0
    open_margin_m: float = 0.01
    clearance_m: float = 0.02
    distance_range_m: float = 0.1
    sample_every: int = 10
    lift_fraction: float = 0.5

    def __post_init__(self) -> None:
        for name in ("retreat_m", "approach_s", "close_s", "lift_m", "lift_s", "hold_s", "clearance_m",
                     "distance_range_m"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(describe(f"ExecutionConfig.{name}", "a positive finite number", value))
        if self.sample_every < 1:
            raise InputError(describe("ExecutionConfig.sample_every", "an integer >= 1", self.sample_every))


def check_grasp_pose(pose_base: ArrayLike, workspace_min: ArrayLike, workspace_max: ArrayLike) -> NDArray[np.float64]:
    """Validate a commanded grasp pose (base frame) and return it as a (4, 4) float array.

    Raises
    ------
    InputError
        If the pose is not a finite (4, 4) rigid transform with an orthonormal rotation.
    WorkspaceError
        If the fingertip centre lies outside the world's workspace box.
    """
    try:
        array = np.asarray(pose_base, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(describe("grasp pose", "a (4, 4) array of numbers", repr(pose_base))) from exc
    if array.shape != (4, 4):
        raise InputError(describe("grasp pose", "a (4, 4) homogeneous transform", f"shape {array.shape}"))
    if not np.all(np.isfinite(array)):
        raise InputError(describe("grasp pose", "finite values (no NaN or inf)", array.tolist(),
                                  "A NaN pose usually comes from normalising a zero vector."))
    pose = check_transform(array, "grasp pose")
    lo, hi = np.asarray(workspace_min, float), np.asarray(workspace_max, float)
    p = pose[:3, 3]
    if np.any(p < lo) or np.any(p > hi):
        raise WorkspaceError(describe("grasp position", f"a point inside the world box {lo.tolist()}..{hi.tolist()} m",
                                      np.round(p, 4).tolist(), "Is the pose in the base frame, in metres?"))
    return pose


def _mat_to_quat(R: NDArray[np.float64], mj: Any) -> NDArray[np.float64]:
    q = np.zeros(4)
    mj.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def _vertical_rays_hit_boxes(points: NDArray[np.float64], box_pos: NDArray[np.float64],
                             box_R: NDArray[np.float64], half: NDArray[np.float64]) -> bool:
    """Whether the upward vertical ray from any of ``points`` (P, 3) passes through any box (slab test)."""
    up = np.array([0.0, 0.0, 1.0])
    for pos, R, h in zip(box_pos, box_R, half, strict=True):
        p0 = (points - pos) @ R  # (P, 3) in the box frame
        u = R.T @ up
        t_lo = np.zeros(len(points))
        t_hi = np.full(len(points), np.inf)
        inside = np.ones(len(points), bool)
        for i in range(3):
            if abs(u[i]) < 1e-12:
                inside &= np.abs(p0[:, i]) <= h[i]
                continue
            a, b = (-h[i] - p0[:, i]) / u[i], (h[i] - p0[:, i]) / u[i]
            t_lo = np.maximum(t_lo, np.minimum(a, b))
            t_hi = np.minimum(t_hi, np.maximum(a, b))
        if np.any(inside & (t_lo <= t_hi)):
            return True
    return False


def _footprint_samples(geom_type: int, size: NDArray[np.float64], rbound: float, n: int = 5) -> NDArray[np.float64]:
    """Points (geom frame) filling a geom's volume on an n x n x 2 grid, for the "over a part" test.

    Boxes, cylinders, capsules, spheres and ellipsoids use their own shape; other geoms
    (meshes) their bounding sphere's cube, clipped to the sphere.
    """
    grid = np.linspace(-1.0, 1.0, n)
    gx, gy, gz = np.meshgrid(grid, grid, np.array([-1.0, 1.0]), indexing="ij")
    unit = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    if geom_type == 6:  # box
        return unit * size[:3]
    if geom_type == 5:  # cylinder: radius, half-height
        points = unit * np.array([size[0], size[0], size[1]])
        return points[np.hypot(points[:, 0], points[:, 1]) <= size[0] + 1e-12]
    if geom_type == 3:  # capsule: radius, half-length of the segment along z
        points = unit * np.array([size[0], size[0], size[1] + size[0]])
        return points[np.hypot(points[:, 0], points[:, 1]) <= size[0] + 1e-12]
    extent = np.array([size[0]] * 3) if geom_type == 2 else (size[:3] if geom_type == 4 else np.array([rbound] * 3))
    points = unit * extent
    return points[np.linalg.norm(points / np.maximum(extent, 1e-12), axis=1) <= 1.0 + 1e-9]


def _smooth(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3 - 2 * s)


def execute_grasp(world: SimWorld, pose_base: ArrayLike, width_m: float | None = None, target: str | None = None,
                  config: ExecutionConfig | None = None) -> TrialOutcome:
    """Run one staged grasp from the world's settled state and measure what happened.

    Parameters
    ----------
    world : SimWorld
        The scene; it is reset to its settled state first, so trials are independent
        and reproducible.
    pose_base : array_like, shape (4, 4)
        ``T_base_from_grasp`` in the library's grasp frame (x approach, y closing,
        origin at the fingertip centre), metres.
    width_m : float, optional
        Grasp width; the jaws open to ``width_m + open_margin_m`` (default: fully open).
    target : str, optional
        Object to judge; default: the object the fingers touched most (or the nearest).
    config : ExecutionConfig, optional
        Stage timing and thresholds.

    Raises
    ------
    InputError
        For a NaN, malformed or non-orthonormal pose, or an impossible width.
    WorkspaceError
        For a pose outside the world.
    """
    cfg = config or ExecutionConfig()
    wall0 = time.perf_counter()
    pose = check_grasp_pose(pose_base, world.config.workspace_min, world.config.workspace_max)
    gripper = world.gripper
    if width_m is None:
        open_w = gripper.max_width_m
    else:
        open_w = min(gripper.max_width_m, gripper.check_width(float(width_m)) + cfg.open_margin_m)
    target_id = world.object_id(target) if target is not None else None
    mj, m, d = world._mj, world.model, world.data
    dt = m.opt.timestep
    world.reset()

    R = pose[:3, :3]
    quat = _mat_to_quat(R, mj)
    p_grasp = pose[:3, 3].copy()
    p_pre = p_grasp - cfg.retreat_m * R[:, 0]
    p_lift = p_grasp + np.array([0.0, 0.0, cfg.lift_m])
    q_open = (gripper.max_width_m - open_w) / 2
    q_close = (gripper.max_width_m - gripper.min_width_m) / 2 + 0.03

    ha = world.hand_qpos_adr
    d.qpos[ha:ha + 3] = p_pre
    d.qpos[ha + 3:ha + 7] = quat
    for adr in world.finger_qpos_adr:
        d.qpos[adr] = q_open
    d.mocap_pos[world.mocap_id] = p_pre
    d.mocap_quat[world.mocap_id] = quat
    d.ctrl[:] = q_open
    mj.mj_forward(m, d)

    geom_link = world.geom_link
    geom_object = world.geom_object[:-1]
    geom_part = world.geom_part[:-1]
    table = world.table_geom
    n_parts = len(world.part_names)
    touched = np.zeros((3, n_parts + 1), bool)
    finger_touch_count = np.zeros(len(world.objects) + 1, np.int64)
    objects_touched = np.zeros(len(world.objects) + 1, bool)

    def contacts() -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        n = d.ncon
        if n == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        g = d.contact.geom[:n]
        l0, l1 = geom_link[g[:, 0]], geom_link[g[:, 1]]
        first = (l0 >= 0) & (l1 < 0)
        second = (l1 >= 0) & (l0 < 0)
        links = np.concatenate([l0[first], l1[second]])
        others = np.concatenate([g[first, 1], g[second, 0]])
        return links, others

    links, others = contacts()
    pregrasp_collision = bool(len(links))

    n_approach = max(1, int(round(cfg.approach_s / dt)))
    n_close = max(1, int(round(cfg.close_s / dt)))
    n_lift = max(1, int(round(cfg.lift_s / dt)))
    n_hold = max(1, int(round(cfg.hold_s / dt)))
    total = n_approach + n_close + n_lift + n_hold
    table_hit = False
    obj_z0 = {oid: float(d.xipos[b][2]) for oid, b in world.object_body.items()}

    # Distance bookkeeping: part ids of the target are only known once contacts tell us the target,
    # so distances are kept for every object part within range (cheap prefilter on bounding spheres).
    gripper_geoms = np.array([int(np.where(geom_link == i)[0][0]) for i in range(3)])
    object_geoms = np.where(geom_part > 0)[0]
    min_dist = np.full(n_parts + 1, cfg.distance_range_m)
    over = np.zeros(n_parts + 1, bool)
    # "over" is measured for every part, whatever its role: a task may keep a grasp-role part free (a cup is hung by
    # the handle it could otherwise be held by)
    watched_parts = list(world.part_roles)
    samples = {g: _footprint_samples(int(m.geom_type[g]), m.geom_size[g], float(m.geom_rbound[g]))
               for pid in watched_parts for g in world.part_geoms[pid]}
    rbound = m.geom_rbound
    gsize = m.geom_size

    def sample() -> None:
        gp = d.geom_xpos[gripper_geoms]
        op = d.geom_xpos[object_geoms]
        gap = (np.linalg.norm(op[None, :, :] - gp[:, None, :], axis=2)
               - rbound[object_geoms][None, :] - rbound[gripper_geoms][:, None])
        for i, j in zip(*np.nonzero(gap < cfg.distance_range_m), strict=True):
            g1, g2 = int(gripper_geoms[i]), int(object_geoms[j])
            dist = mj.mj_geomDistance(m, d, g1, g2, cfg.distance_range_m, None)
            pid = geom_part[g2]
            if dist < min_dist[pid]:
                min_dist[pid] = max(dist, 0.0)
        box_pos = d.geom_xpos[gripper_geoms]
        box_R = d.geom_xmat[gripper_geoms].reshape(-1, 3, 3)
        half = gsize[gripper_geoms]
        for pid in watched_parts:
            if over[pid]:
                continue
            points = np.concatenate([d.geom_xpos[g] + samples[g] @ d.geom_xmat[g].reshape(3, 3).T
                                     for g in world.part_geoms[pid]])
            if _vertical_rays_hit_boxes(points, box_pos, box_R, half):
                over[pid] = True

    lift_start_R: dict[int, NDArray[np.float64]] = {}
    max_tilt = np.zeros(len(world.objects) + 1)
    lifted_rise = {}
    for step in range(total):
        if step < n_approach:
            s = _smooth((step + 1) / n_approach)
            d.mocap_pos[world.mocap_id] = p_pre + s * (p_grasp - p_pre)
        elif step < n_approach + n_close:
            d.ctrl[:] = q_close
        elif step < n_approach + n_close + n_lift:
            if step == n_approach + n_close:
                lift_start_R = {oid: d.xmat[b].reshape(3, 3).copy() for oid, b in world.object_body.items()}
            s = _smooth((step - n_approach - n_close + 1) / n_lift)
            d.mocap_pos[world.mocap_id] = p_grasp + s * (p_lift - p_grasp)
        mj.mj_step(m, d)
        links, others = contacts()
        if len(links):
            is_table = others == table
            if step < n_approach and np.any(is_table):
                table_hit = True
            oids = geom_object[others]
            pids = geom_part[others]
            on_obj = oids > 0
            touched[links[on_obj], pids[on_obj]] = True
            objects_touched[oids[on_obj]] = True
            fingers = on_obj & (links < 2)
            if step >= n_approach and np.any(fingers):
                np.add.at(finger_touch_count, oids[fingers], 1)
        if step % cfg.sample_every == 0:
            sample()
        if step == n_approach + n_close + n_lift - 1:
            lifted_rise = {oid: float(d.xipos[b][2]) - obj_z0[oid] for oid, b in world.object_body.items()}
        if step >= n_approach + n_close + n_lift and step % 5 == 0:
            for oid, b in world.object_body.items():
                z_now = d.xmat[b].reshape(3, 3)[:, 2]
                cos = float(np.clip(np.dot(lift_start_R[oid][:, 2], z_now), -1.0, 1.0))
                max_tilt[oid] = max(max_tilt[oid], math.degrees(math.acos(cos)))
    sample()
    links, others = contacts()

    if target_id is None:
        if finger_touch_count[1:].any():
            target_id = int(np.argmax(finger_touch_count[1:]) + 1)
        else:
            dists = {oid: float(np.linalg.norm(world.object_pose(oid)[:3, 3] - p_grasp)) for oid in world.object_body}
            target_id = min(dists, key=dists.__getitem__)
    obj = world.objects[target_id - 1]
    prefix = f"{obj.name}/"
    target_parts = {pid: name[len(prefix):] for pid, name in world.part_names.items() if name.startswith(prefix)}

    rise_end = float(d.xipos[world.object_body[target_id]][2]) - obj_z0[target_id]
    threshold = cfg.lift_fraction * cfg.lift_m
    oids_end = geom_object[others]
    final_fingers = (oids_end == target_id) & (links < 2)
    held = bool(rise_end > threshold and final_fingers.any())
    held_parts = sorted({target_parts[int(p)] for p in geom_part[others][oids_end == target_id]})
    link_contacts = {link: tuple(sorted(target_parts[p] for p in target_parts if touched[i, p]))
                     for i, link in enumerate(GRIPPER_LINKS)}
    touched_parts = tuple(sorted({p for v in link_contacts.values() for p in v}))
    part_min = {name: float(0.0 if any(touched[:, pid]) else min_dist[pid]) for pid, name in target_parts.items()}
    roles = {target_parts[pid]: world.part_roles[pid] for pid in target_parts}
    near = tuple(sorted(n for n, dist in part_min.items() if roles[n] == "functional" and dist < cfg.clearance_m))
    over_parts = tuple(sorted(target_parts[pid] for pid in target_parts if over[pid]))
    over_functional = tuple(p for p in over_parts if roles[p] == "functional")
    others_touched = tuple(sorted(world.object_names[int(o)] for o in np.nonzero(objects_touched)[0]
                                  if o != target_id and o > 0))
    width_end = gripper.max_width_m - sum(float(d.qpos[a]) for a in world.finger_qpos_adr)
    return TrialOutcome(
        target_object=obj.name, object_family=obj.family, part_roles=roles,
        lifted=bool(lifted_rise.get(target_id, 0.0) > threshold), held=held, lift_height_m=rise_end,
        link_contacts=link_contacts, touched_parts=touched_parts, held_parts=tuple(held_parts),
        part_min_distance_m=part_min, near_functional_parts=near, over_functional_parts=over_functional,
        over_parts=over_parts,
        clearance_m=cfg.clearance_m, table_collision_during_approach=table_hit,
        pregrasp_collision=pregrasp_collision, other_objects_touched=others_touched,
        tilt_deg_while_held=float(max_tilt[target_id]), final_width_m=max(width_end, 0.0),
        sim_time_s=total * dt, wall_time_s=time.perf_counter() - wall0,
    )
