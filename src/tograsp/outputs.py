"""A decision's run folder: the files a person or a robot program reads afterwards, and reading them back.

:func:`write_selection` writes, for a :class:`~tograsp.pipeline.Selection`:

* ``overlay.png``: the numbered grasp candidates, the selected one ringed;
* ``parts.png``: the numbered part candidates, zoomed on the object in the scene (when the
  parts stage made candidates), for the person who corrects a run;
* ``marks.png``: the same candidates exactly as the reasoner saw them (background whitened);
* ``objects.png``: the numbered object candidates on the scene (when more than one stood on
  the table), for the person who says which one the instruction meant;
* ``masks.npz``: what a correction needs without recomputing anything: the target
  object's mask, the object region, the part candidate masks with their IDs and labels,
  the object candidate masks with their IDs, the table height and the task region;
* ``candidates.json``: the descriptor table the critic read;
* ``selection.json``: the ranked grasps with pre-grasps and widths in the base frame,
  the decision and who made it (what a robot program executes);
* ``decisions.jsonl``: the full :class:`~tograsp.core.decision_record.DecisionRecord`, appended.

:func:`write_failure` appends the partial record of a decision that raised (every stage
up to the failed one, and the error). :func:`read_run` reads a run folder back.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tograsp.core.decision_record import DecisionRecord, append_jsonl, read_jsonl
from tograsp.core.errors import FileFormatError, ToGraspError, describe
from tograsp.core.records import Candidates
from tograsp.core.serialization import to_jsonable
from tograsp.grasping.descriptors import descriptor_table
from tograsp.grasping.overlay import overlay_crop_box
from tograsp.perception.marks import draw_marks, draw_marks_zoomed
from tograsp.pipeline import Selection

__all__ = ["RunFolder", "check_out_folder", "write_selection", "write_failure", "read_run", "MASKS_FILE", "RECORD_FILE"]

#: The decision records of a run folder (JSON lines, appended).
RECORD_FILE = "decisions.jsonl"
#: The masks of a run folder.
MASKS_FILE = "masks.npz"


def check_out_folder(out: str | Path) -> None:
    """Refuse an output path that is a file (call it before any work is done).

    Raises
    ------
    FileFormatError
        If ``out`` exists and is not a folder.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FileFormatError(describe("output folder", "a folder (or a path to create one)",
                                       f"{out}, which is a file", "Pass --out a folder path."))


def write_selection(out_dir: str | Path, selection: Selection, record: DecisionRecord | None = None) -> list[str]:
    """Write the files of one decision (see the module docstring); returns their names.

    Parameters
    ----------
    out_dir : str or Path
        Created if needed.
    selection : Selection
        The pipeline's result.
    record : DecisionRecord, optional
        The record to append (default ``selection.record``; pass one with an outcome added).

    Raises
    ------
    FileFormatError
        If ``out_dir`` is a file.
    """
    from PIL import Image

    out = Path(out_dir)
    check_out_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(selection.overlay).save(out / "overlay.png")
    written = ["overlay.png", "candidates.json", "selection.json", RECORD_FILE, MASKS_FILE]
    if selection.parts is not None and len(selection.parts) and selection.rgb is not None:
        Image.fromarray(_parts_picture(selection.parts, selection.rgb)).save(out / "parts.png")
        written.append("parts.png")
    if selection.marks_image is not None:
        Image.fromarray(selection.marks_image).save(out / "marks.png")
        written.append("marks.png")
    if selection.objects is not None and len(selection.objects) > 1 and selection.rgb is not None:
        Image.fromarray(draw_marks(selection.rgb, selection.objects)).save(out / "objects.png")
        written.append("objects.png")
    _write_masks(out / MASKS_FILE, selection)
    (out / "candidates.json").write_text(json.dumps(descriptor_table(selection.descriptors), indent=2) + "\n")
    summary = {
        "instruction": selection.record.instruction,
        "record_id": selection.record.record_id,
        "decision": selection.decision,
        "fallbacks": selection.record.fallbacks,
        "ranked_grasps": [grasp.to_json() for grasp in selection.ranked],
        "frames": {"poses": f"T_{selection.candidates_base.frame}_from_grasp, grasp frame: x approach, y closing, "
                            f"origin at the fingertip centre; metres"},
    }
    (out / "selection.json").write_text(json.dumps(to_jsonable(summary), indent=2) + "\n")
    append_jsonl(out / RECORD_FILE, record or selection.record)
    return written


