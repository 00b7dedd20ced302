"""The fuzz suite: malformed scenes, instructions, configs and VLM replies end in a clean error or a safe run.

Over a hundred cases run in a worker process (hypothesis draws the case seeds, derandomized
so that CI runs the same cases every time; ``tograsp bench fuzz --seed S`` explores others,
and a failing seed replays with ``tograsp bench fuzz --replay KIND:SEED``), and the classifier
itself is checked with fake entry points that raise, hang, crash or emit a grasp outside the
workspace, so the suite can fail.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tograsp.bench.fuzz import (
    KINDS,
    OUTCOMES,
    Emitted,
    FuzzCase,
    FuzzConfig,
    FuzzRunner,
    base_observation,
    case_seed,
    emitted_violations,
    execute_case,
    generate_case,
    malformed_reply,
    parse_kinds,
    parse_replay,
    run_fuzz,
)
from tograsp.core.errors import ConfigError, InputError, StageError, ToGraspError
from tograsp.grasping.reachability import ReachabilityConfig

SEEDS = st.integers(min_value=0, max_value=2**32 - 1)
CLI = "tograsp.cli:main"


@pytest.fixture(scope="module")
def runner():
    """One worker for the module's cases (30 s each at most; a tenth through `tograsp select`)."""
    with FuzzRunner(FuzzConfig(time_limit_s=30.0, cli_entry=CLI, cli_share=0.1)) as fuzz_runner:
        yield fuzz_runner


def _safe(row: dict) -> None:
    assert row["outcome"] in ("clean_error", "ran"), (
        f"{row['outcome']} in {row['kind']} seed {row['seed']} ({row['variant']}, via {row['via']}): "
        f"{row['error_type']}: {row['message']}\n{row.get('traceback') or ''}"
        f"replay: tograsp bench fuzz --replay {row['kind']}:{row['seed']}")


# ------------------------------------------------------------------------------------------ the suite (100 cases)


@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=SEEDS)
def test_malformed_input_ends_in_a_clean_error_or_a_run_inside_the_workspace(runner, kind, seed):
    _safe(runner.run(kind, seed))


@pytest.mark.parametrize("kind", ["scene", "instruction", "config"])
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_the_command_line_prints_one_line_for_malformed_input(tmp_path, kind, seed):
    case = generate_case(kind, seed, FuzzConfig(cli_entry=CLI, cli_share=1.0))
    assert case.via == "cli"
    row = execute_case(case, tmp_path)
    assert row["outcome"] in ("clean_error", "ran"), row


@settings(max_examples=25, deadline=None, derandomize=True)
@given(text=st.text(max_size=300))
def test_any_text_as_the_instruction_is_a_clean_error_or_a_safe_run(text):
    from tograsp.pipeline import group_config, select_grasp

    observation = _OBSERVATION
    config = group_config("D")
    try:
        selection = select_grasp(observation, text, config)
    except StageError:
        raise
    except ToGraspError as exc:
        assert str(exc).strip()
        return
    from tograsp.bench.fuzz import _from_selection

    assert emitted_violations(_from_selection(selection, config)) == []


_OBSERVATION = base_observation(np.random.default_rng(7))


@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=SEEDS, model=st.sampled_from(["critic", "choice"]))
def test_malformed_replies_served_over_http_fall_back_to_candidate_ids(openai_server, seed, model):
    from tograsp.core.records import Descriptor
    from tograsp.reasoning.critic import vlm_critic
    from tograsp.reasoning.vlm_client import OpenAICompatibleClient, VLMConfig

    descriptors = [Descriptor(i, (10.0, 10.0), 0.1 * i, 30.0, "neutral", 0.05, "middle") for i in (1, 2, 3)]
    _, text = malformed_reply(np.random.default_rng(seed), model, [1, 2, 3])
    openai_server.push(text)
    client = OpenAICompatibleClient(VLMConfig(openai_server.base_url, "fuzz-model", max_retries=0, timeout_s=10.0,
                                              deadline_s=10.0, max_reply_bytes=16 << 20))
    result = vlm_critic(client, "Pick up the box.", None, descriptors, [{"id": d.id} for d in descriptors], None)
    assert result.decision.ranked_ids and set(result.decision.ranked_ids) <= {1, 2, 3}


