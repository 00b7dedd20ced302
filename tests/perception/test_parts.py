"""Geometric part candidates (shape reading, GHS ends, body bands, protrusions, arches, openings).

Three layers: ray-cast scenes whose geometry is exact (no simulator); objects built here from
primitives and rendered in MuJoCo (a stovetop kettle's bail, hammers with tall or short heads,
a mug with a small handle: shapes the tests choose, not the generators); and generator objects
of the **tune** split. Simulated ground-truth part masks (which only tests and the evaluation
may read) say which pixels belong to which named part.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.grasping.scenes import Box, Cylinder, look_at, render
from tograsp.core.errors import ConfigError, InputError
from tograsp.core.geometry import transform_points
from tograsp.core.observation import Observation
from tograsp.perception.parts import (
    GeometricParts,
    PartsConfig,
    _fit_rectangle,
    _plan_extents,
    _split_index,
    clear_of,
    geometric_parts,
    measure_object,
    read_shape,
)
from tograsp.perception.tabletop import segment_tabletop

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
T = look_at([0.0, -0.35, 0.5], [0.0, 0.0, 0.0])


def check_structure(found: GeometricParts, object_mask: np.ndarray, observation: Observation) -> None:
    """Invariants every result must satisfy."""
    cands = found.candidates
    assert cands.kind == "part"
    assert cands.ids.tolist() == list(range(1, len(cands) + 1))
    assert len(found.cues) == len(cands)
    assert [c.label for c in found.cues] == list(cands.labels)
    assert cands.masks.shape[1:] == object_mask.shape
    for mask, cue in zip(cands.masks, found.cues, strict=True):
        assert mask.any()
        assert not (mask & ~object_mask).any()  # inside the object
        assert not (mask & ~observation.valid_depth).any()  # valid depth only
        assert int(mask.sum()) == cue.points
        assert cue.points >= PartsConfig().min_part_points
        assert set(cue.label.split()) <= set(cue.tags)
    assert (cands.masks.sum(axis=0) <= 1).all()  # pairwise disjoint
    assert found.height_m > 0


def world_points(observation: Observation, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pixels, points_cam = observation.points_cam(mask)
    return pixels, transform_points(observation.T_base_from_cam, points_cam)


def inside(points: np.ndarray, box: Box, tol: float = 1e-3) -> np.ndarray:
    lo = np.asarray(box.center) - box.half - tol
    hi = np.asarray(box.center) + box.half + tol
    return np.all((points >= lo) & (points <= hi), axis=1)


# ---------------------------------------------------------------------------------------- ray-cast scenes


@pytest.fixture(scope="module")
def raycast_tool():
    """A tool lying flat: a narrow low handle along -x and a wide high head along +x."""
    handle = Box((-0.06, 0.0, 0.01), (0.06, 0.01, 0.01))
    head = Box((0.03, 0.0, 0.015), (0.03, 0.035, 0.015))
    obs = render([handle, head], T, K)
    mask = segment_tabletop(obs).objects.masks[0]
    return obs, mask, handle, head, geometric_parts(obs, mask, 0.0)


def test_flat_tool_is_elongated_with_two_ends(raycast_tool):
    obs, mask, _, _, found = raycast_tool
    check_structure(found, mask, obs)
    assert found.shape == "elongated"
    assert sorted(found.candidates.labels) == ["narrow thin end", "wide thick end"]
    assert found.height_m == pytest.approx(0.03, abs=2e-3)


def test_flat_tool_ends_match_the_geometry(raycast_tool):
    obs, mask, handle, head, found = raycast_tool
    by_label = dict(zip(found.candidates.labels, found.candidates.masks, strict=True))
    cues = {c.label: c for c in found.cues}
    _, narrow = world_points(obs, by_label["narrow thin end"])
    _, wide = world_points(obs, by_label["wide thick end"])
    assert inside(narrow, handle).mean() > 0.95
    assert inside(wide, head).mean() > 0.95  # the cut falls where the cross-section changes
    assert narrow[:, 0].mean() < wide[:, 0].mean()  # the narrow end is on the handle's side
    assert cues["wide thick end"].extent_across_m > cues["narrow thin end"].extent_across_m
    assert cues["wide thick end"].extent_across_m == pytest.approx(0.07, abs=0.01)
    assert cues["wide thick end"].height_m > cues["narrow thin end"].height_m
    # the two ends cover the object between them
    union = found.candidates.masks.any(axis=0)
    assert union.sum() >= 0.95 * (mask & obs.valid_depth).sum()


def test_table_height_shifts_the_heights(raycast_tool):
    obs, mask, _, _, found = raycast_tool
    lowered = geometric_parts(obs, mask, -0.01)
    assert lowered.height_m == pytest.approx(found.height_m + 0.01, abs=1e-6)
    assert lowered.candidates.labels == found.candidates.labels


def test_upright_cylinder_has_lower_body_upper_body_and_top():
    obs = render([Cylinder((0.0, 0.0), 0.04, 0.15)], T, K)
    mask = segment_tabletop(obs).objects.masks[0]
    found = geometric_parts(obs, mask, 0.0)
    check_structure(found, mask, obs)
    assert found.shape == "upright"
    assert found.candidates.labels == ("lower body", "upper body", "top")  # no protrusions on a plain cylinder
    assert found.height_m == pytest.approx(0.15, abs=3e-3)
    cfg = PartsConfig()
    band = cfg.top_band_fraction * found.height_m  # a plain cylinder has no lid step
    z = {label: world_points(obs, m)[1][:, 2] for label, m in zip(found.candidates.labels, found.candidates.masks,
                                                                    strict=True)}
    split = cfg.body_split_fraction * found.height_m
    assert z["lower body"].max() < split + 1e-6
    assert z["upper body"].min() >= split - 1e-6 and z["upper body"].max() < found.height_m - band + 1e-6
    assert z["top"].min() >= found.height_m - band - 1e-6
    body = found.cues[0].extent_across_m
    assert body == pytest.approx(0.08, abs=0.01)  # 2 x the body radius from the circle fit


def test_first_id_is_configurable(raycast_tool):
    obs, mask, _, _, _ = raycast_tool
    found = geometric_parts(obs, mask, 0.0, PartsConfig(first_id=7))
    assert found.candidates.ids.tolist() == [7, 8]


# ---------------------------------------------------------------------------------------- bad input


def test_mask_with_too_few_valid_depth_pixels_is_rejected(raycast_tool):
    obs, mask, _, _, _ = raycast_tool
    tiny = np.zeros_like(mask)
    v, u = np.nonzero(mask)
    tiny[v[:10], u[:10]] = True
    with pytest.raises(InputError, match="valid depth"):
        geometric_parts(obs, tiny, 0.0)


def test_mask_over_invalid_depth_is_rejected(observation):
    mask = np.zeros(observation.depth_m.shape, bool)
    mask[0, :] = True  # the conftest observation's first row has depth 0
    mask[:, 0] = True  # and its first column NaN
    with pytest.raises(InputError, match="at least 45 pixels of valid depth, got 0"):
        geometric_parts(observation, mask, 0.0)


def test_mask_of_the_wrong_shape_is_rejected(observation):
    with pytest.raises(InputError, match="mask"):
        geometric_parts(observation, np.ones((4, 4), bool), 0.0)


# ---------------------------------------------------------------------------------------- ray-cast: a box's corners


def test_a_box_seen_on_its_corner_has_no_protrusions():
    """A box's corners reach past any circle through its faces: the section is fitted as a rectangle."""
    for yaw_deg in (0.0, 30.0, 45.0):
        c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
        eye = [0.45 * c - 0.2 * s, 0.45 * s + 0.2 * c, 0.4]  # the camera moves around an axis-aligned box
        obs = render([Box((0.0, 0.0, 0.06), (0.03, 0.022, 0.06))], look_at(eye, [0.0, 0.0, 0.04]), K)
        mask = segment_tabletop(obs).objects.masks[0]
        found = geometric_parts(obs, mask, 0.0)
        check_structure(found, mask, obs)
        assert found.shape == "upright"
        assert not any("protrusion" in label for label in found.candidates.labels), (yaw_deg, found.candidates.labels)


