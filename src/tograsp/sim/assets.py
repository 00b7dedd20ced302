"""Objects from files: an MJCF, URDF or mesh (STL/OBJ) file plus a YAML part map.

The part map names, for geoms of the file, the part they belong to and its role::

    name: my_mug                 # optional, default: the file's stem
    family: mug                  # optional, default "file"
    mass_kg: 0.3                 # optional, default: the file's own mass (or 0.2 kg)
    body: mug                    # optional: which body of the file (default: the first with geoms)
    parts:                       # geom name, mesh name or body (URDF link) name -> part
      mug_wall: {part: body, role: grasp}
      mug_handle: {part: handle, role: grasp}
      mug_rim: {part: opening, role: functional}
    default: {part: body, role: neutral}   # optional, for geoms the map does not name

A geom is looked up by its own name, then its mesh's name, then its body's name.
Without ``default`` an unnamed geom is an error, so a part map cannot silently miss
a piece. Mesh geoms collide as their convex hull (MuJoCo's rule); for concave
parts, split them into convex pieces first (e.g. with coacd) and name each piece.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.sim._backend import load_mujoco
from tograsp.sim.objects import PART_ROLES, GeomSpec, ObjectSpec, PartSpec

__all__ = ["load_part_map", "load_object_file"]

_MESH_SUFFIXES = (".stl", ".obj", ".msh")


def load_part_map(path: str | Path) -> dict[str, Any]:
    """Read and check a YAML part map (see the module docstring).

    Raises
    ------
    FileFormatError
        If the file is missing, not a mapping, or an entry lacks ``part`` or has an unknown ``role``.
    """
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(describe("part map", "an existing YAML file", str(p)))
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise FileFormatError(describe(f"part map {p}", "valid YAML", str(exc))) from exc
    if not isinstance(data, dict) or not isinstance(data.get("parts"), dict) or not data["parts"]:
        raise FileFormatError(describe(f"part map {p}", "a mapping with a non-empty 'parts' mapping", repr(data)))
    entries = dict(data["parts"])
    if data.get("default") is not None:
        entries["<default>"] = data["default"]
    for key, entry in entries.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("part"), str) or not entry["part"]:
            raise FileFormatError(describe(f"part map {p}: entry {key!r}", "{part: <name>, role: <role>}", entry))
        role = entry.get("role", "neutral")
        if role not in PART_ROLES:
            raise FileFormatError(describe(f"part map {p}: role of {key!r}", f"one of {PART_ROLES}", repr(role)))
    unknown = set(data) - {"name", "family", "mass_kg", "body", "parts", "default", "friction"}
    if unknown:
        raise FileFormatError(describe(f"part map {p}", "only the keys name, family, mass_kg, body, parts, default, "
                                       "friction", sorted(unknown)))
    return data


def _compile(path: Path) -> Any:
    mj = load_mujoco()
    if path.suffix.lower() in _MESH_SUFFIXES:
        xml = (f'<mujoco><asset><mesh name="{path.stem}" file="{path.resolve()}"/></asset><worldbody>'
               f'<body name="{path.stem}"><geom name="{path.stem}" type="mesh" mesh="{path.stem}"/></body>'
               f'</worldbody></mujoco>')
        return mj.MjModel.from_xml_string(xml)
    try:
        if path.suffix.lower() == ".urdf":
            # MuJoCo fuses links joined by fixed joints into the world by default, which would lose the
            # link names the part map refers to; keep every link a body of its own.
            spec = mj.MjSpec.from_file(str(path))
            spec.compiler.fusestatic = False
            return spec.compile()
        return mj.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise FileFormatError(describe(f"object file {path}", "an MJCF or URDF file MuJoCo can compile",
                                       str(exc))) from exc


def _half_height(kind: str, size: tuple[float, ...], R: np.ndarray) -> float:
    """Half of a primitive's vertical extent when rotated by ``R`` (its z row)."""
    rz = R[2]
    if kind == "box":
        return float(np.abs(rz) @ np.asarray(size))
    if kind == "ellipsoid":
        return float(np.linalg.norm(rz * np.asarray(size)))
    if kind == "sphere":
        return float(size[0])
    cz = abs(float(rz[2]))
    if kind == "capsule":
        return cz * size[1] + size[0]
    return cz * size[1] + size[0] * math.sqrt(max(0.0, 1 - cz * cz))  # cylinder


def _lookup(entries: Mapping[str, Any], keys: list[str]) -> Mapping[str, Any] | None:
    for key in keys:
        if key and key in entries:
            return entries[key]
    return entries.get("<default>")


