"""Part-labelled object specifications and seeded procedural generators, with tune/test splits.

An object is one rigid body whose geoms are grouped by named part; each part has
a role: ``"grasp"`` (a region meant to be held), ``"functional"`` (a region the
task uses and a gripper should keep clear of) or ``"neutral"``. Object frames are
z up with the origin at the centre of the object's footprint on its resting
surface (z = 0 is the table). Tools (hammer, knife, fork, spoon, comb, brush,
spatula, ladle, screwdriver) lie flat with their long axis along x and the functional
end at +x; containers with a side handle have it at +x (a kettle's spout at -x).

Sizes and variants
------------------
Every family draws its sizes from real-world ranges (:class:`SizeRange`, each citing
where the range comes from: catalogue dimensions, standards, the YCB object set) and
its shape from named variants (``ObjectSpec.variant``: ``"claw"``, ``"bail_handle"``,
``"square_handle"``, ``"thin_2mm"`` ...). Part names are the same in every variant of a
family (a bail handle is still ``"handle"``); the one exception is a variant that lacks
the part altogether (a cup without a handle). Masses come from the parts' volumes and
realistic material densities (a hollow part modelled as a solid gets the density of its
shell). Some objects are legitimately wider than the simulated gripper's 8 cm stroke
(wide thermoses, pots, large bottles): that tests a pipeline's gripper-capacity reasoning.

Tune/test splits
----------------
Each variant belongs to one split (:func:`variant_split`): ``"tune"`` variants are the
ones a pipeline may be fitted on, ``"test"`` variants are held out (claw hammers,
square-handle mugs, thermoses wider than any tune one, 2 mm cutlery handles ...). Each
size range has a tune sub-range. ``generate_object(..., split="tune")`` draws only tune
variants with tune sub-ranges. ``split="test"`` draws every variant, held-out ones
included, with the full real-world ranges: the objects a user meets, of which the
held-out variants and the sizes outside the tune sub-ranges are what tuning never saw
(a test split of held-out variants only would make some tasks impossible by
construction: every test travel mug a tumbler wider than the stroke). ``split=None``
(default) draws the same as ``"test"`` but takes any seed. :func:`out_of_tune_range`
says whether an object lies outside the tune split (a test variant, or a size outside
its tune sub-range) and :func:`is_held_out_variant` whether its variant is a test one;
benchmarks report such objects separately. By convention seeds are split too: tune seeds are
:data:`TUNE_SEEDS` (0-999), test seeds :data:`TEST_SEEDS` (1000-1999); an integer seed
outside its split's range is refused.

This module is pure Python and numpy: it does not import MuJoCo.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import InputError, describe

__all__ = [
    "TextureSpec",
    "MaterialSpec",
    "InertialSpec",
    "GeomSpec",
    "PartSpec",
    "ObjectSpec",
    "SizeRange",
    "VariantInfo",
    "PART_ROLES",
    "FAMILIES",
    "SPLITS",
    "TUNE_SEEDS",
    "TEST_SEEDS",
    "generate_object",
    "object_families",
    "family_variants",
    "variant_split",
    "variant_info",
    "split_seeds",
    "check_split_seed",
    "out_of_tune_range",
    "is_held_out_variant",
]

PartRole = Literal["grasp", "functional", "neutral"]
PART_ROLES: tuple[str, ...] = ("grasp", "functional", "neutral")
_KINDS = ("box", "cylinder", "capsule", "sphere", "ellipsoid", "mesh")
_TEXTURE_KINDS = ("2d", "cube", "skybox")
_COLORSPACES = ("auto", "linear", "sRGB")
#: MuJoCo's default density (kg/m^3), the weight of a colliding geom that states neither mass nor density.
_REFERENCE_DENSITY = 1000.0


def _png_chunk(tag: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + tag + payload + struct.pack(">I", zlib.crc32(tag + payload) & 0xFFFFFFFF)


@dataclass(frozen=True, eq=False)
class TextureSpec:
    """An image texture, as pixels (the simulator decodes files and builtin textures into these).

    Attributes
    ----------
    kind : {"2d", "cube", "skybox"}
        MuJoCo texture type.
    pixels : numpy.ndarray of uint8, shape (H, W, C)
        Texels, row 0 first as MuJoCo stores them, C in (1, 3, 4) channels. A cube or skybox
        holds either one square face used on all six sides (H == W) or the six square faces
        stacked top to bottom in MuJoCo's order +x, -x, +y, -y, +z, -z (H == 6 W).
    colorspace : {"auto", "linear", "sRGB"}
        How the renderer interprets the texels.
    """

    kind: str
    pixels: NDArray[np.uint8]
    colorspace: str = "auto"

    def __post_init__(self) -> None:
        if self.kind not in _TEXTURE_KINDS:
            raise InputError(describe("TextureSpec.kind", f"one of {_TEXTURE_KINDS}", repr(self.kind)))
        px = np.asarray(self.pixels)
        if px.dtype != np.uint8 or px.ndim != 3 or px.shape[2] not in (1, 3, 4) or px.shape[0] < 1 or px.shape[1] < 1:
            raise InputError(describe("TextureSpec.pixels", "a uint8 array of shape (H, W, 1|3|4)",
                                      f"{px.dtype} {px.shape}"))
        if self.kind != "2d" and px.shape[0] not in (px.shape[1], 6 * px.shape[1]):
            raise InputError(describe(f"TextureSpec.pixels of a {self.kind} texture", "shape (W, W, C) or (6 W, W, C)",
                                      px.shape))
        if self.colorspace not in _COLORSPACES:
            raise InputError(describe("TextureSpec.colorspace", f"one of {_COLORSPACES}", repr(self.colorspace)))

    @property
    def six_faces(self) -> bool:
        """True when a cube or skybox holds six faces (not one repeated)."""
        return self.kind != "2d" and self.pixels.shape[0] == 6 * self.pixels.shape[1]

    def png_bytes(self) -> bytes:
        """The texels as a PNG file (8 bits per channel, no filtering), for the simulator to read back."""
        px = np.ascontiguousarray(self.pixels, dtype=np.uint8)
        h, w, c = px.shape
        colour_type = {1: 0, 3: 2, 4: 6}[c]
        rows = np.concatenate([np.zeros((h, 1), np.uint8), px.reshape(h, w * c)], axis=1)
        header = struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0)
        return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header)
                + _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), 1)) + _png_chunk(b"IEND", b""))


@dataclass(frozen=True, eq=False)
class MaterialSpec:
    """A surface material (MuJoCo's ``<material>``, Phong terms and one colour texture).

    Attributes
    ----------
    rgba : tuple of float
        Material colour, each in [0, 1]; multiplies the texture.
    specular, shininess, reflectance, emission : float
        MuJoCo's material terms, each in [0, 1] (emission >= 0).
    texture : TextureSpec, optional
        Colour texture.
    texrepeat : tuple of float
        Repetitions of a 2d texture (per object or per metre, see ``texuniform``).
    texuniform : bool
        MuJoCo's ``texuniform``: repeat per metre (2d) or map to a unit object (cube).
    name : str
        The material's name in its source file (informative).
    """

    rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    specular: float = 0.5
    shininess: float = 0.5
    reflectance: float = 0.0
    emission: float = 0.0
    texture: TextureSpec | None = None
    texrepeat: tuple[float, float] = (1.0, 1.0)
    texuniform: bool = False
    name: str = ""

    def __post_init__(self) -> None:
        if len(self.rgba) != 4 or not all(0.0 <= float(v) <= 1.0 for v in self.rgba):
            raise InputError(describe("MaterialSpec.rgba", "4 values in [0, 1]", self.rgba))
        for key in ("specular", "shininess", "reflectance"):
            value = float(getattr(self, key))
            if not 0.0 <= value <= 1.0:
                raise InputError(describe(f"MaterialSpec.{key}", "a value in [0, 1]", value))
        if not (np.isfinite(self.emission) and self.emission >= 0):
            raise InputError(describe("MaterialSpec.emission", "a non-negative value", self.emission))
        if len(self.texrepeat) != 2:
            raise InputError(describe("MaterialSpec.texrepeat", "2 values", self.texrepeat))


@dataclass(frozen=True, eq=False)
class InertialSpec:
    """The mass distribution of an object, per kilogram, so that it scales with ``ObjectSpec.mass_kg``.

    Attributes
    ----------
    com_m : numpy.ndarray, shape (3,)
        Centre of mass in the object frame, metres.
    gyration_m2 : numpy.ndarray, shape (3, 3)
        Inertia tensor about the centre of mass, in object-frame axes, divided by the mass
        (m^2; times ``mass_kg`` gives kg m^2). Symmetric positive semi-definite.
    """

    com_m: NDArray[np.float64]
    gyration_m2: NDArray[np.float64]

    def __post_init__(self) -> None:
        com = np.asarray(self.com_m, float)
        gyr = np.asarray(self.gyration_m2, float)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise InputError(describe("InertialSpec.com_m", "3 finite values (m)", com))
        if gyr.shape != (3, 3) or not np.all(np.isfinite(gyr)):
            raise InputError(describe("InertialSpec.gyration_m2", "a finite (3, 3) tensor", gyr.shape))
        scale = max(float(np.abs(gyr).max()), 1e-300)
        asymmetric = not np.allclose(gyr, gyr.T, atol=1e-9 * scale)
        if asymmetric or np.linalg.eigvalsh((gyr + gyr.T) / 2).min() < -1e-9 * scale:
            raise InputError(describe("InertialSpec.gyration_m2", "a symmetric positive semi-definite tensor", gyr))


@dataclass(frozen=True, eq=False)
class GeomSpec:
    """One primitive (or mesh) of a part, in the object's frame.

    Attributes
    ----------
    kind : str
        ``"box"``, ``"cylinder"``, ``"capsule"``, ``"sphere"``, ``"ellipsoid"`` or ``"mesh"``.
    size : tuple of float
        MuJoCo size in metres: box/ellipsoid half extents (3), cylinder/capsule
        (radius, half length along local z), sphere (radius,); ignored for meshes.
    pos : tuple of float
        Centre (x, y, z) in metres in the object frame.
    quat_wxyz : tuple of float
        Orientation in the object frame, MuJoCo order (w, x, y, z).
    rgba : tuple of float
        Colour, each in [0, 1].
    name : str
        Optional geom name (kept from loaded files; generated geoms get one).
    mesh_vertices : numpy.ndarray, shape (V, 3), optional
        Mesh vertices in metres in the geom frame (``kind == "mesh"`` only).
    mesh_faces : numpy.ndarray of int, shape (F, 3), optional
        Triangle indices into ``mesh_vertices``.
    shiny : bool
        Specular surface: the depth-noise model drops depth on it.
    collide : bool
        False for purely visual geoms.
    visible : bool
        False for collision-only geoms: they collide and weigh but are neither rendered nor
        in the segmentation (part masks come from the visible geoms).
    friction : tuple of float, optional
        MuJoCo (sliding, torsional, rolling) friction of this geom; None uses ``ObjectSpec.friction``.
    mass_kg : float, optional
        This geom's stated mass, kg (kept from a loaded file).
    density_kg_m3 : float, optional
        This geom's stated density, kg/m^3 (kept from a loaded file); ignored when ``mass_kg`` is set.
    material : MaterialSpec, optional
        Surface material; ``rgba`` stays the colour the geom shows (the material's when it sets one).
    mesh_texcoords : numpy.ndarray, shape (V, 2), optional
        Texture coordinates of ``mesh_vertices`` (a mesh with a 2d texture).
    """

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    name: str = ""
    mesh_vertices: NDArray[np.float64] | None = None
    mesh_faces: NDArray[np.int64] | None = None
    shiny: bool = False
    collide: bool = True
    visible: bool = True
    friction: tuple[float, float, float] | None = None
    mass_kg: float | None = None
    density_kg_m3: float | None = None
    material: MaterialSpec | None = None
    mesh_texcoords: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise InputError(describe("GeomSpec.kind", f"one of {_KINDS}", repr(self.kind)))
        if self.friction is not None and (len(self.friction) != 3 or not all(
                np.isfinite(v) and v >= 0 for v in self.friction)):
            raise InputError(describe("GeomSpec.friction", "3 non-negative values", self.friction))
        for key in ("mass_kg", "density_kg_m3"):
            value = getattr(self, key)
            if value is not None and not (np.isfinite(value) and value >= 0):
                raise InputError(describe(f"GeomSpec.{key}", "a non-negative value or None", value))
        if self.mesh_texcoords is not None:
            tc = np.asarray(self.mesh_texcoords)
            n_vert = -1 if self.mesh_vertices is None else len(self.mesh_vertices)
            if self.kind != "mesh" or tc.shape != (n_vert, 2):
                raise InputError(describe("GeomSpec.mesh_texcoords", "one (u, v) per mesh vertex, shape (V, 2)",
                                          f"{tc.shape} for a {self.kind} with {n_vert} vertices"))
        if self.kind == "mesh":
            if self.mesh_vertices is None or self.mesh_faces is None:
                raise InputError(describe("GeomSpec.mesh_vertices", "vertices and faces for a mesh geom", None))
        else:
            need = {"box": 3, "ellipsoid": 3, "cylinder": 2, "capsule": 2, "sphere": 1}[self.kind]
            if len(self.size) != need or not all(np.isfinite(s) and s > 0 for s in self.size):
                raise InputError(describe("GeomSpec.size", f"{need} positive sizes for a {self.kind}", self.size))

    def volume(self) -> float:
        """Volume in cubic metres (signed-tetrahedron sum for meshes)."""
        s = self.size
        if self.kind == "box":
            return 8 * s[0] * s[1] * s[2]
        if self.kind == "ellipsoid":
            return 4 / 3 * math.pi * s[0] * s[1] * s[2]
        if self.kind == "sphere":
            return 4 / 3 * math.pi * s[0] ** 3
        if self.kind == "cylinder":
            return math.pi * s[0] ** 2 * 2 * s[1]
        if self.kind == "capsule":
            return math.pi * s[0] ** 2 * 2 * s[1] + 4 / 3 * math.pi * s[0] ** 3
        v = np.asarray(self.mesh_vertices, float)
        f = np.asarray(self.mesh_faces, int)
        tri = v[f]
        return float(abs(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()) / 6)


@dataclass(frozen=True)
class PartSpec:
    """A named part: a role and the geoms that make it.

    Attributes
    ----------
    name : str
        Part name (``"handle"``, ``"opening"``).
    role : {"grasp", "functional", "neutral"}
        What the part is for.
    geoms : tuple of GeomSpec
        Its geoms, in the object frame.
    density_scale : float
        Relative density (steel head 5, wooden handle 1) used to share the object's mass.
    """

    name: str
    role: str
    geoms: tuple[GeomSpec, ...]
    density_scale: float = 1.0

    def __post_init__(self) -> None:
        if not self.name or "/" in self.name:
            raise InputError(describe("PartSpec.name", "a non-empty name without '/'", repr(self.name)))
        if self.role not in PART_ROLES:
            raise InputError(describe(f"role of part {self.name!r}", f"one of {PART_ROLES}", repr(self.role)))
        if not self.geoms:
            raise InputError(describe(f"geoms of part {self.name!r}", "at least one geom", "none"))


@dataclass(frozen=True)
class ObjectSpec:
    """A part-labelled rigid object.

    Attributes
    ----------
    name : str
        Object name (unique in a scene; the world may append ``_2``).
    family : str
        Generator family (``"mug"``) or ``"file"``.
    parts : tuple of PartSpec
        Named parts; part names are unique.
    mass_kg : float
        Total mass, shared among geoms by volume times ``density_scale``.
    friction : tuple of float
        MuJoCo (sliding, torsional, rolling) friction of every geom.
    variant : str
        The variant's name (``"claw"``; see :func:`family_variants`), or free text for loaded objects.
    inertial : InertialSpec, optional
        The body's centre of mass and inertia per kg (e.g. MuJoCo's own, from a loaded file); when
        set, the world gives the body exactly this distribution of ``mass_kg`` instead of sharing
        it among the geoms.
    dimensions : tuple of (str, float)
        The sizes a generator drew, by :class:`SizeRange` name (SI units as the name says:
        ``("height_m", 0.095)``); empty for loaded objects. :func:`out_of_tune_range` reads them.
    """

    name: str
    family: str
    parts: tuple[PartSpec, ...]
    mass_kg: float
    friction: tuple[float, float, float] = (0.9, 0.01, 0.0005)
    variant: str = ""
    inertial: InertialSpec | None = None
    dimensions: tuple[tuple[str, float], ...] = field(default=())

    def __post_init__(self) -> None:
        names = [p.name for p in self.parts]
        if not self.parts or len(set(names)) != len(names):
            raise InputError(describe("ObjectSpec.parts", "at least one part with unique names", names))
        if not (np.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise InputError(describe("ObjectSpec.mass_kg", "a positive mass in kg", self.mass_kg))
        if not all(len(d) == 2 and isinstance(d[0], str) and np.isfinite(d[1]) for d in self.dimensions):
            raise InputError(describe("ObjectSpec.dimensions", "(name, finite value) pairs", self.dimensions))

    @property
    def part_roles(self) -> dict[str, str]:
        """Part name -> role."""
        return {p.name: p.role for p in self.parts}

    def geom_masses(self) -> list[list[float]]:
        """Mass (kg) of every geom, per part, summing to ``mass_kg``.

        A geom weighs its ``mass_kg``, else its volume times its ``density_kg_m3`` (MuJoCo's default
        1000 kg/m^3 for a colliding geom that states neither; a visual geom that states neither weighs
        nothing) times its part's ``density_scale``; the weights are scaled to sum to ``mass_kg``.
        """
        weights = []
        for p in self.parts:
            row = []
            for g in p.geoms:
                if g.mass_kg is not None:
                    row.append(float(g.mass_kg))
                elif g.density_kg_m3 is not None or g.collide:
                    rho = _REFERENCE_DENSITY if g.density_kg_m3 is None else float(g.density_kg_m3)
                    row.append(g.volume() * rho * p.density_scale)
                else:
                    row.append(0.0)
            weights.append(row)
        scale = self.mass_kg / max(sum(sum(row) for row in weights), 1e-12)
        return [[w * scale for w in row] for row in weights]

    def geom_densities(self) -> list[list[float]]:
        """Density (kg/m^3) of every geom, per part, so the geoms' masses (:meth:`geom_masses`) sum to ``mass_kg``."""
        return [[m / g.volume() if m > 0 and g.volume() > 1e-15 else 0.0 for g, m in zip(p.geoms, row, strict=True)]
                for p, row in zip(self.parts, self.geom_masses(), strict=True)]

    def bounding_radius_xy(self) -> float:
        """Conservative radius of the footprint around the object origin, metres."""
        r = 0.0
        for p in self.parts:
            for g in p.geoms:
                if g.kind == "mesh" and g.mesh_vertices is not None:
                    reach = float(np.linalg.norm(g.mesh_vertices, axis=1).max())
                else:
                    reach = max(g.size) * 1.8
                r = max(r, math.hypot(g.pos[0], g.pos[1]) + reach)
        return r


# ----------------------------------------------------------------------------- splits, ranges and variants

Split = Literal["tune", "test"]
#: The two splits of the generated objects.
SPLITS: tuple[str, str] = ("tune", "test")
#: Seeds of the tune split (by convention; an integer seed given with ``split="tune"`` must lie here).
TUNE_SEEDS: range = range(0, 1000)
#: Seeds of the test split (by convention; an integer seed given with ``split="test"`` must lie here).
TEST_SEEDS: range = range(1000, 2000)


@dataclass(frozen=True)
class SizeRange:
    """The real-world range of one drawn size and the tune split's sub-range of it.

    Attributes
    ----------
    name : str
        What is drawn, with its unit (``"height_m"``, ``"spout_angle_deg"``, ``"fill_fraction"``).
    low, high : float
        The real-world range (inclusive), drawn uniformly by the test split and by ``split=None``.
    tune : tuple of float or None
        The sub-range the tune split draws from; None for a range only test variants use.
    source : str
        Where the range comes from (catalogue dimensions, a standard, a data set).
    """

    name: str
    low: float
    high: float
    tune: tuple[float, float] | None
    source: str = ""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.low) and np.isfinite(self.high) and self.low <= self.high):
            raise InputError(describe(f"SizeRange {self.name!r}", "finite low <= high", (self.low, self.high)))
        if self.tune is not None and not self.low <= self.tune[0] <= self.tune[1] <= self.high:
            raise InputError(describe(f"tune range of SizeRange {self.name!r}",
                                      f"a sub-range of [{self.low}, {self.high}]", self.tune))

    def contains_tune(self, value: float) -> bool:
        """True when ``value`` lies in the tune sub-range (False when there is none)."""
        return self.tune is not None and self.tune[0] - 1e-12 <= value <= self.tune[1] + 1e-12


