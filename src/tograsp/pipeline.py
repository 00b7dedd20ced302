"""The one module that wires the stages into a decision.

``select_grasp`` runs, for one observation and instruction: instruction parsing ->
object isolation -> part candidates (with experience recall) and task-region
selection -> grasp proposal -> task-region filter -> camera->base -> reachability
gate -> optional arm feasibility -> descriptors and the numbered overlay -> critic ->
pre-grasps, and returns the ranked grasps with a :class:`DecisionRecord` that holds
every stage's typed result (:mod:`tograsp.core.stage_results`), timing, prompts, raw
model replies and fallbacks. Each stage runs inside a guard: a stage that raises is
recorded with its error, and the error that reaches the caller carries the record up
to that stage (``error.record``), so a failed decision is never unrecorded.
Execution is separate (:func:`execute_selection`, or
:func:`tograsp.execution.execute_ranked` for a robot of your own).

The two ablation switches of the structured-critic paper are options, not forks:
``semantic_isolation`` (off: the task region is the whole object) and ``critic``
(off: the best reachable proposal score). Groups A-D are their four combinations
(:data:`GROUPS`, :func:`group_config`).
Offline defaults: the rule parser and rule critic of :mod:`tograsp.reasoning` and the
geometric part cues of :mod:`tograsp.perception.parts`; ``critic_backend="vlm"`` asks
an OpenAI-compatible VLM instead (the client is passed in, never configured here).
With several object candidates, the rule reasoner picks the target by its coarse shape,
size, widest section and taper, weighed against its knowledge of every object it knows
(:mod:`tograsp.reasoning.objects`; a cue, not recognition: it declines when no candidate
is probably the target, and the record gives each candidate's probability), or the VLM
reasoner picks it among the numbered object candidates.

The segmenter, the part proposer and the grasp proposer are registry backends
(:func:`tograsp.backends.backend_instance`), chosen by name in the config and built
once per process from their own config section.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import logging
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tograsp.core.config import config_to_mapping
from tograsp.core.decision_record import DecisionRecord, FinalGrasp, StageRecord, error_entry, observation_hashes
from tograsp.core.errors import ConfigError, InputError, InstructionError, StageError, ToGraspError, describe
from tograsp.core.geometry import invert_transform, transform_points
from tograsp.core.grasps import GraspSet
from tograsp.core.gripper import GripperGeometry, gripper_preset
from tograsp.core.observation import Observation
from tograsp.core.records import Candidates, Decision, Descriptor, PartSelection, TaskSpec
from tograsp.core.stage_results import (
    ArmFeasibilityResult,
    CriticResult,
    DescribeResult,
    ExecuteResult,
    FilterResult,
    ObjectsResult,
    ParseResult,
    PartCandidateInfo,
    PartsResult,
    ProposeResult,
    RecalledExperience,
    RecallResult,
    stage_result_to_json,
)
from tograsp.grasping.antipodal import AntipodalConfig
from tograsp.grasping.descriptors import DescriptorConfig, describe_grasps, descriptor_table
from tograsp.grasping.hold import HoldConfig, MassEstimate, target_hold_model
from tograsp.grasping.kinematics import ArmFeasibilityConfig, arm_preset, check_arm_feasibility
from tograsp.grasping.overlay import draw_candidate_overlay, overlay_crop_box
from tograsp.grasping.reachability import ReachabilityConfig, apply_gate, check_reachable
from tograsp.grasping.region import RegionFilterConfig, filter_by_region, hand_above, hand_clearance
from tograsp.memory.recognition import RecognitionConfig
from tograsp.perception.learned.processing import mask_iou
from tograsp.perception.marks import draw_marks, draw_marks_zoomed, whiten_background
from tograsp.perception.parts import BAND_CUES, GeometricParts, PartsConfig, clear_of, measure_object
from tograsp.perception.profile import ShapeProfile, measured_profile
from tograsp.perception.tabletop import TabletopSegmentation, TabletopSegmenterConfig, segment_tabletop
from tograsp.reasoning.capacity import CapacityConfig, check_capacity
from tograsp.reasoning.knowledge import (
    ACTIONS,
    HOLLOW_DENSITY_KG_M3,
    MASS_KG,
    OBJECTS,
    PART_DENSITIES,
    SOLID_DENSITY_KG_M3,
    label_is_part,
    label_word_part,
    part_cue,
    touch_only_cues,
)
from tograsp.reasoning.objects import ObjectChoice, ObjectSize, size_likelihoods
from tograsp.reasoning.reasoners import Critic, Reasoner
from tograsp.reasoning.rule_critic import RuleCriticConfig
from tograsp.reasoning.select import part_roles_by_label
from tograsp.reasoning.vlm_client import ChatClient, start_decision

if TYPE_CHECKING:
    from tograsp.core.robot import GraspRobot
    from tograsp.execution.routine import ExecutionReport
    from tograsp.memory.retrieval import Recaller

__all__ = ["GROUPS", "PipelineConfig", "Selection", "group_config", "select_grasp", "select_grasp_views",
           "execute_selection", "measure_object_candidates", "profile_object_candidates", "table_height_m",
           "ObjectHypotheses", "object_hypotheses"]

logger = logging.getLogger(__name__)

#: The structured-critic paper's ablation groups: name -> (semantic_isolation, critic).
GROUPS: dict[str, tuple[bool, bool]] = {"A": (False, False), "B": (True, False), "C": (False, True),
                                        "D": (True, True)}


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of the whole decision, one section per stage.

    Attributes
    ----------
    semantic_isolation : bool
        Ablation switch: propose and filter in the task region (off: the whole object).
    part_isolation : bool
        With ``semantic_isolation``, whether the task region is a part of the chosen object (on)
        or the chosen object whole (off: Hi-RAGrasp's object-mask baseline, a grasp generator on
        the target's mask; the instruction still picks the target among the objects).
    critic : bool
        Ablation switch: rank candidates with the critic (off: best reachable score).
    memory : bool
        Ablation switch: recall human-corrected experience before choosing the task
        region (needs a ``recaller`` in :func:`select_grasp`); an activated exemplar's
        part cue replaces the rule reasoner's.
    recognise_objects : bool
        With ``memory`` and several object candidates, recognise the target among them by the
        stored experiences' object images and the candidates' sizes
        (:meth:`tograsp.memory.retrieval.Recaller.recognise`: a naive-Bayes choice over the taught
        names, the look and the size reasoner's size cue together). The record's objects stage says
        what recognition found (``recognition``) and which experience recognised the target
        (``recognised_by``).
    recognise_first : bool
        Recognition decides first and the reasoner's choice stands only where recognition declines
        (off: recognition only where the reasoner declines). Chosen on tune scenes: on the clutter
        benchmark's tune split with every family taught, first 31 of 45 right targets, where the
        reasoner declines 30 (the reasoner alone 20); on Hi-RAGrasp's experiment (``tograsp bench s2
        --split tune --trials 10``, a knife and fork experience base) 29 and 28 of 80 grasps with
        memory, 25 without. With the nearest-exemplar rule before the twelfth sitting, recognition
        first had lost 5 of 55 S2 test grasps; with the target's exemplars alone in the store
        recognition declines (every candidate would look like it).
    recognise_both_readings : bool
        With the tabletop segmenter, recognition also weighs the object candidates of its other
        reading (instance splitting toggled: ``segmenter.split``) that none of its own repeats, so a
        hammer the splitting cut apart is still whole in one reading and two touching tools are apart
        in the other; where such a candidate is recognised, that reading's candidates are the scene's
        objects from then on (:func:`object_hypotheses`). Chosen on the clutter benchmark's tune split
        (every family taught, one view each; look, size and shape): 40 of 45 right targets against 39
        with splitting's reading alone and 34 without splitting's.
    recognition : RecognitionConfig
        Settings of that recognition.
    critic_backend : str
        The critic (registry kind ``critic``): ``"rule"``, the offline rule critic, or
        ``"vlm"``, a VLM through the ``client`` given to :func:`select_grasp`.
    reasoner_backend : str
        Instruction parsing, object and part choice (registry kind ``reasoner``):
        ``"rule"``, the offline rule reasoner, or ``"vlm"`` (Set-of-Marks choices)
        through ``client``, falling back to the rules on an unusable reply.
    rule_critic : RuleCriticConfig
        Settings of the ``rule`` critic.
    object_segmenter : str
        Object isolation backend (registry kind ``object_segmenter``; ``"tabletop"``).
    segmenter : TabletopSegmenterConfig
        Settings of the ``tabletop`` segmenter.
    part_proposer : str
        Part candidate backend (registry kind ``part_proposer``: ``"geometric-cues"``, ``"ghs"``).
    parts : PartsConfig
        Settings of the ``geometric-cues`` part proposer (and the object measurements
        every part proposer's result carries).
    region_clearance_m : float
        With semantic isolation, the task region keeps only points at least this far
        from the parts to keep free (the Franka hand's palm reaches 3 cm around the grasp
        centre, plus 2 cm); 0 keeps the whole grasp part.
    fragment_gap_m : float
        When the rule reasoner picks a target among several object candidates, small
        candidates (under a third of its pixels) within this distance of it are taken as
        pieces of it split by hidden parts (a kettle's handle behind its body).
    tool_grip_band_m : float or None
        For elongated objects (tools) with a part to keep free, the task region also
        keeps only points within ``region_clearance_m + tool_grip_band_m`` of that part:
        the handle next to the working end, where a heavy head twists the grip least.
        None keeps the whole cleared handle.
    gripper : str
        Gripper preset (:data:`tograsp.core.gripper.GRIPPER_PRESETS`).
    proposer : str
        Grasp proposer backend (registry kind ``grasp_proposer``: ``"antipodal"``,
        ``"contact_graspnet"``, ``"graspnet_baseline"``, ``"anygrasp"`` or a plug-in).
    antipodal : AntipodalConfig
        Settings of the antipodal proposer (its gripper is overridden by ``gripper``).
    backend_options : dict of str to dict
        Settings of the other backends, one table per backend name, read into that
        backend's own config dataclass (TOML: ``[backend_options.contact_graspnet]``).
    region : RegionFilterConfig
        Task-region filter.
    reachability : ReachabilityConfig
        Workspace and reachability gate (its base frame must match the observation's).
    arm : str or None
        Arm preset for the IK feasibility check (``"ur5e"``, ``"tm5_700"``, ``"panda"``); None skips it.
    arm_feasibility : ArmFeasibilityConfig
        IK settings.
    descriptors : DescriptorConfig
        Descriptor thresholds.
    hold_model : bool
        Run the hold model (:mod:`tograsp.grasping.hold`) on the candidates: its verdict, margin and
        centre-of-mass distance join each descriptor (and the table the critic reads), and the mass
        estimate is recorded in the ``describe`` stage.
    hold : HoldConfig
        The hold model's parameters.
    min_task_confidence : float
        When a stage needs the task (semantic isolation or a task-aware critic), a parsed
        task with less confidence is declined (:class:`~tograsp.core.errors.InstructionError`,
        recorded; nothing executes). 0.6 was chosen on the tune half of the sentence suite
        (``tograsp bench sentences --split tune``; see :mod:`tograsp.reasoning.parse`).
    max_candidates : int
        Most candidates described, drawn and offered to the decision (best scores first).
    pregrasp_offset_m : float
        Retreat of the pre-grasp along the approach, metres, in [0, 0.5]; the gate checks
        the pre-grasps at this retreat (it replaces ``reachability.pregrasp_offset_m``).
    overlay_zoom : bool
        Zoom the numbered overlay on the object and its candidates (the crop, in
        full-image pixels, is recorded in the ``describe`` stage).
    """

    semantic_isolation: bool = False
    part_isolation: bool = True
    critic: bool = False
    memory: bool = False
    recognise_objects: bool = True
    recognise_first: bool = True
    recognise_both_readings: bool = True
    recognition: RecognitionConfig = field(default_factory=RecognitionConfig)
    critic_backend: str = "rule"
    reasoner_backend: str = "rule"
    rule_critic: RuleCriticConfig = field(default_factory=RuleCriticConfig)
    object_segmenter: str = "tabletop"
    segmenter: TabletopSegmenterConfig = field(default_factory=TabletopSegmenterConfig)
    part_proposer: str = "geometric-cues"
    parts: PartsConfig = field(default_factory=PartsConfig)
    region_clearance_m: float = 0.05
    fragment_gap_m: float = 0.03
    tool_grip_band_m: float | None = 0.08
    gripper: str = "franka"
    proposer: str = "antipodal"
    antipodal: AntipodalConfig = field(default_factory=AntipodalConfig)
    backend_options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    region: RegionFilterConfig = field(default_factory=RegionFilterConfig)
    reachability: ReachabilityConfig = field(default_factory=ReachabilityConfig)
    arm: str | None = None
    arm_feasibility: ArmFeasibilityConfig = field(default_factory=ArmFeasibilityConfig)
    descriptors: DescriptorConfig = field(default_factory=DescriptorConfig)
    hold_model: bool = True
    hold: HoldConfig = field(default_factory=HoldConfig)
    min_task_confidence: float = 0.6
    max_candidates: int = 10
    pregrasp_offset_m: float = 0.10
    overlay_zoom: bool = True

    def __post_init__(self) -> None:
        from tograsp.backends import registry

        for name, kind in (("critic_backend", "critic"), ("reasoner_backend", "reasoner"),
                           ("object_segmenter", "object_segmenter"), ("part_proposer", "part_proposer"),
                           ("proposer", "grasp_proposer")):
            value = getattr(self, name)
            if value not in registry(kind):
                raise ConfigError(describe(f"PipelineConfig.{name}", f"one of {registry(kind).names()}",
                                           repr(value), "Run `tograsp doctor` to list every backend."))
        if not 0.0 <= self.min_task_confidence <= 1.0:
            raise ConfigError(describe("PipelineConfig.min_task_confidence", "a confidence in [0, 1]",
                                       self.min_task_confidence))
        if self.max_candidates < 1:
            raise ConfigError(describe("PipelineConfig.max_candidates", "an integer >= 1", self.max_candidates))
        if not np.isfinite(self.pregrasp_offset_m) or not 0 <= self.pregrasp_offset_m <= 0.5:
            raise ConfigError(describe("PipelineConfig.pregrasp_offset_m", "a retreat in [0, 0.5] metres",
                                       self.pregrasp_offset_m))
        gripper_preset(self.gripper)

    def backend_config(self, kind: str, name: str) -> Any:
        """The settings of backend ``name`` of ``kind``: its own section, or its ``backend_options`` table (or None)."""
        own = {("grasp_proposer", "antipodal"): dataclasses.replace(self.antipodal, gripper=self.gripper),
               ("object_segmenter", "tabletop"): self.segmenter, ("part_proposer", "geometric-cues"): self.parts,
               ("critic", "rule"): self.rule_critic}
        if (kind, name) in own:
            return own[(kind, name)]
        return self.backend_options.get(name)


