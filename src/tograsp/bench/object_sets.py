"""Object sets for evaluation: tograsp's own generated families, and third-party objects it has never seen.

A set is a tuple of task rows (:class:`~tograsp.bench.tasks.TaskDefinition`: object families, the
sentence, and the verdict over part names of a :class:`~tograsp.sim.outcome.TrialOutcome`):

``"own"``
    Rows of the evaluation's task table (:data:`tograsp.bench.tasks.TASKS`): the structured-critic
    protocol's three tasks plus ``hang_cup``, ``comb``, ``brush_oil``, ``scoop``, ``cut`` and
    ``poke``, on the part-labelled generated families.
``"robosuite"``
    Rows written here over robosuite 1.5.2's household objects (MIT; the converted copy and its
    part maps are in ``tograsp/sim/data/robosuite``, see its README): a bottle, a milk carton, a
    soda can, a cereal box, bread, a lemon and two nuts with handles. The objects are loaded with
    :func:`tograsp.sim.assets.load_object_file` as the files and part maps say; nothing of them is
    known to the pipeline's task knowledge unless someone writes it there.

:func:`build_world` draws the seeded scene of (set, task, seed): the same seeds, table, lighting
and cameras as :func:`tograsp.bench.protocol.run_protocol`; a robosuite object is placed like a
lone generated object (offset and yaw from the seed). :func:`run_object_set_benchmark` runs one
ablation group (default D, the full system, offline reasoners) over a set's tasks x seeds with a
single attempt each and reports, per task and overall, the task-valid and held counts and why
trials failed (the judge's reasons, pipeline errors, and the record's stage fallbacks).

robosuite's objects are very light (densities of 50-150 kg/m^3: a 2.7 g lemon, a 16 g soda can); in this
simulator's contact model (robosuite's solref/solimp are not kept by the loader) a closing gripper squeezes
such an object out. ``masses="plausible"`` gives them :data:`PLAUSIBLE_MASS_KG` instead (the files' own
volumes times a real density, distribution kept); the default keeps the files' masses.

Like :mod:`tograsp.bench.protocol`, this module belongs to the evaluation: the pipeline sees the
rendered observation and the sentence only.
"""

from __future__ import annotations

import dataclasses
import logging
import re
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tograsp.bench.protocol import SECOND_VIEW, check_views, why_not_executed
from tograsp.bench.tasks import TASKS, TaskDefinition
from tograsp.core.errors import FileFormatError, InputError, ToGraspError, describe
from tograsp.pipeline import GROUPS, PipelineConfig, execute_selection, group_config, select_grasp_views

if TYPE_CHECKING:
    from tograsp.sim.objects import ObjectSpec
    from tograsp.sim.world import SimWorld, WorldConfig

__all__ = ["OBJECT_SETS", "OWN_TASK_NAMES", "ROBOSUITE_OBJECTS", "ROBOSUITE_TASKS", "MASS_SOURCES",
           "PLAUSIBLE_MASS_KG", "ObjectSetBenchConfig",
           "robosuite_data_dir", "robosuite_object_files", "load_robosuite_object", "set_names", "set_tasks",
           "set_task", "build_world", "run_object_set_benchmark"]

logger = logging.getLogger(__name__)

#: Tasks of the evaluation's table that form the ``"own"`` set: the protocol's three, then six more.
OWN_TASK_NAMES: tuple[str, ...] = ("pour_travel_mug", "pour_kettle", "hammer_nail", "hang_cup", "comb", "brush_oil",
                                   "scoop", "cut", "poke")

#: Object family (as the part maps name it) -> the robosuite object file's stem (``objects/<stem>.xml``,
#: part map ``parts/<stem>.yaml``).
ROBOSUITE_OBJECTS: Mapping[str, str] = {
    "bottle": "bottle", "milk_carton": "milk", "can": "can", "cereal_box": "cereal", "bread": "bread",
    "lemon": "lemon", "round_nut": "round-nut", "square_nut": "square-nut", "plate": "plate-with-hole",
}