@dataclass(frozen=True)
class VariantInfo:
    """One variant of a family: its split, what it is and the ranges its sizes are drawn from.

    Attributes
    ----------
    family : str
        Generator family.
    name : str
        Variant name (``ObjectSpec.variant``).
    split : {"tune", "test"}
        The split the variant belongs to (test variants are never drawn for tuning).
    description : str
        What the variant is, in words.
    ranges : tuple of SizeRange
        Every size the variant may draw (the family's ranges with the variant's own in their place).
    """

    family: str
    name: str
    split: str
    description: str
    ranges: tuple[SizeRange, ...]

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise InputError(describe(f"split of variant {self.family}/{self.name}", f"one of {SPLITS}",
                                      repr(self.split)))
        if self.split == "tune" and any(r.tune is None for r in self.ranges):
            missing = [r.name for r in self.ranges if r.tune is None]
            raise InputError(describe(f"ranges of tune variant {self.family}/{self.name}",
                                      "a tune sub-range for every size", f"none for {missing}"))

    def range(self, name: str) -> SizeRange:
        """The range called ``name``.

        Raises
        ------
        InputError
            If the variant draws no such size.
        """
        for r in self.ranges:
            if r.name == name:
                return r
        raise InputError(describe(f"size of {self.family}/{self.name}", f"one of {[r.name for r in self.ranges]}",
                                  repr(name)))


@dataclass(frozen=True)
class _Variant:
    name: str
    split: str
    description: str
    ranges: tuple[SizeRange, ...] = ()


def _merge(family: str, common: tuple[SizeRange, ...], variants: tuple[_Variant, ...]) -> tuple[VariantInfo, ...]:
    out = []
    for v in variants:
        own = {r.name: r for r in v.ranges}
        merged = tuple(own.pop(r.name, r) for r in common) + tuple(own.values())
        out.append(VariantInfo(family, v.name, v.split, v.description, merged))
    return tuple(out)


def _r(name: str, low: float, high: float, tune: tuple[float, float] | None, source: str) -> SizeRange:
    return SizeRange(name, low, high, tune, source)


# Sources, cited once and referred to below. Ranges are in SI units; catalogue figures were converted from
# inches and ounces where they were given so (1 in = 25.4 mm, 1 US fl oz = 29.6 ml, 1 oz = 28.35 g).
_SRC_YCB = "YCB object set (Calli et al., IEEE Robotics & Automation Magazine 2015), object dimensions and masses"
_SRC_MUG = ("retail listings of 8-20 oz ceramic mugs: an 11 oz mug is about 95 mm tall x 80 mm, 15 oz about "
            "115 x 85 mm, 20 oz about 120-125 x 90-95 mm; stoneware walls 4-7 mm, porcelain 3-4 mm")
_SRC_MUG_HANDLE = ("mug handles in retail photographs with dimensions: 8-16 mm thick bars, loops protruding "
                   "15-26 mm (one- or two-finger) or 28-46 mm (four-finger) from the wall")
_SRC_CUP = ("tableware trade descriptions: teacups about 2-3 in (50-80 mm) tall x 3.25-3.75 in (83-95 mm) across, "
            "porcelain walls 2.5-4 mm; demitasse/espresso cups about 2.25 in (57 mm) tall and wide, 5-7 mm walls")
_SRC_TUMBLER = "glassware catalogues: 200-350 ml tumblers and handleless tea bowls, 60-120 mm tall, 60-90 mm across"
_SRC_TRAVEL = ("retail listings of 12-20 oz travel mugs: about 150-215 mm tall, 65-85 mm across; double-wall "
               "stainless steel of 0.4-0.8 mm sheet; 20-30 oz tumblers about 85-100 mm across the top, "
               "tapering to about 70 mm")
_SRC_FLASK = ("vacuum-flask catalogues (Thermos, Stanley): 0.35-0.75 L flasks about 220-300 mm tall x 65-80 mm; "
              "1.0-1.9 L flasks about 300-370 mm tall x 90-110 mm; cup-caps 40-80 mm tall; 0.4-0.7 mm steel walls")
_SRC_BOTTLE = ("beverage packaging: 500 ml PET water bottles about 65 x 200-220 mm with a 28 mm PCO 1881 neck "
               "finish (cap about 30 mm across), 0.25-0.5 mm walls; 1.5 L PET about 90 x 300-340 mm; 330 ml "
               "long-neck beer bottles about 60 x 230 mm with a 26 mm crown finish, 2.5-3.5 mm glass; 750 ml "
               "Bordeaux wine bottles about 75 x 300 mm, 3-5 mm glass")
_SRC_KETTLE = ("retail listings: 1.7 L electric jug kettles about 200-250 mm tall x 140-170 mm; 1-1.5 L dome "
               "kettles about 130-190 mm across, 120-200 mm tall; 2-3 L stovetop whistling kettles about 160-230 mm "
               "across with a fixed handle arching 50-90 mm over the lid; 0.4-0.8 mm stainless sheet")
_SRC_HAMMER = ("hardware catalogues of nail and ball-pein hammers (8-24 oz heads; nail hammers are covered by "
               "ASME B107.41): about 250-340 mm overall (a 16 oz claw hammer about 330 mm), heads 85-135 mm long "
               "with 22-34 mm faces, handles 20-34 mm across")
_SRC_CUTLERY = ("flatware catalogues (18/10 steel): table knives 210-245 mm, dinner forks 180-210 mm, teaspoons "
                "130-150 mm, table spoons 170-200 mm; stamped steel handles 2-5 mm thick and 8-20 mm wide; "
                "plastic-, wood- or riveted handles 8-22 mm thick")
_SRC_KNIFE = ("kitchen-knife catalogues: paring/utility blades 90-150 mm, chef's knives 160-230 mm blades 35-52 mm "
              "deep at the heel, blades 1.2-3.5 mm thick at the spine (table knives 1.2-2.5 mm), handles 90-140 mm")
_SRC_FORK = "flatware catalogues: fork tines 30-55 mm long on heads 18-28 mm wide, 1.5-2.5 mm steel"
_SRC_SPOON = ("flatware catalogues: teaspoon bowls about 40 x 27 mm, table/soup spoon bowls about 55-65 x 38-45 mm, "
              "6-14 mm deep")
_SRC_COMB = ("barber-supply catalogues: pocket combs about 125-130 mm, handle and styling combs 150-220 mm long, "
             "3-14 mm thick; wide-tooth pitch 5-8 mm, fine-tooth 1.8-3 mm, teeth 15-35 mm long")
_SRC_BRUSH = ("paint- and pastry-brush catalogues: flat brushes 1-2 in (25-50 mm) wide, 2.5-3 in (63-80 mm) wall "
              "brushes; handles 100-170 mm long, 10-22 mm thick; bristles 30-60 mm out of the ferrule")
_SRC_POT = ("cookware catalogues (e.g. WMF, Tefal, Fissler): saucepans 14-20 cm across, 7-11 cm deep with "
            "15-22 cm handles; casseroles and stockpots 18-28 cm across, 10-17 cm deep with two side handles "
            "reaching 25-45 mm; 0.6-1.2 mm stainless sheet over 3-7 mm encapsulated bases")
