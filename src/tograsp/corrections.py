"""From a finished run to a stored correction: the terminal side of human-in-the-loop (Hi-RAGrasp 2.4).

A person runs ``tograsp demo`` or ``tograsp select``, opens ``parts.png``, and if the
reasoner's part was wrong names the right candidate: ``tograsp memory add --from DIR
--part N --reason "..."``. :func:`correction_from_run` reads the run's last decision
record and its scene file, rebuilds the same part candidates (the stages are
deterministic; a mismatch is refused, never guessed), and returns the
:class:`~tograsp.memory.experience.Experience` with the object crop to store.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core.config import config_from_mapping
from tograsp.core.decision_record import read_jsonl
from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.io.scene import load_scene
from tograsp.memory.embedders import ImageEmbedder, TextEmbedder
from tograsp.memory.experience import Experience
from tograsp.memory.hitl import make_experience, object_crop
from tograsp.perception.parts import geometric_parts
from tograsp.perception.tabletop import segment_tabletop
from tograsp.pipeline import PipelineConfig

__all__ = ["correction_from_run"]


def correction_from_run(run_dir: str | Path, part_id: int | tuple[int, ...] | list[int], reasoning: str,
                        text_embedder: TextEmbedder, image_embedder: ImageEmbedder,
                        part_role: Literal["grasp", "avoid"] = "grasp", scene_path: str | Path | None = None,
                        source: str = "human"
                        ) -> tuple[Experience, NDArray[np.uint8]]:
    """The experience of "part ``part_id`` is the one to grasp (or keep free)" for the run in ``run_dir``.

    Parameters
    ----------
    run_dir : str or Path
        A folder written by ``tograsp demo`` or ``tograsp select`` (``decisions.jsonl``).
    part_id : int or sequence of int
        The part candidate ID(s) as drawn on ``parts.png``.
    reasoning : str
        The person's reason.
    text_embedder, image_embedder
        The embedders the store is searched with.
    part_role : {"grasp", "avoid"}
    scene_path : str or Path, optional
        The scene the run was made on (default ``run_dir/scene.npz``).
    source : str
        Who corrected.

    Returns
    -------
    (Experience, numpy.ndarray of uint8)
        The experience and the object crop to store with it.

    Raises
    ------
    FileFormatError
        If the run has no record, no parts stage, or its scene does not reproduce its part candidates.
    InputError
        If ``part_id`` is not one of the run's part candidates.
    """
    folder = Path(run_dir)
    records = list(read_jsonl(folder / "decisions.jsonl"))
    if not records:
        raise FileFormatError(describe(f"{folder / 'decisions.jsonl'}", "at least one decision record", "none"))
    record = records[-1]
    stages = {s.name: s for s in record.stages}
    parts_out = stages["parts"].output if "parts" in stages else {}
    if not parts_out.get("candidates"):
        raise FileFormatError(describe(f"the last record in {folder}", "a run with part candidates",
                                       "no parts stage output", "Run with semantic isolation or the critic on "
                                       "(the default of `tograsp demo` and `tograsp select`)."))
    labels = [c["label"] for c in parts_out["candidates"]]
    observation = load_scene(scene_path or folder / "scene.npz").observation
    config = config_from_mapping(PipelineConfig, record.config)
    segmentation = segment_tabletop(observation, config.segmenter)
    if len(segmentation.objects) == 0:
        raise FileFormatError(describe("scene", "the object of the recorded run", "no object on the table"))
    target = segmentation.objects.masks[0]
    table_z = float(stages["describe"].output["table_z_m"])
    found = geometric_parts(observation, target, table_z, config.parts)
    if list(found.candidates.labels) != labels:
        raise FileFormatError(describe("scene", f"the recorded part candidates {labels}",
                                       list(found.candidates.labels),
                                       "Pass the scene file the run was made on (--scene)."))
    parse_out = stages["parse"].output.get("task") if "parse" in stages else None
    action = parse_out["action"] if parse_out else ""
    target_object = parse_out["target_object"] if parse_out else "object"
    ids = [part_id] if isinstance(part_id, (int, np.integer)) else list(part_id)
    if not ids or not all(isinstance(i, (int, np.integer)) for i in ids):
        raise InputError(describe("part_id", "integer IDs from parts.png", repr(part_id)))
    experience = make_experience(record.instruction, action, target_object, found.candidates, [int(i) for i in ids],
                                 observation.rgb, target, found.shape, found.elongation, text_embedder,
                                 image_embedder, reasoning, part_role, source)
    return experience, object_crop(observation.rgb, target)
