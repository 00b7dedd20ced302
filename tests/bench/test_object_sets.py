"""Object sets: the shipped robosuite copy loads with its materials, masses and every part visible; its
licence and provenance are there; the sets' task rows name real parts; the benchmark counts add up."""

from __future__ import annotations

import dataclasses
import importlib.util
import io
import sys
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from tograsp.bench.object_sets import (  # noqa: E402
    OBJECT_SETS,
    OWN_TASK_NAMES,
    PLAUSIBLE_MASS_KG,
    ROBOSUITE_OBJECTS,
    ROBOSUITE_TASKS,
    ObjectSetBenchConfig,
    build_world,
    load_robosuite_object,
    robosuite_data_dir,
    robosuite_object_files,
    run_object_set_benchmark,
    set_task,
    set_tasks,
)
from tograsp.bench.tasks import TASKS  # noqa: E402
from tograsp.core.errors import FileFormatError, InputError  # noqa: E402
from tograsp.sim.assets import load_object_file, load_part_map  # noqa: E402
from tograsp.sim.world import SceneConfig, SimWorld  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

#: What the part maps must give each family: part -> role.
EXPECTED_PARTS = {
    "bottle": {"body": "grasp", "neck": "functional"},
    "milk_carton": {"body": "grasp", "top": "functional"},
    "can": {"body": "grasp", "top": "functional"},
    "cereal_box": {"body": "grasp"},
    "bread": {"body": "grasp"},
    "lemon": {"body": "grasp"},
    "round_nut": {"ring": "functional", "handle": "grasp"},
    "square_nut": {"ring": "functional", "handle": "grasp"},
    "plate": {"plate": "neutral"},
}


