"""From a finished run to a stored correction: the terminal side of human-in-the-loop (Hi-RAGrasp 2.4).

A person runs ``tograsp demo`` or ``tograsp select``, opens ``parts.png``, and if the
reasoner's part was wrong names the right candidate: ``tograsp memory add --from DIR
--part N --reason "..."``. :func:`correction_from_run` reads the run folder back
(:func:`tograsp.outputs.read_run`): the last decision record, the target object's mask
and the numbered part candidates exactly as the run made them, so nothing is
recomputed and, in clutter, the correction lands on the object the run chose. The
scene file supplies the image (its hash must match the record's), and the
:class:`~tograsp.memory.experience.Experience` is returned with the object crop to store.

When the run chose the wrong object (or none) in clutter, the person opens ``objects.png``
and names the right one: ``tograsp memory add --from DIR --object N --reason "this is the
hammer"``. :func:`object_correction_from_run` makes the object-only experience of that
candidate, which later runs use to recognise the object among candidates.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import FileFormatError, InputError, describe
from tograsp.core.observation import Observation
from tograsp.core.serialization import hash_array
from tograsp.core.stage_results import ParseResult, PartsResult
from tograsp.io.scene import load_scene
from tograsp.memory.embedders import ImageEmbedder, TextEmbedder
from tograsp.memory.experience import Experience
from tograsp.memory.hitl import make_experience, make_object_experience, object_crop
from tograsp.outputs import RunFolder, read_run
from tograsp.perception.parts import PartsConfig, measure_object
from tograsp.perception.profile import measured_profile

__all__ = ["correction_from_run", "object_correction_from_run"]


def correction_from_run(run_dir: str | Path, part_id: int | tuple[int, ...] | list[int], reasoning: str,
                        text_embedder: TextEmbedder, image_embedder: ImageEmbedder,
                        part_role: Literal["grasp", "avoid"] = "grasp", scene_path: str | Path | None = None,
                        source: str = "human"
                        ) -> tuple[Experience, NDArray[np.uint8]]:
    """The experience of "part ``part_id`` is the one to grasp (or keep free)" for the run in ``run_dir``.

    Parameters
    ----------
    run_dir : str or Path
        A folder written by ``tograsp demo`` or ``tograsp select`` (``decisions.jsonl``, ``masks.npz``).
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
        The experience and the object crop to store with it, the chosen part tinted
        (:data:`tograsp.memory.hitl.MARK_RGB`): the exemplar image a VLM is shown on recall.

    Raises
    ------
    FileFormatError
        If the run has no record, no part candidates or no masks, or the scene is not the run's.
    InputError
        If ``part_id`` is not one of the run's part candidates.
    """
    run = read_run(run_dir)
    record = run.record
    observation = _run_scene(run, scene_path)
    if run.parts is None or not record.has_stage("parts"):
        raise FileFormatError(describe(f"the last record in {run.path}", "a run with part candidates",
                                       "no part candidates", "Run with semantic isolation or the critic on "
                                       "(the default of `tograsp demo` and `tograsp select`)."))
    parts_result: PartsResult = record.result("parts")
    ids = [part_id] if isinstance(part_id, (int, np.integer)) else list(part_id)
    if not ids or not all(isinstance(i, (int, np.integer)) for i in ids):
        raise InputError(describe("part_id", "integer IDs from parts.png", repr(part_id)))
    parse: ParseResult | None = record.result("parse") if record.has_stage("parse") else None
    task = parse.task if parse is not None else None
    action = task.action if task is not None else ""
    target_object = task.target_object if task is not None else "object"
    shape = parts_result.object_shape or "upright"
    elongation = parts_result.elongation if parts_result.elongation is not None else 1.0
    experience = make_experience(record.instruction, action, target_object, run.parts, [int(i) for i in ids],
                                 observation.rgb, run.target_mask, shape, elongation, text_embedder,
                                 image_embedder, reasoning, part_role, source,
                                 measured_profile(observation, run.target_mask, run.table_z_m))
    chosen = np.any(run.parts.masks[[run.parts.index_of(int(i)) for i in ids]], axis=0)
    return experience, object_crop(observation.rgb, run.target_mask, marked=chosen)


def _run_scene(run: RunFolder, scene_path: str | Path | None) -> Observation:
    """The observation the run was made on (its image's hash must be the record's)."""
    observation = load_scene(scene_path or run.path / "scene.npz").observation
    if hash_array(observation.rgb) != run.record.input_hashes.get("rgb"):
        raise FileFormatError(describe("scene", "the image the run was made on (its hash is in the record)",
                                       "another image", "Pass the scene file the run was made on (--scene)."))
    return observation


def object_correction_from_run(run_dir: str | Path, object_id: int, reasoning: str, text_embedder: TextEmbedder,
                               image_embedder: ImageEmbedder, name: str | None = None,
                               scene_path: str | Path | None = None, source: str = "human"
                               ) -> tuple[Experience, NDArray[np.uint8]]:
    """The object-only experience of "object candidate ``object_id`` is the ``name``" for the run in ``run_dir``.

    Parameters
    ----------
    run_dir : str or Path
        A folder written by ``tograsp demo`` or ``tograsp select`` that kept its object candidates.
    object_id : int
        The object candidate's ID as drawn on ``objects.png``.
    reasoning : str
        The person's reason.
    text_embedder, image_embedder
        The embedders the store is searched with.
    name : str, optional
        What the object is (default: the object the instruction named, as parsed).
    scene_path : str or Path, optional
        The scene the run was made on (default ``run_dir/scene.npz``).
    source : str
        Who corrected.

    Returns
    -------
    (Experience, numpy.ndarray of uint8)
        The experience (``part_role="object"``) and the candidate's crop to store with it.

    Raises
    ------
    FileFormatError
        If the run kept no object candidates or no table height, or the scene is not the run's.
    InputError
        If ``object_id`` is not one of the run's object candidates, or no name is known.
    """
    run = read_run(run_dir)
    record = run.record
    if run.objects is None or run.table_z_m is None:
        raise FileFormatError(describe(f"the run in {run.path}", "a run that kept its object candidates and table "
                                       "height in masks.npz", "a run without them (none stood on the table, or an "
                                       "older tograsp wrote it)", "Run the decision again with this tograsp."))
    observation = _run_scene(run, scene_path)
    if isinstance(object_id, bool) or not isinstance(object_id, (int, np.integer)):
        raise InputError(describe("object_id", "an integer ID from objects.png", repr(object_id)))
    mask = run.objects.masks[run.objects.index_of(int(object_id))]
    parse: ParseResult | None = record.result("parse") if record.has_stage("parse") else None
    task = parse.task if parse is not None else None
    target = (name if name is not None else task.target_object if task is not None else "").strip()
    if not target:
        raise InputError(describe("name", "what the object is (e.g. 'hammer')", "nothing: the run parsed no object",
                                  "Say it (--name)."))
    geometry = measure_object(observation, mask, run.table_z_m, PartsConfig())
    experience = make_object_experience(record.instruction, task.action if task is not None else "", target,
                                        observation.rgb, mask, geometry.shape, max(geometry.elongation, 1.0),
                                        text_embedder, image_embedder, reasoning, source,
                                        measured_profile(observation, mask, run.table_z_m))
    return experience, object_crop(observation.rgb, mask)
