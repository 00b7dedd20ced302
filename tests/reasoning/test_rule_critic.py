"""The offline rule critic: safety > task validity > optimisation (structured critic, S1 III-D)."""

from __future__ import annotations

import dataclasses
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tograsp.core.errors import ConfigError
from tograsp.core.records import Descriptor
from tograsp.reasoning.knowledge import ACTIONS, part_cue
from tograsp.reasoning.parse import parse_instruction
from tograsp.reasoning.rule_critic import CandidateAudit, RuleCriticConfig, RuleCriticResult, rule_critic
from tograsp.reasoning.select import part_roles_by_label

POUR = parse_instruction("Pour water from the travel mug.")
HAMMER = parse_instruction("Hammer a nail with the hammer.")


def desc(id, score=0.5, tilt=90.0, align="neutral", z=0.08, tag="middle", part=None):
    return Descriptor(id, (10.0 * id, 20.0), score, tilt, align, z, tag, part)


def table_ii():
    """S1 Table II: the five candidates of "Pour water from the travel mug"."""
    rows = [(1, 0.575, 10, "facing_outwards", 0.152, "upper"),
            (2, 0.364, 87, "facing_outwards", 0.106, "middle"),
            (3, 0.232, 92, "neutral", 0.066, "lower"),
            (4, 0.065, 85, "facing_outwards", 0.112, "middle"),
            (5, 0.038, 81, "facing_inwards", 0.036, "lower")]
    return [desc(i, s, t, a, z, tag) for i, s, t, a, z, tag in rows]


def audit_of(result, id):
    (audit,) = [a for a in result.audits if a.id == id]
    return audit


# ---------------------------------------------------------------------------------------- smoke


def test_result_shape():
    result = rule_critic(POUR, table_ii())
    assert isinstance(result, RuleCriticResult)
    assert [a.id for a in result.audits] == [1, 2, 3, 4, 5]
    assert all(isinstance(a, CandidateAudit) and a.level in (1, 2, 3) for a in result.audits)
    assert result.decision.source == "rule"
    assert result.decision.fallback_reason is None
    assert result.decision.selected_id == result.decision.ranked_ids[0]
    assert result.decision.functional_constraint and result.decision.kinematic_analysis and result.decision.reasoning


# ---------------------------------------------------------------------------------------- the paper's case


def test_table_ii_rejects_the_top_down_grasp_and_ranks_id_2_first():
    result = rule_critic(POUR, table_ii(), object_height_m=None)
    one = audit_of(result, 1)
    assert one.level == 2  # a task rejection, not a safety one
    assert "top-down" in one.reason
    assert 1 not in result.decision.ranked_ids
    assert result.decision.selected_id == 2
    assert set(result.decision.ranked_ids) == {2, 3, 4, 5}


def test_table_ii_utilities_add_the_height_and_alignment_bonuses():
    cfg = RuleCriticConfig()
    result = rule_critic(POUR, table_ii(), cfg)
    # pouring prefers the middle third, then the lower third (half the bonus)
    expected = {2: 0.364 + cfg.height_bonus + cfg.outward_bonus,
                3: 0.232 + 0.5 * cfg.height_bonus,
                4: 0.065 + cfg.height_bonus + cfg.outward_bonus,
                5: 0.038 + 0.5 * cfg.height_bonus}
    for i, utility in expected.items():
        assert audit_of(result, i).utility == pytest.approx(utility)
        assert audit_of(result, i).tier == 1  # no part labels: part unknown
    assert result.decision.ranked_ids == tuple(sorted(expected, key=lambda i: -expected[i]))


def test_table_ii_without_the_task_rule_the_top_down_grasp_wins():
    # the same descriptors for a task that does not keep the top clear: ID 1 has the best score
    result = rule_critic(parse_instruction("pick up the travel mug"), table_ii())
    assert audit_of(result, 1).level == 3
    assert result.decision.selected_id == 1


@pytest.mark.parametrize("height", [0.18, 0.2])
def test_top_clearance_rejects_grasps_near_the_top(height):
    cfg = RuleCriticConfig()
    result = rule_critic(POUR, table_ii(), cfg, object_height_m=height)
    for d in table_ii()[1:]:  # ID 1 is rejected by the top-down rule first
        audit = audit_of(result, d.id)
        if height - d.z_m < cfg.top_clearance_m:
            assert audit.level == 2 and "below the top" in audit.reason, (d.id, audit)
        else:
            assert audit.level == 3, (d.id, audit)
    # at 18 cm IDs 2 (7.4 cm below the top) and 4 (6.8 cm) are too close; 3 and 5 remain
    if height == 0.18:
        assert result.decision.ranked_ids == (3, 5)


