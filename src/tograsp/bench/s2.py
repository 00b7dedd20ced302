"""Hi-RAGrasp's real-robot experiment (S2 4.3, Tables 7-8) in simulation: 8 tasks x 3 methods in clutter.

Protocol:

1. **Scenes.** For each of the paper's 8 tasks (cut with the knife, poke with the fork, scoop with
   the spoon, hammer a nail, sweep with the hammer's head, hang the cup, brush oil, comb),
   ``trials`` cluttered scenes of 4-6 objects from at least ``min_categories`` families, the
   task's object among distractors in random poses (:func:`tograsp.bench.clutter.clutter_scenes`,
   seeds of ``split``; object 1 is the target).
2. **Corrections** (for the memory method only). For every task, a simulated person corrects the
   pipeline without memory on single-object scenes of the **tune** split: the oracle of
   :mod:`tograsp.bench.memory` names the part candidates that best match the parts the task table
   allows, stored as experiences. As the paper built its experience base from typical baseline
   failures, only views where the pipeline's own task region fails and the oracle's choice
   succeeds are corrected, the first ``corrections_per_task`` of ``correction_seeds``
   (:func:`make_corrections`); ``corrections_per_task=None`` corrects every seed given. The test
   scenes never provide a correction.
3. **Methods**, all on one grasp proposer (the configured one, antipodal by default), one
   decision and **one attempt** per scene:

   * ``object_mask``: the instruction picks the target among the objects, and grasps are taken
     anywhere on its mask, best proposal score first (the paper's AnyGrasp row on the
     GroundedSAM mask): ``semantic_isolation`` on, ``part_isolation`` and the critic off;
   * ``without_memory``: the full pipeline (part isolation, rule critic) without experience
     (the paper's "Baseline");
   * ``with_memory``: the same with the corrections recalled (the paper's "Ours").
4. **Scores.** The executed grasp is judged by the task table (lifted, held, on the allowed
   part, clear of the parts to keep free, the right object): *grasp success*, as the paper's
   Table 8. The grounded region (``Selection.part_region_mask``) against the target's visible
   pixels on the allowed parts: IoU > ``success_iou`` is a *segmentation success* (SSR, Table 7),
   with the mean IoU. Wilson 95% intervals on the counts.

The paper measured each method 20 times per task on a real robot with learned perception and a
VLM; the differences are listed in ``docs/benchmarks.md``.
"""

from __future__ import annotations

import dataclasses
import logging
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from tograsp.bench.clutter import clutter_scenes
from tograsp.bench.memory import allowed_parts_mask, oracle_correction
from tograsp.bench.segmentation import mask_iou
from tograsp.bench.stats import rate
from tograsp.bench.tasks import TaskDefinition, task_definition
from tograsp.core.errors import InputError, ToGraspError, describe
from tograsp.core.stage_results import RecallResult
from tograsp.memory.embedders import ImageEmbedder, TextEmbedder, text_embedder
from tograsp.memory.retrieval import Recaller, RetrievalConfig
from tograsp.memory.store import ExperienceStore
from tograsp.pipeline import PipelineConfig, execute_selection, select_grasp

__all__ = ["S2_TASKS", "S2_METHODS", "PAPER", "S2BenchConfig", "check_corrections_per_task", "make_corrections",
           "method_config", "run_s2_benchmark"]

logger = logging.getLogger(__name__)

#: The paper's 8 task instructions, as rows of the task table.
S2_TASKS = ("cut", "poke", "scoop", "hammer_nail", "sweep_with_hammer_head", "hang_cup", "brush_oil", "comb")
#: Methods: name -> what it is (see the module docstring).
S2_METHODS = {
    "object_mask": "grasps anywhere on the target's mask, best score first (the paper's AnyGrasp row)",
    "without_memory": "part isolation and the rule critic, no experience (the paper's Baseline)",
    "with_memory": "the same with corrected experience recalled (the paper's Ours)",
}
#: The paper's averages over its 8 tasks x 20 real trials (S2 Tables 7-8), percent; None: not reported.
PAPER = {
    "grasp_success": {"object_mask": 46.25, "without_memory": 44.375, "with_memory": 75.0},
    "task_region_ssr": {"object_mask": None, "without_memory": 50.0, "with_memory": 90.0},
}