_SRC_PAN = ("cookware catalogues: frying pans 20-30 cm across, 3.5-6 cm deep, 17-23 cm handles, 2.5-6 mm "
            "aluminium; paella pans and braisers 26-36 cm across with two side handles")
_SRC_SPATULA = ("kitchen-utensil catalogues: turners 280-350 mm overall (the YCB spatula is about 350 mm), blades "
                "55-100 mm wide, 80-130 mm long, 1.5-4 mm nylon or steel; handles 120-190 mm")
_SRC_LADLE = "catering-supply catalogues: soup ladles 250-330 mm overall, bowls 60-100 mm across (60-180 ml)"
_SRC_SCREWDRIVER = ("ISO 2380-2 blade lengths for slotted screwdrivers 75-200 mm (e.g. 5.5 x 125 mm); catalogue "
                    "handles (Wera, Wiha, Stanley) about 85-120 mm long, 24-38 mm across; stubby 25-40 mm "
                    "blades; precision 40-80 mm blades of 1.5-3 mm")
_SRC_BOX = ("YCB food boxes: gelatin 28 x 85 x 73 mm, pudding 35 x 110 x 89 mm, sugar 38 x 89 x 175 mm (514 g), "
            "cracker 60 x 158 x 210 mm (411 g): packed goods of 0.2-0.9 g/cm^3")

#: Material densities, kg/m^3 (engineering handbook values): stoneware/porcelain 2300-2400, soda-lime glass 2500,
#: stainless steel 7900-8000, aluminium 2700, hardwood (beech, hickory) 700-830, ABS 1040-1060, polypropylene 900,
#: nylon 6 1140, PET 1380, phenolic resin 1300, rubber 1100-1200, glass-fibre composite 1900, water 1000.
_RHO: Mapping[str, float] = {
    "ceramic": 2350.0, "porcelain": 2400.0, "glass": 2500.0, "steel": 7900.0, "aluminium": 2700.0, "wood": 750.0,
    "abs": 1050.0, "pp": 900.0, "nylon": 1140.0, "pet": 1380.0, "phenolic": 1300.0, "rubber": 1150.0,
    "fibreglass": 1900.0, "water": 1000.0,
}

_FAMILY_TABLES: dict[str, tuple[VariantInfo, ...]] = {}


def _family(family: str, common: tuple[SizeRange, ...], *variants: _Variant) -> None:
    _FAMILY_TABLES[family] = _merge(family, common, variants)


_family(
    "box",
    (_r("length_m", 0.03, 0.09, (0.04, 0.064), _SRC_BOX), _r("width_m", 0.03, 0.09, (0.04, 0.064), _SRC_BOX),
     _r("height_m", 0.06, 0.2, (0.06, 0.12), _SRC_BOX), _r("density_kg_m3", 150.0, 900.0, (250.0, 700.0), _SRC_BOX)),
    _Variant("carton", "tune", "a small packed-goods box standing upright"),
    _Variant("large_carton", "test", "a cereal/cracker-sized box, long side beyond the tune range",
             (_r("length_m", 0.1, 0.16, None, _SRC_BOX), _r("width_m", 0.03, 0.065, None, _SRC_BOX),
              _r("height_m", 0.15, 0.23, None, _SRC_BOX), _r("density_kg_m3", 150.0, 500.0, None, _SRC_BOX))),
)

_MUG_COMMON = (
    _r("height_m", 0.075, 0.125, (0.085, 0.11), _SRC_MUG), _r("diameter_m", 0.068, 0.098, (0.072, 0.09), _SRC_MUG),
    _r("wall_m", 0.003, 0.008, (0.004, 0.006), _SRC_MUG),
    _r("handle_thickness_m", 0.007, 0.016, (0.009, 0.014), _SRC_MUG_HANDLE),
    _r("handle_span_fraction", 0.45, 0.8, (0.5, 0.7), _SRC_MUG_HANDLE),
)
_family(
    "mug", _MUG_COMMON,
    _Variant("small_handle", "tune", "a round C-shaped handle for one or two fingers",
             (_r("handle_reach_m", 0.016, 0.026, (0.018, 0.025), _SRC_MUG_HANDLE),)),
    _Variant("large_handle", "tune", "a round C-shaped handle for four fingers",
             (_r("handle_reach_m", 0.028, 0.046, (0.03, 0.04), _SRC_MUG_HANDLE),)),
    _Variant("square_handle", "test", "a squared D-shaped handle (three straight bars)",
             (_r("handle_reach_m", 0.022, 0.04, None, _SRC_MUG_HANDLE),)),
)

_CUP_SPAN = _r("handle_span_fraction", 0.45, 0.75, (0.5, 0.7), _SRC_CUP)
_family(
    "cup",
    (),
    _Variant("teacup", "tune", "a low, wide porcelain cup with a small ring handle",
             (_CUP_SPAN, _r("height_m", 0.05, 0.08, (0.055, 0.072), _SRC_CUP),
              _r("diameter_m", 0.075, 0.1, (0.078, 0.092), _SRC_CUP),
              _r("wall_m", 0.0025, 0.005, (0.003, 0.0045), _SRC_CUP),
              _r("handle_reach_m", 0.014, 0.028, (0.016, 0.025), _SRC_CUP),
              _r("handle_thickness_m", 0.005, 0.011, (0.006, 0.009), _SRC_CUP))),
    _Variant("espresso", "tune", "a small thick-walled espresso cup",
             (_CUP_SPAN, _r("height_m", 0.048, 0.066, (0.05, 0.062), _SRC_CUP),
              _r("diameter_m", 0.055, 0.07, (0.058, 0.066), _SRC_CUP),
              _r("wall_m", 0.004, 0.008, (0.005, 0.007), _SRC_CUP),
              _r("handle_reach_m", 0.012, 0.02, (0.013, 0.018), _SRC_CUP),
              _r("handle_thickness_m", 0.005, 0.009, (0.006, 0.008), _SRC_CUP))),
    _Variant("no_handle", "test", "a handleless cup (tumbler, tea bowl): it has no 'handle' part",
             (_r("height_m", 0.06, 0.12, None, _SRC_TUMBLER), _r("diameter_m", 0.06, 0.09, None, _SRC_TUMBLER),
              _r("wall_m", 0.002, 0.006, None, _SRC_TUMBLER))),
)

_family(
    "travel_mug",
    (_r("height_m", 0.14, 0.215, (0.15, 0.19), _SRC_TRAVEL),
     _r("lid_height_m", 0.015, 0.035, (0.018, 0.028), _SRC_TRAVEL),
     _r("shell_m", 0.0004, 0.0008, (0.0005, 0.0007), _SRC_TRAVEL)),
    _Variant("straight", "tune", "a straight cylindrical travel mug with a sip lid",
             (_r("diameter_m", 0.06, 0.085, (0.064, 0.076), _SRC_TRAVEL),)),
    _Variant("wide_tumbler", "test", "a tapered tumbler whose top is wider than the gripper's stroke",
             (_r("diameter_m", 0.082, 0.1, None, _SRC_TRAVEL), _r("base_fraction", 0.7, 0.85, None, _SRC_TRAVEL),
              _r("height_m", 0.14, 0.2, None, _SRC_TRAVEL))),
)

_family(
    "thermos",
    (_r("shell_m", 0.0004, 0.0007, (0.00045, 0.0006), _SRC_FLASK),),
    _Variant("slim", "tune", "a 0.35-0.75 L vacuum flask with a cup-cap",
             (_r("height_m", 0.22, 0.3, (0.23, 0.28), _SRC_FLASK),
              _r("diameter_m", 0.062, 0.082, (0.065, 0.078), _SRC_FLASK),
              _r("cap_height_m", 0.035, 0.07, (0.04, 0.06), _SRC_FLASK))),
    _Variant("wide", "test", "a 1-1.9 L vacuum flask wider than the gripper's 8 cm stroke",
             (_r("height_m", 0.28, 0.37, None, _SRC_FLASK), _r("diameter_m", 0.085, 0.11, None, _SRC_FLASK),
              _r("cap_height_m", 0.05, 0.08, None, _SRC_FLASK))),
)

_family(
    "bottle",
    (_r("fill_fraction", 0.3, 1.0, (0.6, 1.0), "a modelling choice: sealed or opened drinks, 30-100 % full"),),
    _Variant("water_pet", "tune", "a 500 ml PET water bottle with a screw cap",
             (_r("height_m", 0.19, 0.235, (0.2, 0.225), _SRC_BOTTLE),
              _r("diameter_m", 0.058, 0.072, (0.062, 0.068), _SRC_BOTTLE),
              _r("neck_diameter_m", 0.027, 0.031, (0.028, 0.03), _SRC_BOTTLE),
              _r("neck_length_m", 0.012, 0.025, (0.014, 0.02), _SRC_BOTTLE),
              _r("shoulder_fraction", 0.18, 0.35, (0.2, 0.3), _SRC_BOTTLE),
              _r("cap_height_m", 0.011, 0.018, (0.012, 0.016), _SRC_BOTTLE),
              _r("shell_m", 0.00025, 0.0005, (0.0003, 0.0004), _SRC_BOTTLE))),
    _Variant("beer_glass", "tune", "a 330 ml long-neck glass bottle with a crown cap",
             (_r("height_m", 0.22, 0.245, (0.225, 0.24), _SRC_BOTTLE),
              _r("diameter_m", 0.057, 0.064, (0.058, 0.062), _SRC_BOTTLE),
              _r("neck_diameter_m", 0.025, 0.028, (0.026, 0.027), _SRC_BOTTLE),
              _r("neck_length_m", 0.05, 0.08, (0.055, 0.075), _SRC_BOTTLE),
              _r("shoulder_fraction", 0.12, 0.22, (0.14, 0.2), _SRC_BOTTLE),
              _r("cap_height_m", 0.006, 0.009, (0.0065, 0.008), _SRC_BOTTLE),
              _r("shell_m", 0.0025, 0.0035, (0.0027, 0.0033), _SRC_BOTTLE))),
    _Variant("wine_glass", "test", "a 750 ml wine bottle with a long neck and a capsule",
             (_r("height_m", 0.29, 0.32, None, _SRC_BOTTLE), _r("diameter_m", 0.072, 0.08, None, _SRC_BOTTLE),
              _r("neck_diameter_m", 0.028, 0.031, None, _SRC_BOTTLE), _r("neck_length_m", 0.08, 0.1, None, _SRC_BOTTLE),
              _r("shoulder_fraction", 0.12, 0.2, None, _SRC_BOTTLE), _r("cap_height_m", 0.03, 0.05, None, _SRC_BOTTLE),
              _r("shell_m", 0.003, 0.005, None, _SRC_BOTTLE))),
    _Variant("large_pet", "test", "a 1.5 L PET bottle wider than the gripper's stroke",
             (_r("height_m", 0.3, 0.345, None, _SRC_BOTTLE), _r("diameter_m", 0.085, 0.095, None, _SRC_BOTTLE),
              _r("neck_diameter_m", 0.027, 0.031, None, _SRC_BOTTLE),
              _r("neck_length_m", 0.015, 0.025, None, _SRC_BOTTLE),
              _r("shoulder_fraction", 0.15, 0.3, None, _SRC_BOTTLE),
              _r("cap_height_m", 0.012, 0.016, None, _SRC_BOTTLE),
              _r("shell_m", 0.0003, 0.0005, None, _SRC_BOTTLE))),
)

_family(
    "kettle",
    (_r("shell_m", 0.0004, 0.0008, (0.0005, 0.0007), _SRC_KETTLE),),
    _Variant("side_handle", "tune", "a dome kettle with a C-shaped side handle and a long spout",
             (_r("diameter_m", 0.12, 0.19, (0.125, 0.16), _SRC_KETTLE),
              _r("height_m", 0.12, 0.2, (0.13, 0.17), _SRC_KETTLE),
              _r("spout_length_m", 0.06, 0.11, (0.07, 0.09), _SRC_KETTLE),
              _r("spout_angle_deg", 35.0, 60.0, (40.0, 55.0), _SRC_KETTLE),
              _r("handle_reach_m", 0.035, 0.06, (0.04, 0.05), _SRC_KETTLE),
              _r("handle_thickness_m", 0.014, 0.026, (0.016, 0.02), _SRC_KETTLE))),
    _Variant("jug", "tune", "a tall electric jug kettle with a tall side handle and a short spout",
             (_r("diameter_m", 0.13, 0.175, (0.135, 0.16), _SRC_KETTLE),
              _r("height_m", 0.19, 0.26, (0.2, 0.245), _SRC_KETTLE),
              _r("spout_length_m", 0.025, 0.045, (0.028, 0.04), _SRC_KETTLE),
              _r("spout_angle_deg", 50.0, 75.0, (55.0, 70.0), _SRC_KETTLE),
              _r("handle_reach_m", 0.03, 0.05, (0.032, 0.045), _SRC_KETTLE),
              _r("handle_thickness_m", 0.018, 0.03, (0.02, 0.026), _SRC_KETTLE))),
    _Variant("bail_handle", "test", "a stovetop kettle whose fixed handle arches over the lid (still 'handle')",
             (_r("diameter_m", 0.16, 0.23, None, _SRC_KETTLE), _r("height_m", 0.1, 0.17, None, _SRC_KETTLE),
              _r("spout_length_m", 0.08, 0.12, None, _SRC_KETTLE), _r("spout_angle_deg", 35.0, 55.0, None, _SRC_KETTLE),
              _r("bail_height_m", 0.05, 0.09, None, _SRC_KETTLE),
              _r("handle_thickness_m", 0.016, 0.028, None, _SRC_KETTLE))),
)

_family(
    "hammer",
    (_r("length_m", 0.25, 0.34, (0.26, 0.31), _SRC_HAMMER),
     _r("handle_diameter_m", 0.02, 0.034, (0.022, 0.03), _SRC_HAMMER),
     _r("head_face_m", 0.022, 0.034, (0.025, 0.031), _SRC_HAMMER)),
    _Variant("short_head", "tune", "a flat-faced hammer with a short head",
             (_r("head_length_m", 0.085, 0.105, (0.09, 0.1), _SRC_HAMMER),)),
    _Variant("tall_head", "tune", "a flat-faced hammer with a long head",
             (_r("head_length_m", 0.11, 0.135, (0.112, 0.128), _SRC_HAMMER),)),
    _Variant("claw", "test", "a claw hammer: face on one side of the handle, a split claw on the other",
             (_r("head_length_m", 0.11, 0.135, None, _SRC_HAMMER),)),
)

