"""The result tables in docs/benchmarks.md say what the committed JSON under docs/results/ says.

A table is checked when a marker ``<!-- results: docs/results/NAME.json -->`` stands on one of
the three lines above it. Each row whose first cell names a task of that file (or "overall")
must carry, in order, the file's ``k/n`` counts for that row: per group for the protocol
benchmark (``task_valid_counts``), task-valid then held for an object-set benchmark
(``per_task``); for the clutter benchmark, the rows "before" and "after" (instances found,
then chose, correct and ceiling of the target choice) and one row per task (correct before,
then after); for the proposers benchmark, one row per proposer (top-1 held of the scenes); for
the threshold sweep (``tograsp bench s2-sweep``), one row per setting, named as the file names it
("text 0.7 image 0.6 instance 0.5", "gate 0.35", and "without memory"), with its segmentation
successes per split in the file's order (tune, then test). A protocol table whose header has the column
"predicted hold, held" is the hold model's confusion table instead: one row per group (and "all") of the
file's ``hold_confusion``, its four counts in the order predicted hold held / dropped, predicted slip held /
dropped; for the every-candidate hold benchmark (``tograsp bench holds``) the same columns, one row per task,
"overall" and "first ranked". Other rows are free text.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "benchmarks.md"
MARKER = re.compile(r"<!--\s*results:\s*(\S+\.json)\s*-->")
COUNT = re.compile(r"\b(\d+)/(\d+)\b")


def holds_benchmark(data: dict) -> bool:
    """Whether ``data`` is a ``tograsp bench holds`` file."""
    return "first_ranked" in data and "by_task" in data


def expected_rows(data: dict) -> dict[str, list[str]]:
    """Row name -> the k/n counts the docs must show for it, from one results file."""
    if holds_benchmark(data):
        return {name: [str(n) for n in counts] for name, counts in confusion_rows(data).items()}
    if "task_valid_counts" in data:
        groups = data["config"]["groups"]
        rows = {task: [counts[g] for g in groups] for task, counts in data["task_valid_counts"].items()}
        rows["overall"] = [data["overall"][g] for g in groups]
        return rows
    if "per_task" in data:
        rows = {task: [row["task_valid"], row["held"]] for task, row in data["per_task"].items()}
        rows["overall"] = [data["overall"]["task_valid"], data["overall"]["held"]]
        return rows
    if "instances" in data and data.get("target_choice"):
        choice = data["target_choice"]
        rows = {v: [data["instances"][v]["found"], choice[v]["chose"], choice[v]["correct"], choice[v]["ceiling"]]
                for v in data["instances"]}
        rows.update({task: [row[v]["correct"] for v in data["instances"]] for task, row in data["by_task"].items()})
        return rows
    if "retrieval_grid" in data and "gate_sweep" in data:
        splits = data["config"]["splits"]
        rows = {row["name"]: [row[split]["ssr"] for split in splits]
                for row in [*data["retrieval_grid"], *data["gate_sweep"]]}
        rows["without memory"] = [data["without_memory"][split]["ssr"] for split in splits]
        return rows
    if "proposers" in data and isinstance(data["proposers"], dict):
        return {name: [f"{row['top1_successes']}/{row['scenes']}"] for name, row in data["proposers"].items()}
    raise AssertionError(f"unknown results file kind: {sorted(data)}")


def checked_tables(text: str) -> list[tuple[str, list[list[str]]]]:
    """(results path, table rows as cells) for every marked table of ``text``."""
    lines = text.splitlines()
    found = []
    for i, line in enumerate(lines):
        match = MARKER.search(line)
        if not match:
            continue
        j = i + 1
        while j < len(lines) and j <= i + 3 and not lines[j].startswith("|"):
            j += 1
        rows = []
        while j < len(lines) and lines[j].startswith("|"):
            rows.append([c.strip() for c in lines[j].strip().strip("|").split("|")])
            j += 1
        assert rows, f"marker on line {i + 1} of {DOCS.name} has no table under it"
        found.append((match.group(1), rows))
    return found


def check_table(path: str, rows: list[list[str]]) -> int:
    return check_rows(path, json.loads((ROOT / path).read_text()), rows)


def confusion_rows(data: dict) -> dict[str, list[int]]:
    """Group (or "all"; for the holds benchmark: task, "overall", "first ranked") -> the confusion counts shown."""
    cells = data["hold_confusion"] if "hold_confusion" in data else \
        {**data["by_task"], "overall": data["overall"], "first ranked": data["first_ranked"]}
    return {name: [cell["predicted_hold"]["held"], cell["predicted_hold"]["dropped"], cell["predicted_slip"]["held"],
                   cell["predicted_slip"]["dropped"]] for name, cell in cells.items()}


def check_rows(path: str, data: dict, rows: list[list[str]]) -> int:
    """How many of ``rows`` name a row of ``data`` (each must show its counts); ``path`` names it in errors."""
    if rows and "predicted hold, held" in rows[0]:
        assert "hold_confusion" in data or holds_benchmark(data), \
            f"{path}: a hold confusion table, but the file has no hold_confusion"
        confusion = confusion_rows(data)
        compared = 0
        for cells in rows[1:]:
            name = cells[0].replace("*", "").strip()
            if name in confusion:
                shown = [int(c) for c in cells[1:5]]
                assert shown == confusion[name], f"{path}: hold row {name!r} shows {shown}, the file says " \
                                                 f"{confusion[name]}"
                compared += 1
        return compared
    expected = expected_rows(data)
    compared = 0
    for cells in rows:
        name = cells[0].replace("*", "").strip()
        if name not in expected:
            continue
        shown = [f"{a}/{b}" for a, b in COUNT.findall(" | ".join(cells[1:]))]
        assert shown[:len(expected[name])] == expected[name], (
            f"{path}: row {name!r} shows {shown}, the file says {expected[name]}")
        compared += 1
    return compared


def test_every_marked_table_matches_its_results_file():
    tables = checked_tables(DOCS.read_text())
    assert tables, "docs/benchmarks.md marks no result table"
    for path, rows in tables:
        assert (ROOT / path).is_file(), f"{path} is named in the docs but not committed"
        least = min(2, len(expected_rows(json.loads((ROOT / path).read_text()))))  # a one-proposer run has one row
        assert check_table(path, rows) >= least, f"{path}: fewer than {least} rows of its table could be checked"


def test_a_table_that_disagrees_with_its_file_is_caught(tmp_path):
    path = "docs/results/object_set_own_test.json"
    data = json.loads((ROOT / path).read_text())
    task = next(iter(data["per_task"]))
    right = [[task, data["per_task"][task]["task_valid"], data["per_task"][task]["held"]],
             ["overall", data["overall"]["task_valid"], data["overall"]["held"]]]
    assert check_table(path, right) == 2
    k, n = (int(v) for v in data["per_task"][task]["task_valid"].split("/"))
    wrong = [[task, f"{(k + 1) % (n + 1)}/{n}", data["per_task"][task]["held"]]]
    with pytest.raises(AssertionError, match="the file says"):
        check_table(path, wrong)


def test_a_hold_confusion_table_that_disagrees_with_its_file_is_caught():
    path = "docs/results/protocol_test_split.json"
    data = json.loads((ROOT / path).read_text())
    header = ["group", "predicted hold, held", "predicted hold, dropped", "predicted slip, held",
              "predicted slip, dropped", "agreement"]
    right = [header, *[[name, *map(str, counts), "-"] for name, counts in confusion_rows(data).items()]]
    assert check_table(path, right) == len(data["hold_confusion"]) >= 2
    wrong = [header, ["all", *(str(n + 1) for n in confusion_rows(data)["all"]), "-"]]
    with pytest.raises(AssertionError, match="the file says"):
        check_table(path, wrong)


def test_an_every_candidate_hold_table_is_read_per_task_overall_and_first_ranked():
    def cell(a, b, c, d):
        return {"predicted_hold": {"held": a, "dropped": b}, "predicted_slip": {"held": c, "dropped": d}}

    data = {"by_task": {"hammer_nail": cell(10, 2, 0, 3)}, "overall": cell(10, 2, 0, 3),
            "first_ranked": cell(4, 1, 0, 0)}
    header = ["task", "predicted hold, held", "predicted hold, dropped", "predicted slip, held",
              "predicted slip, dropped", "slips caught"]
    right = [header, ["hammer_nail", "10", "2", "0", "3", "3/5"], ["overall", "10", "2", "0", "3", "-"],
             ["first ranked", "4", "1", "0", "0", "-"]]
    assert check_rows("holds.json", data, right) == 3
    with pytest.raises(AssertionError, match="the file says"):
        check_rows("holds.json", data, [header, ["first ranked", "4", "0", "0", "1", "-"]])


def _sweep_row(name: str, tune: str, test: str, **keys: float) -> dict:
    return {"name": name, **keys, "tune": {"ssr": tune, "mIoU": 0.5}, "test": {"ssr": test, "mIoU": 0.4}}


def test_a_threshold_sweep_table_is_read_by_setting_name():
    data = {"config": {"splits": ["tune", "test"]},
            "retrieval_grid": [_sweep_row("text 0.7 image 0.6 instance 0.5", "12/80", "10/80", text=0.7, image=0.6,
                                          instance=0.5),
                               _sweep_row("text 0.8 image 0.7 instance 0.25", "9/80", "11/80", text=0.8, image=0.7,
                                          instance=0.25)],
            "gate_sweep": [_sweep_row("gate 0.35", "12/80", "10/80", gate=0.35)],
            "without_memory": {"tune": {"ssr": "8/80"}, "test": {"ssr": "9/80"}}}
    assert expected_rows(data) == {"text 0.7 image 0.6 instance 0.5": ["12/80", "10/80"],
                                   "text 0.8 image 0.7 instance 0.25": ["9/80", "11/80"],
                                   "gate 0.35": ["12/80", "10/80"], "without memory": ["8/80", "9/80"]}
    table = [["setting", "tune SSR", "test SSR", "tune mIoU"],
             ["**text 0.7 image 0.6 instance 0.5**", "12/80 (15%)", "10/80 (13%)", "0.50"],
             ["gate 0.35", "12/80", "10/80 (activated 40/80)", "0.50"], ["without memory", "8/80", "9/80", "0.4"],
             ["a free-text row", "1/2", "", ""]]
    assert check_rows("synthetic.json", data, table) == 3
    with pytest.raises(AssertionError, match="the file says"):  # tune and test swapped
        check_rows("synthetic.json", data, [["text 0.8 image 0.7 instance 0.25", "11/80", "9/80"]])
    test_only = {**data, "config": {"splits": ["test"]}}
    assert expected_rows(test_only)["gate 0.35"] == ["10/80"]
