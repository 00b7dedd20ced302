"""Physics sanity, rendering, determinism and bad-input tests of the simulated world."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

from tograsp.core.errors import FileFormatError, InputError, WorkspaceError  # noqa: E402
from tograsp.sim.camera import CameraConfig  # noqa: E402
from tograsp.sim.execution import ExecutionConfig  # noqa: E402
from tograsp.sim.objects import GeomSpec, ObjectSpec, PartSpec, generate_object, object_families  # noqa: E402
from tograsp.sim.world import SceneConfig, SimWorld, WorldConfig  # noqa: E402


def frame(approach, closing, centre):
    x = np.asarray(approach, float) / np.linalg.norm(approach)
    y = np.asarray(closing, float) - np.dot(closing, x) * x
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, np.cross(x, y)], axis=1)
    T[:3, 3] = centre
    return T


def horizontal(v):
    v = np.array(v, float)
    v[2] = 0
    return v / np.linalg.norm(v)


# Tests of a simulator mechanism (a grasp that must hold, touch one part, block an opening) draw their object from
# the tune split: typical instances, sized for the 8 cm stroke. The wider test split is exercised in test_objects.py.
TUNE = SceneConfig(split="tune")


def part_geoms(world, suffix):
    return [g for pid, name in world.part_names.items() if name.endswith(suffix) for g in world.part_geoms[pid]]


@pytest.fixture(scope="module")
def box_world():
    with SimWorld.from_seed(1, "box", scene=TUNE) as world:
        yield world


def box_top_down(world, dz=0.0):
    pose = world.object_pose(1)
    hz = world.objects[0].parts[0].geoms[0].size[2]
    centre = pose[:3, 3] + [0, 0, 2 * hz - 0.03 + dz]
    return frame([0, 0, -1], horizontal(pose[:3, 1]), centre)


def test_centred_antipodal_grasp_lifts_box(box_world):
    outcome = box_world.execute(box_top_down(box_world), 0.07)
    assert outcome.lifted and outcome.held
    assert outcome.lift_height_m > 0.12
    assert outcome.link_contacts["left_finger"] == ("body",)
    assert outcome.link_contacts["right_finger"] == ("body",)
    assert outcome.link_contacts["palm"] == ()
    assert not outcome.table_collision_during_approach
    assert outcome.tilt_deg_while_held < 10
    assert outcome.sim_time_s >= 3.0 + 0.5


def test_grasp_10_cm_above_misses(box_world):
    outcome = box_world.execute(box_top_down(box_world, dz=0.10), 0.07)
    assert not outcome.lifted and not outcome.held
    assert outcome.touched_parts == ()
    assert abs(outcome.lift_height_m) < 0.005


def test_grasp_closing_on_the_wrong_axis_of_a_wide_box_fails():
    spec = ObjectSpec("slab", "box", (PartSpec("body", "grasp", (GeomSpec("box", (0.06, 0.06, 0.02), (0, 0, 0.02)),)),),
                      0.3)
    with SimWorld([spec], seed=0, placements=[(0.5, 0.0, 0.0)]) as world:
        outcome = world.execute(frame([0, 0, -1], [0, 1, 0], world.object_pose(1)[:3, 3] + [0, 0, 0.03]), 0.08)
    assert not outcome.held  # 12 cm wide slab does not fit in the 8 cm stroke; fingers land on top
    assert outcome.link_contacts["left_finger"] == ("body",) or outcome.link_contacts["right_finger"] == ("body",)


def test_mug_handle_grasp_touches_handle_only():
    with SimWorld.from_seed(2, "mug", scene=TUNE) as world:
        pose = world.object_pose(1)
        R = pose[:3, :3]
        handle = part_geoms(world, "/handle")
        local = (world.data.geom_xpos[handle] - pose[:3, 3]) @ R
        radius = world.model.geom_size[handle[0]][0]
        outer = local[:, 0].max()
        centre = pose[:3, 3] + R @ np.array([outer - radius - 0.002, 0, local[2:4, 2].mean()])
        outcome = world.execute(frame(-R[:, 0], R[:, 1], centre), 0.02)
    assert outcome.held
    assert outcome.touched_parts == ("handle",)
    assert outcome.link_contacts["left_finger"] == ("handle",)
    assert outcome.link_contacts["right_finger"] == ("handle",)
    assert outcome.part_min_distance_m["opening"] > outcome.clearance_m


def test_top_down_grasp_over_travel_mug_opening_is_blocking():
    with SimWorld.from_seed(3, "travel_mug", scene=TUNE) as world:
        lid = part_geoms(world, "/lid")[0]
        outcome = world.execute(frame([0, 0, -1], horizontal(world.object_pose(1)[:3, 1]),
                                      world.data.geom_xpos[lid]), 0.078)
        world.reset()  # back to the settled scene before reading poses
        side = world.object_pose(1)
        body = part_geoms(world, "/body")[0]
        centre = world.data.geom_xpos[body].copy()
        approach = horizontal(centre)  # from the robot base's side, towards the mug
        side_outcome = world.execute(frame(approach, np.cross([0, 0, 1.0], approach), centre + 0.012 * approach), 0.075)
    assert outcome.held
    assert "opening" in outcome.over_functional_parts
    assert outcome.over_parts is not None and set(outcome.over_functional_parts) <= set(outcome.over_parts)
    assert "body" in outcome.over_parts  # measured for every part, grasp-role ones too
    assert "lid" in outcome.touched_parts
    assert not outcome.functional_clear
    assert side_outcome.held, side_outcome
    assert side_outcome.touched_parts == ("body",)
    assert "opening" not in side_outcome.over_functional_parts
    assert side[2, 2] > 0.99


def test_same_seed_gives_identical_images_and_outcome():
    results = []
    for _ in range(2):
        with SimWorld.from_seed(11, "mug", scene=SceneConfig(clutter=True)) as world:
            render = world.render("angled")
            pose = world.object_pose(1)
            outcome = world.execute(frame([0, 0, -1], horizontal(pose[:3, 1]), pose[:3, 3] + [0, 0, 0.06]), 0.08)
            results.append((render, outcome, world.xml))
    (r1, o1, x1), (r2, o2, x2) = results
    assert x1 == x2
    assert np.array_equal(r1.observation.rgb, r2.observation.rgb)
    assert np.array_equal(r1.observation.depth_m, r2.observation.depth_m)
    assert np.array_equal(r1.ground_truth.part_mask, r2.ground_truth.part_mask)
    d1, d2 = o1.to_dict(), o2.to_dict()
    d1.pop("wall_time_s")
    d2.pop("wall_time_s")
    assert d1 == d2
    with SimWorld.from_seed(12, "mug", scene=SceneConfig(clutter=True)) as other:
        assert not np.array_equal(other.render("angled").observation.rgb, r1.observation.rgb)


def test_clutter_scene_has_four_to_six_visible_objects():
    with SimWorld.from_seed(5, "hammer", scene=SceneConfig(clutter=True)) as world:
        render = world.render("overhead")
    ids = set(np.unique(render.ground_truth.instance_mask)) - {0}
    assert 4 <= len(world.objects) <= 6
    assert len(ids) >= 4
    assert world.objects[0].family == "hammer"
    heights = [world.settled_qpos[adr + 2] for adr in world.object_qpos_adr.values()]
    assert min(heights) > -0.01  # nothing fell off the table


def test_depth_is_along_the_optical_axis_and_k_projects_correctly():
    # A sphere at a known place, a camera straight down at 0.6 m with an off-centre principal point.
    cam = CameraConfig("test", (0.5, 0.0, 0.6), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0), 320, 240, fx=260.0, fy=250.0,
                       cx=150.0, cy=130.0)
    ball = ObjectSpec("ball", "box", (PartSpec("body", "grasp", (GeomSpec("sphere", (0.02,), (0, 0, 0.02)),)),), 0.1)
    config = WorldConfig(cameras=(cam,))
    with SimWorld([ball], config, placements=[(0.56, 0.05, 0.0)], scene=SceneConfig(vary_lighting=False)) as world:
        render = world.render(noise=False)
        centre_base = world.object_pose(1)[:3, 3] + [0, 0, 0.02]
    obs, truth = render.observation, render.ground_truth
    np.testing.assert_allclose(obs.K, cam.K())
    table = truth.instance_mask == 0
    np.testing.assert_allclose(obs.depth_m[table], 0.6, atol=2e-4)  # a plane 0.6 m away: same depth at corners
    T_cam_from_base = np.linalg.inv(obs.T_base_from_cam)
    p = T_cam_from_base[:3, :3] @ centre_base + T_cam_from_base[:3, 3]
    u, v = obs.K[0, 0] * p[0] / p[2] + obs.K[0, 2], obs.K[1, 1] * p[1] / p[2] + obs.K[1, 2]
    vv, uu = np.nonzero(truth.instance_mask == 1)
    assert abs(uu.mean() + 0.5 - u) < 1.0 and abs(vv.mean() + 0.5 - v) < 1.0
    # Back-projected sphere points lie on the sphere's surface.
    _, points = obs.points_cam(truth.instance_mask == 1)
    radii = np.linalg.norm(points - p, axis=1)
    assert np.all(np.abs(radii - 0.02) < 2e-3)


def test_observation_and_ground_truth_fields():
    with SimWorld.from_seed(4, "kettle") as world:
        render = world.render()
    obs, truth = render.observation, render.ground_truth
    assert obs.rgb.shape == (480, 640, 3) and obs.depth_m.shape == (480, 640)
    assert obs.camera_frame == "overhead_optical_frame" and obs.base_frame == "base_link"
    assert set(truth.part_names.values()) == {"kettle/body", "kettle/lid", "kettle/spout", "kettle/handle"}
    assert {truth.part_roles[i] for i in truth.part_names} == {"neutral", "functional", "grasp"}
    assert set(np.unique(truth.part_mask)) <= {0, *truth.part_names}
    assert (truth.part_mask > 0).sum() == (truth.instance_mask > 0).sum()
    assert 0 < (obs.depth_m == 0).mean() < 0.2  # noise drops some, not most
    assert render.timings_ms["rgb"] > 0


@pytest.mark.parametrize(
    ("pose", "error", "match"),
    [
        (np.full((4, 4), np.nan), InputError, "finite"),
        (np.diag([1.0, 2.0, 1.0, 1.0]), InputError, "orthonormal"),
        (np.eye(3), InputError, r"\(4, 4\)"),
        (np.array([[1, 0, 0, 5.0], [0, 1, 0, 0], [0, 0, 1, 0.1], [0, 0, 0, 1]]), WorkspaceError, "world box"),
    ],
)
def test_bad_grasp_input_raises_typed_errors(box_world, pose, error, match):
    with pytest.raises(error, match=match):
        box_world.execute(pose, 0.05)


def test_bad_width_and_unknown_target_raise(box_world):
    with pytest.raises(InputError, match="opening in"):
        box_world.execute(box_top_down(box_world), 0.2)
    with pytest.raises(InputError, match="one of"):
        box_world.execute(box_top_down(box_world), 0.05, target="teapot")
    with pytest.raises(InputError, match="positive"):
        ExecutionConfig(hold_s=0.0)


def test_generators_cover_families_with_variety_and_determinism():
    families = set(object_families())
    assert {"travel_mug", "mug", "cup", "kettle", "hammer", "knife", "fork", "spoon", "comb", "brush"} <= families
    for family in families:
        a, b = generate_object(family, 1), generate_object(family, 1)
        c = generate_object(family, 2)
        assert [g.size for p in a.parts for g in p.geoms] == [g.size for p in b.parts for g in p.geoms]
        assert [g.size for p in a.parts for g in p.geoms] != [g.size for p in c.parts for g in p.geoms]
        assert a.mass_kg > 0 and all(p.role in ("grasp", "functional", "neutral") for p in a.parts)
    hammers = {generate_object("hammer", s).variant for s in range(30)}
    assert hammers == {"short_head", "tall_head", "claw"}
    with pytest.raises(InputError, match="one of"):
        generate_object("teapot", 0)


def test_mjcf_file_with_yaml_part_map_gives_correct_part_masks(tmp_path):
    from tograsp.sim.assets import load_object_file

    (tmp_path / "tool.xml").write_text("""<mujoco><worldbody>
      <body name="tool" pos="0 0 0.5">
        <geom name="grip_geom" type="box" size="0.05 0.015 0.012" pos="-0.05 0 0" rgba="0.2 0.2 0.8 1"/>
        <geom name="blade_geom" type="box" size="0.05 0.02 0.003" pos="0.05 0 -0.009" rgba="0.8 0.8 0.8 1"/>
        <geom name="cap" type="sphere" size="0.012" pos="-0.1 0 0"/>
      </body></worldbody></mujoco>""")
    (tmp_path / "tool.yaml").write_text("name: tool\nfamily: knife\nmass_kg: 0.1\nparts:\n"
                                        "  grip_geom: {part: handle, role: grasp}\n"
                                        "  blade_geom: {part: blade, role: functional}\n"
                                        "  cap: {part: handle, role: grasp}\n")
    spec = load_object_file(tmp_path / "tool.xml", tmp_path / "tool.yaml")
    assert spec.part_roles == {"handle": "grasp", "blade": "functional"}
    assert min(g.pos[2] - (g.size[2] if g.kind == "box" else g.size[0]) for p in spec.parts for g in p.geoms) == \
        pytest.approx(0.0, abs=1e-9)
    with SimWorld([spec], placements=[(0.5, 0.0, 0.3)], scene=SceneConfig(vary_lighting=False)) as world:
        render = world.render("overhead", noise=False)
        obs, truth = render.observation, render.ground_truth
        ids = {name: pid for pid, name in truth.part_names.items()}
        T_cam_from_base = np.linalg.inv(obs.T_base_from_cam)
        for part, geom in (("tool/handle", "tool/handle/0"), ("tool/blade", "tool/blade/0")):
            import mujoco

            gid = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, geom)
            p = T_cam_from_base[:3, :3] @ world.data.geom_xpos[gid] + T_cam_from_base[:3, 3]
            u, v = (obs.K @ (p / p[2]))[:2]
            assert truth.part_mask[int(v), int(u)] == ids[part]
            assert (truth.part_mask == ids[part]).sum() > 200
    (tmp_path / "partial.yaml").write_text("parts:\n  grip_geom: {part: handle, role: grasp}\n")
    with pytest.raises(FileFormatError, match="blade_geom"):
        load_object_file(tmp_path / "tool.xml", tmp_path / "partial.yaml")
    (tmp_path / "badrole.yaml").write_text("parts:\n  grip_geom: {part: handle, role: holdme}\n")
    with pytest.raises(FileFormatError, match="role"):
        load_object_file(tmp_path / "tool.xml", tmp_path / "badrole.yaml")


def test_importing_tograsp_and_sim_does_not_import_mujoco():
    code = "import sys, tograsp, tograsp.sim, tograsp.bench; assert 'mujoco' not in sys.modules, 'mujoco imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_render_scene_to_dir_writes_scene_and_pictures(tmp_path):
    from tograsp.sim.commands import render_scene_to_dir

    info = render_scene_to_dir(3, "travel_mug", tmp_path, metadata={"task": "pour_travel_mug"})
    assert info["family"] == "travel_mug"
    for key in ("scene", "rgb", "depth", "parts"):
        assert (tmp_path / info["paths"][key].split("/")[-1]).stat().st_size > 1000
    from tograsp.io.scene import load_scene

    scene = load_scene(tmp_path / "scene.npz")
    assert scene.ground_truth is not None
    assert "travel_mug/opening" in scene.ground_truth.part_names.values()


def test_over_test_uses_the_parts_own_footprint():
    from tograsp.sim.execution import _footprint_samples, _vertical_rays_hit_boxes

    head = _footprint_samples(6, np.array([0.015, 0.05, 0.015]), 0.054)  # a hammer head lying across
    assert np.all(np.abs(head) <= [0.015 + 1e-12, 0.05 + 1e-12, 0.015 + 1e-12])
    assert np.ptp(head[:, 1]) == pytest.approx(0.1)
    eye = np.eye(3)[None]
    palm = np.array([[0.05, 0.02, 0.03]])  # half sizes of a palm box
    beside = np.array([[0.08, 0.0, 0.05]])  # 8 cm along the handle from the head's centre, above the table
    above = np.array([[0.0, 0.03, 0.08]])
    assert not _vertical_rays_hit_boxes(head, beside, eye, palm)  # inside the old bounding disc, yet beside
    assert _vertical_rays_hit_boxes(head, above, eye, palm)
    lid = _footprint_samples(5, np.array([0.036, 0.011, 0.0]), 0.038)
    assert np.all(np.hypot(lid[:, 0], lid[:, 1]) <= 0.036 + 1e-12)


def _flat_bar_world(gripper_sim=None):
    # a comb-like ABS bar lying flat: 12 cm x 3.6 cm x 7.6 mm
    grip = PartSpec("grip", "grasp", (GeomSpec("box", (0.06, 0.018, 0.0038), (0.0, 0.0, 0.0038)),))
    bar = ObjectSpec("bar", "bar", (grip,), mass_kg=1050.0 * 0.12 * 0.036 * 0.0076)
    config = WorldConfig() if gripper_sim is None else WorldConfig(gripper_sim=gripper_sim)
    return SimWorld([bar], config, seed=2, placements=[(0.5, 0.0, 0.3)])


@pytest.mark.parametrize("soft", [False, True])
def test_a_tool_lying_flat_is_held_by_a_shallow_pinch_only_with_firm_pads(soft):
    from dataclasses import replace

    from tograsp.sim.gripper import GripperSimConfig

    # the fingertips stop 4.6 mm above the table, 3 mm below the bar's top (where the proposer puts them for a
    # tool lying flat); pads as soft as MuJoCo's default impedance sink deeper than that and ride over the bar
    sim = replace(GripperSimConfig(), finger_solimp=(0.9, 0.95, 0.001), finger_priority=0) if soft else None
    with _flat_bar_world(sim) as world:
        pose = world.object_pose(1)
        centre = pose[:3, 3].copy()
        centre[2] = 0.0046
        outcome = world.execute(frame([0, 0, -1], horizontal(pose[:3, 1]), centre), 0.044)
    assert (outcome.lifted and outcome.held) is not soft


def test_a_block_is_held_at_the_rated_force_and_slips_below_the_coulomb_limit():
    # Franka Hand datasheet: 70 N continuous grip force. Two pads of friction mu hold a block of mass m while
    # 2 mu F > m g (Coulomb): the simulated gripper must hold 1 kg at the rated force and lose it when the force
    # leaves less than the block's weight (the lift's acceleration only adds to the load).
    from dataclasses import replace

    from tograsp.core.gripper import gripper_preset
    from tograsp.sim.gripper import GripperSimConfig
    from tograsp.sim.world import WorldConfig

    franka = gripper_preset("franka")
    assert franka.grip_force_n == 70.0
    mu = GripperSimConfig().finger_friction[0]
    mass, g = 1.0, 9.81
    block = ObjectSpec("block", "box", (PartSpec("body", "grasp", (GeomSpec("box", (0.02, 0.03, 0.03),
                                                                                 (0, 0, 0.03)),)),), mass)

    def lift(force_n: float):
        config = WorldConfig(gripper=replace(franka, grip_force_n=force_n))
        with SimWorld([block], config, seed=0, placements=[(0.5, 0.0, 0.0)]) as world:
            centre = world.object_pose(1)[:3, 3] + [0, 0, 0.04]
            return world.execute(frame([0, 0, -1], [1, 0, 0], centre), 0.04)

    rated = lift(franka.grip_force_n)
    assert 2 * mu * franka.grip_force_n > 5 * mass * g and rated.held
    limit = mass * g / (2 * mu)  # the force that would just carry the weight
    assert lift(2.0 * limit).held  # twice the limit holds: the simulated pads follow Coulomb friction ...
    assert not lift(0.6 * limit).held  # ... and 60 % of it does not
