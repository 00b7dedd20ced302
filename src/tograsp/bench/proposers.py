"""Benchmark of grasp proposers on single-object simulated scenes: speed, candidates, top-1 success.

For each scene (seeded, object families in turn) every proposer sees the same
rendered observation and the same object mask from the offline tabletop segmenter
(never the simulator's ground truth). Its grasps go through the same task-free
gates as the demo (camera -> base, reachability); the best reachable grasp is
executed in MuJoCo from the settled scene, and a trial succeeds when the object is
lifted and held for the whole hold. Proposal time is wall-clock time of
``propose`` alone.
"""

from __future__ import annotations

import logging
import platform
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tograsp.core.errors import InputError, describe
from tograsp.grasping.reachability import ReachabilityConfig, apply_gate
from tograsp.perception.tabletop import TabletopSegmenterConfig, segment_tabletop

__all__ = ["ProposerBenchConfig", "run_proposer_benchmark", "DEFAULT_FAMILIES"]

logger = logging.getLogger(__name__)

#: Object families the benchmark cycles through.
DEFAULT_FAMILIES = ("box", "mug", "cup", "travel_mug", "kettle", "hammer", "knife", "fork", "spoon", "comb",
                    "brush")


@dataclass(frozen=True)
class ProposerBenchConfig:
    """Settings of the proposer benchmark.

    Attributes
    ----------
    scenes : int
        Number of scenes (scene i uses seed ``seed + i`` and family ``families[i % len]``).
    proposers : tuple of str
        Backends of the ``grasp_proposer`` registry to compare, in the same run; a backend
        with settings is written ``name[key=value;key=value]`` (values read as TOML: numbers,
        ``true``/``false``, quoted strings), e.g. ``contact_graspnet[width_source="network"]``.
    families : tuple of str
        Object families to cycle through.
    seed : int
        First scene seed.
    camera : str
        Simulated camera.
    open_fully : bool
        Open the jaws fully before approaching (True), instead of to the proposed
        width plus a margin; the same for every proposer.
    segmenter : TabletopSegmenterConfig
        Object isolation (the mask given to every proposer).
    reachability : ReachabilityConfig
        The gate applied to every proposer's grasps.
    """

    scenes: int = 40
    proposers: tuple[str, ...] = ("antipodal", "contact_graspnet")
    families: tuple[str, ...] = DEFAULT_FAMILIES
    seed: int = 0
    camera: str = "overhead"
    open_fully: bool = False
    segmenter: TabletopSegmenterConfig = field(default_factory=TabletopSegmenterConfig)
    reachability: ReachabilityConfig = field(default_factory=ReachabilityConfig)


def _summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    times = [r["proposal_s"] for r in rows]
    counts = [r["candidates"] for r in rows]
    success = [r["success"] for r in rows]
    by_family: dict[str, list[bool]] = {}
    for r in rows:
        by_family.setdefault(r["family"], []).append(r["success"])
    return {
        "scenes": len(rows),
        "median_proposal_s": statistics.median(times) if times else None,
        "mean_candidates": float(np.mean(counts)) if counts else None,
        "median_candidates": statistics.median(counts) if counts else None,
        "top1_success": float(np.mean(success)) if success else None,
        "top1_successes": int(sum(success)),
        "no_reachable_grasp": int(sum(r["executed_score"] is None for r in rows)),
        "by_family": {k: f"{sum(v)}/{len(v)}" for k, v in sorted(by_family.items())},
    }


def run_proposer_benchmark(config: ProposerBenchConfig | None = None) -> dict[str, Any]:
    """Run every proposer on the same scenes; see the module docstring.

    Returns
    -------
    dict
        ``{"config", "machine", "proposers": {name: summary}, "trials": [per scene and proposer]}``.
    """
    from tograsp.backends import backend_instance, parse_backend_spec
    from tograsp.sim.world import SceneConfig, SimWorld

    cfg = config or ProposerBenchConfig()
    if cfg.scenes < 1:
        raise InputError(describe("scenes", "at least 1", cfg.scenes))
    proposers = {}
    for spec in cfg.proposers:
        name, settings = parse_backend_spec(spec, "proposer")
        proposers[spec] = backend_instance("grasp_proposer", name, settings or None)
    rows: list[dict[str, Any]] = []
    started = time.perf_counter()
    for i in range(cfg.scenes):
        family = cfg.families[i % len(cfg.families)]
        seed = cfg.seed + i
        with SimWorld.from_seed(seed, family, scene=SceneConfig(family=family)) as world:
            observation = world.render(cfg.camera).observation
            gate = replace(cfg.reachability, base_frame=observation.base_frame)
            mask = segment_tabletop(observation, cfg.segmenter).objects_mask
            for name, proposer in proposers.items():
                t0 = time.perf_counter()
                grasps = proposer.propose(observation, mask if mask.any() else None)
                proposal_s = time.perf_counter() - t0
                base = grasps.transformed(observation.T_base_from_cam, observation.base_frame)
                reachable, _ = apply_gate(base, gate)
                row = {"scene": i, "seed": seed, "family": family, "proposer": name, "proposal_s": proposal_s,
                       "candidates": len(grasps), "reachable": len(reachable), "executed_score": None,
                       "success": False, "touched_parts": []}
                if len(reachable):
                    best = int(np.argmax(reachable.scores))
                    width = None if cfg.open_fully else float(reachable.widths_m[best])
                    outcome = world.execute(reachable.poses[best], width)
                    row.update(executed_score=float(reachable.scores[best]), success=bool(outcome.lifted
                                                                                           and outcome.held),
                               touched_parts=list(outcome.touched_parts))
                rows.append(row)
                logger.info("scene %d %s %s: %d grasps in %.2f s, success %s", i, family, name, len(grasps),
                            proposal_s, row["success"])
    summaries = {name: _summary([r for r in rows if r["proposer"] == name]) for name in cfg.proposers}
    return {
        "config": {"scenes": cfg.scenes, "proposers": list(cfg.proposers), "families": list(cfg.families),
                   "seed": cfg.seed, "camera": cfg.camera, "open_fully": cfg.open_fully},
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine()},
        "total_s": time.perf_counter() - started,
        "proposers": summaries,
        "trials": rows,
    }