def group_config(group: str, base: PipelineConfig | None = None) -> PipelineConfig:
    """``base`` (default: the defaults) with the switches of ablation group ``group`` (A-D).

    Raises
    ------
    ConfigError
        For a group other than A, B, C or D.
    """
    if group not in GROUPS:
        raise ConfigError(describe("group", f"one of {sorted(GROUPS)}", repr(group)))
    isolation, critic = GROUPS[group]
    return dataclasses.replace(base or PipelineConfig(), semantic_isolation=isolation, critic=critic)


@dataclass(frozen=True, eq=False)
class Selection:
    """The outcome of one decision.

    Attributes
    ----------
    record : DecisionRecord
        The auditable record (every stage).
    candidates_base : GraspSet
        The described candidates in the base frame, in ID order.
    descriptors : tuple of Descriptor
        One per candidate; ``descriptors[i].id`` is the ID drawn on the overlay.
    decision : Decision
        Ranked IDs and who decided.
    ranked : tuple of FinalGrasp
        The grasps to try, most preferred first, with pre-grasps (all inside the workspace).
    overlay : numpy.ndarray of uint8, shape (H, W, 3)
        The numbered candidate image.
    object_mask : numpy.ndarray of bool, shape (H, W)
        The isolated object region.
    parts : Candidates or None
        The part candidates (labels are geometric cues), when the parts stage ran.
    region_mask : numpy.ndarray of bool, shape (H, W)
        The task region grasps were proposed in and filtered by.
    part_region_mask : numpy.ndarray of bool, shape (H, W)
        The grasp part as grounded (the chosen part candidates), before the region was
        kept clear of the parts to avoid; the whole object with isolation off.
    target_mask : numpy.ndarray of bool, shape (H, W)
        The object the part candidates were cut from (the chosen target in clutter).
    marks_image : numpy.ndarray of uint8, shape (h, w, 3), or None
        The numbered part candidates exactly as the reasoner saw them (zoomed, background whitened).
    rgb : numpy.ndarray of uint8, shape (H, W, 3), or None
        The observation's image (for pictures of the decision).
    objects : Candidates or None
        The object candidates the segmenter made, numbered as the target was chosen among them
        (what a person points at to say which one the instruction meant); None when none stood
        on the table.
    table_z_m : float or None
        Height of the table plane in the base frame, metres (None: not known).
    """

    record: DecisionRecord
    candidates_base: GraspSet
    descriptors: tuple[Descriptor, ...]
    decision: Decision
    ranked: tuple[FinalGrasp, ...]
    overlay: NDArray[np.uint8]
    object_mask: NDArray[np.bool_]
    parts: Candidates | None = None
    region_mask: NDArray[np.bool_] | None = None
    part_region_mask: NDArray[np.bool_] | None = None
    target_mask: NDArray[np.bool_] | None = None
    marks_image: NDArray[np.uint8] | None = None
    rgb: NDArray[np.uint8] | None = None
    objects: Candidates | None = None
    table_z_m: float | None = None

    @property
    def final_grasp(self) -> FinalGrasp | None:
        """The first grasp to execute, if any candidate survived."""
        return self.ranked[0] if self.ranked else None


# ----------------------------------------------------------------------------------------------------------------
# the guard around each stage


@dataclass
class _Slot:
    """What a running stage has produced so far (recorded when it ends, also when it raises)."""

    backend: str
    result: Any = None
    fallback_reason: str | None = None
    prompts: tuple[str, ...] = ()
    raw_replies: tuple[str, ...] = ()

    def fall_back(self, reason: str | None) -> None:
        """Add a fallback reason (joined to an earlier one)."""
        if reason:
            self.fallback_reason = f"{self.fallback_reason}; {reason}" if self.fallback_reason else reason

    def model_step(self, prompts: tuple[str, ...], raw_replies: tuple[str, ...], fallback: str | None) -> None:
        """Record a model call's prompts, replies and fallback."""
        self.prompts, self.raw_replies = (*self.prompts, *prompts), (*self.raw_replies, *raw_replies)
        self.fall_back(fallback)


