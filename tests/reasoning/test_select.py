"""Fine-stage selection of the task region among labelled part candidates (Hi-RAGrasp 2.2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tograsp.core.records import Candidates, TaskSpec
from tograsp.reasoning.knowledge import ACTIONS, OBJECTS, label_is_part, label_word_part, only_untouched, part_cue
from tograsp.reasoning.parse import parse_instruction
from tograsp.reasoning.select import (
    PartSelection,
    label_matches,
    part_roles_by_label,
    select_task_region,
    select_with_exemplar,
)

CONTAINER = ("lower body", "upper body", "top", "handle-like protrusion", "spout-like protrusion")
TOOL = ("narrow thick end", "wide thin end")


def parts(labels, first_id=1, size=8):
    """Candidates with one disjoint row band per label on a size x size image."""
    masks = np.zeros((len(labels), size, size), bool)
    for k in range(len(labels)):
        masks[k, k % size, :] = True
    return Candidates(masks, tuple(labels), np.ones(len(labels)), ("test",) * len(labels), first_id=first_id,
                      kind="part")


def ids_of(candidates, *labels):
    return tuple(int(i) for i, label in zip(candidates.ids, candidates.labels, strict=True) if label in labels)


# ---------------------------------------------------------------------------------------- label_matches


@pytest.mark.parametrize(("label", "cue", "expected"), [
    ("narrow thick end", "thick end", True),
    ("narrow thick end", "narrow end", True),
    ("wide thin end", "thick end", False),
    ("lower body", "body", True),
    ("upper body", "body", True),
    ("top", "body", False),
    ("handle-like protrusion", "handle-like protrusion", True),
    ("spout-like protrusion", "handle-like protrusion", False),
    ("Lower Body", "BODY", True),  # case-insensitive
    ("bodywork", "body", False),  # whole words, not substrings
    ("thick", "thick end", False),  # every word of the cue is needed
])
def test_label_matches(label, cue, expected):
    assert label_matches(label, cue) is expected


# ---------------------------------------------------------------------------------------- selection


def test_kettle_pour_takes_the_handle_and_avoids_spout_and_top():
    task = parse_instruction("Pour water from the kettle.")
    cands = parts(CONTAINER)
    sel = select_task_region(task, cands)
    assert isinstance(sel, PartSelection)
    assert sel.grasp_ids == ids_of(cands, "handle-like protrusion") == (4,)
    assert sel.region_ids == sel.grasp_ids
    assert set(sel.avoid_ids) == set(ids_of(cands, "spout-like protrusion", "top"))
    assert sel.fallback_reason is None
    assert sel.source == "rule"
    assert "handle" in sel.reasoning and "kettle" in sel.reasoning


def test_a_kettle_handle_arching_over_the_lid_is_taken_and_the_lid_kept_free():
    task = parse_instruction("Pour water from the kettle.")
    cands = parts(("lower body", "upper body", "top", "arched handle-like protrusion", "spout-like protrusion"))
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == ids_of(cands, "arched handle-like protrusion") == (4,)
    assert set(sel.avoid_ids) == set(ids_of(cands, "top", "spout-like protrusion"))  # the arch is not the lid
    assert sel.fallback_reason is None


def test_a_pot_takes_either_of_its_paired_side_handles_but_never_a_spout():
    task = parse_instruction("Pour the soup from the pot.")
    labels = ("lower body", "upper body", "top", "paired handle-like protrusion", "paired handle-like protrusion",
              "spout-like protrusion")
    cands = parts(labels)
    sel = select_task_region(task, cands)
    assert task.target_object == "pot"
    assert sel.grasp_ids == sel.region_ids == (4, 5)  # both: the grasp proposer picks the one it can reach


def test_a_frying_pans_cooking_surface_is_the_inside_seen_through_the_rim():
    assert label_matches("inside", part_cue("frying pan", "surface"))
    assert not label_matches("top", part_cue("frying pan", "surface"))
    task = TaskSpec("hand me the frying pan", "hand over", "frying pan", ("handle",), ("surface",), "", "vlm:test")
    cands = parts(("lower body", "top", "inside", "handle-like protrusion"))
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == (4,) and sel.avoid_ids == (3,)


@pytest.mark.parametrize(("obj", "part", "label", "expected"), [
    ("kettle", "handle", "handle-like protrusion", True),
    ("kettle", "handle", "arched handle-like protrusion", True),
    ("kettle", "handle", "flat handle-like protrusion", False),  # a kettle's flat protrusion is its spout
    ("kettle", "spout", "flat handle-like protrusion", True),
    ("kettle", "spout", "spout-like protrusion", True),
    ("pot", "handle", "paired flat handle-like protrusion", True),  # a pot's lugs are flat bars: still handles
    ("mug", "handle", "flat handle-like protrusion", True),
    ("mug", "body", "lower body", True),
    ("mug", "handle", "lower body", False),
    ("no such object", "handle", "handle-like protrusion", False),
    ("mug", "no such part", "handle-like protrusion", False),
])
def test_label_is_part_reads_the_objects_own_label_words_first(obj, part, label, expected):
    assert label_is_part(obj, part, label) is expected


def test_label_word_part_names_the_part_an_objects_label_word_reads_as():
    assert label_word_part("kettle", "flat handle-like protrusion") == "spout"
    assert label_word_part("kettle", "Flat Handle-like Protrusion") == "spout"  # words, case-insensitive
    assert label_word_part("kettle", "handle-like protrusion") is None
    assert label_word_part("kettle", "flatter handle-like protrusion") is None  # whole words only
    assert label_word_part("pot", "paired flat handle-like protrusion") is None  # a pot has no such word
    assert label_word_part("no such object", "flat handle-like protrusion") is None


def test_a_kettles_flat_protrusion_is_kept_free_as_its_spout_never_taken_as_its_handle():
    task = parse_instruction("Pour water from the kettle.")
    cands = parts(("lower body", "upper body", "top", "flat handle-like protrusion"))
    sel = select_task_region(task, cands)
    assert not sel.grasp_ids and sel.fallback_reason is not None  # no handle in sight
    assert ids_of(cands, "flat handle-like protrusion")[0] in sel.avoid_ids
    assert part_roles_by_label(task, cands.labels)["flat handle-like protrusion"] == "avoid:spout"
    with_handle = parts(("lower body", "top", "flat handle-like protrusion", "handle-like protrusion"))
    sel = select_task_region(task, with_handle)
    assert sel.grasp_ids == ids_of(with_handle, "handle-like protrusion")


def test_travel_mug_pour_takes_the_lower_body_only():
    task = parse_instruction("Pour water from the travel mug.")
    cands = parts(("lower body", "upper body", "top"))
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == ids_of(cands, "lower body")
    assert ids_of(cands, "upper body")[0] not in sel.region_ids
    assert sel.avoid_ids == ids_of(cands, "top")  # opening and lid share the "top" cue
    assert sel.fallback_reason is None


def test_travel_mug_pour_falls_back_to_the_upper_body_when_it_is_the_only_body():
    task = parse_instruction("Pour water from the travel mug.")
    cands = parts(("top", "upper body"))
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == ids_of(cands, "upper body") == (2,)
    assert sel.avoid_ids == (1,)
    assert sel.fallback_reason is None


def test_hanging_takes_the_upper_body_too_its_rim_is_only_kept_untouched():
    task = parse_instruction("Hang the cup on the rack by its handle.")
    cands = parts(CONTAINER[:4])
    sel = select_task_region(task, cands)
    # the rim may not be touched, but the hand may pass beside it: the upper body stays in the region
    assert sel.grasp_ids == ids_of(cands, "lower body", "upper body")
    assert set(sel.avoid_ids) == set(ids_of(cands, "top", "handle-like protrusion"))


def test_upper_body_is_kept_when_the_task_does_not_need_a_side_approach():
    task = parse_instruction("pick up the box")
    cands = parts(("lower body", "upper body", "top"))
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == ids_of(cands, "lower body", "upper body")
    assert sel.avoid_ids == ()


def test_knife_cut_takes_the_thick_end_and_avoids_the_thin_end():
    task = parse_instruction("Cut with the knife")
    cands = parts(TOOL[::-1])  # order does not matter
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == ids_of(cands, "narrow thick end") == (2,)
    assert sel.avoid_ids == ids_of(cands, "wide thin end") == (1,)


@pytest.mark.parametrize(("sentence", "wanted", "avoided"), [
    ("Hammer a nail with the hammer.", "narrow thick end", "wide thin end"),
    ("Use a brush to brush some oil", "narrow thick end", "wide thin end"),
])
def test_tools_held_by_the_narrow_end(sentence, wanted, avoided):
    cands = parts(TOOL)
    sel = select_task_region(parse_instruction(sentence), cands)
    assert sel.grasp_ids == ids_of(cands, wanted)
    assert sel.avoid_ids == ids_of(cands, avoided)


def test_sweep_with_a_hammer_takes_the_wide_end():
    cands = parts(TOOL)
    sel = select_task_region(parse_instruction("Sweep the hammer across the table"), cands)
    assert sel.grasp_ids == ids_of(cands, "wide thin end")
    assert sel.avoid_ids == ()


def test_ids_follow_first_id():
    task = parse_instruction("Pour water from the kettle.")
    cands = parts(CONTAINER, first_id=10)
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == (13,)
    assert set(sel.avoid_ids) == {12, 14}


def test_second_preferred_part_is_used_when_the_first_is_hidden():
    task = parse_instruction("Pour water from the mug.")  # handle first, then body
    assert task.grasp_parts[:2] == ("handle", "body")
    with_handle = parts(("lower body", "top", "handle-like protrusion"))
    without = parts(("lower body", "top"))
    assert select_task_region(task, with_handle).grasp_ids == (3,)
    sel = select_task_region(task, without)
    assert sel.grasp_ids == (1,) and sel.fallback_reason is None


def test_no_candidate_with_the_grasp_cue_falls_back_to_the_object_minus_avoided_parts():
    task = parse_instruction("Pour water from the kettle.")  # the handle is the only grasp part
    cands = parts(("lower body", "top", "spout-like protrusion", "upper body"))
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == ()
    assert set(sel.avoid_ids) == {2, 3}
    assert sel.region_ids == (1, 4)
    assert sel.fallback_reason is not None and sel.fallback_reason == sel.reasoning
    assert "handle" in sel.fallback_reason


def test_fallback_without_avoided_parts_is_the_whole_object():
    task = parse_instruction("Hammer a nail with the hammer.")
    cands = parts(("lower body", "upper body", "top"))  # a hammer read as upright: no "end" cues
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == () and sel.avoid_ids == ()
    assert sel.region_ids == (1, 2, 3)
    assert sel.fallback_reason


def test_no_candidates_at_all_is_an_empty_fallback():
    task = parse_instruction("Cut with the knife")
    empty = Candidates(np.zeros((0, 8, 8), bool), (), np.zeros(0), (), kind="part")
    sel = select_task_region(task, empty)
    assert sel.grasp_ids == sel.avoid_ids == sel.region_ids == ()
    assert sel.fallback_reason


def test_object_outside_the_knowledge_falls_back():
    task = TaskSpec("pour from the samovar", "pour", "samovar", ("body",), ("opening",), "", "vlm:test")
    cands = parts(("lower body", "top"))
    sel = select_task_region(task, cands)
    assert sel.grasp_ids == () and sel.region_ids == (1, 2)
    assert sel.fallback_reason


# ---------------------------------------------------------------------------------------- roles


def test_part_roles_by_label_for_a_kettle_pour():
    task = parse_instruction("Pour water from the kettle.")
    roles = part_roles_by_label(task, list(CONTAINER))
    assert roles == {"lower body": "other", "upper body": "other", "top": "avoid:lid",
                     "handle-like protrusion": "grasp:handle", "spout-like protrusion": "avoid:spout"}


def test_part_roles_first_match_wins_and_grasp_beats_avoid():
    # "opening" and "lid" share the "top" cue: the first avoided part names the role
    task = parse_instruction("Pour water from the travel mug.")
    assert part_roles_by_label(task, ("top",)) == {"top": "avoid:opening"}
    # a part that is both taken and listed to avoid cannot occur (TaskSpec forbids it), but a
    # cue shared by a grasp part and an avoided part resolves to the grasp part
    task = TaskSpec("comb", "comb", "comb", ("grip",), ("handle",), "", "test")  # both "narrow end"
    assert part_roles_by_label(task, ("narrow thin end",)) == {"narrow thin end": "grasp:grip"}


def test_part_roles_of_unknown_labels_are_other():
    task = parse_instruction("Cut with the knife")
    assert part_roles_by_label(task, ["part 3", "lower body"]) == {"part 3": "other", "lower body": "other"}
    assert part_roles_by_label(task, []) == {}


# ---------------------------------------------------------------------------------------- properties

_LABELS = CONTAINER + TOOL + ("part 1", "upper thick end", "arched handle-like protrusion",
                               "paired handle-like protrusion", "inside")


@given(obj=st.sampled_from(sorted(OBJECTS)),
       sentence=st.sampled_from(["Pour water from the {}.", "Hammer a nail with the {}.", "Cut with the {}",
                                 "Hang the {} up", "pick up the {}", "Sweep the {} across the table"]),
       labels=st.lists(st.sampled_from(_LABELS), max_size=7), first_id=st.integers(0, 5))
def test_selection_invariants(obj, sentence, labels, first_id):
    task = parse_instruction(sentence.format(obj))
    cands = parts(labels, first_id=first_id)
    sel = select_task_region(task, cands)
    all_ids = {int(i) for i in cands.ids}
    assert set(sel.grasp_ids) <= all_ids and set(sel.avoid_ids) <= all_ids and set(sel.region_ids) <= all_ids
    assert not set(sel.region_ids) & set(sel.avoid_ids)
    assert not set(sel.grasp_ids) & set(sel.avoid_ids)
    roles = part_roles_by_label(task, labels)
    # the avoided candidates are exactly those whose label carries an avoided part's cue
    assert set(sel.avoid_ids) == {i for i, lab in zip(cands.ids, labels, strict=True)
                                  if roles[lab].startswith("avoid:")}
    if sel.grasp_ids:
        assert sel.fallback_reason is None and sel.region_ids == sel.grasp_ids
        cues = [part_cue(task.target_object, p) for p in task.grasp_parts]
        for i in sel.grasp_ids:
            assert any(c is not None and label_matches(cands.labels[i - first_id], c) for c in cues)
        chosen = [cands.labels[i - first_id] for i in sel.grasp_ids]
        tops = [p for p in task.avoid_parts if part_cue(task.target_object, p) == "top"]
        top_kept_clear = not only_untouched(task.action, task.target_object, tops)  # hanging's rim: untouched only
        if (ACTIONS[task.action].approach_for(task.target_object) == "side" and top_kept_clear
                and any("upper" in c for c in chosen)):
            assert all("upper" in c.split() for c in chosen)  # upper ones only when nothing else carries the cue
    else:
        assert sel.fallback_reason
        assert set(sel.region_ids) == all_ids - set(sel.avoid_ids)


# ---------------------------------------------------------------------------------------- exemplar-aligned


def test_exemplar_cue_overrides_the_rule_and_keeps_its_avoided_parts():
    task = parse_instruction("Hammer a nail with the hammer.")  # the rule: grasp the narrow end, avoid the wide
    cands = parts(("wide thin end", "narrow thick end"))
    assert select_task_region(task, cands).grasp_ids == (2,)
    sel = select_with_exemplar(task, cands, "wide thin end", "grasp", "experience:abcd1234", "the person said so")
    assert sel.grasp_ids == sel.region_ids == (1,)
    assert sel.avoid_ids == ()  # the rule avoided the wide end, but the person chose it
    assert sel.source == "experience:abcd1234" and sel.fallback_reason is None
    assert "corrected exemplar" in sel.reasoning and "wide thin end" in sel.reasoning
    assert sel.reasoning.endswith("the person said so")
    kettle = parse_instruction("Pour water from the kettle.")
    sel = select_with_exemplar(kettle, parts(CONTAINER), "lower body", "grasp", "experience:x")
    assert sel.grasp_ids == (1,) and set(sel.avoid_ids) == {3, 5}  # the task's spout and lid stay free


def test_exemplar_cue_transfers_across_ids_and_matches_every_carrier():
    task = parse_instruction("Pour water from the mug.")
    cands = parts(("top", "upper body", "lower body"), first_id=7)
    sel = select_with_exemplar(task, cands, "body", "grasp", "experience:x")
    assert sel.grasp_ids == (8, 9) and sel.region_ids == (8, 9) and sel.avoid_ids == (7,)


def test_exemplar_without_a_task():
    cands = parts(TOOL)
    sel = select_with_exemplar(None, cands, "narrow thick end", "grasp", "experience:x")
    assert sel.grasp_ids == sel.region_ids == (1,) and sel.avoid_ids == () and sel.fallback_reason is None
    sel = select_with_exemplar(None, cands, "wide thin end", "avoid", "experience:x")
    assert sel.avoid_ids == (2,) and sel.region_ids == (1,) and sel.grasp_ids == ()
    sel = select_with_exemplar(None, cands, "handle-like protrusion", "grasp", "experience:x")
    assert sel.region_ids == (1, 2) and sel.grasp_ids == () and sel.source == "experience:x"
    assert "handle-like protrusion" in sel.fallback_reason


def test_exemplar_cue_not_visible_falls_back_to_the_rule_and_says_so():
    task = parse_instruction("Cut with the knife")
    cands = parts(TOOL)
    rule = select_task_region(task, cands)
    sel = select_with_exemplar(task, cands, "handle-like protrusion", "grasp", "experience:x")
    assert (sel.grasp_ids, sel.avoid_ids, sel.region_ids) == (rule.grasp_ids, rule.avoid_ids, rule.region_ids)
    assert sel.source == "rule"  # who chose in the end
    assert sel.fallback_reason.startswith("no part candidate carries the experience's cue 'handle-like protrusion'")
    assert rule.reasoning in sel.reasoning


def test_exemplar_part_to_keep_free():
    task = parse_instruction("pick up the box")
    cands = parts(("lower body", "upper body", "top"))
    sel = select_with_exemplar(task, cands, "top", "avoid", "experience:x", "the lid comes off")
    assert sel.avoid_ids == (3,) and sel.region_ids == (1, 2) and sel.grasp_ids == ()
    assert sel.fallback_reason is None and "keep the top ([3]) free" in sel.reasoning


def test_exemplar_part_to_keep_free_still_keeps_the_tasks_avoided_parts_free():
    task = parse_instruction("Pour water from the kettle.")
    cands = parts(CONTAINER)
    rule = select_task_region(task, cands)  # avoids the top (3) and the spout (5)
    sel = select_with_exemplar(task, cands, "lower body", "avoid", "experience:x")
    assert 1 in sel.avoid_ids and 1 not in sel.region_ids
    assert set(rule.avoid_ids) <= set(sel.avoid_ids)
    assert not set(sel.region_ids) & set(rule.avoid_ids)


def test_exemplar_avoiding_every_candidate_records_a_fallback():
    cands = parts(("lower body", "upper body"))
    sel = select_with_exemplar(None, cands, "body", "avoid", "experience:x")
    assert sel.region_ids == (1, 2)  # nothing else left: the whole object
    assert sel.fallback_reason


@given(obj=st.sampled_from(sorted(OBJECTS)),
       sentence=st.sampled_from(["Pour water from the {}.", "Hammer a nail with the {}.", "Cut with the {}",
                                 "Sweep the {} across the table", None]),
       labels=st.lists(st.sampled_from(_LABELS), max_size=7), cue=st.sampled_from(_LABELS + ("body", "thick end")),
       first_id=st.integers(0, 5))
def test_exemplar_selection_invariants(obj, sentence, labels, cue, first_id):
    task = None if sentence is None else parse_instruction(sentence.format(obj))
    cands = parts(labels, first_id=first_id)
    sel = select_with_exemplar(task, cands, cue, "grasp", "experience:e")
    all_ids = {int(i) for i in cands.ids}
    carriers = {i for i, lab in zip(cands.ids, labels, strict=True) if label_matches(lab, cue)}
    assert set(sel.grasp_ids) <= all_ids and set(sel.avoid_ids) <= all_ids and set(sel.region_ids) <= all_ids
    assert not set(sel.region_ids) & set(sel.avoid_ids)
    if carriers:
        assert set(sel.grasp_ids) == set(sel.region_ids) == carriers
        assert sel.source == "experience:e" and sel.fallback_reason is None
        if task is not None:
            assert set(sel.avoid_ids) == set(select_task_region(task, cands).avoid_ids) - carriers
    else:
        assert sel.fallback_reason and cue in sel.fallback_reason
        if task is not None:
            assert sel.region_ids == select_task_region(task, cands).region_ids
        else:
            assert set(sel.region_ids) == all_ids
