"""Writing one decision to a folder: the files a person or a robot program reads afterwards.

:func:`write_selection` writes, for a :class:`~tograsp.pipeline.Selection`:

* ``overlay.png``: the numbered grasp candidates, the selected one ringed;
* ``parts.png``: the numbered part candidates, zoomed on the object (when the parts stage ran);
* ``candidates.json``: the descriptor table the critic read;
* ``selection.json``: the ranked grasps with pre-grasps and widths in the base frame,
  the decision and who made it (what a robot program executes);
* ``decisions.jsonl``: the full :class:`~tograsp.core.decision_record.DecisionRecord`, appended.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tograsp.core.decision_record import DecisionRecord, append_jsonl
from tograsp.core.observation import Observation
from tograsp.core.serialization import to_jsonable
from tograsp.grasping.descriptors import descriptor_table
from tograsp.grasping.overlay import overlay_crop_box
from tograsp.perception.marks import draw_marks, draw_marks_zoomed
from tograsp.pipeline import Selection

__all__ = ["write_selection"]


def write_selection(out_dir: str | Path, selection: Selection, observation: Observation,
                    record: DecisionRecord | None = None) -> list[str]:
    """Write the files of one decision (see the module docstring); returns their names.

    Parameters
    ----------
    out_dir : str or Path
        Created if needed.
    selection : Selection
        The pipeline's result.
    observation : Observation
        The frame it was made from (for the parts image).
    record : DecisionRecord, optional
        The record to append (default ``selection.record``; pass one with an outcome added).
    """
    from PIL import Image

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(selection.overlay).save(out / "overlay.png")
    written = ["overlay.png", "candidates.json", "selection.json", "decisions.jsonl"]
    if selection.parts is not None and len(selection.parts):
        v, u = np.nonzero(selection.parts.masks.any(axis=0))
        if len(u):
            crop = overlay_crop_box(np.stack([u, v], axis=1), (observation.width, observation.height))
            image = draw_marks_zoomed(observation.rgb, selection.parts, crop)
        else:
            image = draw_marks(observation.rgb, selection.parts)
        Image.fromarray(image).save(out / "parts.png")
        written.append("parts.png")
    (out / "candidates.json").write_text(json.dumps(descriptor_table(selection.descriptors), indent=2) + "\n")
    summary = {
        "instruction": selection.record.instruction,
        "record_id": selection.record.record_id,
        "decision": selection.decision,
        "fallbacks": selection.record.fallbacks,
        "ranked_grasps": [grasp.to_json() for grasp in selection.ranked],
        "frames": {"poses": f"T_{observation.base_frame}_from_grasp, grasp frame: x approach, y closing, "
                            f"origin at the fingertip centre; metres"},
    }
    (out / "selection.json").write_text(json.dumps(to_jsonable(summary), indent=2) + "\n")
    append_jsonl(out / "decisions.jsonl", record or selection.record)
    return written