@pytest.fixture
def openai_server():
    from tests.reasoning.openai_server import FakeOpenAIServer

    with FakeOpenAIServer() as server:
        yield server


# ------------------------------------------------------------------------------------------ the classifier


def _inside_grasp(gate: ReachabilityConfig, offset: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    grasp = np.eye(4)
    grasp[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # approach (x axis) straight down
    grasp[:3, 3] = [0.5, 0.0, 0.05]
    pregrasp = grasp.copy()
    pregrasp[:3, 3] -= offset * grasp[:3, 0]
    return grasp, pregrasp


def _outside_grasp() -> Emitted:
    gate = ReachabilityConfig()
    grasp, pregrasp = _inside_grasp(gate)
    grasp[:3, 3] += [5.0, 5.0, 0.0]
    pregrasp[:3, 3] += [5.0, 5.0, 0.0]
    return Emitted(((grasp, pregrasp),), gate, 0.1, 0.0)


def fake_entry(case: FuzzCase) -> Emitted | None:
    """A deliberately broken entry point: one failure per kind (run in the worker)."""
    if case.kind == "scene":
        raise KeyError("a bug in an entry point")
    if case.kind == "instruction":
        time.sleep(120)
    if case.kind == "config":
        return _outside_grasp()
    os._exit(3)  # reply: the worker dies


def _case(run) -> FuzzCase:
    return FuzzCase("scene", 0, "fake", "a fake case", "library", run)


def test_emitted_violations_is_the_workspace_invariant():
    gate = ReachabilityConfig(max_approach_tilt_deg=10.0)
    grasp, pregrasp = _inside_grasp(gate)
    assert emitted_violations(Emitted(((grasp, pregrasp),), gate, 0.1, 0.0, (1,), (1, 2))) == []
    assert "outside the workspace box" in " ".join(emitted_violations(_outside_grasp()))
    assert "below the table" in " ".join(emitted_violations(Emitted(((grasp, pregrasp),), gate, 0.1, 0.2)))
    assert "not 0.2 m back" in " ".join(emitted_violations(Emitted(((grasp, pregrasp),), gate, 0.2, 0.0)))
    side = grasp.copy()
    side[:3, :3] = np.eye(3)  # approach horizontal: 90 degrees from straight down
    side_pre = side.copy()
    side_pre[:3, 3] -= 0.1 * side[:3, 0]
    assert "approach tilt" in " ".join(emitted_violations(Emitted(((side, side_pre),), gate, 0.1, 0.0)))
    assert "not candidates" in " ".join(emitted_violations(Emitted(chosen_ids=(4,), candidate_ids=(1, 2))))
    bent = grasp.copy()
    bent[:3, :3] *= 2.0
    assert "rigid" in " ".join(emitted_violations(Emitted(((bent, pregrasp),), gate, 0.1, 0.0)))


def test_the_classifier_tells_clean_errors_from_bugs(tmp_path):
    def raising(exc):
        def run(_):
            raise exc
        return run

    assert execute_case(_case(raising(InputError("x: expected y, got z.")), ), tmp_path)["outcome"] == "clean_error"
    row = execute_case(_case(raising(ZeroDivisionError("boom"))), tmp_path)
    assert (row["outcome"], row["error_type"]) == ("uncaught", "ZeroDivisionError") and "boom" in row["traceback"]
    assert execute_case(_case(raising(InputError("  "))), tmp_path)["outcome"] == "uncaught"  # no message
    wrapped = StageError("stage 'parts' raised IndexError: x", "parts")
    wrapped.__cause__ = IndexError("x")
    row = execute_case(_case(raising(wrapped)), tmp_path)
    assert (row["outcome"], row["error_type"]) == ("uncaught", "StageError(IndexError)")
    assert execute_case(_case(lambda _: _outside_grasp()), tmp_path)["outcome"] == "workspace_violation"
    assert execute_case(_case(lambda _: None), tmp_path)["outcome"] == "ran"


def test_the_bench_counts_uncaught_errors_hangs_crashes_and_violations_and_goes_on():
    config = FuzzConfig(cases=4, seed=5, entry="tests.test_fuzz:fake_entry", time_limit_s=3.0)
    started = time.perf_counter()
    result = run_fuzz(config)
    assert time.perf_counter() - started < 90  # the sleeping case was cut off, not waited for
    assert result["counts"] == {"clean_error": 0, "ran": 0, "uncaught": 2, "hang": 1, "workspace_violation": 1}
    assert result["by_kind"]["instruction"]["hang"] == 1 and result["by_kind"]["reply"]["uncaught"] == 1
    assert not result["passed"] and result["worker_restarts"] == 2
    by_kind = {f["kind"]: f for f in result["failures"]}
    assert by_kind["scene"]["error_type"] == "KeyError" and "a bug" in by_kind["scene"]["message"]
    assert by_kind["reply"]["error_type"] == "worker died"
    assert "outside the workspace box" in by_kind["config"]["message"]
    for i, failure in enumerate(sorted(result["failures"], key=lambda f: f["index"])):
        assert failure["seed"] == case_seed(5, i)
        assert failure["replay"] == f"tograsp bench fuzz --replay {failure['kind']}:{failure['seed']}"
        assert generate_case(failure["kind"], failure["seed"]).variant == failure["variant"]  # the same case again


def test_cases_are_rebuilt_from_kind_and_seed_alone():
    for kind in KINDS:
        a, b = generate_case(kind, 99), generate_case(kind, 99, FuzzConfig(cli_entry=CLI, cli_share=0.0))
        assert (a.variant, a.summary) == (b.variant, b.summary)


def test_settings_are_checked():
    with pytest.raises(ConfigError, match="kinds"):
        FuzzConfig(kinds=("scene", "unicorn"))
    with pytest.raises(ConfigError, match="time_limit_s"):
        FuzzConfig(time_limit_s=0)
    with pytest.raises(ConfigError, match="cli_share"):
        FuzzConfig(cli_share=2.0)
    with pytest.raises(ConfigError, match="kind"):
        generate_case("unicorn", 1)
    assert parse_kinds("scene, reply") == ("scene", "reply")
    with pytest.raises(ConfigError, match="--replay"):
        parse_replay("scene:x")
    assert parse_replay("config:12") == ("config", 12)
    assert set(OUTCOMES) == {"clean_error", "ran", "uncaught", "hang", "workspace_violation"}


def test_bench_fuzz_on_the_command_line(capsys):
    from tograsp.cli import main

    assert main(["bench", "fuzz", "--cases", "4", "--seed", "3", "--json"]) == 0
    import json

    result = json.loads(capsys.readouterr().out)
    assert result["cases"] == 4 and sum(result["counts"].values()) == 4 and result["passed"]
    assert main(["bench", "fuzz", "--replay", f"reply:{case_seed(3, 3)}"]) == 0
    assert "reply seed" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["bench", "fuzz", "--kinds", "unicorn"])


# ------------------------------------------------------------------------------------------ regressions


def test_a_non_text_instruction_is_refused_before_any_stage():
    from tograsp.pipeline import select_grasp

    for value in (b"pick up the box", None, 3.5):
        with pytest.raises(InputError, match="task sentence as a str"):
            select_grasp(_OBSERVATION, value)  # type: ignore[arg-type]


def test_a_very_long_instruction_is_declined_quickly():
    from tograsp.pipeline import group_config, select_grasp

    started = time.perf_counter()
    with pytest.raises(InputError, match="at most 2000 characters"):
        select_grasp(_OBSERVATION, "pick up the box " * 20000, group_config("D"))
    assert time.perf_counter() - started < 10
