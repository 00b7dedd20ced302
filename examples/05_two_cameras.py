"""Two fixed cameras: the second decides when the first cannot see the part the task needs.

A kettle is poured by its handle; from the angled camera this kettle's handle is behind its
body, so that view offers no grasp (the parts stage says why). ``select_grasp_views`` then
decides on the second camera's view (``angled_far``, the first one's mirror image through the
table's centre) and says so in the record's notes. The grasp is in the robot's base frame, so
it executes the same whichever camera found it.

Run:  python examples/05_two_cameras.py [--seed 6]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from tograsp.execution import execute_ranked
from tograsp.pipeline import PipelineConfig, select_grasp_views
from tograsp.sim.robot import SimRobot
from tograsp.sim.world import SceneConfig, SimWorld


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=6, help="a tune-split kettle (6: its handle faces away)")
    parser.add_argument("--instruction", default="Pour water from the kettle.")
    args = parser.parse_args()

    with SimWorld.from_seed(args.seed, "kettle", scene=SceneConfig(family="kettle", split="tune")) as world:
        views = [world.render(camera).observation for camera in ("angled", "angled_far")]
        config = PipelineConfig(semantic_isolation=True, critic=True)  # the full system (group D)
        config = replace(config, reachability=replace(config.reachability, base_frame=views[0].base_frame))
        selection = select_grasp_views(views, args.instruction, config)
        for note in selection.record.notes:
            print(f"note: {note}")
        if not selection.ranked:
            print("no view offers a grasp")
            return
        grasp = selection.ranked[0]
        print(f"grasp {grasp.candidate_id} at {[round(float(v), 3) for v in grasp.T_base_from_grasp[:3, 3]]} m "
              f"in the {grasp.base_frame} frame")
        report = execute_ranked(SimRobot(world), selection.ranked, max_attempts=1)
    for candidate_id, attempt in report.attempts:
        print(f"candidate {candidate_id}: {'held' if attempt.success else attempt.reason}")


if __name__ == "__main__":
    main()
