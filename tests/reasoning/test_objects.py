"""Offline target selection by coarse shape and size."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tograsp.core.errors import InputError
from tograsp.reasoning.objects import ObjectSize, likelihood, plausibility, select_object
from tograsp.reasoning.parse import parse_instruction

KETTLE = parse_instruction("Pour water from the kettle.")
HAMMER = parse_instruction("Hammer a nail with the hammer.")


def test_a_kettle_sized_upright_object_wins_over_a_fork():
    sizes = [ObjectSize(1, "elongated", 0.01, 0.18), ObjectSize(2, "upright", 0.17, 0.16)]
    choice = select_object(KETTLE, sizes)
    assert choice.target_id == 2 and choice.scores[2] > 0.99 and choice.scores[1] < 0.01
    assert "candidate 2" in choice.reasoning
    assert select_object(HAMMER, [ObjectSize(1, "elongated", 0.03, 0.28), sizes[1]]).target_id == 1


def test_it_declines_when_nothing_fits_or_two_fit_alike():
    two_kettles = [ObjectSize(1, "upright", 0.18, 0.2), ObjectSize(2, "upright", 0.18, 0.2)]
    declined = select_object(KETTLE, two_kettles)
    assert declined.target_id is None and "no candidate clearly" in declined.reasoning
    assert declined.scores == {1: 0.5, 2: 0.5}
    tiny = select_object(KETTLE, [ObjectSize(1, "upright", 0.02, 0.03)])
    assert tiny.target_id is None
    with pytest.raises(InputError, match="at least one object candidate"):
        select_object(KETTLE, [])


@given(height=st.floats(0.0, 0.5), length=st.floats(0.0, 0.6), shape=st.sampled_from(["upright", "elongated"]))
def test_plausibility_is_a_score_and_peaks_inside_the_ranges(height, length, shape):
    value = plausibility("kettle", ObjectSize(1, shape, height, length))
    assert 0.0 <= value <= 1.0
    inside = plausibility("kettle", ObjectSize(1, "upright", 0.2, 0.2))
    assert inside == 1.0 and value <= inside
    assert plausibility("unicorn", ObjectSize(1, shape, height, length)) == 0.0


def test_the_widest_cross_section_tells_a_hammer_from_a_knife_of_its_length():
    hammer_sized = ObjectSize(1, "elongated", 0.025, 0.26, 0.10)  # a 10 cm head across a 26 cm tool
    knife_sized = ObjectSize(2, "elongated", 0.02, 0.26, 0.022)
    assert select_object(HAMMER, [hammer_sized, knife_sized]).target_id == 1
    without_width = [ObjectSize(1, "elongated", 0.025, 0.26), ObjectSize(2, "elongated", 0.02, 0.26)]
    assert select_object(HAMMER, without_width).target_id is None  # the same lengths and heights: no cue
    assert plausibility("knife", knife_sized) > 0.9 > 0.1 > plausibility("knife", hammer_sized)


def test_no_width_is_no_width_cue():
    size = ObjectSize(1, "elongated", 0.025, 0.28)
    assert plausibility("hammer", size) == plausibility("hammer", ObjectSize(1, "elongated", 0.025, 0.28, 0.1))
    upright = ObjectSize(1, "upright", 0.17, 0.16, 0.3)  # upright knowledge says nothing about the width
    assert plausibility("kettle", upright) == plausibility("kettle", ObjectSize(1, "upright", 0.17, 0.16))


KNIFE = parse_instruction("Cut the bread with the knife.")
SPOON = parse_instruction("Scoop the sugar with the spoon.")


def test_a_candidate_that_fits_another_object_better_counts_less_as_the_target():
    comb_sized = ObjectSize(1, "elongated", 0.012, 0.17, 0.036, 1.1)  # fits a knife's ranges, a comb's better
    knife_sized = ObjectSize(2, "elongated", 0.012, 0.30, 0.03, 1.3)  # longer than combs, forks and spoons
    assert plausibility("knife", comb_sized) == plausibility("knife", knife_sized) == 1.0
    choice = select_object(KNIFE, [comb_sized, knife_sized])
    assert choice.target_id == 2 and choice.scores[2] > 0.6 > choice.scores[1]
    assert likelihood("comb", comb_sized) > likelihood("knife", comb_sized)


def test_the_taper_tells_a_spoon_from_a_strip_of_its_size():
    strip = ObjectSize(1, "elongated", 0.01, 0.17, 0.03, 1.05)
    spoon = ObjectSize(2, "elongated", 0.01, 0.17, 0.03, 2.8)  # a 30 mm bowl on an 11 mm handle
    assert select_object(SPOON, [strip, spoon]).target_id == 2
    assert select_object(SPOON, [ObjectSize(1, "elongated", 0.01, 0.17, 0.03),
                                 ObjectSize(2, "elongated", 0.01, 0.17, 0.03)]).target_id is None  # no taper cue


@given(height=st.floats(0.0, 0.5), length=st.floats(0.0, 0.6), taper=st.floats(1.0, 20.0),
       target=st.sampled_from(["knife", "kettle", "spoon", "cup"]))
def test_the_choice_probabilities_sum_to_one_and_respect_the_floor(height, length, taper, target):
    task = parse_instruction({"knife": "Cut the bread with the knife.", "kettle": "Pour water from the kettle.",
                              "spoon": "Scoop the sugar with the spoon.", "cup": "Hang the cup on the rack."}[target])
    sizes = [ObjectSize(1, "elongated", height, length, 0.03, taper), ObjectSize(2, "upright", 0.1, 0.09)]
    choice = select_object(task, sizes)
    total = sum(choice.scores.values())
    assert total == 0.0 or abs(total - 1.0) < 1e-3
    if choice.target_id is not None:
        assert choice.scores[choice.target_id] >= 0.6
        assert plausibility(task.target_object, sizes[choice.target_id - 1]) >= 0.1


def test_size_likelihoods_are_the_reasoners_densities_and_rule_out_a_misfit_target():
    from tograsp.reasoning.knowledge import OBJECTS
    from tograsp.reasoning.objects import size_likelihoods

    kettle_sized = ObjectSize(2, "upright", 0.17, 0.16)
    densities = size_likelihoods("kettle", kettle_sized)
    assert set(densities) == set(OBJECTS)
    assert all(densities[name] == likelihood(name, kettle_sized) for name in OBJECTS)
    assert densities["kettle"] > densities["fork"]
    fork_sized = ObjectSize(1, "elongated", 0.01, 0.18)
    assert plausibility("kettle", fork_sized) < 0.1
    misfit = size_likelihoods("kettle", fork_sized)
    assert misfit["kettle"] == 0.0 and misfit["fork"] == likelihood("fork", fork_sized) > 0
    # the same candidate as a fork keeps its density: only the named target is ruled out
    assert size_likelihoods("fork", fork_sized)["fork"] == misfit["fork"]
