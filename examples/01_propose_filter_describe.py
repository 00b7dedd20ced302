"""Propose, filter, gate and describe grasps for one RGB-D frame, then draw the numbered overlay.

Run:  python examples/01_propose_filter_describe.py [scene.npz] [--out out/example01]

Without a scene file it renders one with the simulator (``pip install 'tograsp[sim]'``);
with one (for example from ``tograsp sim render``) it uses only the file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from PIL import Image

from tograsp.core.gripper import gripper_preset
from tograsp.grasping.antipodal import AntipodalProposer
from tograsp.grasping.descriptors import describe_grasps, descriptor_table
from tograsp.grasping.overlay import draw_candidate_overlay
from tograsp.grasping.reachability import ReachabilityConfig, apply_gate
from tograsp.grasping.region import filter_by_region
from tograsp.perception.tabletop import segment_tabletop


def load_observation(scene: str | None):
    if scene:
        from tograsp.io.scene import load_scene

        return load_scene(scene).observation
    from tograsp.sim.world import SimWorld

    with SimWorld.from_seed(4, "mug") as world:
        return world.render("overhead").observation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", nargs="?", help="a tograsp scene .npz (default: render one)")
    parser.add_argument("--out", default="out/example01")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    observation = load_observation(args.scene)
    objects = segment_tabletop(observation)                        # table plane + clusters
    object_mask = objects.objects_mask
    grasps = AntipodalProposer().propose(observation, object_mask)  # camera frame, best first
    in_region = filter_by_region(grasps, observation, object_mask).grasps
    in_base = in_region.transformed(observation.T_base_from_cam, observation.base_frame)
    reachable, gate = apply_gate(in_base, ReachabilityConfig(base_frame=observation.base_frame))
    candidates = reachable.sorted_by_score().subset(range(min(8, len(reachable))))

    table_z = 0.0  # the simulator's table top is z = 0 in the base frame
    descriptors = describe_grasps(candidates, observation, table_z, object_top_z_m=0.15)
    overlay = draw_candidate_overlay(observation, candidates, descriptors, gripper_preset("franka"),
                                     highlight_id=descriptors[0].id if descriptors else None)
    Image.fromarray(overlay).save(out / "overlay.png")
    (out / "candidates.json").write_text(json.dumps(descriptor_table(descriptors), indent=2))
    print(f"{len(grasps)} proposed, {len(in_region)} on the object, {len(reachable)} reachable; "
          f"wrote {out / 'overlay.png'} and {out / 'candidates.json'}")


if __name__ == "__main__":
    main()