def _script():
    """The conversion script as a module (it lives in scripts/, outside the package)."""
    spec = importlib.util.spec_from_file_location("convert_robosuite_assets",
                                                  ROOT / "scripts" / "convert_robosuite_assets.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # dataclasses look their module up while it runs
    spec.loader.exec_module(sys.modules[spec.name])
    return sys.modules[spec.name]


@pytest.fixture(scope="module")
def specs():
    return {family: load_robosuite_object(family) for family in ROBOSUITE_OBJECTS}


# ----------------------------------------------------------------------------- the shipped files


def test_licence_readme_and_size():
    folder = robosuite_data_dir()
    licence = (folder / "LICENSE").read_text()
    assert licence.startswith("MIT License") and "Stanford Vision and Learning Lab" in licence
    assert "Yuke Zhu" in (folder / "AUTHORS").read_text()
    readme = (folder / "README.md").read_text()
    for words in ("robosuite 1.5.2", "robosuite-1.5.2-py3-none-any.whl", "robosuite/models/assets/objects",
                  "MIT", "downscaled", "unchanged"):
        assert words in readme, words
    total = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    assert total < 2 * 1024 * 1024, f"{total} bytes"


def test_textures_are_downscaled_and_meshes_present():
    from PIL import Image

    folder = robosuite_data_dir()
    textures = sorted((folder / "textures").glob("*.png"))
    assert len(textures) == 9
    for path in textures:
        assert max(Image.open(path).size) <= 256, path.name
    for family in ROBOSUITE_OBJECTS:
        xml, _ = robosuite_object_files(family)
        for mesh in mujoco.MjSpec.from_file(str(xml)).meshes:
            assert (xml.parent / mesh.file).is_file(), mesh.file


@pytest.mark.parametrize("family", sorted(ROBOSUITE_OBJECTS))
def test_asset_loads_with_parts_materials_and_mass(family, specs):
    spec = specs[family]
    assert spec.family == family
    assert {p.name: p.role for p in spec.parts} == EXPECTED_PARTS[family]
    geoms = [g for p in spec.parts for g in p.geoms]
    # every geom keeps its file's material, and the material its (downscaled) texture
    assert all(g.material is not None and g.material.texture is not None for g in geoms)
    assert all(max(g.material.texture.pixels.shape[:2]) <= 256 * 6 for g in geoms if g.material)
    # the mass is MuJoCo's own for the unchanged file
    xml, _ = robosuite_object_files(family)
    model = mujoco.MjModel.from_xml_path(str(xml))
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    assert spec.mass_kg == pytest.approx(float(model.body_subtreemass[body]), rel=1e-6)
    assert spec.mass_kg > 0


@pytest.mark.parametrize("family", sorted(ROBOSUITE_OBJECTS))
def test_every_part_is_seen_in_the_mask(family, specs):
    with SimWorld([specs[family]], placements=[(0.5, 0.0, 0.6)],
                  scene=SceneConfig(vary_lighting=False, settle_s=0.2)) as world:
        truth = world.render("angled", noise=False).ground_truth
    pixels = {name.split("/", 1)[1]: int((truth.part_mask == pid).sum()) for pid, name in truth.part_names.items()}
    assert set(pixels) == set(EXPECTED_PARTS[family])
    assert all(n > 50 for n in pixels.values()), pixels


def test_label_files_are_what_the_script_computes():
    script = _script()
    folder = robosuite_data_dir()
    for obj, rule in script.SPLITS.items():
        labels = script.vertex_labels(folder / "objects" / f"{obj}.xml", rule)
        shipped = np.loadtxt(folder / "parts" / "labels" / f"{obj}.txt", dtype=np.int64)
        np.testing.assert_array_equal(labels, shipped)
        assert 0 < labels.sum() < len(labels)  # both parts have vertices


def test_script_downscales_keeping_aspect():
    from PIL import Image

    script = _script()
    buffer = io.BytesIO()
    Image.new("RGB", (1200, 542), (200, 30, 30)).save(buffer, format="PNG")
    small = Image.open(io.BytesIO(script.downscale_png(buffer.getvalue(), 256)))
    assert small.size == (256, 116) and small.mode == "RGB"
    tiny = io.BytesIO()
    Image.new("RGB", (64, 64)).save(tiny, format="PNG")
    assert script.downscale_png(tiny.getvalue(), 256) == tiny.getvalue()


# ----------------------------------------------------------------------------- bad part maps fail


def test_part_map_naming_a_missing_geom_raises(tmp_path):
    xml, part_map = robosuite_object_files("round_nut")
    data = load_part_map(part_map)
    data["parts"]["#9"] = {"part": "handle", "role": "grasp"}  # the nut has geoms #0-#8
    with pytest.raises(FileFormatError, match="#9"):
        load_object_file(xml, data)
    data = load_part_map(part_map)
    del data["parts"]["#8"]  # the handle unnamed and no default: the map misses a geom
    with pytest.raises(FileFormatError):
        load_object_file(xml, data)


def test_label_file_of_the_wrong_length_raises(tmp_path):
    xml, part_map = robosuite_object_files("bottle")
    (tmp_path / "labels").mkdir()
    (tmp_path / "labels" / "bottle.txt").write_text("0\n1\n0\n")
    (tmp_path / "bottle.yaml").write_text(part_map.read_text())
    with pytest.raises(FileFormatError, match="labels"):
        load_object_file(xml, tmp_path / "bottle.yaml")


# ----------------------------------------------------------------------------- the sets and the worlds


def test_sets_and_their_rows():
    assert set(OBJECT_SETS) == {"own", "robosuite"}
    assert [row.name for row in set_tasks("own")] == list(OWN_TASK_NAMES)
    assert all(row is TASKS[row.name] for row in set_tasks("own"))
    assert set_tasks("robosuite") == ROBOSUITE_TASKS
    names = [row.name for row in ROBOSUITE_TASKS]
    assert len(set(names)) == len(names) and not set(names) & set(TASKS)
    with pytest.raises(InputError, match="object set"):
        set_tasks("ycb")
    with pytest.raises(InputError, match="pour_bottle"):
        set_task("robosuite", "pour_travel_mug")


@pytest.mark.parametrize("row", ROBOSUITE_TASKS, ids=lambda r: r.name)
def test_robosuite_rows_name_parts_of_their_object(row):
    family = row.families[0]
    assert family in ROBOSUITE_OBJECTS
    parts = EXPECTED_PARTS[family]
    for part in row.grasp_parts + row.keep_clear + row.require_touch:
        assert part in parts, (row.name, part)
    assert all(parts[p] == "functional" for p in row.keep_clear)


def test_build_world_is_seeded():
    def placement(seed):
        with build_world("robosuite", "pour_bottle", seed) as world:
            return world.placements[0], world.objects[0].family

    assert placement(3) == placement(3)
    assert placement(3)[0] != placement(4)[0]
    assert placement(3)[1] == "bottle"
    with build_world("own", "pour_travel_mug", 0, split="tune") as world:
        assert world.objects[0].family == "travel_mug"
    with SimWorld.from_seed(0, "travel_mug", scene=SceneConfig(family="travel_mug")) as reference, \
            build_world("own", "pour_travel_mug", 0) as world:
        assert world.placements == reference.placements  # the protocol's scene for the same seed


def test_plausible_masses_keep_the_distribution(specs):
    for family, mass in PLAUSIBLE_MASS_KG.items():
        heavy = load_robosuite_object(family, masses="plausible")
        assert heavy.mass_kg == pytest.approx(mass) and heavy.mass_kg > specs[family].mass_kg
        np.testing.assert_allclose(heavy.inertial.com_m, specs[family].inertial.com_m)
    assert load_robosuite_object("cereal_box", masses="plausible").mass_kg == specs["cereal_box"].mass_kg
    with pytest.raises(InputError, match="masses"):
        load_robosuite_object("lemon", masses="real")


def test_config_is_checked():
    with pytest.raises(InputError, match="trials"):
        ObjectSetBenchConfig(trials=0)
    with pytest.raises(InputError, match="group"):
        ObjectSetBenchConfig(group="E")
    with pytest.raises(InputError, match="split"):
        ObjectSetBenchConfig(split="train")
    with pytest.raises(InputError, match="masses"):
        ObjectSetBenchConfig(masses="heavy")
    with pytest.raises(InputError, match="task"):
        ObjectSetBenchConfig(object_set="own", tasks=("pour_bottle",))
    assert ObjectSetBenchConfig().max_attempts == 1 and ObjectSetBenchConfig().trials >= 20


# ----------------------------------------------------------------------------- the benchmark


def _consistent(summary, trials):
    valid, held = sum(t["task_valid"] for t in trials), sum(t["held"] for t in trials)
    assert summary["trials"] == len(trials)
    assert summary["task_valid"] == f"{valid}/{len(trials)}" and summary["task_valid_count"] == valid
    assert summary["held"] == f"{held}/{len(trials)}" and summary["held_count"] == held
    assert valid <= held
    assert summary["errors"] == sum(t["error"] is not None for t in trials)
    assert sum(summary["failure_reasons"].values()) == sum(len(t["reasons"]) for t in trials)
    wrong = sum(t["executed"] and not t["task_valid"] for t in trials)
    declined = sum(not t["executed"] and t["error"] is None for t in trials)
    assert summary["executed_not_valid"] == f"{wrong}/{len(trials)}" and summary["executed_not_valid_count"] == wrong
    assert summary["declined"] == f"{declined}/{len(trials)}"
    assert valid + wrong + declined <= len(trials)  # a valid trial was executed; errors are neither


@pytest.mark.parametrize(("task", "masses"), [("pour_bottle", "file"), ("nut_handle_square", "file"),
                                             ("pick_lemon", "plausible")])
def test_benchmark_on_one_task_and_seed(task, masses):
    result = run_object_set_benchmark(ObjectSetBenchConfig(tasks=(task,), trials=1, seed=5, masses=masses))
    assert result["config"]["masses"] == masses
    assert result["config"]["tasks"] == [task] and result["config"]["max_attempts"] == 1
    assert result["config"]["split_applied"] is False
    (trial,) = result["trials"]
    assert trial["task"] == task and trial["seed"] == 5
    _consistent(result["per_task"][task], result["trials"])
    _consistent(result["overall"], result["trials"])
    if not trial["task_valid"]:
        assert trial["reasons"], "a failed trial says why"
    else:
        assert trial["held"] and not trial["reasons"]
    if trial["error"] is not None:  # a decision that raised is a failed trial, not a crash
        assert trial["error"]["stage"] and not trial["held"]


HAS_SPLIT = any(f.name == "split" for f in dataclasses.fields(SceneConfig))


def test_split_is_passed_only_when_the_generator_has_one():
    result = run_object_set_benchmark(ObjectSetBenchConfig(object_set="own", tasks=("pour_travel_mug",), trials=1,
                                                           split="test"))
    assert result["config"]["split_applied"] is HAS_SPLIT
    assert result["config"]["seed"] == (1000 if HAS_SPLIT else 0)  # the test split's first seed by default
    _consistent(result["overall"], result["trials"])
    robosuite = run_object_set_benchmark(ObjectSetBenchConfig(tasks=("hand_cereal",), trials=1, split="test"))
    assert robosuite["config"]["split_applied"] is False and robosuite["config"]["seed"] == 0
    assert robosuite["trials"][0]["held_out_variant"] is None and "subsets" not in robosuite["overall"]


def test_own_trials_say_whether_tuning_saw_their_object():
    from tograsp.sim.objects import generate_object, is_held_out_variant, out_of_tune_range

    result = run_object_set_benchmark(ObjectSetBenchConfig(object_set="own", tasks=("cut",), trials=3, split="test"))
    subsets = result["overall"]["subsets"]
    for trial in result["trials"]:
        spec = generate_object("knife", np.random.default_rng(0), variant=trial["variant"])  # the variant exists
        assert spec.family == "knife"
        assert trial["held_out_variant"] in (True, False) and trial["out_of_tune_range"] in (True, False)
        assert trial["out_of_tune_range"] or not trial["held_out_variant"]  # held out implies outside
    held_out = [t for t in result["trials"] if t["held_out_variant"]]
    if held_out:
        assert subsets["held_out_variant"]["trials"] == len(held_out)
    assert sum(row["trials"] for row in subsets.values()) == len(result["trials"])
    assert is_held_out_variant(generate_object("knife", 1000, variant="chef", split="test"))
    assert not out_of_tune_range(generate_object("knife", 0, variant="thin_handle", split="tune"))


@pytest.mark.skipif(not HAS_SPLIT, reason="the scene generator has no split")
def test_seeds_outside_the_split_are_refused_before_running():
    with pytest.raises(InputError, match="split 'test'"):
        run_object_set_benchmark(ObjectSetBenchConfig(object_set="own", tasks=("cut",), trials=2, seed=999,
                                                      split="test"))


@pytest.mark.skipif(not HAS_SPLIT, reason="the scene generator has no split")
def test_a_task_the_object_cannot_do_is_counted_apart_and_declining_it_is_right():
    # test seeds 1000-1001 of hang_cup: a handleless cup (nothing to hang it by), then a teacup
    result = run_object_set_benchmark(ObjectSetBenchConfig(object_set="own", tasks=("hang_cup",), trials=2,
                                                           split="test"))
    handleless, teacup = result["trials"]
    assert handleless["variant"] == "no_handle" and handleless["task_possible"] is False
    assert not handleless["task_valid"] and not handleless["executed"]  # the pipeline declined
    assert teacup["task_possible"] is True
    overall = result["overall"]
    assert overall["task_possible"] == 1 and overall["declined_when_impossible"] == "1/1"
    assert overall["task_valid_when_possible"] == f"{int(teacup['task_valid'])}/1"
    _consistent(overall, result["trials"])


def test_the_milk_cartons_slices_seen_from_inside_raise_no_warning_in_the_round_body_test():
    # robosuite pour_milk seed 14: a slice whose every point faced the fitted centre left no inlier, and the
    # residual test took the mean of nothing (a RuntimeWarning in the proposer; the slice is not round)
    import warnings
    from dataclasses import replace

    from tograsp.pipeline import PipelineConfig, group_config, select_grasp

    cfg = group_config("D", PipelineConfig())
    row = set_task("robosuite", "pour_milk")
    with build_world("robosuite", row, 14) as world:
        observation = world.render("angled").observation
    cfg = replace(cfg, reachability=replace(cfg.reachability, base_frame=observation.base_frame))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        selection = select_grasp(observation, row.instruction, cfg)
    assert selection.record.stage("propose").error is None


def test_a_trial_that_executed_nothing_says_why_in_the_words_of_the_stage_that_stopped_it():
    from types import SimpleNamespace

    from tograsp.bench.object_sets import why_not_executed

    def selection(critic_note: str | None, analysis: str = "") -> SimpleNamespace:
        fallbacks = {} if critic_note is None else {"critic": critic_note}
        return SimpleNamespace(record=SimpleNamespace(fallbacks=fallbacks),
                               decision=SimpleNamespace(kinematic_analysis=analysis))

    assert why_not_executed(selection("no reachable candidate (the parts stage declined: x); nothing to execute")) \
        == "no reachable candidate (the parts stage declined: x)"
    rejected = why_not_executed(selection("the rule critic rejected every candidate",
                                           "1: rejected (task) - on the top, which is the opening to keep free"))
    assert rejected == ("the rule critic rejected every candidate: 1: rejected (task) - on the top, which is the "
                        "opening to keep free")
    long = why_not_executed(selection("the rule critic rejected every candidate", "; ".join(["2: rejected"] * 60)))
    assert long.endswith("...") and len(long) < 300
    assert why_not_executed(selection(None)) == "no reachable candidate"