_SOURCE = "tograsp (robosuite 1.5.2 objects)"

#: Where the masses of the robosuite objects come from: ``"file"`` (robosuite's densities of 50-150 kg/m^3,
#: a 2.7 g lemon) or ``"plausible"`` (:data:`PLAUSIBLE_MASS_KG`).
MASS_SOURCES: tuple[str, ...] = ("file", "plausible")

#: Plausible total masses (kg) of the robosuite objects, distribution kept: each file's own volume (its MuJoCo
#: mass over its stated density; the bottle counts one of its two geoms) times the density of what the real
#: object is or holds. Families not listed keep the file's mass (the cereal box's 150 kg/m^3 is already a
#: cereal's bulk density; the nuts are robosuite's peg-in-hole props, not real nuts).
PLAUSIBLE_MASS_KG: Mapping[str, float] = {
    "bottle": 0.30,       # 280 ml of water plus a thin wall
    "milk_carton": 0.21,  # 208 ml of milk (~1030 kg/m^3)
    "can": 0.17,          # 160 ml of soda plus ~15 g of aluminium
    "lemon": 0.055,       # 54 ml at ~1000 kg/m^3 (citrus flesh)
    "bread": 0.02,        # 82 ml at ~250 kg/m^3 (white bread)
}

#: The robosuite set's task rows. Part names are those of the part maps in ``sim/data/robosuite/parts``.
#: The plate with a hole has no task: its bars are wider than the gripper opens and it lies flat.
ROBOSUITE_TASKS: tuple[TaskDefinition, ...] = (
    TaskDefinition("pour_bottle", ("bottle",), "Pour water from the bottle.", ("body",), keep_clear=("neck",),
                   max_tilt_deg=30.0, paper=_SOURCE),
    TaskDefinition("pour_milk", ("milk_carton",), "Pour the milk from the carton.", ("body",), keep_clear=("top",),
                   max_tilt_deg=30.0, paper=_SOURCE),
    TaskDefinition("hand_can", ("can",), "Hand me the can.", ("body",), paper=_SOURCE),
    TaskDefinition("hand_cereal", ("cereal_box",), "Hand me the cereal box.", ("body",), paper=_SOURCE),
    TaskDefinition("pick_lemon", ("lemon",), "Pick up the lemon.", ("body",), paper=_SOURCE),
    TaskDefinition("pick_bread", ("bread",), "Pick up the bread.", ("body",), paper=_SOURCE),
    # A nut is taken by its handle (the ring goes over a peg); touching the ring fails, nearness does not:
    # the handle stands out of the ring by only ~31 mm, less than finger width plus the 20 mm clearance.
    TaskDefinition("nut_handle_round", ("round_nut",), "Pick up the nut by its handle.", ("handle",),
                   require_touch=("handle",), paper=_SOURCE),
    TaskDefinition("nut_handle_square", ("square_nut",), "Pick up the nut by its handle.", ("handle",),
                   require_touch=("handle",), paper=_SOURCE),
)

#: Set name -> its task rows.
OBJECT_SETS: Mapping[str, tuple[TaskDefinition, ...]] = {
    "own": tuple(TASKS[name] for name in OWN_TASK_NAMES),
    "robosuite": ROBOSUITE_TASKS,
}

# The seed streams of tograsp.sim.world.scene_objects (objects, then placement and lighting) and of SimWorld.
_SCENE_STREAM = 0x7A9


# ----------------------------------------------------------------------------------------------------------------
# the sets


def set_names() -> tuple[str, ...]:
    """Names of the object sets."""
    return tuple(OBJECT_SETS)


def set_tasks(object_set: str) -> tuple[TaskDefinition, ...]:
    """The task rows of ``object_set``.

    Raises
    ------
    InputError
        For an unknown set; the message lists the sets.
    """
    if object_set not in OBJECT_SETS:
        raise InputError(describe("object set", f"one of {sorted(OBJECT_SETS)}", repr(object_set)))
    return OBJECT_SETS[object_set]


