"""GHS slices and Set-of-Marks drawing on hand-made masks."""

from __future__ import annotations

import numpy as np
import pytest

from tograsp.core.errors import InputError
from tograsp.core.records import Candidates
from tograsp.perception.ghs import ghs_parts, principal_axis
from tograsp.perception.marks import draw_marks, mark_anchor, whiten_background


def _bar(angle_deg: float, length: float = 120, width: float = 14, size=(200, 240)) -> np.ndarray:
    h, w = size
    v, u = np.mgrid[0:h, 0:w]
    c = np.array([w / 2, h / 2])
    d = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    rel = np.stack([u - c[0], v - c[1]], axis=-1)
    along, across = rel @ d, rel @ np.array([-d[1], d[0]])
    return (np.abs(along) <= length / 2) & (np.abs(across) <= width / 2)


@pytest.mark.parametrize("angle", [0.0, 30.0, 100.0])
def test_principal_axis_follows_the_bar(angle):
    _, axis = principal_axis(_bar(angle))
    expected = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    assert abs(axis @ expected) > 0.999


@pytest.mark.parametrize("slices", [1, 3, 5])
def test_ghs_slices_partition_the_mask_into_equal_lengths(slices):
    mask = _bar(30.0)
    parts = ghs_parts(mask, slices)
    assert len(parts) == slices and parts.ids.tolist() == list(range(1, slices + 1))
    assert parts.kind == "part" and set(parts.methods) == {"ghs"}
    np.testing.assert_array_equal(parts.masks.any(axis=0), mask)
    assert parts.masks.sum(axis=0).max() == 1  # disjoint
    sizes = parts.masks.sum(axis=(1, 2))
    assert sizes.max() - sizes.min() <= 0.1 * sizes.mean()  # equal slices of a uniform bar
    centroid, axis = principal_axis(mask)
    along = [((np.argwhere(m)[:, ::-1] - centroid) @ axis).mean() for m in parts.masks]
    assert np.all(np.diff(along) > 0)  # numbered along the axis


def test_ghs_bad_input():
    with pytest.raises(InputError, match="M >= 1"):
        ghs_parts(_bar(0.0), 0)
    with pytest.raises(InputError, match="at least 2"):
        ghs_parts(np.zeros((10, 10), bool))


def test_anchor_is_inside_a_concave_mask_and_marks_are_drawn():
    u_shape = np.zeros((100, 100), bool)
    u_shape[20:80, 20:35] = True
    u_shape[20:80, 65:80] = True
    u_shape[65:80, 20:80] = True
    u, v = mark_anchor(u_shape)
    assert u_shape[v, u]  # the centroid (50, 55) is outside the U
    rgb = np.full((100, 100, 3), 100, np.uint8)
    bar = np.zeros((100, 100), bool)
    bar[5:12, 40:60] = True
    cands = Candidates(np.stack([u_shape, bar]), ("a", "b"), np.ones(2), ("test", "test"), first_id=3)
    drawn = draw_marks(rgb, cands)
    changed = np.any(drawn != rgb, axis=2)
    assert changed[u_shape].mean() > 0.9 and changed[bar].mean() > 0.9
    far = np.ones((100, 100), bool)
    far[:85, :85] = False
    assert not changed[far].any()
    white = whiten_background(rgb, u_shape)
    assert (white[~u_shape] == 255).all() and (white[u_shape] == 100).all()
    with pytest.raises(InputError, match="image's size"):
        draw_marks(np.zeros((50, 50, 3), np.uint8), cands)


def test_zoomed_marks_enlarge_the_crop_and_reject_a_bad_one():
    import numpy as np
    import pytest

    from tograsp.core.errors import InputError
    from tograsp.core.records import Candidates
    from tograsp.perception.marks import draw_marks_zoomed

    rgb = np.full((120, 160, 3), 200, np.uint8)
    masks = np.zeros((2, 120, 160), bool)
    masks[0, 50:60, 70:80] = True
    masks[1, 60:70, 70:80] = True
    parts = Candidates(masks, ("a", "b"), np.ones(2), ("test", "test"))
    out = draw_marks_zoomed(rgb, parts, (60, 45, 100, 75))
    assert out.shape == rgb.shape and out.dtype == np.uint8
    tinted = np.any(out != 200, axis=2)
    assert tinted.sum() > 4 * np.any(masks, axis=0).sum()  # the 40x30 crop is shown 4x larger
    with pytest.raises(InputError, match="inside the 160x120 image"):
        draw_marks_zoomed(rgb, parts, (100, 45, 60, 75))
