"""One full decision with the pipeline, executed in the simulator with ranked retry.

Run:  python examples/02_decide_and_execute.py [--task hammer_nail] [--seed 1]
"""

from __future__ import annotations

import argparse

from tograsp.execution import execute_ranked
from tograsp.pipeline import PipelineConfig, select_grasp
from tograsp.sim.robot import SimRobot
from tograsp.sim.world import SimWorld


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="hammer")
    parser.add_argument("--instruction", default="Use the hammer to hit the nail.")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    with SimWorld.from_seed(args.seed, args.family) as world:
        observation = world.render("overhead").observation
        selection = select_grasp(observation, args.instruction, PipelineConfig(arm="ur5e"))
        for stage in selection.record.stages:
            print(f"{stage.name:<16} {stage.duration_s * 1000:7.1f} ms  {stage.fallback_reason or ''}")
        if not selection.ranked:
            print("no reachable grasp")
            return
        report = execute_ranked(SimRobot(world), selection.ranked, max_attempts=3)
    for candidate_id, attempt in report.attempts:
        print(f"candidate {candidate_id}: {'held' if attempt.success else attempt.reason}")


if __name__ == "__main__":
    main()