def set_task(object_set: str, task: str) -> TaskDefinition:
    """The row of ``task`` in ``object_set``.

    Raises
    ------
    InputError
        For an unknown set or a task the set does not hold; the message lists its tasks.
    """
    rows = {row.name: row for row in set_tasks(object_set)}
    if task not in rows:
        raise InputError(describe(f"task of the {object_set!r} set", f"one of {sorted(rows)}", repr(task)))
    return rows[task]


def robosuite_data_dir() -> Path:
    """The folder of the converted robosuite assets shipped in the package (``tograsp/sim/data/robosuite``).

    Raises
    ------
    FileFormatError
        If the folder is not on disk (a package installed without its data).
    """
    folder = Path(str(resources.files("tograsp.sim") / "data" / "robosuite"))
    if not (folder / "objects").is_dir() or not (folder / "parts").is_dir():
        raise FileFormatError(describe("robosuite assets", "the package's sim/data/robosuite folder with objects/ "
                                       "and parts/", str(folder), "Reinstall tograsp with its package data, or run "
                                       "scripts/convert_robosuite_assets.py on robosuite's wheel."))
    return folder


def robosuite_object_files(family: str) -> tuple[Path, Path]:
    """The object file and part map of a robosuite family (a key of :data:`ROBOSUITE_OBJECTS`).

    Raises
    ------
    InputError
        For a family the set does not ship.
    FileFormatError
        If a file is missing.
    """
    if family not in ROBOSUITE_OBJECTS:
        raise InputError(describe("robosuite object family", f"one of {sorted(ROBOSUITE_OBJECTS)}", repr(family)))
    folder = robosuite_data_dir()
    stem = ROBOSUITE_OBJECTS[family]
    xml, part_map = folder / "objects" / f"{stem}.xml", folder / "parts" / f"{stem}.yaml"
    for path in (xml, part_map):
        if not path.is_file():
            raise FileFormatError(describe(f"robosuite {family} file", "an existing file", str(path)))
    return xml, part_map


def load_robosuite_object(family: str, masses: str = "file") -> ObjectSpec:
    """The robosuite object of ``family`` as a part-labelled :class:`~tograsp.sim.objects.ObjectSpec`.

    Parameters
    ----------
    family : str
        A key of :data:`ROBOSUITE_OBJECTS`.
    masses : {"file", "plausible"}
        The file's total mass, or :data:`PLAUSIBLE_MASS_KG` where it lists the family (the file's
        mass distribution is kept either way).

    Raises
    ------
    InputError, FileFormatError
        See :func:`robosuite_object_files` and :func:`tograsp.sim.assets.load_object_file`; InputError
        also for an unknown ``masses``.
    BackendUnavailableError
        Without MuJoCo (``pip install 'tograsp[sim]'``).
    """
    from tograsp.sim.assets import load_object_file

    if masses not in MASS_SOURCES:
        raise InputError(describe("masses", f"one of {MASS_SOURCES}", repr(masses)))
    xml, part_map = robosuite_object_files(family)
    spec = load_object_file(xml, part_map)
    if spec.family != family:
        raise FileFormatError(describe(f"part map {part_map}: family", repr(family), repr(spec.family)))
    if masses == "plausible" and family in PLAUSIBLE_MASS_KG:
        spec = replace(spec, mass_kg=PLAUSIBLE_MASS_KG[family])
    return spec


def _scene_split_supported() -> bool:
    from tograsp.sim.world import SceneConfig

    return any(f.name == "split" for f in dataclasses.fields(SceneConfig))


