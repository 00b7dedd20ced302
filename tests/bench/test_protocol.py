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
    for group in ("A", "D"):  # Wilson intervals around the share, failure modes for every failure
        overall = result["rates"][group]["overall"]
        assert 0.0 <= overall["low"] <= overall["share"] <= overall["high"] <= 1.0 and overall["trials"] == 4
        failed = sum(not r["task_valid"] for r in rows if r["group"] == group)
        assert sum(result["failure_modes"][group].values()) == failed
    assert 0.0 <= result["tests"]["D_vs_A"]["p_value"] <= 1.0
    for row in rows:  # one attempt counts; the retry row continues the same executions
        assert row["attempts"] <= 1 and (not row["task_valid"] or row["task_valid_with_retry"])
    executed = [r for r in rows if r.get("first_held") is not None]
    confusion = result["hold_confusion"]["all"]  # the hold model's verdict on each first execution, tallied
    assert confusion["executed"] == len(executed) > 0
    assert confusion["predicted_hold"]["held"] == sum(r["predicted_hold"] and r["first_held"] for r in executed)
    assert sum(confusion["predicted_hold"].values()) + sum(confusion["predicted_slip"].values()) == len(executed)


def test_the_hold_confusion_table_counts_each_cell():
    from tograsp.bench.protocol import hold_confusion

    rows = [{"predicted_hold": True, "first_held": True}, {"predicted_hold": True, "first_held": False},
            {"predicted_hold": False, "first_held": False}, {"predicted_hold": False, "first_held": False},
            {"predicted_hold": None, "first_held": True}, {"predicted_hold": True}]
    table = hold_confusion(rows)
    assert table["predicted_hold"] == {"held": 1, "dropped": 1}
    assert table["predicted_slip"] == {"held": 0, "dropped": 2}
    assert table["executed"] == 4 and table["agreement"] == 0.75
    assert hold_confusion([])["agreement"] is None


def test_wilson_and_fisher_match_known_values():
    from tograsp.bench.stats import fisher_p, rate

    r = rate(23, 30)  # the paper's D cell
    assert abs(r.low - 0.591) < 2e-3 and abs(r.high - 0.882) < 2e-3
    assert rate(0, 10).low == 0.0 and rate(10, 10).high == 1.0
    assert abs(fisher_p(23, 30, 12, 30) - 0.0082) < 1e-3  # D vs A of the paper's Table I
    assert fisher_p(5, 10, 5, 10) == 1.0
    with pytest.raises(InputError):
        rate(5, 3)


def test_unknown_groups_are_refused():
    with pytest.raises(InputError, match="groups among"):
        run_protocol(ProtocolConfig(groups=("E",), trials=1))


def test_an_arm_checks_the_shortlist_and_its_rejections_are_counted():
    result = run_protocol(ProtocolConfig(tasks=("pour_travel_mug",), groups=("D",), trials=2, arm="ur5e"))
    assert result["config"]["arm"] == "ur5e"
    rows = result["trials"]
    assert all(r["arm_checked"] >= r["arm_feasible"] >= 0 for r in rows)
    assert any(r["arm_checked"] > 0 for r in rows)  # the IK stage ran
    arm = result["arm_feasibility"]["D"]
    assert arm["checked"] == sum(r["arm_checked"] for r in rows)
    assert arm["rejected"] == sum(r["arm_checked"] - r["arm_feasible"] for r in rows)
    infeasible = [r for r in rows if r["failure_mode"] == "kinematically infeasible"]
    assert arm["trials_with_none_feasible"] == len(infeasible)
    for row in infeasible:
        assert row["arm_checked"] > 0 and row["arm_feasible"] == 0 and not row["task_valid"]
    without = run_protocol(ProtocolConfig(tasks=("pour_travel_mug",), groups=("D",), trials=1))
    assert without["config"]["arm"] is None and "arm_feasibility" not in without
    assert without["trials"][0]["arm_checked"] == 0


def test_an_unknown_arm_is_refused_before_any_trial():
    with pytest.raises(InputError, match="arm"):
        run_protocol(ProtocolConfig(trials=1, arm="kuka"))


def test_the_cli_offers_every_arm_preset():
    from tograsp.cli import build_parser
    from tograsp.grasping.kinematics import ARM_PRESETS

    parser = build_parser()
    for name in ARM_PRESETS:
        assert parser.parse_args(["bench", "protocol", "--arm", name]).arm == name
    assert parser.parse_args(["bench", "protocol"]).arm is None
    with pytest.raises(SystemExit):
        parser.parse_args(["bench", "protocol", "--arm", "kuka"])


def test_a_second_view_is_one_of_two_counts_and_needs_a_camera_that_has_one():
    from tograsp.bench.object_sets import ObjectSetBenchConfig

    for make in (ProtocolConfig, lambda **kw: ObjectSetBenchConfig(object_set="own", **kw)):
        for views in (0, 3, True, "2"):
            with pytest.raises(InputError, match=r"\.views: expected 1 or 2"):
                make(views=views)
        with pytest.raises(InputError, match=r"\.camera: expected one of \['angled'\] with views=2, got 'overhead'"):
            make(views=2, camera="overhead")
        assert make(views=2).views == 2


def test_with_two_views_the_far_camera_decides_a_kettle_whose_handle_the_first_cannot_see():
    one = run_protocol(ProtocolConfig(tasks=("pour_kettle",), groups=("D",), trials=1, seed=6, split="tune",
                                      retry_attempts=0))
    two = run_protocol(ProtocolConfig(tasks=("pour_kettle",), groups=("D",), trials=1, seed=6, split="tune",
                                      retry_attempts=0, views=2))
    assert two["config"]["views"] == 2 and one["config"]["views"] == 1
    assert one["trials"][0]["failure_mode"] == "no reachable candidate"
    # the row says why, as the record does: the parts stage declined (the handle is not seen)
    assert one["trials"][0]["reasons"][0].startswith("no reachable candidate (the parts stage declined")
    assert two["trials"][0]["failure_mode"] != "no reachable candidate" and two["trials"][0]["attempts"] == 1
