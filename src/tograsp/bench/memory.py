"""Benchmark of experience retrieval (Hi-RAGrasp 3.2): part grounding with and without corrected experience.

Protocol, all in simulation:

1. **Corrections.** For every task, the pipeline (semantic isolation on) runs on
   ``train_seeds`` scenes with the task table's instruction; a simulated person (the
   oracle: it reads the simulator's part ground truth, which only the evaluation may)
   names the part candidates whose union best matches (IoU) the parts the task table
   allows, adding candidates while the IoU grows, and that correction is stored as an
   experience.
2. **Test.** On other seeds, each task is posed with a **different wording** (below),
   so the experience must be found by meaning, not by identical text. The pipeline
   runs twice, memory off and on; the grounded part region is compared with the
   ground truth (IoU > 0.5 = success; mIoU), and with ``execute`` the grasp is also
   executed and judged by the task table.

The paraphrases belong to the benchmark, not to the reasoner.
"""

from __future__ import annotations

import logging
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from tograsp.bench.segmentation import mask_iou
from tograsp.bench.tasks import TaskDefinition, judge, task_definition
from tograsp.core.errors import InputError, describe
from tograsp.core.stage_results import ParseResult, PartsResult, RecallResult
from tograsp.execution.routine import execute_ranked
from tograsp.memory.embedders import text_embedder
from tograsp.memory.hitl import make_experience, object_crop
from tograsp.memory.retrieval import Recaller, RetrievalConfig, resolve_image_threshold
from tograsp.memory.store import ExperienceStore
from tograsp.perception.profile import measured_profile
from tograsp.pipeline import PipelineConfig, select_grasp

__all__ = ["PARAPHRASES", "MemoryBenchConfig", "allowed_parts_mask", "oracle_correction", "oracle_part_choice",
           "run_memory_benchmark"]

logger = logging.getLogger(__name__)

#: Task -> the test-time wording (the corrections use the task table's instruction).
PARAPHRASES: dict[str, str] = {
    "sweep_with_hammer_head": "Clear the crumbs off the table with the hammer.",
    "hang_cup": "Put the cup on the hook of the mug tree.",
    "brush_oil": "Spread some oil over the pan with the brush.",
    "comb": "Tidy the hair with the comb.",
    "scoop": "Get some sugar out of the jar with the spoon.",
    "poke": "Pick up a piece of fruit with the fork.",
    "cut": "Slice the bread with the knife.",
    "hammer_nail": "Drive the nail into the board with the hammer.",
    "pour_travel_mug": "Fill the glass from the travel mug.",
    "pour_kettle": "Fill the cup with tea from the kettle.",
}


@dataclass(frozen=True)
class MemoryBenchConfig:
    """Settings of the memory benchmark.

    Attributes
    ----------
    tasks : tuple of str
        Tasks (keys of :data:`PARAPHRASES`).
    train_seeds : tuple of int
        Scenes the corrections are made on.
    test_seeds : int
        Test scenes per task: seeds ``test_seed`` ... ``test_seed + test_seeds - 1``.
    test_seed : int
        First test seed.
    camera : str
        Simulated camera.
    text_embedder : str
        ``"auto"``, ``"minilm"`` or ``"hashing"``.
    image_embedder : str
        Image-embedder backend of the experiences (``"colour-shape"``, the default, which the S2
        thresholds were swept with, or ``"efficientnet-lite0"``); retrieval's object threshold is its own.
    retrieval : RetrievalConfig
        Thresholds.
    execute : bool
        Also execute the grasps and judge them.
    success_iou : float
        IoU above which a region counts as a success.
    pipeline : PipelineConfig
        Base settings (semantic isolation and the critic are switched on).
    """

    tasks: tuple[str, ...] = tuple(PARAPHRASES)
    train_seeds: tuple[int, ...] = (100,)
    test_seeds: int = 5
    test_seed: int = 0
    camera: str = "angled"
    text_embedder: str = "auto"
    image_embedder: str = "colour-shape"
    retrieval: RetrievalConfig = field(default_factory=RetrievalConfig)
    execute: bool = False
    success_iou: float = 0.5
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)