class _Recorder:
    """Runs stages inside a guard and builds the (possibly partial) record."""

    def __init__(self, observation: Observation, instruction: str, config: PipelineConfig) -> None:
        self.observation, self.instruction, self.config = observation, instruction, config
        self.stages: list[StageRecord] = []
        self.notes: list[str] = []
        self.failed_stage: str | None = None

    @contextmanager
    def stage(self, name: str, backend: str) -> Iterator[_Slot]:
        slot = _Slot(backend)
        started = time.perf_counter()
        try:
            yield slot
        except BaseException as exc:
            if self.failed_stage is None:
                self.failed_stage = name
                output = slot.result if slot.result is not None else {}
                try:
                    record = StageRecord(name, slot.backend, time.perf_counter() - started, output, slot.prompts,
                                         slot.raw_replies, slot.fallback_reason, error_entry(exc))
                except (InputError, TypeError, ValueError):  # a partial output that cannot be written
                    record = StageRecord(name, slot.backend, time.perf_counter() - started, {}, slot.prompts,
                                         slot.raw_replies, slot.fallback_reason, error_entry(exc))
                self.stages.append(record)
            raise
        if slot.result is None:
            raise StageError(f"stage {name!r} finished without a result (a pipeline bug)", name)
        self.stages.append(StageRecord(name, slot.backend, time.perf_counter() - started, slot.result, slot.prompts,
                                       slot.raw_replies, slot.fallback_reason))

    def record(self, final_grasp: FinalGrasp | None = None, error: Mapping[str, Any] | None = None) -> DecisionRecord:
        return DecisionRecord(
            instruction=self.instruction,
            input_hashes=observation_hashes(self.observation, self.instruction),
            config=config_to_mapping(self.config),
            stages=tuple(self.stages),
            final_grasp=final_grasp,
            notes=tuple(self.notes),
            error=error,
        )

    def failure(self, exc: Exception) -> ToGraspError:
        """The error to raise for ``exc``, carrying the record up to the failed stage."""
        stage = self.failed_stage or "inputs"
        error = exc if isinstance(exc, ToGraspError) else StageError(
            f"stage {stage!r} raised {type(exc).__name__}: {exc}", stage)
        error.record = self.record(error=error_entry(exc, stage))
        return error


# ----------------------------------------------------------------------------------------------------------------
# the decision


def select_grasp(observation: Observation, instruction: str, config: PipelineConfig | None = None, *,
                 client: ChatClient | None = None, recaller: Recaller | None = None) -> Selection:
    """Choose ranked grasps for one observation and instruction (see the module docstring).

    Parameters
    ----------
    observation : Observation
        RGB-D frame with intrinsics and ``T_base_from_cam``.
    instruction : str
        The task sentence.
    config : PipelineConfig, optional
    client : ChatClient, optional
        The VLM for ``critic_backend="vlm"`` or ``reasoner_backend="vlm"`` (for example
        ``OpenAICompatibleClient(VLMConfig.from_env())``); required then, unused otherwise.
    recaller : Recaller, optional
        Experience retrieval (:class:`tograsp.memory.retrieval.Recaller`) for ``memory=True``.

    Returns
    -------
    Selection
        Never contains a grasp outside the configured workspace.

    Raises
    ------
    ToGraspError
        Any error of a stage; its ``record`` attribute is the decision record up to and
        including the failed stage, with an ``error`` entry (type, message, stage).
        ConfigError if the gate's base frame differs from the observation's or a VLM
        backend has no client; InputError (without a record) if the instruction is not a
        str, and if a rule-based stage is on and the instruction names no object the rule
        reasoner knows; StageError (with the original as its cause) for an exception that
        is not a tograsp error.
    """
    if not isinstance(instruction, str):  # the record hashes the text: refuse before any stage runs
        raise InputError(describe("instruction", "the task sentence as a str", type(instruction).__name__,
                                  "Pass text, e.g. 'Pour water from the mug.' (decode bytes first)."))
    cfg = config or PipelineConfig()
    recorder = _Recorder(observation, instruction, cfg)
    try:
        _check_arguments(observation, cfg, recaller)
        reasoner, critic = _reasoning_backends(cfg, client)
        start_decision(client)  # one deadline budget for every model call of this decision
        return _decide(observation, instruction, cfg, reasoner, critic, recaller, recorder)
    except ToGraspError as exc:
        recorder.failure(exc)  # attaches the record to the error itself
        raise
    except Exception as exc:
        raise recorder.failure(exc) from exc


def select_grasp_views(observations: Sequence[Observation], instruction: str, config: PipelineConfig | None = None,
                       *, client: ChatClient | None = None, recaller: Recaller | None = None) -> Selection:
    """Choose ranked grasps from the first of several views that offers one (a second camera for hidden parts).

    Each observation is decided on alone, in the order given (:func:`select_grasp`), until one
    ranks a grasp; that decision is returned, and its record's ``notes`` say what each earlier
    view concluded. The views are not fused: a part hidden from the first camera (a kettle's
    handle behind its body) is only used when another camera sees it whole. When no view offers a
    grasp, the first view's decision is returned with the others' conclusions in its notes.
    Grasps are in the base frame, so a decision from any view executes the same way.

    Parameters
    ----------
    observations : sequence of Observation
        At least one, all in the same base frame (e.g. two fixed cameras of one cell).
    instruction : str
    config : PipelineConfig, optional
        Its reachability gate's ``base_frame`` must be the observations'.
    client, recaller
        As for :func:`select_grasp`.

    Returns
    -------
    Selection

    Raises
    ------
    InputError
        For no observations, or observations in different base frames.
    ToGraspError
        Any error of a stage, as :func:`select_grasp` raises it (the view's record attached).
    """
    views = list(observations)
    if not views or not all(isinstance(o, Observation) for o in views):
        raise InputError(describe("observations", "one or more Observation objects",
                                  f"{len(views)} items" if views else "none"))
    frames = {o.base_frame for o in views}
    if len(frames) > 1:
        raise InputError(describe("observations", "views in one base frame", sorted(frames),
                                  "Express every camera's T_base_from_cam in the robot's base frame."))
    notes: list[str] = []
    first: Selection | None = None
    for k, observation in enumerate(views, start=1):
        selection = select_grasp(observation, instruction, config, client=client, recaller=recaller)
        if selection.ranked:
            if k > 1:
                notes.append(f"decided on view {k} of {len(views)} ({observation.camera_frame})")
                record = dataclasses.replace(selection.record, notes=(*selection.record.notes, *notes))
                return dataclasses.replace(selection, record=record)
            return selection
        why = selection.record.fallbacks.get("critic") or selection.decision.reasoning or "nothing ranked"
        notes.append(f"view {k} ({observation.camera_frame}) offered no grasp: {why}")
        if first is None:
            first = selection
    assert first is not None
    if len(views) == 1:
        return first
    return dataclasses.replace(first, record=dataclasses.replace(first.record, notes=(*first.record.notes, *notes)))


def _check_arguments(observation: Observation, cfg: PipelineConfig, recaller: Recaller | None) -> None:
    if cfg.reachability.base_frame != observation.base_frame:
        raise ConfigError(describe("reachability.base_frame", f"the observation's base frame "
                                   f"{observation.base_frame!r}", repr(cfg.reachability.base_frame)))
    if cfg.memory and recaller is None:
        raise ConfigError(describe("recaller", "a tograsp.memory.retrieval.Recaller for memory=True", None,
                                   "Open an ExperienceStore and pass recaller=Recaller(store, text, image)."))


def _reasoning_backends(cfg: PipelineConfig, client: ChatClient | None) -> tuple[Reasoner, Critic | None]:
    """The reasoner and (critic switch on) the critic, built from the registry as ``factory(settings, client)``.

    A backend that needs a VLM raises ConfigError without ``client``.
    """
    from tograsp.backends import registry

    def build(kind: str, name: str) -> Any:
        return registry(kind).load(name)(cfg.backend_config(kind, name), client)

    reasoner = build("reasoner", cfg.reasoner_backend)
    critic = build("critic", cfg.critic_backend) if cfg.critic else None
    return reasoner, critic


def _decide(observation: Observation, instruction: str, cfg: PipelineConfig, reasoner: Reasoner,
            critic: Critic | None, recaller: Recaller | None, recorder: _Recorder) -> Selection:
    """The stages in order; each runs in the recorder's guard."""
    gripper = gripper_preset(cfg.gripper)

    with recorder.stage("parse", reasoner.name) as slot:
        task, read_again = _parse(slot, instruction, cfg, reasoner, critic, None)

    with recorder.stage("objects", cfg.object_segmenter) as slot:
        scene = _isolate_objects(slot, observation, task, instruction, cfg, reasoner,
                                 recaller if cfg.memory else None)
    if not scene.object_mask.any():
        recorder.notes.append("no object was isolated")
    if read_again:  # the sentence named no object the reasoner knows: read it with what is on the table
        with recorder.stage("parse", reasoner.name) as slot:
            task, _ = _parse(slot, instruction, cfg, reasoner, critic, ("unknown",) * scene.objects)

    grounding = _Grounding(None, scene.object_mask, scene.object_mask, None)
    if cfg.semantic_isolation or cfg.critic or cfg.memory:
        with recorder.stage("parts", f"{cfg.part_proposer}+rule") as slot:
            grounding = _ground_task_region(slot, recorder, observation, scene, task, instruction, cfg, reasoner,
                                            recaller)
    else:
        with recorder.stage("parts", "none") as slot:
            slot.result = PartsResult(task_region="whole object (semantic isolation off)")

    with recorder.stage("propose", cfg.proposer) as slot:
        grasps_cam = _propose(slot, observation, scene, grounding, cfg)
        proposed_result = slot.result if isinstance(slot.result, ProposeResult) else None

    with recorder.stage("filter", "region+reachability") as slot:
        reachable = _filter(slot, observation, grasps_cam, scene, grounding, cfg)
        filtered = slot.result if isinstance(slot.result, FilterResult) else None
    passed_gate = len(reachable)

    if cfg.arm is not None:
        with recorder.stage("arm_feasibility", cfg.arm) as slot:
            reachable = _arm_feasible(slot, reachable, gripper, cfg)

    candidates = reachable.subset(np.arange(min(len(reachable), cfg.max_candidates)))
    with recorder.stage("describe", "descriptors") as slot:
        described = _describe(slot, observation, candidates, scene, grounding, gripper, cfg, task)

    why_empty = _why_no_candidate(scene, grounding, grasps_cam, reachable, filtered, passed_gate, proposed_result)
    with recorder.stage("critic", critic.name if critic is not None else "geometric:best-score") as slot:
        decision = _criticise(slot, task, instruction, described, scene, critic, why_empty)

    ranked = _final_grasps(decision, candidates, described.descriptors, observation, cfg)
    overlay = draw_candidate_overlay(observation, candidates, described.descriptors, gripper,
                                     highlight_id=decision.selected_id, crop=described.crop)
    record = recorder.record(final_grasp=ranked[0] if ranked else None)
    return Selection(record, candidates, described.descriptors, decision, ranked, overlay, scene.object_mask,
                     grounding.parts, grounding.region_mask, grounding.part_region_mask, scene.target_mask,
                     grounding.marks_image, observation.rgb,
                     scene.segmentation.objects if len(scene.segmentation.objects) else None, scene.table_z_m)


