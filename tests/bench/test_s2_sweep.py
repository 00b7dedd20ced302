"""Hi-RAGrasp's threshold sensitivity (Tables 2-4) on the S2 clutter scenes: structure, counts, exactness."""

from __future__ import annotations

from dataclasses import replace

import pytest

from tograsp.core.errors import InputError

pytest.importorskip("mujoco")

from tograsp.bench.memory import allowed_parts_mask  # noqa: E402
from tograsp.bench.s2 import method_config  # noqa: E402
from tograsp.bench.s2_sweep import (  # noqa: E402
    S2SweepConfig,
    _sweep_scene,
    gate_name,
    grid_name,
    paraphrases,
    run_s2_sweep,
)
from tograsp.bench.segmentation import mask_iou  # noqa: E402
from tograsp.bench.tasks import task_definition  # noqa: E402
from tograsp.memory.retrieval import Recaller, RetrievalConfig  # noqa: E402
from tograsp.pipeline import PipelineConfig, select_grasp  # noqa: E402

SMALL = {"tasks": ("scoop",), "trials": 1, "text_thresholds": (0.7, 0.95), "image_thresholds": (0.6, 0.9),
         "instance_thresholds": (0.05, 0.5), "gate_thresholds": (0.0, 0.35), "per_trial": True,
         "correction_seeds": (0,), "corrections_per_task": None}  # S2's one correction: no search for failures


@pytest.fixture(scope="module")
def small():
    return run_s2_sweep(S2SweepConfig(**SMALL))


def test_the_defaults_are_the_papers_grid_shape_around_our_thresholds():
    from tograsp.memory.embedders import ColourShapeImageEmbedder
    from tograsp.memory.retrieval import resolve_image_threshold

    cfg = S2SweepConfig()
    assert len(cfg.grid()) == 24 and cfg.splits == ("tune", "test")
    defaults = resolve_image_threshold(RetrievalConfig(), ColourShapeImageEmbedder())  # the sweep's embedder
    assert (defaults.text_threshold, defaults.image_threshold, defaults.instance_threshold) in {
        (r.text_threshold, r.image_threshold, r.instance_threshold) for r in cfg.grid()}
    assert defaults.gate_threshold in cfg.gate_thresholds
    assert all(r.gate_threshold == defaults.gate_threshold for r in cfg.grid())  # the grid leaves the gate alone
    assert all(replace(r, gate_threshold=defaults.gate_threshold) == RetrievalConfig() for r in cfg.gates())
    assert grid_name(defaults) == "text 0.7 image 0.6 instance 0.5" and gate_name(defaults) == "gate 0.35"


def test_a_tiny_sweep_has_every_row_and_its_counts_come_from_the_scenes(small):
    config = small["config"]
    assert config["corrections_split"] == "tune" and small["corrections"]
    assert all(c["seed"] < 1000 for c in small["corrections"])  # corrections never come from test scenes
    seeds = config["seeds"]
    assert all(s < 1000 for s in seeds["tune"]) and all(s >= 1000 for s in seeds["test"])
    assert not set(seeds["tune"]) & set(seeds["test"])
    assert [r["name"] for r in small["retrieval_grid"]] == [
        f"text {t:g} image {i:g} instance {d:g}" for t in (0.7, 0.95) for i in (0.6, 0.9) for d in (0.05, 0.5)]
    assert [r["name"] for r in small["gate_sweep"]] == ["gate 0", "gate 0.35"]
    assert [r["is_default"] for r in small["gate_sweep"]] == [False, True]
    trials = small["trials"]
    assert sorted((r["split"], r["seed"]) for r in trials) == sorted(
        (split, seed) for split in ("tune", "test") for seed in seeds[split])
    for kind, rows in (("grid", small["retrieval_grid"]), ("gates", small["gate_sweep"])):
        for position, row in enumerate(rows):
            for split in ("tune", "test"):
                own = [t for t in trials if t["split"] == split]
                picked = [t["outcomes"][t[kind][position]] for t in own]
                assert row[split]["ssr"] == f"{sum(o['iou'] > 0.5 for o in picked)}/{len(own)}"
                assert row[split]["activated"] == f"{sum(o['experience_id'] is not None for o in picked)}/{len(own)}"
                assert 0.0 <= row[split]["ssr_rate"]["low"] <= row[split]["ssr_rate"]["high"] <= 1.0
    for trial in trials:
        ids = [o["experience_id"] for o in trial["outcomes"]]
        assert len(set(ids)) == len(ids) and None in ids  # distinct outcomes, always the one without memory
        assert trial["pipeline_runs"] == len(ids)  # one decision per outcome, none wasted
        assert all(o["error"] is None and 0.0 <= o["iou"] <= 1.0 for o in trial["outcomes"])
        # the gate at 0 activates nothing here (no instance is at distance 0)
        assert trial["outcomes"][trial["gates"][0]]["experience_id"] is None
    for split in ("tune", "test"):
        none = [next(o["iou"] for o in t["outcomes"] if o["experience_id"] is None)
                for t in trials if t["split"] == split]
        assert small["without_memory"][split]["ssr"] == f"{sum(iou > 0.5 for iou in none)}/{len(none)}"
    # each scene is told a paraphrase of its own split, not necessarily the corrected sentence
    for trial in trials:
        assert trial["instruction"] in paraphrases("scoop", trial["split"], "spoon")
    chosen = small["chosen"]
    assert chosen["retrieval"]["name"] in [r["name"] for r in small["retrieval_grid"]]
    best = max(r["tune"]["ssr_rate"]["successes"] for r in small["retrieval_grid"])
    assert chosen["retrieval"]["tune"]["ssr_rate"]["successes"] == best and "test" in chosen["retrieval"]