def test_fit_rectangle_finds_a_box_from_two_faces():
    rng = np.random.default_rng(0)
    # one view of a 60 x 40 mm box rotated by 30 degrees: two faces (an L) and the top's outline
    t = rng.uniform(0, 1, 400)
    faces = np.concatenate([np.stack([t * 0.06 - 0.03, np.full_like(t, -0.02)], 1),
                            np.stack([np.full_like(t, 0.03), t * 0.04 - 0.02], 1)])
    top = np.stack([rng.uniform(-0.03, 0.03, 400), rng.uniform(-0.02, 0.02, 400)], 1)
    turn = np.array([[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]])
    faces, top = faces @ turn.T, top @ turn.T
    fit = _fit_rectangle(np.concatenate([faces, top]), faces, 0.002)
    assert fit is not None
    centre, axes, half, share = fit
    np.testing.assert_allclose(sorted(half), [0.02, 0.03], atol=1.5e-3)
    np.testing.assert_allclose(centre, [0.0, 0.0], atol=1.5e-3)
    assert share > 0.95
    angle = math.degrees(math.atan2(axes[0, 1], axes[0, 0])) % 90
    assert min(abs(angle - math.degrees(0.5) % 90), 90 - abs(angle - math.degrees(0.5) % 90)) < 2


def test_plan_extents_of_a_bar_and_a_disc():
    rng = np.random.default_rng(1)
    bar = np.stack([rng.uniform(-0.05, 0.05, 500), rng.uniform(-0.005, 0.005, 500)], 1)
    disc = rng.normal(0, 0.02, (500, 2))
    major, minor = _plan_extents(bar)
    assert major == pytest.approx(0.09, abs=0.005) and minor == pytest.approx(0.009, abs=0.002)
    major, minor = _plan_extents(disc)
    assert minor / major > 0.8


def test_config_rejects_bad_ratios():
    with pytest.raises(InputError, match="standing_flatness"):
        PartsConfig(standing_flatness=0.0)
    with pytest.raises(InputError, match="protrusion_grow"):
        PartsConfig(protrusion_grow=0.2, protrusion_reach=0.1)
    with pytest.raises(InputError, match="slices"):
        PartsConfig(slices=1)


