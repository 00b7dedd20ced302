"""The reasoner and critic backends: what the pipeline asks, as two Protocols, and the built-in answers.

A **reasoner** parses the instruction (Hi-RAGrasp 2.1), chooses the target among numbered
object candidates, and chooses the task region among numbered part candidates
(Set-of-Marks, S2 2.2). A **critic** ranks the numbered grasp candidates (S1 III-D/E).
The pipeline builds both from the registry (kinds ``"reasoner"`` and ``"critic"``) by the
names in its config, calling the factory as ``factory(settings, client)``: ``settings``
is the backend's own config (or None) and ``client`` the
:class:`~tograsp.reasoning.vlm_client.ChatClient` the caller passed (or None; a backend
that needs one raises :class:`~tograsp.core.errors.ConfigError` without it).

Built-ins:

* ``rule`` reasoner: the offline rule parser, coarse shape-and-size object choice and
  cue-label part choice (exemplar-aligned when a correction was recalled);
* ``vlm`` reasoner: an OpenAI-compatible VLM for all three, with strict JSON replies and
  a recorded fallback to the rules;
* ``rule`` critic: safety > task validity > geometry over the descriptors;
* ``vlm`` critic: the VLM ranks the candidates from the overlay and the descriptor table,
  with the deterministic best-score fallback.

Every answer comes back as a :class:`ReasonerStep` (or :class:`CriticStep`) that carries
the prompts, raw replies, problems and fallback reason for the record. Whatever a backend
answers, the pipeline keeps only IDs that the geometry produced.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.records import Candidates, Decision, Descriptor, PartSelection, TaskSpec
from tograsp.core.stage_results import RecalledExperience
from tograsp.reasoning.critic import vlm_critic
from tograsp.reasoning.objects import ObjectChoice, ObjectSize, select_object
from tograsp.reasoning.parse import parse_instruction
from tograsp.reasoning.rule_critic import RuleCriticConfig, rule_critic
from tograsp.reasoning.select import select_task_region, select_with_exemplar
from tograsp.reasoning.vlm_client import ChatClient
from tograsp.reasoning.vlm_reasoner import VLMStep, vlm_parse, vlm_select_object, vlm_select_parts

__all__ = ["ReasonerStep", "CriticStep", "Reasoner", "Critic", "RuleReasoner", "VLMReasoner", "RuleCritic",
           "VLMCritic"]


@dataclass(frozen=True)
class ReasonerStep:
    """One answer of a reasoner, with what the record keeps about it.

    Attributes
    ----------
    result : TaskSpec, ObjectChoice or PartSelection
        The answer (``parse``, ``choose_object``, ``choose_parts``).
    problems : tuple of str
        What was wrong with a model's reply.
    prompts, raw_replies : tuple of str
        What was sent and received (empty for the rules).
    fallback_reason : str or None
        Set when another answer (the rules') replaced the backend's own.
    """

    result: Any
    problems: tuple[str, ...] = ()
    prompts: tuple[str, ...] = ()
    raw_replies: tuple[str, ...] = ()
    fallback_reason: str | None = None

    @classmethod
    def from_vlm(cls, step: VLMStep, result: Any = None) -> ReasonerStep:
        """The record of a VLM step (``result`` replaces its answer when given)."""
        return cls(step.result if result is None else result, tuple(step.problems), tuple(step.prompts),
                   tuple(step.raw_replies), step.fallback_reason)


@dataclass(frozen=True)
class CriticStep:
    """The critic's ranking, with what the record keeps about it.

    Attributes
    ----------
    decision : Decision
    audit : tuple of dict
        Per-candidate verdicts (the rule critic's), JSON-ready.
    problems, prompts, raw_replies : tuple of str
    """

    decision: Decision
    audit: tuple[dict[str, Any], ...] = ()
    problems: tuple[str, ...] = ()
    prompts: tuple[str, ...] = ()
    raw_replies: tuple[str, ...] = ()


@runtime_checkable
class Reasoner(Protocol):
    """What the pipeline asks a reasoner (see the module docstring)."""

    name: str

    def parse(self, instruction: str, objects_on_table: Sequence[str] | None = None) -> ReasonerStep:
        """The TaskSpec of ``instruction`` (raise InputError when it cannot be understood).

        ``objects_on_table`` (names, or ``"unknown"`` per unrecognised object) is given on
        a second reading when the first named no object the reasoner knows.
        """
        ...

    def choose_object(self, task: TaskSpec | None, instruction: str, objects: Candidates,
                      marks_image: NDArray[np.uint8], sizes: Sequence[ObjectSize]) -> ReasonerStep:
        """An :class:`ObjectChoice` among ``objects`` (``target_id`` None: declined, with the reason)."""
        ...

    def choose_parts(self, task: TaskSpec | None, instruction: str, parts: Candidates,
                     marks_image: NDArray[np.uint8] | None, exemplar: RecalledExperience | None,
                     exemplar_image: NDArray[np.uint8] | None = None) -> ReasonerStep:
        """A :class:`PartSelection` among ``parts`` (aligned with ``exemplar`` when one was recalled).

        ``exemplar_image`` is the recalled experience's stored image (the object, the corrected part
        tinted), when the store has one; the pipeline passes it only then, so a reasoner without the
        keyword still runs without it.
        """
        ...


@runtime_checkable
class Critic(Protocol):
    """What the pipeline asks a critic (see the module docstring).

    ``needs_task`` says whether the critic cannot rank without a parsed task (the
    pipeline then refuses an instruction it cannot parse).
    """

    name: str
    needs_task: bool

    def rank(self, task: TaskSpec | None, instruction: str, descriptors: Sequence[Descriptor],
             table: Sequence[dict[str, Any]], overlay: NDArray[np.uint8], object_height_m: float) -> CriticStep:
        """Rank ``descriptors`` (IDs as drawn on ``overlay``), most preferred first."""
        ...


def _settings(value: Any, expected: type, backend: str) -> Any:
    if value is None:
        return expected()
    if not isinstance(value, expected):
        raise ConfigError(describe(f"settings of the {backend}", f"a {expected.__name__}", type(value).__name__))
    return value


def _need_client(client: ChatClient | None, backend: str) -> ChatClient:
    if client is None:
        raise ConfigError(describe("client", f"a ChatClient for the {backend}", None,
                                   "Pass client=OpenAICompatibleClient(VLMConfig.from_env()), or use the rule "
                                   "backends (reasoner_backend / critic_backend = 'rule')."))
    return client


class RuleReasoner:
    """The offline rule reasoner: its own task knowledge, coarse object sizes and part cue labels.

    Parameters
    ----------
    settings : None
        The rule reasoner has no settings of its own.
    client : ChatClient, optional
        Unused.
    """

    name = "rule"

    def __init__(self, settings: Any = None, client: ChatClient | None = None) -> None:
        if settings is not None:
            raise ConfigError(describe("settings of the rule reasoner", "none", type(settings).__name__))

    def parse(self, instruction: str, objects_on_table: Sequence[str] | None = None) -> ReasonerStep:
        return ReasonerStep(parse_instruction(instruction, objects_on_table=objects_on_table))

    def choose_object(self, task: TaskSpec | None, instruction: str, objects: Candidates,
                      marks_image: NDArray[np.uint8], sizes: Sequence[ObjectSize]) -> ReasonerStep:
        if task is None:
            return ReasonerStep(ObjectChoice(None, {}, "no parsed task names the object to look for"))
        return ReasonerStep(select_object(task, sizes))

    def choose_parts(self, task: TaskSpec | None, instruction: str, parts: Candidates,
                     marks_image: NDArray[np.uint8] | None, exemplar: RecalledExperience | None,
                     exemplar_image: NDArray[np.uint8] | None = None) -> ReasonerStep:
        if exemplar is not None:
            return ReasonerStep(select_with_exemplar(task, parts, exemplar.part_cue, exemplar.part_role,
                                                     f"experience:{exemplar.experience_id[:8]}", exemplar.reasoning))
        if task is None:
            raise InputError(describe("task", "a parsed task or a recalled experience to choose parts by", None))
        return ReasonerStep(select_task_region(task, parts))


class VLMReasoner:
    """An OpenAI-compatible VLM as the reasoner; the rules answer when a reply is unusable (recorded).

    Parameters
    ----------
    settings : None
        No settings of its own (the endpoint is the client's).
    client : ChatClient
        Required.

    Raises
    ------
    ConfigError
        Without a client.
    """

    def __init__(self, settings: Any = None, client: ChatClient | None = None) -> None:
        if settings is not None:
            raise ConfigError(describe("settings of the VLM reasoner", "none", type(settings).__name__))
        self.client = _need_client(client, "VLM reasoner")
        self.name = self.client.name

    def parse(self, instruction: str, objects_on_table: Sequence[str] | None = None) -> ReasonerStep:
        return ReasonerStep.from_vlm(vlm_parse(self.client, instruction))

    def choose_object(self, task: TaskSpec | None, instruction: str, objects: Candidates,
                      marks_image: NDArray[np.uint8], sizes: Sequence[ObjectSize]) -> ReasonerStep:
        step = vlm_select_object(self.client, task, instruction, objects, marks_image)
        target = int(step.result)
        reasoning = (f"candidate {target}: the largest object, as the reply was unusable" if step.fallback_reason
                     else f"candidate {target}, chosen by {self.client.name} among the numbered objects")
        return ReasonerStep.from_vlm(step, ObjectChoice(target, {}, reasoning))

    def choose_parts(self, task: TaskSpec | None, instruction: str, parts: Candidates,
                     marks_image: NDArray[np.uint8] | None, exemplar: RecalledExperience | None,
                     exemplar_image: NDArray[np.uint8] | None = None) -> ReasonerStep:
        if marks_image is None:
            raise InputError(describe("marks_image", "the numbered part candidates image", None))
        example = None if exemplar is None else (f"for {exemplar.instruction!r} the right part to "
                                                 f"{exemplar.part_role} was the {exemplar.part_cue!r}"
                                                 f" ({exemplar.reasoning})")
        step = vlm_select_parts(self.client, task, instruction, parts, marks_image, example, exemplar_image)
        choice: PartSelection = step.result
        if step.fallback_reason:
            choice = dataclasses.replace(choice, fallback_reason=step.fallback_reason)
        return ReasonerStep.from_vlm(step, choice)


class RuleCritic:
    """The offline rule critic (:func:`tograsp.reasoning.rule_critic.rule_critic`).

    Parameters
    ----------
    settings : RuleCriticConfig, optional
    client : ChatClient, optional
        Unused.
    """

    name = "rule"
    needs_task = True

    def __init__(self, settings: RuleCriticConfig | None = None, client: ChatClient | None = None) -> None:
        self.config: RuleCriticConfig = _settings(settings, RuleCriticConfig, "rule critic")

    def rank(self, task: TaskSpec | None, instruction: str, descriptors: Sequence[Descriptor],
             table: Sequence[dict[str, Any]], overlay: NDArray[np.uint8], object_height_m: float) -> CriticStep:
        if task is None:
            raise InputError(describe("task", "a parsed task for the rule critic", None,
                                      "Name the object in the instruction, or use the VLM critic."))
        judged = rule_critic(task, descriptors, self.config, object_height_m)
        return CriticStep(judged.decision, tuple(dataclasses.asdict(a) for a in judged.audits))


class VLMCritic:
    """An OpenAI-compatible VLM as the critic, with the deterministic best-score fallback.

    Parameters
    ----------
    settings : None
    client : ChatClient
        Required.
    """

    needs_task = False

    def __init__(self, settings: Any = None, client: ChatClient | None = None) -> None:
        if settings is not None:
            raise ConfigError(describe("settings of the VLM critic", "none", type(settings).__name__))
        self.client = _need_client(client, "VLM critic")
        self.name = self.client.name

    def rank(self, task: TaskSpec | None, instruction: str, descriptors: Sequence[Descriptor],
             table: Sequence[dict[str, Any]], overlay: NDArray[np.uint8], object_height_m: float) -> CriticStep:
        answer = vlm_critic(self.client, instruction, task, descriptors, table, overlay)
        return CriticStep(answer.decision, (), tuple(answer.problems), tuple(answer.prompts),
                          tuple(answer.raw_replies))
