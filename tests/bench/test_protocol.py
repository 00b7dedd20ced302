"""The tasks x groups x trials protocol (group A in this version)."""

from __future__ import annotations

import pytest

from tograsp.core.errors import ConfigError, InputError

pytest.importorskip("mujoco")

from tograsp.bench.protocol import ProtocolConfig, run_protocol  # noqa: E402


def test_group_a_counts_match_the_trials():
    result = run_protocol(ProtocolConfig(tasks=("hammer_nail", "pour_travel_mug"), trials=2))
    rows = result["trials"]
    assert len(rows) == 4 and {r["group"] for r in rows} == {"A"}
    for task in ("hammer_nail", "pour_travel_mug"):
        valid = sum(r["task_valid"] for r in rows if r["task"] == task)
        assert result["task_valid_counts"][task]["A"] == f"{valid}/2"
    for row in rows:
        assert not row["task_valid"] or row["held"]  # task-valid implies executed and held
        assert row["task_valid"] or row["reasons"]  # every failure says why
    assert result["overall"]["A"] == f"{sum(r['task_valid'] for r in rows)}/4"


def test_groups_this_version_cannot_run_are_refused():
    with pytest.raises(ConfigError, match="group A only"):
        run_protocol(ProtocolConfig(groups=("D",), trials=1))
    with pytest.raises(InputError, match="groups among"):
        run_protocol(ProtocolConfig(groups=("E",), trials=1))