@dataclass(frozen=True)
class S2BenchConfig:
    """Settings of the S2 benchmark.

    Attributes
    ----------
    tasks : tuple of str
        Rows of the task table (default: the paper's 8).
    trials : int
        Scenes per task (the paper: 20).
    split : {"tune", "test"}
        Generator split of the scenes (reported numbers: ``"test"``).
    min_categories : int
        Fewest object families in a scene (the paper: at least 3).
    methods : tuple of str
        Keys of :data:`S2_METHODS`.
    correction_seeds : tuple of int
        Tune-split single-object scenes per task searched, in order, for the corrections.
    corrections_per_task : int or None
        Most corrections per task, of baseline failures the oracle fixes (None: every seed of
        ``correction_seeds`` is corrected, whatever the baseline did).
    camera : str
        Simulated camera.
    text_embedder : str
        ``"auto"``, ``"minilm"`` or ``"hashing"`` for the experiences.
    image_embedder : str
        Image-embedder backend of the experiences (``"colour-shape"``, the default, which the S2
        thresholds were swept with, or ``"efficientnet-lite0"``); retrieval's object threshold is its own.
    retrieval : RetrievalConfig
        Thresholds of the recall.
    success_iou : float
        IoU above which a grounded region counts as a segmentation success.
    pipeline : PipelineConfig
        Base settings; each method sets its switches.
    """

    tasks: tuple[str, ...] = S2_TASKS
    trials: int = 20
    split: str = "test"
    min_categories: int = 3
    methods: tuple[str, ...] = tuple(S2_METHODS)
    correction_seeds: tuple[int, ...] = tuple(range(40))
    corrections_per_task: int | None = 2
    camera: str = "angled"
    text_embedder: str = "auto"
    image_embedder: str = "colour-shape"
    retrieval: RetrievalConfig = field(default_factory=RetrievalConfig)
    success_iou: float = 0.5
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in S2_METHODS]
        if unknown or not self.methods:
            raise InputError(describe("S2BenchConfig.methods", f"a non-empty subset of {list(S2_METHODS)}",
                                      repr(self.methods)))
        for task in self.tasks:
            task_definition(task)  # an unknown task fails here, naming the table
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise InputError(describe("S2BenchConfig.trials", "an integer >= 1", repr(self.trials)))
        if self.split not in ("tune", "test"):
            raise InputError(describe("S2BenchConfig.split", "'tune' or 'test'", repr(self.split)))
        check_corrections_per_task("S2BenchConfig", self.corrections_per_task)
        if "with_memory" in self.methods and not self.correction_seeds:
            raise InputError(describe("S2BenchConfig.correction_seeds", "at least one tune seed for with_memory",
                                      repr(self.correction_seeds)))
        if not 0.0 < self.success_iou < 1.0:
            raise InputError(describe("S2BenchConfig.success_iou", "an IoU in (0, 1)", repr(self.success_iou)))