def load_object_file(path: str | Path, part_map: str | Path | Mapping[str, Any], name: str | None = None) -> ObjectSpec:
    """Load a part-labelled object from an MJCF, URDF or mesh file and a part map.

    Parameters
    ----------
    path : str or Path
        ``.xml`` (MJCF), ``.urdf`` or a mesh (``.stl``, ``.obj``).
    part_map : str, Path or mapping
        The YAML part map's path, or its already-parsed content.
    name : str, optional
        Object name (overrides the map's ``name``).

    Raises
    ------
    FileFormatError
        If the file cannot be compiled, has no geoms, or the map misses a geom.
    """
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(describe("object file", "an existing MJCF, URDF or mesh file", str(p)))
    data = load_part_map(part_map) if isinstance(part_map, (str, Path)) else dict(part_map)
    entries = dict(data["parts"])
    if data.get("default") is not None:
        entries["<default>"] = data["default"]
    mj = load_mujoco()
    model = _compile(p)
    mdata = mj.MjData(model)
    mj.mj_forward(model, mdata)

    def body_name(b: int) -> str:
        return mj.mj_id2name(model, mj.mjtObj.mjOBJ_BODY, b) or ""

    if data.get("body"):
        root = mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, str(data["body"]))
        if root < 0:
            raise FileFormatError(describe(f"body of {p}", f"one of {[body_name(b) for b in range(1, model.nbody)]}",
                                           repr(data["body"])))
    else:
        with_geoms = [int(model.geom_bodyid[g]) for g in range(model.ngeom) if model.geom_bodyid[g] > 0]
        if not with_geoms:
            raise FileFormatError(describe(f"object file {p}", "a body with geoms", "none"))
        root = min(with_geoms)

    def in_subtree(b: int) -> bool:
        while b > 0:
            if b == root:
                return True
            b = int(model.body_parentid[b])
        return False

    kinds = {int(mj.mjtGeom.mjGEOM_BOX): "box", int(mj.mjtGeom.mjGEOM_CYLINDER): "cylinder",
             int(mj.mjtGeom.mjGEOM_CAPSULE): "capsule", int(mj.mjtGeom.mjGEOM_SPHERE): "sphere",
             int(mj.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid", int(mj.mjtGeom.mjGEOM_MESH): "mesh"}
    R_root = mdata.xmat[root].reshape(3, 3)
    p_root = mdata.xpos[root]
    parts: dict[str, dict[str, Any]] = {}
    zmin = math.inf
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if not in_subtree(b):
            continue
        kind = kinds.get(int(model.geom_type[g]))
        if kind is None:
            raise FileFormatError(describe(f"geom {g} of {p}", f"a geom of type {sorted(kinds.values())}",
                                           int(model.geom_type[g])))
        gname = mj.mj_id2name(model, mj.mjtObj.mjOBJ_GEOM, g) or ""
        mesh_id = int(model.geom_dataid[g]) if kind == "mesh" else -1
        mname = mj.mj_id2name(model, mj.mjtObj.mjOBJ_MESH, mesh_id) if mesh_id >= 0 else ""
        entry = _lookup(entries, [gname, mname or "", body_name(b)])
        if entry is None:
            raise FileFormatError(describe(f"part map for {p}", f"an entry for geom {gname or g!r} "
                                           f"(mesh {mname!r}, body {body_name(b)!r})", "none",
                                           "Name it under 'parts' or add a 'default' entry."))
        R = R_root.T @ mdata.geom_xmat[g].reshape(3, 3)
        pos = R_root.T @ (mdata.geom_xpos[g] - p_root)
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, R.ravel())
        kwargs: dict[str, Any] = {}
        if kind == "mesh":
            va, vn = int(model.mesh_vertadr[mesh_id]), int(model.mesh_vertnum[mesh_id])
            fa, fn = int(model.mesh_faceadr[mesh_id]), int(model.mesh_facenum[mesh_id])
            kwargs = {"mesh_vertices": model.mesh_vert[va:va + vn].astype(float).copy(),
                      "mesh_faces": model.mesh_face[fa:fa + fn].astype(np.int64).copy()}
            size: tuple[float, ...] = (1.0,)
            zmin = min(zmin, float(np.min((kwargs["mesh_vertices"] @ R.T + pos)[:, 2])))
        else:
            n = {"box": 3, "ellipsoid": 3, "cylinder": 2, "capsule": 2, "sphere": 1}[kind]
            size = tuple(float(v) for v in model.geom_size[g][:n])
            zmin = min(zmin, float(pos[2]) - _half_height(kind, size, R))
        collide = bool(model.geom_contype[g] or model.geom_conaffinity[g])
        spec = GeomSpec(kind, size, tuple(float(v) for v in pos), tuple(float(v) for v in quat),
                        tuple(float(v) for v in model.geom_rgba[g]), gname, collide=collide, **kwargs)
        part = parts.setdefault(entry["part"], {"role": entry.get("role", "neutral"), "geoms": []})
        if part["role"] != entry.get("role", "neutral"):
            raise FileFormatError(describe(f"part {entry['part']!r} in the part map", "one role for all its geoms",
                                           f"{part['role']!r} and {entry.get('role')!r}"))
        part["geoms"].append(spec)
    if not parts:
        raise FileFormatError(describe(f"object file {p}", "geoms under the chosen body", "none"))
    # Put the object's lowest point at z = 0 (the resting surface), keeping x, y.
    shift = -zmin if np.isfinite(zmin) else 0.0
    built = []
    for pname, part in parts.items():
        geoms = tuple(GeomSpec(g.kind, g.size, (g.pos[0], g.pos[1], g.pos[2] + shift), g.quat_wxyz, g.rgba, g.name,
                               g.mesh_vertices, g.mesh_faces, g.shiny, g.collide) for g in part["geoms"])
        built.append(PartSpec(pname, part["role"], geoms))
    subtree_mass = float(model.body_subtreemass[root])
    mass = float(data.get("mass_kg") or (subtree_mass if subtree_mass > 1e-6 else 0.2))
    try:
        friction = tuple(float(v) for v in data.get("friction", (0.9, 0.01, 0.0005)))
        return ObjectSpec(name or str(data.get("name") or p.stem), str(data.get("family", "file")), tuple(built),
                          mass, friction, variant=f"from {p.name}")  # type: ignore[arg-type]
    except InputError as exc:
        raise FileFormatError(describe(f"object from {p}", "a valid object", str(exc))) from exc
