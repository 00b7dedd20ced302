"""Stage records: TaskSpec, Candidates, Descriptor, Decision, SceneGroundTruth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tograsp.core.errors import InputError
from tograsp.core.records import Candidates, Decision, Descriptor, SceneGroundTruth, TaskSpec


def test_task_spec_validation():
    spec = TaskSpec("pour water from the travel mug", "pour", "travel mug", ["body"], ("opening", "lid"),
                    source="rule", confidence=0.8)
    assert spec.grasp_parts == ("body",)
    with pytest.raises(InputError, match="disjoint"):
        TaskSpec("x", "pour", "mug", ("body",), ("body",))
    with pytest.raises(InputError, match="not one string"):
        TaskSpec("x", "pour", "mug", "handle")
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        TaskSpec("x", "pour", "mug", confidence=1.5)
    with pytest.raises(InputError, match="non-empty"):
        TaskSpec("x", "", "mug")


def _candidates(n: int = 3, first_id: int = 1) -> Candidates:
    masks = np.zeros((n, 4, 5), bool)
    for i in range(n):
        masks[i, i % 4] = True
    return Candidates(masks, tuple(f"part {i}" for i in range(n)), np.linspace(0.2, 0.9, n), ("ghs",) * n,
                      first_id=first_id)


def test_candidates_ids_are_consecutive_and_lookup_checks_them():
    cands = _candidates(3, first_id=1)
    assert cands.ids.tolist() == [1, 2, 3]
    assert cands.mask_of(2)[1].all()
    with pytest.raises(InputError, match=r"one of \[1, 2, 3\]"):
        cands.index_of(4)
    with pytest.raises(InputError, match=r"one of \[1, 2, 3\]"):
        cands.index_of(0)


def test_candidates_validation():
    masks = np.zeros((2, 4, 5), bool)
    with pytest.raises(InputError, match="2 entries each"):
        Candidates(masks, ("a",), np.ones(2) / 2, ("m", "m"))
    with pytest.raises(InputError, match="bool array"):
        Candidates(masks.astype(np.uint8), ("a", "b"), np.ones(2) / 2, ("m", "m"))
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        Candidates(masks, ("a", "b"), np.array([0.5, 2.0]), ("m", "m"))


def test_descriptor_validation():
    d = Descriptor(1, (320.0, 240.5), 0.575, 10.0, "facing_outwards", 0.152, "upper", "lid")
    assert d.pixel_uv == (320.0, 240.5)
    with pytest.raises(InputError, match="arm_alignment"):
        Descriptor(1, (1, 2), 0.5, 10.0, "outwards", 0.1, "upper")  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"\[0, 180\]"):
        Descriptor(1, (1, 2), 0.5, 190.0, "neutral", 0.1, "upper")
    with pytest.raises(InputError, match="z_tag"):
        Descriptor(1, (1, 2), 0.5, 10.0, "neutral", 0.1, "top")  # type: ignore[arg-type]
    assert d.keep_free_clearance_m is None
    assert Descriptor(1, (1, 2), 0.5, 10.0, "neutral", 0.1, "upper", keep_free_clearance_m=0.03
                      ).keep_free_clearance_m == 0.03
    for bad in (-0.01, float("nan"), float("inf")):
        with pytest.raises(InputError, match="keep_free_clearance_m"):
            Descriptor(1, (1, 2), 0.5, 10.0, "neutral", 0.1, "upper", keep_free_clearance_m=bad)
    held = Descriptor(1, (1, 2), 0.5, 10.0, "neutral", 0.1, "upper", predicted_hold=True, hold_margin=2.5,
                      hold_limiting="torsion", com_offset_m=0.04)
    assert (held.predicted_hold, held.hold_margin, held.hold_limiting, held.com_offset_m) == (True, 2.5, "torsion",
                                                                                             0.04)
    assert held.contact_tilt_deg is None and held.contact_yaw_deg is None
    assert dataclasses.replace(held, contact_tilt_deg=31.5).contact_tilt_deg == 31.5
    assert dataclasses.replace(held, contact_yaw_deg=12.0).contact_yaw_deg == 12.0
    for name, bad in (("hold_margin", -1.0), ("com_offset_m", float("nan")), ("hold_limiting", "gravity"),
                      ("contact_tilt_deg", -2.0), ("contact_tilt_deg", 95.0), ("contact_yaw_deg", -1.0),
                      ("contact_yaw_deg", float("nan"))):
        with pytest.raises(InputError, match=name):
            Descriptor(1, (1, 2), 0.5, 10.0, "neutral", 0.1, "upper", **{name: bad})
    covering = Descriptor(1, (1, 2), 0.5, 10.0, "neutral", 0.1, "upper", covers=["top", "spout-like protrusion"])
    assert covering.covers == ("top", "spout-like protrusion") and d.covers == ()
    with pytest.raises(InputError, match=r"covers: expected a sequence of strings \(not one string\)"):
        Descriptor(1, (1, 2), 0.5, 10.0, "neutral", 0.1, "upper", covers="top")  # type: ignore[arg-type]


def test_decision_rules():
    decision = Decision((2, 4, 3), 2, "keep the opening clear", "side grasps", "ID 1 blocks it", "vlm:test")
    decision.check_ids({1, 2, 3, 4, 5})
    with pytest.raises(InputError, match="geometry produced"):
        decision.check_ids({1, 2, 3})
    with pytest.raises(InputError, match="distinct"):
        Decision((2, 2), 2)
    with pytest.raises(InputError, match="first of ranked_ids"):
        Decision((2, 4), 4)
    with pytest.raises(InputError, match="first ranked ID"):
        Decision((2, 4), None)
    assert Decision((), None, source="fallback:none").selected_id is None


def test_ground_truth_shapes():
    gt = SceneGroundTruth(np.zeros((4, 5)), np.zeros((4, 5)), {1: "mug"}, {3: "mug/handle"}, {3: "grasp"},
                          {1: np.eye(4)})
    assert gt.instance_mask.dtype == np.int32
    with pytest.raises(InputError, match=r"shape \(4, 5\)"):
        SceneGroundTruth(np.zeros((4, 5)), np.zeros((5, 4)))


def test_ground_truth_rejects_fractional_labels_and_bad_poses():
    with pytest.raises(InputError, match="integer labels"):
        SceneGroundTruth(np.full((2, 2), 1.7))
    with pytest.raises(InputError, match="object_poses_base"):
        SceneGroundTruth(np.zeros((2, 2)), object_poses_base={1: np.zeros((4, 4))})


# ---------------------------------------------------------------------------- found by the fuzz suite (bench fuzz)


@pytest.mark.parametrize("first_id", [2**63 - 1, 2**31, -1, True])
def test_candidate_ids_are_small_integers(first_id):
    with pytest.raises(InputError, match="first_id"):
        Candidates(np.ones((2, 3, 3), bool), ("a", "b"), np.ones(2), ("m", "m"), first_id)
    assert Candidates(np.ones((2, 3, 3), bool), ("a", "b"), np.ones(2), ("m", "m"), 2**31 - 3).ids[-1] == 2**31 - 2