def build_world(object_set: str, task: str | TaskDefinition, seed: int, *, split: str | None = None,
                config: WorldConfig | None = None, objects: Mapping[str, ObjectSpec] | None = None) -> SimWorld:
    """The seeded single-object scene of (set, task, seed); a resource, use it as a context manager.

    Parameters
    ----------
    object_set : str
        ``"own"`` or ``"robosuite"``.
    task : str or TaskDefinition
        A task of the set (its first family is placed on the table).
    seed : int
        Scene seed (placement, yaw, lighting, depth noise; for ``"own"`` also the object's shape draw),
        as in :func:`tograsp.bench.protocol.run_protocol`.
    split : str, optional
        ``"tune"`` or ``"test"``: passed to the own set's scene generator when its
        :class:`~tograsp.sim.world.SceneConfig` has a ``split`` field (the seed must then lie in the
        split's seeds); ignored otherwise, and always for ``"robosuite"``, whose objects are fixed files.
    config : WorldConfig, optional
        Physics, cameras and noise (default: the protocol's, with its angled and overhead cameras).
    objects : mapping, optional
        Already loaded robosuite objects by family (saves reloading the files per trial).

    Raises
    ------
    InputError
        For an unknown set or task.
    """
    from tograsp.sim.world import SceneConfig, SimWorld

    row = task if isinstance(task, TaskDefinition) else set_task(object_set, task)
    set_tasks(object_set)  # checks the set's name for a row passed directly
    family = row.families[0]
    if object_set == "robosuite":
        spec = objects[family] if objects is not None and family in objects else load_robosuite_object(family)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), _SCENE_STREAM]))
        return SimWorld([spec], config, seed, SceneConfig(), rng=rng)
    scene = SceneConfig(family=family)
    if split is not None and _scene_split_supported():
        scene = replace(scene, split=split)
    return SimWorld.from_seed(seed, family, config, scene)


# ----------------------------------------------------------------------------------------------------------------
# the benchmark


@dataclass(frozen=True)
class ObjectSetBenchConfig:
    """Settings of :func:`run_object_set_benchmark`.

    Attributes
    ----------
    object_set : str
        ``"robosuite"`` or ``"own"`` (:data:`OBJECT_SETS`).
    tasks : tuple of str or None
        Tasks of the set to run (None: all of them, in the set's order).
    trials : int
        Seeds per task: ``seed`` ... ``seed + trials - 1`` (>= 1; 20 by default).
    seed : int or None
        Seed of each task's first trial; None: the first seed of the applied split (the own
        generator's ``split_seeds``: 0 for ``"tune"``, 1000 for ``"test"``), else 0. With a split the
        seeds must lie in its range (the generator refuses others; checked before any trial runs).
    camera : str
        Simulated camera (``"angled"``, the protocol's; or ``"overhead"``).
    group : str
        Ablation group ``"A"``-``"D"`` (D: semantic isolation and critic on, the full system).
    max_attempts : int
        Ranked-retry budget per trial (1: a single attempt, the executed selection is judged).
    split : str or None
        ``"tune"`` / ``"test"`` scene split of the own set's generator, passed on when the generator
        has one (see :func:`build_world`); None: the generator's default.
    masses : str
        Masses of the robosuite objects: ``"plausible"`` (default, :data:`PLAUSIBLE_MASS_KG`: each
        file's own volume times a real density) or ``"file"`` (robosuite's own: props of a few
        grams, which a closing gripper squeezes out, so the benchmark would measure the contact
        model rather than the pipeline); the own set ignores it.
    pipeline : PipelineConfig
        Base settings of the decision (offline reasoners by default); the group sets its two switches.
    views : int
        1 (default): the one camera. 2: when ``camera``'s view offers no grasp, the same scene's
        :data:`SECOND_VIEW` camera decides (:func:`tograsp.pipeline.select_grasp_views`; the views
        are not fused).
    """

    object_set: str = "robosuite"
    tasks: tuple[str, ...] | None = None
    trials: int = 20
    seed: int | None = None
    camera: str = "angled"
    group: str = "D"
    max_attempts: int = 1
    split: str | None = None
    masses: str = "plausible"
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    views: int = 1

    def __post_init__(self) -> None:
        check_views(self.views, self.camera, "ObjectSetBenchConfig")
        set_tasks(self.object_set)
        if self.tasks is not None:
            if not self.tasks:
                raise InputError(describe("ObjectSetBenchConfig.tasks", "None or at least one task", self.tasks))
            for name in self.tasks:
                set_task(self.object_set, name)
        if self.seed is not None and (isinstance(self.seed, bool) or not isinstance(self.seed, int)):
            raise InputError(describe("ObjectSetBenchConfig.seed", "None or an integer", self.seed))
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise InputError(describe("ObjectSetBenchConfig.trials", "an integer >= 1", self.trials))
        if isinstance(self.max_attempts, bool) or not isinstance(self.max_attempts, int) or self.max_attempts < 1:
            raise InputError(describe("ObjectSetBenchConfig.max_attempts", "an integer >= 1", self.max_attempts))
        if self.group not in GROUPS:
            raise InputError(describe("ObjectSetBenchConfig.group", f"one of {sorted(GROUPS)}", repr(self.group)))
        if self.split is not None and self.split not in ("tune", "test"):
            raise InputError(describe("ObjectSetBenchConfig.split", "None, 'tune' or 'test'", repr(self.split)))
        if self.masses not in MASS_SOURCES:
            raise InputError(describe("ObjectSetBenchConfig.masses", f"one of {MASS_SOURCES}", repr(self.masses)))