def test_top_clearance_follows_the_config():
    result = rule_critic(POUR, table_ii(), RuleCriticConfig(top_clearance_m=0.05), object_height_m=0.18)
    assert result.decision.ranked_ids[0] == 2
    assert {a.id for a in result.audits if a.level == 2} == {1}


def test_on_a_short_container_grasps_keeping_the_full_top_clearance_rank_first():
    # 15 cm travel mug: the height fraction shortens the clearance to 7.5 cm, so a level grasp 7.6 cm below the top
    # passes, but its palm reaches 3 cm above it, into a lid the depth may not separate; the lower ones rank first
    cfg = RuleCriticConfig()
    height = 0.15
    level_high = desc(1, score=0.9, tilt=90.0, z=height - 0.076)
    level_low = desc(2, score=0.6, tilt=90.0, z=0.04, tag="lower")
    tilted_mid = desc(3, score=0.7, tilt=70.0, z=0.056)  # 9.4 cm below, but its palm edge rises 4.7 cm
    result = rule_critic(POUR, [level_high, level_low, tilted_mid], cfg, object_height_m=height)
    assert [audit_of(result, i).level for i in (1, 2, 3)] == [3, 3, 3]  # nothing is rejected for it
    assert audit_of(result, 1).near_top and audit_of(result, 3).near_top and not audit_of(result, 2).near_top
    assert "less than 8.5 cm" in audit_of(result, 1).reason
    assert result.decision.ranked_ids == (2, 1, 3)
    # a tall container keeps the full clearance for everything accepted: the score alone orders them
    tall = rule_critic(POUR, [dataclasses.replace(d, z_m=d.z_m) for d in (level_low, tilted_mid)], cfg,
                       object_height_m=0.30)
    assert not any(a.near_top for a in tall.audits) and tall.decision.ranked_ids == (3, 2)


def test_the_palm_rise_follows_the_gripper():
    short_fingers = RuleCriticConfig(palm_offset_m=0.0)
    d = desc(3, tilt=70.0, z=0.056)
    assert audit_of(rule_critic(POUR, [d], RuleCriticConfig(), object_height_m=0.15), 3).near_top
    assert not audit_of(rule_critic(POUR, [d], short_fingers, object_height_m=0.15), 3).near_top
    robotiq = RuleCriticConfig.for_gripper("robotiq_2f85")
    from tograsp.core.gripper import gripper_preset
    assert robotiq.palm_offset_m == gripper_preset("robotiq_2f85").finger_length_m


def test_top_clearance_only_applies_to_side_tasks():
    result = rule_critic(HAMMER, [desc(1, z=0.02, tag="upper")], object_height_m=0.03)
    assert audit_of(result, 1).level == 3


# ---------------------------------------------------------------------------------------- safety (level 1)


def test_approach_from_below_is_a_safety_rejection():
    cfg = RuleCriticConfig()
    result = rule_critic(HAMMER, [desc(1, tilt=cfg.max_tilt_deg + 1), desc(2, tilt=cfg.max_tilt_deg)], cfg)
    assert audit_of(result, 1).level == 1 and "below" in audit_of(result, 1).reason
    assert audit_of(result, 2).level == 3  # the limit itself is allowed
    assert result.decision.ranked_ids == (2,)


def test_grasp_too_close_to_the_table_is_a_safety_rejection():
    cfg = RuleCriticConfig()
    result = rule_critic(HAMMER, [desc(1, z=cfg.min_height_m / 2, tag="lower"), desc(2, z=cfg.min_height_m)], cfg)
    assert audit_of(result, 1).level == 1 and "table" in audit_of(result, 1).reason
    assert audit_of(result, 2).level == 3


def test_safety_is_checked_before_the_task():
    # from below and on the part to avoid: the safety verdict is the one recorded
    result = rule_critic(POUR, [desc(1, tilt=150, part="top"), desc(2, part="top")])
    assert audit_of(result, 1).level == 1
    assert audit_of(result, 2).level == 2


def test_max_tilt_config_moves_the_safety_limit():
    ds = [desc(1, tilt=100)]
    assert audit_of(rule_critic(HAMMER, ds), 1).level == 3
    assert audit_of(rule_critic(HAMMER, ds, RuleCriticConfig(max_tilt_deg=95)), 1).level == 1


