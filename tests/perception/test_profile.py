"""The footprint profile of an object: widths and heights slice by slice along its length."""

from __future__ import annotations

import numpy as np
import pytest

from tests.grasping.scenes import Box, look_at, render
from tograsp.core.errors import InputError
from tograsp.perception.profile import ShapeProfile, profile_distance, shape_profile
from tograsp.perception.tabletop import segment_tabletop

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
T = look_at([0.0, -0.35, 0.5], [0.0, 0.0, 0.0])


def _tool(along_y: bool = False, head_half_width: float = 0.03):
    """A tool lying flat: a handle 12 x 2 x 2 cm and a head 6 cm long, ``2 * head_half_width`` wide and 3 cm tall,
    along x (or, turned a quarter on the table, along y); its mask and the observation."""
    handle_centre, handle_half = (-0.03, 0.0, 0.01), (0.06, 0.01, 0.01)
    head_centre, head_half = (0.06, 0.0, 0.015), (0.03, head_half_width, 0.015)
    if along_y:
        handle_centre, head_centre = (0.0, -0.03, 0.01), (0.0, 0.06, 0.015)
        handle_half, head_half = (0.01, 0.06, 0.01), (head_half_width, 0.03, 0.015)
    obs = render([Box(handle_centre, handle_half), Box(head_centre, head_half)], T, K)
    return obs, segment_tabletop(obs).objects.masks[0]


@pytest.fixture(scope="module")
def tool():
    return _tool()


def test_the_profile_follows_the_tool_slice_by_slice(tool):
    obs, mask = tool
    profile = shape_profile(obs, mask, 0.0, bins=9)
    assert profile.bins == 9 and profile.length_m == pytest.approx(0.18, abs=0.01)
    # the head's end is wide and tall, the handle's narrow and low, whichever end the axis starts from
    widths, heights = profile.widths_m, profile.heights_m
    if widths[0] > widths[-1]:
        widths, heights = widths[::-1], heights[::-1]
    assert widths[0] == pytest.approx(0.02, abs=0.005) and widths[-1] == pytest.approx(0.06, abs=0.008)
    assert heights[0] == pytest.approx(0.02, abs=0.003) and heights[-1] == pytest.approx(0.03, abs=0.003)
    assert (np.diff(widths[3:]) > -0.005).all()


def test_heights_are_measured_above_the_table(tool):
    obs, mask = tool
    low = shape_profile(obs, mask, -0.01)
    assert low.heights_m == pytest.approx(shape_profile(obs, mask, 0.0).heights_m + 0.01, abs=1e-6)


def test_a_tool_turned_on_the_table_keeps_its_profile(tool):
    obs, mask = tool
    turned_obs, turned_mask = _tool(along_y=True)
    a, b = shape_profile(obs, mask, 0.0), shape_profile(turned_obs, turned_mask, 0.0)
    assert profile_distance(a, b) < 0.004
    wider_obs, wider_mask = _tool(head_half_width=0.045)
    assert profile_distance(a, shape_profile(wider_obs, wider_mask, 0.0)) > 2 * profile_distance(a, b)


def test_the_distance_takes_either_end_first_and_counts_the_length():
    a = ShapeProfile(0.2, np.array([0.01, 0.02, 0.04]), np.array([0.01, 0.01, 0.02]))
    flipped = ShapeProfile(0.2, a.widths_m[::-1], a.heights_m[::-1])
    assert profile_distance(a, flipped) == pytest.approx(0.0)
    longer = ShapeProfile(0.23, a.widths_m, a.heights_m)
    assert profile_distance(a, longer) == pytest.approx(0.03 / np.sqrt(3))
    wider = ShapeProfile(0.2, a.widths_m + 0.003, a.heights_m)
    assert profile_distance(a, wider) == pytest.approx(0.003)
    with pytest.raises(InputError, match="same number of slices"):
        profile_distance(a, ShapeProfile(0.2, np.ones(4) * 0.01, np.ones(4) * 0.01))


def test_the_vector_round_trips_and_bad_ones_are_refused():
    a = ShapeProfile(0.2, np.array([0.01, 0.02]), np.array([0.005, 0.01]))
    v = a.as_vector()
    assert v.dtype == np.float32 and v.shape == (5,)
    back = ShapeProfile.from_vector(v)
    assert back.length_m == pytest.approx(0.2) and back.widths_m == pytest.approx(a.widths_m)
    with pytest.raises(InputError, match="B widths"):
        ShapeProfile.from_vector(np.ones(4))
    with pytest.raises(InputError, match="length"):
        ShapeProfile(0.0, np.ones(2), np.ones(2))
    with pytest.raises(InputError, match="negative"):
        ShapeProfile(0.1, np.array([0.01, -0.01]), np.ones(2))


def test_too_little_depth_or_bad_bins_are_refused(tool):
    obs, mask = tool
    tiny = np.zeros_like(mask)
    tiny[np.argwhere(mask)[:5].T[0], np.argwhere(mask)[:5].T[1]] = True
    with pytest.raises(InputError, match="valid depth"):
        shape_profile(obs, tiny, 0.0)
    with pytest.raises(InputError, match="bins"):
        shape_profile(obs, mask, 0.0, bins=0)