# ----------------------------------------------------------------------------------------------------------------
# the stages, each a function of what it needs


def _parse(slot: _Slot, instruction: str, cfg: PipelineConfig, reasoner: Reasoner, critic: Critic | None,
           objects_on_table: tuple[str, ...] | None) -> tuple[TaskSpec | None, bool]:
    """Stage 1: the TaskSpec (None when it cannot be parsed and no stage needs it).

    Returns the task and whether to read the sentence again once the objects on the table
    are known (the first reading, ``objects_on_table`` None, named no known object).

    Raises
    ------
    InstructionError
        When a stage needs the task and it was read with less than ``min_task_confidence``.
    """
    needs_task = cfg.semantic_isolation or (critic is not None and critic.needs_task)
    try:
        step = reasoner.parse(instruction, objects_on_table)
    except InputError as exc:
        slot.result = ParseResult(None)
        if objects_on_table is None:
            slot.fall_back(f"instruction not parsed ({exc}); read again with the objects on the table")
            return None, True
        if needs_task:
            raise
        slot.fall_back(f"instruction not parsed ({exc}); no stage here needs it")
        return None, False
    slot.model_step(step.prompts, step.raw_replies, step.fallback_reason)
    task: TaskSpec = step.result
    slot.result = ParseResult(task, step.problems)
    if needs_task and task.confidence < cfg.min_task_confidence:
        raise InstructionError(describe(
            "instruction", f"a task understood with confidence >= {cfg.min_task_confidence}",
            f"{task.action} the {task.target_object} at confidence {task.confidence:.2f} ({task.rationale})",
            "Say what to do with which object, e.g. 'Pour water from the mug.'; nothing was executed."))
    return task, False


@dataclass(frozen=True, eq=False)
class _SceneObjects:
    """The objects stage's masks and heights (pipeline-internal)."""

    segmentation: TabletopSegmentation
    objects: int
    object_mask: NDArray[np.bool_]
    target_mask: NDArray[np.bool_]
    table_z_m: float
    top_z_m: float


def _isolate_objects(slot: _Slot, observation: Observation, task: TaskSpec | None, instruction: str,
                     cfg: PipelineConfig, reasoner: Reasoner, recaller: Recaller | None = None) -> _SceneObjects:
    """Stage 2: object candidates and the target among them (the reasoner, and recognition by experience)."""
    from tograsp.backends import backend_instance

    segmenter = backend_instance("object_segmenter", cfg.object_segmenter,
                                 cfg.backend_config("object_segmenter", cfg.object_segmenter))
    if getattr(segmenter, "takes_query", False):  # a text-prompted segmenter (grounded-sam) looks for the target
        segmentation = segmenter.segment(observation, query=task.target_object if task is not None else None)
    else:
        segmentation = segmenter.segment(observation)
    slot.fall_back(getattr(segmentation, "fallback_reason", None))  # e.g. grounded-sam found nothing: tabletop's
    object_mask, objects = segmentation.objects_mask, segmentation.objects
    target_mask = objects.masks[0] if len(objects) else object_mask
    table_z = _table_z(observation, segmentation)
    result = ObjectsResult(len(objects), int(object_mask.sum()), "every object candidate standing on the table")
    if not object_mask.any():
        slot.fall_back("nothing stands on the table; proposing on the whole scene")
    elif len(objects) > 1:
        sizes = _object_sizes(observation, objects, table_z, cfg.parts)
        step = reasoner.choose_object(task, instruction, objects, draw_marks(observation.rgb, objects), sizes)
        choice: ObjectChoice = step.result
        if step.prompts:
            slot.backend = f"{cfg.object_segmenter}+{reasoner.name}"
        slot.model_step(step.prompts, step.raw_replies, step.fallback_reason)
        result = dataclasses.replace(result, scores={str(k): v for k, v in choice.scores.items()},
                                     reasoning=choice.reasoning, problems=step.problems)
        if ((choice.target_id is None or cfg.recognise_first) and cfg.memory and cfg.recognise_objects
                and recaller is not None and task is not None):  # the taught objects may tell (or tell better)
            hypotheses = object_hypotheses(observation, segmentation, cfg, sizes)
            recognised = recaller.recognise(task.target_object, observation.rgb, hypotheses.masks, cfg.recognition,
                                            [size_likelihoods(task.target_object, size) for size in hypotheses.sizes],
                                            hypotheses.profiles)
            result = dataclasses.replace(result, recognition=recognised.reason + hypotheses.described())
            if recognised.chosen is not None:
                slot.backend += f"+experience:{recaller.image_embedder.name}"
                read, chosen_id = hypotheses.candidate(recognised.chosen)
                if read is not segmentation:  # the other reading isolates the target: its objects are the scene's
                    segmentation, objects = read, read.objects
                    object_mask = segmentation.objects_mask
                    result = dataclasses.replace(result, objects=len(objects))
                choice = ObjectChoice(chosen_id, choice.scores,
                                      f"{choice.reasoning}; recognised by experience: {recognised.reason}"
                                      + hypotheses.described(recognised.chosen))
                result = dataclasses.replace(result, recognised_by=recognised.exemplar_id, reasoning=choice.reasoning)
        if choice.target_id is not None:
            objects.index_of(choice.target_id)  # a reasoner may only pick a candidate the segmenter made
            target_mask, merged = _with_fragments(observation, objects, choice.target_id, cfg.fragment_gap_m)
            object_mask = target_mask
            result = dataclasses.replace(
                result, target_id=choice.target_id, merged_fragments=tuple(merged),
                region=f"object candidate {choice.target_id}" + (f" with its fragments {merged}" if merged else ""),
                object_pixels=int(object_mask.sum()))
        else:
            unrecognised = f"; not recognised by experience: {result.recognition}" if result.recognition else ""
            slot.fall_back(f"{len(objects)} object candidates: {choice.reasoning}{unrecognised}; the region is all of "
                           "them and the parts are read on the largest (a VLM reasoner picks the target among numbered "
                           "objects)")
    slot.result = result
    top_z = _object_top_z(observation, object_mask, table_z)
    return _SceneObjects(segmentation, len(objects), object_mask, target_mask, table_z, top_z)


def measure_object_candidates(observation: Observation, segmentation: TabletopSegmentation,
                              parts: PartsConfig | None = None) -> list[ObjectSize]:
    """What the objects stage tells its reasoner about each object candidate of ``segmentation``.

    Parameters
    ----------
    observation : Observation
    segmentation : TabletopSegmentation
        The object segmenter's result on ``observation`` (its table plane gives the heights).
    parts : PartsConfig, optional
        The measuring settings (the pipeline's ``parts``).

    Returns
    -------
    list of ObjectSize
        One per candidate, in order; a candidate too small to measure reads as a 0 m upright object.
    """
    return _object_sizes(observation, segmentation.objects, _table_z(observation, segmentation),
                         parts or PartsConfig())


@dataclass(frozen=True, eq=False)
class ObjectHypotheses:
    """The object candidates recognition weighs (:func:`object_hypotheses`).

    Attributes
    ----------
    masks : numpy.ndarray of bool, shape (N, H, W)
        The segmentation's own candidates (the first ``own``), then those of its other reading that none of
        them repeats.
    sizes : list of ObjectSize
        What the reasoner would be told of each (:func:`measure_object_candidates`).
    profiles : list of ShapeProfile or None
        The footprint profile of each (:func:`profile_object_candidates`).
    own : int
        How many of them are the segmentation's own.
    segmentation : TabletopSegmentation
        The segmentation.
    other : TabletopSegmentation or None
        Its other reading (None: not read).
    other_index : tuple of int
        For each hypothesis after the first ``own``, its index among ``other.objects``.
    other_split : bool or None
        Whether the other reading splits touching objects (None when there is none).
    """

    masks: NDArray[np.bool_]
    sizes: list[ObjectSize]
    profiles: list[ShapeProfile | None]
    own: int
    segmentation: TabletopSegmentation
    other: TabletopSegmentation | None = None
    other_index: tuple[int, ...] = ()
    other_split: bool | None = None

    def candidate(self, index: int) -> tuple[TabletopSegmentation, int]:
        """The reading hypothesis ``index`` belongs to and its candidate ID there."""
        if index < self.own:
            return self.segmentation, int(self.segmentation.objects.ids[index])
        if self.other is None or not 0 <= index - self.own < len(self.other_index):
            raise InputError(describe("hypothesis index", f"0 to {len(self.masks) - 1}", index))
        return self.other, int(self.other.objects.ids[self.other_index[index - self.own]])

    def described(self, index: int | None = None) -> str:
        """For the record: which hypotheses are the other reading's (and, given ``index``, where that one is)."""
        if self.other is None or len(self.masks) == self.own:
            return ""
        how = "with" if self.other_split else "without"
        if index is None:
            which = (f"candidate {self.own + 1} of this list is the object candidate" if len(self.masks) == self.own + 1
                     else f"candidates {self.own + 1}-{len(self.masks)} of this list are the object candidates")
            return f" ({which} of the reading {how} instance splitting that the scene's do not repeat)"
        if index < self.own:
            return ""
        _, cid = self.candidate(index)
        return f"; the scene's objects are now the reading {how} instance splitting, the target its candidate {cid}"


#: Least IoU of two candidates of the two readings for one to repeat the other (the same cluster read twice:
#: the readings differ only where splitting cut or joined).
_SAME_CANDIDATE_IOU = 0.95


