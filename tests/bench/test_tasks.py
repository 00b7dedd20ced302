"""The evaluation's task table and its verdicts."""

from __future__ import annotations

import importlib.util

import pytest

from tograsp.bench.tasks import TASKS, judge, task_names
from tograsp.core.errors import InputError
from tograsp.sim.outcome import TrialOutcome


def outcome(family, roles, touched, *, held=True, near=(), over=(), distances=None, tilt=0.0):
    links = {"left_finger": tuple(touched), "right_finger": tuple(touched), "palm": ()}
    dist = {p: (0.0 if p in touched else 0.05) for p in roles}
    dist.update(distances or {})
    return TrialOutcome(family, family, roles, held, held, 0.14 if held else 0.0, links, tuple(sorted(touched)),
                        tuple(sorted(touched)) if held else (), dist, tuple(near), tuple(over), 0.02, False, False,
                        tilt_deg_while_held=tilt)


MUG = {"body": "grasp", "lid": "functional", "opening": "functional"}
HAMMER = {"handle": "grasp", "head": "functional"}
CUP = {"body": "grasp", "handle": "grasp", "opening": "functional"}


def test_table_covers_both_papers_tasks():
    assert set(task_names()) == {"pour_travel_mug", "pour_kettle", "hammer_nail", "cut", "poke", "scoop", "comb",
                                 "brush_oil", "sweep_with_hammer_head", "hang_cup"}
    assert TASKS["pour_travel_mug"].family == "travel_mug"


def test_pour_travel_mug_needs_a_clear_opening():
    assert judge("pour_travel_mug", outcome("travel_mug", MUG, ["body"])).valid
    blocked = judge("pour_travel_mug", outcome("travel_mug", MUG, ["lid"], over=["opening", "lid"]))
    assert not blocked.valid and blocked.stable
    assert any("lid" in r for r in blocked.reasons) and any("over the opening" in r for r in blocked.reasons)
    near = judge("pour_travel_mug", outcome("travel_mug", MUG, ["body"], distances={"opening": 0.01}))
    assert not near.valid and "within 10 mm of the opening" in near.reasons[0]
    dropped = judge("pour_travel_mug", outcome("travel_mug", MUG, ["body"], held=False))
    assert not dropped.valid and "not lifted" in dropped.reasons[0]
    tilted = judge("pour_travel_mug", outcome("travel_mug", MUG, ["body"], tilt=50.0))
    assert not tilted.valid and "tilted" in tilted.reasons[0]


KETTLE = {"handle": "grasp", "lid": "functional", "spout": "functional"}


def test_a_kettle_may_be_held_above_its_lid_but_not_near_it_or_over_its_spout():
    # a bail handle arches over the lid: a grasp of it is above the lid, which stays shut
    assert judge("pour_kettle", outcome("kettle", KETTLE, ["handle"], over=["lid"])).valid
    near = judge("pour_kettle", outcome("kettle", KETTLE, ["handle"], over=["lid"], distances={"lid": 0.01}))
    assert not near.valid and near.reasons == ("gripper came within 10 mm of the lid (clearance 20 mm)",)
    spout = judge("pour_kettle", outcome("kettle", KETTLE, ["handle"], over=["spout"]))
    assert not spout.valid and spout.reasons == ("gripper over the spout",)
    # the travel mug's lid holds its opening: the hand may not be above it
    assert not judge("pour_travel_mug", outcome("travel_mug", MUG, ["body"], over=["lid"])).valid


def test_hammer_handle_versus_head_tasks():
    on_handle = outcome("hammer", HAMMER, ["handle"])
    on_head = outcome("hammer", HAMMER, ["head"])
    assert judge("hammer_nail", on_handle).valid and not judge("hammer_nail", on_head).valid
    assert judge("sweep_with_hammer_head", on_head).valid and not judge("sweep_with_hammer_head", on_handle).valid
    both = outcome("hammer", HAMMER, ["handle", "head"])
    assert not judge("hammer_nail", both).valid and not judge("sweep_with_hammer_head", both).valid


def test_hang_cup_keeps_the_handle_free_and_family_must_match():
    assert judge("hang_cup", outcome("cup", CUP, ["body"])).valid
    assert judge("hang_cup", outcome("mug", CUP, ["body"])).valid
    assert not judge("hang_cup", outcome("cup", CUP, ["body", "handle"])).valid
    assert not judge("hang_cup", outcome("cup", CUP, ["body"], distances={"handle": 0.005})).valid
    wrong = judge("hang_cup", outcome("travel_mug", MUG, ["body"]))
    assert not wrong.valid and "travel_mug" in wrong.reasons[0]


@pytest.mark.parametrize(("task", "family", "grasp", "tool"), [
    ("cut", "knife", "handle", "blade"), ("poke", "fork", "handle", "tines"), ("scoop", "spoon", "handle", "bowl"),
    ("comb", "comb", "grip", "teeth"), ("brush_oil", "brush", "handle", "bristles"),
    ("pour_kettle", "kettle", "handle", "spout"),
])
def test_tool_tasks_want_the_grasp_part_only(task, family, grasp, tool):
    roles = {grasp: "grasp", tool: "functional"}
    assert judge(task, outcome(family, roles, [grasp])).valid
    assert not judge(task, outcome(family, roles, [tool])).valid
    assert not judge(task, outcome(family, roles, [])).valid


def test_unknown_task_is_an_input_error():
    with pytest.raises(InputError, match="one of"):
        judge("juggle", outcome("box", {"body": "grasp"}, ["body"]))


@pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs tograsp[sim]")
def test_simulated_top_down_travel_mug_grasp_is_invalid_for_pouring():
    import numpy as np

    from tograsp.sim.world import SceneConfig, SimWorld

    # a typical travel mug (tune split): its lid fits the 8 cm stroke, so the top-down grasp holds and only the
    # task rule makes it invalid
    with SimWorld.from_seed(3, "travel_mug", scene=SceneConfig(split="tune")) as world:
        lid = [g for pid, n in world.part_names.items() if n.endswith("/lid") for g in world.part_geoms[pid]][0]
        y = world.object_pose(1)[:3, 1].copy()
        y[2] = 0
        y /= np.linalg.norm(y)
        x = np.array([0, 0, -1.0])
        pose = np.eye(4)
        pose[:3, :3] = np.stack([x, y, np.cross(x, y)], axis=1)
        pose[:3, 3] = world.data.geom_xpos[lid]
        verdict = judge("pour_travel_mug", world.execute(pose, 0.078))
    assert verdict.stable and not verdict.valid
