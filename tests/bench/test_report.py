"""`tograsp bench report`: the HTML page from benchmark JSON, read back with the standard library's parser and,
when Debian's chromium and chromium-driver are there, rendered in a real headless Chromium."""

from __future__ import annotations

import base64
import builtins
import copy
import io
import json
import re
import shutil
import sys
from collections import Counter
from html.parser import HTMLParser
from pathlib import Path

import pytest

from tograsp.bench.report import (
    KINDS,
    ReportConfig,
    build_report,
    detect_kind,
    load_results,
    write_report,
)
from tograsp.bench.stats import fisher_p, rate
from tograsp.cli import main
from tograsp.core.errors import BackendUnavailableError, ConfigError, FileFormatError, InputError

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
PROTOCOL = RESULTS / "protocol_test_split.json"
OBJECT_SET = RESULTS / "object_set_own_test.json"
CLUTTER = RESULTS / "clutter_test.json"
SWEEP = RESULTS / "s2_sweep.json"
HOSTILE = "<script>alert(1)</script>"

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
try:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
except ImportError:
    webdriver = None  # type: ignore[assignment]
needs_chromium = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER and webdriver is not None),
                                    reason="needs selenium, Debian's chromium and chromium-driver (.ci/run installs "
                                           "them)")


def _has_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


needs_matplotlib = pytest.mark.skipif(not _has_matplotlib(), reason="the charts need matplotlib (tograsp[sim])")