@pytest.mark.parametrize("name, value", [
    ("slices", 1000000000), ("slices", 1001), ("slices", 1), ("slices", 2**63 - 1), ("slices", 12.0),
    ("height_bands", 10**9), ("height_bands", 3), ("min_end_slices", 0), ("min_end_slices", 7),
    ("min_part_points", 0), ("min_part_points", 10**9), ("first_id", -1), ("first_id", 2**31), ("first_id", True),
    ("tall_share", float("nan")), ("tall_share", float("inf")), ("tall_share", -0.0), ("tall_share", 10**400),
    ("tall_share", "0.5"), ("taper_height_tolerance", -0.5), ("taper_height_tolerance", float("nan")),
    ("taper_height_tolerance", True),
], ids=lambda v: str(v)[:16])
def test_config_refuses_counts_out_of_range_and_bad_ratios(name, value):
    # slices = 10**9 allocated 7.5 GiB per object (fuzz case config:2639312409)
    with pytest.raises(ConfigError, match=rf"^PartsConfig\.{name}: expected .*, got "):
        PartsConfig(**{name: value})


def test_config_accepts_the_defaults_and_generous_counts():
    default = PartsConfig()
    assert (default.slices, default.height_bands, default.min_end_slices) == (12, 24, 1)
    wide = PartsConfig(slices=1000, height_bands=1000, min_end_slices=500, min_part_points=1_000_000, first_id=0)
    assert (wide.slices, wide.min_end_slices) == (1000, 500)
    assert PartsConfig(slices=2, min_end_slices=1, height_bands=4, min_part_points=1).slices == 2
    assert PartsConfig(taper_height_tolerance=0).taper_height_tolerance == 0  # 0: the heights compared exactly


# ---------------------------------------------------------------------------------------- simulated objects


def _names(truth) -> np.ndarray:
    names = np.full(truth.part_mask.shape, "", dtype=object)
    for pid, name in truth.part_names.items():
        names[(truth.part_mask == pid) & (truth.instance_mask == 1)] = name.split("/")[-1]
    return names


def _parts_of(rendered) -> tuple:
    obs = rendered.observation
    seg = segment_tabletop(obs)
    mask = seg.objects.masks[0]
    on_plane = -seg.table.offset * seg.table.normal  # the table point nearest the camera origin
    table_z = float(transform_points(obs.T_base_from_cam, on_plane[None])[0, 2])
    return obs, mask, _names(rendered.ground_truth), geometric_parts(obs, mask, table_z), table_z


@pytest.fixture(scope="module")
def sim_scene():
    """(family, seed, variant) -> (observation, object mask, part names, parts); tune split, each rendered once."""
    pytest.importorskip("mujoco")
    from tograsp.sim.world import SceneConfig, SimWorld

    cache: dict[tuple, tuple] = {}

    def get(family: str, seed: int, variant: str | None = None):
        key = (family, seed, variant)
        if key not in cache:
            # the cues are tested on typical instances: the tune split of the generators (the wider real-world
            # ranges and held-out variants are what the benchmarks measure, not what these unit tests pin down)
            scene = SceneConfig(family=family, split="tune", variant=variant)
            with SimWorld.from_seed(seed, family, scene=scene) as world:
                cache[key] = _parts_of(world.render("angled"))[:4]
        return cache[key]

    return get


@pytest.fixture(scope="module")
def built():
    """(name, object spec, yaw, scale) -> (observation, object mask, part names, parts, table z) of a built object."""
    pytest.importorskip("mujoco")
    from tograsp.sim.world import SimWorld

    cache: dict[tuple, tuple] = {}

    def get(name: str, spec, yaw: float = 0.0, seed: int = 3):
        key = (name, yaw, seed)
        if key not in cache:
            with SimWorld([spec], seed=seed, placements=[(0.5, 0.0, yaw)]) as world:
                cache[key] = _parts_of(world.render("angled"))
        return cache[key]

    return get


def share(names: np.ndarray, mask: np.ndarray, *parts: str) -> float:
    """Fraction of the mask's pixels on the named ground-truth parts."""
    return float(np.isin(names[mask], parts).mean())


def only(found: GeometricParts, word: str) -> np.ndarray:
    masks = [m for m, label in zip(found.candidates.masks, found.candidates.labels, strict=True)
             if word in label.split()]
    assert len(masks) == 1, (word, found.candidates.labels)
    return masks[0]


def labelled(found: GeometricParts, label: str) -> list[np.ndarray]:
    return [m for m, lab in zip(found.candidates.masks, found.candidates.labels, strict=True) if lab == label]


# objects built from primitives (object frame: z up from the table, metres)

def _quat_z_to(direction) -> tuple[float, float, float, float]:
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    axis = np.cross([0.0, 0.0, 1.0], d)
    sin, cos = float(np.linalg.norm(axis)), float(d[2])
    if sin < 1e-9:
        return (1.0, 0.0, 0.0, 0.0) if cos > 0 else (0.0, 1.0, 0.0, 0.0)
    half = math.atan2(sin, cos) / 2
    return (math.cos(half), *(float(a) / sin * math.sin(half) for a in axis))


