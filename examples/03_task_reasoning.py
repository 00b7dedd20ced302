"""Task reasoning step by step: parse the sentence, find part cues, choose the task region, audit candidates.

Run:  python examples/03_task_reasoning.py [--family kettle] [--instruction "Pour water from the kettle."]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from tograsp.pipeline import PipelineConfig, select_grasp
from tograsp.reasoning.parse import parse_instruction
from tograsp.sim.world import SimWorld


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="kettle")
    parser.add_argument("--instruction", default="Pour water from the kettle.")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    task = parse_instruction(args.instruction)
    print(f"task: {task.action} the {task.target_object}; grasp {task.grasp_parts}, keep free {task.avoid_parts}")

    with SimWorld.from_seed(args.seed, args.family) as world:
        observation = world.render("angled").observation
    config = PipelineConfig(semantic_isolation=True, critic=True)  # group D, offline reasoners
    config = replace(config, reachability=replace(config.reachability, base_frame=observation.base_frame))
    selection = select_grasp(observation, args.instruction, config)

    parts = selection.record.stage("parts").output
    for part in parts.get("candidates", []):
        print(f"part {part['id']}: {part['label']} ({part['points']} points)")
    chosen = parts.get("selection")
    if chosen:
        print(f"task region: parts {chosen['region_ids']} - {chosen['reasoning']}")
    for audit in selection.record.stage("critic").output.get("audit", []):
        verdict = {1: "rejected (safety)", 2: "rejected (task)", 3: "accepted"}[audit["level"]]
        print(f"candidate {audit['id']}: {verdict}: {audit['reason']}")
    print(f"ranked: {list(selection.decision.ranked_ids)} by {selection.decision.source}")


if __name__ == "__main__":
    main()