def allowed_parts_mask(truth, parts: tuple[str, ...]):
    """The visible pixels of instance 1 (the target) on the ground-truth parts named ``parts``."""
    ids = [pid for pid, name in truth.part_names.items() if name.split("/")[-1] in parts]
    return np.isin(truth.part_mask, ids) & (truth.instance_mask == 1)


def oracle_part_choice(parts, allowed) -> tuple[list[int], float]:
    """Greedy: add the candidate that raises the IoU of the union with ``allowed`` most, while it rises.

    Only candidates whose labels share a cue word with the first choice are added (one cue).
    """
    from tograsp.memory.hitl import shared_cue

    chosen: list[int] = []
    union = np.zeros_like(allowed)
    best = 0.0
    while True:
        gains = []
        for index, mask in enumerate(parts.masks):
            cid = index + parts.first_id
            if cid in chosen:
                continue
            try:
                shared_cue([parts.labels[i - parts.first_id] for i in chosen] + [parts.labels[index]])
            except InputError:
                continue
            gains.append((mask_iou(union | mask, allowed), cid, mask))
        if not gains:
            break
        iou, cid, mask = max(gains, key=lambda g: (g[0], -g[1]))
        if iou <= best:
            break
        chosen, union, best = chosen + [cid], union | mask, iou
    return (chosen or [parts.first_id]), best


def oracle_correction(store: ExperienceStore, task: TaskDefinition, seed: int, scene: Any, camera: str,
                      pipeline: PipelineConfig, texts: Any, images: Any,
                      only_fixing_iou: float | None = None) -> dict[str, Any] | None:
    """Render the seeded single-object scene, run ``pipeline`` and store the oracle's correction of it.

    The oracle (:func:`oracle_part_choice`) names the part candidates that best match the parts
    ``task`` allows; the correction is stored in ``store`` as an experience with the object's crop.
    With ``only_fixing_iou``, only where the correction fixes a failure: the pipeline's own task
    region has at most that IoU with the allowed parts and the oracle's choice more (Hi-RAGrasp
    built its experience base from corrections of typical baseline failures).

    Returns
    -------
    dict or None
        ``task``, ``seed``, ``part_cue``, ``chosen`` (candidate IDs), ``iou`` (of their union with
        the allowed parts) and ``baseline_iou`` (of the pipeline's own region); None when the
        pipeline found no part candidates, or, with ``only_fixing_iou``, the correction would fix no
        failure (nothing is stored).
    """
    from tograsp.sim.world import SimWorld

    with SimWorld.from_seed(seed, task.family, scene=scene) as world:
        rendered = world.render(camera)
    observation, truth = rendered.observation, rendered.ground_truth
    pipeline = replace(pipeline, reachability=replace(pipeline.reachability, base_frame=observation.base_frame))
    selection = select_grasp(observation, task.instruction, pipeline)
    if selection.parts is None or not len(selection.parts):
        return None
    allowed = allowed_parts_mask(truth, task.grasp_parts)
    own = selection.part_region_mask if selection.part_region_mask is not None else selection.object_mask
    baseline = mask_iou(own, allowed)
    chosen, best = oracle_part_choice(selection.parts, allowed)
    if only_fixing_iou is not None and not baseline <= only_fixing_iou < best:
        return None
    parts_out: PartsResult = selection.record.result("parts")
    parsed: ParseResult = selection.record.result("parse")
    target = selection.target_mask if selection.target_mask is not None else selection.object_mask
    experience = make_experience(
        task.instruction, parsed.task.action if parsed.task is not None else "", task.family.replace("_", " "),
        selection.parts, chosen, observation.rgb, target, parts_out.object_shape or "upright",
        parts_out.elongation or 1.0, texts, images,
        f"oracle: candidates {chosen} match {list(task.grasp_parts)} with IoU {best:.2f}", source="oracle:simulator",
        shape_profile=measured_profile(observation, target, selection.table_z_m))
    store.add(experience, object_crop(observation.rgb, target))
    return {"task": task.name, "seed": seed, "part_cue": experience.part_cue, "chosen": chosen, "iou": best,
            "baseline_iou": baseline}