def _capsule(p0, p1, radius: float, name: str):
    from tograsp.sim.objects import GeomSpec

    a, b = np.asarray(p0, float), np.asarray(p1, float)
    centre = tuple(float(v) for v in (a + b) / 2)
    return GeomSpec("capsule", (radius, max(float(np.linalg.norm(b - a)) / 2, 1e-3)), centre, _quat_z_to(b - a),
                    (0.2, 0.2, 0.22, 1.0), name)


def _cylinder(radius: float, z0: float, z1: float, name: str, rgba=(0.75, 0.75, 0.78, 1.0)):
    from tograsp.sim.objects import GeomSpec

    return GeomSpec("cylinder", (radius, (z1 - z0) / 2), (0.0, 0.0, (z0 + z1) / 2), rgba=rgba, name=name)


def bail_kettle(radius: float = 0.085, height: float = 0.13, bail: float = 0.07, curved: bool = False,
                scale: float = 1.0):
    """A stovetop kettle whose handle arches over the lid (posts and a grip, or a curved bar) and a spout."""
    from tograsp.sim.objects import GeomSpec, ObjectSpec, PartSpec

    r, h, bail = radius * scale, height * scale, bail * scale
    dark = (0.15, 0.15, 0.15, 1.0)
    body = PartSpec("body", "neutral", (_cylinder(r, 0.0, 0.7 * h, "lower"), _cylinder(0.8 * r, 0.7 * h, h, "upper")))
    lid = PartSpec("lid", "functional", (_cylinder(0.5 * r, h, h + 0.06 * r, "lid", dark),
                                         GeomSpec("sphere", (0.14 * r,), (0.0, 0.0, h + 0.24 * r), rgba=dark,
                                                  name="knob")))
    spout = PartSpec("spout", "functional", (_capsule((-0.85 * r, 0, 0.3 * h), (-1.55 * r, 0, 0.3 * h + 0.7 * r),
                                                      0.13 * r, "spout"),))
    a = 0.6 * r
    if curved:
        points = [(a * math.cos(t), 0.0, h + bail * math.sin(t)) for t in np.linspace(0.05, math.pi - 0.05, 9)]
        handle = tuple(_capsule(points[k], points[k + 1], 0.12 * r, f"bail_{k}") for k in range(len(points) - 1))
    else:
        handle = (_capsule((-a, 0, h - 0.05 * r), (-a, 0, h + bail), 0.07 * r, "post_0"),
                  _capsule((a, 0, h - 0.05 * r), (a, 0, h + bail), 0.07 * r, "post_1"),
                  _capsule((-a, 0, h + bail), (a, 0, h + bail), 0.13 * r, "grip"))
    return ObjectSpec("kettle", "kettle", (body, lid, spout, PartSpec("handle", "grasp", handle)), mass_kg=0.8)


def lying_hammer(length: float = 0.3, head_across: float = 0.11, head_along: float = 0.035, head_height: float = 0.03,
                 handle_diameter: float = 0.026):
    """A hammer lying flat: the handle along -x, the head at +x across y, ``head_height`` tall."""
    from tograsp.sim.objects import GeomSpec, ObjectSpec, PartSpec

    hr = handle_diameter / 2
    handle = PartSpec("handle", "grasp", (_capsule((-length / 2 + hr, 0, hr), (length / 2 - head_along, 0, hr), hr,
                                                   "handle"),))
    head = PartSpec("head", "functional", (GeomSpec("box", (head_along / 2, head_across / 2, head_height / 2),
                                                    (length / 2 - head_along / 2, 0, head_height / 2),
                                                    rgba=(0.6, 0.6, 0.62, 1.0), name="head"),))
    return ObjectSpec("hammer", "hammer", (handle, head), mass_kg=0.5)


def small_handle_mug(radius: float = 0.045, height: float = 0.1, reach: float = 0.017, thickness: float = 0.008):
    """A closed-bottom cylinder with a small C-shaped handle (a one-finger loop) at +x."""
    from tograsp.sim.objects import ObjectSpec, PartSpec

    z_mid, span = 0.5 * height, 0.45 * height
    points = [(radius - 0.002 + reach * math.cos(t), 0.0, z_mid + span / 2 * math.sin(t))
              for t in np.linspace(-math.pi / 2, math.pi / 2, 7)]
    handle = tuple(_capsule(points[k], points[k + 1], thickness / 2, f"handle_{k}") for k in range(len(points) - 1))
    body = PartSpec("body", "grasp", (_cylinder(radius, 0.0, height, "body", (0.85, 0.3, 0.25, 1.0)),))
    return ObjectSpec("mug", "mug", (body, PartSpec("handle", "grasp", handle)), mass_kg=0.3)