_KNIFE_COMMON = (
    _r("handle_length_m", 0.09, 0.13, (0.1, 0.12), _SRC_CUTLERY),
    _r("blade_length_m", 0.09, 0.15, (0.1, 0.13), _SRC_KNIFE),
    _r("blade_width_m", 0.014, 0.026, (0.016, 0.022), _SRC_KNIFE),
    _r("blade_thickness_m", 0.0012, 0.0035, (0.002, 0.003), _SRC_KNIFE),
)
_family(
    "knife", _KNIFE_COMMON,
    _Variant("thick_handle", "tune", "a knife with a wooden or plastic handle 10-22 mm thick",
             (_r("handle_width_m", 0.016, 0.028, (0.018, 0.026), _SRC_CUTLERY),
              _r("handle_thickness_m", 0.01, 0.022, (0.012, 0.02), _SRC_CUTLERY))),
    _Variant("thin_handle", "tune", "a steel table knife with a 3-6 mm handle",
             (_r("handle_width_m", 0.01, 0.02, (0.012, 0.018), _SRC_CUTLERY),
              _r("handle_thickness_m", 0.003, 0.006, (0.003, 0.005), _SRC_CUTLERY))),
    _Variant("thin_2mm", "test", "a stamped-steel knife with a 2-3 mm handle",
             (_r("handle_width_m", 0.01, 0.018, None, _SRC_CUTLERY),
              _r("handle_thickness_m", 0.002, 0.003, None, _SRC_CUTLERY))),
    _Variant("chef", "test", "a chef's knife: a long, deep blade",
             (_r("handle_length_m", 0.11, 0.14, None, _SRC_KNIFE), _r("blade_length_m", 0.16, 0.23, None, _SRC_KNIFE),
              _r("blade_width_m", 0.035, 0.052, None, _SRC_KNIFE),
              _r("blade_thickness_m", 0.0018, 0.003, None, _SRC_KNIFE),
              _r("handle_width_m", 0.02, 0.028, None, _SRC_KNIFE),
              _r("handle_thickness_m", 0.013, 0.02, None, _SRC_KNIFE))),
)


def _cutlery_variants(thick: tuple[float, float, tuple[float, float]],
                      thick_width: tuple[float, float, tuple[float, float]]) -> tuple[_Variant, ...]:
    return (
        _Variant("thick_handle", "tune", "a plastic- or wood-handled piece with a thick handle",
                 (_r("handle_width_m", *thick_width, _SRC_CUTLERY), _r("handle_thickness_m", *thick, _SRC_CUTLERY))),
        _Variant("thin_handle", "tune", "stamped steel with a 3-5 mm handle",
                 (_r("handle_width_m", 0.008, 0.016, (0.009, 0.014), _SRC_CUTLERY),
                  _r("handle_thickness_m", 0.003, 0.005, (0.003, 0.005), _SRC_CUTLERY))),
        _Variant("thin_2mm", "test", "stamped steel with a 2-3 mm handle",
                 (_r("handle_width_m", 0.008, 0.016, None, _SRC_CUTLERY),
                  _r("handle_thickness_m", 0.002, 0.003, None, _SRC_CUTLERY))),
    )


_family(
    "fork",
    (_r("handle_length_m", 0.095, 0.135, (0.1, 0.125), _SRC_CUTLERY),
     _r("tine_length_m", 0.03, 0.055, (0.035, 0.05), _SRC_FORK),
     _r("head_width_m", 0.018, 0.028, (0.02, 0.026), _SRC_FORK),
     _r("metal_thickness_m", 0.0015, 0.0025, (0.0017, 0.0023), _SRC_FORK)),
    *_cutlery_variants((0.008, 0.018, (0.01, 0.016)), (0.012, 0.022, (0.014, 0.02))),
)
_family(
    "spoon",
    (_r("handle_length_m", 0.09, 0.14, (0.1, 0.13), _SRC_CUTLERY),
     _r("bowl_length_m", 0.04, 0.07, (0.045, 0.06), _SRC_SPOON),
     _r("bowl_width_m", 0.025, 0.045, (0.03, 0.04), _SRC_SPOON),
     _r("bowl_depth_m", 0.006, 0.014, (0.008, 0.012), _SRC_SPOON)),
    *_cutlery_variants((0.007, 0.016, (0.009, 0.014)), (0.01, 0.02, (0.012, 0.018))),
)

_family(
    "comb",
    (_r("length_m", 0.12, 0.22, (0.15, 0.2), _SRC_COMB), _r("grip_fraction", 0.3, 0.5, (0.35, 0.45), _SRC_COMB),
     _r("spine_width_m", 0.012, 0.02, (0.014, 0.018), _SRC_COMB),
     _r("tooth_length_m", 0.015, 0.035, (0.02, 0.03), _SRC_COMB)),
    _Variant("wide_tooth", "tune", "a handle comb with wide-set teeth",
             (_r("thickness_m", 0.005, 0.014, (0.008, 0.013), _SRC_COMB),
              _r("tooth_pitch_m", 0.005, 0.008, (0.0055, 0.007), _SRC_COMB))),
    _Variant("fine_tooth", "test", "a thin handle comb with fine, dense teeth",
             (_r("thickness_m", 0.003, 0.006, None, _SRC_COMB), _r("tooth_pitch_m", 0.0018, 0.003, None, _SRC_COMB))),
)

_family(
    "brush",
    (_r("handle_length_m", 0.1, 0.17, (0.12, 0.16), _SRC_BRUSH),
     _r("handle_width_m", 0.014, 0.026, (0.018, 0.024), _SRC_BRUSH),
     _r("handle_thickness_m", 0.01, 0.022, (0.014, 0.02), _SRC_BRUSH),
     _r("bristle_length_m", 0.03, 0.06, (0.03, 0.045), _SRC_BRUSH)),
    _Variant("flat", "tune", "a flat 1-2 in paint or pastry brush",
             (_r("bristle_width_m", 0.025, 0.05, (0.028, 0.04), _SRC_BRUSH),)),
    _Variant("wide", "test", "a 2.5-3 in wall brush",
             (_r("bristle_width_m", 0.06, 0.08, None, _SRC_BRUSH),)),
)

_LUGS = (_r("lug_reach_m", 0.025, 0.045, (0.03, 0.04), _SRC_POT),
         _r("lug_thickness_m", 0.008, 0.016, (0.01, 0.014), _SRC_POT))
_family(
    "pot",
    (_r("sheet_m", 0.0006, 0.0012, (0.0007, 0.001), _SRC_POT), _r("base_m", 0.003, 0.007, (0.004, 0.006), _SRC_POT)),
    _Variant("side_handles", "tune", "a casserole/stockpot with two side handles (both are 'handle')",
             (_r("diameter_m", 0.18, 0.28, (0.19, 0.24), _SRC_POT),
              _r("height_m", 0.1, 0.17, (0.11, 0.15), _SRC_POT)) + _LUGS),
    _Variant("long_handle", "test", "a saucepan with one long handle",
             (_r("diameter_m", 0.14, 0.2, None, _SRC_POT), _r("height_m", 0.07, 0.11, None, _SRC_POT),
              _r("handle_length_m", 0.15, 0.22, None, _SRC_POT), _r("handle_width_m", 0.018, 0.028, None, _SRC_POT),
              _r("handle_thickness_m", 0.008, 0.014, None, _SRC_POT),
              _r("handle_angle_deg", 5.0, 20.0, None, _SRC_POT))),
)

_family(
    "pan",
    (_r("floor_m", 0.0025, 0.006, (0.003, 0.005), _SRC_PAN),),
    _Variant("long_handle", "tune", "a frying pan with one long handle",
             (_r("diameter_m", 0.2, 0.3, (0.22, 0.28), _SRC_PAN), _r("depth_m", 0.035, 0.06, (0.04, 0.055), _SRC_PAN),
              _r("handle_length_m", 0.17, 0.23, (0.18, 0.22), _SRC_PAN),
              _r("handle_width_m", 0.02, 0.03, (0.022, 0.028), _SRC_PAN),
              _r("handle_thickness_m", 0.01, 0.018, (0.012, 0.016), _SRC_PAN),
              _r("handle_angle_deg", 8.0, 22.0, (10.0, 18.0), _SRC_PAN))),
    _Variant("side_handles", "test", "a paella pan/braiser with two side handles (both are 'handle')",
             (_r("diameter_m", 0.26, 0.36, None, _SRC_PAN), _r("depth_m", 0.04, 0.07, None, _SRC_PAN),
              _r("lug_reach_m", 0.025, 0.045, None, _SRC_POT), _r("lug_thickness_m", 0.008, 0.016, None, _SRC_POT))),
)

_family(
    "spatula",
    (_r("handle_length_m", 0.12, 0.19, (0.13, 0.17), _SRC_SPATULA),
     _r("handle_width_m", 0.016, 0.03, (0.018, 0.026), _SRC_SPATULA),
     _r("handle_thickness_m", 0.008, 0.02, (0.01, 0.016), _SRC_SPATULA),
     _r("neck_length_m", 0.03, 0.08, (0.04, 0.07), _SRC_SPATULA),
     _r("blade_length_m", 0.08, 0.13, (0.09, 0.12), _SRC_SPATULA),
     _r("blade_width_m", 0.055, 0.1, (0.06, 0.09), _SRC_SPATULA),
     _r("blade_thickness_m", 0.0015, 0.004, (0.002, 0.003), _SRC_SPATULA)),
    _Variant("solid", "tune", "a turner with a solid blade"),
    _Variant("slotted", "test", "a turner whose blade is slotted (strips with gaps)"),
)

_family(
    "ladle",
    (_r("handle_length_m", 0.18, 0.28, (0.2, 0.26), _SRC_LADLE),
     _r("bowl_diameter_m", 0.06, 0.1, (0.065, 0.09), _SRC_LADLE),
     _r("bowl_depth_m", 0.028, 0.05, (0.03, 0.045), _SRC_LADLE)),
    _Variant("round_handle", "tune", "a ladle with a round 8-16 mm handle",
             (_r("handle_thickness_m", 0.008, 0.016, (0.009, 0.014), _SRC_LADLE),)),
    _Variant("flat_handle", "test", "a ladle with a flat stamped-steel handle 2-4 mm thick",
             (_r("handle_thickness_m", 0.002, 0.004, None, _SRC_LADLE),
              _r("handle_width_m", 0.012, 0.022, None, _SRC_LADLE))),
)

_family(
    "screwdriver",
    (_r("tip_length_m", 0.006, 0.014, (0.008, 0.012), _SRC_SCREWDRIVER),),
    _Variant("standard", "tune", "a screwdriver with a 24-38 mm handle and a 75-200 mm blade",
             (_r("handle_length_m", 0.085, 0.12, (0.09, 0.11), _SRC_SCREWDRIVER),
              _r("handle_diameter_m", 0.024, 0.038, (0.026, 0.034), _SRC_SCREWDRIVER),
              _r("shaft_length_m", 0.075, 0.2, (0.08, 0.15), _SRC_SCREWDRIVER),
              _r("shaft_diameter_m", 0.004, 0.008, (0.005, 0.007), _SRC_SCREWDRIVER))),
    _Variant("stubby", "test", "a stubby screwdriver: a short fat handle and a 25-40 mm blade",
             (_r("handle_length_m", 0.04, 0.06, None, _SRC_SCREWDRIVER),
              _r("handle_diameter_m", 0.03, 0.04, None, _SRC_SCREWDRIVER),
              _r("shaft_length_m", 0.025, 0.04, None, _SRC_SCREWDRIVER),
              _r("shaft_diameter_m", 0.005, 0.007, None, _SRC_SCREWDRIVER))),
    _Variant("precision", "test", "a precision screwdriver: a 10-16 mm handle and a 1.5-3 mm blade",
             (_r("handle_length_m", 0.07, 0.1, None, _SRC_SCREWDRIVER),
              _r("handle_diameter_m", 0.01, 0.016, None, _SRC_SCREWDRIVER),
              _r("shaft_length_m", 0.04, 0.08, None, _SRC_SCREWDRIVER),
              _r("shaft_diameter_m", 0.0015, 0.003, None, _SRC_SCREWDRIVER),
              _r("tip_length_m", 0.004, 0.008, None, _SRC_SCREWDRIVER))),
)


class _Sizes:
    """Draws a variant's sizes (tune sub-ranges or full ranges) and remembers what it drew."""

    def __init__(self, rng: np.random.Generator, info: VariantInfo, tune: bool) -> None:
        self.rng = rng
        self.variant = info.name
        self._info = info
        self._tune = tune
        self.drawn: dict[str, float] = {}

    def __call__(self, name: str) -> float:
        r = self._info.range(name)
        low, high = r.tune if self._tune and r.tune is not None else (r.low, r.high)
        value = float(self.rng.uniform(low, high))
        self.drawn[name] = value
        return value


# ----------------------------------------------------------------------------- geometry helpers

RGBA = tuple[float, float, float, float]


def _quat_axis_angle(axis: tuple[float, float, float], angle: float) -> tuple[float, float, float, float]:
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    s = math.sin(angle / 2)
    return (math.cos(angle / 2), float(a[0] * s), float(a[1] * s), float(a[2] * s))


