"""The object generators' variants, real-world ranges, tune/test splits and physical plausibility."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tograsp.bench.tasks import ALL_TASKS, GENERALISATION_TASKS, TASKS, task_definition
from tograsp.core.errors import InputError
from tograsp.sim.objects import (
    SPLITS,
    TEST_SEEDS,
    TUNE_SEEDS,
    GeomSpec,
    ObjectSpec,
    PartSpec,
    family_variants,
    generate_object,
    is_held_out_variant,
    object_families,
    out_of_tune_range,
    split_seeds,
    variant_info,
    variant_split,
)

pytest.importorskip("mujoco")

STROKE_M = 0.08  # the simulated Franka-like gripper's opening
FAMILIES = object_families()
NEW = {"thermos", "bottle", "pot", "pan", "spatula", "ladle", "screwdriver"}


def _draws(family, split, n=40):
    start = split_seeds(split).start if split else 0
    return [generate_object(family, start + i, split=split) for i in range(n)]


# ------------------------------------------------------------------------------------------ tables

def test_every_family_has_tune_and_held_out_test_variants():
    assert NEW <= set(FAMILIES)
    for family in FAMILIES:
        tune, test = family_variants(family, "tune"), family_variants(family, "test")
        assert tune and test, family
        assert set(tune) | set(test) == set(family_variants(family)) and not set(tune) & set(test)
        assert all(variant_split(family, v) == "tune" for v in tune)
        assert all(variant_split(family, v) == "test" for v in test)
    assert TUNE_SEEDS == range(0, 1000) and TEST_SEEDS == range(1000, 2000) and SPLITS == ("tune", "test")


def test_every_range_cites_a_source_and_tune_ranges_lie_inside_the_real_ones():
    for family in FAMILIES:
        for variant in family_variants(family):
            info = variant_info(family, variant)
            assert info.description
            for r in info.ranges:
                assert len(r.source) > 20, (family, variant, r.name)
                assert r.low <= r.high
                if info.split == "tune":
                    assert r.tune is not None and r.low <= r.tune[0] <= r.tune[1] <= r.high


def test_the_briefs_held_out_cases_are_test_variants():
    assert variant_split("hammer", "claw") == "test"
    assert variant_split("mug", "square_handle") == "test"
    assert variant_split("thermos", "wide") == "test"
    assert {"small_handle", "large_handle"} <= set(family_variants("mug", "tune"))
    assert {"side_handle", "jug"} <= set(family_variants("kettle", "tune"))
    assert "bail_handle" in family_variants("kettle")
    assert "no_handle" in family_variants("cup")
    for family in ("pot", "pan"):
        assert set(family_variants(family)) == {"long_handle", "side_handles"}
    for family in ("knife", "fork", "spoon"):
        assert {"thick_handle", "thin_handle", "thin_2mm"} <= set(family_variants(family))


def test_part_names_are_the_same_in_every_variant_of_a_family():
    for family in FAMILIES:
        names = {v: tuple(sorted(p.name for p in generate_object(family, 7, variant=v).parts))
                 for v in family_variants(family)}
        full = max(names.values(), key=len)
        for variant, parts in names.items():
            if (family, variant) == ("cup", "no_handle"):  # the one variant that lacks a part: no handle at all
                assert parts == ("body", "opening")
            else:
                assert parts == full, (family, variant, parts, full)
    kettle_parts = {p.name for p in generate_object("kettle", 3, variant="bail_handle").parts}
    assert kettle_parts == {"handle", "spout", "lid", "body"}  # a bail handle is still the handle
    roles = {p.name: p.role for p in generate_object("pot", 3, variant="side_handles").parts}
    assert roles == {"body": "neutral", "handle": "grasp", "opening": "functional"}


def test_unknown_family_variant_or_split_is_refused_with_the_choices():
    with pytest.raises(InputError, match="one of"):
        generate_object("teapot", 0)
    with pytest.raises(InputError, match="small_handle"):
        generate_object("mug", 0, variant="huge_handle")
    with pytest.raises(InputError, match="tune"):
        generate_object("mug", 0, split="validation")
    with pytest.raises(InputError, match="square_handle"):  # a held-out variant asked of the tune split
        generate_object("mug", 0, variant="square_handle", split="tune")
    with pytest.raises(InputError, match="one of"):
        variant_split("hammer", "sledge")


def test_split_seeds_are_enforced_for_integer_seeds():
    with pytest.raises(InputError, match="1000-1999"):
        generate_object("mug", 5, split="test")
    with pytest.raises(InputError, match="0-999"):
        generate_object("mug", 1500, split="tune")
    generate_object("mug", np.random.default_rng(5), split="test")  # a generator is the caller's business
    generate_object("mug", 1500)  # no split: any seed


# ------------------------------------------------------------------------------------------ draws

def test_tune_split_stays_inside_its_ranges_and_test_split_is_held_out():
    for family in FAMILIES:
        tune = _draws(family, "tune", 25)
        assert {o.variant for o in tune} <= set(family_variants(family, "tune"))
        assert not any(out_of_tune_range(o) for o in tune), family
        test = _draws(family, "test", 60)
        assert {o.variant for o in test} == set(family_variants(family)), family  # held-out variants included
        assert any(is_held_out_variant(o) for o in test), family
        assert all(out_of_tune_range(o) for o in test if is_held_out_variant(o))
        assert not any(is_held_out_variant(o) for o in tune), family


def test_default_draws_every_variant_with_the_full_ranges():
    for family in FAMILIES:
        draws = _draws(family, None, 60)
        assert {o.variant for o in draws} == set(family_variants(family)), family
        assert any(out_of_tune_range(o) for o in draws if variant_split(family, o.variant) == "tune"), family


def _dims(objects, name):
    return [dict(o.dimensions)[name] for o in objects]


def test_test_split_sizes_lie_outside_the_tune_ranges():
    tune_thermos = _draws("thermos", "tune")
    wide = [o for o in _draws("thermos", "test", 60) if is_held_out_variant(o)]
    assert max(_dims(tune_thermos, "diameter_m")) < min(_dims(wide, "diameter_m"))  # wider than any tune thermos
    assert min(_dims(wide, "diameter_m")) > STROKE_M  # and wider than the stroke
    for family in ("knife", "fork", "spoon"):
        tune = _dims(_draws(family, "tune"), "handle_thickness_m")
        thin = _dims([generate_object(family, 1000 + i, variant="thin_2mm", split="test") for i in range(20)],
                     "handle_thickness_m")
        assert max(thin) <= 0.003 <= min(tune) and min(thin) < 0.0025
    tune_box = _draws("box", "tune")
    assert max(_dims([o for o in _draws("box", "test", 60) if is_held_out_variant(o)], "length_m")) > max(
        _dims(tune_box, "length_m"))


def test_generation_is_deterministic_named_and_records_its_sizes():
    a = generate_object("kettle", 1003, "kettle_7", variant="bail_handle", split="test")
    b = generate_object("kettle", 1003, "kettle_7", variant="bail_handle", split="test")
    assert a.name == "kettle_7" and a.variant == "bail_handle"
    assert [g.size for p in a.parts for g in p.geoms] == [g.size for p in b.parts for g in p.geoms]
    assert a.dimensions == b.dimensions
    names = [n for n, _ in a.dimensions]
    assert {r.name for r in variant_info("kettle", "bail_handle").ranges} == set(names)
    info = variant_info("kettle", "bail_handle")
    assert all(info.range(n).low <= v <= info.range(n).high for n, v in a.dimensions)


def test_out_of_tune_range_judges_generated_objects_only():
    loaded = ObjectSpec("thing", "file", (PartSpec("body", "grasp", (GeomSpec("sphere", (0.02,)),)),), 0.1)
    with pytest.raises(InputError, match="generated"):
        out_of_tune_range(loaded)
    fake = ObjectSpec("mug", "mug", loaded.parts, 0.1, variant="from mug.obj")
    with pytest.raises(InputError, match="small_handle"):
        out_of_tune_range(fake)
    typical = generate_object("mug", 3, split="tune")
    assert not out_of_tune_range(typical)
    stretched = ObjectSpec(typical.name, typical.family, typical.parts, typical.mass_kg, variant=typical.variant,
                           dimensions=(("height_m", 0.124),))
    assert out_of_tune_range(stretched)


# real-world masses, kg (catalogue weights of the empty object; bottles are sealed and full): wide enough for every
# variant and size, narrow enough to catch a density or volume slip
MASS_KG = {"box": (0.03, 2.0), "mug": (0.15, 0.8), "cup": (0.06, 0.6), "travel_mug": (0.12, 0.8), "kettle": (0.4, 2.0),
           "hammer": (0.25, 1.3), "knife": (0.02, 0.35), "fork": (0.015, 0.12), "spoon": (0.01, 0.12),
           "comb": (0.005, 0.12), "brush": (0.02, 0.2), "thermos": (0.25, 1.6), "bottle": (0.1, 2.0),
           "pot": (0.5, 3.0), "pan": (0.4, 3.0), "spatula": (0.03, 0.3), "ladle": (0.06, 0.4),
           "screwdriver": (0.005, 0.3)}


def test_masses_come_from_densities_and_are_realistic():
    for family in FAMILIES:
        low, high = MASS_KG[family]
        for obj in _draws(family, None, 30):
            assert low <= obj.mass_kg <= high, (family, obj.variant, obj.mass_kg)
            assert sum(sum(row) for row in obj.geom_masses()) == pytest.approx(obj.mass_kg)


def test_some_objects_are_wider_than_the_stroke():
    wide = [generate_object("thermos", 1000 + i, variant="wide", split="test") for i in range(10)]
    assert min(_dims(wide, "diameter_m")) > STROKE_M
    assert min(_dims(_draws("pot", None, 10), "diameter_m")) > STROKE_M
    large = [generate_object("bottle", 1000 + i, variant="large_pet", split="test") for i in range(10)]
    assert min(_dims(large, "diameter_m")) > STROKE_M
    assert max(_dims(_draws("travel_mug", "tune"), "diameter_m")) < STROKE_M  # the tune ones fit


def test_generalisation_tasks_use_parts_every_variant_of_their_family_has():
    assert set(TASKS).isdisjoint(GENERALISATION_TASKS) and set(ALL_TASKS) == set(TASKS) | set(GENERALISATION_TASKS)
    assert {t.family for t in GENERALISATION_TASKS.values()} <= NEW
    for task in ALL_TASKS.values():
        for family in task.families:
            for variant in family_variants(family):
                parts = {p.name for p in generate_object(family, 11, variant=variant).parts}
                named = set(task.grasp_parts) | set(task.keep_clear) | set(task.require_touch)
                if not set(task.required_parts) <= parts:
                    continue  # the judge refuses this variant (a handleless cup cannot be hung by its handle)
                assert named <= parts, (task.name, family, variant, named - parts)
    assert task_definition("pour_thermos").keep_clear == ("opening", "lid")


# ------------------------------------------------------------------------------------------ physics

@pytest.mark.parametrize("family", FAMILIES)
def test_every_variant_settles_on_the_table_with_its_mass(family):
    from tograsp.sim.world import SceneConfig, SimWorld

    for variant in family_variants(family):
        split = variant_split(family, variant)
        seed = split_seeds(split).start + 2
        scene = SceneConfig(family=family, variant=variant, split=split)
        with SimWorld.from_seed(seed, family, scene=scene) as world:
            spec = world.objects[0]
            assert spec.variant == variant
            assert float(world.model.body_mass[world.object_body[1]]) == pytest.approx(spec.mass_kg, rel=1e-4)
            adr = world.object_qpos_adr[1]
            settled = world.settled_qpos[adr:adr + 3].copy()
            placed = world.placements[0]
            assert settled[2] > -0.005 and math.hypot(settled[0] - placed[0], settled[1] - placed[1]) < 0.03
            import mujoco

            for _ in range(250):
                mujoco.mj_step(world.model, world.data)
            assert np.linalg.norm(world.data.qpos[adr:adr + 3] - settled) < 0.005, (family, variant)
            render = world.render("overhead", noise=False)
            truth = render.ground_truth
            seen = {truth.part_names[i].split("/", 1)[1] for i in np.unique(truth.part_mask) if i}
            assert seen, (family, variant)
            assert (truth.part_mask > 0).sum() == (truth.instance_mask > 0).sum()


def test_scene_config_threads_split_and_variant():
    from tograsp.sim.world import SceneConfig, SimWorld, scene_objects

    objects, _ = scene_objects(1000, SceneConfig(family="kettle", variant="bail_handle", split="test"))
    assert objects[0].variant == "bail_handle"
    cluttered, _ = scene_objects(3, SceneConfig(family="mug", clutter=True, split="tune"))
    assert len(cluttered) >= 4 and not any(out_of_tune_range(o) for o in cluttered)
    tested, _ = scene_objects(1003, SceneConfig(family="hammer", clutter=True, split="test"))
    assert tested[0].family == "hammer" and any(is_held_out_variant(o) for o in tested)
    claw, _ = scene_objects(1003, SceneConfig(family="hammer", variant="claw", split="test"))
    assert claw[0].variant == "claw" and out_of_tune_range(claw[0])
    with pytest.raises(InputError, match="1000-1999"):
        scene_objects(3, SceneConfig(family="mug", split="test"))
    with pytest.raises(InputError, match="family"):
        SceneConfig(variant="claw")
    with pytest.raises(InputError, match="short_head"):
        SceneConfig(family="hammer", variant="claw", split="tune")
    with pytest.raises(InputError, match="one of"):
        SceneConfig(family="hammer", variant="sledge")
    with pytest.raises(InputError, match="split"):
        SceneConfig(split="train")
    wide = SceneConfig(family="thermos", variant="wide", split="test")
    with SimWorld.from_seed(1001, "thermos", scene=wide) as world:
        meta = world.metadata()
    assert meta["scene"]["split"] == "test" and meta["objects"][0]["variant"] == "wide"


def test_the_hang_judge_fails_a_gripper_over_the_handle_whatever_its_role():
    from tograsp.sim.outcome import TrialOutcome

    roles = {"body": "grasp", "handle": "grasp", "opening": "functional"}
    clear = TrialOutcome(target_object="cup", object_family="cup", part_roles=roles, lifted=True, held=True,
                         lift_height_m=0.15, link_contacts={"left_finger": ("body",)}, touched_parts=("body",),
                         held_parts=("body",), part_min_distance_m={"opening": 0.05, "handle": 0.05},
                         near_functional_parts=(), over_functional_parts=(), clearance_m=0.02,
                         table_collision_during_approach=False, pregrasp_collision=False, over_parts=("body",))
    hang = task_definition("hang_cup")
    assert hang.judge(clear).valid
    over_handle = replace(clear, over_parts=("body", "handle"))  # the handle is a grasp-role part, kept free
    verdict = hang.judge(over_handle)
    assert not verdict.valid and verdict.reasons == ("gripper over the handle",)
    # an outcome recorded before over_parts existed is judged by its functional parts, as then
    assert hang.judge(replace(over_handle, over_parts=None)).valid


def test_the_judge_refuses_a_hang_task_on_a_cup_without_a_handle():
    from tograsp.sim.outcome import TrialOutcome

    roles = {"body": "grasp", "opening": "functional"}
    outcome = TrialOutcome(target_object="cup", object_family="cup", part_roles=roles,
                           lifted=True, held=True, lift_height_m=0.15, link_contacts={"left_finger": ("body",)},
                           touched_parts=("body",), held_parts=("body",), part_min_distance_m={"opening": 0.05},
                           near_functional_parts=(), over_functional_parts=(), clearance_m=0.01,
                           table_collision_during_approach=False, pregrasp_collision=False)
    verdict = task_definition("hang_cup").judge(outcome)
    assert not verdict.valid and "has no handle" in verdict.reasons[0]
    with_handle = replace(outcome, part_roles={**outcome.part_roles, "handle": "grasp"},
                          part_min_distance_m={"opening": 0.05, "handle": 0.05})
    assert task_definition("hang_cup").judge(with_handle).valid