def _pot_with_lugs(radius: float = 0.09, height: float = 0.12, reach: float = 0.035, thickness: float = 0.012):
    """A cylinder with two horizontal bar lugs at +-x just below its rim (a casserole's side handles)."""
    from tograsp.sim.objects import ObjectSpec, PartSpec

    z = 0.85 * height
    lugs = tuple(_capsule((side * (radius - 0.003), 0.0, z), (side * (radius + reach), 0.0, z), thickness / 2,
                          f"lug_{k}") for k, side in enumerate((1.0, -1.0)))
    body = PartSpec("body", "neutral", (_cylinder(radius, 0.0, height, "body", (0.55, 0.55, 0.6, 1.0)),))
    return ObjectSpec("pot", "pot", (body, PartSpec("handle", "grasp", lugs)), mass_kg=1.2)


# the tool/container reading: scale-free tests, whatever the generator


@pytest.mark.parametrize(("name", "kwargs"), [
    ("short hammer", {"length": 0.2, "head_across": 0.11}),  # footprint length / width under 2
    ("tall head", {"head_height": 0.085}),  # taller than 7 cm
    ("head standing up", {"head_height": 0.15, "head_across": 0.04}),  # not flat, but tall at one end only
    ("large hammer", {"length": 0.45, "head_across": 0.16, "head_along": 0.05, "head_height": 0.05,
                      "handle_diameter": 0.04}),
])
def test_hammers_of_any_proportion_are_tools_with_a_head_and_a_handle(built, name, kwargs):
    obs, mask, names, found, table_z = built(name, lying_hammer(**kwargs), yaw=0.7)
    check_structure(found, mask, obs)
    assert found.shape == "elongated", found.reading
    assert measure_object(obs, mask, table_z).shape == read_shape(obs, mask, table_z).shape == "elongated"
    handle_end = [m for m, lab in zip(found.candidates.masks, found.candidates.labels, strict=True)
                  if share(names, m, "handle") > 0.8]
    head_end = [m for m, lab in zip(found.candidates.masks, found.candidates.labels, strict=True)
                if share(names, m, "head") > 0.6]
    assert len(handle_end) == 1 and len(head_end) == 1, found.candidates.labels  # the split falls at the head
    labels = dict(zip(found.candidates.labels, found.candidates.masks, strict=True))
    thick = [lab for lab in labels if "thick" in lab.split()][0]
    assert np.array_equal(labels[thick], head_end[0])  # the head is the thick end whatever its width
    if name != "head standing up":
        assert share(names, only(found, "narrow"), "handle") > 0.8  # the knowledge's cue: a hammer's handle


def test_the_reading_says_why(built):
    obs, mask, _, found, _ = built("head standing up", lying_hammer(head_height=0.15, head_across=0.04), yaw=0.7)
    cfg = PartsConfig()
    reading = found.reading
    assert reading is not None and reading.flatness >= cfg.standing_flatness  # not flat ...
    assert reading.tall_share < cfg.tall_share  # ... but tall along a small share of it: a tool
    assert "tall along only" in reading.reason


@pytest.mark.parametrize("variant", ["short_head", "tall_head"])
@pytest.mark.parametrize("seed", [0, 1])
def test_tune_hammers_have_a_handle_and_a_head(sim_scene, variant, seed):
    obs, mask, names, found = sim_scene("hammer", seed, variant)
    check_structure(found, mask, obs)
    assert found.shape == "elongated"
    assert share(names, only(found, "narrow"), "handle") > 0.9
    assert share(names, only(found, "wide"), "head") > 0.7


def test_a_frying_pan_is_a_container_although_flat(sim_scene):
    obs, mask, names, found = sim_scene("pan", 0, "long_handle")
    check_structure(found, mask, obs)
    cfg = PartsConfig()
    assert found.reading is not None
    assert found.reading.flatness < cfg.standing_flatness  # as flat as a tool ...
    assert found.reading.opening_span >= cfg.opening_span  # ... but mostly an opening
    assert found.shape == "upright"
    handle = only(found, "handle-like")
    assert share(names, handle, "handle") > 0.95
    assert share(names, only(found, "inside"), "surface") > 0.9  # the floor seen through the rim
    assert ("top", "open") == found.cues[found.candidates.labels.index("top")].tags


@pytest.mark.parametrize("scale", [0.7, 1.0, 1.6])
def test_the_reading_does_not_depend_on_size(built, scale):
    """The same hammer and kettle made smaller or larger read alike (the tests are ratios)."""
    hammer = lying_hammer(length=0.3 * scale, head_across=0.11 * scale, head_along=0.035 * scale,
                          head_height=0.03 * scale, handle_diameter=0.026 * scale)
    _, _, names, found, _ = built(f"hammer x{scale}", hammer, yaw=0.7)
    assert found.shape == "elongated"
    assert share(names, only(found, "narrow"), "handle") > 0.8
    _, _, names, found, _ = built(f"kettle x{scale}", bail_kettle(scale=scale * 0.8), yaw=2.5)
    assert found.shape == "upright"
    assert share(names, only(found, "arched"), "handle") > 0.9


# containers: the top, an arch over it, loops, spouts, pairs, corners