def test_without_per_trial_or_tune_there_are_no_rows_and_no_choice():
    result = run_s2_sweep(S2SweepConfig(**{**SMALL, "splits": ("test",), "per_trial": False,
                                           "text_thresholds": (0.7,), "image_thresholds": (0.6,),
                                           "instance_thresholds": (0.5,), "gate_thresholds": (0.35,)}))
    assert "trials" not in result and result["chosen"] is None and list(result["config"]["seeds"]) == ["test"]
    assert set(result["retrieval_grid"][0]) >= {"name", "text", "image", "instance", "is_default", "test"}
    assert "tune" not in result["retrieval_grid"][0] and result["retrieval_grid"][0]["is_default"]


def _misleading_correction(store, texts, images):
    """A correction of the scoop on its tune view that names the part the task does NOT allow (the bowl end)."""
    from tograsp.memory.hitl import make_experience, object_crop
    from tograsp.sim.world import SceneConfig, SimWorld

    task = task_definition("scoop")
    with SimWorld.from_seed(0, task.family, scene=SceneConfig(family=task.family, split="tune")) as world:
        rendered = world.render("angled")
    observation = rendered.observation
    pipeline = method_config(PipelineConfig(), "without_memory")
    pipeline = replace(pipeline, reachability=replace(pipeline.reachability, base_frame=observation.base_frame))
    selection = select_grasp(observation, task.instruction, pipeline)
    allowed = allowed_parts_mask(rendered.ground_truth, task.grasp_parts)
    parts = selection.parts
    worst = min(parts.ids, key=lambda i: mask_iou(parts.masks[parts.index_of(i)], allowed))
    shape = selection.record.result("parts")
    target = selection.target_mask if selection.target_mask is not None else selection.object_mask
    experience = make_experience(task.instruction, "scoop", "spoon", parts, [int(worst)], observation.rgb, target,
                                 shape.object_shape, shape.elongation, texts, images, "the wrong end, on purpose",
                                 source="test")
    store.add(experience, object_crop(observation.rgb, target))


def test_every_setting_gets_the_iou_of_its_own_decision(tmp_path):
    """The cached IoU of a setting equals a direct decision with a Recaller of that setting.

    With a correction that names the wrong end, the activated exemplar lowers the IoU, so a setting
    given the other outcome's IoU would show here.
    """
    from tograsp.bench.clutter import clutter_scenes
    from tograsp.memory.embedders import ColourShapeImageEmbedder, text_embedder
    from tograsp.memory.store import ExperienceStore
    from tograsp.sim.world import SimWorld

    texts, images = text_embedder("auto"), ColourShapeImageEmbedder()
    cfg = S2SweepConfig(tasks=("scoop",), trials=1)
    settings = [RetrievalConfig(gate_threshold=0.0), RetrievalConfig(image_threshold=0.95),  # strict: nothing
                RetrievalConfig(text_threshold=0.95, instance_threshold=1.0),  # loose on the instance
                RetrievalConfig(text_threshold=0.6, image_threshold=0.6, instance_threshold=0.05)]
    [(seed, task, scene)] = list(clutter_scenes(("scoop",), 1, "test", 3))
    with ExperienceStore(tmp_path / "memory.db") as store:
        _misleading_correction(store, texts, images)
        with SimWorld.from_seed(seed, task.family, scene=scene) as world:
            rendered = world.render("angled")
        observation = rendered.observation
        swept = _sweep_scene(observation, rendered.ground_truth, task, cfg, store, texts, images, settings)
        outcomes = swept["outcomes"]
        assert swept["recalled"] and len(outcomes) == 2 == swept["pipeline_runs"]
        assert outcomes[0]["computed_with"] == "retrieval defaults" and outcomes[0]["experience_id"] is not None
        assert [outcomes[i]["experience_id"] is None for i in swept["settings"]] == [True, True, False, True]
        assert outcomes[0]["iou"] < outcomes[1]["iou"]  # the wrong end taught: the outcomes differ
        allowed = allowed_parts_mask(rendered.ground_truth, task.grasp_parts)
        pipeline = method_config(PipelineConfig(), "with_memory")
        pipeline = replace(pipeline, reachability=replace(pipeline.reachability, base_frame=observation.base_frame))
        for retrieval, which in zip(settings[1:], swept["settings"][1:], strict=True):  # the first was decided
            selection = select_grasp(observation, task.instruction, pipeline,
                                     recaller=Recaller(store, texts, images, retrieval))
            region = selection.part_region_mask if selection.part_region_mask is not None else selection.object_mask
            assert round(mask_iou(region, allowed), 4) == outcomes[which]["iou"], retrieval
        # every setting activates: the region without an exemplar comes from the pipeline without memory
        alone = _sweep_scene(observation, rendered.ground_truth, task, cfg, store, texts, images, [settings[2]])
        assert [o["computed_with"] for o in alone["outcomes"]] == ["retrieval defaults", "without memory"]
        assert [o["iou"] for o in alone["outcomes"]] == [o["iou"] for o in outcomes]