def check_corrections_per_task(owner: str, value: object) -> None:
    """Refuse a ``corrections_per_task`` that is neither None nor an integer >= 1 (``owner`` names the config)."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
        raise InputError(describe(f"{owner}.corrections_per_task", "an integer >= 1, or None", repr(value)))


def method_config(base: PipelineConfig, method: str) -> PipelineConfig:
    """The pipeline settings of one method of :data:`S2_METHODS`: ``base`` with the method's switches.

    Parameters
    ----------
    base : PipelineConfig
        Settings shared by every method (proposer, gripper, ...).
    method : str
        A key of :data:`S2_METHODS`.

    Returns
    -------
    PipelineConfig
        ``object_mask``: semantic isolation on, part isolation, critic and memory off; the other
        two: semantic and part isolation and the critic on, memory on for ``with_memory`` only.
    """
    if method == "object_mask":
        return replace(base, semantic_isolation=True, part_isolation=False, critic=False, memory=False)
    return replace(base, semantic_isolation=True, part_isolation=True, critic=True, memory=method == "with_memory")


def make_corrections(store: ExperienceStore, tasks: tuple[str, ...], seeds: tuple[int, ...], camera: str,
                     pipeline: PipelineConfig, texts: TextEmbedder, images: ImageEmbedder, *,
                     failures_per_task: int | None = None, success_iou: float = 0.5) -> list[dict[str, Any]]:
    """The oracle's corrections of ``without_memory`` on tune single-object scenes, stored in ``store``.

    For every task and seed, :func:`tograsp.bench.memory.oracle_correction` renders the seeded
    single-object scene of the **tune** split, runs the pipeline without memory and stores the
    oracle's choice of part candidates as an experience. With ``failures_per_task``, the seeds are
    searched in order and only views whose own task region is not a segmentation success (IoU at
    most ``success_iou``) while the oracle's choice is one are corrected, up to that many per task:
    Hi-RAGrasp's experience base holds corrections of typical baseline failures (S2 3.1), not of
    views the rules already get (nor of views no choice of candidates fixes).

    Parameters
    ----------
    store : ExperienceStore
        Where the experiences go.
    tasks : tuple of str
        Rows of the task table.
    seeds : tuple of int
        Tune-split seeds, one correction each per task (with ``failures_per_task``: the seeds searched).
    camera : str
        Simulated camera.
    pipeline : PipelineConfig
        Base settings (the ``without_memory`` switches are set here, :func:`method_config`).
    texts, images : TextEmbedder, ImageEmbedder
        Embedders of the experiences.
    failures_per_task : int, optional
        Correct baseline failures only, at most this many per task (None: every seed).
    success_iou : float
        The IoU above which the baseline's region is a success (not corrected).

    Returns
    -------
    list of dict
        One row per stored correction (``task``, ``seed``, ``part_cue``, ``chosen``, ``iou`` and
        ``baseline_iou`` rounded to 4 places), in task then seed order; a scene without part
        candidates stores nothing, nor, with ``failures_per_task``, a view the correction does not fix.
    """
    from tograsp.sim.world import SceneConfig

    corrections: list[dict[str, Any]] = []
    for name in tasks:
        task = task_definition(name)
        stored = 0
        for seed in seeds:
            if failures_per_task is not None and stored >= failures_per_task:
                break
            made = oracle_correction(store, task, seed, SceneConfig(family=task.family, split="tune"), camera,
                                     method_config(pipeline, "without_memory"), texts, images,
                                     only_fixing_iou=success_iou if failures_per_task is not None else None)
            if made is not None:
                stored += 1
                corrections.append({**made, "iou": round(made["iou"], 4),
                                    "baseline_iou": round(made["baseline_iou"], 4)})
    return corrections


def _trial(task: TaskDefinition, seed: int, scene: Any, method: str, cfg: S2BenchConfig,
           recaller: Recaller | None) -> dict[str, Any]:
    """One method on one scene: decide, execute the first grasp, judge; the region's IoU with the truth."""
    from tograsp.sim.robot import SimRobot
    from tograsp.sim.world import SimWorld

    row: dict[str, Any] = {"task": task.name, "seed": seed, "method": method, "executed": False, "held": False,
                           "task_valid": False, "iou": 0.0, "reasons": [], "recall": None, "error": None,
                           "task_possible": True}
    with SimWorld.from_seed(seed, task.family, scene=scene) as world:
        row["families"] = [o.family for o in world.objects]
        row["task_possible"] = all(part in world.objects[0].part_roles for part in task.required_parts)
        rendered = world.render(cfg.camera)
        observation, truth = rendered.observation, rendered.ground_truth
        pipeline = method_config(cfg.pipeline, method)
        pipeline = replace(pipeline, reachability=replace(pipeline.reachability, base_frame=observation.base_frame))
        try:
            selection = select_grasp(observation, task.instruction, pipeline,
                                     recaller=recaller if method == "with_memory" else None)
        except ToGraspError as exc:  # a failed trial with its reason, not a crash
            row.update(error=f"{type(exc).__name__}: {exc}", reasons=[f"pipeline error: {type(exc).__name__}"])
            return row
        region = selection.part_region_mask if selection.part_region_mask is not None else selection.object_mask
        row["iou"] = round(mask_iou(region, allowed_parts_mask(truth, task.grasp_parts)), 4)
        if method == "with_memory" and selection.record.has_stage("recall"):
            recall: RecallResult = selection.record.result("recall")
            row["recall"] = {"level": recall.level, "activated": recall.activated}
        robot = SimRobot(world, target=world.object_names[1])  # judged on the target, whatever was grasped
        report, _ = execute_selection(selection, robot, 1)
        if report is None:
            row["reasons"] = [str(selection.record.fallbacks.get("critic", "no reachable candidate"))]
            return row
        verdict = task.judge(robot.outcomes[-1])
        row.update(executed=True, held=bool(report.success), task_valid=bool(report.success and verdict.valid),
                   reasons=list(verdict.reasons))
    return row