# ---------------------------------------------------------------------------------------- task validity (level 2)


def test_grasp_on_an_avoided_part_is_rejected():
    result = rule_critic(POUR, [desc(1, score=0.9, part="top"), desc(2, score=0.1, part="lower body")])
    audit = audit_of(result, 1)
    assert audit.level == 2
    assert "opening" in audit.reason and "top" in audit.reason
    assert result.decision.ranked_ids == (2,)


def test_hammer_head_is_avoided_and_handle_preferred():
    ds = [desc(1, score=0.9, part="wide thick end"), desc(2, score=0.2, part="narrow thin end")]
    result = rule_critic(HAMMER, ds)
    assert audit_of(result, 1).level == 2 and "head" in audit_of(result, 1).reason
    assert result.decision.ranked_ids == (2,)


HANG = parse_instruction("Hang the cup on the rack by its handle.")
_BLADE = part_cue("knife", "blade")


@pytest.mark.parametrize(("task", "candidate", "height", "rule", "numbers"), [
    (HAMMER, desc(1, tilt=120.0), None, "safety:max_tilt_deg", ("120 deg", "max_tilt_deg 110")),
    (HAMMER, desc(1, z=0.0002), None, "safety:min_height_m", ("0.2 mm", "min_height_m 0.5 mm")),
    (parse_instruction("Cut with the knife"), desc(1, part=f"narrow {_BLADE}"), None, "task:avoid_part",
     ("blade to keep free",)),
    (POUR, desc(1, tilt=30.0, tag="upper"), None, "task:top_down_tilt_deg", ("30 deg", "top_down_tilt_deg 45")),
    (POUR, desc(1, z=0.14), 0.2, "task:top_clearance",
     ("6.0 cm below the top", "8.5 cm = min(top_clearance_m 8.5 cm, top_clearance_fraction 0.5 x height 20.0 cm)")),
    (HANG, desc(1, z=0.07), 0.08, "task:touch_only_clearance_m", ("1.0 cm below the top", "touch_only_clearance_m")),
    (parse_instruction("Hand me the can."), desc(1, tilt=10.0), None, "task:body_from_above",
     ("10 deg", "top_down_tilt_deg 45")),
])
def test_every_rejection_names_its_rule_and_its_numbers(task, candidate, height, rule, numbers):
    audit = audit_of(rule_critic(task, [candidate], RuleCriticConfig(), object_height_m=height), candidate.id)
    assert audit.level == (1 if rule.startswith("safety:") else 2) and audit.rule == rule, audit
    for text in numbers:
        assert text in audit.reason, (text, audit.reason)
    accepted = audit_of(rule_critic(HAMMER, [desc(2, part="narrow thick end")]), 2)
    assert accepted.level == 3 and accepted.rule == ""


def test_top_down_in_the_upper_third_is_only_rejected_when_steep():
    cfg = RuleCriticConfig()
    ds = [desc(1, tilt=cfg.top_down_tilt_deg - 1, tag="upper"), desc(2, tilt=cfg.top_down_tilt_deg, tag="upper"),
          desc(3, tilt=cfg.top_down_tilt_deg, tag="middle")]
    result = rule_critic(POUR, ds, cfg)
    assert [audit_of(result, i).level for i in (1, 2, 3)] == [2, 3, 3]


def test_a_steep_grasp_on_the_body_is_rejected_at_any_height_when_the_top_stays_free():
    # handing over a tin by its body, its top clear: from above, the fingers pass beside the top on the way down
    cfg = RuleCriticConfig()
    tin = parse_instruction("Hand me the can.")
    assert "body" in tin.grasp_parts and "top" in tin.avoid_parts
    for task in (tin, POUR):
        result = rule_critic(task, [desc(1, tilt=10, tag="middle"), desc(2, tilt=80, tag="middle"),
                                    desc(3, tilt=10, tag="lower", part="lower body")], cfg)
        assert [audit_of(result, i).level for i in (1, 2, 3)] == [2, 3, 2], task.instruction
        assert "pass the top" in audit_of(result, 1).reason
    # a hammer keeps its head free, not a top: a steep grasp on its handle stays
    hammer = rule_critic(HAMMER, [desc(1, tilt=10, tag="middle", part="narrow thick end")], cfg)
    assert audit_of(hammer, 1).level == 3


# ---------------------------------------------------------------------------------------- optimisation (tiers)