@pytest.mark.parametrize("curved", [False, True])
@pytest.mark.parametrize("yaw", [0.0, 1.2, 2.5, -1.9])
def test_a_bail_over_the_lid_is_a_handle_not_the_top(built, curved, yaw):
    obs, mask, names, found, _ = built(f"bail kettle {curved}", bail_kettle(curved=curved), yaw=yaw)
    check_structure(found, mask, obs)
    assert found.shape == "upright"
    arches = labelled(found, "arched handle-like protrusion")
    assert len(arches) == 1, found.candidates.labels
    assert share(names, arches[0], "handle") > 0.95
    visible = (names == "handle") & mask & obs.valid_depth
    assert (arches[0] & visible).sum() > 0.6 * visible.sum()  # most of the bail, not a piece of it
    top = only(found, "top")
    assert share(names, top, "handle") < 0.15  # the lid is the top; the bail is not avoided with it
    assert share(names, top, "lid", "body") > 0.85
    # pieces of the bail cut off by dropout join the bail: the top stays low, not up against the grip
    # (the 13 cm body's bail rises 7 cm; a post piece left in the top once lifted it to 15.9 cm)
    top_height = found.cues[found.candidates.labels.index("top")].height_m
    assert top_height < 0.13 + 0.25 * 0.07
    side = ("handle-like protrusion", "paired handle-like protrusion")
    assert not any(lab in side for lab in found.candidates.labels)  # no side handle made up


def test_the_reasoner_takes_the_bail_to_pour_and_keeps_the_lid_free(built):
    from tograsp.reasoning.parse import parse_instruction
    from tograsp.reasoning.select import select_task_region

    obs, mask, names, found, _ = built("bail kettle False", bail_kettle(), yaw=2.5)
    selection = select_task_region(parse_instruction("Pour water from the kettle."), found.candidates)
    grasp = found.candidates.masks[[int(i) - found.candidates.first_id for i in selection.grasp_ids]].any(axis=0)
    assert share(names, grasp, "handle") > 0.95
    avoided = [found.candidates.labels[int(i) - found.candidates.first_id] for i in selection.avoid_ids]
    assert "top" in avoided and "arched handle-like protrusion" not in avoided


# the camera looks from about 143 degrees azimuth: yaw 2.5 turns the handle towards it, 0.9 and -2.2 to the sides
@pytest.mark.parametrize("yaw", [0.9, 1.6, 2.5, -2.2])
def test_a_small_mug_handle_is_a_handle_not_a_spout(built, yaw):
    obs, mask, names, found, _ = built("small handle", small_handle_mug(), yaw=yaw)
    check_structure(found, mask, obs)
    labels = found.candidates.labels
    assert not any("spout-like" in lab.split() for lab in labels), labels
    handle = only(found, "handle-like")
    assert share(names, handle, "handle") > 0.9
    if yaw != 2.5:  # seen from the side it meets the body above and below: a loop (head-on its outer arc hides that)
        assert "loop" in found.cues[labels.index("handle-like protrusion")].tags


@pytest.mark.parametrize("seed", [0, 2, 3])
def test_tune_small_handle_mugs_have_a_loop_handle(sim_scene, seed):
    obs, mask, names, found = sim_scene("mug", seed, "small_handle")
    check_structure(found, mask, obs)
    labels = found.candidates.labels
    assert not any("spout-like" in lab.split() for lab in labels), labels
    assert share(names, only(found, "handle-like"), "handle") > 0.9
    top = found.cues[labels.index("top")]
    assert "open" in top.tags  # the far inner wall is seen through the rim


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_a_pot_has_two_paired_side_handles(sim_scene, seed):
    obs, mask, names, found = sim_scene("pot", seed, "side_handles")
    check_structure(found, mask, obs)
    pair = labelled(found, "paired flat handle-like protrusion")  # lugs: bars a small share of the pot tall
    assert len(pair) == 2, found.candidates.labels
    assert all(share(names, m, "handle") > 0.95 for m in pair)
    centres = [transform_points(obs.T_base_from_cam, obs.points_cam(m)[1])[:, :2].mean(axis=0) for m in pair]
    body = only(found, "lower")
    width = found.cues[found.candidates.labels.index("lower body")].extent_across_m
    assert np.linalg.norm(centres[0] - centres[1]) > width  # on opposite sides of the body
    assert body.any()


@pytest.mark.parametrize("seed", range(6))
def test_tune_boxes_have_no_handles(sim_scene, seed):
    obs, mask, _, found = sim_scene("box", seed, "carton")
    check_structure(found, mask, obs)
    assert found.shape == "upright"
    assert not any("protrusion" in lab for lab in found.candidates.labels), found.candidates.labels


# tune seeds 1 and 16 draw side-handle kettles, the typical instance this cue is about
@pytest.mark.parametrize("seed", [1, 16])
def test_kettle_handle_and_spout_protrusions(sim_scene, seed):
    obs, mask, names, found = sim_scene("kettle", seed)
    check_structure(found, mask, obs)
    assert found.shape == "upright"
    labels = found.candidates.labels
    assert labels.count("handle-like protrusion") == 1 and labels.count("spout-like protrusion") == 1
    assert share(names, found.candidates.masks[labels.index("handle-like protrusion")], "handle") > 0.9
    assert share(names, found.candidates.masks[labels.index("spout-like protrusion")], "spout") > 0.9
    assert share(names, only(found, "top"), "lid") > 0.6  # the lid steps in from the body: the top starts there


