"""One self-contained HTML page from the benchmarks' JSON files (``tograsp bench report``).

The page is a single file a reviewer can open, mail or attach: the styles are inline, the charts
and thumbnails are PNG ``data:`` URIs, it loads nothing from anywhere and runs no JavaScript (its
Content-Security-Policy forbids scripts and every source but ``data:`` images). Every string that
comes from a results file is HTML-escaped.

For each results file the page shows

* a title naming the benchmark, recognised from the file's keys (:func:`detect_kind`): the
  evaluation protocol (``tograsp bench protocol --json``), the object-set benchmark
  (``tograsp bench objects --set ... --json``); any other file gets a key/value table of its
  summary and a note saying so;
* the resolved configuration as a small table;
* successes / trials per group (protocol) or task (object set) with Wilson intervals recomputed
  from the counts (:func:`tograsp.bench.stats.rate`), the protocol's Fisher p-values (the file's,
  and recomputed from its counts), and a bar chart of the rates with the intervals as error bars;
* the failure reasons per task, counted (numbers replaced by N, as the object-set benchmark
  does, so that "within 7 mm" and "within 13 mm" are one reason);
* with per-trial rows (``--per-trial``), a grid of one cell per trial: task, group, seed, a
  colour for the outcome and the reasons. A row that names an overlay image or a decision record
  (keys in :attr:`ReportConfig.image_keys` / :attr:`ReportConfig.record_keys`, paths relative to
  the results file) gets the image as a thumbnail and a link to the record, relative to the page.

The charts need matplotlib (``pip install 'tograsp[sim]'``, the extra the benchmarks need); without
it the page is still written, without charts, and says so (``ReportConfig.charts = "auto"``).
"""

from __future__ import annotations

import base64
import html
import io
import json
import logging
import os
import re
import urllib.parse
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tograsp.bench.stats import Rate, fisher_p, rate
from tograsp.core.errors import BackendUnavailableError, ConfigError, FileFormatError, InputError, describe

__all__ = ["CHARTS_INSTALL", "KINDS", "ReportConfig", "detect_kind", "load_results", "build_report", "write_report"]

logger = logging.getLogger(__name__)

#: How to get the charts' dependency (matplotlib).
CHARTS_INSTALL = "pip install 'tograsp[sim]'"

#: The benchmark kinds the report recognises; any other file is shown as ``"generic"``.
KINDS = ("protocol", "object_set", "clutter", "threshold_sweep", "generic")

_CHART_MODES = ("auto", "always", "never")

#: Outcome of a trial row -> (CSS class, label), in the legend's order.
_OUTCOMES = {"valid": "task-valid", "held": "held, not task-valid", "failed": "failed", "error": "error",
             "unknown": "no outcome"}

_PALETTE = ("#3b6fb6", "#e08a2c", "#4d9a57", "#b8453f", "#7d5ba6", "#8c6d3f", "#d16fa6", "#6f6f6f")

_CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;color:#1d1d1f;margin:0 auto;
max-width:1200px;padding:16px 24px 48px}
h1{font-size:24px;margin:8px 0 4px}h2{font-size:20px;margin:32px 0 2px;border-top:2px solid #ccd;padding-top:14px}
h3{font-size:16px;margin:20px 0 6px}
.source{color:#555;margin:0 0 8px;font-family:ui-monospace,Menlo,monospace;font-size:12px}
.note{background:#fff6dc;border-left:4px solid #e0b030;padding:6px 10px;margin:8px 0}
.explain{color:#444;max-width:900px}
table{border-collapse:collapse;margin:6px 0 12px;font-size:13px}
caption{text-align:left;font-weight:600;padding:2px 0 4px}
th,td{border:1px solid #d4d4dc;padding:3px 8px;vertical-align:top;text-align:left}
th{background:#eef0f6}td.num{text-align:right;font-variant-numeric:tabular-nums}
td.text{white-space:pre-line;max-width:700px}
tr.total td{font-weight:600;background:#f6f7fb}
img.chart{display:block;max-width:100%;margin:6px 0 14px;border:1px solid #e2e2ea}
details{margin:6px 0 12px}summary{cursor:pointer;font-weight:600}
.legend span{display:inline-block;margin-right:12px}
.swatch{display:inline-block;width:12px;height:12px;border-radius:2px;vertical-align:-2px;margin-right:4px}
.trial-row{display:flex;align-items:flex-start;margin:4px 0}
.trial-label{width:190px;flex:none;font-weight:600;font-size:12px;padding-top:4px;overflow-wrap:anywhere}
.trial-cells{display:flex;flex-wrap:wrap;gap:4px}
.trial{width:98px;min-height:44px;border-radius:4px;padding:3px 5px;font-size:11px;line-height:1.25;
overflow:hidden;box-sizing:border-box;border:1px solid rgba(0,0,0,.15)}
.trial .seed{font-weight:600;display:block}.trial .reason{display:block;overflow-wrap:anywhere;max-height:4.9em;
overflow:hidden}
.trial img{display:block;max-width:100%;margin-top:3px}
.trial a{color:inherit}
.valid{background:#cfe9d2}.held{background:#fbe3b0}.failed{background:#f4c7c3}.error{background:#d9cfe8}
.unknown{background:#e4e4e4}
.missing{color:#8a1f11;font-style:italic}
"""


@dataclass(frozen=True)
class ReportConfig:
    """Settings of the HTML report.

    Attributes
    ----------
    page_title : str
        The page's ``<title>`` and heading.
    charts : str
        ``"auto"``: draw the charts when matplotlib is installed, else write the page without them
        and say so on it (and in the log); ``"always"``: a missing matplotlib raises
        :class:`~tograsp.core.errors.BackendUnavailableError`; ``"never"``: no charts.
    confidence : float
        Confidence of the Wilson intervals, in (0, 1).
    chart_dpi : int
        Pixels per inch of the charts (>= 30).
    thumbnail_px : int
        Longest side of a trial's thumbnail in pixels (>= 16).
    max_trial_cells : int
        At most this many per-trial cells per results file (>= 0; the page says when some are left out).
    max_summary_rows : int
        At most this many rows in a generic file's key/value table (>= 1).
    image_keys : tuple of str
        Keys of a trial row that may hold the path of an overlay image (the first one present is used);
        a relative path is taken from the results file's folder.
    record_keys : tuple of str
        Keys of a trial row that may hold the path of its decision record (a ``decisions.jsonl`` or a
        run folder); linked relative to the page. A run folder with an ``overlay.png`` also gives the
        thumbnail when no image key is present.
    """

    page_title: str = "tograsp benchmark report"
    charts: str = "auto"
    confidence: float = 0.95
    chart_dpi: int = 100
    thumbnail_px: int = 160
    max_trial_cells: int = 5000
    max_summary_rows: int = 400
    image_keys: tuple[str, ...] = ("overlay", "overlay_path", "overlay_png", "image", "image_path", "thumbnail")
    record_keys: tuple[str, ...] = ("record", "record_path", "decision_record", "records", "run_dir",
                                    "run_folder")

    def __post_init__(self) -> None:
        if not isinstance(self.page_title, str) or not self.page_title.strip():
            raise ConfigError(describe("ReportConfig.page_title", "a non-empty string", repr(self.page_title)))
        if self.charts not in _CHART_MODES:
            raise ConfigError(describe("ReportConfig.charts", f"one of {_CHART_MODES}", repr(self.charts)))
        if isinstance(self.confidence, bool) or not isinstance(self.confidence, int | float) \
                or not 0 < self.confidence < 1:
            raise ConfigError(describe("ReportConfig.confidence", "a number in (0, 1)", repr(self.confidence)))
        for name, least in (("chart_dpi", 30), ("thumbnail_px", 16), ("max_trial_cells", 0),
                            ("max_summary_rows", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ConfigError(describe(f"ReportConfig.{name}", f"an integer >= {least}", repr(value)))
        for name in ("image_keys", "record_keys"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or not all(isinstance(k, str) for k in value):
                raise ConfigError(describe(f"ReportConfig.{name}", "a tuple of strings", repr(value)))


# --------------------------------------------------------------------------------------------- loading


def load_results(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read one results file (the JSON a ``tograsp bench ... --json`` command printed).

    Parameters
    ----------
    path : path-like
        The JSON file.

    Returns
    -------
    dict
        Its top-level object.

    Raises
    ------
    InputError
        When the file does not exist or cannot be read.
    FileFormatError
        When it is not UTF-8 JSON or its top level is not an object.
    """
    file = Path(path)
    expected = "a JSON file written by `tograsp bench ... --json` (e.g. docs/results/protocol_test_split.json)"
    if not file.is_file():
        got = "a folder" if file.is_dir() else "no such file"
        raise InputError(describe(f"results file {str(file)!r}", expected, got, "Check the path."))
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(describe(f"results file {str(file)!r}", "UTF-8 JSON text",
                                       f"undecodable bytes ({exc.reason})")) from None
    except OSError as exc:
        raise InputError(describe(f"results file {str(file)!r}", "a readable file", exc.strerror or exc)) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(describe(f"results file {str(file)!r}", expected,
                                       f"text that is not valid JSON ({exc.msg} at line {exc.lineno}, "
                                       f"column {exc.colno})")) from None
    if not isinstance(data, dict):
        raise FileFormatError(describe(f"results file {str(file)!r}", "a JSON object at the top level",
                                       f"a JSON {type(data).__name__}"))
    return data


def detect_kind(result: Mapping[str, Any]) -> str:
    """The benchmark that wrote ``result``: one of :data:`KINDS`.

    ``"protocol"``: it has ``task_valid_counts`` or ``rates`` with ``config.groups``;
    ``"object_set"``: ``per_task`` with ``config.object_set``; ``"clutter"``: ``instances`` and
    ``by_task`` (``tograsp bench clutter``); ``"threshold_sweep"``: ``retrieval_grid`` and
    ``gate_sweep`` (``tograsp bench s2-sweep``); else ``"generic"``.
    """
    config = result.get("config")
    config = config if isinstance(config, Mapping) else {}
    if "task_valid_counts" in result or ("rates" in result and "groups" in config):
        return "protocol"
    if "per_task" in result and "object_set" in config:
        return "object_set"
    if "instances" in result and "by_task" in result:
        return "clutter"
    if "retrieval_grid" in result and "gate_sweep" in result:
        return "threshold_sweep"
    return "generic"


# --------------------------------------------------------------------------------------------- small helpers


def _e(value: object) -> str:
    """HTML-escaped text (quotes too, so it is safe in attributes)."""
    return html.escape(str(value), quote=True)


def _pct(share: float) -> str:
    return f"{share * 100:.1f}%"


def _bad(where: str, expected: str, got: object, quote: bool = True) -> FileFormatError:
    """The error for a value of a results file (``got`` is quoted when it is a string and ``quote``)."""
    return FileFormatError(describe(where, expected, repr(got) if quote and isinstance(got, str) else got,
                                    "Pass the JSON a `tograsp bench ... --json` command wrote."))


def _mapping(value: object, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _bad(where, "a JSON object", f"a {type(value).__name__}", quote=False)
    return value


def _get(mapping: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in mapping:
        keys = sorted(map(str, mapping))
        raise _bad(where, f"a key {key!r}", f"the keys {keys[:12]}" if keys else "no keys", quote=False)
    return mapping[key]


def _count(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise _bad(where, "an integer >= 0", value)
    return value


def _names(value: object, where: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise _bad(where, "a list of names", value)
    return list(value)


_PAIR = re.compile(r"^\s*(\d+)\s*/\s*(\d+)")


def _pair(value: object, where: str) -> tuple[int, int]:
    """(successes, trials) from ``{"successes": s, "trials": n, ...}`` or a ``"s/n ..."`` string."""
    if isinstance(value, Mapping):
        successes = _count(_get(value, "successes", where), f"{where}.successes")
        trials = _count(_get(value, "trials", where), f"{where}.trials")
    elif isinstance(value, str) and (match := _PAIR.match(value)):
        successes, trials = int(match.group(1)), int(match.group(2))
    else:
        raise _bad(where, "successes and trials ({'successes': s, 'trials': n} or 's/n')", value)
    if successes > trials:
        raise _bad(where, "successes <= trials", f"{successes}/{trials}", quote=False)
    return successes, trials


def _reason_kind(reason: str) -> str:
    """A failure reason with its numbers replaced by N (the object-set benchmark's counting rule)."""
    return re.sub(r"-?\d+(?:\.\d+)?", "N", reason)


def _plain(value: object) -> str:
    """A JSON value as one short text: strings as they are, mappings as ``key: value`` lines."""
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        return "\n".join(f"{k}: {_plain(v)}" for k, v in value.items()) or "{}"
    try:
        return json.dumps(value, ensure_ascii=False)
    except (TypeError, ValueError):
        return str(value)


def _table(cls: str, caption: str, header: Sequence[str], rows: Sequence[Sequence[object]],
           numeric: Sequence[int] = (), total_rows: Sequence[int] = ()) -> str:
    """An escaped HTML table: ``numeric`` column indices are right-aligned, ``total_rows`` emphasised."""
    out = [f'<table class="{_e(cls)}"><caption>{_e(caption)}</caption><thead><tr>']
    out += [f"<th>{_e(h)}</th>" for h in header]
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(rows):
        out.append('<tr class="total">' if i in total_rows else "<tr>")
        for j, cell in enumerate(row):
            kind = "num" if j in numeric else "text"
            out.append(f'<td class="{kind}">{_e(cell)}</td>')
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _rate_cells(r: Rate) -> list[object]:
    return [r.successes, r.trials, _pct(r.share), _pct(r.low), _pct(r.high)]


def _rate_header(cfg: ReportConfig, what: str = "") -> list[str]:
    level = f"{cfg.confidence * 100:g}%"
    prefix = f"{what} " if what else ""
    return [f"{prefix}successes", f"{prefix}trials", f"{prefix}rate", f"Wilson {level} low", f"Wilson {level} high"]


# --------------------------------------------------------------------------------------------- charts


@dataclass(frozen=True)
class _Series:
    label: str
    rates: tuple[Rate, ...]


class _Charts:
    """Draws bar charts with matplotlib's Agg canvas, or records why it cannot (one per page)."""

    def __init__(self, cfg: ReportConfig) -> None:
        self.cfg = cfg
        self.note: str | None = "Charts turned off (ReportConfig.charts = 'never')." if cfg.charts == "never" else None
        self.drawn = 0
        self._backend: tuple[Any, Any, Any] | None = None

    def _load(self) -> tuple[Any, Any, Any] | None:
        if self._backend is not None or self.note is not None:
            return self._backend
        try:
            import matplotlib
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ImportError as exc:
            error = BackendUnavailableError(describe(
                "the report's charts", "matplotlib installed", f"{type(exc).__name__}: {exc}",
                f"Install it: {CHARTS_INSTALL} (or pip install matplotlib). Without it the report is written "
                "without charts."))
            if self.cfg.charts == "always":
                raise error from exc
            logger.warning("charts left out: %s", error)
            self.note = f"Charts left out: {error}"
            return None
        self._backend = (matplotlib, Figure, FigureCanvasAgg)
        return self._backend

    def bars(self, categories: Sequence[str], series: Sequence[_Series], ylabel: str, alt: str) -> str:
        """An ``<img class="chart">`` of success rates with Wilson error bars, or "" without matplotlib."""
        backend = self._load()
        if backend is None or not categories or not series:
            return ""
        matplotlib, Figure, FigureCanvasAgg = backend
        n, k = len(categories), len(series)
        width_in = min(max(4.5, 0.5 * n * max(k, 2) ** 0.6 + 2.0), 14.0)
        with matplotlib.rc_context({"text.parse_math": False, "font.size": 9}):
            fig = Figure(figsize=(width_in, 3.6), dpi=self.cfg.chart_dpi)
            FigureCanvasAgg(fig)
            ax = fig.add_subplot()
            bar_w = 0.8 / k
            for j, s in enumerate(series):
                xs = [i - 0.4 + bar_w * (j + 0.5) for i in range(n)]
                shares = [r.share for r in s.rates]
                err = [[max(r.share - r.low, 0.0) for r in s.rates], [max(r.high - r.share, 0.0) for r in s.rates]]
                ax.bar(xs, shares, bar_w * 0.9, yerr=err, capsize=3, label=s.label, color=_PALETTE[j % len(_PALETTE)],
                       error_kw={"ecolor": "#222", "elinewidth": 1})
            tilt = n > 4 or max(len(c) for c in categories) > 10
            ax.set_xticks(range(n), list(categories), rotation=30 if tilt else 0, ha="right" if tilt else "center")
            ax.set_ylim(0, 1.05)
            ax.set_yticks([0, 0.25, 0.5, 0.75, 1.0], ["0%", "25%", "50%", "75%", "100%"])
            ax.set_ylabel(ylabel)
            ax.grid(axis="y", alpha=0.3)
            ax.set_axisbelow(True)
            if k > 1:
                ax.legend(loc="upper right", fontsize=8, ncols=min(k, 4), frameon=False)
            fig.tight_layout()
            buffer = io.BytesIO()
            fig.savefig(buffer, format="png", metadata={"Software": None})
        self.drawn += 1
        data = base64.b64encode(buffer.getvalue()).decode("ascii")
        return f'<img class="chart" alt="{_e(alt)}" src="data:image/png;base64,{data}">'


# --------------------------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class _Context:
    cfg: ReportConfig
    charts: _Charts
    where: str
    base_dir: Path
    out_dir: Path


def _config_table(result: Mapping[str, Any], ctx: _Context) -> str:
    config = result.get("config")
    if config is None:
        return '<p class="note">The file has no "config" entry.</p>'
    config = _mapping(config, f"{ctx.where}: config")
    rows = [[str(k), _plain(v)] for k, v in config.items()]
    return "<h3>Configuration</h3>" + _table("config", "Resolved configuration", ["setting", "value"], rows)


def _protocol(result: Mapping[str, Any], ctx: _Context) -> str:
    where, cfg = ctx.where, ctx.cfg
    config = _mapping(result.get("config", {}), f"{where}: config")
    rates_json = result.get("rates")
    counts_json = result.get("task_valid_counts")
    if rates_json is not None:
        rates_json = _mapping(rates_json, f"{where}: rates")
    if counts_json is not None:
        counts_json = _mapping(counts_json, f"{where}: task_valid_counts")
    if "groups" in config:
        groups = _names(config["groups"], f"{where}: config.groups")
    else:
        groups = list(rates_json or _mapping(_get(result, "overall", where), f"{where}: overall"))
    if not groups:
        raise _bad(f"{where}: config.groups", "at least one ablation group", "none", quote=False)
    if "tasks" in config:
        tasks = _names(config["tasks"], f"{where}: config.tasks")
    else:
        tasks = [t for t in (counts_json or {})] or [t for t in (rates_json or {}).get(groups[0], {}) if t != "overall"]

    cells: dict[tuple[str, str], Rate] = {}
    for t in tasks:
        for g in groups:
            if rates_json is not None:
                value = _get(_mapping(_get(rates_json, g, f"{where}: rates"), f"{where}: rates.{g}"), t,
                             f"{where}: rates.{g}")
                s, n = _pair(value, f"{where}: rates.{g}.{t}")
            else:
                row = _mapping(_get(counts_json or {}, t, f"{where}: task_valid_counts"),
                               f"{where}: task_valid_counts.{t}")
                s, n = _pair(_get(row, g, f"{where}: task_valid_counts.{t}"), f"{where}: task_valid_counts.{t}.{g}")
            cells[t, g] = rate(s, n, cfg.confidence)
    overall: dict[str, Rate] = {}
    overall_json = result.get("overall")
    for g in groups:
        group_rates = _mapping(_get(rates_json, g, f"{where}: rates"), f"{where}: rates.{g}") \
            if rates_json is not None else {}
        if "overall" in group_rates:
            s, n = _pair(group_rates["overall"], f"{where}: rates.{g}.overall")
        elif isinstance(overall_json, Mapping) and g in overall_json:
            s, n = _pair(overall_json[g], f"{where}: overall.{g}")
        else:
            s, n = sum(cells[t, g].successes for t in tasks), sum(cells[t, g].trials for t in tasks)
        overall[g] = rate(s, n, cfg.confidence)

    attempts = config.get("max_attempts", 1)
    parts = [f'<p class="explain">A trial counts when the executed grasp is lifted, held and task-valid '
             f"({_e(attempts)} attempt(s) count). Rates are successes / trials with Wilson "
             f"{cfg.confidence * 100:g}% intervals recomputed from the counts.</p>", _config_table(result, ctx),
             "<h3>Success per group</h3>"]
    with_retry = result.get("with_retry")
    header = ["group", *_rate_header(cfg)]
    rows: list[list[object]] = [[g, *_rate_cells(overall[g])] for g in groups]
    if isinstance(with_retry, Mapping):
        header.append(f"with retry ({config.get('retry_attempts', '?')} attempts)")
        for group_row, g in zip(rows, groups, strict=True):
            value = with_retry.get(g)
            try:
                s, n = _pair(value, f"{where}: with_retry.{g}")
                group_row.append(str(rate(s, n, cfg.confidence)))
            except FileFormatError:  # not "s/n ...": shown as the file has it
                group_row.append("" if value is None else _plain(value))
    parts.append(_table("group-rates", "Task-valid executions per group (all tasks)", header, rows,
                        numeric=range(1, 6)))
    parts.append(ctx.charts.bars(groups, [_Series("all tasks", tuple(overall[g] for g in groups))],
                                 "task-valid rate", "task-valid rate per group with Wilson intervals"))

    parts.append("<h3>Success per task and group</h3>")
    rows = [[t, g, *_rate_cells(cells[t, g])] for t in tasks for g in groups]
    parts.append(_table("task-rates", "Task-valid executions per task and group", ["task", "group", *_rate_header(cfg)],
                        rows, numeric=range(2, 7)))
    parts.append(ctx.charts.bars(tasks, [_Series(f"group {g}", tuple(cells[t, g] for t in tasks)) for g in groups],
                                 "task-valid rate", "task-valid rate per task and group with Wilson intervals"))

    tests = result.get("tests")
    if isinstance(tests, Mapping) and tests:
        rows = []
        for name, test in tests.items():
            test = _mapping(test, f"{where}: tests.{name}")
            p = test.get("p_value")
            p_text = f"{p:.4g}" if isinstance(p, int | float) and not isinstance(p, bool) else _plain(p)
            recomputed = ""
            match = re.fullmatch(r"(.+)_vs_(.+)", str(name))
            if match and match.group(1) in overall and match.group(2) in overall:
                a, b = overall[match.group(1)], overall[match.group(2)]
                recomputed = f"{fisher_p(a.successes, a.trials, b.successes, b.trials):.4g}"
            rows.append([str(name), p_text, recomputed, _plain(test.get("test", ""))])
        parts.append("<h3>Tests</h3>")
        parts.append(_table("tests", "Fisher's exact tests on the overall counts",
                            ["comparison", "p-value (file)", "p-value (recomputed)", "test"], rows, numeric=(1, 2)))

    modes = result.get("failure_modes")
    if isinstance(modes, Mapping) and modes:
        mode_names: list[str] = []
        for g in groups:
            for mode in _mapping(modes.get(g, {}), f"{where}: failure_modes.{g}"):
                if mode not in mode_names:
                    mode_names.append(mode)
        rows = [[m, *(_count(modes.get(g, {}).get(m, 0), f"{where}: failure_modes.{g}.{m}") for g in groups)]
                for m in mode_names]
        parts.append("<h3>Failure modes</h3>")
        parts.append(_table("failure-modes", "Failure modes per group (trials)", ["failure mode", *groups], rows,
                            numeric=range(1, len(groups) + 1)))
    confusion = result.get("hold_confusion")
    if isinstance(confusion, Mapping) and confusion:
        rows = []
        for name, cell in confusion.items():
            cell = _mapping(cell, f"{where}: hold_confusion.{name}")
            hold = _mapping(_get(cell, "predicted_hold", f"{where}: hold_confusion.{name}"),
                            f"{where}: hold_confusion.{name}.predicted_hold")
            slip = _mapping(_get(cell, "predicted_slip", f"{where}: hold_confusion.{name}"),
                            f"{where}: hold_confusion.{name}.predicted_slip")
            counts = [_count(table.get(o, 0), f"{where}: hold_confusion.{name}") for table in (hold, slip)
                      for o in ("held", "dropped")]
            executed = sum(counts)
            agreement = f"{(counts[0] + counts[3]) / executed * 100:.0f}%" if executed else "-"
            rows.append([str(name), *counts, executed, agreement])
        parts.append("<h3>Hold model against the simulator</h3>")
        parts.append(_table("hold-confusion", "Predicted hold or slip of the first executed grasp against the "
                            "simulated outcome (executions)",
                            ["group", "predicted hold, held", "predicted hold, dropped", "predicted slip, held",
                             "predicted slip, dropped", "executed", "agreement"], rows, numeric=range(1, 7)))
    parts.append(_failures_from_trials(result, ctx, tasks, "group"))
    return "".join(parts)


def _failures_from_trials(result: Mapping[str, Any], ctx: _Context, tasks: Sequence[str],
                          group_key: str | None) -> str:
    """The failure-reasons table counted from the per-trial rows (or a note when there are none)."""
    trials = result.get("trials")
    if not isinstance(trials, list):
        return ("<h3>Failure reasons</h3><p class=\"note\">No per-trial rows in this file, so no failure reasons "
                "per task (run the benchmark with --per-trial).</p>")
    rows_json = [_mapping(row, f"{ctx.where}: trials[{i}]") for i, row in enumerate(trials)]
    groups: list[str] = []
    counts: dict[str, Counter[tuple[str, str]]] = {}
    for row in rows_json:
        if _outcome(row)[0] in ("valid", "unknown"):  # only rows that say they failed
            continue
        task = str(row.get("task", "?"))
        group = str(row.get(group_key, "")) if group_key and group_key in row else ""
        if group not in groups:
            groups.append(group)
        reasons = row.get("reasons")
        texts = [str(r) for r in reasons] if isinstance(reasons, list) and reasons else \
            [str(row.get("failure_mode") or "(no reason given)")]
        counter = counts.setdefault(task, Counter())
        for text in dict.fromkeys(_reason_kind(t) for t in texts):
            counter[text, group] += 1
    order = list(tasks) + sorted(t for t in counts if t not in tasks)
    by_group = groups != [""]
    table_rows: list[list[object]] = []
    for task in order:
        if task not in counts:
            continue
        totals = Counter[str]()
        for (reason, _group), n in counts[task].items():
            totals[reason] += n
        for reason, total in sorted(totals.items(), key=lambda item: (-item[1], item[0])):
            per_group = [counts[task][reason, g] for g in groups] if by_group else []
            table_rows.append([task, reason, *per_group, total])
    header = ["task", "reason", *(f"group {g}" for g in groups if by_group), "trials"]
    if not table_rows:
        return "<h3>Failure reasons</h3><p>No failed trial.</p>"
    return ("<h3>Failure reasons</h3>" +
            _table("failures", "Failure reasons per task (trials that were not task-valid; numbers shown as N)",
                   header, table_rows, numeric=range(2, len(header))))


def _object_set(result: Mapping[str, Any], ctx: _Context) -> str:
    where, cfg = ctx.where, ctx.cfg
    per_task = _mapping(_get(result, "per_task", where), f"{where}: per_task")
    config = _mapping(result.get("config", {}), f"{where}: config")
    tasks = list(per_task)
    valid: dict[str, Rate] = {}
    held: dict[str, Rate] = {}
    errors: dict[str, int] = {}

    def read(name: str, row_json: object) -> None:
        row = _mapping(row_json, f"{where}: per_task.{name}")
        n = _count(_get(row, "trials", f"{where}: per_task.{name}"), f"{where}: per_task.{name}.trials")
        for key, store in (("task_valid", valid), ("held", held)):
            if f"{key}_count" in row:
                s = _count(row[f"{key}_count"], f"{where}: per_task.{name}.{key}_count")
            else:
                s, n_text = _pair(_get(row, key, f"{where}: per_task.{name}"), f"{where}: per_task.{name}.{key}")
                if n_text != n:
                    raise _bad(f"{where}: per_task.{name}.{key}", f"a count out of {n} trials", row[key])
            if s > n:
                raise _bad(f"{where}: per_task.{name}.{key}_count", f"at most the {n} trials", s)
            store[name] = rate(s, n, cfg.confidence)
        errors[name] = _count(row.get("errors", 0), f"{where}: per_task.{name}.errors")

    for t in tasks:
        read(t, per_task[t])
    categories = list(tasks)
    total = "overall" if "overall" not in per_task else "overall (all tasks)"
    if isinstance(result.get("overall"), Mapping):
        read(total, result["overall"])
        categories.append(total)
    header = ["task", *_rate_header(cfg, "task-valid"), "held", "held rate", "errors"]
    rows = [[c, *_rate_cells(valid[c]), held[c].successes, _pct(held[c].share), errors[c]] for c in categories]
    set_name = config.get("object_set", "?")
    parts = [f'<p class="explain">Task-valid single executions of group {_e(config.get("group", "?"))} on the '
             f"{_e(set_name)} object set: a trial counts when the executed grasp is lifted, held and task-valid. "
             f"Wilson {cfg.confidence * 100:g}% intervals are recomputed from the counts.</p>",
             _config_table(result, ctx), "<h3>Success per task</h3>",
             _table("task-rates", "Task-valid executions per task", header, rows, numeric=range(1, 9),
                    total_rows=[len(categories) - 1] if total in valid else ()),
             ctx.charts.bars(categories, [_Series("task-valid", tuple(valid[c] for c in categories)),
                                          _Series("held", tuple(held[c] for c in categories))],
                             "rate", "task-valid and held rate per task with Wilson intervals")]

    failure_rows: list[list[object]] = []
    fallback_rows: list[list[object]] = []
    for t in tasks:
        row = per_task[t]
        for key, out in (("failure_reasons", failure_rows), ("fallbacks", fallback_rows)):
            counted = {str(reason): _count(n, f"{where}: per_task.{t}.{key}.{reason}")
                       for reason, n in _mapping(row.get(key, {}), f"{where}: per_task.{t}.{key}").items()}
            out += [[t, reason, n] for reason, n in sorted(counted.items(), key=lambda item: (-item[1], item[0]))]
    parts.append("<h3>Failure reasons</h3>")
    parts.append(_table("failures", "Failure reasons per task (trials; numbers shown as N)",
                        ["task", "reason", "trials"], failure_rows, numeric=(2,)) if failure_rows
                 else "<p>No failed trial.</p>")
    if fallback_rows:
        parts.append("<details><summary>Fallbacks per task (recorded by the pipeline)</summary>" +
                     _table("fallbacks", "Fallbacks per task (trials; numbers shown as N)",
                            ["task", "stage: fallback", "trials"], fallback_rows, numeric=(2,)) + "</details>")
    return "".join(parts)


def _flatten(value: object, prefix: str, out: list[list[object]], depth: int = 0) -> None:
    if isinstance(value, Mapping) and value and depth < 4:
        for k, v in value.items():
            _flatten(v, f"{prefix}.{k}" if prefix else str(k), out, depth + 1)
    elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
        out.append([prefix, f"[{len(value)} rows]"])
    else:
        out.append([prefix, _plain(value)])


def _clutter(result: Mapping[str, Any], ctx: _Context) -> str:
    """The clutter benchmark: instances and target choice per reading, per task, and a cell per scene.

    A scene's cell is "task-valid" when the first reading's choice was correct, "failed" otherwise.
    """
    where = ctx.where
    instances = _mapping(_get(result, "instances", where), f"{where}: instances")
    choice = result.get("target_choice")
    choice = _mapping(choice, f"{where}: target_choice") if choice is not None else {}
    variants = list(instances)
    rows: list[list[object]] = []
    for variant in variants:
        row = _mapping(instances[variant], f"{where}: instances.{variant}")
        chosen = _mapping(choice.get(variant, {}), f"{where}: target_choice.{variant}")
        rows.append([variant, row.get("found", ""), row.get("mean_iou", ""), row.get("under_segmentations", ""),
                     row.get("over_segmentations", ""), chosen.get("chose", ""), chosen.get("correct", ""),
                     chosen.get("ceiling", ""), row.get("segment_s_mean", "")])
    parts = [_config_table(result, ctx), "<h3>Instances and target choice</h3>",
             _table("clutter-readings", "Per reading: instances with IoU > 0.5, then the target choice",
                    ["reading", "instances found", "mIoU", "under-segmented", "over-segmented", "chose", "correct",
                     "ceiling", "segment s (mean)"], rows, numeric=range(1, 9))]
    by_task = _mapping(_get(result, "by_task", where), f"{where}: by_task")
    task_rows = []
    for task, row_json in by_task.items():
        row = _mapping(row_json, f"{where}: by_task.{task}")
        task_rows.append([task, *(_mapping(row.get(v, {}), f"{where}: by_task.{task}.{v}").get(key, "")
                                  for key in ("correct", "ceiling") for v in variants)])
    parts.append(_table("clutter-tasks", "Per task", ["task", *(f"{key} ({v})" for key in ("correct", "ceiling")
                                                                 for v in variants)], task_rows,
                        numeric=range(1, 1 + 2 * len(variants))))
    trials = result.get("trials")
    if isinstance(trials, list):
        cells = []
        for i, row_json in enumerate(trials):
            row = _mapping(row_json, f"{where}: trials[{i}]")
            first = _mapping(row.get(variants[0], {}), f"{where}: trials[{i}].{variants[0]}") if variants else {}
            said = [f"{v}: " + (f"chose {reading.get('chosen_family')} (IoU {float(reading.get('iou', 0.0)):.2f})"
                                if reading.get("chose") else "declined")
                    for v in variants for reading in [_mapping(row.get(v, {}), f"{where}: trials[{i}].{v}")]
                    if "chose" in reading]
            cells.append({"task": row.get("task", "?"), "seed": row.get("seed", "?"),
                          "correct": bool(first.get("correct", False)), "error": first.get("error"), "reasons": said})
        parts.append(_trials_grid({"trials": cells}, ctx))
    return "".join(parts)


def _threshold_sweep(result: Mapping[str, Any], ctx: _Context) -> str:
    """The threshold sweep: per setting and split, the task region's SSR with its interval, mIoU, activations."""
    where = ctx.where
    splits = [str(s) for s in _names(_get(_mapping(_get(result, "config", where), f"{where}: config"), "splits",
                                          f"{where}: config"), f"{where}: config.splits")]
    header = ["setting"] + [f"{split} {h}" for split in splits
                            for h in ("SSR", "trials", "rate", f"Wilson {ctx.cfg.confidence * 100:g}% low",
                                      f"Wilson {ctx.cfg.confidence * 100:g}% high", "mIoU", "activated")]

    def cells(row: Mapping[str, Any], at: str, activated: bool = True) -> list[object]:
        out: list[object] = []
        for split in splits:
            figures = _mapping(_get(row, split, at), f"{at}.{split}")
            k, n = _pair(_get(figures, "ssr", f"{at}.{split}"), f"{at}.{split}.ssr")
            out += [*_rate_cells(rate(k, n, ctx.cfg.confidence)), figures.get("mIoU", ""),
                    figures.get("activated", "") if activated else "-"]
        return out

    rows: list[list[object]] = []
    defaults: list[int] = []
    for key in ("retrieval_grid", "gate_sweep"):
        listed = _get(result, key, where)
        if not isinstance(listed, list):
            raise _bad(f"{where}: {key}", "a list of settings", type(listed).__name__, quote=False)
        for i, row_json in enumerate(listed):
            row = _mapping(row_json, f"{where}: {key}[{i}]")
            if row.get("is_default"):
                defaults.append(len(rows))
            rows.append([str(_get(row, "name", f"{where}: {key}[{i}]")), *cells(row, f"{where}: {key}[{i}]")])
    without = result.get("without_memory")
    if isinstance(without, Mapping):
        rows.append(["without memory", *cells(without, f"{where}: without_memory", activated=False)])
    parts = [_config_table(result, ctx), "<h3>Settings</h3>",
             '<p class="explain">The task region of the with-memory pipeline per retrieval setting (the grid, '
             "then the gate alone) and split: segmentation successes (IoU > the configured threshold) with "
             "their Wilson interval, the mean IoU, and the scenes where an experience was activated. The "
             "defaults are emphasised.</p>",
             _table("sweep", "Per setting", header, rows, numeric=range(1, len(header)), total_rows=defaults)]
    chosen = result.get("chosen")
    if isinstance(chosen, Mapping):
        picked = [[what, _mapping(chosen.get(what), f"{where}: chosen.{what}").get("name", "")]
                  for what in ("retrieval", "gate") if isinstance(chosen.get(what), Mapping)]
        parts.append(_table("sweep-chosen", f"Chosen on tune ({chosen.get('by', '')})", ["sweep", "setting"],
                            picked))
    return "".join(parts)


def _generic(result: Mapping[str, Any], ctx: _Context) -> str:
    rows: list[list[object]] = []
    for key, value in result.items():
        if key not in ("config", "trials"):
            _flatten(value, str(key), rows)
    shown = rows[:ctx.cfg.max_summary_rows]
    parts = ['<p class="note">This file is not one of the benchmarks the report knows (the evaluation protocol, '
             "the object-set benchmark), so its summary is shown as keys and values, without rates or "
             "charts.</p>", _config_table(result, ctx), "<h3>Summary</h3>",
             _table("summary", "Summary (nested keys joined with dots)", ["key", "value"], shown)]
    if len(rows) > len(shown):
        parts.append(f'<p class="note">{len(rows) - len(shown)} more rows left out '
                     f"(ReportConfig.max_summary_rows = {ctx.cfg.max_summary_rows}).</p>")
    trials = result.get("trials")
    if isinstance(trials, list) and trials and all(isinstance(r, Mapping) and "task" in r for r in trials):
        parts.append(_failures_from_trials(result, ctx, [], "group"))
    return "".join(parts)


# --------------------------------------------------------------------------------------------- trials grid


def _outcome(row: Mapping[str, Any]) -> tuple[str, str]:
    """(CSS class, label) of one trial row."""
    if row.get("error"):
        cls = "error"
    elif "task_valid" in row:
        cls = "valid" if row["task_valid"] else "held" if row.get("held") else "failed"
    else:
        key = next((k for k in ("success", "ok", "passed", "correct") if k in row), None)
        cls = "unknown" if key is None else "valid" if row[key] else "failed"
    return cls, _OUTCOMES[cls]


def _path_of(row: Mapping[str, Any], keys: Sequence[str]) -> str | None:
    for key in keys:
        value = row.get(key)
        if isinstance(value, str) and value.strip():
            return value
    return None


def _link(target: Path, out_dir: Path) -> str:
    """A URL for ``target`` relative to the page's folder (percent-encoded, so never a scheme)."""
    try:
        relative = os.path.relpath(target, out_dir)
    except ValueError:  # another drive (Windows): an absolute file URL, still local
        return target.resolve().as_uri()
    return urllib.parse.quote(relative.replace(os.sep, "/"))


def _thumbnail(path: Path, px: int) -> str | None:
    """A PNG data URI of ``path`` shrunk to ``px`` (None when it is not a readable image)."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            image.thumbnail((px, px))
            picture = image.convert("RGBA" if image.mode in ("RGBA", "LA", "P") else "RGB")
            buffer = io.BytesIO()
            picture.save(buffer, format="PNG")
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        logger.warning("trial image %s left out: %s", path, exc)
        return None
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _attachments(row: Mapping[str, Any], ctx: _Context) -> str:
    """The thumbnail and record link of one trial row ("" when it names neither)."""
    image_text = _path_of(row, ctx.cfg.image_keys)
    record_text = _path_of(row, ctx.cfg.record_keys)
    if image_text is None and record_text is None:
        return ""
    record = ctx.base_dir / record_text if record_text is not None else None
    image = ctx.base_dir / image_text if image_text is not None else None
    if image is None and record is not None and (record / "overlay.png").is_file():
        image = record / "overlay.png"
    parts = []
    if image is not None:
        found = image.is_file()
        uri = _thumbnail(image, ctx.cfg.thumbnail_px) if found else None
        if uri is None:
            why = "not a readable image" if found else "image not found"
            parts.append(f'<span class="missing">{why}: {_e(image_text or image.name)}</span>')
        else:
            img = f'<img class="thumb" alt="overlay of this trial" src="{uri}">'
            target = record if record is not None else image
            parts.append(f'<a href="{_e(_link(target, ctx.out_dir))}">{img}</a>')
    if record is not None:
        missing = "" if record.exists() else ' class="missing" title="not found next to the results file"'
        parts.append(f'<a class="record"{missing} href="{_e(_link(record, ctx.out_dir))}">record</a>')
    return "".join(parts)


def _trials_grid(result: Mapping[str, Any], ctx: _Context) -> str:
    trials = result.get("trials")
    if trials is None:
        return ""
    if not isinstance(trials, list):
        raise _bad(f"{ctx.where}: trials", "a list of per-trial rows", f"a {type(trials).__name__}", quote=False)
    rows = [_mapping(row, f"{ctx.where}: trials[{i}]") for i, row in enumerate(trials)]
    shown = rows[:ctx.cfg.max_trial_cells]
    lines: dict[tuple[str, str], list[str]] = {}
    for row in shown:
        cls, label = _outcome(row)
        task = str(row.get("task", row.get("family", "?")))
        group = str(row["group"]) if "group" in row else ""
        seed = row.get("seed", "?")
        reasons = row.get("reasons")
        reason_list = [str(r) for r in reasons] if isinstance(reasons, list) else [] if reasons is None \
            else [str(reasons)]
        error = row.get("error")
        if isinstance(error, Mapping):
            reason_list.append(f"error in {error.get('stage', '?')}: {error.get('type', '')} "
                               f"{error.get('message', '')}")
        details = [f"task {task}", *([f"group {group}"] if group else []), f"seed {seed}", label]
        details += [f"{k} {row[k]}" for k in ("selected_id", "decision_source", "attempts") if k in row]
        details += reason_list
        reason_text = "; ".join(dict.fromkeys(reason_list)) or label
        lines.setdefault((task, group), []).append(
            f'<div class="trial {cls}" data-task="{_e(task)}" data-group="{_e(group)}" data-seed="{_e(seed)}" '
            f'data-outcome="{_e(cls)}" title="{_e(chr(10).join(details))}"><span class="seed">seed {_e(seed)}</span>'
            f'<span class="reason">{_e(reason_text)}</span>{_attachments(row, ctx)}</div>')
    legend = "".join(f'<span><span class="swatch {cls}"></span>{_e(label)}</span>' for cls, label in _OUTCOMES.items())
    parts = [f"<h3>Trials ({len(rows)})</h3>", f'<p class="legend">{legend}</p>', '<div class="trials">']
    for (task, group), cells in lines.items():
        name = f"{task} · group {group}" if group else task
        parts.append(f'<div class="trial-row"><div class="trial-label">{_e(name)}</div>'
                     f'<div class="trial-cells">{"".join(cells)}</div></div>')
    parts.append("</div>")
    if len(rows) > len(shown):
        parts.append(f'<p class="note">{len(rows) - len(shown)} more trials left out '
                     f"(ReportConfig.max_trial_cells = {ctx.cfg.max_trial_cells}).</p>")
    return "".join(parts)


# --------------------------------------------------------------------------------------------- page


def _heading(result: Mapping[str, Any], kind: str) -> str:
    config = result.get("config")
    config = config if isinstance(config, Mapping) else {}
    split = config.get("split")
    suffix = f", {split} split" if isinstance(split, str) else ""
    if kind == "protocol":
        return f"Evaluation protocol: task-valid executions, tasks × ablation groups{suffix}"
    if kind == "object_set":
        return f"Object-set benchmark: {config.get('object_set', '?')} set{suffix}"
    if kind == "clutter":
        return f"Clutter benchmark: instances and target choice{suffix}"
    if kind == "threshold_sweep":
        return "Threshold sweep: the task region per retrieval setting, tune and test splits"
    return "Benchmark results (kind not recognised)"


def build_report(results: Sequence[Mapping[str, Any]], titles: Sequence[str] | None = None,
                 config: ReportConfig | None = None, *, base_dirs: Sequence[str | os.PathLike[str]] | None = None,
                 out_dir: str | os.PathLike[str] | None = None) -> str:
    """The HTML page of one or more benchmark results.

    Parameters
    ----------
    results : sequence of mapping
        Each a results file's top-level object (:func:`load_results`), shown in this order.
    titles : sequence of str, optional
        One label per result (e.g. its file name), shown under its heading and used in error
        messages; default ``"results 1"``, ``"results 2"``, ...
    config : ReportConfig, optional
        The settings (default :class:`ReportConfig()`).
    base_dirs : sequence of path-like, optional
        One folder per result from which the relative image and record paths of its trial rows are
        read (default: the current folder).
    out_dir : path-like, optional
        The folder the page will be written to; record links are relative to it (default: the
        current folder).

    Returns
    -------
    str
        The whole page, a self-contained HTML document.

    Raises
    ------
    InputError
        For no results, or ``titles`` / ``base_dirs`` of another length than ``results``.
    FileFormatError
        When a recognised result lacks what its kind needs, or has counts out of range; the
        message names the result's title and the key.
    BackendUnavailableError
        With ``config.charts == "always"`` when matplotlib is not installed.
    """
    cfg = config or ReportConfig()
    if isinstance(results, Mapping) or not results:
        raise InputError(describe("results", "a non-empty sequence of results mappings",
                                  type(results).__name__ if results else "nothing"))
    labels = list(titles) if titles is not None else [f"results {i + 1}" for i in range(len(results))]
    folders = [Path(d) for d in base_dirs] if base_dirs is not None else [Path(".")] * len(results)
    if len(labels) != len(results) or len(folders) != len(results):
        raise InputError(describe("titles, base_dirs", f"one per result ({len(results)})",
                                  (len(labels), len(folders))))
    charts = _Charts(cfg)
    page_dir = Path(out_dir) if out_dir is not None else Path(".")
    sections: list[str] = []
    nav: list[str] = []
    for i, (result, label, folder) in enumerate(zip(results, labels, folders, strict=True)):
        result = _mapping(result, f"{label}: top level")
        kind = detect_kind(result)
        ctx = _Context(cfg, charts, str(label), folder, page_dir)
        body = {"protocol": _protocol, "object_set": _object_set, "clutter": _clutter,
                "threshold_sweep": _threshold_sweep, "generic": _generic}[kind](result, ctx)
        heading = _heading(result, kind)
        anchor = f"result-{i + 1}"
        nav.append(f'<li><a href="#{anchor}">{_e(heading)}</a> <span class="source">{_e(label)}</span></li>')
        sections.append(f'<section id="{anchor}" data-kind="{kind}"><h2>{_e(heading)}</h2>'
                        f'<p class="source">{_e(label)}</p>{body}'
                        f'{"" if kind == "clutter" else _trials_grid(result, ctx)}</section>')
        logger.info("report section %d: %s (%s)", i + 1, label, kind)
    from tograsp import __version__

    note = f'<p class="note" id="charts-note">{_e(charts.note)}</p>' if charts.note else ""
    csp = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f'<meta http-equiv="Content-Security-Policy" content="{csp}">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{_e(cfg.page_title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{_e(cfg.page_title)}</h1><p class=\"source\">tograsp {_e(__version__)}, "
            f"{len(results)} results file(s)</p>{note}<ul class=\"contents\">{''.join(nav)}</ul>"
            f"{''.join(sections)}</body></html>\n")


def write_report(paths: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str],
                 config: ReportConfig | None = None) -> Path:
    """Read benchmark results files and write their HTML report.

    Parameters
    ----------
    paths : sequence of path-like
        The results JSON files (``tograsp bench ... --json [--per-trial]``), in page order.
    out : path-like
        The HTML file to write (its folder is created); trial records are linked relative to it.
    config : ReportConfig, optional

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    InputError
        For no paths, a missing or unreadable file, ``out`` being a folder or one of the inputs, or
        ``out`` not writable.
    FileFormatError
        For a file that is not a JSON object or lacks what its benchmark kind needs.
    BackendUnavailableError
        With ``config.charts == "always"`` and no matplotlib.
    """
    if isinstance(paths, str | os.PathLike) or not paths:
        raise InputError(describe("results files", "one or more JSON files", repr(paths) if paths else "none"))
    files = [Path(p) for p in paths]
    target = Path(out)
    if target.is_dir():
        raise InputError(describe("--out", "an HTML file path", f"the folder {str(target)!r}"))
    if any(target.resolve() == f.resolve() for f in files):
        raise InputError(describe("--out", "a file other than the results files", repr(str(target)),
                                  "Choose another name, e.g. report.html."))
    results = [load_results(f) for f in files]
    page = build_report(results, [str(f) for f in files], config, base_dirs=[f.parent for f in files],
                        out_dir=target.parent)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise InputError(describe("--out", "a writable file path", f"{str(target)!r} ({exc.strerror or exc})")) \
            from None
    logger.info("wrote %s (%d bytes)", target, len(page))
    return target