def _split_seeds(split: str | None, applied: bool) -> range | None:
    """The own generator's seeds of ``split`` when the split is applied and the generator says (else None)."""
    if not applied:
        return None
    from tograsp.sim import objects as generators

    seeds = getattr(generators, "split_seeds", None)
    return seeds(split) if callable(seeds) else None


def _kind(reason: str) -> str:
    """A reason with its numbers replaced by N, so that like failures count together."""
    return re.sub(r"-?\d+(?:\.\d+)?", "N", reason)


def _gist(message: str, limit: int = 160) -> str:
    """What arrived, from a ``describe`` message (the text after its last ", got "), shortened."""
    _, sep, tail = message.rpartition(", got ")
    text = tail if sep else message
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _run_trial(object_set: str, row: TaskDefinition, seed: int, cfg: ObjectSetBenchConfig,
               pipeline_cfg: PipelineConfig, objects: Mapping[str, ObjectSpec]) -> dict[str, Any]:
    from tograsp.sim.robot import SimRobot

    trial: dict[str, Any] = {"task": row.name, "family": row.families[0], "seed": seed, "selected_id": None,
                             "decision_source": None, "attempts": 0, "held": False, "task_valid": False,
                             "reasons": [], "fallbacks": {}, "error": None, "task_possible": True, "executed": False}
    with build_world(object_set, row, seed, split=cfg.split, objects=objects) as world:
        trial.update(_variant_fields(object_set, world.objects[0]))
        trial["task_possible"] = all(part in world.objects[0].part_roles for part in row.required_parts)
        observation = world.render(cfg.camera).observation
        gate = replace(pipeline_cfg.reachability, base_frame=observation.base_frame)
        views = [observation] + [world.render(SECOND_VIEW[cfg.camera]).observation for _ in range(cfg.views - 1)]
        try:
            selection = select_grasp_views(views, row.instruction, replace(pipeline_cfg, reachability=gate))
        except ToGraspError as exc:
            record = exc.record
            stage = "?"
            if record is not None and record.error is not None:
                stage = str(record.error.get("stage", "?"))
            elif record is not None and record.stages:
                stage = record.stages[-1].name
            trial.update(error={"stage": stage, "type": type(exc).__name__, "message": str(exc)},
                         fallbacks=dict(record.fallbacks) if record is not None else {},
                         reasons=[f"pipeline error in stage {stage}: {type(exc).__name__}: {_gist(str(exc))}"])
            return trial
        trial.update(selected_id=selection.decision.selected_id, decision_source=selection.decision.source,
                     fallbacks=dict(selection.record.fallbacks))
        robot = SimRobot(world)
        try:
            report, _record = execute_selection(selection, robot, cfg.max_attempts)
        except ToGraspError as exc:
            trial.update(error={"stage": "execute", "type": type(exc).__name__, "message": str(exc)},
                         reasons=[f"execution error: {type(exc).__name__}: {_gist(str(exc))}"])
            return trial
        if report is None:
            trial["reasons"] = [why_not_executed(selection)]
            return trial
        verdict = row.judge(robot.outcomes[-1])
        trial.update(executed=True, attempts=len(report.attempts), held=bool(report.success),
                     task_valid=bool(report.success and verdict.valid), reasons=list(verdict.reasons))
    return trial


