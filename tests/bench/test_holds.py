"""The every-candidate hold benchmark: each ranked grasp executed alone against the hold model's verdict."""

from __future__ import annotations

import json

import pytest

from tograsp.bench.holds import HoldsBenchConfig, confusion, run_holds_benchmark
from tograsp.cli import main
from tograsp.core.errors import InputError


def row(predicted, held):
    return {"predicted_hold": predicted, "held": held}


def test_the_confusion_table_counts_each_cell_and_its_shares():
    rows = [row(True, True)] * 5 + [row(True, False)] * 3 + [row(False, False)] * 1 + [row(False, True)] * 1 \
        + [row(None, True)] * 4  # no verdict: not counted
    table = confusion(rows)
    assert table["predicted_hold"] == {"held": 5, "dropped": 3}
    assert table["predicted_slip"] == {"held": 1, "dropped": 1}
    assert table["executed"] == 10 and table["agreement"] == 0.6
    assert table["slip_recall"] == 0.25 and table["slip_precision"] == 0.5
    empty = confusion([row(True, True)])
    assert empty["slip_recall"] is None and empty["slip_precision"] is None and empty["agreement"] == 1.0


def test_every_ranked_candidate_is_executed_in_its_own_scene_and_judged():
    result = run_holds_benchmark(HoldsBenchConfig(tasks=("hammer_nail",), trials=1, seed=0, split="tune",
                                                  candidates=3))
    rows = result["trials"]
    assert [r["rank"] for r in rows] == list(range(len(rows))) and 1 <= len(rows) <= 3
    assert len({r["id"] for r in rows}) == len(rows)  # distinct candidates, not one grasp thrice
    assert all(r["predicted_hold"] is not None and isinstance(r["held"], bool) for r in rows)
    assert result["overall"]["executed"] == len(rows) == result["by_task"]["hammer_nail"]["executed"]
    assert result["first_ranked"]["executed"] == 1
    held = sum(r["held"] for r in rows)
    assert result["overall"]["predicted_hold"]["held"] + result["overall"]["predicted_slip"]["held"] == held


@pytest.mark.parametrize("bad", [{"group": "E"}, {"trials": 0}, {"candidates": 0}, {"tasks": ("juggle",)}])
def test_bad_settings_are_refused_with_what_was_expected(bad):
    with pytest.raises(InputError):
        HoldsBenchConfig(**bad)


def test_the_cli_prints_the_table_as_json(capsys):
    assert main(["bench", "holds", "--split", "tune", "--trials", "1", "--candidates", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["by_task"]) == {"pour_travel_mug", "pour_kettle", "hammer_nail"} and "trials" not in out
    assert out["overall"]["executed"] == 3


@pytest.mark.parametrize(("flag", "tilt", "yaw"), [("--no-contact-tilt", False, False),
                                                   ("--no-contact-yaw", True, False)])
def test_the_cli_can_leave_the_contact_tilt_or_yaw_out_to_compare(capsys, monkeypatch, flag, tilt, yaw):
    import tograsp.bench.holds as holds

    seen = []
    real = holds.run_holds_benchmark
    monkeypatch.setattr(holds, "run_holds_benchmark", lambda cfg: seen.append(cfg) or real(cfg))
    assert main(["bench", "holds", "--split", "tune", "--trials", "1", "--candidates", "1", flag, "--json"]) == 0
    config = json.loads(capsys.readouterr().out)["config"]
    assert (config["contact_tilt"], config["contact_yaw"]) == (tilt, yaw)
    hold = seen[0].pipeline.hold  # the model the benchmark ran
    assert (hold.round_fit_rms_m is not None, hold.axis_radius_m is not None) == (tilt, yaw)
