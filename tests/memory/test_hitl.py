"""Human-in-the-loop corrections: the object crop and the experience built from "part N is right"."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.memory.helpers import QUERY, FakeImage, FakeText, unit
from tograsp.core.errors import InputError
from tograsp.core.records import Candidates
from tograsp.memory.embedders import ColourShapeImageEmbedder, HashingTextEmbedder
from tograsp.memory.hitl import make_experience, object_crop


def scene() -> tuple[np.ndarray, np.ndarray]:
    """A 40 x 60 image with a coloured gradient and an L-shaped object mask."""
    v, u = np.mgrid[0:40, 0:60]
    rgb = np.stack([u * 4, v * 6, (u + v) % 200], axis=-1).astype(np.uint8)
    mask = np.zeros((40, 60), bool)
    mask[10:25, 20:24] = True
    mask[21:25, 24:35] = True
    return rgb, mask


def test_object_crop_is_the_bounding_box_plus_margin_on_white():
    rgb, mask = scene()
    crop = object_crop(rgb, mask, margin_px=3)
    assert crop.shape == (15 + 6, 15 + 6, 3) and crop.dtype == np.uint8
    inside = mask[7:28, 17:38]
    np.testing.assert_array_equal(crop[inside], rgb[7:28, 17:38][inside])  # the object's own pixels
    assert (crop[~inside] == 255).all()  # everything else white, margin included
    assert inside[3:-3, 3:-3].any(axis=0).all() and not inside[:3].any() and not inside[:, -3:].any()
    assert rgb[10, 20].tolist() != [255, 255, 255]
    no_margin = object_crop(rgb, mask, margin_px=0)
    assert no_margin.shape == (15, 15, 3)
    np.testing.assert_array_equal(no_margin, crop[3:-3, 3:-3])
    np.testing.assert_array_equal(rgb, scene()[0])  # the input is untouched


def test_object_crop_is_clipped_at_the_image_border():
    rgb, _ = scene()
    corner = np.zeros((40, 60), bool)
    corner[0:5, 55:60] = True
    crop = object_crop(rgb, corner, margin_px=8)
    assert crop.shape == (5 + 8, 5 + 8, 3)
    np.testing.assert_array_equal(crop[0:5, 8:13], rgb[0:5, 55:60])


def test_object_crop_rejects_bad_input():
    rgb, mask = scene()
    with pytest.raises(InputError, match="mask: expected a non-empty object mask, got an empty mask"):
        object_crop(rgb, np.zeros_like(mask))
    with pytest.raises(InputError, match="mask"):
        object_crop(rgb, mask[:20])
    with pytest.raises(InputError, match="dtype uint8"):
        object_crop(rgb.astype(float), mask)


@given(st.integers(0, 39), st.integers(0, 59), st.integers(1, 10), st.integers(1, 10), st.integers(0, 12))
def test_object_crop_keeps_exactly_the_object(top, left, height, width, margin):
    rgb, _ = scene()
    mask = np.zeros((40, 60), bool)
    mask[top:top + height, left:left + width] = True
    crop = object_crop(rgb, mask, margin_px=margin)
    h, w = mask[top:top + height, left:left + width].shape
    assert crop.shape[0] == min(top + h + margin, 40) - max(top - margin, 0)
    assert crop.shape[1] == min(left + w + margin, 60) - max(left - margin, 0)
    assert (rgb != 255).any(axis=-1).all()  # no white in the scene: every non-white crop pixel is the object's
    assert (crop != 255).any(axis=-1).sum() == mask.sum()


def parts(labels=("wide thick end", "narrow thin end"), first_id=1) -> Candidates:
    masks = np.zeros((len(labels), 40, 60), bool)
    for k in range(len(labels)):
        masks[k, 10 + k] = True
    return Candidates(masks, tuple(labels), np.ones(len(labels)), ("geometric-cues",) * len(labels),
                      first_id=first_id, kind="part")


def test_make_experience_takes_the_chosen_candidates_label_as_cue():
    rgb, mask = scene()
    text, image = FakeText(vectors={"Sweep the table": unit(0.3)}), FakeImage(vector=unit(0.6))
    e = make_experience("Sweep the table", "sweep", "hammer", parts(first_id=5), 6, rgb, mask, "elongated", 4.2,
                        text, image, reasoning="grip the head", part_role="avoid", source="oracle:simulator")
    assert e.part_cue == "narrow thin end"  # candidate 6 of first_id 5 is the second one
    assert (e.instruction, e.action, e.target_object) == ("Sweep the table", "sweep", "hammer")
    assert (e.part_role, e.object_shape, e.elongation) == ("avoid", "elongated", 4.2)
    assert (e.reasoning, e.source) == ("grip the head", "oracle:simulator")
    assert (e.text_embedder, e.image_embedder) == ("fake-text", "fake-image")
    np.testing.assert_array_equal(e.text_embedding, unit(0.3))
    np.testing.assert_array_equal(e.image_embedding, unit(0.6))
    assert text.calls == [["Sweep the table"]] and image.calls == 1
    default = make_experience("Sweep the table", "sweep", "hammer", parts(), 1, rgb, mask, "elongated", 4.2,
                              FakeText(), FakeImage())
    assert default.part_cue == "wide thick end" and default.part_role == "grasp" and default.source == "human"
    np.testing.assert_array_equal(default.text_embedding, QUERY)


@pytest.mark.parametrize("chosen", [0, 3, -1, 99])
def test_make_experience_rejects_an_id_that_is_not_a_candidate(chosen):
    rgb, mask = scene()
    with pytest.raises(InputError, match=rf"candidate_id: expected one of \[1, 2\], got {chosen}"):
        make_experience("x", "", "hammer", parts(), chosen, rgb, mask, "elongated", 4.0, FakeText(), FakeImage())


def test_make_experience_validates_the_record():
    rgb, mask = scene()
    with pytest.raises(InputError, match="Experience.object_shape"):
        make_experience("x", "", "hammer", parts(), 1, rgb, mask, "round", 4.0, FakeText(), FakeImage())
    with pytest.raises(InputError, match="Experience.instruction"):
        make_experience("", "", "hammer", parts(), 1, rgb, mask, "elongated", 4.0, FakeText(), FakeImage())


def test_a_correction_with_real_embedders_is_stored_and_recalled(backend):
    from tograsp.memory.retrieval import Recaller

    rgb, mask = scene()
    text, image = HashingTextEmbedder(), ColourShapeImageEmbedder()
    e = make_experience("Sweep the table", "sweep", "hammer", parts(), 1, rgb, mask, "elongated", 4.0, text, image)
    np.testing.assert_array_equal(e.image_embedding, image.embed(rgb, mask))
    with backend.open("m") as store:  # SQLite and PostgreSQL
        store.add(e, object_crop(rgb, mask))
        assert store.image_path(e.experience_id) is not None
        r = Recaller(store, text, image).recall("sweep the table!", "hammer", rgb, mask, "elongated", 4.0)
    assert r.level == "instance" and r.activated and r.experience.part_cue == "wide thick end"
    assert r.text_similarity == pytest.approx(1.0) and r.image_similarity == pytest.approx(1.0)