def _variant_fields(object_set: str, spec: ObjectSpec) -> dict[str, Any]:
    """The target's variant and whether tuning saw its kind (own set only; None for fixed files)."""
    if object_set != "own":
        return {"variant": spec.variant or None, "held_out_variant": None, "out_of_tune_range": None}
    from tograsp.sim.objects import is_held_out_variant, out_of_tune_range

    return {"variant": spec.variant, "held_out_variant": is_held_out_variant(spec),
            "out_of_tune_range": out_of_tune_range(spec)}


def _subsets(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Summaries of the trials whose target tuning never saw, and of the rest (own set only)."""
    if not trials or trials[0].get("held_out_variant") is None:
        return {}
    groups = {"held_out_variant": [t for t in trials if t["held_out_variant"]],
              "tune_variant_outside_tune_sizes": [t for t in trials if not t["held_out_variant"]
                                                  and t["out_of_tune_range"]],
              "inside_tune_ranges": [t for t in trials if not t["out_of_tune_range"]]}
    return {name: _summary(group, subsets=False) for name, group in groups.items() if group}


def _summary(trials: list[dict[str, Any]], subsets: bool = True) -> dict[str, Any]:
    valid = sum(t["task_valid"] for t in trials)
    held = sum(t["held"] for t in trials)
    reasons = Counter(_kind(r) for t in trials for r in t["reasons"])
    fallbacks = Counter(f"{stage}: {_kind(reason)}" for t in trials for stage, reason in t["fallbacks"].items())
    possible = [t for t in trials if t.get("task_possible", True)]
    impossible = [t for t in trials if not t.get("task_possible", True)]
    def declined(t: dict[str, Any]) -> bool:
        return not t.get("executed", False) and t["error"] is None

    wrong = sum(bool(t.get("executed", False)) and not t["task_valid"] for t in trials)
    return {"task_valid": f"{valid}/{len(trials)}", "task_valid_count": valid, "held": f"{held}/{len(trials)}",
            "held_count": held, "trials": len(trials),
            "executed_not_valid": f"{wrong}/{len(trials)}", "executed_not_valid_count": wrong,
            "declined": f"{sum(map(declined, trials))}/{len(trials)}",
            "task_possible": len(possible),
            "task_valid_when_possible": f"{sum(t['task_valid'] for t in possible)}/{len(possible)}",
            "declined_when_impossible": f"{sum(map(declined, impossible))}/{len(impossible)}",
            "errors": sum(t["error"] is not None for t in trials),
            "failure_reasons": dict(reasons.most_common()), "fallbacks": dict(fallbacks.most_common()),
            **({"subsets": _subsets(trials)} if subsets and _subsets(trials) else {})}


def run_object_set_benchmark(config: ObjectSetBenchConfig | None = None) -> dict[str, Any]:
    """Run one group over every task x seed of an object set, one decision and (by default) one attempt each.

    Parameters
    ----------
    config : ObjectSetBenchConfig, optional

    Returns
    -------
    dict
        ``config`` (the resolved settings, with ``split_applied``), ``per_task`` (task -> summary),
        ``overall`` (the same summary over every trial), ``total_s`` and ``trials`` (one row per
        trial: task, family, seed, selected ID, decision source, attempts, held, task_valid, the
        judge's reasons, the record's fallbacks by stage, and the pipeline error if the decision
        raised). A summary holds ``task_valid`` / ``held`` as ``"k/n"`` with their counts,
        ``errors``, and ``failure_reasons`` and ``fallbacks`` counted with numbers replaced by N.
        A trial counts as task-valid when the executed grasp lifted and held the object and the
        set's judge accepted it; a pipeline error or an empty ranking counts as a failed trial.
        A trial whose object lacks a part the task needs (``TaskDefinition.required_parts``: a
        handleless cup to hang by its handle) can never be task-valid; each trial says
        ``task_possible`` and ``executed``, and a summary adds ``task_possible`` (the count),
        ``task_valid_when_possible`` and ``declined_when_impossible`` (nothing was executed, which is
        the right answer there), beside the headline ``task_valid`` over every trial. Every summary
        also counts ``executed_not_valid`` (a grasp was executed and the judge refused it: the robot
        did the wrong thing, worse than declining) and ``declined`` (nothing executed, no error).

    Raises
    ------
    InputError
        For a bad configuration (see :class:`ObjectSetBenchConfig`).
    BackendUnavailableError
        Without MuJoCo (``pip install 'tograsp[sim]'``).
    """
    cfg = config or ObjectSetBenchConfig()
    rows = set_tasks(cfg.object_set)
    if cfg.tasks is not None:
        rows = tuple(set_task(cfg.object_set, name) for name in cfg.tasks)
    pipeline_cfg = group_config(cfg.group, cfg.pipeline)
    objects: dict[str, ObjectSpec] = {}
    if cfg.object_set == "robosuite":
        objects = {row.families[0]: load_robosuite_object(row.families[0], cfg.masses) for row in rows}
    split_applied = cfg.object_set == "own" and cfg.split is not None and _scene_split_supported()
    if cfg.split is not None and not split_applied:
        logger.info("split %r not applied: %s", cfg.split, "robosuite objects are fixed files"
                    if cfg.object_set == "robosuite" else "SceneConfig has no split field")
    allowed = _split_seeds(cfg.split, split_applied)
    first = cfg.seed if cfg.seed is not None else (allowed.start if allowed is not None else 0)
    seeds = range(first, first + cfg.trials)
    if allowed is not None and (seeds.start not in allowed or seeds[-1] not in allowed):
        raise InputError(describe(f"seeds of split {cfg.split!r}", f"seeds within {allowed.start}-{allowed.stop - 1}",
                                  f"{seeds.start}-{seeds[-1]}", "Choose another seed, or leave it unset."))
    started = time.perf_counter()
    trials: list[dict[str, Any]] = []
    for row in rows:
        for seed in seeds:
            trial = _run_trial(cfg.object_set, row, seed, cfg, pipeline_cfg, objects)
            trials.append(trial)
            logger.info("%s/%s seed %d: held %s, task-valid %s %s", cfg.object_set, row.name, trial["seed"],
                        trial["held"], trial["task_valid"], trial["reasons"])
    per_task = {row.name: _summary([t for t in trials if t["task"] == row.name]) for row in rows}
    return {"config": {"object_set": cfg.object_set, "tasks": [row.name for row in rows], "trials": cfg.trials,
                       "seed": first, "camera": cfg.camera, "views": cfg.views, "group": cfg.group,
                       "max_attempts": cfg.max_attempts,
                       "split": cfg.split, "split_applied": split_applied,
                       "masses": cfg.masses if cfg.object_set == "robosuite" else "generator",
                       "instructions": {row.name: row.instruction for row in rows}},
            "per_task": per_task, "overall": _summary(trials), "total_s": time.perf_counter() - started,
            "trials": trials}