def object_hypotheses(observation: Observation, segmentation: TabletopSegmentation, cfg: PipelineConfig,
                      own_sizes: list[ObjectSize] | None = None) -> ObjectHypotheses:
    """The object candidates recognition weighs: ``segmentation``'s, and with the tabletop segmenter and
    ``cfg.recognise_both_readings``, those of its other reading (``cfg.segmenter`` with ``split`` toggled) whose
    IoU with each of its own is at most 0.95.

    Recognition assumes one target among the hypotheses; two readings of one object overlap, and the one whose
    look, size and shape fit the taught object better takes the probability. ``own_sizes``: the segmentation's
    candidates' sizes when already measured (:func:`measure_object_candidates`), else they are measured here.
    """
    table_z = _table_z(observation, segmentation)
    own = segmentation.objects
    masks = list(own.masks)
    sizes = list(own_sizes) if own_sizes is not None else _object_sizes(observation, own, table_z, cfg.parts)
    profiles = _object_profiles(observation, own, table_z)
    if not (cfg.recognise_both_readings and cfg.object_segmenter == "tabletop"):
        return ObjectHypotheses(own.masks, sizes, profiles, len(own), segmentation)
    split = not cfg.segmenter.split
    other = segment_tabletop(observation, dataclasses.replace(cfg.segmenter, split=split))
    overlap = mask_iou(other.objects.masks, own.masks) if len(own) and len(other.objects) else None
    index = (list(range(len(other.objects))) if overlap is None
             else np.flatnonzero(overlap.max(axis=1) <= _SAME_CANDIDATE_IOU).tolist())
    if index:  # numbered after the segmentation's own, as in the recognition's reason
        extra = Candidates(other.objects.masks[index], tuple(other.objects.labels[k] for k in index),
                           other.objects.scores[index], tuple(other.objects.methods[k] for k in index),
                           first_id=own.first_id + len(own), kind="object")
        masks += list(extra.masks)
        sizes += _object_sizes(observation, extra, table_z, cfg.parts)
        profiles += _object_profiles(observation, extra, table_z)
    stacked = np.stack(masks) if masks else own.masks
    return ObjectHypotheses(stacked, sizes, profiles, len(own), segmentation, other, tuple(index), split)


def profile_object_candidates(observation: Observation, segmentation: TabletopSegmentation
                              ) -> list[ShapeProfile | None]:
    """The footprint profile of each object candidate of ``segmentation`` (what recognition compares with the
    taught exemplars' profiles, :mod:`tograsp.perception.profile`), heights above its table plane.

    Returns
    -------
    list of ShapeProfile or None
        One per candidate, in order; None for a candidate too small (or too depth-less) to measure.
    """
    return _object_profiles(observation, segmentation.objects, _table_z(observation, segmentation))


def table_height_m(observation: Observation, segmentation: TabletopSegmentation) -> float:
    """Height of ``segmentation``'s table plane in the base frame, metres (0 without a plane)."""
    return _table_z(observation, segmentation)


def _object_profiles(observation: Observation, objects: Candidates, table_z: float) -> list[ShapeProfile | None]:
    return [measured_profile(observation, mask, table_z) for mask in objects.masks]


def _object_sizes(observation: Observation, objects: Candidates, table_z: float, parts: PartsConfig
                  ) -> list[ObjectSize]:
    sizes = []
    for cid, mask in zip(objects.ids, objects.masks, strict=True):
        try:
            size = measure_object(observation, mask, table_z, parts)
            sizes.append(ObjectSize(int(cid), size.shape, size.height_m, size.length_m, size.widest_m, size.taper))
        except InputError:
            sizes.append(ObjectSize(int(cid), "upright", 0.0, 0.0))
    return sizes


@dataclass(frozen=True, eq=False)
class _Grounding:
    """The parts stage's masks (pipeline-internal); ``avoid_mask`` the parts to keep free, ``clear_mask`` those of
    them the whole hand keeps its distance from (the touch-only ones left out), ``clear_part_mask`` those of them
    that are the part itself rather than a band of a body (kept farther, ``avoid_part_clearance_m``), ``declined``
    why no part the task allows can be held (then no grasp is offered), ``kept_clear_ids`` the part candidates of
    ``clear_mask`` (the descriptors say which of them the hand covers from above)."""

    parts: Candidates | None
    region_mask: NDArray[np.bool_]
    part_region_mask: NDArray[np.bool_]
    marks_image: NDArray[np.uint8] | None
    avoid_mask: NDArray[np.bool_] | None = None
    declined: str | None = None
    clear_mask: NDArray[np.bool_] | None = None
    clear_part_mask: NDArray[np.bool_] | None = None
    kept_clear_ids: tuple[int, ...] = ()


def _ground_task_region(slot: _Slot, recorder: _Recorder, observation: Observation, scene: _SceneObjects,
                        task: TaskSpec | None, instruction: str, cfg: PipelineConfig, reasoner: Reasoner,
                        recaller: Recaller | None) -> _Grounding:
    """Stages 3-4: part candidates of the target, recalled experience, and the task region."""
    whole = _Grounding(None, scene.object_mask, scene.object_mask, None)
    if not scene.object_mask.any():
        slot.result = PartsResult(task_region="whole scene (no object)")
        slot.fall_back("no object to cut into parts")
        return whole
    found = _part_candidates(slot, observation, scene, cfg)
    if found is None:
        return whole
    parts = found.candidates
    marks = _marks_image(observation, parts, scene.object_mask)
    result = PartsResult(
        task_region="", object_shape=found.shape, object_height_m=found.height_m,
        elongation=round(found.elongation, 3),
        candidates=tuple(PartCandidateInfo(int(i), cue.label, cue.points, round(cue.extent_across_m, 4),
                                           round(cue.height_m, 4))
                         for i, cue in zip(parts.ids, found.cues, strict=True)))
    exemplar: RecalledExperience | None = None
    exemplar_image: NDArray[np.uint8] | None = None
    if cfg.memory and recaller is not None:
        with recorder.stage("recall", f"experience:{recaller.text_embedder.name}") as recall_slot:
            exemplar, exemplar_image = _recall(recall_slot, recaller, observation, scene, found, task, instruction)
    whole_object = _Grounding(parts, scene.object_mask, scene.object_mask, marks)
    if not cfg.semantic_isolation:
        slot.result = dataclasses.replace(
            result, task_region="whole object (semantic isolation off; parts only label the descriptors)")
        return whole_object
    if not cfg.part_isolation:
        slot.result = dataclasses.replace(
            result, task_region="the chosen object whole (part isolation off; parts only label the descriptors)")
        return whole_object
    if (task is None and exemplar is None) or len(parts) == 0:
        slot.result = dataclasses.replace(result, task_region="whole object")
        slot.fall_back("no task or no part candidates; region = whole object")
        return whole_object
    # the exemplar's image goes to reasoners that take it (a keyword of the Reasoner protocol since 2026-12-24)
    step = (reasoner.choose_parts(task, instruction, parts, marks, exemplar, exemplar_image=exemplar_image)
            if exemplar_image is not None else reasoner.choose_parts(task, instruction, parts, marks, exemplar))
    choice: PartSelection = step.result
    if step.prompts:
        slot.backend = f"{cfg.part_proposer}+{reasoner.name}"
    slot.prompts, slot.raw_replies = step.prompts, step.raw_replies
    problems = step.problems
    # gripper capacity: the chosen grasp part must fit the gripper, else the task's next allowed part, else decline
    try:
        footprint: float | None = round(measure_object(observation, scene.target_mask, scene.table_z_m,
                                                       cfg.parts).width_m, 4)
    except InputError:
        footprint = None
    antipodal = cfg.proposer == "antipodal"  # its margins are what it needs to open around a part
    capacity = check_capacity(task, parts, choice, result.candidates, gripper_preset(cfg.gripper), CapacityConfig(
        jaw_clearance_m=min(cfg.antipodal.jaw_margin_m, cfg.antipodal.min_jaw_margin_m) if antipodal else 0.0,
        fingertip_clearance_m=cfg.antipodal.table_clearance_m if antipodal else 0.0),
        object_width_m=footprint, elongation=found.elongation)
    choice = capacity.selection
    avoid = _union(parts, choice.avoid_ids) if choice.avoid_ids else None
    touch_only = touch_only_cues(task.action, task.target_object) if task is not None else ()
    kept_clear = tuple(i for i in choice.avoid_ids if parts.labels[parts.index_of(i)] not in touch_only)
    clear = _union(parts, kept_clear) if kept_clear else None
    whole_parts = tuple(i for i in kept_clear if parts.labels[parts.index_of(i)] not in BAND_CUES)
    clear_parts = _union(parts, whole_parts) if whole_parts else None
    region = _union(parts, choice.region_ids) if choice.region_ids else scene.object_mask
    result = dataclasses.replace(result, selection=choice, task_region=f"part candidates {list(choice.region_ids)}",
                                 region_pixels=int(region.sum()), problems=problems, object_width_m=footprint,
                                 capacity=capacity.verdicts, held_part=capacity.held_part,
                                 capacity_reason=capacity.reason, capacity_declined=capacity.declined)
    slot.result = result
    if choice.source != "rule":
        slot.backend = f"{cfg.part_proposer}+{choice.source}"
    missing = _missing_required_part(task, parts)
    if missing is not None:
        slot.result = dataclasses.replace(result, task_region=f"none: {missing}")
        slot.fall_back(f"declined: {missing}")
        return _Grounding(parts, region, region, marks, avoid, missing, clear, clear_parts)
    if capacity.declined:
        slot.result = dataclasses.replace(result, task_region="none: no part the task allows can be held")
        slot.fall_back(f"declined: {capacity.reason}")
        return _Grounding(parts, region, region, marks, avoid, capacity.reason, clear, clear_parts)
    if not region.any():
        slot.fall_back("the selected region is empty; region = whole object")
        return dataclasses.replace(whole_object, avoid_mask=avoid, clear_mask=clear, clear_part_mask=clear_parts,
                                   kept_clear_ids=kept_clear)
    slot.fall_back(choice.fallback_reason)
    cleared = _keep_clear(slot, observation, region, parts, choice, kept_clear, found.shape, cfg, scene.table_z_m)
    untouched = tuple(i for i in choice.avoid_ids if parts.labels[parts.index_of(i)] in touch_only)
    if untouched and found.shape == "upright" and found.height_m is not None:
        cleared = _below_untouched_top(slot, observation, cleared, found.height_m, cfg, scene.table_z_m)
    return _Grounding(parts, cleared, region, marks, avoid, clear_mask=clear, clear_part_mask=clear_parts,
                      kept_clear_ids=kept_clear)