class Page(HTMLParser):
    """What a reader sees: tables (class, caption, rows of cell texts), images, links, every start tag."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.tables: list[dict] = []
        self.images: list[dict] = []
        self.links: list[str] = []
        self.tags: Counter[str] = Counter()
        self.sections: list[dict] = []
        self.trials: list[dict] = []
        self.title = ""
        self._stack: list[str] = []
        self._cell: list[str] | None = None
        self._row: list[str] | None = None
        self._caption: list[str] | None = None
        self._trial_text: list[str] | None = None
        self._trial_depth = 0
        self._in_title = False
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags[tag] += 1
        if tag == "table":
            self.tables.append({"class": a.get("class"), "caption": "", "rows": []})
        elif tag == "caption":
            self._caption = []
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "img":
            self.images.append(a)
        elif tag == "a" and "href" in a:
            self.links.append(a["href"])
        elif tag == "section":
            self.sections.append(a)
        elif tag == "title":
            self._in_title = True
        if tag == "div":
            if self._trial_text is not None:
                self._trial_depth += 1
            elif "trial" in (a.get("class") or "").split():
                self.trials.append(a)
                self._trial_text, self._trial_depth = [], 1

    def handle_endtag(self, tag):
        if tag == "caption" and self._caption is not None:
            self.tables[-1]["caption"] = "".join(self._caption)
            self._caption = None
        elif tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell))
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1]["rows"].append(self._row)
            self._row = None
        elif tag == "title":
            self._in_title = False
        elif tag == "div" and self._trial_text is not None:
            self._trial_depth -= 1
            if self._trial_depth == 0:
                self.trials[-1]["text"] = "".join(self._trial_text)
                self._trial_text = None

    def handle_data(self, data):
        for sink in (self._cell, self._caption, self._trial_text):
            if sink is not None:
                sink.append(data)
        if self._in_title:
            self.title += data

    def table(self, cls: str, index: int = 0) -> list[list[str]]:
        """The rows (header first) of the ``index``-th table of class ``cls``."""
        return [t for t in self.tables if t["class"] == cls][index]["rows"]


def _pct(share: float) -> str:
    return f"{share * 100:.1f}%"


def _load(path: Path) -> dict:
    return json.loads(path.read_text())


def _protocol_dict(**extra) -> dict:
    """A small hand-made protocol result: two tasks, two groups, counts as 's/n' strings only."""
    data = {
        "config": {"tasks": ["pour", "hammer"], "groups": ["A", "D"], "trials": 4, "seed": 0, "camera": "angled"},
        "task_valid_counts": {"pour": {"A": "1/4", "D": "3/4"}, "hammer": {"A": "0/4", "D": "4/4"}},
        "overall": {"A": "1/8", "D": "7/8"},
        "tests": {"D_vs_A": {"p_value": fisher_p(7, 8, 1, 8), "test": "Fisher's exact, two-sided"}},
    }
    data.update(extra)
    return data


def _object_set_dict(reason: str = "object not lifted", task: str = "cut") -> dict:
    trials = [{"task": task, "seed": s, "held": s < 2, "task_valid": s == 0,
               "reasons": [] if s == 0 else [reason], "error": None} for s in range(3)]
    return {
        "config": {"object_set": "own", "tasks": [task], "trials": 3, "group": "D", "split": "test"},
        "per_task": {task: {"task_valid": "1/3", "task_valid_count": 1, "held": "2/3", "held_count": 2,
                            "trials": 3, "errors": 0, "failure_reasons": {reason: 2},
                            "fallbacks": {"parts: no object": 1}}},
        "overall": {"task_valid": "1/3", "task_valid_count": 1, "held": "2/3", "held_count": 2, "trials": 3,
                    "errors": 0, "failure_reasons": {reason: 2}, "fallbacks": {}},
        "trials": trials,
    }


# --------------------------------------------------------------------------------------------- kinds and pages


def test_every_committed_results_file_gets_its_section_and_kind():
    paths = sorted(RESULTS.glob("*.json"))
    results = [load_results(p) for p in paths]
    page = Page(build_report(results, [p.name for p in paths], ReportConfig(charts="never")))
    kinds = {p.name: detect_kind(r) for p, r in zip(paths, results, strict=True)}
    assert kinds["protocol_test_split.json"] == "protocol"
    assert kinds["object_set_own_test.json"] == kinds["object_set_robosuite.json"] == "object_set"
    assert kinds["proposers_widened_generator.json"] == "generic"
    assert kinds["clutter_test.json"] == kinds["clutter_tune.json"] == "clutter"
    assert kinds["s2_sweep.json"] == "threshold_sweep"
    assert [s["data-kind"] for s in page.sections] == [kinds[p.name] for p in paths]
    assert set(kinds.values()) <= set(KINDS)
    assert page.title == "tograsp benchmark report"
    assert len([t for t in page.tables if t["class"] == "config"]) == len(paths)
    # per-trial rows: one cell each
    assert len(page.trials) == sum(len(r.get("trials", [])) for r in results)


def test_clutter_tables_equal_the_json():
    data = _load(CLUTTER)
    page = Page(build_report([data], ["clutter test"], ReportConfig(charts="never")))
    header, *rows = page.table("clutter-readings")
    assert header[:2] == ["reading", "instances found"] and [r[0] for r in rows] == list(data["instances"])
    for row in rows:
        found = data["instances"][row[0]]
        chosen = data["target_choice"][row[0]]
        assert row[1:4] == [found["found"], str(found["mean_iou"]), str(found["under_segmentations"])]
        assert row[5:8] == [chosen["chose"], chosen["correct"], chosen["ceiling"]]
    header, *rows = page.table("clutter-tasks")
    assert [r[0] for r in rows] == list(data["by_task"])
    assert all(r[1] == data["by_task"][r[0]]["before"]["correct"] for r in rows)
    assert len(page.trials) == len(data["trials"])
    valid = {(t["data-task"], t["data-seed"]) for t in page.trials if t["data-outcome"] == "valid"}
    assert valid == {(r["task"], str(r["seed"])) for r in data["trials"] if r["before"]["correct"]}


def test_threshold_sweep_table_equals_the_json():
    data = _load(SWEEP)
    page = Page(build_report([data], ["s2 sweep"], ReportConfig(charts="never")))
    header, *rows = page.table("sweep")
    assert header[:3] == ["setting", "tune SSR", "tune trials"] and "test mIoU" in header
    settings = [*data["retrieval_grid"], *data["gate_sweep"]]
    assert [r[0] for r in rows] == [row["name"] for row in settings] + ["without memory"]
    for row, setting in zip(rows, [*settings, {"name": "without memory", **data["without_memory"]}], strict=True):
        for split, offset in (("tune", 1), ("test", 8)):
            k, n = (int(v) for v in setting[split]["ssr"].split("/"))
            expected = rate(k, n)
            assert row[offset:offset + 6] == [str(k), str(n), _pct(expected.share), _pct(expected.low),
                                              _pct(expected.high), str(setting[split]["mIoU"])]
    chosen = dict(page.table("sweep-chosen")[1:])
    assert chosen == {"retrieval": data["chosen"]["retrieval"]["name"], "gate": data["chosen"]["gate"]["name"]}


def test_object_set_table_equals_the_json():
    data = _load(OBJECT_SET)
    page = Page(build_report([data], ["own test"], ReportConfig(charts="never")))
    header, *rows = page.table("task-rates")
    assert header[:6] == ["task", "task-valid successes", "task-valid trials", "task-valid rate", "Wilson 95% low",
                          "Wilson 95% high"]
    assert [r[0] for r in rows] == [*data["per_task"], "overall"]
    for row in rows:
        source = data["overall"] if row[0] == "overall" else data["per_task"][row[0]]
        expected = rate(source["task_valid_count"], source["trials"])
        assert row[1:6] == [str(expected.successes), str(expected.trials), _pct(expected.share), _pct(expected.low),
                            _pct(expected.high)]
        assert row[6] == str(source["held_count"]) and row[8] == str(source["errors"])
    header, *rows = page.table("failures")
    counted = Counter({(r[0], r[1]): int(r[2]) for r in rows})
    assert counted == Counter({(t, reason): n for t, row in data["per_task"].items()
                               for reason, n in row["failure_reasons"].items()})
    config = dict(page.table("config")[1:])
    assert config["object_set"] == "own" and config["trials"] == str(data["config"]["trials"])
    assert config["split_applied"] == "true"


def test_protocol_tables_equal_the_json_and_its_intervals():
    data = _load(PROTOCOL)
    page = Page(build_report([data], ["protocol"], ReportConfig(charts="never")))
    header, *rows = page.table("group-rates")
    assert header[0] == "group" and [r[0] for r in rows] == data["config"]["groups"]
    for row in rows:
        stored = data["rates"][row[0]]["overall"]
        # the recomputed Wilson interval is the one the benchmark stored
        assert row[1:6] == [str(stored["successes"]), str(stored["trials"]), _pct(stored["share"]),
                            _pct(stored["low"]), _pct(stored["high"])]
        assert row[6] == data["with_retry"][row[0]]
    _, *rows = page.table("task-rates")
    assert len(rows) == len(data["config"]["tasks"]) * len(data["config"]["groups"])
    for task, group, s, n, share, low, high in rows:
        stored = data["rates"][group][task]
        assert (int(s), int(n)) == (stored["successes"], stored["trials"])
        assert [share, low, high] == [_pct(stored["share"]), _pct(stored["low"]), _pct(stored["high"])]
        assert f"{s}/{n}" == data["task_valid_counts"][task][group]
    _, *rows = page.table("tests")
    assert {r[0]: r[1] for r in rows} == {k: f"{v['p_value']:.4g}" for k, v in data["tests"].items()}
    assert all(r[1] == r[2] for r in rows)  # the file's p-values are those of its counts
    header, *rows = page.table("failure-modes")
    groups = header[1:]
    assert {(r[0], g): int(v) for r in rows for g, v in zip(groups, r[1:], strict=True)} == \
        {(m, g): n for g, modes in data["failure_modes"].items() for m, n in modes.items()}
    header, *rows = page.table("failures")
    assert header[-1] == "trials" and header[2:-1] == [f"group {g}" for g in data["config"]["groups"]]
    failed = [t for t in data["trials"] if not t["task_valid"]]
    for task in data["config"]["tasks"]:
        # every failed trial gives at least one reason; "no reachable candidate" is counted once per trial
        reasons = {r[1]: int(r[-1]) for r in rows if r[0] == task}
        assert reasons.get("no reachable candidate", 0) == sum(
            "no reachable candidate" in t["reasons"] for t in failed if t["task"] == task)
        assert sum(reasons.values()) >= sum(t["task"] == task for t in failed)
    assert {r[0] for r in rows} <= set(data["config"]["tasks"])
    outcomes = Counter(cell["data-outcome"] for cell in page.trials)
    assert outcomes["valid"] == sum(t["task_valid"] for t in data["trials"])
    assert len(page.trials) == len(data["trials"])
    header, *rows = page.table("hold-confusion")  # the hold model against the simulated outcome
    assert header[0] == "group" and [r[0] for r in rows] == list(data["hold_confusion"])
    for name, *cells in rows:
        stored = data["hold_confusion"][name]
        assert [int(c) for c in cells[:5]] == [stored["predicted_hold"]["held"], stored["predicted_hold"]["dropped"],
                                               stored["predicted_slip"]["held"], stored["predicted_slip"]["dropped"],
                                               stored["executed"]]
        assert cells[5] == f"{stored['agreement'] * 100:.0f}%"


def test_a_hand_made_protocol_with_count_strings_only():
    data = _protocol_dict()
    page = Page(build_report([data], ["small"], ReportConfig(charts="never", confidence=0.9)))
    header, *rows = page.table("group-rates")
    assert header[4] == "Wilson 90% low"
    expected = {"A": rate(1, 8, 0.9), "D": rate(7, 8, 0.9)}
    assert {r[0]: r[1:6] for r in rows} == {
        g: [str(e.successes), str(e.trials), _pct(e.share), _pct(e.low), _pct(e.high)] for g, e in expected.items()}
    _, *rows = page.table("task-rates")
    assert [(r[0], r[1], r[2], r[3]) for r in rows] == [("pour", "A", "1", "4"), ("pour", "D", "3", "4"),
                                                        ("hammer", "A", "0", "4"), ("hammer", "D", "4", "4")]
    (_, (name, p_file, p_again, test)) = page.table("tests")
    assert name == "D_vs_A" and p_file == p_again == f"{fisher_p(7, 8, 1, 8):.4g}" and test.startswith("Fisher")
    assert not page.trials  # no per-trial rows: no grid, and the page says how to get the reasons
    assert "--per-trial" in build_report([data], ["small"], ReportConfig(charts="never"))


def test_a_generic_file_gets_a_key_value_summary_and_a_note():
    data = {"config": {"scenes": 2}, "proposers": {"antipodal": {"top1_success": 0.5, "by_family": {"box": "1/2"}}},
            "total_s": 3.25, "trials": [{"task": "box", "seed": 0, "iou": 0.9}, {"task": "box", "seed": 1, "ok": False,
                                                                               "reasons": ["empty mask"]}]}
    text = build_report([data], ["other.json"], ReportConfig(charts="never"))
    page = Page(text)
    assert page.sections[0]["data-kind"] == "generic"
    rows = dict(page.table("summary")[1:])
    assert rows == {"proposers.antipodal.top1_success": "0.5", "proposers.antipodal.by_family.box": "1/2",
                    "total_s": "3.25"}
    assert "not one of the benchmarks the report knows" in text
    assert [c["data-outcome"] for c in page.trials] == ["unknown", "failed"]
    assert page.table("failures")[1:] == [["box", "empty mask", "1"]]  # a row without an outcome is not a failure


def test_strings_from_the_json_are_escaped_everywhere():
    data = _object_set_dict(reason=HOSTILE, task='cut"><img src=x onerror=alert(2)>')
    data["config"]["instructions"] = {"cut": HOSTILE}
    protocol = _protocol_dict(config={"tasks": ["pour", "hammer"], "groups": ["A", "D"], "note": HOSTILE})
    text = build_report([data, protocol], [HOSTILE, "b"], ReportConfig(page_title=HOSTILE, charts="never"))
    assert HOSTILE not in text and "<img src=x" not in text
    page = Page(text)
    assert page.tags["script"] == 0
    assert all(img.get("src", "").startswith("data:") for img in page.images)
    assert page.title == HOSTILE  # shown as text
    _, *rows = page.table("failures")
    assert [r[1] for r in rows] == [HOSTILE]
    assert any(HOSTILE in cell["text"] and cell["data-task"] == data["config"]["tasks"][0] for cell in page.trials)
    assert HOSTILE in dict(page.table("config", 1)[1:])["note"]


# --------------------------------------------------------------------------------------------- errors


@pytest.mark.parametrize(("content", "error", "match"), [
    (None, InputError, "no such file"),
    ("{not json", FileFormatError, "not valid JSON"),
    ("[1, 2]", FileFormatError, "a JSON object at the top level"),
    (b"\xff\xfe{}", FileFormatError, "UTF-8"),
])
def test_a_bad_results_file_names_itself(tmp_path, content, error, match):
    path = tmp_path / "bad-results.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(error, match=match) as caught:
        write_report([path], tmp_path / "report.html")
    assert "bad-results.json" in str(caught.value) and "expected" in str(caught.value)
    assert not (tmp_path / "report.html").exists()


def test_a_results_file_that_lacks_what_its_kind_needs_names_the_file_and_key(tmp_path):
    bad = _protocol_dict()
    del bad["task_valid_counts"]["hammer"]
    path = tmp_path / "broken-protocol.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(FileFormatError, match=r"broken-protocol\.json: task_valid_counts: expected a key 'hammer'"):
        write_report([path], tmp_path / "r.html")
    too_many = _protocol_dict(task_valid_counts={"pour": {"A": "5/4", "D": "1/4"}, "hammer": {"A": "0/4", "D": "0/4"}})
    with pytest.raises(FileFormatError, match=r"x\.json: task_valid_counts\.pour\.A: expected successes <= trials"):
        build_report([too_many], ["x.json"])
    objects = _object_set_dict()
    objects["per_task"]["cut"]["task_valid_count"] = "one"
    with pytest.raises(FileFormatError, match="per_task.cut.task_valid_count: expected an integer >= 0"):
        build_report([objects], ["y.json"])


def test_bad_arguments_and_settings_are_refused(tmp_path):
    with pytest.raises(InputError, match="one or more JSON files"):
        write_report([], tmp_path / "r.html")
    with pytest.raises(InputError, match="a file other than the results files"):
        write_report([PROTOCOL], PROTOCOL)
    with pytest.raises(InputError, match="an HTML file path"):
        write_report([PROTOCOL], tmp_path)
    with pytest.raises(InputError, match="non-empty sequence"):
        build_report([])
    with pytest.raises(InputError, match="one per result"):
        build_report([_protocol_dict()], ["a", "b"])
    for bad in ({"charts": "sometimes"}, {"confidence": 1.0}, {"thumbnail_px": 0}, {"page_title": " "},
                {"image_keys": ["overlay"]}):
        with pytest.raises(ConfigError, match="ReportConfig"):
            ReportConfig(**bad)


# --------------------------------------------------------------------------------------------- charts


@needs_matplotlib
def test_charts_are_embedded_pngs_one_per_rate_table():
    from PIL import Image

    text = build_report([_load(PROTOCOL), _load(OBJECT_SET)], ["p", "o"], ReportConfig(charts="always"))
    page = Page(text)
    charts = [img for img in page.images if img.get("class") == "chart"]
    assert len(charts) == 3  # protocol: per group and per task x group; object set: per task
    for img in charts:
        assert img["src"].startswith("data:image/png;base64,")
        with Image.open(io.BytesIO(base64.b64decode(img["src"].split(",", 1)[1]))) as picture:
            assert picture.format == "PNG" and picture.width > 200 and picture.height > 100
    assert 'id="charts-note"' not in text


def test_without_matplotlib_the_page_is_written_without_charts_and_says_why(tmp_path, monkeypatch, caplog):
    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    out = write_report([PROTOCOL], tmp_path / "report.html")
    text = out.read_text()
    page = Page(text)
    assert not [img for img in page.images if img.get("class") == "chart"]
    assert "Charts left out" in text and "pip install &#x27;tograsp[sim]&#x27;" in text
    assert page.table("group-rates")  # the tables are all there
    assert "charts left out" in caplog.text
    with pytest.raises(BackendUnavailableError, match=r"matplotlib installed.*tograsp\[sim\]"):
        build_report([_protocol_dict()], ["x"], ReportConfig(charts="always"))


# --------------------------------------------------------------------------------------------- trial attachments


def test_trial_rows_with_an_overlay_and_a_record_get_a_thumbnail_and_a_relative_link(tmp_path):
    from PIL import Image

    results_dir = tmp_path / "results"
    run = results_dir / "runs" / "cut seed 0"
    run.mkdir(parents=True)
    Image.new("RGB", (640, 480), (200, 30, 30)).save(run / "overlay.png")
    (run / "decisions.jsonl").write_text("{}\n")
    folder_run = results_dir / "runs" / "folder"
    folder_run.mkdir()
    Image.new("RGB", (64, 48), (0, 90, 0)).save(folder_run / "overlay.png")
    data = _object_set_dict()
    data["trials"][0].update(overlay="runs/cut seed 0/overlay.png", record="runs/cut seed 0/decisions.jsonl")
    data["trials"][1].update(overlay="runs/missing.png")
    data["trials"][2].update(run_dir="runs/folder")
    (results_dir / "objects.json").write_text(json.dumps(data))
    out = write_report([results_dir / "objects.json"], tmp_path / "site" / "report.html",
                       ReportConfig(charts="never", thumbnail_px=120))
    page = Page(out.read_text())
    thumbs = [img for img in page.images if img.get("class") == "thumb"]
    assert len(thumbs) == 2
    with Image.open(io.BytesIO(base64.b64decode(thumbs[0]["src"].split(",", 1)[1]))) as picture:
        assert max(picture.size) == 120 and picture.getpixel((5, 5))[:3] == (200, 30, 30)
    assert "../results/runs/cut%20seed%200/decisions.jsonl" in page.links
    assert "../results/runs/folder" in page.links
    assert (out.parent / "../results/runs/cut seed 0/decisions.jsonl").resolve().is_file()
    assert "image not found: runs/missing.png" in page.trials[1]["text"]
    assert not re.search(r"(?:src|href)=\"(?:https?:|//|javascript:)", out.read_text())


# --------------------------------------------------------------------------------------------- command line


def test_the_cli_writes_the_report(tmp_path, capsys):
    out = tmp_path / "report.html"
    assert main(["bench", "report", str(PROTOCOL), str(OBJECT_SET), "--out", str(out), "--charts", "never",
                 "--title", "Issue 10 results"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out} (2 results file(s))"
    page = Page(out.read_text())
    assert page.title == "Issue 10 results"
    assert [s["data-kind"] for s in page.sections] == ["protocol", "object_set"]


def test_the_cli_reports_a_bad_file_in_one_line(tmp_path, capsys):
    missing = tmp_path / "nothing-here.json"
    assert main(["bench", "report", str(PROTOCOL), str(missing), "--out", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tograsp: InputError: results file")
    assert "nothing-here.json" in err and "no such file" in err
    assert not (tmp_path / "r.html").exists()


# --------------------------------------------------------------------------------------------- a real browser


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = tmp_path_factory.mktemp("chromium-profile")
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-quic", f"--user-data-dir={profile}", "--window-size=1250,1400"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


@needs_chromium
@needs_matplotlib
def test_the_report_renders_in_headless_chromium(tmp_path, browser):
    data = copy.deepcopy(_load(OBJECT_SET))
    data["trials"][0]["reasons"] = [HOSTILE]
    (tmp_path / "objects.json").write_text(json.dumps(data))
    out = write_report([PROTOCOL, tmp_path / "objects.json"], tmp_path / "report.html",
                       ReportConfig(page_title="Bench report (browser)"))
    page = Page(out.read_text())
    browser.get(out.resolve().as_uri())
    assert browser.title == "Bench report (browser)"
    assert browser.execute_script("return document.querySelectorAll('table').length") == len(page.tables) >= 10
    widths = browser.execute_script(
        "return Array.from(document.querySelectorAll('img.chart')).map(i => i.complete ? i.naturalWidth : -1)")
    assert len(widths) == 3 and all(w > 0 for w in widths)
    assert browser.execute_script("return document.scripts.length") == 0
    cells = browser.execute_script("return document.querySelectorAll('div.trial').length")
    assert cells == len(data["trials"]) + len(_load(PROTOCOL)["trials"])
    first = browser.execute_script(
        "return document.querySelector('section[data-kind=object_set] div.trial .reason').textContent")
    assert first == HOSTILE  # shown as text, not run
    browser.save_screenshot(str(tmp_path / "report.png"))
    assert (tmp_path / "report.png").stat().st_size > 10_000