def _quat_mul(q1: tuple[float, ...], q2: tuple[float, ...]) -> tuple[float, float, float, float]:
    w1, x1, y1, z1 = q1
    w2, x2, y2, z2 = q2
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def _quat_z_to(direction: Sequence[float]) -> tuple[float, float, float, float]:
    """The rotation taking the local z axis onto ``direction``."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    axis = np.array([-d[1], d[0], 0.0])  # z x d
    s = float(np.linalg.norm(axis))
    if s < 1e-9:
        return (1.0, 0.0, 0.0, 0.0) if d[2] > 0 else (0.0, 1.0, 0.0, 0.0)
    return _quat_axis_angle((float(axis[0] / s), float(axis[1] / s), 0.0), math.atan2(s, float(d[2])))


_Z_TO_X = _quat_axis_angle((0, 1, 0), math.pi / 2)


def _shade(rgba: tuple[float, ...], factor: float, offset: float = 0.0) -> RGBA:
    """An opaque colour ``factor`` times as bright as ``rgba`` (plus ``offset``), clipped to 1."""
    r, g, b = (min(1.0, c * factor + offset) for c in rgba[:3])
    return (r, g, b, 1.0)


_PALETTES: Mapping[str, tuple[tuple[float, float, float], ...]] = {
    "ceramic": ((0.92, 0.91, 0.88), (0.75, 0.2, 0.2), (0.2, 0.4, 0.75), (0.95, 0.8, 0.3), (0.3, 0.6, 0.4),
                (0.6, 0.35, 0.6), (0.95, 0.55, 0.2), (0.12, 0.12, 0.13), (0.15, 0.22, 0.4), (0.2, 0.55, 0.55),
                (0.93, 0.7, 0.72), (0.62, 0.7, 0.58), (0.55, 0.56, 0.58), (0.95, 0.9, 0.78), (0.55, 0.3, 0.2)),
    "metal": ((0.75, 0.76, 0.78), (0.6, 0.62, 0.65), (0.5, 0.5, 0.52), (0.82, 0.8, 0.75), (0.72, 0.45, 0.28),
              (0.78, 0.65, 0.35), (0.3, 0.31, 0.33), (0.88, 0.88, 0.9)),
    "wood": ((0.62, 0.42, 0.22), (0.72, 0.52, 0.3), (0.5, 0.32, 0.18), (0.8, 0.65, 0.45), (0.36, 0.23, 0.14),
             (0.85, 0.74, 0.52), (0.58, 0.3, 0.2)),
    "plastic": ((0.15, 0.15, 0.15), (0.85, 0.15, 0.15), (0.1, 0.5, 0.8), (0.95, 0.75, 0.1), (0.2, 0.7, 0.3),
                (0.9, 0.4, 0.6), (0.45, 0.25, 0.7), (0.95, 0.95, 0.95), (0.95, 0.45, 0.1), (0.1, 0.65, 0.65),
                (0.55, 0.8, 0.25), (0.3, 0.3, 0.7)),
    "dark": ((0.12, 0.12, 0.12), (0.2, 0.18, 0.16), (0.25, 0.1, 0.1), (0.1, 0.14, 0.2), (0.16, 0.2, 0.14)),
    "enamel": ((0.8, 0.15, 0.12), (0.15, 0.3, 0.6), (0.93, 0.9, 0.82), (0.2, 0.45, 0.3), (0.95, 0.6, 0.15),
               (0.1, 0.1, 0.1)),
    "flask": ((0.25, 0.42, 0.3), (0.12, 0.12, 0.12), (0.72, 0.74, 0.76), (0.7, 0.15, 0.15), (0.15, 0.3, 0.55),
              (0.9, 0.9, 0.88), (0.5, 0.55, 0.4)),
    "glass": ((0.22, 0.42, 0.25), (0.4, 0.25, 0.1), (0.82, 0.88, 0.86), (0.15, 0.3, 0.2)),
    "pet": ((0.78, 0.88, 0.95), (0.7, 0.85, 0.78), (0.85, 0.87, 0.9), (0.6, 0.75, 0.9)),
    "rubber": ((0.85, 0.15, 0.1), (0.95, 0.75, 0.1), (0.15, 0.35, 0.75), (0.12, 0.12, 0.12), (0.2, 0.6, 0.25)),
}


def _colour(rng: np.random.Generator, palette: str) -> RGBA:
    colours = _PALETTES[palette]
    base = np.asarray(colours[int(rng.integers(len(colours)))])
    rgb = np.clip(base + rng.uniform(-0.06, 0.06, 3), 0.02, 1.0)
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)


def _pattern(rng: np.random.Generator, kind: str, size: int = 64) -> MaterialSpec:
    """A grey procedural texture (it multiplies the geom's colour) as a cube texture that fits every primitive.

    ``"speckle"`` (stoneware), ``"dots"`` (a printed polka-dot decor or label; it reads the same on every face,
    so it suits curved surfaces), ``"bands"`` (printed stripes, for boxes), ``"grain"`` (wood), ``"brushed"`` (metal).
    """
    v, u = np.mgrid[0:size, 0:size] / size
    if kind == "speckle":
        lum = 1.0 - 0.06 * rng.random((size, size)) - 0.4 * (rng.random((size, size)) < 0.03)
    elif kind == "dots":
        cells = int(rng.integers(4, 9))
        du, dv = (u * cells) % 1 - 0.5, (v * cells) % 1 - 0.5
        lum = np.where(du ** 2 + dv ** 2 < rng.uniform(0.04, 0.12), float(rng.uniform(0.35, 0.7)), 1.0)
    elif kind == "bands":
        period = int(rng.integers(3, 7))
        dark = float(rng.uniform(0.45, 0.75))
        lum = np.where(np.floor(v * period * 2) % 2 == 0, 1.0, dark)
    elif kind == "grain":
        phase = rng.uniform(0, 2 * np.pi, size)[None, :] * 0.15
        lum = 0.86 + 0.1 * np.sin(2 * np.pi * (u * rng.uniform(6, 12) + 0.6 * np.sin(2 * np.pi * v)) + phase)
        lum -= 0.04 * rng.random((size, size))
    elif kind == "brushed":
        streaks = rng.random((1, size)).repeat(size, 0)
        lum = 0.9 + 0.1 * streaks - 0.03 * rng.random((size, size))
    else:
        raise InputError(describe("texture pattern", "speckle, dots, bands, grain or brushed", repr(kind)))
    px = (np.clip(lum, 0, 1) * 255).astype(np.uint8)[:, :, None].repeat(3, axis=2)
    shiny = kind == "brushed"
    gloss = 0.6 if shiny else 0.3
    return MaterialSpec(specular=gloss, shininess=gloss, texture=TextureSpec("cube", px))


def _maybe(rng: np.random.Generator, p: float, kind: str) -> MaterialSpec | None:
    return _pattern(rng, kind) if rng.random() < p else None


def _ring(radius: float, thickness: float, z0: float, z1: float, n: int, rgba: RGBA, name: str, shiny: bool = False,
          material: MaterialSpec | None = None, visible: bool = True) -> tuple[GeomSpec, ...]:
    """A thin cylindrical wall from ``n`` box segments (inner radius ``radius - thickness``)."""
    mid_r = radius - thickness / 2
    half_tangent = mid_r * math.tan(math.pi / n) * 1.04
    geoms = []
    for i in range(n):
        ang = 2 * math.pi * i / n
        geoms.append(GeomSpec("box", (thickness / 2, half_tangent, (z1 - z0) / 2),
                              (mid_r * math.cos(ang), mid_r * math.sin(ang), (z0 + z1) / 2),
                              _quat_axis_angle((0, 0, 1), ang), rgba, f"{name}_{i}", shiny=shiny, material=material,
                              visible=visible))
    return tuple(geoms)


def _capsule(p0: Sequence[float], p1: Sequence[float], radius: float, rgba: RGBA, name: str,
             material: MaterialSpec | None = None, shiny: bool = False) -> GeomSpec:
    """A capsule of ``radius`` whose segment runs from ``p0`` to ``p1`` (object frame, metres)."""
    a, b = np.asarray(p0, float), np.asarray(p1, float)
    half = max(float(np.linalg.norm(b - a)) / 2, 1e-3)
    c = (a + b) / 2
    return GeomSpec("capsule", (radius, half), (float(c[0]), float(c[1]), float(c[2])), _quat_z_to(b - a), rgba, name,
                    material=material, shiny=shiny)


def _polyline(points: Sequence[Sequence[float]], radius: float, rgba: RGBA, name: str,
              material: MaterialSpec | None = None) -> tuple[GeomSpec, ...]:
    return tuple(_capsule(points[i], points[i + 1], radius, rgba, f"{name}_{i}", material)
                 for i in range(len(points) - 1))


def _arc_handle(cx: float, z_mid: float, span_z: float, reach: float, radius: float, n: int, rgba: RGBA, name: str,
                side: float = 1.0, material: MaterialSpec | None = None) -> tuple[GeomSpec, ...]:
    """A C-shaped handle in the xz plane of ``n`` capsules, attached at x = cx, bulging ``reach`` towards ``side``."""
    pts = [(cx + side * reach * math.cos(t), 0.0, z_mid + span_z / 2 * math.sin(t))
           for t in (math.pi * i / n - math.pi / 2 for i in range(n + 1))]
    return _polyline(pts, radius, rgba, name, material)


def _loop_handle(cx: float, z: float, span_y: float, reach: float, radius: float, n: int, rgba: RGBA, name: str,
                 side: float = 1.0) -> tuple[GeomSpec, ...]:
    """A horizontal loop handle (in the plane z = ``z``) attached at x = cx, reaching ``reach`` towards ``side``."""
    pts = [(cx + side * reach * math.cos(t), span_y / 2 * math.sin(t), z)
           for t in (math.pi * i / n - math.pi / 2 for i in range(n + 1))]
    return _polyline(pts, radius, rgba, name)


def _lathe(profile: Sequence[tuple[float, float]], n: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A closed surface of revolution about z from (radius, z) profile points; the first and last lie on the axis.

    The profile runs outside-up then inside-down (or any closed loop with that orientation), so the faces' normals
    point out of the material.
    """
    verts: list[tuple[float, float, float]] = []
    rings: list[list[int]] = []
    for rho, z in profile:
        if rho < 1e-9:
            rings.append([len(verts)])
            verts.append((0.0, 0.0, z))
            continue
        rings.append(list(range(len(verts), len(verts) + n)))
        verts.extend((rho * math.cos(2 * math.pi * k / n), rho * math.sin(2 * math.pi * k / n), z) for k in range(n))
    faces: list[tuple[int, int, int]] = []
    for a, b in zip(rings[:-1], rings[1:], strict=True):
        for k in range(n):
            k1 = (k + 1) % n
            if len(a) == 1:
                faces.append((a[0], b[k1], b[k]))
            elif len(b) == 1:
                faces.append((a[k], a[k1], b[0]))
            else:
                faces.append((a[k], a[k1], b[k1]))
                faces.append((a[k], b[k1], b[k]))
    return np.asarray(verts, float), np.asarray(faces, np.int64)


def _prism(sides: int, radius: float, length: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A closed regular prism along z (circumradius ``radius``, centred at the origin), outward faces."""
    half = length / 2
    ring = [(radius * math.cos(2 * math.pi * k / sides + math.pi / sides),
             radius * math.sin(2 * math.pi * k / sides + math.pi / sides)) for k in range(sides)]
    verts = [(x, y, -half) for x, y in ring] + [(x, y, half) for x, y in ring] + [(0.0, 0.0, -half), (0.0, 0.0, half)]
    faces: list[tuple[int, int, int]] = []
    bottom, top = 2 * sides, 2 * sides + 1
    for k in range(sides):
        k1 = (k + 1) % sides
        faces += [(k, k1, sides + k1), (k, sides + k1, sides + k), (bottom, k1, k), (top, sides + k, sides + k1)]
    return np.asarray(verts, float), np.asarray(faces, np.int64)


def _revolved(profile: Sequence[tuple[float, float]], rgba: RGBA, name: str, steps: int,
              material: MaterialSpec | None = None, shiny: bool = False, n: int = 32) -> tuple[GeomSpec, ...]:
    """A solid of revolution about z: a smooth visual mesh and ``steps`` stacked collision cylinders (not rendered).

    ``profile`` lists the outline's (radius, z) points from the bottom up, without the points on the axis; the
    radius must be a function of z. The cylinders take the outline's mean radius over their band, so contacts
    happen within a few millimetres of the rendered surface.
    """
    radii = np.array([p[0] for p in profile], float)
    zs = np.array([p[1] for p in profile], float)
    z0, z1 = float(zs[0]), float(zs[-1])
    verts, faces = _lathe([(0.0, z0), *profile, (0.0, z1)], n)
    geoms = [GeomSpec("mesh", (), rgba=rgba, name=name, mesh_vertices=verts, mesh_faces=faces, collide=False,
                      shiny=shiny, material=material)]
    edges = np.linspace(z0, z1, steps + 1)
    for i in range(steps):
        band = np.linspace(edges[i], edges[i + 1], 5)
        radius = float(np.interp(band, zs, radii).mean())
        half, mid = (edges[i + 1] - edges[i]) / 2, (edges[i] + edges[i + 1]) / 2
        geoms.append(GeomSpec("cylinder", (radius, half), (0, 0, mid), rgba=rgba, name=f"{name}_collision_{i}",
                              visible=False))
    return tuple(geoms)


def _extrude(polygon: Sequence[tuple[float, float]], thickness: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A closed prism of ``thickness`` along z (centred on z = 0) over a convex counter-clockwise xy polygon."""
    n = len(polygon)
    verts = [(x, y, -thickness / 2) for x, y in polygon] + [(x, y, thickness / 2) for x, y in polygon]
    faces: list[tuple[int, int, int]] = []
    for i in range(1, n - 1):
        faces += [(0, i + 1, i), (n, n + i, n + i + 1)]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]
    return np.asarray(verts, float), np.asarray(faces, np.int64)


def _part(name: str, role: str, geoms: Sequence[GeomSpec], density_kg_m3: float) -> PartSpec:
    """A part whose colliding geoms weigh ``density_kg_m3`` (the effective density of what they model).

    Geoms that already state a density keep it (a part of several materials).
    """
    out = tuple(replace(g, density_kg_m3=float(density_kg_m3)) if g.collide and g.density_kg_m3 is None else g
                for g in geoms)
    return PartSpec(name, role, out)


def _object(family: str, parts: Sequence[PartSpec]) -> ObjectSpec:
    """The object of ``parts``; its mass is what the geoms' volumes and densities give (``ObjectSpec.geom_masses``)."""
    mass = 0.0
    for p in parts:
        for g in p.geoms:
            if g.mass_kg is not None:
                mass += float(g.mass_kg)
            elif g.density_kg_m3 is not None or g.collide:
                rho = _REFERENCE_DENSITY if g.density_kg_m3 is None else float(g.density_kg_m3)
                mass += g.volume() * rho * p.density_scale
    return ObjectSpec(family, family, tuple(parts), mass_kg=float(mass))


def _shell_density(radius: float, height: float, sheet: float, rho: float, walls: int = 1, ends: float = 1.0) -> float:
    """Effective density of a hollow cylinder modelled as a solid: its sheet's mass over the solid volume.

    ``walls`` counts the wall layers (2 for a double-wall vacuum vessel), ``ends`` the end disks.
    """
    area = walls * 2 * math.pi * radius * height + ends * walls * math.pi * radius ** 2
    return area * sheet * rho / (math.pi * radius ** 2 * height)


def _pick(rng: np.random.Generator, options: Sequence[str]) -> str:
    return str(options[int(rng.integers(len(options)))])


def _is_steel(rgba: RGBA) -> bool:
    """A grey, bright colour: reads as polished steel (specular: the depth model drops depth on it)."""
    return rgba[0] > 0.55 and max(rgba[:3]) - min(rgba[:3]) < 0.1


# ----------------------------------------------------------------------------- generators
# Each takes a _Sizes (the seeded generator, the variant and its ranges) and returns the object without its
# variant and dimensions, which generate_object adds.

def _box(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    hx, hy, hz = s("length_m") / 2, s("width_m") / 2, s("height_m") / 2
    colour = _colour(rng, _pick(rng, ("plastic", "ceramic")))
    body = GeomSpec("box", (hx, hy, hz), (0, 0, hz), rgba=colour, name="body", material=_maybe(rng, 0.4, "bands"))
    return _object("box", (_part("body", "grasp", (body,), s("density_kg_m3")),))


def _cup_like(s: _Sizes, family: str) -> ObjectSpec:
    rng = s.rng
    h, r, wall = s("height_m"), s("diameter_m") / 2, s("wall_m")
    glass = s.variant == "no_handle" and rng.random() < 0.5
    colour = _colour(rng, "glass" if glass else "ceramic")
    rho = _RHO["glass"] if glass else _RHO["ceramic"] if family == "mug" else _RHO["porcelain"]
    mat = None if glass else _maybe(rng, 0.45, _pick(rng, ("speckle", "dots")))
    rim_h = min(0.008, 0.12 * h)
    n = 16 if r < 0.045 else 20
    body_geoms = _ring(r, wall, 0.0, h - rim_h, n, colour, "wall", shiny=glass, material=mat) + (
        GeomSpec("cylinder", (r - wall * 0.5, 0.004), (0, 0, 0.004), rgba=_shade(colour, 0.8), name="bottom"),)
    rim = _ring(r, wall, h - rim_h, h, n, _shade(colour, 1.1, 0.05), "rim", shiny=glass)
    parts = [_part("body", "grasp", body_geoms, rho)]
    if s.variant != "no_handle":
        hr = s("handle_thickness_m") / 2
        z_mid = 0.5 * h
        span = min(h * s("handle_span_fraction"), 2 * (h - rim_h - hr - z_mid))
        reach = s("handle_reach_m")
        if s.variant == "square_handle":
            x0 = r - wall / 2
            top, bottom = z_mid + span / 2, z_mid - span / 2
            handle = _polyline([(x0, 0, top), (x0 + reach, 0, top), (x0 + reach, 0, bottom), (x0, 0, bottom)], hr,
                               colour, "handle", mat)
        else:
            handle = _arc_handle(r - 0.002, z_mid, span, reach, hr, 6, colour, "handle", material=mat)
        parts.append(_part("handle", "grasp", handle, rho))
    parts.append(_part("opening", "functional", rim, rho))
    return _object(family, parts)


def _mug(s: _Sizes) -> ObjectSpec:
    return _cup_like(s, "mug")


def _cup(s: _Sizes) -> ObjectSpec:
    return _cup_like(s, "cup")


def _travel_mug(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    h, lid_h, sheet, r = s("height_m"), s("lid_height_m"), s("shell_m"), s("diameter_m") / 2
    metal = rng.random() < 0.6
    body_c = _colour(rng, "metal" if metal else _pick(rng, ("plastic", "flask")))
    shiny = metal and _is_steel(body_c) and rng.random() < 0.7
    mat = _maybe(rng, 0.35, "brushed" if metal else "dots")
    body_h = h - lid_h
    if s.variant == "wide_tumbler":  # stacked frusta from the base radius up to the top radius
        base_r = r * s("base_fraction")
        geoms = _revolved([(base_r, 0.0), (r, body_h)], body_c, "body", 4, mat, shiny)
        mean_r = (base_r + r) / 2
    else:
        geoms = (GeomSpec("cylinder", (r, body_h / 2), (0, 0, body_h / 2), rgba=body_c, name="body", shiny=shiny,
                          material=mat),)
        mean_r = r
    # double wall: steel sheet, or polypropylene about four times as thick
    rho_body = (_shell_density(mean_r, body_h, sheet, _RHO["steel"], walls=2) if metal
                else _shell_density(mean_r, body_h, 4 * sheet, _RHO["pp"], walls=2))
    lid_c = _colour(rng, "dark") if rng.random() < 0.5 else _colour(rng, "plastic")
    lid = GeomSpec("cylinder", (r * 1.03, lid_h / 2), (0, 0, h - lid_h / 2), rgba=lid_c, name="lid")
    hole = GeomSpec("cylinder", (r * rng.uniform(0.22, 0.3), 0.003), (r * 0.55, 0, h + 0.003),
                    rgba=(0.05, 0.05, 0.05, 1.0), name="opening")
    return _object("travel_mug", (
        _part("body", "grasp", geoms, rho_body),
        _part("lid", "functional", (lid,), _shell_density(r, lid_h, 0.002, _RHO["pp"], ends=2)),
        _part("opening", "functional", (hole,), _RHO["pp"])))


def _thermos(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    h, r, cap_h, sheet = s("height_m"), s("diameter_m") / 2, s("cap_height_m"), s("shell_m")
    colour = _colour(rng, "flask")
    shiny = _is_steel(colour)
    mat = _maybe(rng, 0.5, "speckle" if not shiny else "brushed")  # hammertone or brushed finish
    body_h = h - cap_h
    shoulder_h = min(0.02, 0.08 * body_h)
    body = (GeomSpec("cylinder", (r, (body_h - shoulder_h) / 2), (0, 0, (body_h - shoulder_h) / 2), rgba=colour,
                     name="body", shiny=shiny, material=mat),
            GeomSpec("cylinder", (r * 0.9, shoulder_h / 2), (0, 0, body_h - shoulder_h / 2), rgba=_shade(colour, 0.9),
                     name="shoulder", shiny=shiny))
    cap_c = colour if rng.random() < 0.6 else _colour(rng, "dark")
    cap = GeomSpec("cylinder", (r * 0.92, cap_h / 2), (0, 0, body_h + cap_h / 2), rgba=cap_c, name="cap", material=mat)
    button = GeomSpec("cylinder", (r * 0.3, 0.003), (0, 0, h + 0.003), rgba=_colour(rng, "dark"), name="stopper")
    return _object("thermos", (
        _part("body", "grasp", body, _shell_density(r, body_h, sheet, _RHO["steel"], walls=2)),
        _part("lid", "functional", (cap,), _shell_density(r * 0.92, cap_h, 1.2 * sheet, _RHO["steel"], ends=1)),
        _part("opening", "functional", (button,), _RHO["pp"])))


def _bottle(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    h, r = s("height_m"), s("diameter_m") / 2
    neck_r, neck_len, cap_h = s("neck_diameter_m") / 2, s("neck_length_m"), s("cap_height_m")
    sheet, fill = s("shell_m"), s("fill_fraction")
    below = h - cap_h - neck_len
    shoulder_h = below * s("shoulder_fraction")
    body_h = below - shoulder_h
    glass = s.variant in ("beer_glass", "wine_glass")
    colour = _colour(rng, "glass" if glass else "pet")
    rho_wall = _RHO["glass"] if glass else _RHO["pet"]
    label_h = body_h * rng.uniform(0.35, 0.6)
    label = GeomSpec("cylinder", (r * 1.004, label_h / 2), (0, 0, body_h * rng.uniform(0.4, 0.55)),
                     rgba=_colour(rng, _pick(rng, ("plastic", "ceramic"))), name="label", collide=False,
                     material=_maybe(rng, 0.5, "dots"))
    body = (GeomSpec("cylinder", (r, body_h / 2), (0, 0, body_h / 2), rgba=colour, name="body", shiny=True), label)
    shoulder = [(neck_r + (r - neck_r) * math.cos(t), body_h + shoulder_h * math.sin(t))
                for t in np.linspace(0, math.pi / 2, 8)]
    neck = _revolved([*shoulder, (neck_r, below + neck_len)], colour, "neck", 6, shiny=True)
    cap_scale = {"water_pet": 1.08, "large_pet": 1.08, "beer_glass": 1.04, "wine_glass": 1.03}[s.variant]
    cap_c = _colour(rng, "metal" if s.variant == "beer_glass" else _pick(rng, ("plastic", "dark")))
    cap = GeomSpec("cylinder", (neck_r * cap_scale, cap_h / 2), (0, 0, h - cap_h / 2), rgba=cap_c, name="cap")
    # shell (a glass bottle's base is about three times its wall) plus the drink, most of it in the body
    capacity = (math.pi * (r - sheet) ** 2 * body_h + 0.55 * math.pi * r ** 2 * shoulder_h
                + math.pi * neck_r ** 2 * neck_len)
    drink = fill * capacity * _RHO["water"]
    body_vol = math.pi * r ** 2 * body_h
    body_drink = min(drink, math.pi * (r - sheet) ** 2 * body_h * _RHO["water"])
    body_shell = _shell_density(r, body_h, sheet, rho_wall, ends=3.0 if glass else 1.5) * body_vol
    body_rho = (body_shell + body_drink) / body_vol
    neck_vol = sum(g.volume() for g in neck if g.collide)
    neck_shell = 2 * math.pi * (r + neck_r) / 2 * (shoulder_h + neck_len) * sheet * rho_wall
    neck_rho = (neck_shell + drink - body_drink) / neck_vol
    return _object("bottle", (
        _part("body", "grasp", body, body_rho), _part("neck", "neutral", neck, neck_rho),
        _part("cap", "functional", (cap,), _shell_density(neck_r, cap_h, 0.0015, _RHO["pp"], ends=1))))


def _kettle(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    r, h, sheet = s("diameter_m") / 2, s("height_m"), s("shell_m")
    v = s.variant
    palette = _pick(rng, ("metal", "metal", "enamel", "plastic")) if v == "jug" else _pick(rng, ("metal", "enamel",
                                                                                                    "ceramic"))
    c = _colour(rng, palette)
    shiny = palette == "metal" and _is_steel(c)
    mat = _maybe(rng, 0.3, "brushed" if palette == "metal" else "speckle")
    rho_wall = _RHO["pp"] if palette == "plastic" else _RHO["steel"]
    wall = sheet * (2.5 if palette == "plastic" else 1.0)
    lid_r = (0.6 if v == "jug" else 0.55) * r
    if v == "jug":  # a slightly tapered jug
        outline = [(r, 0.0), (0.96 * r, 0.6 * h), (0.92 * r, 0.92 * h), (0.88 * r, h)]
        split_z = 0.92 * h
    else:  # a straight wall, then a dome up to the lid
        split_z = (0.62 if v == "bail_handle" else 0.75) * h
        dome = [(lid_r + 0.006 + (r - lid_r - 0.006) * math.cos(t), split_z + (h - split_z) * math.sin(t))
                for t in np.linspace(0, math.pi / 2, 8)]
        outline = [(0.96 * r, 0.0), (r, 0.012), *dome[:-1], (lid_r + 0.006, h)]
    body = _revolved(outline, c, "body", 6, mat, shiny)
    rho_body = _shell_density(r, h, wall, rho_wall, ends=2)
    if v == "jug":  # the heating plate in the base of an electric kettle, about 0.3 kg
        rho_body += 0.3 / (math.pi * r ** 2 * h)
    lid_c = _colour(rng, "dark") if rng.random() < 0.7 else c
    lid = (GeomSpec("cylinder", (lid_r, 0.006), (0, 0, h + 0.006), rgba=lid_c, name="lid"),
           GeomSpec("sphere", (0.011,), (0, 0, h + 0.018), rgba=lid_c, name="lid_knob"))
    spout_len, ang = s("spout_length_m"), math.radians(s("spout_angle_deg"))
    spout_r = 0.014 if v == "jug" else 0.011
    z0 = 0.82 * h if v == "jug" else 0.35 * h
    x0 = -(0.9 if v == "jug" else 0.85) * r
    spout = _capsule((x0, 0, z0), (x0 - math.sin(ang) * spout_len, 0, z0 + math.cos(ang) * spout_len), spout_r, c,
                     "spout", shiny=shiny)
    hr = s("handle_thickness_m") / 2
    handle_c = _colour(rng, "dark") if rng.random() < 0.7 else c
    handle: tuple[GeomSpec, ...]
    if v == "bail_handle":  # two posts standing on the dome outside the lid, a grip bar over the lid
        a, top = 0.7 * r, h + s("bail_height_m")
        cos_t = (a - lid_r - 0.006) / (r - lid_r - 0.006)
        foot = split_z + (h - split_z) * math.sqrt(max(0.0, 1 - cos_t ** 2)) - 0.004
        handle = (_capsule((-a, 0, foot), (-a, 0, top), hr * 0.6, handle_c, "post_0"),
                  _capsule((a, 0, foot), (a, 0, top), hr * 0.6, handle_c, "post_1"),
                  _capsule((-a, 0, top), (a, 0, top), hr, handle_c, "grip"))
    elif v == "jug":
        handle = _arc_handle(r * 0.93, 0.52 * h, 0.76 * h, s("handle_reach_m"), hr, 8, handle_c, "handle")
    else:  # from the base of the dome down the straight wall
        top, bottom = split_z, 0.2 * h
        handle = _arc_handle(r * 0.92, (top + bottom) / 2, top - bottom, s("handle_reach_m"), hr, 6, handle_c, "handle")
    return _object("kettle", (
        _part("body", "neutral", body, rho_body),
        _part("lid", "functional", lid, _RHO["steel"] * sheet / 0.012 + 300.0),
        _part("spout", "functional", (spout,), rho_wall * 2 * wall / spout_r),
        _part("handle", "grasp", handle, _RHO["phenolic"])))


def _hammer(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    length, hr, head_h, head_len = s("length_m"), s("handle_diameter_m") / 2, s("head_face_m") / 2, s("head_length_m")
    claw = s.variant == "claw"
    x_head = length / 2
    wood = rng.random() < 0.6
    handle_c = _colour(rng, "wood" if wood else "rubber")
    z_handle = max(head_h, hr)
    handle = _part("handle", "grasp", (
        GeomSpec("capsule", (hr, length / 2 - hr), (-0.01, 0, z_handle), _Z_TO_X, handle_c, "handle",
                 material=_pattern(rng, "grain") if wood else None),),
        _RHO["wood"] if wood else 0.5 * (_RHO["fibreglass"] + _RHO["rubber"]))
    head_c = _colour(rng, _pick(rng, ("metal", "metal", "dark")))
    shiny = _is_steel(head_c)
    head_geoms = [GeomSpec("box", (head_h, head_len / 2 * (0.55 if claw else 1.0), head_h),
                           (x_head, head_len / 2 * (0.45 if claw else 0.0), head_h), rgba=head_c, name="head",
                           shiny=shiny)]
    if claw:
        for k, sign in enumerate((-1, 1)):
            q = _quat_axis_angle((0, 0, 1), sign * 0.25)
            head_geoms.append(GeomSpec("box", (head_h * 0.35, head_len * 0.25, head_h * 0.9),
                                       (x_head + sign * head_h * 0.55, -head_len * 0.28, head_h), q, head_c,
                                       f"claw_{k}", shiny=shiny))
    # a forged head is not a full block (tapered cheeks, chamfered face, the eye): about 65 % of its box's steel,
    # which puts 90-135 mm heads at the catalogues' 10-22 oz
    head = _part("head", "functional", head_geoms, 0.65 * _RHO["steel"])
    return _object("hammer", (handle, head))


def _flat_handle(rng: np.random.Generator, length: float, half_w: float, half_h: float, x: float,
                 steel: RGBA | None, palettes: Sequence[str] = ("wood", "plastic")) -> PartSpec:
    """A box handle lying on the table: stamped steel of colour ``steel``, or (None) wood/plastic from ``palettes``."""
    if steel is not None:
        colour, rho, mat = steel, _RHO["steel"], None
    else:
        palette = _pick(rng, palettes)
        colour = _colour(rng, palette)
        # a thick steel handle is hollow (two pressed shells): about a third of solid steel
        rho = {"wood": _RHO["wood"], "plastic": _RHO["pp"], "dark": _RHO["abs"]}.get(palette, 0.3 * _RHO["steel"])
        mat = _pattern(rng, "grain") if palette == "wood" else None
    geom = GeomSpec("box", (length / 2, half_w, half_h), (x, 0, half_h), rgba=colour, name="handle",
                    shiny=steel is not None and _is_steel(colour), material=mat)
    return _part("handle", "grasp", (geom,), rho)


def _knife(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    hl, bl = s("handle_length_m"), s("blade_length_m")
    hw, hh = s("handle_width_m") / 2, s("handle_thickness_m") / 2
    bw, bt = s("blade_width_m"), s("blade_thickness_m")
    metal = _colour(rng, "metal")
    handle = _flat_handle(rng, hl, hw, hh, -bl / 2, metal if s.variant in ("thin_handle", "thin_2mm") else None,
                          ("wood", "plastic", "dark"))
    # the blade: a rectangle, then a point on the spine side (a convex extruded triangle)
    x0, yc, tip = hl / 2 - 0.002 - bl / 2, hw - bw / 2, min(0.3 * bl, 2.5 * bw)
    body = GeomSpec("box", ((bl - tip) / 2, bw / 2, bt / 2), (x0 + (bl - tip) / 2, yc, bt / 2), rgba=metal,
                    name="blade", shiny=True)
    verts, faces = _extrude([(0.0, -bw / 2), (tip, 0.3 * bw), (0.0, bw / 2)], bt)
    point = GeomSpec("mesh", (), (x0 + bl - tip, yc, bt / 2), rgba=metal, name="blade_tip", mesh_vertices=verts,
                     mesh_faces=faces, shiny=True)
    return _object("knife", (handle, _part("blade", "functional", (body, point), _RHO["steel"])))


def _fork(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    hl, hw, hh = s("handle_length_m"), s("handle_width_m") / 2, s("handle_thickness_m") / 2
    tl, head_w, mt = s("tine_length_m"), s("head_width_m"), s("metal_thickness_m")
    metal = _colour(rng, "metal")
    handle = _flat_handle(rng, hl, hw, hh, -hl / 2, None if s.variant == "thick_handle" else metal)
    n = int(rng.integers(3, 5))
    tines = [GeomSpec("box", (0.01, head_w / 2, mt / 2), (0.01, 0, mt / 2), rgba=metal, name="neck", shiny=True)]
    for i in range(n):
        y = (i - (n - 1) / 2) * head_w / n
        tines.append(GeomSpec("box", (tl / 2, head_w / n * 0.28, mt / 2), (0.02 + tl / 2, y, mt / 2), rgba=metal,
                              name=f"tine_{i}", shiny=True))
    return _object("fork", (handle, _part("tines", "functional", tines, _RHO["steel"])))


def _spoon(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    hl, hw, hh = s("handle_length_m"), s("handle_width_m") / 2, s("handle_thickness_m") / 2
    metal = _colour(rng, "metal")
    handle = _flat_handle(rng, hl, hw, hh, -hl / 2, None if s.variant == "thick_handle" else metal,
                          ("wood", "plastic", "metal"))
    bl, bw, depth = s("bowl_length_m") / 2, s("bowl_width_m") / 2, s("bowl_depth_m") / 2
    bowl = GeomSpec("ellipsoid", (bl, bw, depth), (bl * 0.9, 0, depth), rgba=metal, name="bowl", shiny=True)
    # a spoon's bowl is a 1.5-2 mm steel shell, not a solid ellipsoid: about a fifth of the solid's steel
    return _object("spoon", (handle, _part("bowl", "functional", (bowl,), 0.2 * _RHO["steel"])))


def _comb(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    length, grip_frac, spine_w, tooth_l = s("length_m"), s("grip_fraction"), s("spine_width_m"), s("tooth_length_m")
    half_h, pitch = s("thickness_m") / 2, s("tooth_pitch_m")
    wood = rng.random() < 0.2
    c = _colour(rng, "wood" if wood else _pick(rng, ("plastic", "dark")))
    rho = _RHO["wood"] if wood else _RHO["abs"]
    grip_len = length * grip_frac
    teeth_len = length - grip_len
    grip = GeomSpec("box", (grip_len / 2, spine_w / 2 + 0.3 * tooth_l, half_h),
                    (-length / 2 + grip_len / 2, -0.3 * tooth_l, half_h), rgba=c, name="grip")
    n = max(int(teeth_len / pitch), 2)
    teeth = [GeomSpec("box", (teeth_len / 2, spine_w / 2, half_h * 0.8), (length / 2 - teeth_len / 2, 0, half_h * 0.8),
                      rgba=c, name="spine")]
    for i in range(n):
        x = length / 2 - teeth_len + (i + 0.5) * teeth_len / n
        teeth.append(GeomSpec("box", (pitch * 0.22, tooth_l / 2, half_h * 0.6),
                              (x, -spine_w / 2 - tooth_l / 2, half_h * 0.6), rgba=c, name=f"tooth_{i}"))
    return _object("comb", (_part("grip", "grasp", (grip,), rho), _part("teeth", "functional", teeth, rho)))


def _brush(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    hl, hw, hh = s("handle_length_m"), s("handle_width_m") / 2, s("handle_thickness_m") / 2
    handle = _flat_handle(rng, hl, hw, hh, -hl / 2, None)
    bw, bl = s("bristle_width_m") / 2, s("bristle_length_m")
    bristle_c = _shade(_colour(rng, _pick(rng, ("wood", "wood", "dark", "plastic"))), 1.25)
    ferrule = GeomSpec("box", (0.008, bw * 1.02, hh * 1.1), (0.008, 0, hh * 1.1), rgba=_colour(rng, "metal"),
                       name="ferrule", shiny=True)
    bristles = GeomSpec("box", (bl / 2, bw * 0.95, hh * 0.9), (0.016 + bl / 2, 0, hh * 0.9), rgba=bristle_c,
                        name="bristles", material=_pattern(rng, "grain"))
    # the ferrule is thin steel around the bristles' glued root; bristles pack at about a third of their fibre
    ferrule = replace(ferrule, density_kg_m3=0.2 * _RHO["steel"])
    return _object("brush", (handle, _part("bristles", "functional", (ferrule, bristles), 0.35 * _RHO["nylon"])))


def _long_handle(x0: float, z0: float, length: float, width: float, thickness: float, angle: float, rgba: RGBA,
                 material: MaterialSpec | None = None) -> GeomSpec:
    """A straight box handle from (x0, 0, z0) along +x, rising by ``angle`` (rad)."""
    centre = (x0 + length / 2 * math.cos(angle), 0.0, z0 + length / 2 * math.sin(angle))
    return GeomSpec("box", (length / 2, width / 2, thickness / 2), centre, _quat_axis_angle((0, 1, 0), -angle), rgba,
                    "handle", material=material)


def _cookware_handles(s: _Sizes, r: float, z: float, rgba: RGBA) -> tuple[tuple[GeomSpec, ...], float]:
    """A pot's or pan's handle part geoms (one long handle at +x, or two side loops at +-x) and their density."""
    rng = s.rng
    if s.variant == "side_handles":
        reach, hr = s("lug_reach_m"), s("lug_thickness_m") / 2
        span = float(np.clip(0.5 * r, 0.045, 0.085))
        loops = (_loop_handle(r - 0.003, z, span, reach, hr, 6, rgba, "lug_0", 1.0)
                 + _loop_handle(-(r - 0.003), z, span, reach, hr, 6, rgba, "lug_1", -1.0))
        return loops, _RHO["steel"] * 0.6  # cast or folded steel loops
    wood = rng.random() < 0.3
    colour = _colour(rng, "wood") if wood else rgba
    geom = _long_handle(r - 0.003, z, s("handle_length_m"), s("handle_width_m"), s("handle_thickness_m"),
                        math.radians(s("handle_angle_deg")), colour, _pattern(rng, "grain") if wood else None)
    return (geom,), _RHO["wood"] if wood else _RHO["phenolic"]


def _pot(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    r, h, sheet, base = s("diameter_m") / 2, s("height_m"), s("sheet_m"), s("base_m")
    palette = _pick(rng, ("metal", "metal", "enamel"))
    c = _colour(rng, palette)
    shiny = palette == "metal" and _is_steel(c)
    mat = _maybe(rng, 0.4, "brushed" if palette == "metal" else "speckle")
    wall, rim_h, n = 0.004, 0.012, 28  # the simulated wall is 4 mm thick; its density carries the real sheet
    rho_wall = _RHO["steel"] * sheet / wall
    bottom_t = max(base, 0.004)
    body = _ring(r, wall, bottom_t, h - rim_h, n, c, "wall", shiny=shiny, material=mat) + (
        GeomSpec("cylinder", (r - wall / 2, bottom_t / 2), (0, 0, bottom_t / 2), rgba=_shade(c, 0.7), name="bottom",
                 density_kg_m3=(2 * sheet * _RHO["steel"] + base * _RHO["aluminium"]) / bottom_t),)
    rim = _ring(r, wall, h - rim_h, h, n, _shade(c, 1.1, 0.04), "rim", shiny=shiny)
    handle_c = _colour(rng, "dark") if rng.random() < 0.5 else c
    handles, rho_handle = _cookware_handles(s, r, h - 0.02, handle_c)
    return _object("pot", (_part("body", "neutral", body, rho_wall), _part("handle", "grasp", handles, rho_handle),
                           _part("opening", "functional", rim, rho_wall)))


def _pan(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    r, depth, floor = s("diameter_m") / 2, s("depth_m"), s("floor_m")
    palette = _pick(rng, ("dark", "dark", "metal", "enamel"))
    c = _colour(rng, palette)
    shiny = palette == "metal" and _is_steel(c)
    wall, n = 0.004, 32
    floor_t = max(floor, 0.004)
    rho_al = _RHO["aluminium"]
    body = _ring(r, wall, floor_t, depth, n, c, "wall", shiny=shiny)
    coating = _colour(rng, "dark") if palette != "metal" else _shade(c, 0.9)
    surface = GeomSpec("cylinder", (r - wall / 2, floor_t / 2), (0, 0, floor_t / 2), rgba=coating, name="surface",
                       material=_maybe(rng, 0.5, "speckle"), shiny=shiny)
    handle_c = _colour(rng, _pick(rng, ("dark", "dark", "metal")))
    handles, rho_handle = _cookware_handles(s, r, depth - 0.012, handle_c)
    return _object("pan", (_part("body", "neutral", body, rho_al * 0.8 * floor / wall),
                           _part("surface", "functional", (surface,), rho_al * floor / floor_t),
                           _part("handle", "grasp", handles, rho_handle)))


def _spatula(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    hl, hw, ht = s("handle_length_m"), s("handle_width_m"), s("handle_thickness_m")
    nl, bl, bw, bt = s("neck_length_m"), s("blade_length_m"), s("blade_width_m"), s("blade_thickness_m")
    x0 = -(hl + nl + bl) / 2
    handle = _flat_handle(rng, hl, hw / 2, ht / 2, x0 + hl / 2, None, ("wood", "plastic", "dark"))
    steel = rng.random() < 0.35
    bc = _colour(rng, "metal") if steel else _colour(rng, _pick(rng, ("dark", "plastic")))
    rho = _RHO["steel"] * min(1.0, 0.0015 / bt) if steel else _RHO["nylon"]  # steel turners are 1-1.5 mm sheet
    nt, nw = max(1.5 * bt, 0.003), min(0.6 * hw, 0.014)
    geoms = [GeomSpec("box", (nl / 2 + 0.004, nw / 2, nt / 2), (x0 + hl + nl / 2, 0, nt / 2), rgba=bc, name="neck",
                      shiny=steel)]
    xb = x0 + hl + nl
    if s.variant == "slotted":
        k, slot = int(rng.integers(4, 7)), 0.004
        strip = (bw - (k - 1) * slot) / k
        front, back = 0.18 * bl, 0.012
        geoms.append(GeomSpec("box", (back / 2, bw / 2, bt / 2), (xb + back / 2, 0, bt / 2), rgba=bc, name="back",
                              shiny=steel))
        geoms.append(GeomSpec("box", (front / 2, bw / 2, bt / 2), (xb + bl - front / 2, 0, bt / 2), rgba=bc,
                              name="front", shiny=steel))
        slot_len = bl - front - back
        for i in range(k):
            y = -bw / 2 + strip / 2 + i * (strip + slot)
            geoms.append(GeomSpec("box", (slot_len / 2 + 0.001, strip / 2, bt / 2),
                                  (xb + back + slot_len / 2, y, bt / 2), rgba=bc, name=f"strip_{i}", shiny=steel))
    else:
        geoms.append(GeomSpec("box", (bl / 2, bw / 2, bt / 2), (xb + bl / 2, 0, bt / 2), rgba=bc, name="blade",
                              shiny=steel))
    return _object("spatula", (handle, _part("blade", "functional", geoms, rho)))


def _ellipsoid_cap_area(a: float, c: float) -> float:
    """Surface of half an ellipsoid of revolution (semi-axes a, a, c), Knud Thomsen's approximation."""
    p = 1.6075
    return 2 * math.pi * ((2 * (a * c) ** p + a ** (2 * p)) / 3) ** (1 / p)


def _ladle(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    length, rb, d, ht = s("handle_length_m"), s("bowl_diameter_m") / 2, s("bowl_depth_m"), s("handle_thickness_m")
    x_b = length / 2  # bowl centre; the whole ladle spans about [-(L + D)/2, (L + D)/2]
    metal = _colour(rng, "metal")
    t = 0.0015
    outer = [(rb * math.sin(th), d * (1 - math.cos(th))) for th in np.linspace(0, math.pi / 2, 9)]
    inner = [((rb - t) * math.sin(th), t + (d - t) * (1 - math.cos(th))) for th in np.linspace(math.pi / 2, 0, 9)]
    verts, faces = _lathe(outer + inner, 24)
    shell = GeomSpec("mesh", (), (x_b, 0, 0), rgba=metal, name="bowl", mesh_vertices=verts, mesh_faces=faces,
                     collide=False, shiny=True)
    # collision: a floor disk and a ring wall stand in for the shell (not rendered); they weigh the shell's steel
    wall = _ring(rb, 0.004, 0.3 * d, d, 12, metal, "bowl_wall", visible=False)
    collide = (GeomSpec("cylinder", (0.6 * rb, 0.15 * d), (x_b, 0, 0.15 * d), rgba=metal, name="bowl_floor",
                        visible=False),) + tuple(replace(g, pos=(g.pos[0] + x_b, g.pos[1], g.pos[2])) for g in wall)
    bowl_mass = _ellipsoid_cap_area(rb, d) * 0.0012 * _RHO["steel"]
    bowl = _part("bowl", "functional", (shell,) + collide, bowl_mass / sum(g.volume() for g in collide))
    rim, end = (x_b - rb * 0.97, 0.0, d), (-length / 2 - rb + ht / 2, 0.0, ht / 2)
    if s.variant == "flat_handle":
        width = s("handle_width_m")
        dx, dz = rim[0] - end[0], rim[2] - end[2]
        ang, run = math.atan2(dz, dx), math.hypot(dx, dz)
        geom = _long_handle(end[0], end[2], run, width, ht, ang, metal)
        handle = _part("handle", "grasp", (replace(geom, shiny=True),), _RHO["steel"])
    else:
        plastic = rng.random() < 0.4
        colour = _colour(rng, _pick(rng, ("dark", "plastic"))) if plastic else metal
        handle = _part("handle", "grasp", (_capsule(end, rim, ht / 2, colour, "handle", shiny=not plastic),),
                       _RHO["nylon"] if plastic else 0.35 * _RHO["steel"])  # a steel handle is a tube or a channel
    return _object("ladle", (handle, bowl))


def _screwdriver(s: _Sizes) -> ObjectSpec:
    rng = s.rng
    hl, radius, sl, sd, tl = (s("handle_length_m"), s("handle_diameter_m") / 2, s("shaft_length_m"),
                              s("shaft_diameter_m"), s("tip_length_m"))
    x0 = -(hl + sl) / 2
    colour = _colour(rng, _pick(rng, ("rubber", "plastic", "dark")))
    mat = _maybe(rng, 0.3, "speckle")
    hex_handle = s.variant != "precision" and rng.random() < 0.6
    if hex_handle:  # lies on a flat face: its axis at the apothem's height
        verts, faces = _prism(6, radius, hl)
        z = radius * math.cos(math.pi / 6)
        grip = GeomSpec("mesh", (), (x0 + hl / 2, 0, z), _Z_TO_X, colour, "handle", mesh_vertices=verts,
                        mesh_faces=faces, material=mat)
    else:
        z = radius
        grip = GeomSpec("cylinder", (radius, hl / 2), (x0 + hl / 2, 0, z), _Z_TO_X, colour, "handle", material=mat)
    steel = _colour(rng, "metal")
    shaft = GeomSpec("cylinder", (sd / 2, (sl - tl) / 2 + 0.003), (x0 + hl + (sl - tl) / 2, 0, z), _Z_TO_X, steel,
                     "shaft", shiny=True)
    tip_x = x0 + hl + sl - tl / 2
    if rng.random() < 0.5:  # slotted: a flattened blade
        tip: tuple[GeomSpec, ...] = (GeomSpec("box", (tl / 2, sd * 0.55, sd * 0.18), (tip_x, 0, z), rgba=steel,
                                              name="tip", shiny=True),)
    else:  # cross: two thin crossed blades
        tip = (GeomSpec("box", (tl / 2, sd * 0.45, sd * 0.15), (tip_x, 0, z), rgba=steel, name="tip_0", shiny=True),
               GeomSpec("box", (tl / 2, sd * 0.15, sd * 0.45), (tip_x, 0, z), rgba=steel, name="tip_1", shiny=True))
    return _object("screwdriver", (_part("handle", "grasp", (grip,), _RHO["abs"]),
                                   _part("shaft", "neutral", (shaft,), _RHO["steel"]),
                                   _part("tip", "functional", tip, _RHO["steel"])))


_GENERATORS: Mapping[str, Callable[[_Sizes], ObjectSpec]] = {
    "box": _box, "mug": _mug, "cup": _cup, "travel_mug": _travel_mug, "kettle": _kettle, "hammer": _hammer,
    "knife": _knife, "fork": _fork, "spoon": _spoon, "comb": _comb, "brush": _brush,
    "thermos": _thermos, "bottle": _bottle, "pot": _pot, "pan": _pan, "spatula": _spatula, "ladle": _ladle,
    "screwdriver": _screwdriver,
}


# ----------------------------------------------------------------------------- public API

def object_families() -> tuple[str, ...]:
    """Names of the built-in generator families."""
    return tuple(_GENERATORS)


def _check_family(family: str) -> None:
    if family not in _GENERATORS:
        raise InputError(describe("family", f"one of {sorted(_GENERATORS)}", repr(family)))


def _check_split(split: str | None) -> None:
    if split is not None and split not in SPLITS:
        raise InputError(describe("split", f"one of {SPLITS} or None", repr(split)))


def family_variants(family: str, split: str | None = None) -> tuple[str, ...]:
    """The variant names of ``family``, in a fixed order; only those of ``split`` when given.

    Raises
    ------
    InputError
        If the family or split is unknown.
    """
    _check_family(family)
    _check_split(split)
    return tuple(v.name for v in _FAMILY_TABLES[family] if split is None or v.split == split)


def variant_info(family: str, variant: str) -> VariantInfo:
    """The split, description and size ranges of one variant.

    Raises
    ------
    InputError
        If the family or the variant is unknown (the message lists the family's variants).
    """
    _check_family(family)
    for v in _FAMILY_TABLES[family]:
        if v.name == variant:
            return v
    raise InputError(describe(f"variant of {family}", f"one of {list(family_variants(family))}", repr(variant)))


def variant_split(family: str, variant: str) -> str:
    """``"tune"`` or ``"test"``: the split ``variant`` of ``family`` belongs to; see :func:`variant_info`."""
    return variant_info(family, variant).split


def split_seeds(split: str) -> range:
    """The seeds of a split: :data:`TUNE_SEEDS` (0-999) or :data:`TEST_SEEDS` (1000-1999)."""
    _check_split(split)
    if split is None:
        raise InputError(describe("split", f"one of {SPLITS}", None))
    return TUNE_SEEDS if split == "tune" else TEST_SEEDS


def check_split_seed(seed: int, split: str | None) -> None:
    """Refuse an integer seed outside its split's range (nothing to check when ``split`` is None).

    Raises
    ------
    InputError
        If ``seed`` is not in :func:`split_seeds` of ``split``.
    """
    if split is None:
        return
    seeds = split_seeds(split)
    if int(seed) not in seeds:
        raise InputError(describe(f"seed of the {split} split", f"a seed in {seeds.start}-{seeds.stop - 1}", seed,
                                  f"use seeds {seeds.start}-{seeds.stop - 1} for split={split!r} (TUNE_SEEDS, "
                                  "TEST_SEEDS), or split=None"))


def generate_object(family: str, seed: int | np.random.Generator, name: str | None = None, *,
                    variant: str | None = None, split: str | None = None) -> ObjectSpec:
    """Generate one part-labelled object of ``family``.

    Parameters
    ----------
    family : str
        One of :func:`object_families`.
    seed : int or numpy.random.Generator
        Seed (same seed, same object) or a generator to draw from. An integer seed given with
        ``split`` must lie in that split's seeds (:data:`TUNE_SEEDS`, :data:`TEST_SEEDS`).
    name : str, optional
        Object name; defaults to the family name.
    variant : str, optional
        The variant to make (see :func:`family_variants`); default: drawn from the seed among the
        split's variants.
    split : {"tune", "test"}, optional
        ``"tune"``: tune variants, sizes from the tune sub-ranges; ``"test"``: any variant
        (held-out ones included), sizes from the full real-world ranges; None: the same as
        ``"test"``, with any seed.

    Returns
    -------
    ObjectSpec
        With ``variant`` set and the drawn sizes in ``dimensions``.

    Raises
    ------
    InputError
        If the family, variant or split is unknown, a held-out variant is asked of the tune
        split, or an integer seed lies outside the split's seeds.
    """
    _check_family(family)
    _check_split(split)
    if not isinstance(seed, np.random.Generator):
        check_split_seed(int(seed), split)
    if variant is not None:
        info = variant_info(family, variant)
        if split == "tune" and info.split != "tune":
            raise InputError(describe(f"variant {variant!r} of {family} with split={split!r}",
                                      f"one of {list(family_variants(family, split))}",
                                      f"a {info.split}-split variant",
                                      f"pass split={info.split!r} or split=None, or another variant"))
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(int(seed))
    if variant is None:
        names = family_variants(family, "tune" if split == "tune" else None)
        info = variant_info(family, names[int(rng.integers(len(names)))])
    sizes = _Sizes(rng, info, tune=split == "tune")
    spec = _GENERATORS[family](sizes)
    return replace(spec, name=name or spec.name, variant=info.name, dimensions=tuple(sizes.drawn.items()))


def out_of_tune_range(spec: ObjectSpec) -> bool:
    """True when ``spec`` lies outside what the tune split draws: a test variant, or a size outside its tune range.

    Benchmarks report such objects separately (they are what a pipeline tuned on the tune split
    has not seen).

    Raises
    ------
    InputError
        If ``spec`` was not made by :func:`generate_object` (its family or variant is not a generator's).
    """
    if spec.family not in _GENERATORS:
        raise InputError(describe("ObjectSpec.family", f"a generated family, one of {sorted(_GENERATORS)}",
                                  repr(spec.family), "out_of_tune_range judges generated objects only"))
    info = variant_info(spec.family, spec.variant)
    if info.split == "test":
        return True
    return any(not info.range(name).contains_tune(value) for name, value in spec.dimensions)


def is_held_out_variant(spec: ObjectSpec) -> bool:
    """True when ``spec``'s variant is a held-out (test-split) variant of its generated family.

    Raises
    ------
    InputError
        If ``spec`` was not made by :func:`generate_object`.
    """
    if spec.family not in _GENERATORS:
        raise InputError(describe("ObjectSpec.family", f"a generated family, one of {sorted(_GENERATORS)}",
                                  repr(spec.family), "is_held_out_variant judges generated objects only"))
    return variant_info(spec.family, spec.variant).split == "test"


#: Family name -> generator taking a seed or numpy Generator (``generate_object`` with the family bound).
FAMILIES: Mapping[str, Callable[[int | np.random.Generator], ObjectSpec]] = {
    family: partial(generate_object, family) for family in _GENERATORS
}