def _parts_picture(parts: Candidates, observation_rgb: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """The numbered part candidates on the scene, zoomed on them."""
    v, u = np.nonzero(parts.masks.any(axis=0))
    if not len(u):
        return draw_marks(observation_rgb, parts)
    height, width = observation_rgb.shape[:2]
    return draw_marks_zoomed(observation_rgb, parts, overlay_crop_box(np.stack([u, v], axis=1), (width, height)))


def _write_masks(path: Path, selection: Selection) -> None:
    object_mask = selection.object_mask
    target = selection.target_mask if selection.target_mask is not None else object_mask
    parts, objects = selection.parts, selection.objects
    empty = np.zeros((0, *object_mask.shape), bool)
    np.savez_compressed(
        path,
        record_id=np.array(selection.record.record_id),
        target_mask=target,
        object_mask=object_mask,
        region_mask=selection.region_mask if selection.region_mask is not None else object_mask,
        part_masks=parts.masks if parts is not None else empty,
        part_ids=parts.ids if parts is not None else np.zeros(0, np.int64),
        part_labels=np.array(parts.labels if parts is not None else (), dtype=str),
        object_candidate_masks=objects.masks if objects is not None else empty,
        object_candidate_ids=objects.ids if objects is not None else np.zeros(0, np.int64),
        table_z_m=np.array(np.nan if selection.table_z_m is None else selection.table_z_m),
    )


def write_failure(out_dir: str | Path, error: ToGraspError) -> list[str]:
    """Append the partial record that ``error`` carries to the run folder; returns the names written.

    Nothing is written when the error carries no record (it did not come from a decision).
    """
    if error.record is None:
        return []
    out = Path(out_dir)
    check_out_folder(out)
    append_jsonl(out / RECORD_FILE, error.record)
    return [RECORD_FILE]


@dataclass(frozen=True, eq=False)
class RunFolder:
    """A run folder read back: its last decision record and the masks it kept.

    Attributes
    ----------
    path : Path
    record : DecisionRecord
        The last record of ``decisions.jsonl``.
    target_mask : numpy.ndarray of bool, shape (H, W)
        The object the part candidates were cut from.
    object_mask : numpy.ndarray of bool, shape (H, W)
    parts : Candidates or None
        The numbered part candidates as drawn on ``parts.png``.
    objects : Candidates or None
        The numbered object candidates as drawn on ``objects.png`` (None: none stood on the table, or
        a run of a tograsp that did not keep them).
    table_z_m : float or None
        Height of the table plane in the base frame, metres (None: not known to the run).
    """

    path: Path
    record: DecisionRecord
    target_mask: NDArray[np.bool_]
    object_mask: NDArray[np.bool_]
    parts: Candidates | None
    objects: Candidates | None = None
    table_z_m: float | None = None


def read_run(run_dir: str | Path) -> RunFolder:
    """Read a run folder written by ``tograsp demo`` or ``tograsp select``.

    Raises
    ------
    FileFormatError
        If the folder holds no decision record, or no masks file that belongs to its
        last record (a run of an older tograsp, or a folder whose files were mixed).
    """
    folder = Path(run_dir)
    records_path = folder / RECORD_FILE
    if not records_path.is_file():
        raise FileFormatError(describe(str(folder), f"a run folder with {RECORD_FILE}",
                                       "no such file" if folder.is_dir() else "no such folder",
                                       "Pass the --out folder of a `tograsp demo` or `tograsp select` run."))
    records = list(read_jsonl(records_path))
    if not records:
        raise FileFormatError(describe(str(records_path), "at least one decision record", "none"))
    record = records[-1]
    masks_path = folder / MASKS_FILE
    if not masks_path.is_file():
        raise FileFormatError(describe(str(folder), f"the run's {MASKS_FILE}", "no such file",
                                       "Runs of tograsp before record version 2 did not keep their masks; "
                                       "run the decision again."))
    with np.load(masks_path, allow_pickle=False) as data:
        if str(data["record_id"]) != record.record_id:
            raise FileFormatError(describe(str(masks_path), f"the masks of record {record.record_id}",
                                           f"those of record {data['record_id']}",
                                           "Each run needs its own folder; run the decision again."))
        part_masks = data["part_masks"].astype(bool)
        ids = data["part_ids"].astype(np.int64)
        labels = tuple(str(label) for label in data["part_labels"])
        parts = None
        if len(ids):
            parts = Candidates(part_masks, labels, np.ones(len(ids)), ("recorded",) * len(ids),
                               first_id=int(ids[0]), kind="part")
        objects = None
        if "object_candidate_ids" in data.files and len(data["object_candidate_ids"]):
            object_ids = data["object_candidate_ids"].astype(np.int64)
            objects = Candidates(data["object_candidate_masks"].astype(bool), ("object",) * len(object_ids),
                                 np.ones(len(object_ids)), ("recorded",) * len(object_ids),
                                 first_id=int(object_ids[0]), kind="object")
        table_z = float(data["table_z_m"]) if "table_z_m" in data.files else float("nan")
        return RunFolder(folder, record, data["target_mask"].astype(bool), data["object_mask"].astype(bool), parts,
                         objects, table_z if np.isfinite(table_z) else None)