def run_memory_benchmark(config: MemoryBenchConfig | None = None) -> dict[str, Any]:
    """Make the corrections, then test memory off and on; see the module docstring."""
    from tograsp.backends import backend_instance
    from tograsp.sim.robot import SimRobot
    from tograsp.sim.world import SceneConfig, SimWorld

    cfg = config or MemoryBenchConfig()
    unknown = [t for t in cfg.tasks if t not in PARAPHRASES]
    if unknown or cfg.test_seeds < 1 or not cfg.train_seeds:
        raise InputError(describe("tasks/test_seeds/train_seeds", f"tasks among {sorted(PARAPHRASES)}, test_seeds "
                                  ">= 1 and at least one train seed", (unknown, cfg.test_seeds, cfg.train_seeds)))
    texts = text_embedder(cfg.text_embedder)
    images = backend_instance("image_embedder", cfg.image_embedder)
    base = replace(cfg.pipeline, semantic_isolation=True, critic=True)
    corrections: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as folder, ExperienceStore(Path(folder) / "memory.db") as store:
        for task_name in cfg.tasks:
            task = task_definition(task_name)
            for seed in cfg.train_seeds:
                made = oracle_correction(store, task, seed, SceneConfig(family=task.family), cfg.camera, base,
                                         texts, images)
                if made is not None:
                    corrections.append(made)
        recaller = Recaller(store, texts, images, cfg.retrieval)
        for task_name in cfg.tasks:
            task = task_definition(task_name)
            for i in range(cfg.test_seeds):
                seed = cfg.test_seed + i
                for memory in (False, True):
                    with SimWorld.from_seed(seed, task.family, scene=SceneConfig(family=task.family)) as world:
                        rendered = world.render(cfg.camera)
                        observation, truth = rendered.observation, rendered.ground_truth
                        pipeline = replace(base, memory=memory, reachability=replace(
                            base.reachability, base_frame=observation.base_frame))
                        selection = select_grasp(observation, PARAPHRASES[task_name], pipeline, recaller=recaller)
                        region = selection.part_region_mask if selection.part_region_mask is not None \
                            else selection.object_mask
                        recall: RecallResult | None = selection.record.result("recall") if memory else None
                        row: dict[str, Any] = {
                            "task": task_name, "seed": seed, "memory": memory,
                            "iou": mask_iou(region, allowed_parts_mask(truth, task.grasp_parts)),
                            "recall": recall.level if recall is not None else None,
                            "activated": recall.activated if recall is not None else None,
                        }
                        if cfg.execute:
                            valid = False
                            if selection.ranked:
                                robot = SimRobot(world)
                                report = execute_ranked(robot, selection.ranked, 3)
                                valid = bool(report.success and judge(task_name, robot.outcomes[-1]).valid)
                            row["task_valid"] = valid
                    rows.append(row)
                    logger.info("%s seed %d memory %s: IoU %.2f", task_name, seed, memory, row["iou"])

    def summary(selected: list[dict[str, Any]]) -> dict[str, Any]:
        ious = [r["iou"] for r in selected]
        out = {"mIoU": round(float(np.mean(ious)), 3),
               "success": f"{sum(v > cfg.success_iou for v in ious)}/{len(ious)}"}
        if cfg.execute:
            out["task_valid"] = f"{sum(r['task_valid'] for r in selected)}/{len(selected)}"
        return out

    return {
        "config": {"tasks": list(cfg.tasks), "train_seeds": list(cfg.train_seeds), "test_seeds": cfg.test_seeds,
                   "test_seed": cfg.test_seed, "camera": cfg.camera, "text_embedder": texts.name,
                   "image_embedder": images.name, "retrieval": resolve_image_threshold(cfg.retrieval, images),
                   "execute": cfg.execute},
        "corrections": corrections,
        "without_memory": summary([r for r in rows if not r["memory"]]),
        "with_memory": summary([r for r in rows if r["memory"]]),
        "activated": f"{sum(bool(r['activated']) for r in rows if r['memory'])}/{sum(r['memory'] for r in rows)}",
        "by_task": {t: {"without_memory": summary([r for r in rows if r["task"] == t and not r["memory"]]),
                        "with_memory": summary([r for r in rows if r["task"] == t and r["memory"]])}
                    for t in cfg.tasks},
        "trials": rows,
    }