def test_grasp_part_tier_ranks_before_unknown_part_even_with_a_lower_score():
    ds = [desc(1, score=0.95), desc(2, score=0.2, part="narrow thin end"), desc(3, score=0.5, part="part 7")]
    result = rule_critic(HAMMER, ds)
    assert audit_of(result, 2).tier == 0
    assert audit_of(result, 1).tier == 1 and audit_of(result, 3).tier == 1
    assert result.decision.ranked_ids == (2, 1, 3)
    assert "handle" in audit_of(result, 2).reason


def test_ties_are_broken_by_id():
    result = rule_critic(HAMMER, [desc(3), desc(1), desc(2)])
    assert result.decision.ranked_ids == (1, 2, 3)


def test_outward_alignment_bonus_decides_between_equal_scores():
    result = rule_critic(HAMMER, [desc(1, align="facing_inwards"), desc(2, align="facing_outwards")])
    assert result.decision.ranked_ids == (2, 1)


# ---------------------------------------------------------------------------------------- nothing valid


def everything_rejected():
    return [desc(1, score=0.2, tilt=150), desc(2, score=0.7, part="top"), desc(3, score=0.4, tilt=5, tag="upper")]


def test_fallback_policy_takes_the_best_score_and_records_why():
    result = rule_critic(POUR, everything_rejected(), RuleCriticConfig(when_none_valid="fallback",
                                                                       fallback_on_avoided=True))
    assert all(a.level < 3 for a in result.audits)
    decision = result.decision
    assert decision.source == "fallback:best-score"
    assert decision.fallback_reason and "rejected every candidate" in decision.fallback_reason
    assert decision.ranked_ids == (2, 3)  # by proposal score; 1 (from below) failed safety: never executed
    assert decision.selected_id == 2
    assert decision.kinematic_analysis  # the audit is kept even on fallback


def test_the_fallback_never_takes_or_covers_a_part_to_keep_free():
    # 2 lies on the opening, 3 covers the top the pour keeps free: by default neither is executed
    result = rule_critic(POUR, everything_rejected())
    assert result.decision.ranked_ids == () and result.decision.selected_id is None
    assert "part to keep free" in result.decision.reasoning and "opening" in result.decision.reasoning
    # a hammer's rejections are on its head; a task-rejected grasp elsewhere (none here) would still be a fallback
    hammer = rule_critic(HAMMER, [desc(1, part="wide thick end"), desc(2, tilt=150)])
    assert hammer.decision.ranked_ids == ()


def test_thresholds_come_from_the_gripper():
    from tograsp.core.gripper import GRIPPER_PRESETS
    from tograsp.reasoning.rule_critic import LID_BAND_M, TOP_MARGIN_M

    franka = GRIPPER_PRESETS["franka"]
    assert RuleCriticConfig().top_clearance_m == pytest.approx(LID_BAND_M + franka.palm_height_m / 2 + TOP_MARGIN_M)
    robotiq = RuleCriticConfig.for_gripper("robotiq_2f85", height_bonus=0.0)
    assert robotiq.top_clearance_m == pytest.approx(LID_BAND_M + GRIPPER_PRESETS["robotiq_2f85"].palm_height_m / 2
                                                    + TOP_MARGIN_M)
    assert robotiq.height_bonus == 0.0
    with pytest.raises(ConfigError, match="fallback_on_avoided"):
        RuleCriticConfig(fallback_on_avoided="yes")


def test_abstain_policy_returns_an_empty_ranking():
    result = rule_critic(POUR, everything_rejected(), RuleCriticConfig(when_none_valid="abstain"))
    assert result.decision.ranked_ids == ()
    assert result.decision.selected_id is None
    assert result.decision.source == "rule"
    assert result.decision.fallback_reason


@pytest.mark.parametrize("policy", ["fallback", "abstain"])
def test_no_descriptors(policy):
    result = rule_critic(POUR, [], RuleCriticConfig(when_none_valid=policy))
    assert result.audits == ()
    assert result.decision.ranked_ids == () and result.decision.selected_id is None


def test_fallback_abstains_when_everything_failed_safety():
    too_low = RuleCriticConfig().min_height_m / 2
    result = rule_critic(POUR, [desc(1, score=0.9, tilt=150), desc(2, score=0.5, z=too_low)],
                         RuleCriticConfig(when_none_valid="fallback"))
    assert [a.level for a in result.audits] == [1, 1]
    assert result.decision.ranked_ids == () and "safety" in result.decision.reasoning


