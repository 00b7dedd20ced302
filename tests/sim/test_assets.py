"""Objects from URDF and mesh files with a YAML part map."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from tograsp.sim.assets import load_object_file  # noqa: E402
from tograsp.sim.world import SceneConfig, SimWorld  # noqa: E402

URDF = """<robot name="toy_hammer">
  <link name="handle_link">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.2 0.025 0.025"/></geometry></collision>
  </link>
  <link name="head_link">
    <inertial><mass value="0.3"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.03 0.09 0.03"/></geometry></collision>
  </link>
  <joint name="fix" type="fixed"><parent link="handle_link"/><child link="head_link"/>
    <origin xyz="0.115 0 0"/></joint>
</robot>
"""


def _render_parts(spec):
    with SimWorld([spec], placements=[(0.5, 0.0, 0.3)], scene=SceneConfig(vary_lighting=False)) as world:
        truth = world.render("overhead", noise=False).ground_truth
    return {name: int((truth.part_mask == pid).sum()) for pid, name in truth.part_names.items()}


def test_urdf_links_become_parts(tmp_path):
    (tmp_path / "hammer.urdf").write_text(URDF)
    (tmp_path / "hammer.yaml").write_text("family: hammer\nparts:\n  handle_link: {part: handle, role: grasp}\n"
                                          "  head_link: {part: head, role: functional}\n")
    spec = load_object_file(tmp_path / "hammer.urdf", tmp_path / "hammer.yaml")
    assert spec.part_roles == {"handle": "grasp", "head": "functional"}
    assert spec.mass_kg == pytest.approx(0.4)
    pixels = _render_parts(spec)
    # top-down areas: handle 0.2 x 0.025 m, head 0.03 x 0.09 m (ratio 1.85); perspective shrinks the lower handle
    assert pixels["hammer/handle"] > 1000 and pixels["hammer/head"] > 1000
    assert 1.3 < pixels["hammer/handle"] / pixels["hammer/head"] < 2.2


def test_obj_mesh_is_one_part(tmp_path):
    corners = [(x, y, z) for x in (-0.02, 0.02) for y in (-0.02, 0.02) for z in (-0.02, 0.02)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners]
    lines += [f"f {a} {b} {c}\nf {a} {c} {d}" for a, b, c, d in faces]
    (tmp_path / "cube.obj").write_text("\n".join(lines) + "\n")
    (tmp_path / "cube.yaml").write_text("family: box\nmass_kg: 0.1\nparts:\n  cube: {part: body, role: grasp}\n")
    spec = load_object_file(tmp_path / "cube.obj", tmp_path / "cube.yaml")
    pixels = _render_parts(spec)
    assert list(pixels) == ["cube/body"]
    side_px = np.sqrt(pixels["cube/body"])
    assert 10 < side_px < 40  # a 4 cm cube about 0.8 m below a 640x480 camera
