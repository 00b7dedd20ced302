"""Hi-RAGrasp's threshold sensitivity analyses (S2 3.2.2-3.2.3, Tables 2-4) on the S2 clutter scenes.

The paper sweeps the thresholds of its multi-level retrieval, tau_LAN x tau_CLIP x tau_IMD
(24 combinations, segmentation success rate in Table 2, mIoU in Table 3), then the GHS
activation threshold tau_PCA with retrieval fixed at its chosen values (Table 4). Here the
same sweeps run over :class:`tograsp.memory.retrieval.RetrievalConfig`: ``text_threshold``
(tau_LAN), ``image_threshold`` (in the place of tau_CLIP), ``instance_threshold`` (tau_IMD)
and ``gate_threshold`` (tau_PCA).

Protocol:

1. **Scenes.** For each split of ``splits``, the S2 benchmark's cluttered scenes
   (:func:`tograsp.bench.clutter.clutter_scenes`: ``trials`` per task, 4-6 objects of at least
   ``min_categories`` families, the task's object first). The **tune** split chooses the
   thresholds, the **test** split reports them. Each scene is told one of its task's sentences
   of the paraphrase suite, of its own split, in turn (``instructions``), so the instruction
   differs from the corrected one.
2. **Corrections.** As :mod:`tograsp.bench.s2`: the oracle corrects the pipeline without memory
   on single-object scenes of the tune split (:func:`tograsp.bench.s2.make_corrections`), only
   where it fails, as the paper built its experience base from typical baseline failures: the
   first ``corrections_per_task`` tune views among ``correction_seeds`` whose own task region is
   not a segmentation success and the oracle's choice of candidates is. The store is then fixed
   for every setting.
3. **Settings.** The grid ``text_thresholds`` x ``image_thresholds`` x ``instance_thresholds``
   (the gate at its default), and ``gate_thresholds`` one by one (retrieval at its defaults, as
   the paper's Table 4 fixes retrieval at its chosen values). Every other field of
   :class:`~tograsp.memory.retrieval.RetrievalConfig` stays at its default.
4. **Score.** Only the grounded task region of the ``with_memory`` method of S2
   (``Selection.part_region_mask``, else the object mask) against the target's visible pixels on
   the parts the task allows: IoU > ``success_iou`` is a segmentation success (SSR, Wilson 95%
   interval), with the mean IoU, per setting and split; nothing is executed. The chosen setting
   is the one with the best tune SSR (ties: tune mIoU, then the nearest the defaults), reported
   with its test figures. ``without_memory`` is the region with no activated exemplar.

How it is computed, exactly and cheaply: each scene is rendered once and decided once with the
default settings, through a recaller that keeps the arguments of its ``recall`` call. That call
is then replayed under every setting (a few milliseconds each), and each setting is keyed by its
outcome: the activated experience, or none. The pipeline runs once more per outcome not yet
decided, and every setting of one outcome shares its IoU (see :func:`_sweep_scene` for why that
is exact). With k corrections per task there are k + 1 outcomes at most (one of them activated,
or none), so a scene costs a render and a few decisions, whatever the grid.

Cost: with the default grids, 2-6 s a scene on one core of the development machine: a render,
one decision of 1.5-2 s, another per further outcome, and the replays (the instruction is embedded
once); the search for failures to correct adds 1-2 s per tune view searched. ``tograsp bench
s2-sweep --trials 10`` (8 tasks x 10 scenes x 2 splits = 160 scenes, as in ``benchmarks/run.sh``)
takes some 10 minutes, the default 20 trials twice that.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tograsp.bench.clutter import clutter_scenes
from tograsp.bench.memory import allowed_parts_mask
from tograsp.bench.s2 import S2_TASKS, check_corrections_per_task, make_corrections, method_config
from tograsp.bench.segmentation import mask_iou
from tograsp.bench.stats import rate
from tograsp.bench.tasks import TaskDefinition, task_definition
from tograsp.core.errors import InputError, ToGraspError, describe
from tograsp.memory.embedders import ImageEmbedder, TextEmbedder, text_embedder
from tograsp.memory.retrieval import Recall, Recaller, RetrievalConfig, resolve_image_threshold
from tograsp.memory.store import ExperienceStore
from tograsp.pipeline import PipelineConfig, select_grasp

__all__ = ["S2_SWEEP_SPLITS", "S2SweepConfig", "grid_name", "gate_name", "paraphrases", "run_s2_sweep"]

logger = logging.getLogger(__name__)

#: The generator splits a sweep may run on: tune chooses, test reports.
S2_SWEEP_SPLITS = ("tune", "test")


@dataclass(frozen=True)
class S2SweepConfig:
    """Settings of the threshold sweep (see the module docstring).

    Attributes
    ----------
    tasks : tuple of str
        Rows of the task table (default: the S2 benchmark's 8).
    trials : int
        Scenes per task and split.
    splits : tuple of str
        Generator splits, among :data:`S2_SWEEP_SPLITS`; the choice of a setting needs ``"tune"``.
    min_categories : int
        Fewest object families in a scene.
    correction_seeds : tuple of int
        Tune-split single-object scenes per task on which the corrections are made (with
        ``corrections_per_task``: the scenes searched, in order, for baseline failures).
    corrections_per_task : int or None
        Correct only views where the pipeline without memory fails (its task region's IoU at
        most ``success_iou``) and the oracle's choice succeeds, at most this many per task, as
        the paper built its experience base from typical baseline failures (S2 3.1); None
        corrects every seed of
        ``correction_seeds`` (the S2 benchmark's protocol, which teaches what the rules already
        choose).
    camera : str
        Simulated camera.
    text_embedder : str
        ``"auto"``, ``"minilm"`` or ``"hashing"`` for the experiences.
    image_embedder : str
        Image-embedder backend of the experiences (``"colour-shape"``, the pipeline's and the S2
        benchmark's default; ``"efficientnet-lite0"`` with ``tograsp[efficientnet]``); the grid's object
        thresholds of None resolve to this embedder's own.
    success_iou : float
        IoU above which a grounded region counts as a segmentation success.
    pipeline : PipelineConfig
        Base settings; the ``with_memory`` switches of S2 are set on them.
    text_thresholds : tuple of float
        Values of ``RetrievalConfig.text_threshold`` (tau_LAN) in the grid, each in [0, 1].
    image_thresholds : tuple of float
        Values of ``RetrievalConfig.image_threshold`` (for tau_CLIP) in the grid, each in [0, 1].
    instance_thresholds : tuple of float
        Values of ``RetrievalConfig.instance_threshold`` (for tau_IMD) in the grid, each finite and >= 0.
    gate_thresholds : tuple of float
        Values of ``RetrievalConfig.gate_threshold`` (tau_PCA), swept with retrieval at its
        defaults, each finite and >= 0.
    instructions : {"paraphrases", "table"}
        What each scene is told: ``"paraphrases"`` (the default), the task's sentences of the
        paraphrase suite (:func:`tograsp.bench.sentences.load_sentence_suite`, specs that name
        their object) of the scene's own split, in turn, so the instruction differs from the
        corrected one (the table's sentence) and the text level has something to decide;
        ``"table"``, the task table's sentence, the one the corrections were made with.
    per_trial : bool
        Include one row per scene (``trials`` of the result).
    """

    tasks: tuple[str, ...] = S2_TASKS
    trials: int = 20
    splits: tuple[str, ...] = S2_SWEEP_SPLITS
    min_categories: int = 3
    correction_seeds: tuple[int, ...] = tuple(range(40))
    corrections_per_task: int | None = 2
    camera: str = "angled"
    text_embedder: str = "auto"
    image_embedder: str = "colour-shape"
    success_iou: float = 0.5
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    text_thresholds: tuple[float, ...] = (0.6, 0.7, 0.8)
    image_thresholds: tuple[float, ...] = (0.6, 0.7)
    instance_thresholds: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    gate_thresholds: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.35, 0.4, 0.5, 0.75)
    instructions: str = "paraphrases"
    per_trial: bool = False

    def __post_init__(self) -> None:
        if not self.tasks:
            raise InputError(describe("S2SweepConfig.tasks", "at least one row of the task table", repr(self.tasks)))
        for task in self.tasks:
            task_definition(task)  # an unknown task fails here, naming the table
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise InputError(describe("S2SweepConfig.trials", "an integer >= 1", repr(self.trials)))
        if (not self.splits or any(s not in S2_SWEEP_SPLITS for s in self.splits)
                or len(set(self.splits)) != len(self.splits)):
            raise InputError(describe("S2SweepConfig.splits", f"distinct splits among {list(S2_SWEEP_SPLITS)}",
                                      repr(self.splits)))
        if isinstance(self.min_categories, bool) or not isinstance(self.min_categories, int) \
                or self.min_categories < 1:
            raise InputError(describe("S2SweepConfig.min_categories", "an integer >= 1", repr(self.min_categories)))
        if not self.correction_seeds or any(isinstance(s, bool) or not isinstance(s, int)
                                            for s in self.correction_seeds):
            raise InputError(describe("S2SweepConfig.correction_seeds", "at least one tune seed (integers)",
                                      repr(self.correction_seeds)))
        check_corrections_per_task("S2SweepConfig", self.corrections_per_task)
        if not 0.0 < self.success_iou < 1.0:
            raise InputError(describe("S2SweepConfig.success_iou", "an IoU in (0, 1)", repr(self.success_iou)))
        if self.instructions not in ("paraphrases", "table"):
            raise InputError(describe("S2SweepConfig.instructions", "'paraphrases' or 'table'",
                                      repr(self.instructions)))
        for name, largest in (("text_thresholds", 1.0), ("image_thresholds", 1.0), ("instance_thresholds", math.inf),
                              ("gate_thresholds", math.inf)):
            values = getattr(self, name)
            expected = ("distinct numbers in [0, 1]" if largest == 1.0 else "distinct finite distances >= 0")
            if (not values or any(isinstance(v, bool) or not isinstance(v, int | float) for v in values)
                    or any(not (0.0 <= v <= largest) or not math.isfinite(v) for v in values)
                    or len(set(values)) != len(values)):
                raise InputError(describe(f"S2SweepConfig.{name}", f"a non-empty tuple of {expected}", repr(values)))

    def grid(self) -> list[RetrievalConfig]:
        """The retrieval grid, text x image x instance in that nesting (the gate at its default)."""
        return [RetrievalConfig(text_threshold=t, image_threshold=i, instance_threshold=d)
                for t in self.text_thresholds for i in self.image_thresholds for d in self.instance_thresholds]

    def gates(self) -> list[RetrievalConfig]:
        """The gate sweep: one setting per ``gate_thresholds`` value, retrieval at its defaults."""
        return [RetrievalConfig(gate_threshold=g) for g in self.gate_thresholds]


def grid_name(retrieval: RetrievalConfig) -> str:
    """The row name of a grid setting, e.g. ``"text 0.7 image 0.6 instance 0.5"`` (``image auto``: the embedder's)."""
    image = "auto" if retrieval.image_threshold is None else f"{retrieval.image_threshold:g}"
    return (f"text {retrieval.text_threshold:g} image {image} "
            f"instance {retrieval.instance_threshold:g}")


def gate_name(retrieval: RetrievalConfig) -> str:
    """The row name of a gate setting, e.g. ``"gate 0.35"``."""
    return f"gate {retrieval.gate_threshold:g}"


# ------------------------------------------------------------------------------------------ recall capture


class _CapturingRecaller(Recaller):
    """A :class:`Recaller` that keeps the arguments and outcome of its last successful ``recall``."""

    def __init__(self, store: ExperienceStore, text_embedder: TextEmbedder, image_embedder: ImageEmbedder,
                 config: RetrievalConfig | None = None) -> None:
        super().__init__(store, text_embedder, image_embedder, config)
        self.arguments: tuple[Any, ...] | None = None
        self.outcome: Recall | None = None

    def recall(self, instruction: str, target_object: str, rgb: NDArray[np.uint8], object_mask: NDArray[np.bool_],
               object_shape: str, elongation: float) -> Recall:
        found = super().recall(instruction, target_object, rgb, object_mask, object_shape, elongation)
        self.arguments = (instruction, target_object, rgb, object_mask, object_shape, elongation)
        self.outcome = found
        return found


class _MemoTextEmbedder:
    """The same embedder, remembering its embeddings (the replays embed one instruction many times)."""

    def __init__(self, inner: TextEmbedder) -> None:
        self.inner, self.name = inner, inner.name
        self._done: dict[tuple[str, ...], NDArray[np.float32]] = {}

    def embed(self, texts: list[str]) -> NDArray[np.float32]:
        key = tuple(texts)
        if key not in self._done:
            self._done[key] = np.asarray(self.inner.embed(list(texts)), np.float32)
        return self._done[key].copy()


def _key(recall: Recall) -> str | None:
    """What a recall changes downstream: the activated experience's id, or None when nothing was activated."""
    return recall.experience.experience_id if recall.activated and recall.experience is not None else None


def _same_arguments(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    return all(np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b, strict=True))


# ------------------------------------------------------------------------------------------ one scene


def _sweep_scene(observation: Any, truth: Any, task: TaskDefinition, cfg: S2SweepConfig, store: ExperienceStore,
                 texts: TextEmbedder, images: ImageEmbedder, settings: list[RetrievalConfig],
                 instruction: str | None = None) -> dict[str, Any]:
    """The region IoU of every setting on one rendered scene, with as few decisions as are needed.

    ``instruction`` is what the scene is told (default: the task table's sentence).

    Returns
    -------
    dict
        ``recalled`` (whether the pipeline reached the recall stage), ``recall`` (the default
        settings' recall: ``level``, ``activated`` and its scores; None without one),
        ``outcomes`` (one per distinct outcome, always one with ``experience_id`` None: that id,
        ``iou``, ``computed_with`` (the setting decided), ``error``), ``settings`` (per setting of
        ``settings``, the index of its outcome) and ``pipeline_runs``.
    """
    allowed = allowed_parts_mask(truth, task.grasp_parts)
    told = task.instruction if instruction is None else instruction
    settings = [resolve_image_threshold(s, images) for s in settings]  # an object threshold of None: the embedder's

    def decide(method: str, retrieval: RetrievalConfig | None) -> tuple[float, str | None, _CapturingRecaller | None]:
        pipeline = method_config(cfg.pipeline, method)
        pipeline = replace(pipeline, reachability=replace(pipeline.reachability, base_frame=observation.base_frame))
        recaller = None if retrieval is None else _CapturingRecaller(store, texts, images, retrieval)
        try:
            selection = select_grasp(observation, told, pipeline, recaller=recaller)
        except ToGraspError as exc:  # a failed decision scores 0, as in the S2 benchmark
            return 0.0, f"{type(exc).__name__}: {exc}", recaller
        region = selection.part_region_mask if selection.part_region_mask is not None else selection.object_mask
        return round(mask_iou(region, allowed), 4), None, recaller

    base_iou, base_error, base = decide("with_memory", RetrievalConfig())
    assert base is not None
    runs = 1
    if base.arguments is None or base.outcome is None:  # no recall reached: no setting can change the region
        only = {"experience_id": None, "iou": base_iou, "computed_with": "retrieval defaults (no recall reached)",
                "error": base_error}
        return {"recalled": False, "recall": None, "outcomes": [only], "settings": [0] * len(settings),
                "pipeline_runs": runs}
    # Why one decision per outcome is exact: the recall reaches the rest of the pipeline only through
    # the exemplar that `_recall` in tograsp.pipeline hands to the part reasoner (with its stored
    # image), and that is None unless the recall activated an experience, and is the same for the
    # same experience whatever thresholds let it through. Everything before the recall (the objects,
    # the part candidates, the recall's own arguments) does not depend on the thresholds, and the
    # decision is deterministic, so two settings whose replayed recalls activate the same experience
    # (or none) ground the same region. Each decision below checks that its recall saw the same
    # arguments and had the outcome the replay predicted.
    arguments = base.arguments
    found = base.outcome
    recall = {"level": found.level, "activated": found.activated, "text": _finite(found.text_similarity),
              "image": _finite(found.image_similarity), "instance_distance": _finite(found.instance_distance)}
    outcomes: list[dict[str, Any]] = [{"experience_id": _key(base.outcome), "iou": base_iou,
                                       "computed_with": "retrieval defaults", "error": base_error}]
    index = {outcomes[0]["experience_id"]: 0}
    memo = _MemoTextEmbedder(texts)
    chosen: list[int] = []
    for retrieval in settings:
        key = _key(Recaller(store, memo, images, retrieval).recall(*arguments))
        if key not in index:
            iou, error, again = decide("with_memory", retrieval)
            runs += 1
            assert again is not None
            if again.arguments is None or again.outcome is None or not _same_arguments(again.arguments, arguments) \
                    or _key(again.outcome) != key:
                raise ToGraspError(describe(f"the recall of the decision under {_setting_name(retrieval)}",
                                            f"the replayed recall's arguments and outcome {key!r}", "others",
                                            "the pipeline is not deterministic on this scene; report it"))
            index[key] = len(outcomes)
            outcomes.append({"experience_id": key, "iou": iou, "computed_with": _setting_name(retrieval),
                             "error": error})
        chosen.append(index[key])
    if None not in index:
        # without an activated exemplar `_recall` returns None, as with memory off: the same region
        iou, error, _ = decide("without_memory", None)
        runs += 1
        index[None] = len(outcomes)
        outcomes.append({"experience_id": None, "iou": iou, "computed_with": "without memory", "error": error})
    return {"recalled": True, "recall": recall, "outcomes": outcomes, "settings": chosen, "pipeline_runs": runs}


def paraphrases(task: str, split: str, target: str | None = None) -> tuple[str, ...]:
    """The paraphrase suite's sentences that pose ``task`` on ``split`` and name their object, in suite order.

    With ``target``, only those whose object is it (the hang task's sentences name a cup or a mug).

    Raises
    ------
    InputError
        When the suite has none for that task and split.
    """
    from tograsp.bench.sentences import load_sentence_suite

    found = tuple(case.sentence for case in load_sentence_suite()
                  if case.task == task and case.split == split and case.expect == "spec"
                  and case.objects_on_table is None and (target is None or case.target_object == target))
    if not found:
        raise InputError(describe(f"paraphrases of {task!r} on the {split} split", "at least one sentence",
                                  "none", "Use S2SweepConfig(instructions='table')."))
    return found


def _instructions(listed: list[tuple[int, TaskDefinition, Any]], split: str, kind: str) -> list[str]:
    """What each scene of ``listed`` is told: its task's table sentence, or its paraphrases of ``split`` in turn."""
    if kind == "table":
        return [task.instruction for _, task, _ in listed]
    suites = {task.name: paraphrases(task.name, split, task.family.replace("_", " ")) for _, task, _ in listed}
    told: dict[str, int] = {}
    out = []
    for _, task, _ in listed:
        turn = told.get(task.name, 0)
        told[task.name] = turn + 1
        out.append(suites[task.name][turn % len(suites[task.name])])
    return out


def _finite(value: float | None) -> float | None:
    """``value`` rounded for JSON (None for None and infinite distances)."""
    return None if value is None or not math.isfinite(value) else round(float(value), 4)


def _setting_name(retrieval: RetrievalConfig) -> str:
    return f"{grid_name(retrieval)} gate {retrieval.gate_threshold:g}"


# ------------------------------------------------------------------------------------------ summaries


def _figures(ious: list[float], activated: list[bool], success_iou: float) -> dict[str, Any]:
    segmented = rate(sum(iou > success_iou for iou in ious), len(ious))
    on = rate(sum(activated), len(activated))
    return {"ssr": f"{segmented.successes}/{segmented.trials}", "ssr_rate": dataclasses.asdict(segmented),
            "mIoU": round(float(np.mean(ious)), 3) if ious else 0.0,
            "activated": f"{on.successes}/{on.trials}", "activated_share": round(on.share, 3)}


def _choose(rows: list[dict[str, Any]], distance: Any) -> dict[str, Any]:
    """The row with the best tune SSR, then tune mIoU, then the least ``distance`` to the defaults (then the first)."""
    best = max(range(len(rows)), key=lambda i: (rows[i]["tune"]["ssr_rate"]["successes"], rows[i]["tune"]["mIoU"],
                                                -distance(rows[i]), -i))
    return rows[best]


def run_s2_sweep(config: S2SweepConfig | None = None) -> dict[str, Any]:
    """Make the corrections, then score every threshold setting on every scene; see the module docstring.

    Returns
    -------
    dict
        ``config`` (with the grids, the seeds per split and the embedders), ``corrections``,
        ``retrieval_grid`` (one row per grid setting: ``name``, ``text``, ``image``, ``instance``,
        ``is_default``, and per split ``ssr`` ``"k/n"`` with its Wilson interval ``ssr_rate``,
        ``mIoU``, ``activated`` ``"k/n"`` and ``activated_share``), ``gate_sweep`` (the same per
        gate value, ``gate``), ``without_memory`` (per split ``ssr``, ``ssr_rate``, ``mIoU``: the
        region with no activated exemplar), ``chosen`` (``retrieval`` and ``gate``: the rows with
        the best tune SSR, ties broken by tune mIoU and then the nearest the defaults; None without
        a tune split), ``pipeline_runs``, ``total_s``, and with ``per_trial`` ``trials`` (one row per
        scene: ``task``, ``seed``, ``split``, ``recalled``, ``recall`` (the default settings'),
        ``outcomes``, the outcome index of every ``grid`` and ``gates`` setting, ``pipeline_runs``,
        ``seconds``).

    Raises
    ------
    InputError
        For a split without enough cluttered scenes.
    BackendUnavailableError
        Without MuJoCo (``pip install 'tograsp[sim]'``).
    """
    from tograsp.backends import backend_instance
    from tograsp.sim.world import SimWorld

    cfg = config or S2SweepConfig()
    started = time.perf_counter()
    texts, images = text_embedder(cfg.text_embedder), backend_instance("image_embedder", cfg.image_embedder)
    grid, gates = cfg.grid(), cfg.gates()  # _sweep_scene resolves their object thresholds against images
    scenes = {split: list(clutter_scenes(cfg.tasks, cfg.trials * len(cfg.tasks), split, cfg.min_categories))
              for split in cfg.splits}
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as folder, ExperienceStore(Path(folder) / "memory.db") as store:
        corrections = make_corrections(store, cfg.tasks, cfg.correction_seeds, cfg.camera, cfg.pipeline, texts,
                                       images, failures_per_task=cfg.corrections_per_task,
                                       success_iou=cfg.success_iou)
        for split, listed in scenes.items():
            for (seed, task, scene), instruction in zip(listed, _instructions(listed, split, cfg.instructions),
                                                        strict=True):
                scene_started = time.perf_counter()
                with SimWorld.from_seed(seed, task.family, scene=scene) as world:
                    rendered = world.render(cfg.camera)
                swept = _sweep_scene(rendered.observation, rendered.ground_truth, task, cfg, store, texts, images,
                                     grid + gates, instruction)
                row = {"task": task.name, "seed": seed, "split": split, "instruction": instruction,
                       "recalled": swept["recalled"],
                       "recall": swept["recall"], "outcomes": swept["outcomes"], "grid": swept["settings"][:len(grid)],
                       "gates": swept["settings"][len(grid):], "pipeline_runs": swept["pipeline_runs"],
                       "seconds": round(time.perf_counter() - scene_started, 2)}
                rows.append(row)
                logger.info("s2-sweep %s %s seed %d: outcomes %s, %d decisions, %.1f s", split, task.name, seed,
                            [(o["experience_id"] and o["experience_id"][:8], o["iou"]) for o in row["outcomes"]],
                            row["pipeline_runs"], row["seconds"])

    def figures(kind: str, position: int) -> dict[str, Any]:
        out = {}
        for split in cfg.splits:
            own = [r for r in rows if r["split"] == split]
            picked = [r["outcomes"][r[kind][position]] for r in own]
            out[split] = _figures([o["iou"] for o in picked], [o["experience_id"] is not None for o in picked],
                                  cfg.success_iou)
        return out

    defaults = resolve_image_threshold(RetrievalConfig(), images)  # the object threshold of its embedder
    grid_rows = [{"name": grid_name(r), "text": r.text_threshold, "image": r.image_threshold,
                  "instance": r.instance_threshold,
                  "is_default": (r.text_threshold, r.image_threshold, r.instance_threshold)
                  == (defaults.text_threshold, defaults.image_threshold, defaults.instance_threshold),
                  **figures("grid", i)} for i, r in enumerate(grid)]
    gate_rows = [{"name": gate_name(r), "gate": r.gate_threshold, "is_default": r.gate_threshold
                  == defaults.gate_threshold, **figures("gates", i)} for i, r in enumerate(gates)]
    without: dict[str, Any] = {}
    for split in cfg.splits:
        ious = [next(o["iou"] for o in r["outcomes"] if o["experience_id"] is None)
                for r in rows if r["split"] == split]
        shown = _figures(ious, [False] * len(ious), cfg.success_iou)
        without[split] = {k: shown[k] for k in ("ssr", "ssr_rate", "mIoU")}
    chosen = None
    if "tune" in cfg.splits:
        chosen = {
            "by": "best tune SSR, then tune mIoU, then the nearest the defaults (sum of absolute differences)",
            "retrieval": _choose(grid_rows, lambda r: abs(r["text"] - defaults.text_threshold)
                                 + abs(r["image"] - defaults.image_threshold)
                                 + abs(r["instance"] - defaults.instance_threshold)),
            "gate": _choose(gate_rows, lambda r: abs(r["gate"] - defaults.gate_threshold)),
        }
    else:
        logger.info("s2-sweep: no tune split, so no setting is chosen")
    result: dict[str, Any] = {
        "config": {"tasks": list(cfg.tasks), "trials": cfg.trials, "splits": list(cfg.splits),
                   "min_categories": cfg.min_categories, "correction_seeds": list(cfg.correction_seeds),
                   "corrections_per_task": cfg.corrections_per_task,
                   "corrections_of": "baseline failures" if cfg.corrections_per_task is not None else "every seed",
                   "corrections_split": "tune", "camera": cfg.camera, "text_embedder": texts.name,
                   "image_embedder": images.name, "success_iou": cfg.success_iou, "method": "with_memory",
                   "proposer": cfg.pipeline.proposer, "text_thresholds": list(cfg.text_thresholds),
                   "image_thresholds": list(cfg.image_thresholds),
                   "instance_thresholds": list(cfg.instance_thresholds),
                   "gate_thresholds": list(cfg.gate_thresholds), "instructions": cfg.instructions,
                   "retrieval_defaults": dataclasses.asdict(defaults),
                   "seeds": {split: [seed for seed, _, _ in listed] for split, listed in scenes.items()},
                   "per_trial": cfg.per_trial},
        "corrections": corrections,
        "retrieval_grid": grid_rows,
        "gate_sweep": gate_rows,
        "without_memory": without,
        "chosen": chosen,
        "pipeline_runs": sum(r["pipeline_runs"] for r in rows),
        "total_s": round(time.perf_counter() - started, 1),
    }
    if cfg.per_trial:
        result["trials"] = rows
    return result
