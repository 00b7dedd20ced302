"""The ``tograsp`` command line: thin subcommands over library functions."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from typing import Any

from tograsp.core.errors import ToGraspError

__all__ = ["main", "build_parser"]


def _format_doctor(report: dict[str, Any]) -> str:
    lines = [f"tograsp {report['tograsp']} on Python {report['python']} ({report['platform']})", "", "packages:"]
    lines += [f"  {name:<12} {ver or 'missing'}" for name, ver in report["packages"].items()]
    lines += ["", "extras:"]
    for extra, info in report["extras"].items():
        state = "ok" if info["available"] else f"missing {', '.join(info['missing'])} -> {info['install']}"
        lines.append(f"  {extra:<6} {state}")
    lines += ["", "backends:"]
    for kind, info in report["backends"].items():
        rows = info["backends"]
        if not rows:
            lines.append(f"  {kind:<18} (none in this version)")
        for row in rows:
            state = "available" if row["available"] else f"unavailable ({row['install']})"
            lines.append(f"  {kind:<18} {row['name']:<14} {state}")
    rendering = report["rendering"]
    lines += ["", "headless rendering:"]
    if "skipped" in rendering:
        lines.append(f"  skipped: {rendering['skipped']}")
    else:
        for gl in ("egl", "osmesa"):
            lines.append(f"  {gl:<7} {'ok' if rendering[gl]['ok'] else rendering[gl]['error']}")
    vlm = report["vlm"]
    lines += ["", "VLM endpoint:", f"  base_url {vlm['base_url'] or 'not set'}",
              f"  model    {vlm['model'] or 'not set'}", f"  api key  {vlm['api_key']}",
              f"  configured: {vlm['configured']}"]
    return "\n".join(lines)


def _cmd_doctor(args: argparse.Namespace) -> int:
    from tograsp.diagnostics import collect_diagnostics

    report = collect_diagnostics(render_check=not args.no_render_check)
    sys.stdout.write((json.dumps(report, indent=2) if args.json else _format_doctor(report)) + "\n")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="tograsp", description="Task-oriented 6-DoF grasp selection.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    doctor = commands.add_parser("doctor", help="report versions, extras, backends, rendering and VLM settings")
    doctor.add_argument("--json", action="store_true", help="print the report as JSON")
    doctor.add_argument("--no-render-check", action="store_true", help="skip the MuJoCo headless render test")
    doctor.set_defaults(handler=_cmd_doctor)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code (2 for a tograsp error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.handler(args))
    except ToGraspError as exc:
        logging.getLogger("tograsp").error("%s: %s", type(exc).__name__, exc)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
