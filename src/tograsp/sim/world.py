"""The simulated tabletop world: a table, part-labelled objects, cameras and the floating gripper.

The world frame is the robot base frame (``base_link``): origin at the robot base on
the near edge of the table, x away from the robot across the table, z up, the
table top at z = 0. Objects are free bodies; their geoms are named
``"<object>/<part>/<index>"``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tograsp.core.errors import InputError, describe
from tograsp.core.gripper import GripperGeometry, gripper_preset
from tograsp.core.observation import Observation
from tograsp.core.records import SceneGroundTruth
from tograsp.sim._backend import gl_backend, load_mujoco, make_renderer
from tograsp.sim.camera import R_MJCAM_FROM_OPTICAL, CameraConfig, default_cameras
from tograsp.sim.gripper import GRIPPER_GEOM_GROUP, GripperSimConfig, gripper_mjcf
from tograsp.sim.noise import DepthNoiseConfig, apply_depth_noise
from tograsp.sim.objects import (
    SPLITS,
    MaterialSpec,
    ObjectSpec,
    check_split_seed,
    family_variants,
    generate_object,
    object_families,
    variant_split,
)

__all__ = ["TableConfig", "SceneConfig", "WorldConfig", "RenderResult", "SimWorld", "scene_objects"]

logger = logging.getLogger(__name__)

_DISTRACTORS = ("mug", "cup", "travel_mug", "hammer", "knife", "fork", "spoon", "comb", "brush", "box")
#: Geom group of collision-only object geoms (``GeomSpec.visible`` False): not rendered, not in the masks.
HIDDEN_GEOM_GROUP = 4


@dataclass(frozen=True)
class TableConfig:
    """The table.

    Attributes
    ----------
    center_xy : tuple of float
        Centre of the table top in the base frame, metres.
    half_size_xy : tuple of float
        Half extents of the top, metres.
    thickness_m : float
        Thickness of the top, metres (its upper face is z = 0).
    friction : float
        Sliding friction of the top.
    """

    center_xy: tuple[float, float] = (0.5, 0.0)
    half_size_xy: tuple[float, float] = (0.4, 0.5)
    thickness_m: float = 0.04
    friction: float = 0.8


@dataclass(frozen=True)
class SceneConfig:
    """How a seeded scene is drawn.

    Attributes
    ----------
    family : str or None
        Family of the target object; None draws one from the built-in families.
    clutter : bool
        False: the target alone (structured-critic setting); True: the target among
        distractors (Hi-RAGrasp setting).
    clutter_count : tuple of int
        Inclusive range of the number of objects in a cluttered scene.
    single_offset_m : float
        Largest offset of a lone object from the table centre, metres.
    clutter_half_extent_xy : tuple of float
        Half size of the area objects are placed in for clutter, metres.
    settle_s : float
        Simulated time the objects are left to settle after placement.
    vary_lighting : bool
        Draw light directions, intensities and the table colour from the seed.
    split : {"tune", "test"} or None
        Draw every object (target and distractors) from this split of the generators (see
        :mod:`tograsp.sim.objects`: tune variants and sub-ranges; or every variant, held-out
        ones included, with the full real-world ranges); the scene's seed must then lie in the
        split's seeds (``TUNE_SEEDS`` 0-999, ``TEST_SEEDS`` 1000-1999). None: any variant, the
        full ranges, any seed.
    variant : str or None
        The target's variant (see :func:`tograsp.sim.objects.family_variants`); needs ``family``
        and, with ``split="tune"``, a tune variant. None: drawn from the seed.
    """

    family: str | None = None
    clutter: bool = False
    clutter_count: tuple[int, int] = (4, 6)
    single_offset_m: float = 0.05
    clutter_half_extent_xy: tuple[float, float] = (0.14, 0.2)
    settle_s: float = 0.5
    vary_lighting: bool = True
    split: str | None = None
    variant: str | None = None

    def __post_init__(self) -> None:
        if self.family is not None and self.family not in object_families():
            raise InputError(describe("SceneConfig.family", f"one of {object_families()} or None", repr(self.family)))
        if self.split is not None and self.split not in SPLITS:
            raise InputError(describe("SceneConfig.split", f"one of {SPLITS} or None", repr(self.split)))
        if self.variant is not None:
            if self.family is None:
                raise InputError(describe("SceneConfig.variant", "a variant together with its family", None,
                                          "set SceneConfig.family too"))
            if self.variant not in family_variants(self.family):
                raise InputError(describe(f"SceneConfig.variant of {self.family}",
                                          f"one of {list(family_variants(self.family))}", repr(self.variant)))
            if self.split == "tune" and variant_split(self.family, self.variant) != "tune":
                raise InputError(describe(f"SceneConfig.variant with split={self.split!r}",
                                          f"one of {list(family_variants(self.family, self.split))}",
                                          repr(self.variant)))
        lo, hi = self.clutter_count
        if not 2 <= lo <= hi <= 8:
            raise InputError(describe("SceneConfig.clutter_count", "a range within [2, 8]", self.clutter_count))


@dataclass(frozen=True)
class WorldConfig:
    """The world's physics, cameras, rendering and gripper.

    Attributes
    ----------
    timestep_s : float
        Physics time step, seconds.
    gripper : str or GripperGeometry
        Gripper preset name (see :data:`tograsp.core.gripper.GRIPPER_PRESETS`) or geometry.
    gripper_sim : GripperSimConfig
        Physical parameters of the simulated gripper.
    cameras : tuple of CameraConfig
        Fixed cameras; the first is the default for rendering.
    depth_noise : DepthNoiseConfig
        Consumer RGB-D noise applied to the rendered depth.
    table : TableConfig
        The table.
    shadows : bool
        Render the key light's shadow (slower).
    workspace_min, workspace_max : tuple of float
        Box in the base frame, metres, that a commanded grasp must lie in.
    """

    timestep_s: float = 0.002
    gripper: str | GripperGeometry = "franka"
    gripper_sim: GripperSimConfig = field(default_factory=GripperSimConfig)
    cameras: tuple[CameraConfig, ...] = field(default_factory=default_cameras)
    depth_noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    table: TableConfig = field(default_factory=TableConfig)
    shadows: bool = True
    workspace_min: tuple[float, float, float] = (-0.1, -0.7, -0.05)
    workspace_max: tuple[float, float, float] = (1.1, 0.7, 1.0)

    def __post_init__(self) -> None:
        if not 1e-4 <= self.timestep_s <= 0.01:
            raise InputError(describe("WorldConfig.timestep_s", "a time step in [1e-4, 0.01] s", self.timestep_s))
        names = [c.name for c in self.cameras]
        if not names or len(set(names)) != len(names):
            raise InputError(describe("WorldConfig.cameras", "at least one camera with unique names", names))

    @property
    def gripper_geometry(self) -> GripperGeometry:
        """The resolved gripper geometry."""
        return gripper_preset(self.gripper) if isinstance(self.gripper, str) else self.gripper


@dataclass(frozen=True, eq=False)
class RenderResult:
    """One rendered view.

    Attributes
    ----------
    observation : Observation
        RGB, (noisy) depth in metres, K and ``T_base_from_cam``.
    ground_truth : SceneGroundTruth
        Instance and part masks, names, roles and object poses.
    clean_depth_m : numpy.ndarray of float32, shape (H, W)
        Depth before the noise model, metres.
    timings_ms : Mapping[str, float]
        Render times of rgb, depth, segmentation and the noise model.
    """

    observation: Observation
    ground_truth: SceneGroundTruth
    clean_depth_m: NDArray[np.float32]
    timings_ms: Mapping[str, float]


def _f(values: Iterable[float]) -> str:  # a sequence or a 1-D array
    return " ".join(f"{float(v):.6g}" for v in values)


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _material_assets(obj: ObjectSpec, files: dict[str, bytes]) -> tuple[list[str], dict[int, str]]:
    """MJCF ``<texture>``/``<material>`` elements of an object's materials, their names by ``id(material)``.

    Texture pixels are handed to MuJoCo as PNG files in ``files`` (its in-memory asset table).
    """
    elements: list[str] = []
    names: dict[int, str] = {}
    textures: dict[int, str] = {}
    for part in obj.parts:
        for g in part.geoms:
            mat: MaterialSpec | None = g.material
            if mat is None or id(mat) in names:
                continue
            tex_attr = ""
            if mat.texture is not None:
                tex = mat.texture
                if id(tex) not in textures:
                    index = len(textures)
                    textures[id(tex)] = tname = f"{obj.name}/tex{index}"
                    fname = f"{obj.name}_tex{index}.png".replace("/", "_")
                    files[fname] = tex.png_bytes()
                    grid = ' gridsize="6 1" gridlayout="RLUDFB"' if tex.six_faces else ""
                    kind = "2d" if tex.kind == "2d" else "cube"  # an object's skybox must not become the sky
                    elements.append(f'<texture name="{tname}" type="{kind}" file="{fname}" '
                                    f'nchannel="{tex.pixels.shape[2]}" colorspace="{tex.colorspace}"{grid}/>')
                tex_attr = (f' texture="{textures[id(tex)]}" texrepeat="{_f(mat.texrepeat)}" '
                            f'texuniform="{str(mat.texuniform).lower()}"')
            names[id(mat)] = mname = f"{obj.name}/mat{len(names)}"
            elements.append(f'<material name="{mname}" rgba="{_f(mat.rgba)}" specular="{mat.specular:.6g}" '
                            f'shininess="{mat.shininess:.6g}" reflectance="{mat.reflectance:.6g}" '
                            f'emission="{mat.emission:.6g}"{tex_attr}/>')
    return elements, names


def scene_objects(seed: int, scene: SceneConfig = SceneConfig()) -> tuple[list[ObjectSpec], np.random.Generator]:
    """Draw the objects of a seeded scene (target first) and the generator for the rest of the scene.

    The objects come from ``scene.split`` of the generators (target variant ``scene.variant`` when set).

    Returns
    -------
    objects : list of ObjectSpec
        The target object first, then distractors, with unique names.
    rng : numpy.random.Generator
        The generator, advanced past the object draws.

    Raises
    ------
    InputError
        If ``scene.split`` is set and ``seed`` lies outside its seeds.
    """
    check_split_seed(int(seed), scene.split)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A9]))
    families = [f for f in object_families() if f != "box"]
    family = scene.family or families[int(rng.integers(len(families)))]
    objects = [generate_object(family, rng, variant=scene.variant, split=scene.split)]
    if scene.clutter:
        n = int(rng.integers(scene.clutter_count[0], scene.clutter_count[1] + 1))
        for _ in range(n - 1):
            choices = [f for f in _DISTRACTORS if f != family]
            objects.append(generate_object(choices[int(rng.integers(len(choices)))], rng, split=scene.split))
    seen: dict[str, int] = {}
    named = []
    for obj in objects:
        seen[obj.name] = seen.get(obj.name, 0) + 1
        name = obj.name if seen[obj.name] == 1 else f"{obj.name}_{seen[obj.name]}"
        named.append(replace(obj, name=name))
    return named, rng


class SimWorld:
    """A MuJoCo tabletop scene with cameras and the floating gripper; a resource, use it as a context manager.

    Parameters
    ----------
    objects : sequence of ObjectSpec
        Objects, target first; names must be unique.
    config : WorldConfig
        Physics, cameras, noise and gripper.
    seed : int
        Seed of placement, lighting and depth noise.
    scene : SceneConfig
        Placement and lighting options.
    placements : sequence of (x, y, yaw), optional
        Fixed placements (metres, radians) instead of random ones.
    """

    def __init__(self, objects: Sequence[ObjectSpec], config: WorldConfig | None = None, seed: int = 0,
                 scene: SceneConfig | None = None,
                 placements: Sequence[tuple[float, float, float]] | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.config = config or WorldConfig()
        self.scene = scene or SceneConfig()
        self.seed = int(seed)
        self.objects = list(objects)
        names = [o.name for o in self.objects]
        if not names or len(set(names)) != len(names):
            raise InputError(describe("objects", "at least one object with unique names", names))
        self._rng = rng or np.random.default_rng(np.random.SeedSequence([self.seed, 0x51C]))
        self.gripper = self.config.gripper_geometry
        self._mj = load_mujoco()
        self.placements = list(placements) if placements is not None else self._draw_placements()
        if len(self.placements) != len(self.objects):
            raise InputError(describe("placements", f"{len(self.objects)} (x, y, yaw) entries", len(self.placements)))
        self.assets: dict[str, bytes] = {}  # in-memory files the xml names (object textures as PNG)
        self.xml = self._build_xml()
        self.model = self._mj.MjModel.from_xml_string(self.xml, self.assets or None)
        self.data = self._mj.MjData(self.model)
        self._index()
        self._renderers: dict[tuple[int, int], Any] = {}
        self._render_count = 0
        self._settle()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_seed(cls, seed: int, family: str | None = None, config: WorldConfig | None = None,
                  scene: SceneConfig | None = None) -> SimWorld:
        """Build the seeded scene: same seed and configs, same objects, placement, lighting and images."""
        scene = scene or SceneConfig()
        if family is not None:
            scene = replace(scene, family=family)
        objects, rng = scene_objects(seed, scene)
        return cls(objects, config, seed, scene, rng=rng)

    def _draw_placements(self) -> list[tuple[float, float, float]]:
        rng = self._rng
        cx, cy = self.config.table.center_xy
        placed: list[tuple[float, float, float, float]] = []
        for i, obj in enumerate(self.objects):
            radius = obj.bounding_radius_xy()
            for _attempt in range(200):
                if not self.scene.clutter and i == 0:
                    off = self.scene.single_offset_m
                    x, y = cx + rng.uniform(-off, off), cy + rng.uniform(-off, off)
                else:
                    hx, hy = self.scene.clutter_half_extent_xy
                    x, y = cx + rng.uniform(-hx, hx), cy + rng.uniform(-hy, hy)
                yaw = float(rng.uniform(-math.pi, math.pi))
                if all(math.hypot(x - px, y - py) > (radius + pr) * 0.8 + 0.01 for px, py, _, pr in placed):
                    break
            placed.append((float(x), float(y), yaw, radius))
        return [(x, y, yaw) for x, y, yaw, _ in placed]

    def _build_xml(self) -> str:
        cfg, rng = self.config, self._rng
        t = cfg.table
        lights = []
        if self.scene.vary_lighting:
            az, el = rng.uniform(-math.pi, math.pi), rng.uniform(math.radians(50), math.radians(80))
            key = rng.uniform(0.55, 0.85)
            fill = rng.uniform(0.2, 0.4)
            table_rgb = np.clip(np.array([0.55, 0.5, 0.45]) + rng.uniform(-0.15, 0.15, 3), 0.15, 0.9)
        else:
            az, el, key, fill = 0.6, math.radians(65), 0.7, 0.3
            table_rgb = np.array([0.55, 0.5, 0.45])
        direction = np.array([-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el)])
        pos = np.array([t.center_xy[0], t.center_xy[1], 0.0]) - 1.5 * direction
        shadow = "true" if cfg.shadows else "false"
        lights.append(f'<light name="key" directional="true" pos="{_f(pos)}" dir="{_f(direction)}" '
                      f'diffuse="{key:.3f} {key:.3f} {key:.3f}" specular="0.3 0.3 0.3" castshadow="{shadow}"/>')
        lights.append(f'<light name="fill" directional="true" pos="{t.center_xy[0]} {t.center_xy[1]} 2" dir="0 0 -1" '
                      f'diffuse="{fill:.3f} {fill:.3f} {fill:.3f}" specular="0 0 0" castshadow="false"/>')
        bodies = []
        densities = [o.geom_densities() for o in self.objects]
        material_xml: list[str] = []
        for obj, (x, y, yaw), dens in zip(self.objects, self.placements, densities, strict=True):
            geoms = []
            fr = _f(obj.friction)
            elements, material_names = _material_assets(obj, self.assets)
            material_xml += elements
            masses = obj.geom_masses()
            for part, part_dens, part_mass in zip(obj.parts, dens, masses, strict=True):
                for k, (g, rho) in enumerate(zip(part.geoms, part_dens, strict=True)):
                    name = f"{obj.name}/{part.name}/{k}"
                    group = 0 if g.visible else HIDDEN_GEOM_GROUP
                    common = (f'name="{name}" pos="{_f(g.pos)}" quat="{_f(g.quat_wxyz)}" rgba="{_f(g.rgba)}" '
                              f'friction="{_f(g.friction) if g.friction is not None else fr}" group="{group}"')
                    if g.material is not None:
                        common += f' material="{material_names[id(g.material)]}"'
                    weight = (f'mass="{part_mass[k]:.9g}"' if g.mass_kg is not None else f'density="{rho:.6g}"')
                    if g.collide:
                        common += f' {weight} condim="4"'
                    else:
                        common += f' contype="0" conaffinity="0" {weight}'
                    if g.kind == "mesh":
                        geoms.append(f'<geom type="mesh" mesh="{name}" {common}/>')
                    else:
                        geoms.append(f'<geom type="{g.kind}" size="{_f(g.size)}" {common}/>')
            inertial = ""
            if obj.inertial is not None:  # the object's own mass distribution; MuJoCo then ignores the geoms' masses
                I = obj.mass_kg * np.asarray(obj.inertial.gyration_m2, float)  # noqa: E741
                full = " ".join(repr(float(v)) for v in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))
                com = " ".join(repr(float(v)) for v in obj.inertial.com_m)
                inertial = f'<inertial pos="{com}" mass="{obj.mass_kg!r}" fullinertia="{full}"/>'
            bodies.append(f'<body name="{obj.name}" pos="{x:.6g} {y:.6g} 0.002" quat="{_f(_yaw_quat(yaw))}">'
                          f'<freejoint name="{obj.name}_free"/>{inertial}{"".join(geoms)}</body>')
        meshes = []
        for obj in self.objects:
            for part in obj.parts:
                for k, g in enumerate(part.geoms):
                    if g.kind == "mesh":
                        v = " ".join(f"{c:.6g}" for c in np.asarray(g.mesh_vertices, float).ravel())
                        f_ = " ".join(str(int(c)) for c in np.asarray(g.mesh_faces, int).ravel())
                        tc = ("" if g.mesh_texcoords is None else ' texcoord="' + " ".join(
                            f"{c:.6g}" for c in np.asarray(g.mesh_texcoords, float).ravel()) + '"')
                        meshes.append(f'<mesh name="{obj.name}/{part.name}/{k}" vertex="{v}" face="{f_}"{tc}/>')
        cams = []
        for cam in cfg.cameras:
            R = cam.R_base_from_optical() @ R_MJCAM_FROM_OPTICAL  # columns: MuJoCo camera axes in the world
            K = cam.K()
            # Pixel pitch is arbitrary; MuJoCo needs a sensor size to honour focal lengths and principal point.
            pitch = 1e-5
            principal = (cam.width / 2 - K[0, 2], cam.height / 2 - K[1, 2])  # MuJoCo's sign; checked in tests
            cams.append(f'<camera name="{cam.name}" pos="{_f(cam.position)}" xyaxes="{_f(R[:, 0])} {_f(R[:, 1])}" '
                        f'resolution="{cam.width} {cam.height}" sensorsize="{cam.width * pitch:.6g} '
                        f'{cam.height * pitch:.6g}" focalpixel="{K[0, 0]:.6g} {K[1, 1]:.6g}" '
                        f'principalpixel="{principal[0]:.6g} {principal[1]:.6g}"/>')
        grip = gripper_mjcf(self.gripper, cfg.gripper_sim)
        max_w = max(c.width for c in cfg.cameras)
        max_h = max(c.height for c in cfg.cameras)
        tr = _f(table_rgb)
        return f"""<mujoco model="tograsp_world">
