"""Benchmark of instance splitting in clutter: the segmenter's instances and the target choice, without and with it.

Scenes are Hi-RAGrasp's setting: 4-6 objects (``SceneConfig(clutter=True)``) of at least
``min_categories`` object families, drawn from one split of the generators with that split's
seeds (:func:`tograsp.sim.objects.split_seeds`: tune 0-999, test 1000-1999). The k-th
scene is posed for task ``tasks[k % len(tasks)]`` (its family is the target, object 1) on
the next seed of the split whose objects span enough families. Each scene is rendered once
(``camera``) and read twice: by the tabletop segmenter as configured without splitting
(``"before"``) and with it (``"after"``, :attr:`TabletopSegmenterConfig.split`). With another
object segmenter in ``pipeline.object_segmenter`` (a registry backend such as
``"grounded-sam"``, its settings from ``pipeline.backend_options``), the scene is read once,
by that backend, and the reading is named after it.

(a) Instances. Every ground-truth instance with at least ``min_instance_px`` visible pixels
is matched to the candidate of highest IoU; reported are the share with IoU >
``success_iou`` and the mean IoU. An *under-segmentation* is a candidate holding at least
half of the visible pixels of two or more instances; an *over-segmentation* is an instance
of which two or more candidates, each lying mostly (over half its pixels) on it, hold at
least a fifth of its pixels.

(b) Target choice. The pipeline runs on the scene with the task's instruction (semantic
isolation on, offline reasoners), as in :mod:`tograsp.bench.objects`, with either
segmenter; its objects stage's chosen region (``Selection.object_mask``, the chosen
candidate with the fragments the pipeline merges into it) is compared with the target's
ground truth: correct when the reasoner chose and the IoU exceeds ``success_iou``. The
ceiling counts scenes where some candidate has IoU > ``success_iou`` with the target.

(c) Taught objects (``taught_views`` > 0). A person has taught every family of the generator
by ``taught_views`` corrections ("this is the hammer") on single-object views of the **tune**
split (seeds 0 ..., the object cut out by the simulator's mask, as the correction page's
chosen candidate would be); each reading's candidates are then recognised among the taught
names (:func:`tograsp.memory.recognition.recognise_target`, image embedder ``taught_embedder``,
names as the knowledge spells them) and the chosen candidate scored as in (b) (the candidate
itself: no fragments merged): ``taught`` by the look alone, ``taught_sizes`` by the look and the
measured sizes (those the reasoner of (b) reads), ``taught_shapes`` by the look, the sizes and the
footprint profiles (each taught view's against each candidate's, :mod:`tograsp.perception.profile`),
``taught_both`` the same over the candidates of both readings (:func:`tograsp.pipeline.object_hypotheses`:
what the pipeline does by default, ``PipelineConfig.recognise_first`` and ``recognise_both_readings``;
with another object segmenter, its candidates alone); ``reasoner_then_*`` in the summary is the other
order, the reasoner's choice (b) where it chooses and the recognition where it declines.

The segmenter's own time per scene (process time, one core) is reported for both.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, is_dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tograsp.bench.objects import ObjectBenchConfig
from tograsp.bench.segmentation import mask_iou
from tograsp.bench.tasks import TaskDefinition, task_definition
from tograsp.core.errors import InputError, ToGraspError, describe
from tograsp.core.observation import Observation
from tograsp.core.stage_results import ObjectsResult
from tograsp.memory.recognition import RecognitionConfig, recognise_target
from tograsp.perception.profile import ShapeProfile, measured_profile
from tograsp.perception.tabletop import TabletopSegmentation, TabletopSegmenterConfig, segment_tabletop
from tograsp.pipeline import (
    PipelineConfig,
    object_hypotheses,
    select_grasp,
    table_height_m,
)
from tograsp.reasoning.objects import ObjectSize, size_likelihoods

__all__ = ["ClutterBenchConfig", "clutter_scenes", "instance_scores", "object_stage_trial", "run_clutter_benchmark"]

logger = logging.getLogger(__name__)

#: The two readings of every scene by the tabletop segmenter: without and with instance splitting.
VARIANTS = ("before", "after")


@dataclass(frozen=True)
class ClutterBenchConfig:
    """Settings of the clutter benchmark.

    Attributes
    ----------
    split : {"tune", "test"}
        Generator split of the objects and the seeds the scenes are drawn from.
    scenes : int
        Number of scenes.
    tasks : tuple of str
        Tasks of the evaluation's table, in turn (default: those of :mod:`tograsp.bench.objects`).
    min_categories : int
        Least number of object families in a scene.
    camera : str
        Simulated camera.
    success_iou : float
        IoU above which an instance or a target counts as found (0.5 in Hi-RAGrasp).
    min_instance_px : int
        Ground-truth instances with fewer visible pixels are not scored (the segmenter's
        smallest candidate by default).
    target_choice : bool
        Also run the pipeline's objects stage (b); off, only the instances (a) are scored.
    segmenter : TabletopSegmenterConfig
        The tabletop segmenter; ``"before"`` reads the scene with ``split=False``, ``"after"`` with
        ``split=True``.
    pipeline : PipelineConfig
        Base settings of the target choice (with the tabletop segmenter, its settings are replaced by
        the reading's). Its ``object_segmenter`` names the segmenter under test.
    taught_views : int
        Taught views per family for (c); 0 (the default) skips it.
    taught_embedder : str
        Image-embedder backend of (c).
    recognition : RecognitionConfig
        Settings of the recognition in (c).
    """

    split: str = "tune"
    scenes: int = 45
    tasks: tuple[str, ...] = ObjectBenchConfig().tasks
    min_categories: int = 3
    camera: str = "angled"
    success_iou: float = 0.5
    min_instance_px: int = 150
    target_choice: bool = True
    segmenter: TabletopSegmenterConfig = field(default_factory=TabletopSegmenterConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    taught_views: int = 0
    taught_embedder: str = "efficientnet-lite0"
    recognition: RecognitionConfig = field(default_factory=RecognitionConfig)

    def __post_init__(self) -> None:
        if isinstance(self.taught_views, bool) or not isinstance(self.taught_views, int) or \
                not 0 <= self.taught_views <= 100:
            raise InputError(describe("ClutterBenchConfig.taught_views", "an integer in [0, 100]", self.taught_views))
        if self.split not in ("tune", "test"):
            raise InputError(describe("ClutterBenchConfig.split", "'tune' or 'test'", repr(self.split)))
        if self.scenes < 1 or not self.tasks:
            raise InputError(describe("ClutterBenchConfig.scenes/tasks", "at least one scene and one task",
                                      (self.scenes, list(self.tasks))))
        if not 1 <= self.min_categories <= 6:
            raise InputError(describe("ClutterBenchConfig.min_categories", "1 to 6 (scenes hold 4-6 objects)",
                                      self.min_categories))
        for task in self.tasks:
            task_definition(task)


def instance_scores(masks: NDArray[np.bool_], instance_mask: NDArray[np.integer], min_instance_px: int = 150,
                    success_iou: float = 0.5) -> dict[str, Any]:
    """Score object candidates against ground-truth instances; see the module docstring, (a).

    Parameters
    ----------
    masks : numpy.ndarray of bool, shape (N, H, W)
        The candidates.
    instance_mask : numpy.ndarray of int, shape (H, W)
        Ground-truth object id per pixel, 0 for none.
    min_instance_px : int
        Instances with fewer visible pixels are left out.
    success_iou : float

    Returns
    -------
    dict
        ``ious`` (best IoU per scored instance id), ``found`` (how many exceed ``success_iou``),
        ``instances``, ``under`` and ``over`` (counts).
    """
    masks = np.asarray(masks, bool).reshape(-1, *instance_mask.shape)
    ids, counts = np.unique(instance_mask[instance_mask > 0], return_counts=True)
    scored = [int(i) for i, c in zip(ids, counts, strict=True) if c >= min_instance_px]
    truth = {i: instance_mask == i for i in scored}
    flat = masks.reshape(len(masks), instance_mask.size)
    cand_px = flat.sum(axis=1)
    overlap = {i: (flat & t.reshape(1, -1)).sum(axis=1) for i, t in truth.items()}  # (N,) per instance
    ious: dict[int, float] = {}
    for i, t in truth.items():
        union = cand_px + t.sum() - overlap[i]
        ious[i] = float(np.max(overlap[i] / np.maximum(union, 1))) if len(masks) else 0.0
    holds_half = np.array([overlap[i] >= 0.5 * truth[i].sum() for i in scored]).reshape(len(scored), len(masks))
    under = int((holds_half.sum(axis=0) >= 2).sum()) if scored else 0
    over = sum(int(((overlap[i] >= 0.2 * truth[i].sum()) & (overlap[i] > 0.5 * cand_px)).sum() >= 2) for i in scored)
    return {"ious": ious, "found": sum(v > success_iou for v in ious.values()), "instances": len(scored),
            "under": under, "over": over}


def object_stage_trial(observation: Observation, target: NDArray[np.bool_], task: TaskDefinition,
                       pipeline: PipelineConfig, success_iou: float = 0.5,
                       instance_mask: NDArray[np.integer] | None = None,
                       families: list[str] | None = None) -> dict[str, Any]:
    """The pipeline's objects stage on one scene, scored against the target's ground-truth mask.

    Runs :func:`~tograsp.pipeline.select_grasp` as :mod:`tograsp.bench.objects` does (semantic
    isolation on, the gate in the observation's base frame) and reads the objects stage.

    Returns
    -------
    dict
        ``chose`` (the reasoner picked a candidate), ``target_id``, ``iou`` (of the chosen
        region with ``target``, 0 without a choice), ``correct`` (chose and IoU >
        ``success_iou``), ``chosen_family`` (with ``instance_mask`` and ``families``, one per
        instance id from 1: the family of the instance the chosen region covers most, None
        without a choice) and ``error`` (the pipeline's error, None when it ran).
    """
    pipeline = replace(pipeline, semantic_isolation=True,
                       reachability=replace(pipeline.reachability, base_frame=observation.base_frame))
    try:
        selection = select_grasp(observation, task.instruction, pipeline)
    except ToGraspError as exc:  # counted as no choice, with the reason in the row
        logger.warning("clutter benchmark: the pipeline failed on task %s: %s", task.name, exc)
        return {"chose": False, "target_id": None, "iou": 0.0, "correct": False, "chosen_family": None,
                "error": f"{type(exc).__name__}: {exc}"}
    objects_result: ObjectsResult = selection.record.result("objects")
    chose = objects_result.target_id is not None
    iou = mask_iou(selection.object_mask, target) if chose else 0.0
    chosen_family = None
    if chose and instance_mask is not None and families is not None:
        covered = instance_mask[selection.object_mask & (instance_mask > 0)]
        if covered.size:
            instance = int(np.bincount(covered).argmax())
            chosen_family = families[instance - 1] if 1 <= instance <= len(families) else None
    return {"chose": chose, "target_id": objects_result.target_id, "iou": iou, "correct": chose and iou > success_iou,
            "chosen_family": chosen_family, "error": None}


def clutter_scenes(tasks: tuple[str, ...], scenes: int, split: str, min_categories: int
                   ) -> Iterator[tuple[int, TaskDefinition, Any]]:
    """(seed, task, SceneConfig) of ``scenes`` cluttered scenes, the k-th posed for ``tasks[k % len(tasks)]``.

    Each takes the next seed of ``split`` (:func:`tograsp.sim.objects.split_seeds`) whose 4-6
    objects span at least ``min_categories`` families; the task's family is the target (object 1).

    Raises
    ------
    InputError
        If the split runs out of such seeds.
    """
    from tograsp.sim.objects import split_seeds
    from tograsp.sim.world import SceneConfig, scene_objects

    seeds = iter(split_seeds(split))
    for k in range(scenes):
        task = task_definition(tasks[k % len(tasks)])
        scene = SceneConfig(family=task.family, clutter=True, split=split)
        for seed in seeds:
            objects, _ = scene_objects(seed, scene)
            if len({o.family for o in objects}) >= min_categories:
                yield seed, task, scene
                break
        else:
            raise InputError(describe(f"seeds of the {split} split", f"{scenes} scenes of "
                                      f">= {min_categories} families", f"only {k} found"))


def _scene_seeds(cfg: ClutterBenchConfig) -> Iterator[tuple[int, TaskDefinition, Any]]:
    """(seed, task, SceneConfig) of every scene, in order; see the module docstring."""
    return clutter_scenes(cfg.tasks, cfg.scenes, cfg.split, cfg.min_categories)


def run_clutter_benchmark(config: ClutterBenchConfig | None = None) -> dict[str, Any]:
    """Render every scene and score the segmenter and the target choice without and with splitting.

    See the module docstring. Returns a JSON-ready dict: ``config``, ``instances`` and
    ``target_choice`` per variant (``"before"``, ``"after"``), ``by_task`` and ``trials``.
    """
    from tograsp.sim.world import SimWorld

    cfg = config or ClutterBenchConfig()
    readings = _readings(cfg)
    teacher = _Teacher(cfg) if cfg.taught_views and cfg.target_choice else None
    rows: list[dict[str, Any]] = []
    for seed, task, scene in _scene_seeds(cfg):
        with SimWorld.from_seed(seed, task.family, scene=scene) as world:
            families = [o.family for o in world.objects]
            rendered = world.render(cfg.camera)
        observation, truth = rendered.observation, rendered.ground_truth
        target = truth.instance_mask == 1
        row: dict[str, Any] = {"task": task.name, "seed": seed, "families": families}
        for variant, pipeline in readings.items():
            start = time.process_time()
            segmentation = _segment(observation, pipeline)
            seconds = time.process_time() - start
            candidates = segmentation.objects
            scores = instance_scores(candidates.masks, truth.instance_mask, cfg.min_instance_px, cfg.success_iou)
            entry: dict[str, Any] = {
                "candidates": len(candidates), "segment_s": round(seconds, 4),
                "instance_ious": {str(i): round(v, 4) for i, v in scores["ious"].items()},
                "found": scores["found"], "instances": scores["instances"], "under": scores["under"],
                "over": scores["over"],
                "ceiling": max((mask_iou(m, target) for m in candidates.masks), default=0.0)}
            if cfg.target_choice:
                entry.update(object_stage_trial(observation, target, task, pipeline, cfg.success_iou,
                                                truth.instance_mask, families))
            if teacher is not None:
                embedded = teacher.embed(observation, candidates.masks)
                entry["taught"] = teacher.choose(embedded, candidates.masks, task.family, target, cfg.success_iou)
                # the reading's own candidates come first, with the sizes and profiles the pipeline measures
                both = object_hypotheses(observation, segmentation, replace(pipeline, recognise_both_readings=True))
                sizes, profiles = both.sizes[:both.own], both.profiles[:both.own]
                entry["taught_sizes"] = teacher.choose(embedded, candidates.masks, task.family, target,
                                                       cfg.success_iou, sizes)
                entry["taught_shapes"] = teacher.choose(embedded, candidates.masks, task.family, target,
                                                        cfg.success_iou, sizes, profiles)
                extra = teacher.embed(observation, both.masks[both.own:])
                entry["taught_both"] = teacher.choose(np.concatenate([embedded, extra]), both.masks, task.family,
                                                      target, cfg.success_iou, both.sizes, both.profiles)
            row[variant] = entry
        rows.append(row)
    names = tuple(readings)
    return {"config": {"split": cfg.split, "scenes": cfg.scenes, "tasks": list(cfg.tasks),
                       "min_categories": cfg.min_categories, "camera": cfg.camera, "success_iou": cfg.success_iou,
                       "min_instance_px": cfg.min_instance_px, "seeds": [r["seed"] for r in rows],
                       "object_segmenter": cfg.pipeline.object_segmenter,
                       "segmenter": {k: _jsonable(_segmenter_settings(v)) for k, v in readings.items()}},
            "instances": {v: _instance_summary(rows, v, cfg.success_iou) for v in names},
            "target_choice": ({v: _choice_summary(rows, v, cfg.success_iou) for v in names}
                              if cfg.target_choice else None),
            "by_task": {t: {v: _choice_summary([r for r in rows if r["task"] == t], v, cfg.success_iou)
                            for v in names} for t in dict.fromkeys(r["task"] for r in rows)},
            "taught": None if teacher is None else {
                "views_per_family": cfg.taught_views, "embedder": teacher.embedder.name,
                "exemplars": f"tune seeds 0-{cfg.taught_views - 1}, every family",
                "min_similarity": cfg.recognition.min_similarity,
                "temperature": cfg.recognition.temperature, "min_probability": cfg.recognition.min_probability,
                "readings": {v: _taught_summary(rows, v, cfg.success_iou) for v in names},
                "by_task": {t: {v: _taught_summary([r for r in rows if r["task"] == t], v, cfg.success_iou)
                                for v in names} for t in dict.fromkeys(r["task"] for r in rows)}},
            "trials": rows}


def _taught_summary(rows: list[dict[str, Any]], reading: str, success_iou: float) -> dict[str, dict[str, str]]:
    """(c) on one reading: by look, by look and size, by look, size and shape, and the reasoner first with the
    recognition where it declines (the pipeline's order with ``recognise_first`` off,
    :attr:`tograsp.pipeline.PipelineConfig`)."""
    n = len(rows)
    entries = [r[reading] for r in rows]

    def after_reasoner(key: str) -> dict[str, str]:
        chose = sum(e["chose"] or e[key]["chose"] for e in entries)
        correct = sum(e["correct"] if e["chose"] else e[key]["correct"] for e in entries)
        return {"chose": f"{chose}/{n}", "correct": f"{correct}/{n}"}

    return {"look": _choice_summary(entries, "taught", success_iou),
            "look_and_size": _choice_summary(entries, "taught_sizes", success_iou),
            "look_size_and_shape": _choice_summary(entries, "taught_shapes", success_iou),
            "both_readings": _choice_summary(entries, "taught_both", success_iou),
            "reasoner_then_look_and_size": after_reasoner("taught_sizes"),
            "reasoner_then_look_size_and_shape": after_reasoner("taught_shapes"),
            "reasoner_then_both_readings": after_reasoner("taught_both")}


class _Teacher:
    """The taught exemplars of (c) and the recognition of a scene's target (see the module docstring)."""

    def __init__(self, cfg: ClutterBenchConfig) -> None:
        from tograsp.backends import backend_instance
        from tograsp.bench.image_retrieval import single_object_observations
        from tograsp.sim.objects import object_families

        self.embedder = backend_instance("image_embedder", cfg.taught_embedder)
        self.recognition = cfg.recognition
        views = single_object_observations(object_families(), "tune", 0, cfg.taught_views, cfg.camera)
        self.exemplars = np.stack([self.embedder.embed(observation.rgb, mask) for _, _, observation, mask in views])
        self.names = tuple(_knowledge_name(family) for family, *_ in views)
        # the profile a correction keeps: heights above the table plane the segmenter finds in that view
        self.profiles = [measured_profile(observation, mask, table_height_m(
            observation, segment_tabletop(observation, cfg.segmenter))) for _, _, observation, mask in views]

    def embed(self, observation: Observation, masks: NDArray[np.bool_]) -> NDArray[np.float32]:
        """The image embedding of every mask, shape (N, D)."""
        if not len(masks):
            return np.zeros((0, self.exemplars.shape[1]), np.float32)
        return np.stack([self.embedder.embed(observation.rgb, m) for m in masks])

    def choose(self, embedded: NDArray[np.float32], masks: NDArray[np.bool_], family: str, target: NDArray[np.bool_],
               success_iou: float, sizes: list[ObjectSize] | None = None,
               profiles: list[ShapeProfile | None] | None = None) -> dict[str, Any]:
        """The recognised target among the candidates ``masks`` (by look, by size when ``sizes`` are given, by
        shape when ``profiles`` are), scored."""
        name = _knowledge_name(family)
        found = recognise_target(embedded, self.exemplars, self.names, name, self.recognition,
                                 size_likelihoods=None if sizes is None else
                                 [size_likelihoods(name, size) for size in sizes],
                                 candidate_profiles=profiles, exemplar_profiles=self.profiles)
        iou = mask_iou(masks[found.chosen], target) if found.chosen is not None else 0.0
        return {"chose": found.chosen is not None, "iou": round(iou, 4), "correct": iou > success_iou,
                "ceiling": max((mask_iou(m, target) for m in masks), default=0.0),
                "labels": list(found.labels), "reason": found.reason}


def _knowledge_name(family: str) -> str:
    """The knowledge's name of a generator family (``"travel_mug"`` -> ``"travel mug"``), else the family's."""
    from tograsp.reasoning.knowledge import find_object

    known = find_object(family.replace("_", " "))
    return known.name if known is not None else family


def _readings(cfg: ClutterBenchConfig) -> dict[str, PipelineConfig]:
    """The pipeline of each reading of a scene (see the module docstring)."""
    name = cfg.pipeline.object_segmenter
    if name != "tabletop":
        return {name: cfg.pipeline}
    return {variant: replace(cfg.pipeline, segmenter=replace(cfg.segmenter, split=variant == "after"))
            for variant in VARIANTS}


def _segment(observation: Observation, pipeline: PipelineConfig) -> TabletopSegmentation:
    """The reading's segmentation (every object: no query for a text-prompted segmenter)."""
    if pipeline.object_segmenter == "tabletop":
        return segment_tabletop(observation, pipeline.segmenter)
    from tograsp.backends import backend_instance

    segmenter = backend_instance("object_segmenter", pipeline.object_segmenter,
                                 pipeline.backend_config("object_segmenter", pipeline.object_segmenter))
    segmentation: TabletopSegmentation = segmenter.segment(observation)
    return segmentation


def _segmenter_settings(pipeline: PipelineConfig) -> Any:
    settings = pipeline.backend_config("object_segmenter", pipeline.object_segmenter)
    return asdict(settings) if is_dataclass(settings) and not isinstance(settings, type) else settings


def _instance_summary(rows: list[dict[str, Any]], variant: str, success_iou: float) -> dict[str, Any]:
    ious = [v for r in rows for v in r[variant]["instance_ious"].values()]
    found = sum(r[variant]["found"] for r in rows)
    times = [r[variant]["segment_s"] for r in rows]
    return {"found": f"{found}/{len(ious)}", "found_rate": round(found / max(len(ious), 1), 4),
            "mean_iou": round(float(np.mean(ious)), 4) if ious else None,
            "under_segmentations": sum(r[variant]["under"] for r in rows),
            "over_segmentations": sum(r[variant]["over"] for r in rows),
            "candidates": sum(r[variant]["candidates"] for r in rows),
            "segment_s_mean": round(float(np.mean(times)), 4), "segment_s_max": round(float(np.max(times)), 4)}


def _choice_summary(rows: list[dict[str, Any]], variant: str, success_iou: float) -> dict[str, str]:
    n = len(rows)
    summary = {"ceiling": f"{sum(r[variant]['ceiling'] > success_iou for r in rows)}/{n}"}
    if rows and "chose" in rows[0][variant]:
        summary.update(chose=f"{sum(r[variant]['chose'] for r in rows)}/{n}",
                       correct=f"{sum(r[variant]['correct'] for r in rows)}/{n}")
    return summary


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    return value
