"""The tasks x groups x trials protocol."""

from __future__ import annotations

import pytest

from tograsp.core.errors import InputError

pytest.importorskip("mujoco")

from tograsp.bench.protocol import ProtocolConfig, run_protocol  # noqa: E402


def test_counts_match_the_trials():
    result = run_protocol(ProtocolConfig(tasks=("hammer_nail", "pour_travel_mug"), groups=("A", "D"), trials=2))
    rows = result["trials"]
    assert len(rows) == 8 and {r["group"] for r in rows} == {"A", "D"}
    for task in ("hammer_nail", "pour_travel_mug"):
        for group in ("A", "D"):
            valid = sum(r["task_valid"] for r in rows if r["task"] == task and r["group"] == group)
            assert result["task_valid_counts"][task][group] == f"{valid}/2"
    for row in rows:
        assert not row["task_valid"] or row["held"]  # task-valid implies executed and held
        assert row["task_valid"] or row["reasons"]  # every failure says why
        expected = {"geometric:best-score"} if row["group"] == "A" else {"rule", "fallback:best-score"}
        assert row["decision_source"] in expected
    for group in ("A", "D"):
        assert result["overall"][group] == f"{sum(r['task_valid'] for r in rows if r['group'] == group)}/4"
    seeds = {(r["task"], r["seed"]) for r in rows}
    assert len(seeds) == 4  # the groups saw the same scenes


def test_unknown_groups_are_refused():
    with pytest.raises(InputError, match="groups among"):
        run_protocol(ProtocolConfig(groups=("E",), trials=1))