# tune seeds 6 and 10 draw jug kettles turned so that the handle is hidden behind the body and the short
# horizontal spout is seen side-on (a rising spout would be "spout-like" already)
@pytest.mark.parametrize("seed", [6, 10])
def test_a_kettle_spout_seen_side_on_is_a_flat_grip(sim_scene, seed):
    obs, mask, names, found = sim_scene("kettle", seed)
    labels = found.candidates.labels
    assert labels.count("flat handle-like protrusion") == 1, labels
    flat = found.candidates.masks[labels.index("flat handle-like protrusion")]
    assert share(names, flat, "spout") > 0.9
    assert "flat" in found.cues[labels.index("flat handle-like protrusion")].tags


def test_a_kettle_handle_seen_whole_is_not_flat(sim_scene):
    _, _, names, found = sim_scene("kettle", 1)  # a side-handle kettle, handle and spout in view
    handles = [label for label in found.candidates.labels if "handle-like" in label.split()]
    assert handles == ["handle-like protrusion"], found.candidates.labels


def test_flat_grip_height_zero_turns_flat_grips_off(built):
    obs, mask, _, _, table_z = built("pot-like", _pot_with_lugs())
    with_default = geometric_parts(obs, mask, table_z)
    off = geometric_parts(obs, mask, table_z, PartsConfig(flat_grip_height=1e-9))
    assert any("flat" in label.split() for label in with_default.candidates.labels), with_default.candidates.labels
    assert not any("flat" in label.split() for label in off.candidates.labels), off.candidates.labels


@pytest.mark.parametrize("seed", [0, 1])
def test_travel_mug_lower_body_and_closed_top(sim_scene, seed):
    obs, mask, names, found = sim_scene("travel_mug", seed)
    check_structure(found, mask, obs)
    assert found.shape == "upright"
    assert "lower body" in found.candidates.labels and "top" in found.candidates.labels
    lower = found.candidates.masks[found.candidates.labels.index("lower body")]
    top = found.candidates.masks[found.candidates.labels.index("top")]
    assert share(names, lower, "body") > 0.95
    assert share(names, top, "lid", "opening") > 0.8
    assert "closed" in found.cues[found.candidates.labels.index("top")].tags  # nothing is seen through a lid
    assert not any("protrusion" in label for label in found.candidates.labels)  # a plain cylinder


@pytest.mark.parametrize("seed", [0, 1])
def test_hammer_narrow_end_is_the_handle(sim_scene, seed):
    obs, mask, names, found = sim_scene("hammer", seed)
    check_structure(found, mask, obs)
    assert found.shape == "elongated"
    assert share(names, only(found, "narrow"), "handle") > 0.9


@pytest.mark.parametrize("seed", [0, 3])
def test_knife_thick_end_is_the_handle(sim_scene, seed):
    obs, mask, names, found = sim_scene("knife", seed, "thick_handle")
    check_structure(found, mask, obs)
    assert found.shape == "elongated"
    assert share(names, only(found, "thick"), "handle") > 0.9


@pytest.mark.parametrize("seed", [0, 2])
def test_a_steel_knifes_point_is_no_end_of_its_own(sim_scene, seed):
    # blade and handle of one steel, the handle a little thicker; the blade's point narrows over its
    # last slices, which alone were once the best change point (the whole knife became one end)
    obs, mask, names, found = sim_scene("knife", seed, "thin_handle")
    assert found.shape == "elongated"
    assert share(names, only(found, "thick"), "handle") > 0.85
    assert share(names, only(found, "thin"), "blade") > 0.8
    thin = only(found, "thin")
    assert thin.sum() > 0.25 * (mask & obs.valid_depth).sum()  # the blade, not just its point


def test_only_a_taper_at_the_ends_is_left_out_of_the_change_point_fit():
    from tograsp.perception.parts import _without_tapered_tips

    def profile(widths, heights):
        return np.log(np.column_stack([widths, heights])), np.ones(len(widths), bool)

    # a knife: handle 16 mm wide and 5 mm thick, blade 20 mm and 2.5 mm, narrowing to its point
    knife, valid = profile([16] * 5 + [20] * 5 + [14, 7], [5] * 5 + [2.5] * 6 + [2])
    assert np.flatnonzero(~_without_tapered_tips(knife, valid, 2)).tolist() == [10, 11]
    assert _without_tapered_tips(knife, valid, 0).all()
    # a hammer: the head at the end is wider and taller than the handle; the handle's butt is no narrower
    hammer, valid = profile([26] * 11 + [110], [26] * 11 + [30])
    assert _without_tapered_tips(hammer, valid, 2).all()
    assert _without_tapered_tips(hammer, valid, 2, 0.5).all()  # 4 mm taller is no noise (profiles in mm here)
    # a flat point measured 0.3 mm higher than the blade: no taller within a 0.5 mm noise, taller without it
    flat, valid = profile([16] * 5 + [20] * 5 + [14, 7], [4.0] * 10 + [4.2, 4.3])
    assert _without_tapered_tips(flat, valid, 2).all()
    assert np.flatnonzero(~_without_tapered_tips(flat, valid, 2, 0.5)).tolist() == [10, 11]


