"""Offline target selection by coarse shape and size."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tograsp.core.errors import InputError
from tograsp.reasoning.objects import ObjectSize, plausibility, select_object
from tograsp.reasoning.parse import parse_instruction

KETTLE = parse_instruction("Pour water from the kettle.")
HAMMER = parse_instruction("Hammer a nail with the hammer.")


def test_a_kettle_sized_upright_object_wins_over_a_fork():
    sizes = [ObjectSize(1, "elongated", 0.01, 0.18), ObjectSize(2, "upright", 0.17, 0.16)]
    choice = select_object(KETTLE, sizes)
    assert choice.target_id == 2 and choice.scores[2] == 1.0 and choice.scores[1] < 0.1
    assert "candidate 2" in choice.reasoning
    assert select_object(HAMMER, [ObjectSize(1, "elongated", 0.03, 0.28), sizes[1]]).target_id == 1


def test_it_declines_when_nothing_fits_or_two_fit_alike():
    two_kettles = [ObjectSize(1, "upright", 0.17, 0.16), ObjectSize(2, "upright", 0.18, 0.2)]
    declined = select_object(KETTLE, two_kettles)
    assert declined.target_id is None and "no candidate clearly" in declined.reasoning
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