<compiler angle="radian" autolimits="true"/>
<option timestep="{cfg.timestep_s:.6g}" integrator="implicitfast" cone="elliptic" impratio="10"/>
<statistic extent="1" center="{t.center_xy[0]} {t.center_xy[1]} 0"/>
<visual><global offwidth="{max_w}" offheight="{max_h}"/><quality shadowsize="2048"/>
<map znear="0.01" zfar="6"/><headlight ambient="0.25 0.25 0.25" diffuse="0.15 0.15 0.15" specular="0 0 0"/></visual>
<asset>{"".join(meshes)}{"".join(material_xml)}
<texture name="floor_tex" type="2d" builtin="checker" rgb1="0.32 0.33 0.35" rgb2="0.28 0.29 0.31"
 width="64" height="64"/>
<material name="floor_mat" texture="floor_tex" texrepeat="6 6"/></asset>
<worldbody>
{"".join(lights)}
<geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" material="floor_mat" group="1"/>
<geom name="table" type="box" size="{t.half_size_xy[0]} {t.half_size_xy[1]} {t.thickness_m / 2}"
 pos="{t.center_xy[0]} {t.center_xy[1]} {-t.thickness_m / 2}" rgba="{tr} 1"
 friction="{t.friction} 0.01 0.0001" group="1"/>
{"".join(cams)}
{"".join(bodies)}
{grip["worldbody"]}
</worldbody>
<contact>{grip["contact"]}</contact>
<equality>{grip["equality"]}</equality>
<actuator>{grip["actuator"]}</actuator>
</mujoco>"""

    def _index(self) -> None:
        mj, m = self._mj, self.model
        ngeom = m.ngeom
        self.geom_object = np.zeros(ngeom + 1, np.int32)  # index -1 (background) maps to 0
        self.geom_part = np.zeros(ngeom + 1, np.int32)
        self.geom_shiny = np.zeros(ngeom + 1, bool)
        self.geom_link = np.full(ngeom, -1, np.int32)  # 0 left, 1 right, 2 palm
        self.object_names: dict[int, str] = {}
        self.part_names: dict[int, str] = {}
        self.part_roles: dict[int, str] = {}
        self.object_body: dict[int, int] = {}
        self.object_qpos_adr: dict[int, int] = {}
        self.part_geoms: dict[int, list[int]] = {}
        part_id = 0
        for oid, obj in enumerate(self.objects, start=1):
            self.object_names[oid] = obj.name
            body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, obj.name)
            self.object_body[oid] = body
            joint = mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, f"{obj.name}_free")
            self.object_qpos_adr[oid] = int(m.jnt_qposadr[joint])
            for part in obj.parts:
                part_id += 1
                self.part_names[part_id] = f"{obj.name}/{part.name}"
                self.part_roles[part_id] = part.role
                self.part_geoms[part_id] = []
                for k, g in enumerate(part.geoms):
                    gid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"{obj.name}/{part.name}/{k}")
                    self.geom_object[gid] = oid
                    self.geom_part[gid] = part_id
                    self.geom_shiny[gid] = g.shiny
                    self.part_geoms[part_id].append(gid)
        for i, link in enumerate(("left_finger", "right_finger", "palm")):
            self.geom_link[mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"gripper/{link}")] = i
        self.table_geom = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "table")
        self.floor_geom = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "floor")
        self.mocap_id = int(m.body_mocapid[mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "gripper_target")])
        hand_joint = mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, "gripper_free")
        self.hand_qpos_adr = int(m.jnt_qposadr[hand_joint])
        self.hand_dof_adr = int(m.jnt_dofadr[hand_joint])
        self.finger_qpos_adr = [int(m.jnt_qposadr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, f"gripper_{s}_slide")])
                                for s in ("left", "right")]
        self.hand_body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "gripper_hand")

    def _settle(self) -> None:
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        mj.mj_forward(m, d)
        steps = int(round(self.scene.settle_s / m.opt.timestep))
        for _ in range(steps):
            mj.mj_step(m, d)
        # Objects come to rest: zero velocities, keep positions.
        self.settled_qpos = d.qpos.copy()
        for oid, adr in self.object_qpos_adr.items():
            z = self.settled_qpos[adr + 2]
            if z < -0.1:
                logger.warning("object %s fell off the table while settling (z = %.3f m)", self.object_names[oid], z)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Return to the settled scene: objects at rest, gripper parked and open."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        d.qpos[:] = self.settled_qpos
        d.qvel[:] = 0.0
        park = np.asarray(self.config.gripper_sim.park_position)
        d.qpos[self.hand_qpos_adr:self.hand_qpos_adr + 3] = park
        d.qpos[self.hand_qpos_adr + 3:self.hand_qpos_adr + 7] = (1, 0, 0, 0)
        for adr in self.finger_qpos_adr:
            d.qpos[adr] = 0.0
        d.mocap_pos[self.mocap_id] = park
        d.mocap_quat[self.mocap_id] = (1, 0, 0, 0)
        d.ctrl[:] = 0.0
        mj.mj_forward(m, d)

    def object_id(self, name: str) -> int:
        """Object id (1-based, as in the instance mask) of ``name``.

        Raises
        ------
        InputError
            If no object has that name.
        """
        for oid, n in self.object_names.items():
            if n == name:
                return oid
        raise InputError(describe("object", f"one of {sorted(self.object_names.values())}", repr(name)))

    def object_pose(self, object_id: int) -> NDArray[np.float64]:
        """(4, 4) current pose of an object in the base frame."""
        body = self.object_body[object_id]
        pose = np.eye(4)
        pose[:3, :3] = self.data.xmat[body].reshape(3, 3)
        pose[:3, 3] = self.data.xpos[body]
        return pose

    @property
    def camera_names(self) -> tuple[str, ...]:
        """Names of the configured cameras."""
        return tuple(c.name for c in self.config.cameras)

    def camera(self, name: str) -> CameraConfig:
        """The configuration of camera ``name``."""
        for cam in self.config.cameras:
            if cam.name == name:
                return cam
        raise InputError(describe("camera", f"one of {list(self.camera_names)}", repr(name)))

    def T_base_from_cam(self, name: str) -> NDArray[np.float64]:
        """(4, 4) optical frame of camera ``name`` in the base frame (from MuJoCo's camera pose)."""
        mj = self._mj
        cid = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_CAMERA, name)
        T = np.eye(4)
        T[:3, :3] = self.data.cam_xmat[cid].reshape(3, 3) @ R_MJCAM_FROM_OPTICAL
        T[:3, 3] = self.data.cam_xpos[cid]
        return T

    # ------------------------------------------------------------------ rendering
    def _renderer(self, width: int, height: int) -> Any:
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = make_renderer(self.model, height, width)
        return self._renderers[key]

    def render(self, camera: str | None = None, noise: bool | None = None,
               noise_seed: int | None = None) -> RenderResult:
        """Render rgb, depth and segmentation of the current state from ``camera``.

        Parameters
        ----------
        camera : str, optional
            Camera name (default: the first configured camera).
        noise : bool, optional
            Apply the depth-noise model (default: ``config.depth_noise.enabled``).
        noise_seed : int, optional
            Seed of the depth noise; default derives it from the world seed and camera,
            so the same scene renders the same noisy depth.
        """
        mj = self._mj
        cam = self.camera(camera) if camera is not None else self.config.cameras[0]
        renderer = self._renderer(cam.width, cam.height)
        option = mj.MjvOption()
        option.geomgroup[GRIPPER_GEOM_GROUP] = 0
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        renderer.update_scene(self.data, camera=cam.name, scene_option=option)
        rgb = renderer.render().copy()
        t1 = time.perf_counter()
        renderer.enable_depth_rendering()
        depth = renderer.render().astype(np.float32, copy=True)
        renderer.disable_depth_rendering()
        t2 = time.perf_counter()
        renderer.enable_segmentation_rendering()
        seg = renderer.render()
        renderer.disable_segmentation_rendering()
        t3 = time.perf_counter()
        timings.update(rgb=(t1 - t0) * 1e3, depth=(t2 - t1) * 1e3, segmentation=(t3 - t2) * 1e3)
        geom_ids = np.where(seg[..., 1] == int(mj.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
        instance = self.geom_object[geom_ids]
        part = self.geom_part[geom_ids]
        shiny = self.geom_shiny[geom_ids]
        zfar = self.model.vis.map.zfar * self.model.stat.extent
        depth[(depth >= zfar * 0.999) | ~np.isfinite(depth)] = 0.0
        enabled = self.config.depth_noise.enabled if noise is None else noise
        if noise_seed is None:
            noise_seed = int(np.random.SeedSequence([self.seed, self.camera_names.index(cam.name), 0xD3]).
                             generate_state(1)[0])
        noisy = apply_depth_noise(depth, rgb, np.random.default_rng(noise_seed),
                                  replace(self.config.depth_noise, enabled=enabled), shiny)
        timings["noise"] = (time.perf_counter() - t3) * 1e3
        observation = Observation(
            rgb=rgb, depth_m=noisy, K=cam.K(), T_base_from_cam=self.T_base_from_cam(cam.name),
            camera_frame=f"{cam.name}_optical_frame", base_frame="base_link", depth_scale=None,
            depth_source=f"mujoco-{self._mj.__version__}:{gl_backend()}" + ("+noise" if enabled else ""),
        )
        truth = SceneGroundTruth(
            instance_mask=instance.astype(np.int32), part_mask=part.astype(np.int32),
            object_names=dict(self.object_names), part_names=dict(self.part_names),
            part_roles=dict(self.part_roles),
            object_poses_base={oid: self.object_pose(oid) for oid in self.object_names},
        )
        self._render_count += 1
        return RenderResult(observation, truth, depth, timings)

    # ------------------------------------------------------------------ execution
    def execute(self, pose_base: ArrayLike, width_m: float | None = None, target: str | None = None,
                config: Any = None) -> Any:
        """Run the staged grasp routine from the settled scene; see :func:`tograsp.sim.execution.execute_grasp`."""
        from tograsp.sim.execution import execute_grasp

        return execute_grasp(self, pose_base, width_m, target=target, config=config)

    def metadata(self) -> dict[str, object]:
        """JSON-ready description of the scene (seed, objects, placements, gripper, GL backend)."""
        return {
            "seed": self.seed, "scene": {"family": self.scene.family, "clutter": self.scene.clutter,
                                         "split": self.scene.split, "variant": self.scene.variant},
            "objects": [{"id": oid, "name": o.name, "family": o.family, "variant": o.variant,
                         "mass_kg": o.mass_kg, "parts": o.part_roles}
                        for oid, o in zip(self.object_names, self.objects, strict=True)],
            "placements": [list(p) for p in self.placements], "gripper": self.gripper.name,
            "timestep_s": self.config.timestep_s, "mujoco": self._mj.__version__, "gl_backend": gl_backend(),
        }

    def close(self) -> None:
        """Release the renderers (GL contexts)."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