def _part_candidates(slot: _Slot, observation: Observation, scene: _SceneObjects, cfg: PipelineConfig
                     ) -> GeometricParts | None:
    from tograsp.backends import backend_instance

    proposer = backend_instance("part_proposer", cfg.part_proposer,
                                cfg.backend_config("part_proposer", cfg.part_proposer))
    try:
        found: GeometricParts = proposer.propose_parts(observation, scene.target_mask, scene.table_z_m)
    except InputError as exc:
        slot.result = PartsResult(task_region="whole object")
        slot.fall_back(f"no part candidates ({exc})")
        return None
    slot.fall_back(getattr(found, "fallback_reason", None))  # e.g. sam-parts kept no mask: the geometric cues'
    return found


def _marks_image(observation: Observation, parts: Candidates, object_mask: NDArray[np.bool_]
                 ) -> NDArray[np.uint8] | None:
    """The numbered part candidates zoomed on the object, on a white background (what the reasoner sees)."""
    if not len(parts):
        return None
    v, u = np.nonzero(parts.masks.any(axis=0))
    if not len(u):
        return draw_marks(observation.rgb, parts)
    crop = overlay_crop_box(np.stack([u, v], axis=1), (observation.width, observation.height))
    return draw_marks_zoomed(whiten_background(observation.rgb, object_mask), parts, crop)


def _recall(slot: _Slot, recaller: Recaller, observation: Observation, scene: _SceneObjects, found: GeometricParts,
            task: TaskSpec | None, instruction: str) -> tuple[RecalledExperience | None, NDArray[np.uint8] | None]:
    """Stage 3: experience retrieval for the target (Hi-RAGrasp 2.6-2.7): the exemplar when the gate let it through,
    and its stored image (S2's exemplar-aligned prompt shows it to a VLM)."""
    target_name = task.target_object if task is not None else ""
    recall = recaller.recall(instruction, target_name, observation.rgb, scene.target_mask, found.shape,
                             found.elongation)
    found_experience = recall.experience
    image, digest = (None, None) if found_experience is None or not recall.activated else \
        _exemplar_image(recaller, found_experience.experience_id)
    summary = None if found_experience is None else RecalledExperience(
        found_experience.experience_id, found_experience.instruction, found_experience.target_object,
        found_experience.part_cue, found_experience.part_role, found_experience.reasoning, found_experience.source,
        digest)
    slot.result = RecallResult(
        level=recall.level, activated=recall.activated, reason=recall.reason,
        text_similarity=_finite(recall.text_similarity), image_similarity=_finite(recall.image_similarity),
        instance_distance=_finite(recall.instance_distance),
        scores=tuple({k: _finite(v) for k, v in row.items()} for row in recall.candidates), experience=summary)
    if not recall.activated:
        slot.fall_back(f"{recall.reason}; the reasoner's own knowledge is used")
        return None, None
    return summary, image


def _exemplar_image(recaller: Recaller, experience_id: str) -> tuple[NDArray[np.uint8] | None, str | None]:
    """The stored crop of an experience as RGB and the SHA-256 of its PNG bytes ((None, None) without one)."""
    from PIL import Image  # imported on recall only (Pillow is a core dependency)

    data = recaller.store.read_crop(experience_id)
    if data is None:
        return None, None
    with Image.open(io.BytesIO(data)) as crop:
        rgb = np.asarray(crop.convert("RGB"), dtype=np.uint8)
    return rgb, hashlib.sha256(data).hexdigest()


def _missing_required_part(task: TaskSpec | None, parts: Candidates) -> str | None:
    """Why the task cannot be done with the object as seen (a part it needs carries no candidate's cue), or None."""
    known = ACTIONS.get(task.action) if task is not None else None
    if task is None or known is None:
        return None
    for part in known.parts_for(task.target_object, "required"):
        if part_cue(task.target_object, part) is not None and not any(
                label_is_part(task.target_object, part, label) for label in parts.labels):
            reread = [f"'{label}' is read as its {named}" for label in parts.labels
                      if (named := label_word_part(task.target_object, label)) is not None]
            return (f"the {task.action} task needs the {task.target_object}'s {part} and no part candidate looks like "
                    f"one (labels: {list(parts.labels)}{'; ' if reread else ''}{'; '.join(reread)}): the object has "
                    "none, or it is hidden from this view")
    return None


def _keep_clear(slot: _Slot, observation: Observation, region: NDArray[np.bool_], parts: Candidates,
                choice: PartSelection, kept_clear: tuple[int, ...], shape: str, cfg: PipelineConfig,
                table_z_m: float) -> NDArray[np.bool_]:
    """The task region kept ``region_clearance_m`` from the parts to keep clear, ``kept_clear`` (the avoided
    parts but the touch-only ones), and a tool's grip band.

    On a short upright object the clearance can leave only a band so low that a side grasp there
    would put the hand's palm (``palm_height_m / 2`` around the grasp centre) into the table, with no
    room for the finger pads above it (``finger_width_m / 2``): then the clearance shrinks to that
    half palm, the hand's own reach around its centre (recorded as a fallback).
    """
    if not kept_clear or cfg.region_clearance_m <= 0:
        return region
    result: PartsResult = slot.result
    avoid = _union(parts, kept_clear)
    cleared = clear_of(observation, region, avoid, cfg.region_clearance_m)
    gripper = gripper_preset(cfg.gripper)
    reach = gripper.palm_height_m / 2
    floor = reach + gripper.finger_width_m / 2 + (cfg.antipodal.table_clearance_m if cfg.proposer == "antipodal"
                                                 else 0.0)

    def top_of(mask: NDArray[np.bool_]) -> float:
        _, heights = _heights_above_table(observation, mask, table_z_m)
        return float(np.percentile(heights, 95)) if len(heights) else 0.0

    clearance = cfg.region_clearance_m
    top = top_of(cleared)
    if shape == "upright" and reach < clearance and top < floor <= top_of(region):
        nearer = clear_of(observation, region, avoid, reach)
        if nearer.sum() >= cfg.parts.min_part_points and top_of(nearer) > top:
            slot.fall_back(f"the region {clearance * 100:.0f} cm from the parts to keep free ends {top * 100:.1f} cm "
                           f"above the table, too low for the palm ({reach * 100:.0f} cm around a side grasp's "
                           f"centre); kept {reach * 100:.0f} cm from them instead")
            cleared, clearance = nearer, reach
    result = dataclasses.replace(result, region_pixels_clear=int(cleared.sum()))
    if shape == "elongated" and cfg.tool_grip_band_m is not None:
        band = clear_of(observation, region, avoid, cfg.region_clearance_m,
                        cfg.region_clearance_m + cfg.tool_grip_band_m)
        result = dataclasses.replace(result, region_pixels_band=int(band.sum()))
        if band.sum() >= cfg.parts.min_part_points:
            cleared = band
    if cleared.sum() >= cfg.parts.min_part_points:
        slot.result = dataclasses.replace(result, task_region=result.task_region + (
            f", farther than {clearance * 100:.0f} cm from {list(kept_clear)}"))
        return cleared
    # a short grip (a comb's, a small knife's): the points farthest from the parts to keep free, in 1 cm steps
    # down to where a finger centred there keeps the hand's own clearance from them (the filter's), before the
    # whole grasp part
    least = max(cfg.region.avoid_part_clearance_m, cfg.region.avoid_clearance_m) + gripper.finger_width_m / 2
    steps = np.arange(clearance - 0.01, least + 1e-9, -0.01)
    for nearer_clearance in [*map(float, steps), least] if least < clearance else []:
        nearer = clear_of(observation, region, avoid, nearer_clearance)
        if nearer.sum() >= cfg.parts.min_part_points:
            slot.result = dataclasses.replace(result, region_pixels_clear=int(nearer.sum()), task_region=(
                result.task_region + f", farther than {nearer_clearance * 100:.1f} cm from {list(kept_clear)}"))
            slot.fall_back(f"no region point is {clearance * 100:.0f} cm from the parts to keep free; kept the "
                           f"points {nearer_clearance * 100:.1f} cm from them (the hand needs {least * 100:.1f} cm)")
            return nearer
    slot.result = result
    slot.fall_back(f"no region point is {min(least, clearance) * 100:.1f} cm from the parts to keep free; "
                   "the whole grasp part is kept")
    return region