def test_the_paraphrases_come_from_the_suite_split_by_split():
    from tograsp.bench.sentences import load_sentence_suite

    suite = {case.sentence: case for case in load_sentence_suite()}
    for split in ("tune", "test"):
        found = paraphrases("hang_cup", split, "cup")
        assert found and all(suite[s].split == split and suite[s].task == "hang_cup" and suite[s].expect == "spec"
                             and suite[s].target_object == "cup" for s in found)
    assert not set(paraphrases("cut", "tune")) & set(paraphrases("cut", "test"))
    with pytest.raises(InputError, match="paraphrases"):
        paraphrases("cut", "tune", "teapot")


def test_by_default_only_failures_the_correction_fixes_are_corrected(tmp_path):
    """Tune knife 31 is a failure the oracle fixes (the grounded region misses the handle); knife 17 is one no choice
    of candidates fixes. (Knife 18, whose steel blade the segmenter missed, was the first until the blade was seen
    by its rise.)"""
    from tograsp.bench.s2 import make_corrections
    from tograsp.memory.embedders import ColourShapeImageEmbedder, text_embedder
    from tograsp.memory.store import ExperienceStore

    assert S2SweepConfig().corrections_per_task == 2 and len(S2SweepConfig().correction_seeds) == 40
    texts, images = text_embedder("hashing"), ColourShapeImageEmbedder()
    with ExperienceStore(tmp_path / "memory.db") as store:
        made = make_corrections(store, ("cut",), (17, 31), "angled", PipelineConfig(), texts, images,
                                failures_per_task=1)
        assert [row["seed"] for row in made] == [31] and len(store) == 1
        assert made[0]["baseline_iou"] <= 0.5 < made[0]["iou"]
    with ExperienceStore(tmp_path / "every.db") as store:  # without the search every view is corrected
        made = make_corrections(store, ("cut",), (17, 31), "angled", PipelineConfig(), texts, images)
        assert [row["seed"] for row in made] == [17, 31] and made[0]["iou"] <= 0.5


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"instructions": "random"}, "instructions"), ({"corrections_per_task": 0}, "corrections_per_task"),
    ({"text_thresholds": ()}, "text_thresholds"), ({"gate_thresholds": ()}, "gate_thresholds"),
    ({"instance_thresholds": (-0.1, 0.5)}, "instance_thresholds"), ({"gate_thresholds": (-1.0,)}, "gate"),
    ({"image_thresholds": (1.5,)}, "image_thresholds"), ({"text_thresholds": (0.7, 0.7)}, "distinct"),
    ({"instance_thresholds": (float("inf"),)}, "finite"), ({"splits": ("train",)}, "splits"),
    ({"splits": ()}, "splits"), ({"splits": ("test", "test")}, "splits"), ({"trials": 0}, "trials"),
    ({"trials": True}, "trials"), ({"tasks": ()}, "tasks"), ({"tasks": ("juggle",)}, "one of"),
    ({"correction_seeds": ()}, "correction_seeds"), ({"success_iou": 0.0}, "success_iou"),
])
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(InputError, match=match):
        S2SweepConfig(**kwargs)


def test_the_cli_takes_its_options():
    from tograsp.cli import build_parser

    args = build_parser().parse_args(["bench", "s2-sweep", "--trials", "2", "--tasks", "comb,scoop", "--splits",
                                      "test", "--json", "--per-trial"])
    assert args.trials == 2 and args.tasks == "comb,scoop" and args.splits == "test" and args.json and args.per_trial
    defaults = build_parser().parse_args(["bench", "s2-sweep"])
    assert defaults.trials == 20 and defaults.splits == "tune,test" and defaults.tasks is None
    assert defaults.image_embedder == "colour-shape" == S2SweepConfig().image_embedder
    chosen = build_parser().parse_args(["bench", "s2-sweep", "--image-embedder", "efficientnet-lite0"])
    assert chosen.image_embedder == "efficientnet-lite0"