def test_sim_heights_are_plausible(sim_scene):
    # tools lie flat (low for their length), containers stand; the reading uses the depth only
    cfg = PartsConfig()
    hammer = sim_scene("hammer", 0)[3]
    assert hammer.reading is not None and hammer.reading.flatness < cfg.standing_flatness
    assert sim_scene("knife", 0, "thick_handle")[3].height_m < 0.04
    assert sim_scene("kettle", 1)[3].height_m > 0.1
    assert sim_scene("travel_mug", 0)[3].height_m > 0.1


# ---------------------------------------------------------------------------------------- change point, clearance


@pytest.mark.parametrize("change", [1, 3, 6, 9, 11])
def test_split_index_finds_a_step_in_the_profile(change):
    profile = np.zeros((12, 2))
    profile[change:] = [1.5, -0.7]
    profile += np.random.default_rng(change).normal(0, 0.02, profile.shape)
    assert _split_index(profile, np.ones(12, bool), 1) == change


def test_split_index_ignores_missing_slices_and_respects_the_minimum():
    profile = np.zeros((12, 2))
    profile[10:] = 2.0
    valid = np.ones(12, bool)
    valid[4:7] = False
    profile[4:7] = 50.0  # garbage in slices without points must not matter
    assert _split_index(profile, valid, 1) == 10
    assert _split_index(profile, valid, 3) == 9  # at least 3 slices per end


def test_clear_of_drops_region_points_near_the_avoided_part(raycast_tool):
    obs, mask, _, _, found = raycast_tool
    by_label = dict(zip(found.candidates.labels, found.candidates.masks, strict=True))
    handle, head = by_label["narrow thin end"], by_label["wide thick end"]
    cleared = clear_of(obs, handle, head, 0.03)
    assert cleared.any() and not (cleared & ~handle).any()
    _, kept = world_points(obs, cleared)
    _, head_points = world_points(obs, head)
    nearest = np.min(np.linalg.norm(kept[:, None, :] - head_points[None, ::3, :], axis=2), axis=1)
    assert nearest.min() > 0.03 - 2e-3
    _, dropped = world_points(obs, handle & ~cleared)
    assert dropped[:, 0].mean() > kept[:, 0].mean()  # what went is the end next to the head
    np.testing.assert_array_equal(clear_of(obs, handle, head, 0.0), handle & obs.valid_depth)
    with pytest.raises(InputError, match="distance >= 0"):
        clear_of(obs, handle, head, -0.01)


def test_a_tapered_body_reports_its_narrow_band_where_a_side_grasp_fits(built):
    # a tumbler whose top is wider than the stroke narrows towards its base: the lower body's width is
    # the band's least wall diameter, not the body's median, so a gripper may take it there
    from tograsp.sim.objects import generate_object

    spec = generate_object("travel_mug", 1001, variant="wide_tumbler", split="test")
    dims = dict(spec.dimensions)
    _obs, _mask, _names, found, _ = built("wide_tumbler", spec)
    width = {c.label: c.extent_across_m for c in found.cues}
    assert {"lower body", "upper body"} <= set(width)
    assert width["lower body"] < width["upper body"] - 0.004
    top_d, base_d = dims["diameter_m"], dims["diameter_m"] * dims["base_fraction"]
    assert base_d - 0.006 < width["lower body"] < (top_d + base_d) / 2


@pytest.mark.parametrize("head_across", [0.08, 0.12])
def test_the_widest_cross_section_is_the_hammer_head(built, head_across):
    obs, mask, _, _, table_z = built(f"hammer head {head_across}", lying_hammer(head_across=head_across), yaw=0.7)
    geometry = measure_object(obs, mask, table_z)
    # one view sees the head's near side and top: its width across the handle, within a few millimetres
    assert geometry.widest_m == pytest.approx(head_across, abs=0.012)
    assert geometry.widest_m > 2.5 * 0.026  # far wider than the handle
    assert geometry.width_m <= geometry.widest_m
    assert geometry.taper > 2.5  # the head over the median section, which is the handle's


def test_a_uniform_strip_has_no_taper(built):
    from tograsp.sim.objects import GeomSpec, ObjectSpec, PartSpec

    strip = GeomSpec("box", (0.09, 0.017, 0.006), (0.0, 0.0, 0.006), rgba=(0.2, 0.2, 0.25, 1.0), name="strip")
    obs, mask, _, _, table_z = built("comb-like strip", ObjectSpec("comb", "comb", (PartSpec("grip", "grasp",
                                                                                             (strip,)),),
                                                                   mass_kg=0.03), yaw=0.7)
    geometry = measure_object(obs, mask, table_z)
    assert 1.0 <= geometry.taper < 1.2
    assert geometry.widest_m == pytest.approx(0.034, abs=0.006)


def test_a_percentile_setting_beyond_100_is_refused():
    # fuzz case config:2780317176: numpy's percentile raised ValueError deep in the parts stage
    from tograsp.core.errors import ConfigError
    from tograsp.perception.parts import PartsConfig

    with pytest.raises(ConfigError, match="spout_roots_below: expected a percentile"):
        PartsConfig(spout_roots_below=100.5)
    assert PartsConfig(spout_roots_below=100.0).spout_roots_below == 100.0
