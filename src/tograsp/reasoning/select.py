"""Fine-stage selection (Hi-RAGrasp 2.2, S1 III-A): which part candidates are the task region.

The part candidates come labelled with geometric cues ("handle-like protrusion",
"narrow thick end", "body", "top"); the rule reasoner maps the task's grasp and avoid
parts to cues through its knowledge (:func:`tograsp.reasoning.knowledge.part_cue`)
and picks the candidates whose labels carry every word of the cue. When no
candidate carries the grasp part's cue (it is hidden, or the cue failed), the region
becomes the object minus the avoided parts, and the selection says so. For tasks that
keep the top clear (pouring), candidates tagged ``upper`` are left out of the region
when others carry the cue: the hand body would reach the lid from there; not when the
tops the task avoids are only kept untouched (hanging's rim,
:func:`~tograsp.reasoning.knowledge.only_untouched`), which the hand may pass beside.
"""

from __future__ import annotations

from tograsp.core.records import Candidates, PartSelection, TaskSpec
from tograsp.reasoning.knowledge import ACTIONS, label_is_part, label_matches, only_untouched, part_cue

__all__ = ["PartSelection", "label_matches", "select_task_region", "select_with_exemplar", "part_roles_by_label"]


def part_roles_by_label(task: TaskSpec, labels: tuple[str, ...] | list[str]) -> dict[str, str]:
    """Label -> ``"grasp:<part>"``, ``"avoid:<part>"`` or ``"other"`` for the task (first match wins)."""
    roles: dict[str, str] = {}
    for label in labels:
        role = "other"
        for kind, parts in (("grasp", task.grasp_parts), ("avoid", task.avoid_parts)):
            for part in parts:
                if role == "other" and label_is_part(task.target_object, part, label):
                    role = f"{kind}:{part}"
        roles[label] = role
    return roles


def select_task_region(task: TaskSpec, parts: Candidates) -> PartSelection:
    """Choose the task region among ``parts`` for ``task`` (see the module docstring)."""
    ids = [int(i) for i in parts.ids]
    roles = part_roles_by_label(task, parts.labels)
    grasp_ids: tuple[int, ...] = ()
    tops = [p for p in task.avoid_parts if part_cue(task.target_object, p) == "top"]
    top_kept_clear = not only_untouched(task.action, task.target_object, tops)
    for part in task.grasp_parts:  # most preferred part first; take the first one that is visible
        found = tuple(i for i, label in zip(ids, parts.labels, strict=True)
                      if label_is_part(task.target_object, part, label))
        action = ACTIONS.get(task.action)
        if action is not None and action.approach_for(task.target_object) == "side" and top_kept_clear:
            lower = tuple(i for i in found if "upper" not in parts.labels[i - parts.first_id].split())
            found = lower or found
        if found:
            grasp_ids, chosen = found, part
            break
    avoid_ids = tuple(i for i, label in zip(ids, parts.labels, strict=True) if roles[label].startswith("avoid:"))
    if grasp_ids:
        labels = sorted({parts.labels[i - parts.first_id] for i in grasp_ids})
        return PartSelection(grasp_ids, avoid_ids, grasp_ids,
                             f"the {task.action} task takes the {chosen} of the {task.target_object}; "
                             f"candidates {list(grasp_ids)} ({', '.join(labels)}) carry its cue", "rule")
    region = tuple(i for i in ids if i not in avoid_ids)
    wanted = ", ".join(task.grasp_parts) or "any part"
    reason = (f"no part candidate carries the cue of the {wanted} (labels: {list(parts.labels)}); "
              f"region = the object minus the parts to avoid {list(avoid_ids)}")
    return PartSelection((), avoid_ids, region, reason, "rule", fallback_reason=reason)


def select_with_exemplar(task: TaskSpec | None, parts: Candidates, cue: str, role: str, source: str,
                         reason: str = "") -> PartSelection:
    """Exemplar-aligned selection (Hi-RAGrasp 2.7): the candidates carrying a retrieved experience's cue.

    Parameters
    ----------
    task : TaskSpec or None
        The parsed task; its avoid parts still stay free (and with ``role="avoid"`` its
        grasp parts are the fallback region).
    parts : Candidates
        The part candidates of this object.
    cue : str
        The label of the part the person chose in the experience.
    role : {"grasp", "avoid"}
        Whether that part is where to grasp or a part to keep free.
    source : str
        ``"experience:<id>"``.
    reason : str
        Why the experience was retrieved (kept in the reasoning).

    Returns
    -------
    PartSelection
        With ``fallback_reason`` set (and the rule's choice) when no candidate carries the cue.
    """
    ids = [int(i) for i in parts.ids]
    matching = tuple(i for i, label in zip(ids, parts.labels, strict=True) if label_matches(label, cue))
    rule = select_task_region(task, parts) if task is not None else None
    if not matching:
        why = f"no part candidate carries the experience's cue {cue!r} (labels: {list(parts.labels)})"
        if rule is None:
            return PartSelection((), (), tuple(ids), why, source, fallback_reason=why)
        return PartSelection(rule.grasp_ids, rule.avoid_ids, rule.region_ids, f"{why}; {rule.reasoning}", rule.source,
                             fallback_reason=why)
    if role == "avoid":
        avoid = tuple(sorted(set(matching) | set(rule.avoid_ids if rule else ())))
        region = tuple(i for i in ids if i not in avoid)
        why = f"aligned with a corrected exemplar: keep the {cue} ({list(matching)}) free. {reason}"
        if not region:
            note = f"every part candidate is to be kept free ({list(avoid)}); region = the whole object"
            return PartSelection((), avoid, tuple(ids), f"{why} {note}", source, fallback_reason=note)
        return PartSelection((), avoid, region, why, source)
    avoid = tuple(i for i in (rule.avoid_ids if rule else ()) if i not in matching)
    return PartSelection(matching, avoid, matching,
                         f"aligned with a corrected exemplar: grasp the {cue} ({list(matching)}). {reason}", source)