def _summary(rows: list[dict[str, Any]], success_iou: float) -> dict[str, Any]:
    valid = rate(sum(r["task_valid"] for r in rows), len(rows))
    segmented = rate(sum(r["iou"] > success_iou for r in rows), len(rows))
    return {"grasp_success": f"{valid.successes}/{valid.trials}", "grasp_success_rate": dataclasses.asdict(valid),
            "task_region_ssr": f"{segmented.successes}/{segmented.trials}",
            "task_region_ssr_rate": dataclasses.asdict(segmented),
            "mIoU": round(float(np.mean([r["iou"] for r in rows])), 3) if rows else 0.0,
            "executed": f"{sum(r['executed'] for r in rows)}/{len(rows)}",
            "task_possible": sum(r.get("task_possible", True) for r in rows),
            "errors": sum(r["error"] is not None for r in rows)}


def run_s2_benchmark(config: S2BenchConfig | None = None) -> dict[str, Any]:
    """Make the corrections, then run every method on every scene; see the module docstring.

    Returns
    -------
    dict
        ``config``, ``paper`` (:data:`PAPER`), ``corrections``, ``methods`` (method -> summary:
        ``grasp_success`` and ``task_region_ssr`` as ``"k/n"`` with their Wilson intervals,
        ``mIoU``, ``executed``, ``errors``), ``by_task`` (task -> method -> summary), ``total_s``
        and ``trials`` (one row per scene and method).

    Raises
    ------
    InputError
        For a bad configuration, or a split without enough cluttered scenes.
    BackendUnavailableError
        Without MuJoCo (``pip install 'tograsp[sim]'``).
    """
    from tograsp.backends import backend_instance

    cfg = config or S2BenchConfig()
    started = time.perf_counter()
    texts = text_embedder(cfg.text_embedder)
    images = backend_instance("image_embedder", cfg.image_embedder)
    scenes = list(clutter_scenes(cfg.tasks, cfg.trials * len(cfg.tasks), cfg.split, cfg.min_categories))
    corrections: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as folder, ExperienceStore(Path(folder) / "memory.db") as store:
        recaller = None
        if "with_memory" in cfg.methods:
            corrections = make_corrections(store, cfg.tasks, cfg.correction_seeds, cfg.camera, cfg.pipeline, texts,
                                           images, failures_per_task=cfg.corrections_per_task,
                                           success_iou=cfg.success_iou)
            recaller = Recaller(store, texts, images, cfg.retrieval)
        for seed, task, scene in scenes:
            for method in cfg.methods:
                row = _trial(task, seed, scene, method, cfg, recaller)
                rows.append(row)
                logger.info("s2 %s seed %d %s: task-valid %s, IoU %.2f", task.name, seed, method, row["task_valid"],
                            row["iou"])
    return {
        "config": {"tasks": list(cfg.tasks), "trials": cfg.trials, "split": cfg.split,
                   "min_categories": cfg.min_categories, "methods": list(cfg.methods),
                   "correction_seeds": list(cfg.correction_seeds), "corrections_split": "tune",
                   "corrections_per_task": cfg.corrections_per_task,
                   "corrections_of": "baseline failures" if cfg.corrections_per_task is not None else "every seed",
                   "camera": cfg.camera, "text_embedder": texts.name, "image_embedder": images.name,
                   "success_iou": cfg.success_iou, "max_attempts": 1, "proposer": cfg.pipeline.proposer,
                   "seeds": [seed for seed, _, _ in scenes]},
        "paper": PAPER,
        "corrections": corrections,
        "methods": {m: _summary([r for r in rows if r["method"] == m], cfg.success_iou) for m in cfg.methods},
        "by_task": {t: {m: _summary([r for r in rows if r["task"] == t and r["method"] == m], cfg.success_iou)
                        for m in cfg.methods} for t in cfg.tasks},
        "total_s": round(time.perf_counter() - started, 1),
        "trials": rows,
    }