def _heights_above_table(observation: Observation, mask: NDArray[np.bool_], table_z_m: float
                         ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """(row, column) of the mask's pixels with valid depth, and their heights above the table in metres."""
    pixels, points = observation.points_cam(mask)
    return pixels, transform_points(observation.T_base_from_cam, points)[:, 2] - table_z_m


def _below_untouched_top(slot: _Slot, observation: Observation, region: NDArray[np.bool_], object_height_m: float,
                         cfg: PipelineConfig, table_z_m: float) -> NDArray[np.bool_]:
    """The task region below the band a hand keeps off when the top is only kept untouched (hanging's rim).

    The critic takes a side grasp under such a top only with its centre at least
    ``RuleCriticConfig.touch_only_clearance_m`` below it (half the pad and the lip band). Region
    points higher up seed grasps it would reject, and the proposer's duplicate removal (3 cm)
    keeps those in place of their lower neighbours; so they are left out of the region. When
    too few points are left the region is kept whole (recorded).
    """
    clearance = cfg.rule_critic.touch_only_clearance_m
    if clearance <= 0 or not region.any():
        return region
    pixels, heights = _heights_above_table(observation, region, table_z_m)
    low = heights <= object_height_m - clearance
    if low.sum() < cfg.parts.min_part_points:
        slot.fall_back(f"no region point lies {clearance * 100:.0f} cm below the top, which is only to be kept "
                       "untouched; the region is kept whole")
        return region
    below = np.zeros_like(region)
    below[pixels[low, 0], pixels[low, 1]] = True
    result: PartsResult = slot.result
    slot.result = dataclasses.replace(result, task_region=result.task_region + (
        f", at least {clearance * 100:.0f} cm below the top"))
    return below


def _propose(slot: _Slot, observation: Observation, scene: _SceneObjects, grounding: _Grounding,
             cfg: PipelineConfig) -> GraspSet:
    """Stage 5: grasps in the camera frame, seeded in the task region."""
    from tograsp.backends import backend_instance

    proposer = backend_instance("grasp_proposer", cfg.proposer, cfg.backend_config("grasp_proposer", cfg.proposer))
    region = grounding.region_mask
    seeds = region if region.any() else (scene.object_mask if scene.object_mask.any() else None)
    notes: list[str] = []
    rejected: dict[str, int] = {}
    if hasattr(proposer, "propose_with_stats"):  # the antipodal proposer says when it trimmed its work (it is
        # called instead of propose(): a subclass that overrides propose() alone must override this too)
        proposal = proposer.propose_with_stats(observation, seeds)
        grasps: GraspSet = proposal.grasps
        notes = [str(proposal.stats[key]) for key in ("downsampled", "trimmed") if proposal.stats.get(key)]
        rejected = {str(k): int(v) for k, v in dict(proposal.stats.get("rejected", {})).items() if v}
    else:
        grasps = proposer.propose(observation, seeds)
    slot.result = ProposeResult(len(grasps), "task region" if cfg.semantic_isolation and cfg.part_isolation
                                else "whole object",
                                float(grasps.scores.max()) if len(grasps) else None, tuple(notes), rejected)
    if notes:
        slot.fall_back("; ".join(notes))
    return grasps


def _filter(slot: _Slot, observation: Observation, grasps_cam: GraspSet, scene: _SceneObjects,
            grounding: _Grounding, cfg: PipelineConfig) -> GraspSet:
    """Stage 6: task-region filter, camera -> base, reachability gate; best scores first.

    When the parts stage found no part the task allows that the gripper can hold, no grasp is kept
    (recorded with that reason). A region policy never widens onto the parts to keep free.
    """
    if grounding.declined is not None:
        slot.result = FilterResult(f"no grasp kept: {grounding.declined}", 0, 0, (), "declined")
        slot.fall_back(f"declined: {grounding.declined}")
        return GraspSet.empty(observation.base_frame)
    policy, excluded = None, 0
    if grounding.region_mask.any():
        region = filter_by_region(grasps_cam, observation, grounding.region_mask, scene.object_mask, cfg.region,
                                  avoid_mask=grounding.avoid_mask)
        grasps_cam, region_note = region.grasps, region.note
        policy, excluded = region.policy_applied, region.excluded_by_avoid
        if region.policy_applied:
            slot.fall_back(region.note)
    else:
        region_note = "no task region; region filter skipped"
    too_close = 0
    for avoid, least, what in ((grounding.clear_mask, cfg.region.avoid_clearance_m, "a part to keep free"),
                               (grounding.clear_part_mask, cfg.region.avoid_part_clearance_m,
                                "a handle, spout or tool part to keep free")):
        if least <= 0 or avoid is None or not avoid.any() or not len(grasps_cam):
            continue
        clear = hand_clearance(grasps_cam, observation, avoid, gripper_preset(cfg.gripper)) >= least
        dropped = int((~clear).sum())
        grasps_cam = grasps_cam.subset(np.flatnonzero(clear))
        too_close += dropped
        if dropped:
            region_note += f"; {dropped} dropped: the hand comes within {least * 100:g} cm of {what}"
    grasps_base = grasps_cam.transformed(observation.T_base_from_cam, observation.base_frame)
    reachable, gate = apply_gate(grasps_base, _gate_config(cfg))
    rejected = [r for r in gate.reasons if r is not None]
    slot.result = FilterResult(region_note, len(grasps_base), len(reachable), tuple(rejected[:20]), policy, excluded,
                               too_close)
    return reachable.sorted_by_score()


def _arm_feasible(slot: _Slot, reachable: GraspSet, gripper: GripperGeometry, cfg: PipelineConfig) -> GraspSet:
    """Stage 6b: the shortlist an arm can reach by IK (grasp and pre-grasp)."""
    shortlist = reachable.subset(np.arange(min(len(reachable), 3 * cfg.max_candidates)))
    if not len(shortlist) or cfg.arm is None:
        slot.result = ArmFeasibilityResult()
        return shortlist
    feasibility = check_arm_feasibility(shortlist, arm_preset(cfg.arm), gripper.tcp_from_base_m, cfg.arm_feasibility)
    slot.result = ArmFeasibilityResult(len(shortlist), int(feasibility.feasible.sum()), tuple(
        {"feasible": bool(ok), "reason": reason,
         "grasp_residual_mm": float(gp * 1000), "grasp_residual_deg": float(np.degrees(go)),
         "pregrasp_residual_mm": float(pp * 1000), "pregrasp_residual_deg": float(np.degrees(po))}
        for ok, reason, gp, go, pp, po in zip(
            feasibility.feasible, feasibility.reasons, feasibility.grasp_position_residual_m,
            feasibility.grasp_orientation_residual_rad, feasibility.pregrasp_position_residual_m,
            feasibility.pregrasp_orientation_residual_rad, strict=True)))
    return shortlist.subset(np.flatnonzero(feasibility.feasible))


def _with_covers(descriptors: tuple[Descriptor, ...], candidates: GraspSet, observation: Observation,
                 grounding: _Grounding, gripper: GripperGeometry) -> tuple[Descriptor, ...]:
    """The descriptors with the labels of the parts kept clear that each hand lies above (base-frame grasps)."""
    parts = grounding.parts
    if parts is None or not grounding.kept_clear_ids:
        return descriptors
    up = np.array([0.0, 0.0, 1.0])
    covered: list[list[str]] = [[] for _ in descriptors]
    for part_id in grounding.kept_clear_ids:
        label = parts.labels[parts.index_of(part_id)]
        _, points = observation.points_cam(parts.mask_of(part_id))
        if not len(points):
            continue
        above = hand_above(candidates, transform_points(observation.T_base_from_cam, points), gripper, up)
        for i in np.flatnonzero(above):
            if label not in covered[i]:
                covered[i].append(label)
    return tuple(dataclasses.replace(d, covers=tuple(c)) if c else d for d, c in zip(descriptors, covered, strict=True))


@dataclass(frozen=True, eq=False)
class _Described:
    descriptors: tuple[Descriptor, ...]
    table: list[dict[str, Any]]
    critic_image: NDArray[np.uint8]
    crop: tuple[int, int, int, int] | None


def _describe(slot: _Slot, observation: Observation, candidates: GraspSet, scene: _SceneObjects,
              grounding: _Grounding, gripper: GripperGeometry, cfg: PipelineConfig, task: TaskSpec | None = None
              ) -> _Described:
    """Stage 7: descriptors (with the hold model's verdicts) and the numbered overlay the critic reads."""
    descriptors = describe_grasps(candidates, observation, scene.table_z_m, scene.top_z_m, grounding.parts,
                                  cfg.descriptors)
    mass: MassEstimate | None = None
    hold_rows: tuple[dict[str, Any], ...] = ()
    if cfg.hold_model and descriptors:
        parts = grounding.parts
        name = task.target_object if task is not None else ""
        known = OBJECTS.get(name)
        upright = known is None or known.shape == "upright"
        default = HOLLOW_DENSITY_KG_M3 if known is not None and upright else SOLID_DENSITY_KG_M3
        model = target_hold_model(observation, scene.target_mask, parts, _part_densities(task, parts), default,
                                  MASS_KG.get(name), upright, scene.table_z_m, candidates, gripper, cfg.hold)
        if model is not None:
            mass, holds = model
            hold_rows = tuple({"id": d.id, **h.as_dict()} for d, h in zip(descriptors, holds, strict=True))
            descriptors = tuple(dataclasses.replace(d, predicted_hold=h.holds, hold_margin=h.reported_margin,
                                                    hold_limiting=h.limiting, com_offset_m=h.com_offset_m,
                                                    contact_tilt_deg=h.contact_tilt_deg,
                                                    contact_yaw_deg=h.contact_yaw_deg)
                                for d, h in zip(descriptors, holds, strict=True))
    clear = grounding.clear_mask
    if clear is not None and clear.any() and descriptors:
        T_cam_from_base = invert_transform(observation.T_base_from_cam)
        clearance = hand_clearance(candidates.transformed(T_cam_from_base, observation.camera_frame), observation,
                                   clear, gripper)
        descriptors = tuple(dataclasses.replace(d, keep_free_clearance_m=float(c)) if np.isfinite(c) else d
                            for d, c in zip(descriptors, clearance, strict=True))
        descriptors = _with_covers(descriptors, candidates, observation, grounding, gripper)
    crop = None
    if cfg.overlay_zoom and descriptors:
        v, u = np.nonzero(scene.object_mask)
        anchors = np.vstack([np.array([d.pixel_uv for d in descriptors]), np.stack([u, v], axis=1)])
        crop = overlay_crop_box(anchors, (observation.width, observation.height))
    table = descriptor_table(descriptors)
    image = draw_candidate_overlay(observation, candidates, descriptors, gripper, None, crop=crop)
    slot.result = DescribeResult(scene.table_z_m, scene.top_z_m, tuple(table),
                                 None if crop is None else tuple(int(c) for c in crop),
                                 None if mass is None else {"mass_kg": round(mass.mass_kg, 4),
                                                            "com_m": [round(c, 4) for c in mass.com_m],
                                                            "volume_m3": round(mass.volume_m3, 7), "how": mass.how},
                                 hold_rows)
    return _Described(descriptors, table, image, crop)


def _part_densities(task: TaskSpec | None, parts: Candidates | None) -> dict[int, tuple[str, float]]:
    """Part index -> (the task's name for it, its density) for the parts the knowledge gives a density
    (:data:`~tograsp.reasoning.knowledge.PART_DENSITIES`: a hammer's steel head)."""
    if task is None or parts is None:
        return {}
    roles = part_roles_by_label(task, parts.labels)  # keyed by label: two parts may share one
    densities = {}
    for k, label in enumerate(parts.labels):
        part = roles[label].partition(":")[2]  # "grasp:handle" -> "handle"; "other" -> ""
        if (task.target_object, part) in PART_DENSITIES:
            densities[k] = (part, PART_DENSITIES[task.target_object, part])
    return densities


def _why_no_candidate(scene: _SceneObjects, grounding: _Grounding, proposed: GraspSet, reachable: GraspSet,
                      filtered: FilterResult | None = None, passed_gate: int | None = None,
                      proposal: ProposeResult | None = None) -> str:
    """Which stage left no candidate, in words (empty when candidates remain).

    When every proposal was dropped after the proposer, the words count them by the check that
    dropped them (from the filter stage's result ``filtered``; ``passed_gate`` is how many passed
    the reachability gate, before the arm's check); when the proposer found none, the checks that dropped
    the most of its poses (from the propose stage's result ``proposal``, where the proposer counts them).
    """
    if len(reachable):
        return ""
    if not scene.object_mask.any():
        return "no object was isolated on the table"
    if grounding.declined is not None:
        return f"the parts stage declined: {grounding.declined}"
    if not len(proposed):
        if proposal is not None and proposal.rejected:  # the proposer's own count of what it dropped, most first
            top = sorted(proposal.rejected.items(), key=lambda kv: (-kv[1], kv[0]))[:3]
            return ("the proposer found no grasp in the task region; of the poses it tried, the most were dropped "
                    "as " + ", ".join(f"{k.replace('_', ' ')} ({v})" for k, v in top))
        return "the proposer found no grasp in the task region"
    if filtered is None:
        return (f"none of the {len(proposed)} proposed grasps passed the region filter, the hand's clearance from "
                "the parts to keep free and the reachability gate (see the filter stage)")
    counts = ((len(proposed) - filtered.in_region - filtered.avoid_too_close, "outside the task region"),
              (filtered.avoid_too_close, "with the hand too near a part to keep free"),
              (filtered.in_region - filtered.reachable, "rejected by the reachability gate"),
              (passed_gate or 0, "kinematically infeasible for the arm"))  # all that passed the gate, when none is left
    said = [f"{n} {what}" for n, what in counts if n > 0]  # they add up to the proposals
    return f"none of the {len(proposed)} proposed grasps is left: {', '.join(said)} (see the filter stage)"


def _criticise(slot: _Slot, task: TaskSpec | None, instruction: str, described: _Described, scene: _SceneObjects,
               critic: Critic | None, why_empty: str = "") -> Decision:
    """Stage 8: group A's best score (critic off), or the critic's ranking."""
    descriptors = described.descriptors
    if critic is None:
        ranked_ids = tuple(d.id for d in sorted(descriptors, key=lambda d: (-d.score, d.id)))
        decision = Decision(ranked_ids, ranked_ids[0] if ranked_ids else None,
                            functional_constraint="none (critic off)",
                            kinematic_analysis="candidates ranked by proposal score",
                            reasoning="the critic is disabled; the best reachable proposal score is taken",
                            source="geometric:best-score")
        slot.result = CriticResult(decision)
    elif not descriptors:
        decision = Decision((), None, source=critic.name)
        slot.result = CriticResult(None, note="no candidate to judge")
    else:
        step = critic.rank(task, instruction, descriptors, described.table, described.critic_image,
                           scene.top_z_m - scene.table_z_m)
        decision = step.decision
        slot.model_step(step.prompts, step.raw_replies, decision.fallback_reason)
        slot.result = CriticResult(decision, step.audit, step.problems)
    if not decision.ranked_ids and slot.fallback_reason is None:
        slot.fall_back(decision.fallback_reason or (f"no reachable candidate ({why_empty}); nothing to execute"
                                                    if why_empty else "no reachable candidate; nothing to execute"))
    decision.check_ids({d.id for d in descriptors})  # the critic may only pick IDs the geometry produced
    return decision


def _final_grasps(decision: Decision, candidates: GraspSet, descriptors: tuple[Descriptor, ...],
                  observation: Observation, cfg: PipelineConfig) -> tuple[FinalGrasp, ...]:
    """Stage 9: the ranked grasps with pre-grasps, through the last workspace check."""
    by_id = {d.id: i for i, d in enumerate(descriptors)}
    ranked_poses = candidates.subset([by_id[i] for i in decision.ranked_ids])
    check_reachable(ranked_poses, _gate_config(cfg))  # the last gate: nothing outside ever leaves
    pre = ranked_poses.pregrasp_poses(cfg.pregrasp_offset_m)
    return tuple(FinalGrasp(cid, ranked_poses.poses[k], pre[k], float(ranked_poses.widths_m[k]),
                            observation.base_frame) for k, cid in enumerate(decision.ranked_ids))


# ----------------------------------------------------------------------------------------------------------------
# execution


def execute_selection(selection: Selection, robot: GraspRobot, max_attempts: int = 3
                      ) -> tuple[ExecutionReport | None, DecisionRecord]:
    """Execute the ranked grasps with ranked retry and record it as the ``execute`` stage.

    Parameters
    ----------
    selection : Selection
    robot : GraspRobot
        Anything that follows :class:`tograsp.core.robot.GraspRobot` (the simulator's, or yours).
    max_attempts : int
        Ranked-retry budget.

    Returns
    -------
    (ExecutionReport or None, DecisionRecord)
        The report (None when nothing was ranked) and the selection's record with the
        ``execute`` stage and the outcome added.

    Raises
    ------
    ToGraspError
        When execution raises; its ``record`` holds every stage and the error (stage ``"execute"``).
    """
    from tograsp.execution.routine import execute_ranked

    started = time.perf_counter()
    base = selection.record
    if not selection.ranked:
        outcome = ExecuteResult(False, (), "no reachable candidate")
        stage = StageRecord("execute", getattr(robot, "name", type(robot).__name__), 0.0,
                            stage_result_to_json(outcome))
        return None, base.with_stage(stage, outcome=stage.output)
    backend = str(getattr(robot, "name", type(robot).__name__))
    try:
        report = execute_ranked(robot, selection.ranked, max_attempts)
    except Exception as exc:
        stage = StageRecord("execute", backend, time.perf_counter() - started, {}, error=error_entry(exc))
        error = exc if isinstance(exc, ToGraspError) else StageError(
            f"stage 'execute' raised {type(exc).__name__}: {exc}", "execute")
        error.record = base.with_stage(stage, error=error_entry(exc, "execute"))
        if error is exc:
            raise
        raise error from exc
    summary = report.to_json()
    result = ExecuteResult(bool(summary.get("success", False)), tuple(summary.get("attempts", ())),
                           "" if summary.get("success") else "no attempt lifted and held the object")
    stage = StageRecord("execute", backend, time.perf_counter() - started, stage_result_to_json(result))
    return report, base.with_stage(stage, outcome=summary)


# ----------------------------------------------------------------------------------------------------------------
# small helpers


def _union(candidates: Candidates, ids: tuple[int, ...]) -> NDArray[np.bool_]:
    """The union of the masks of candidates ``ids``."""
    union: NDArray[np.bool_] = np.any(candidates.masks[[candidates.index_of(i) for i in ids]], axis=0)
    return union


def _gate_config(cfg: PipelineConfig) -> ReachabilityConfig:
    """The gate, checking the pre-grasps at the retreat the pipeline emits them with."""
    return dataclasses.replace(cfg.reachability, pregrasp_offset_m=cfg.pregrasp_offset_m)


def _finite(value: Any) -> Any:
    """None for an infinite float (JSON has no infinity), the value otherwise."""
    return None if isinstance(value, float) and not np.isfinite(value) else value


def _table_z(observation: Observation, segmentation: TabletopSegmentation) -> float:
    """Height of the table plane in the base frame (0 without a plane), from the depth only."""
    if segmentation.table is None:
        return 0.0
    # the point of the table plane closest to the camera origin, in the base frame
    on_plane = -segmentation.table.offset * segmentation.table.normal
    return float(transform_points(observation.T_base_from_cam, on_plane[None])[0, 2])


def _object_top_z(observation: Observation, object_mask: NDArray[np.bool_], table_z: float) -> float:
    """The object's top (99th percentile of its points' heights) in the base frame."""
    if object_mask.any():
        _, points = observation.points_cam(object_mask)
        top_z = float(np.percentile(transform_points(observation.T_base_from_cam, points)[:, 2], 99))
    else:
        top_z = table_z + 0.1
    return max(top_z, table_z + 0.01)


def _with_fragments(observation: Observation, objects: Candidates, target_id: int, gap_m: float
                    ) -> tuple[NDArray[np.bool_], list[int]]:
    """The target's mask with the small candidates within ``gap_m`` of it (pieces of it split by hidden parts).

    A candidate is a fragment when it has under a third of the target's pixels and its
    nearest point is within ``gap_m`` of the target's points.
    """
    from scipy.spatial import cKDTree

    target = objects.mask_of(target_id).copy()
    _, target_points = observation.points_cam(target)
    if len(target_points) == 0 or gap_m <= 0:
        return target, []
    tree = cKDTree(target_points)
    merged = []
    for cid, mask in zip(objects.ids, objects.masks, strict=True):
        if int(cid) == target_id or mask.sum() >= objects.mask_of(target_id).sum() / 3:
            continue
        _, points = observation.points_cam(mask)
        if len(points) and float(tree.query(points)[0].min()) <= gap_m:
            target |= mask
            merged.append(int(cid))
    return target, merged