def test_cup_pour_takes_the_handle_first():
    task = parse_instruction("Pour water from the cup.")
    assert task.grasp_parts[0] == "handle"
    result = rule_critic(task, [desc(1, score=0.9, tilt=90, z=0.04, tag="middle", part="upper body"),
                                desc(2, score=0.3, tilt=60, z=0.04, tag="middle", part="handle-like protrusion")],
                         object_height_m=0.07)
    assert result.decision.ranked_ids[0] == 2


# ---------------------------------------------------------------------------------------- config


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"when_none_valid": "guess"}, "when_none_valid"),
    ({"top_down_tilt_deg": 91.0}, "top_down_tilt_deg in \\[0, 90\\]"),
    ({"top_down_tilt_deg": -1.0}, "top_down_tilt_deg"),
    ({"max_tilt_deg": 80.0}, "max_tilt_deg in \\[90, 180\\]"),
    ({"max_tilt_deg": 181.0}, "max_tilt_deg"),
    ({"max_tilt_deg": float("nan")}, "max_tilt_deg"),
    ({"palm_offset_m": -0.01}, "palm_offset_m"), ({"palm_half_height_m": float("nan")}, "palm_half_height_m"),
])
def test_bad_config_is_rejected(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        RuleCriticConfig(**kwargs)


# ---------------------------------------------------------------------------------------- properties

_PARTS = [None, "top", "lower body", "upper body", "handle-like protrusion", "spout-like protrusion",
          "narrow thin end", "wide thick end", "part 2"]
_TASKS = [POUR, HAMMER, parse_instruction("Pour water from the kettle."), parse_instruction("pick up the box"),
          parse_instruction("Cut with the knife")]

descriptor_lists = st.lists(
    st.tuples(st.floats(0, 1), st.floats(0, 180), st.sampled_from(["facing_outwards", "facing_inwards", "neutral"]),
              st.floats(-0.01, 0.3), st.sampled_from(["upper", "middle", "lower"]), st.sampled_from(_PARTS)),
    max_size=10,
).flatmap(lambda rows: st.permutations(range(1, 40)).map(
    lambda ids: [desc(i, s, t, a, z, tag, p) for i, (s, t, a, z, tag, p) in zip(ids[:len(rows)], rows, strict=True)]))


@given(descriptors=descriptor_lists, task=st.sampled_from(_TASKS), policy=st.sampled_from(["fallback", "abstain"]),
       height=st.one_of(st.none(), st.floats(0.01, 0.3)))
def test_decision_invariants(descriptors, task, policy, height):
    cfg = RuleCriticConfig(when_none_valid=policy)
    result = rule_critic(task, descriptors, cfg, object_height_m=height)
    given_ids = {d.id for d in descriptors}
    by_id = {d.id: d for d in descriptors}
    ranked = result.decision.ranked_ids
    assert set(ranked) <= given_ids  # never an ID the geometry did not produce
    assert [a.id for a in result.audits] == sorted(given_ids)
    assert all(a.reason.strip() for a in result.audits)
    accepted = {a.id for a in result.audits if a.level == 3}
    for a in result.audits:  # the safety rules always hold
        d = by_id[a.id]
        if d.approach_tilt_deg > cfg.max_tilt_deg or d.z_m < cfg.min_height_m:
            assert a.level == 1
    if accepted:
        assert result.decision.source == "rule" and result.decision.fallback_reason is None
        assert set(ranked) == accepted  # never a rejected one
        keys = [(audit_of(result, i).tier, -audit_of(result, i).utility) for i in ranked]
        assert keys == sorted(keys)
    elif policy == "abstain":
        assert ranked == ()
    else:
        # neither a safety rejection, nor a grasp centred on a part to keep free, nor one covering a top kept free
        roles = part_roles_by_label(task, [d.part_label for d in descriptors if d.part_label])
        side = ACTIONS[task.action].approach_for(task.target_object) == "side"
        top_free = side and any("top" in (part_cue(task.target_object, p) or "").split() for p in task.avoid_parts)

        def covers(d):
            near = height is not None and height - d.z_m < min(cfg.top_clearance_m, cfg.top_clearance_fraction * height)
            return (d.z_tag == "upper" and d.approach_tilt_deg < cfg.top_down_tilt_deg) or near

        tops = {"top", "opening", "lid", "cap", "rim", "mouth", "neck"}

        def from_above(d):  # a steep grasp on the body past a top the task keeps free
            role = roles.get(d.part_label or "", "other")
            on_body = role == "grasp:body" or (not role.startswith("grasp:") and task.grasp_parts == ("body",))
            return (on_body and "body" in task.grasp_parts and bool(tops & set(task.avoid_parts))
                    and d.approach_tilt_deg < cfg.top_down_tilt_deg)

        safe = {a.id for a in result.audits if a.level > 1
                and not roles.get(by_id[a.id].part_label or "", "other").startswith("avoid:")
                and not (top_free and covers(by_id[a.id])) and not from_above(by_id[a.id])}
        if safe:
            assert result.decision.source == "fallback:best-score" and set(ranked) == safe
            assert [by_id[i].score for i in ranked] == sorted((by_id[i].score for i in safe), reverse=True)
        else:
            assert ranked == ()


@given(descriptors=descriptor_lists, task=st.sampled_from(_TASKS), seed=st.integers(0, 1000))
def test_decision_does_not_depend_on_the_input_order(descriptors, task, seed):
    shuffled = list(descriptors)
    random.Random(seed).shuffle(shuffled)
    a, b = rule_critic(task, descriptors), rule_critic(task, shuffled)
    assert a.decision.ranked_ids == b.decision.ranked_ids
    assert a.audits == b.audits


# ---------------------------------------------------------------------------------------- containers of other sizes


def test_mug_pour_accepts_a_grasp_on_the_handle_half_way_up():
    # a 9 cm mug held by its handle (the task's grasp part) keeps the opening clear
    task = parse_instruction("Pour water from the mug.")
    result = rule_critic(task, [desc(1, score=0.3, z=0.05, part="handle-like protrusion"),
                                desc(2, score=0.9, z=0.05, part="top")], object_height_m=0.09)
    assert audit_of(result, 1).level == 3 and audit_of(result, 1).tier == 0
    assert result.decision.ranked_ids == (1,)


def test_cup_pour_accepts_a_low_side_grasp_on_the_body():
    task = parse_instruction("Pour water from the cup.")
    result = rule_critic(task, [desc(1, score=0.5, tilt=90, z=0.02, tag="lower", part="lower body")],
                         object_height_m=0.07)
    assert audit_of(result, 1).level == 3
    assert result.decision.source == "rule"


def test_the_fallback_never_executes_a_steep_body_grasp_past_a_top_to_keep_free():
    tin = parse_instruction("Hand me the can.")
    result = rule_critic(tin, [desc(1, tilt=5, tag="middle"), desc(2, tilt=10, tag="lower")],
                         RuleCriticConfig(when_none_valid="fallback"))
    assert result.decision.selected_id is None and result.decision.ranked_ids == ()


def test_a_rim_kept_untouched_lets_a_side_grasp_rise_to_the_pads_reach_below_it():
    hang = parse_instruction("Hang the cup on the rack by its handle.")
    cfg = RuleCriticConfig()
    assert cfg.touch_only_clearance_m == pytest.approx(0.02)  # 1 cm lip band + half the Franka finger
    # a 6 cm espresso cup: a level side grasp 3.5 cm up keeps its pads 1.5 cm below the rim
    high = [desc(1, tilt=90.0, z=0.035, tag="upper", part="upper body")]
    assert rule_critic(hang, high, object_height_m=0.06).decision.ranked_ids == (1,)
    too_high = [desc(1, tilt=90.0, z=0.045, tag="upper", part="upper body")]
    assert rule_critic(hang, too_high, object_height_m=0.06).decision.ranked_ids == ()
    # pouring keeps the opening clear of the whole hand: the same grasp is rejected there (half the height)
    assert rule_critic(POUR, high, object_height_m=0.06).decision.ranked_ids == ()



def test_the_clearance_bonus_prefers_the_grasp_farther_from_what_is_kept_free():
    cut = parse_instruction("Cut the bread with the knife.")
    near = desc(1, score=0.8, tilt=0.0, z=0.01, tag="lower", part="narrow thick end")
    far = desc(2, score=0.7, tilt=0.0, z=0.01, tag="lower", part="narrow thick end")
    near, far = (dataclasses.replace(d, keep_free_clearance_m=c) for d, c in ((near, 0.012), (far, 0.06)))
    plain = RuleCriticConfig(keep_free_margin_m=0.0)  # the bonus alone, without the margin's ranking
    assert rule_critic(cut, [near, far], plain).decision.ranked_ids == (1, 2)  # off by default: the score decides
    weighted = RuleCriticConfig(clearance_bonus=0.5, keep_free_margin_m=0.0)
    result = rule_critic(cut, [near, far], weighted)
    assert result.decision.ranked_ids == (2, 1)
    # 6 cm is past the 5 cm scale: the whole bonus; 1.2 cm earns 0.24 of it
    assert audit_of(result, 2).utility - audit_of(result, 1).utility == pytest.approx(0.7 - 0.8 + 0.5 * (1 - 0.24))
    unmeasured = dataclasses.replace(far, keep_free_clearance_m=None)
    assert rule_critic(cut, [near, unmeasured], weighted).decision.ranked_ids == (1, 2)
    with pytest.raises(ConfigError, match="clearance_scale_m"):
        RuleCriticConfig(clearance_scale_m=0.0)
    assert RuleCriticConfig.for_gripper("robotiq_2f85").clearance_scale_m == pytest.approx(0.035 + 0.02)


def test_a_grasp_predicted_to_slip_ranks_after_every_grasp_predicted_to_hold_with_its_numbers():
    strong = dataclasses.replace(desc(1, score=0.9, tilt=0, z=0.015, part="narrow end"), predicted_hold=False,
                                 hold_margin=0.62, hold_limiting="torsion", com_offset_m=0.14)
    weak = dataclasses.replace(desc(2, score=0.3, tilt=0, z=0.015, part="narrow end"), predicted_hold=True,
                               hold_margin=3.1, hold_limiting="torsion", com_offset_m=0.04)
    result = rule_critic(HAMMER, [strong, weak])
    assert result.decision.ranked_ids == (2, 1)  # the slip stays in the list, last, for a retry
    slip = audit_of(result, 1)
    assert slip.slips and slip.level == 3 and slip.rule == "hold:slip_margin"
    assert "0.62" in slip.reason and "torsion" in slip.reason and "14.0 cm" in slip.reason
    assert "rejected (hold)" in result.decision.kinematic_analysis
    assert "1 of them predicted not to hold" in result.decision.reasoning
    off = rule_critic(HAMMER, [strong, weak], RuleCriticConfig(hold_rule=False))
    assert off.decision.ranked_ids == (1, 2) and not audit_of(off, 1).slips


def test_the_task_part_comes_before_the_hold_verdict():
    # task validity ranks above hold: a handle grasp predicted to slip stays before a grasp of unknown part that
    # would hold (it may be on the head)
    handle = dataclasses.replace(desc(1, score=0.5, tilt=0, z=0.015, part="narrow end"), predicted_hold=False,
                                 hold_margin=0.8, hold_limiting="torsion", com_offset_m=0.12)
    unknown = dataclasses.replace(desc(2, score=0.9, tilt=0, z=0.015, part=None), predicted_hold=True,
                                  hold_margin=4.0, hold_limiting="torsion", com_offset_m=0.02)
    result = rule_critic(HAMMER, [handle, unknown])
    assert result.decision.ranked_ids == (1, 2) and audit_of(result, 1).slips
    assert "the first is not predicted to hold" in result.decision.reasoning


def test_when_no_grasp_is_predicted_to_hold_the_ranking_is_kept_and_the_decision_says_so():
    rows = [dataclasses.replace(desc(i, score=s, tilt=0, z=0.015, part="narrow end"), predicted_hold=False,
                                hold_margin=0.0, hold_limiting="contact", com_offset_m=0.05)
            for i, s in ((1, 0.4), (2, 0.8))]
    result = rule_critic(HAMMER, rows)
    assert result.decision.ranked_ids == (2, 1) and result.decision.source == "rule"
    assert all(a.rule == "hold:contact" for a in result.audits)
    assert "the first is not predicted to hold" in result.decision.reasoning


def test_the_centre_of_mass_bonus_prefers_the_grasp_nearer_the_centre_of_mass():
    far = dataclasses.replace(desc(1, score=0.55, tilt=0, z=0.015, part="narrow end"), com_offset_m=0.09)
    near = dataclasses.replace(desc(2, score=0.5, tilt=0, z=0.015, part="narrow end"), com_offset_m=0.01)
    assert rule_critic(HAMMER, [far, near]).decision.ranked_ids == (1, 2)  # off by default
    assert rule_critic(HAMMER, [far, near], RuleCriticConfig(com_bonus=0.2)).decision.ranked_ids == (2, 1)
    with pytest.raises(ConfigError):
        RuleCriticConfig(com_scale_m=0.0)


def test_a_hand_over_the_spout_ranks_after_one_over_the_lid_only():
    kettle = parse_instruction("Pour water from the kettle.")
    assert kettle.avoid_parts[:2] == ("spout", "lid")  # the spout first: what a pour leaves by
    handle = next(label for label in ("arched handle-like protrusion", "handle-like protrusion")
                  if part_roles_by_label(kettle, [label])[label] == "grasp:handle")
    spout, lid = "spout-like protrusion", "top"
    assert part_roles_by_label(kettle, [spout, lid]) == {spout: "avoid:spout", lid: "avoid:lid"}
    over_spout = dataclasses.replace(desc(1, score=0.9, tilt=10, z=0.2, tag="upper", part=handle), covers=(spout,))
    over_both = dataclasses.replace(desc(2, score=0.8, tilt=10, z=0.2, tag="upper", part=handle), covers=(lid, spout))
    over_lid = dataclasses.replace(desc(3, score=0.5, tilt=10, z=0.2, tag="upper", part=handle), covers=(lid,))
    clear = desc(4, score=0.3, tilt=10, z=0.2, tag="upper", part=handle)
    result = rule_critic(kettle, [over_spout, over_both, over_lid, clear])
    assert result.decision.ranked_ids == (4, 3, 1, 2)  # nothing covered, then the lid only, then the spout
    assert audit_of(result, 1).covers == ("spout",) and audit_of(result, 2).covers == ("lid", "spout")
    assert "the hand above the spout (spout-like protrusion), to keep free" in audit_of(result, 1).reason
    off = rule_critic(kettle, [over_spout, over_both, over_lid, clear], RuleCriticConfig(cover_rule=False))
    assert off.decision.ranked_ids == (1, 2, 3, 4)  # by score alone: the rule is what reorders them
    with pytest.raises(ConfigError, match="RuleCriticConfig.cover_rule"):
        RuleCriticConfig(cover_rule="yes")  # type: ignore[arg-type]


def test_a_hand_nearer_a_part_to_keep_free_than_the_margin_ranks_after_one_that_keeps_it():
    kettle = parse_instruction("Pour water from the kettle.")
    handle = "handle-like protrusion"
    assert part_roles_by_label(kettle, [handle])[handle] == "grasp:handle"
    near = dataclasses.replace(desc(1, score=0.9, tilt=0, z=0.11, part=handle), keep_free_clearance_m=0.017,
                               predicted_hold=True, hold_margin=3.2, hold_limiting="torsion")
    far = dataclasses.replace(desc(2, score=0.6, tilt=70, z=0.08, part=handle), keep_free_clearance_m=0.084,
                              predicted_hold=True, hold_margin=3.1, hold_limiting="torsion")
    unmeasured = desc(3, score=0.5, tilt=70, z=0.08, part=handle)
    margin = RuleCriticConfig()
    assert margin.keep_free_margin_m == pytest.approx(0.02)  # on by default: the critic's TOP_MARGIN_M
    result = rule_critic(kettle, [near, far, unmeasured], margin)
    assert result.decision.ranked_ids == (2, 3, 1)  # no measured clearance is no reason to demote
    assert audit_of(result, 1).near_kept_free and not audit_of(result, 2).near_kept_free
    assert "17 mm from a part to keep free (less than keep_free_margin_m 20 mm)" in audit_of(result, 1).reason
    off = rule_critic(kettle, [near, far, unmeasured], RuleCriticConfig(keep_free_margin_m=0.0))
    assert off.decision.ranked_ids == (1, 2, 3)  # by score alone: the margin is what reorders them
    # the task's part comes first: a handle grasp near the lid still ranks before one on an unknown part
    other = dataclasses.replace(desc(4, score=0.95, tilt=70, z=0.08, part=None), keep_free_clearance_m=0.09)
    assert rule_critic(kettle, [near, other], margin).decision.ranked_ids == (1, 4)
    # a task-validity rule, so it comes before the hold verdict: a far grasp predicted to slip still ranks before a
    # near one predicted to hold
    slipping = dataclasses.replace(far, predicted_hold=False, hold_margin=0.7)
    assert rule_critic(kettle, [near, slipping], margin).decision.ranked_ids == (2, 1)
    with pytest.raises(ConfigError, match="keep_free_margin_m"):
        RuleCriticConfig(keep_free_margin_m=-0.01)
