"""The ``tograsp`` command line: thin subcommands over library functions."""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
from collections.abc import Sequence
from typing import Any

from tograsp.core.errors import ToGraspError

__all__ = ["main", "build_parser"]

#: Choices of the --text-embedder options (see tograsp.memory.embedders.text_embedder).
_TEXT_EMBEDDERS = ("auto", "minilm", "hashing")

#: The --image-embedder default: the S2 thresholds were swept with it, and on tune EfficientNet is no better for
#: memory (docs/benchmarks.md, image-level retrieval).
DEFAULT_IMAGE_EMBEDDER = "colour-shape"

_IMAGE_EMBEDDER_HELP = ("image embedder of the experiences (default colour-shape; efficientnet-lite0, with "
                        "tograsp[efficientnet], recognises taught objects in clutter better); retrieval's object "
                        "threshold is the embedder's own, and an experience is recalled only by the embedder that "
                        "stored it")


def _count(text: str) -> int:
    """An integer >= 0 (seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def _positive(text: str) -> int:
    """An integer >= 1 (counts)."""
    value = _count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def _port(text: str) -> int:
    """A TCP port, 0 (any free one) to 65535."""
    value = _count(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"expected a port in 0..65535, got {value}")
    return value


def _part_ids(text: str) -> list[int]:
    """``"2"`` or ``"1,2"``: the part candidate IDs of parts.png."""
    from tograsp.core.errors import InputError, describe

    try:
        return [int(i) for i in text.split(",")]
    except ValueError:
        raise InputError(describe("--part", "candidate IDs from parts.png, e.g. 2 or 1,2", repr(text))) from None


def _clean_text(text: str) -> str:
    """Command-line text with undecodable bytes replaced (they arrive as lone surrogates U+DC80-U+DCFF).

    Other lone surrogates (from ``main(argv)`` called in-process, or quoted in an error message)
    become U+FFFD too, instead of failing to encode.
    """
    text = re.sub("[\ud800-\udc7f\udd00-\udfff]", "\ufffd", text)
    return text.encode("utf-8", "surrogateescape").decode("utf-8", "replace")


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
            origin = "" if row.get("origin", "builtin") == "builtin" else f" [{row['origin']}]"
            lines.append(f"  {kind:<18} {row['name']:<18} {state}{origin}")
    problems = [p for p in report.get("plugins", []) if p.get("problem")]
    if problems:
        lines += ["", "plug-ins skipped:"]
        lines += [f"  {p['name']} ({p.get('distribution') or 'unknown'}): {p['problem']}" for p in problems]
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


def _write_json(data: Any) -> None:
    from tograsp.core.serialization import to_jsonable

    sys.stdout.write(json.dumps(to_jsonable(data), indent=2) + "\n")


def _task_line(task: Any) -> str:
    """One line for a TaskSpec (or None)."""
    if task is None:
        return "not parsed"
    line = f"{task.action} / {task.target_object}, grasp {list(task.grasp_parts)}"
    return line + (f", keep free {list(task.avoid_parts)}" if task.avoid_parts else "")


def _cmd_demo(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tograsp.bench.demo import DemoConfig, run_demo
    from tograsp.core.config import load_toml_config

    _check_out_folder(args.out)
    config = DemoConfig() if args.config is None else load_toml_config(DemoConfig, args.config, args.section)
    overrides: dict[str, Any] = {k: v for k, v in (("task", args.task), ("seed", args.seed), ("camera", args.camera),
                                                   ("max_attempts", args.attempts)) if v is not None}
    if args.split is not None:
        overrides["split"] = None if args.split == "any" else args.split
    pipeline, client = _pipeline_from_args(args, config.pipeline)
    recaller = None
    if args.memory:
        recaller = _recaller(args.memory, args.text_embedder, args.image_embedder)
        pipeline = replace(pipeline, memory=True)
    summary = run_demo(args.out, replace(config, pipeline=pipeline, **overrides), client=client, recaller=recaller)
    task_spec = summary.get("task_spec")
    if args.json:
        _write_json(summary)
    else:
        attempts = summary["executed"].get("attempts", [])
        lines = [
            f"task: {summary['task']} ({summary['instruction']}), seed {summary['seed']}",
            f"task spec: {_task_line(None if task_spec is None else _task_from_json(task_spec))}",
            f"candidates: {summary['candidates']}, selected ID {summary['selected_id']} "
            f"by {summary['decision_source']}",
            f"executed: {len(attempts)} attempt(s), lifted and held: {summary['lifted_and_held']}",
            f"task valid: {summary['task_valid']}" + (f" ({'; '.join(summary['verdict_reasons'])})"
                                                      if summary["verdict_reasons"] else ""),
            *(f"fallback in {stage}: {reason}" for stage, reason in summary.get("fallbacks", {}).items()),
            f"time: {summary['timings_s']['total']:.2f} s",
            f"wrote: {', '.join(sorted(summary['files']))} in {args.out}",
        ]
        sys.stdout.write("\n".join(lines) + "\n")
    return 0


def _task_from_json(data: dict[str, Any]) -> Any:
    from tograsp.core.stage_results import stage_result_from_json

    return stage_result_from_json("parse", {"task": data}).task


def _text_embedder(name: str) -> Any:
    """The text embedder backend ``name`` (``auto``: MiniLM when its package is installed, else hashing), built once."""
    from tograsp.backends import backend_instance, registry

    if name == "auto":
        name = "minilm" if registry("text_embedder").entry("minilm").availability().available else "hashing"
    return backend_instance("text_embedder", name)


def _image_embedder(name: str = DEFAULT_IMAGE_EMBEDDER) -> Any:
    """The image embedder backend ``name`` (the registry's ``image_embedder`` kind), built once."""
    from tograsp.backends import backend_instance

    return backend_instance("image_embedder", name)


def _store(db: str, read_only: bool = False) -> Any:
    """The experience store ``db`` names: a SQLite file, or a postgresql:// URL."""
    from tograsp.backends import open_experience_store

    return open_experience_store(db, read_only=read_only)


def _recaller(db: str, text: str, image: str = DEFAULT_IMAGE_EMBEDDER):
    from tograsp.memory.retrieval import Recaller

    return Recaller(_store(db), _text_embedder(text), _image_embedder(image))


def _pipeline_from_args(args: argparse.Namespace, pipeline):
    """Apply --group, --proposer, --segmenter, --part-proposer and --vlm to a PipelineConfig; returns (config,
    client or None)."""
    from dataclasses import replace

    from tograsp.pipeline import group_config

    if args.group is not None:
        pipeline = group_config(args.group, pipeline)
    if getattr(args, "proposer", None) is not None:
        pipeline = replace(pipeline, proposer=args.proposer)
    if getattr(args, "segmenter", None) is not None:
        pipeline = replace(pipeline, object_segmenter=args.segmenter)
    if getattr(args, "part_proposer", None) is not None:
        pipeline = replace(pipeline, part_proposer=args.part_proposer)
    client = None
    if args.vlm:
        from tograsp.reasoning.vlm_client import OpenAICompatibleClient, VLMConfig

        client = OpenAICompatibleClient(VLMConfig.from_env())
        pipeline = replace(pipeline, critic=True, critic_backend="vlm", reasoner_backend="vlm")
    return pipeline, client


def _cmd_select(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tograsp.core.config import load_toml_config, write_resolved_config
    from tograsp.io.scene import load_scene
    from tograsp.outputs import write_failure, write_selection
    from tograsp.pipeline import PipelineConfig, select_grasp_views

    _check_out_folder(args.out)
    scene = load_scene(args.scene)
    observation = scene.observation
    views = [observation] + [load_scene(path).observation for path in args.also_scene or ()]
    config = PipelineConfig(semantic_isolation=True, critic=True) if args.config is None else load_toml_config(
        PipelineConfig, args.config, args.section)
    if args.config is None or config.reachability.base_frame != observation.base_frame:
        config = replace(config, reachability=replace(config.reachability, base_frame=observation.base_frame))
    config, client = _pipeline_from_args(args, config)
    recaller = None
    if args.memory:
        recaller = _recaller(args.memory, args.text_embedder, args.image_embedder)
        config = replace(config, memory=True)
    try:
        selection = select_grasp_views(views, _clean_text(args.instruction), config, client=client,
                                       recaller=recaller)
    except ToGraspError as exc:
        write_failure(args.out, exc)
        write_resolved_config(config, args.out)
        _keep_scene(args.scene, args.out)
        raise
    written = write_selection(args.out, selection)
    write_resolved_config(config, args.out)
    written.append("config.resolved.json")
    if _keep_scene(args.scene, args.out):  # the run folder is complete: `memory add --from`, `replay` read it
        written.append("scene.npz")
    if args.json:
        _write_json({"decision": selection.decision, "ranked_grasps": [g.to_json() for g in selection.ranked],
                     "fallbacks": selection.record.fallbacks, "notes": list(selection.record.notes),
                     "files": sorted(written)})
    else:
        decision = selection.decision
        sys.stdout.write(f"task: {_task_line(selection.record.result('parse').task)}\n"
                         f"candidates: {len(selection.descriptors)}, ranked {list(decision.ranked_ids)} by "
                         f"{decision.source}\n")
        for stage, reason in selection.record.fallbacks.items():
            sys.stdout.write(f"fallback in {stage}: {reason}\n")
        for note in selection.record.notes:
            sys.stdout.write(f"note: {note}\n")
        sys.stdout.write(f"wrote: {', '.join(sorted(written))} in {args.out}\n")
    return 0 if selection.ranked else 1


def _keep_scene(scene: str, out: str) -> bool:
    """Copy the scene file a run read into its folder as ``scene.npz`` (not over itself); True when copied."""
    import shutil
    from pathlib import Path

    source, target = Path(scene), Path(out) / "scene.npz"
    if target.exists() and target.resolve() == source.resolve():
        return False
    shutil.copyfile(source, target)
    return True


def _check_out_folder(out: str) -> None:
    """Refuse an output path that is a file before any work is done."""
    from tograsp.outputs import check_out_folder

    check_out_folder(out)


def _experience_row(experience) -> dict[str, Any]:
    return {"experience_id": experience.experience_id, "created_utc": experience.created_utc,
            "source": experience.source, "instruction": experience.instruction, "target_object":
            experience.target_object, "part_cue": experience.part_cue, "part_role": experience.part_role,
            "object_shape": experience.object_shape, "elongation": round(experience.elongation, 3),
            "reasoning": experience.reasoning, "text_embedder": experience.text_embedder,
            "image_embedder": experience.image_embedder}


def _cmd_memory_transfer(args: argparse.Namespace) -> int:
    """``memory export`` (read-only) and ``memory import``: JSON lines plus crops (tograsp.memory.transfer)."""
    from tograsp.memory.transfer import export_experiences, import_experiences

    if args.memory_command == "export":
        with _store(args.db, read_only=True) as store:
            report: Any = export_experiences(store, args.out)
        line = (f"exported {report.experiences} experience(s) and {report.crops} crop(s) to {report.folder}"
                + (f"; {len(report.missing_crops)} without their lost crop" if report.missing_crops else ""))
    else:
        with _store(args.db) as store:
            report = import_experiences(store, args.folder)
        line = (f"imported {report.imported} of {report.lines} experience(s) ({report.crops} crop(s)) into {args.db}"
                + (f"; {report.skipped_duplicates} already there, skipped" if report.skipped_duplicates else ""))
    if args.json:
        _write_json(report)
    else:
        sys.stdout.write(line + "\n")
    return 0


def _cmd_memory(args: argparse.Namespace) -> int:
    from tograsp.memory.embedders import cosine

    if args.memory_command in ("export", "import"):
        return _cmd_memory_transfer(args)
    if args.memory_command == "serve":
        from tograsp.backends import experience_store_backend
        from tograsp.core.errors import InputError, describe
        from tograsp.hitl_web import CorrectionServer

        if experience_store_backend(args.db) != "sqlite":  # the correction page opens SQLite files only
            raise InputError(describe("memory serve --db", "a SQLite file", "a PostgreSQL URL",
                                      "Serve with a SQLite file, then `tograsp memory export` it and `tograsp memory "
                                      "import` the folder into the PostgreSQL store."))
        server = CorrectionServer(args.run, args.db, _text_embedder(args.text_embedder),
                                  _image_embedder(args.image_embedder),
                                  args.scene, args.host, args.port, allow_remote=args.allow_remote)
        sys.stdout.write(f"correction page for {args.run}: {server.url} (Ctrl-C to stop)\n")
        sys.stdout.flush()
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            server.close()
        return 0
    exit_status = 0
    with _store(args.db) as store:
        if args.memory_command == "add":
            from tograsp.corrections import correction_from_run, object_correction_from_run

            if args.object is not None:
                from tograsp.core.errors import InputError, describe

                if args.name is not None and not args.name.strip():
                    raise InputError(describe("--name", "what the object is", "an empty name"))
                experience, crop = object_correction_from_run(args.run, args.object, args.reason,
                                                              _text_embedder(args.text_embedder),
                                                              _image_embedder(args.image_embedder),
                                                              args.name, args.scene, args.source)
            else:
                experience, crop = correction_from_run(args.run, _part_ids(args.part), args.reason,
                                                       _text_embedder(args.text_embedder),
                                                       _image_embedder(args.image_embedder),
                                                       args.role, args.scene, args.source)
            store.add(experience, crop)
            result: Any = _experience_row(experience)
        elif args.memory_command == "check":
            report = store.repair() if args.repair else store.check()
            result = {**report.as_dict(), "repaired": bool(args.repair)}
            exit_status = 0 if (report.ok or args.repair) else 1
        elif args.memory_command == "list":
            result = [_experience_row(e) for e in store.all()]
        elif args.memory_command == "show":
            result = {**_experience_row(store.get(args.experience_id)),
                      "image": str(store.image_path(args.experience_id) or "")}
        elif args.memory_command == "delete":
            if not store.delete(args.experience_id):
                store.get(args.experience_id)  # raises the typed error that lists how to find IDs
            result = {"deleted": args.experience_id}
        else:  # search
            embedder = _text_embedder(args.text_embedder)
            query = embedder.embed([args.instruction])[0]
            rows = [(cosine(query, e.text_embedding), e) for e in store.all() if e.text_embedder == embedder.name]
            result = [{"similarity": round(sim, 3), **_experience_row(e)}
                      for sim, e in sorted(rows, key=lambda r: -r[0])[: args.top]]
    if args.json or args.memory_command in ("show",):
        _write_json(result)
    elif isinstance(result, list):
        for row in result:
            prefix = f"{row['similarity']:.3f}  " if "similarity" in row else ""
            sys.stdout.write(f"{prefix}{row['experience_id'][:8]}  {row['instruction']!r}: {row['part_role']} the "
                             f"{row['part_cue']!r} ({row['target_object']}, {row['source']})\n")
        if not result:
            sys.stdout.write("no experience\n")
    else:
        sys.stdout.write(f"{json.dumps(result)}\n")
    return exit_status


def _cmd_replay(args: argparse.Namespace) -> int:
    from tograsp.replay import replay_run

    recaller = _recaller(args.memory, args.text_embedder, args.image_embedder) if args.memory else None
    result = replay_run(args.run, args.scene, recaller)
    if args.json:
        _write_json({"reproduced": result.reproduced, "differences": list(result.differences),
                     "ranked_ids": list(result.replayed.decision.ranked_ids),
                     "record_id": result.recorded.record_id})
    elif result.reproduced:
        sys.stdout.write(f"reproduced: record {result.recorded.record_id} gives the same ranking "
                         f"{list(result.replayed.decision.ranked_ids)} and the same final grasp\n")
    else:
        sys.stdout.write("NOT reproduced:\n" + "".join(f"  {d}\n" for d in result.differences))
    return 0 if result.reproduced else 1


def _cmd_sim_render(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tograsp.sim.commands import SimCommandConfig, render_scene_to_dir
    from tograsp.sim.objects import object_families

    config = SimCommandConfig(camera=args.camera)
    if args.clutter:
        config = replace(config, scene=replace(config.scene, clutter=True))
    family, metadata = args.task, {}
    if args.task is not None and args.task not in object_families():
        from tograsp.bench.tasks import family_for_task

        family, metadata = family_for_task(args.task), {"task": args.task}
    result = render_scene_to_dir(args.seed, family, args.out, config, metadata)
    if args.json:
        _write_json(result)
    else:
        sys.stdout.write(f"wrote {', '.join(sorted(result['paths'].values()))}\n")
    return 0


def _cmd_sim_bench(args: argparse.Namespace) -> int:
    from tograsp.sim.commands import run_sim_benchmark

    result = run_sim_benchmark(args.trials, args.seed)
    if args.json:
        _write_json(result)
    else:
        sys.stdout.write(f"{result['trials_per_minute']:.1f} trials/min, median render "
                         f"{result['median_render_ms']:.1f} ms, median trial {result['median_trial_s']:.3f} s\n")
    return 0


def _bench_report(args: argparse.Namespace, result: dict[str, Any], keep_trials: bool, lines: list[str]) -> int:
    """Print a benchmark's result: the JSON (without the per-trial rows unless asked), or the text lines."""
    if not keep_trials:
        result.pop("trials", None)
    if args.json:
        _write_json(result)
    else:
        sys.stdout.write("".join(f"{line}\n" for line in lines))
    return 0


def _cmd_bench_proposers(args: argparse.Namespace) -> int:
    from tograsp.backends import split_backend_specs
    from tograsp.bench.proposers import ProposerBenchConfig, run_proposer_benchmark

    config = ProposerBenchConfig(scenes=args.scenes, proposers=split_backend_specs(args.proposers), seed=args.seed,
                                 open_fully=args.open_fully)
    result = run_proposer_benchmark(config)
    lines = [f"{name:<18} median {row['median_proposal_s']:.3f} s, {row['mean_candidates']:.1f} candidates, "
             f"top-1 success {row['top1_successes']}/{row['scenes']}" for name, row in result["proposers"].items()]
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_task_regions(args: argparse.Namespace) -> int:
    from tograsp.bench.task_regions import TaskRegionBenchConfig, run_task_region_benchmark

    result = run_task_region_benchmark(TaskRegionBenchConfig(scenes_per_task=args.scenes_per_task, seed=args.seed,
                                                             camera=args.camera))
    lines = [f"{task:<24} mIoU {row['mIoU']:.3f} ({row['success']} > 0.5)   whole object "
             f"{row['whole_object_mIoU']:.3f} ({row['whole_object_success']})"
             for task, row in [*result["by_task"].items(), ("overall", result["overall"])] if row["samples"]]
    lines.append(f"hidden grasp part: {result['hidden_grasp_part']} samples")
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_memory(args: argparse.Namespace) -> int:
    from tograsp.bench.memory import MemoryBenchConfig, run_memory_benchmark

    result = run_memory_benchmark(MemoryBenchConfig(
        test_seeds=args.test_seeds, train_seeds=tuple(int(s) for s in args.train_seeds.split(",")),
        text_embedder=args.text_embedder, image_embedder=args.image_embedder, execute=args.execute))
    rows = [*result["by_task"].items(),
            ("overall", {"without_memory": result["without_memory"], "with_memory": result["with_memory"]})]
    lines = [f"{task:<24} without memory {row['without_memory']['success']} (mIoU {row['without_memory']['mIoU']:.3f})"
             f"   with memory {row['with_memory']['success']} (mIoU {row['with_memory']['mIoU']:.3f})"
             for task, row in rows]
    lines.append(f"experience activated: {result['activated']}")
    return _bench_report(args, result, args.per_trial, lines)


def _sizes(text: str) -> tuple[int, ...]:
    """``"1000,10000,100000"``: store sizes for ``bench memory-scale``."""
    from tograsp.bench.memory_scale import parse_sizes
    from tograsp.core.errors import ConfigError

    try:
        return parse_sizes(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _cmd_bench_image_retrieval(args: argparse.Namespace) -> int:
    from tograsp.backends import split_backend_specs
    from tograsp.bench.image_retrieval import ImageRetrievalBenchConfig, run_image_retrieval_benchmark

    result = run_image_retrieval_benchmark(ImageRetrievalBenchConfig(
        embedders=split_backend_specs(args.embedders), gallery_views=args.gallery_views,
        query_views=args.query_views))
    lines = [f"{name:<20} precision@1 {row['precision_at_1']}   precision@3 {row['precision_at_3']}"
             for name, row in result["embedders"].items()]
    return _bench_report(args, result, True, lines)


def _cmd_bench_memory_scale(args: argparse.Namespace) -> int:
    from tograsp.bench.memory_scale import MemoryScaleConfig, run_memory_scale_benchmark

    result = run_memory_scale_benchmark(MemoryScaleConfig(sizes=args.sizes, queries=args.queries,
                                                          linear_max=args.linear_max, seed=args.seed))
    lines = []
    for row in result["sizes"]:
        scan = row["linear_scan_ms"]
        lines.append(f"{row['experiences']:>8} experiences: build {row['build_s']:.2f} s, index "
                     f"{row['index_build_s']:.2f} s, recall median {row['recall_ms']['median']:.2f} ms (p95 "
                     f"{row['recall_ms']['p95']:.2f})"
                     + (f", linear scan median {scan['median']:.1f} ms, same results: "
                        f"{row['identical_to_linear_scan']}" if scan is not None else ""))
    return _bench_report(args, result, True, lines)


def _cmd_bench_object_sets(args: argparse.Namespace) -> int:
    from tograsp.bench.object_sets import ObjectSetBenchConfig, run_object_set_benchmark

    result = run_object_set_benchmark(ObjectSetBenchConfig(object_set=args.set, trials=args.trials, seed=args.seed,
                                                           split=args.split, masses=args.masses, views=args.views))
    lines = [f"{task:<20} task-valid {row['task_valid']}, held {row['held']}"
             + (f", pipeline errors {row['errors']}" if row["errors"] else "")
             for task, row in [*result["per_task"].items(), ("overall", result["overall"])]]
    lines += [f"  {name.replace('_', ' ')}: task-valid {row['task_valid']}"
              for name, row in result["overall"].get("subsets", {}).items()]
    lines += [f"  {n} x {reason}" for reason, n in list(result["overall"]["failure_reasons"].items())[:6]]
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_objects(args: argparse.Namespace) -> int:
    from tograsp.bench.objects import ObjectBenchConfig, run_object_benchmark

    if args.set is not None:
        return _cmd_bench_object_sets(args)
    result = run_object_benchmark(ObjectBenchConfig(scenes_per_task=args.scenes_per_task,
                                                    seed=0 if args.seed is None else args.seed))
    lines = [f"{task:<18} chose {row['chose']}, correct {row['correct']} (segmenter ceiling {row['ceiling']})"
             for task, row in result["by_task"].items()]
    lines.append(f"overall: chose {result['chose']}, correct {result['correct']}, ceiling {result['ceiling']}")
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_clutter(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tograsp.bench.clutter import ClutterBenchConfig, run_clutter_benchmark
    from tograsp.core.config import load_toml_config
    from tograsp.pipeline import PipelineConfig

    pipeline = PipelineConfig() if args.config is None else load_toml_config(PipelineConfig, args.config,
                                                                               args.section)
    if args.segmenter is not None:
        pipeline = replace(pipeline, object_segmenter=args.segmenter)
    bench_config = ClutterBenchConfig(split=args.split, scenes=args.scenes, min_categories=args.min_categories,
                                      target_choice=not args.instances_only, pipeline=pipeline,
                                      taught_views=args.taught_views, taught_embedder=args.taught_embedder)
    if args.config is not None:  # the file's tabletop settings are the ones under test
        bench_config = replace(bench_config, segmenter=pipeline.segmenter)
    result = run_clutter_benchmark(bench_config)
    lines = [f"instances {variant:<6} IoU > 0.5 {row['found']} (mIoU {row['mean_iou']}), under-segmented "
             f"{row['under_segmentations']}, over-segmented {row['over_segmentations']}, "
             f"{row['segment_s_mean']:.2f} s a scene" for variant, row in result["instances"].items()]
    if result["target_choice"] is not None:
        lines += [f"target {variant:<6} chose {row['chose']}, correct {row['correct']} (ceiling {row['ceiling']})"
                  for variant, row in result["target_choice"].items()]
    if result.get("taught"):
        taught = result["taught"]
        for variant, row in taught["readings"].items():
            lines.append(f"taught {variant:<6} ({taught['views_per_family']} view(s) a family, {taught['embedder']}) "
                         f"by look: correct {row['look']['correct']}, by look and size: correct "
                         f"{row['look_and_size']['correct']}, by look, size and shape: correct "
                         f"{row['look_size_and_shape']['correct']}, and over both readings: correct "
                         f"{row['both_readings']['correct']} (chose {row['both_readings']['chose']}); "
                         f"the reasoner, then both readings: correct {row['reasoner_then_both_readings']['correct']}")
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_segmentation(args: argparse.Namespace) -> int:
    from tograsp.bench.segmentation import SegmentationBenchConfig, run_segmentation_benchmark

    result = run_segmentation_benchmark(SegmentationBenchConfig(scenes=args.scenes, seed=args.seed))
    lines = [f"mIoU {result['mIoU']:.3f}, IoU > 0.5 in {result['success_rate'] * 100:.0f}% of "
             f"{len(result['trials'])} scenes"]
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_holds(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tograsp.bench.holds import HoldsBenchConfig, run_holds_benchmark
    from tograsp.pipeline import PipelineConfig

    seed = args.seed if args.seed is not None else (1000 if args.split == "test" else 0)
    pipeline = PipelineConfig()
    if args.no_contact_tilt:  # the hold model as it was before the contact tilt (and the yaw that came after it)
        pipeline = replace(pipeline, hold=replace(pipeline.hold, round_fit_rms_m=None, axis_radius_m=None))
    elif args.no_contact_yaw:  # the hold model as it was before the contact yaw (HoldConfig.axis_radius_m)
        pipeline = replace(pipeline, hold=replace(pipeline.hold, axis_radius_m=None))
    result = run_holds_benchmark(HoldsBenchConfig(trials=args.trials, seed=seed, split=args.split,
                                                  candidates=args.candidates, group=args.group, pipeline=pipeline))

    def line(name: str, table: dict[str, Any]) -> str:
        hold, slip = table["predicted_hold"], table["predicted_slip"]
        agreement = "-" if table["agreement"] is None else f"{table['agreement'] * 100:.1f}%"
        return (f"{name:<18} {table['executed']} executed: predicted hold {hold['held']} held / {hold['dropped']} "
                f"dropped, predicted slip {slip['held']} held / {slip['dropped']} dropped; agreement {agreement}")

    lines = [line(task, table) for task, table in result["by_task"].items()]
    lines += [line("overall", result["overall"]), line("first ranked", result["first_ranked"])]
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_protocol(args: argparse.Namespace) -> int:
    from tograsp.bench.protocol import ProtocolConfig, run_protocol

    seed = args.seed if args.seed is not None else (1000 if args.split == "test" else 0)
    result = run_protocol(ProtocolConfig(groups=tuple(args.groups.split(",")), trials=args.trials, seed=seed,
                                         camera=args.camera, split=args.split, max_attempts=args.attempts,
                                         retry_attempts=args.retry, arm=args.arm, views=args.views))
    lines = [f"{task:<18} " + "  ".join(f"{g}: {c}" for g, c in cells.items())
             for task, cells in result["task_valid_counts"].items()]
    for group, cells in result["rates"].items():
        r = cells["overall"]
        lines.append(f"overall {group}: {r['successes']}/{r['trials']} (95% CI {r['low'] * 100:.0f}-"
                     f"{r['high'] * 100:.0f}%)")
    lines += [f"with retry ({args.retry} attempts) {g}: {text}" for g, text in result.get("with_retry", {}).items()]
    lines += [f"{name.replace('_', ' ')}: p = {test['p_value']:.4f} ({test['test']})"
              for name, test in result["tests"].items()]
    lines += [f"failures {g}: " + ", ".join(f"{mode} {n}" for mode, n in modes.items() if n)
              for g, modes in result["failure_modes"].items()]
    lines += [f"arm {result['config']['arm']} {g}: {a['rejected']} of {a['checked']} candidates out of reach, "
              f"{a['trials_with_none_feasible']} trials with none in reach"
              for g, a in result.get("arm_feasibility", {}).items()]
    hold = result.get("hold_confusion", {}).get("all")
    if hold and hold["executed"]:
        lines.append(f"hold model on {hold['executed']} first executions: predicted hold {hold['predicted_hold']}, "
                     f"predicted slip {hold['predicted_slip']}, agreement {hold['agreement'] * 100:.0f}%")
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_s2(args: argparse.Namespace) -> int:
    from tograsp.bench.s2 import S2_TASKS, S2BenchConfig, run_s2_benchmark

    tasks = tuple(args.tasks.split(",")) if args.tasks else S2_TASKS
    result = run_s2_benchmark(S2BenchConfig(tasks=tasks, trials=args.trials, split=args.split,
                                            methods=tuple(args.methods.split(",")),
                                            image_embedder=args.image_embedder))
    lines = [f"{method:<15} grasp success {row['grasp_success']} ({row['grasp_success_rate']['low'] * 100:.0f}-"
             f"{row['grasp_success_rate']['high'] * 100:.0f}%), task region SSR {row['task_region_ssr']}, "
             f"mIoU {row['mIoU']:.3f}" for method, row in result["methods"].items()]
    lines += [f"{task:<24} " + "  ".join(f"{m}: {row['grasp_success']}" for m, row in cells.items())
              for task, cells in result["by_task"].items()]
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_s2_sweep(args: argparse.Namespace) -> int:
    from tograsp.bench.s2 import S2_TASKS
    from tograsp.bench.s2_sweep import S2SweepConfig, run_s2_sweep

    tasks = tuple(args.tasks.split(",")) if args.tasks else S2_TASKS
    result = run_s2_sweep(S2SweepConfig(tasks=tasks, trials=args.trials, splits=tuple(args.splits.split(",")),
                                        image_embedder=args.image_embedder, per_trial=args.per_trial))
    splits = result["config"]["splits"]

    def cells(row: dict[str, Any]) -> str:
        return "   ".join(f"{split} SSR {row[split]['ssr']} (mIoU {row[split]['mIoU']:.3f}"
                           + (f", activated {row[split]['activated']})" if "activated" in row[split] else ")")
                           for split in splits)

    lines = [f"{row['name']:<32} {cells(row)}" for row in [*result["retrieval_grid"], *result["gate_sweep"]]]
    lines.append(f"{'without memory':<32} {cells(result['without_memory'])}")
    chosen = result["chosen"]
    if chosen is None:
        lines.append("chosen: none (no tune split)")
    else:
        lines += [f"chosen on tune: {row['name']}{' (the default)' if row['is_default'] else ''}: {cells(row)}"
                  for row in (chosen["retrieval"], chosen["gate"])]
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_sentences(args: argparse.Namespace) -> int:
    from tograsp.bench.sentences import SentenceBenchConfig, run_sentence_benchmark
    from tograsp.reasoning.parse import ParseConfig

    parse = ParseConfig() if args.similarity_threshold is None else ParseConfig(
        similarity_threshold=args.similarity_threshold)
    result = run_sentence_benchmark(SentenceBenchConfig(split=args.split, similarity=args.similarity, parse=parse,
                                                        per_trial=args.per_trial))
    lines = [f"{name:<5} {row['correct']}/{row['cases']} correct ({row['share'] * 100:.1f}%): specs "
             f"{row['specs']['correct']}/{row['specs']['cases']}, declines "
             f"{row['declines']['correct']}/{row['declines']['cases']}" for name, row in result["splits"].items()]
    lines += [f"  {name}: {fail['sentence']!r} {fail['verdict']}: {fail['reason']}"
              for name, row in result["splits"].items() if name != "all" for fail in row["failures"]]
    return _bench_report(args, result, args.per_trial, lines)


def _cmd_bench_report(args: argparse.Namespace) -> int:
    from tograsp.bench.report import ReportConfig, write_report

    title = _clean_text(args.title) if args.title else ReportConfig.page_title
    config = ReportConfig(page_title=title, charts=args.charts)
    written = write_report(args.results, args.out, config)
    sys.stdout.write(f"wrote {written} ({len(args.results)} results file(s))\n")
    return 0


def _fuzz_kinds(text: str) -> tuple[str, ...]:
    from tograsp.bench.fuzz import parse_kinds

    try:
        return parse_kinds(text)
    except ToGraspError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _cmd_bench_fuzz(args: argparse.Namespace) -> int:
    from tograsp.bench.fuzz import OUTCOMES, FuzzConfig, parse_replay, replay_case, run_fuzz

    config = FuzzConfig(cases=args.cases, seed=args.seed, kinds=args.kinds, time_limit_s=args.time_limit,
                        cli_share=args.cli_share, cli_entry="tograsp.cli:main")
    if args.replay is not None:
        row = replay_case(*parse_replay(args.replay), config)
        if args.json:
            _write_json(row)
        else:
            sys.stdout.write(f"{row['kind']} seed {row['seed']} ({row['variant']}, via {row['via']}): {row['outcome']}"
                             + (f" {row['error_type']}: {row['message']}" if row.get("error_type") else "") + "\n"
                             + (row.get("traceback") or ""))
        return 0 if row["outcome"] in ("clean_error", "ran") else 1
    result = run_fuzz(config)
    lines = [f"fuzz: {result['cases']} cases (seed {args.seed}) in {result['timings_s']['total']:.1f} s: "
             + ", ".join(f"{o} {result['counts'][o]}" for o in OUTCOMES)]
    lines += [f"  {kind:<12} " + ", ".join(f"{o} {n}" for o, n in row.items())
              for kind, row in result["by_kind"].items()]
    lines += [f"  {f['outcome']}: {f['kind']} seed {f['seed']} ({f['variant']}): {f['error_type']}: "
              f"{str(f['message'])[:160]} -> {f['replay']}" for f in result["failures"]]
    _bench_report(args, result, True, lines)
    return 0 if result["passed"] else 1


def _add_group_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--group", default=None, choices=("A", "B", "C", "D"),
                        help="ablation group of the critic paper (default D: isolation and critic on)")
    parser.add_argument("--vlm", action="store_true",
                        help="reason with the VLM configured by TOGRASP_VLM_BASE_URL / TOGRASP_VLM_MODEL "
                             "(parse, part choice and critic; the rules answer when a reply is unusable)")
    parser.add_argument("--memory", default=None, metavar="DB",
                        help="recall corrected experience from this SQLite file (see `tograsp memory`)")
    parser.add_argument("--text-embedder", default="auto", choices=_TEXT_EMBEDDERS,
                        help="text embedder for --memory (auto: MiniLM when installed)")
    parser.add_argument("--image-embedder", default=DEFAULT_IMAGE_EMBEDDER, help=_IMAGE_EMBEDDER_HELP)
    parser.add_argument("--proposer", default=None,
                        help="grasp_proposer backend (antipodal, contact_graspnet, graspnet_baseline, anygrasp or a "
                             "plug-in; its settings come from [backend_options.NAME] in --config)")
    parser.add_argument("--segmenter", default=None,
                        help="object_segmenter backend (tabletop, grounded-sam or a plug-in; settings from "
                             "[backend_options.NAME] in --config)")
    parser.add_argument("--part-proposer", default=None,
                        help="part_proposer backend (geometric-cues, ghs, sam-parts or a plug-in; settings from "
                             "[backend_options.NAME] in --config)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="tograsp", description="Task-oriented 6-DoF grasp selection.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error, not only its line")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    doctor = commands.add_parser("doctor", help="report versions, extras, backends, rendering and VLM settings")
    doctor.add_argument("--json", action="store_true", help="print the report as JSON")
    doctor.add_argument("--no-render-check", action="store_true", help="skip the MuJoCo headless render test")
    doctor.set_defaults(handler=_cmd_doctor)

    demo = commands.add_parser("demo", help="render a simulated scene, choose and execute a grasp, write the record")
    demo.add_argument("--config", default=None, help="TOML file with DemoConfig settings (pipeline sections too)")
    demo.add_argument("--section", default=None, help="table of the TOML file to read (default: the whole file)")
    demo.add_argument("--task", default=None, help="a task of the benchmark's table (default pour_travel_mug)")
    demo.add_argument("--seed", type=_count, default=None, help="scene seed (default 0)")
    demo.add_argument("--out", default="out/demo", help="output folder")
    demo.add_argument("--camera", default=None, help="simulated camera, angled or overhead (default angled)")
    demo.add_argument("--split", choices=("tune", "test", "any"), default=None,
                      help="generator split of the object (default tune; test: held-out variants, seeds 1000+)")
    _add_group_arguments(demo)
    demo.add_argument("--attempts", type=_positive, default=None, help="ranked-retry budget (default 3)")
    demo.add_argument("--json", action="store_true", help="print the summary as JSON")
    demo.set_defaults(handler=_cmd_demo)

    select = commands.add_parser("select", help="choose ranked grasps for a scene file and an instruction")
    select.add_argument("scene", help="scene .npz (rgb, depth, K, T_base_from_cam; see tograsp.io.scene)")
    select.add_argument("instruction", help='the task sentence, e.g. "Pour water from the travel mug."')
    select.add_argument("--out", required=True, help="output folder")
    select.add_argument("--also-scene", action="append", metavar="SCENE", default=None,
                        help="the same scene from another camera (same base frame), used when the views before it "
                             "offer no grasp; repeatable (not fused: the first view that offers a grasp decides)")
    select.add_argument("--config", default=None, help="TOML file with PipelineConfig settings")
    select.add_argument("--section", default=None, help="table of the TOML file to read (default: the whole file)")
    _add_group_arguments(select)
    select.add_argument("--json", action="store_true", help="print the decision and grasps as JSON")
    select.set_defaults(handler=_cmd_select)

    memory = commands.add_parser("memory", help="human-corrected experience: add, list, show, delete, search, "
                                                  "export, import")
    memory.add_argument("--db", default="tograsp-memory.db",
                        help="the experience store: a SQLite file, or postgresql://user@host/dbname")
    memory.add_argument("--json", action="store_true")
    memory.set_defaults(handler=_cmd_memory)
    memory_commands = memory.add_subparsers(dest="memory_command", required=True, metavar="MEMORY_COMMAND")
    add = memory_commands.add_parser("add", help="store a correction of a run: part N is the right one, or object N "
                                                 "is the named object")
    add.add_argument("--from", dest="run", required=True, help="folder of a demo or select run")
    which = add.add_mutually_exclusive_group(required=True)
    which.add_argument("--part", help="the part candidate ID(s) on parts.png, e.g. 2 or 1,2")
    which.add_argument("--object", type=_positive, default=None,
                       help="the object candidate ID on objects.png that the instruction meant (clutter)")
    add.add_argument("--name", default=None, help="with --object: what it is (default: the object the instruction "
                                                  "named)")
    add.add_argument("--reason", required=True, help="why, in words")
    add.add_argument("--role", default="grasp", choices=("grasp", "avoid"))
    add.add_argument("--scene", default=None, help="scene file of the run (default: FROM/scene.npz)")
    add.add_argument("--source", default="human")
    add.add_argument("--text-embedder", default="auto", choices=_TEXT_EMBEDDERS)
    add.add_argument("--image-embedder", default=DEFAULT_IMAGE_EMBEDDER, help=_IMAGE_EMBEDDER_HELP)
    serve = memory_commands.add_parser("serve", help="a web page to correct a run's part choice")
    serve.add_argument("--from", dest="run", required=True, help="folder of a demo or select run")
    serve.add_argument("--scene", default=None, help="scene file of the run (default: FROM/scene.npz)")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=_port, default=8765)
    serve.add_argument("--allow-remote", action="store_true",
                       help="serve a --host that is not loopback; the printed URL then carries the access token "
                            "every request needs")
    serve.add_argument("--text-embedder", default="auto", choices=_TEXT_EMBEDDERS)
    serve.add_argument("--image-embedder", default=DEFAULT_IMAGE_EMBEDDER, help=_IMAGE_EMBEDDER_HELP)
    memory_commands.add_parser("list", help="every stored experience")
    check = memory_commands.add_parser("check", help="compare the object crops on disk with the stored rows "
                                                     "(exit status 1 when they differ)")
    check.add_argument("--repair", action="store_true",
                       help="drop lost or damaged crops from their experiences (kept) and delete orphan files")
    for name in ("show", "delete"):
        sub = memory_commands.add_parser(name, help=f"{name} one experience")
        sub.add_argument("experience_id")
    search = memory_commands.add_parser("search", help="stored tasks most similar to an instruction")
    search.add_argument("instruction")
    search.add_argument("--top", type=_positive, default=5)
    search.add_argument("--text-embedder", default="auto", choices=_TEXT_EMBEDDERS)
    export = memory_commands.add_parser("export", help="write every experience to FOLDER: experiences.jsonl (JSON "
                                                       "lines, oldest first) and crops/<id>.png")
    export.add_argument("--out", required=True, metavar="FOLDER", help="a new folder (or one without an export)")
    import_ = memory_commands.add_parser("import", help="store the experiences of an export folder (all lines are "
                                                        "checked first; IDs already stored are skipped)")
    import_.add_argument("folder", metavar="FOLDER", help="a folder holding experiences.jsonl")
    for transfer in (export, import_):  # also accepted after the subcommand: `tograsp memory import --db DB FOLDER`
        transfer.add_argument("--db", default=argparse.SUPPRESS,
                              help="the experience store: a SQLite file, or postgresql://user@host/dbname")
        transfer.add_argument("--json", action="store_true", default=argparse.SUPPRESS)

    replay = commands.add_parser("replay", help="re-run a recorded decision offline with its recorded model replies")
    replay.add_argument("--from", dest="run", required=True, help="folder of a demo or select run")
    replay.add_argument("--scene", default=None, help="scene file of the run (default: FROM/scene.npz)")
    replay.add_argument("--memory", default=None, metavar="DB", help="the experience store, if the run used memory")
    replay.add_argument("--text-embedder", default="auto", choices=_TEXT_EMBEDDERS)
    replay.add_argument("--image-embedder", default=DEFAULT_IMAGE_EMBEDDER, help=_IMAGE_EMBEDDER_HELP)
    replay.add_argument("--json", action="store_true")
    replay.set_defaults(handler=_cmd_replay)

    sim = commands.add_parser("sim", help="the simulated world").add_subparsers(dest="sim_command", required=True,
                                                                                 metavar="SIM_COMMAND")
    render = sim.add_parser("render", help="render a seeded scene to scene.npz and PNGs")
    render.add_argument("--seed", type=_count, default=0)
    render.add_argument("--task", default=None, help="a task or an object family (default: a random family)")
    render.add_argument("--out", required=True, help="output folder")
    render.add_argument("--camera", default=None, help="camera name (default: overhead)")
    render.add_argument("--clutter", action="store_true", help="4-6 objects instead of one")
    render.add_argument("--json", action="store_true")
    render.set_defaults(handler=_cmd_sim_render)
    sim_bench = sim.add_parser("bench", help="render + execute random grasps; report trials per minute")
    sim_bench.add_argument("--trials", type=_positive, default=60)
    sim_bench.add_argument("--seed", type=_count, default=0)
    sim_bench.add_argument("--json", action="store_true")
    sim_bench.set_defaults(handler=_cmd_sim_bench)

    bench = commands.add_parser("bench", help="benchmarks").add_subparsers(dest="bench_command", required=True,
                                                                          metavar="BENCH_COMMAND")
    proposers = bench.add_parser("proposers", help="compare grasp proposers on simulated single-object scenes")
    proposers.add_argument("--scenes", type=_positive, default=40)
    proposers.add_argument("--proposers", default="antipodal,contact_graspnet",
                           help="comma-separated grasp_proposer backends, each optionally with settings: "
                                "contact_graspnet[width_source=\"network\";local_regions=false]")
    proposers.add_argument("--seed", type=_count, default=0)
    proposers.add_argument("--per-trial", action="store_true", help="include every trial in the output")
    proposers.add_argument("--open-fully", action="store_true",
                           help="open the jaws fully before the approach instead of to the proposed width")
    proposers.add_argument("--json", action="store_true")
    proposers.set_defaults(handler=_cmd_bench_proposers)
    regions = bench.add_parser("task-regions", help="task-region IoU against the grasp part (semantic isolation)")
    regions.add_argument("--scenes-per-task", type=_positive, default=5)
    regions.add_argument("--seed", type=_count, default=0)
    regions.add_argument("--camera", default="angled", choices=("angled", "overhead"))
    regions.add_argument("--per-trial", action="store_true", help="include every trial in the output")
    regions.add_argument("--json", action="store_true")
    regions.set_defaults(handler=_cmd_bench_task_regions)

    memory_bench = bench.add_parser("memory", help="part grounding with and without corrected experience")
    memory_bench.add_argument("--test-seeds", type=_positive, default=5)
    memory_bench.add_argument("--train-seeds", default="100", help="comma-separated seeds for the corrections")
    memory_bench.add_argument("--text-embedder", default="auto", choices=_TEXT_EMBEDDERS)
    memory_bench.add_argument("--image-embedder", default=DEFAULT_IMAGE_EMBEDDER, help=_IMAGE_EMBEDDER_HELP)
    memory_bench.add_argument("--execute", action="store_true", help="also execute and judge the grasps")
    memory_bench.add_argument("--per-trial", action="store_true", help="include every trial in the output")
    memory_bench.add_argument("--json", action="store_true")
    memory_bench.set_defaults(handler=_cmd_bench_memory)

    memory_scale = bench.add_parser("memory-scale", help="recall time against store size (synthetic experiences)")
    memory_scale.add_argument("--sizes", type=_sizes, default=(1000, 10000, 100000),
                              help="comma-separated store sizes (default 1000,10000,100000)")
    memory_scale.add_argument("--queries", type=_positive, default=50, help="timed recalls per size (default 50)")
    memory_scale.add_argument("--linear-max", type=_count, default=10000,
                              help="largest size at which the linear scan is timed and compared (default 10000)")
    memory_scale.add_argument("--seed", type=_count, default=0)
    memory_scale.add_argument("--json", action="store_true")
    memory_scale.set_defaults(handler=_cmd_bench_memory_scale)

    retrieval = bench.add_parser("image-retrieval", help="image-level retrieval precision of the image embedders "
                                                         "(tune-split gallery, test-split queries)")
    retrieval.add_argument("--embedders",
                           default='colour-shape,efficientnet-lite0,efficientnet-lite0[orientation="image"]',
                           help="comma-separated image-embedder backends, each with optional settings as "
                                "name[key=value;...] (default colour-shape, efficientnet-lite0 and "
                                "efficientnet-lite0[orientation=\"image\"])")
    retrieval.add_argument("--gallery-views", type=_positive, default=5, help="gallery views per family (tune seeds)")
    retrieval.add_argument("--query-views", type=_positive, default=5, help="query views per family (test seeds)")
    retrieval.add_argument("--json", action="store_true")
    retrieval.set_defaults(handler=_cmd_bench_image_retrieval)

    objects_bench = bench.add_parser("objects", help="target selection in clutter; with --set, task-valid executions "
                                                     "on an object set")
    objects_bench.add_argument("--scenes-per-task", type=_positive, default=5, help="target selection: scenes per task")
    objects_bench.add_argument("--set", choices=("robosuite", "own"), default=None,
                               help="task-valid single-attempt executions (group D) on an object set")
    objects_bench.add_argument("--trials", type=_positive, default=20, help="--set: trials (seeds) per task")
    objects_bench.add_argument("--split", choices=("tune", "test"), default=None,
                               help="--set own: the generator's tune or test split")
    objects_bench.add_argument("--masses", choices=("plausible", "file"), default="plausible",
                               help="--set robosuite: masses from the files' volumes and real densities (default), or "
                                    "as the files state them (robosuite's props weigh a few grams)")
    objects_bench.add_argument("--seed", type=_count, default=None, help="first seed (default: the split's first)")
    objects_bench.add_argument("--views", type=int, choices=(1, 2), default=1,
                               help="--set: 2 lets a second camera decide when the first view offers no grasp")
    objects_bench.add_argument("--per-trial", action="store_true", help="include every trial in the output")
    objects_bench.add_argument("--json", action="store_true")
    objects_bench.set_defaults(handler=_cmd_bench_objects)

    clutter = bench.add_parser("clutter", help="instances and target choice in 4-6-object scenes, without and with "
                                               "instance splitting")
    clutter.add_argument("--split", choices=("tune", "test"), default="test",
                         help="generator split of the objects and seeds (default test)")
    clutter.add_argument("--scenes", type=_positive, default=45, help="number of scenes (default 45: 9 tasks x 5)")
    clutter.add_argument("--min-categories", type=_positive, default=3, help="least object families a scene holds")
    clutter.add_argument("--instances-only", action="store_true",
                         help="score the segmenter's instances only, not the pipeline's target choice")
    clutter.add_argument("--config", default=None, help="TOML file with PipelineConfig settings (the segmenter's "
                                                        "section, [backend_options.NAME], the reasoners)")
    clutter.add_argument("--section", default=None, help="table of the TOML file to read (default: the whole file)")
    clutter.add_argument("--segmenter", default=None,
                         help="object_segmenter backend under test (default tabletop, read before and after "
                              "splitting; grounded-sam or a plug-in is read once, settings from --config)")
    clutter.add_argument("--taught-views", type=_count, default=0,
                         help="also recognise the target by its taught exemplars: views per family from the tune "
                              "split (default 0: off)")
    clutter.add_argument("--taught-embedder", default="efficientnet-lite0",
                         help="image embedder of the taught exemplars (default efficientnet-lite0)")
    clutter.add_argument("--per-trial", action="store_true", help="include every scene in the output")
    clutter.add_argument("--json", action="store_true")
    clutter.set_defaults(handler=_cmd_bench_clutter)

    segmentation = bench.add_parser("segmentation", help="object-mask IoU of the tabletop segmenter (simulated)")
    segmentation.add_argument("--scenes", type=_positive, default=22)
    segmentation.add_argument("--seed", type=_count, default=0)
    segmentation.add_argument("--per-trial", action="store_true", help="include every scene in the output")
    segmentation.add_argument("--json", action="store_true")
    segmentation.set_defaults(handler=_cmd_bench_segmentation)
    holds = bench.add_parser("holds", help="the hold model's verdict on every ranked candidate, each executed alone")
    holds.add_argument("--trials", type=_positive, default=20, help="scenes per task (default 20)")
    holds.add_argument("--candidates", type=_positive, default=10, help="ranked grasps executed per scene (default 10)")
    holds.add_argument("--split", choices=("tune", "test"), default=None,
                       help="generator split of the objects (seeds: tune 0-999, test 1000-1999)")
    holds.add_argument("--seed", type=_count, default=None, help="first seed (default: the split's first)")
    holds.add_argument("--group", default="D", choices=("A", "B", "C", "D"), help="pipeline group that ranks")
    holds.add_argument("--no-contact-tilt", action="store_true",
                       help="the hold model without its contact tilt and yaw (HoldConfig.round_fit_rms_m and "
                            "axis_radius_m = None), to compare")
    holds.add_argument("--no-contact-yaw", action="store_true",
                       help="the hold model without the part's local axis and the contact yaw "
                            "(HoldConfig.axis_radius_m = None), to compare")
    holds.add_argument("--per-trial", action="store_true", help="include every executed candidate in the output")
    holds.add_argument("--json", action="store_true")
    holds.set_defaults(handler=_cmd_bench_holds)
    protocol = bench.add_parser("protocol", help="task-valid executed selections: tasks x ablation groups x trials")
    protocol.add_argument("--groups", default="A,B,C,D", help="comma-separated groups among A-D")
    protocol.add_argument("--camera", default="angled", choices=("angled", "overhead"),
                          help="simulated camera (default: the angled one, which sees the containers' sides)")
    protocol.add_argument("--trials", type=_positive, default=20, help="trials per task and group (default 20)")
    protocol.add_argument("--split", choices=("tune", "test"), default=None,
                          help="generator split of the objects (test: the held-out variants, seeds from 1000)")
    protocol.add_argument("--attempts", type=_positive, default=1,
                          help="attempts that count (default 1: the paper's Table I has no retry)")
    protocol.add_argument("--retry", type=_count, default=3,
                          help="ranked-retry budget of the separate with-retry row (0: none)")
    protocol.add_argument("--seed", type=_count, default=None, help="first seed (default: the split's first)")
    protocol.add_argument("--arm", default=None, choices=("panda", "tm5_700", "ur5e"),
                          help="check the shortlist with this arm's IK in every group and count its rejections")
    protocol.add_argument("--views", type=int, choices=(1, 2), default=1,
                          help="2: when the camera's view offers no grasp, a second camera (the angled one's mirror) "
                               "decides (default 1, the paper's one camera)")
    protocol.add_argument("--per-trial", action="store_true", help="include every trial in the output")
    protocol.add_argument("--json", action="store_true")
    protocol.set_defaults(handler=_cmd_bench_protocol)
    s2 = bench.add_parser("s2", help="Hi-RAGrasp's experiment: 8 tasks x 3 methods (object mask, without and with "
                                     "memory) in 4-6-object clutter, one attempt each")
    s2.add_argument("--trials", type=_positive, default=20, help="scenes per task (default 20, as the paper)")
    s2.add_argument("--split", choices=("tune", "test"), default="test", help="generator split of the scenes")
    s2.add_argument("--methods", default="object_mask,without_memory,with_memory",
                    help="comma-separated methods among object_mask, without_memory, with_memory")
    s2.add_argument("--tasks", default=None, help="comma-separated tasks (default: the paper's 8)")
    s2.add_argument("--image-embedder", default=DEFAULT_IMAGE_EMBEDDER, help=_IMAGE_EMBEDDER_HELP)
    s2.add_argument("--per-trial", action="store_true", help="include every trial in the output")
    s2.add_argument("--json", action="store_true")
    s2.set_defaults(handler=_cmd_bench_s2)
    sweep = bench.add_parser("s2-sweep", help="Hi-RAGrasp's threshold sensitivity (Tables 2-4): the task region's "
                                              "SSR and mIoU over a grid of retrieval thresholds and the gate, on "
                                              "the S2 clutter scenes")
    sweep.add_argument("--trials", type=_positive, default=20, help="scenes per task and split (default 20)")
    sweep.add_argument("--tasks", default=None, help="comma-separated tasks (default: the paper's 8)")
    sweep.add_argument("--splits", default="tune,test",
                       help="comma-separated generator splits (default tune,test: tune chooses, test reports)")
    sweep.add_argument("--image-embedder", default=DEFAULT_IMAGE_EMBEDDER, help=_IMAGE_EMBEDDER_HELP)
    sweep.add_argument("--per-trial", action="store_true", help="include every scene's outcomes in the output")
    sweep.add_argument("--json", action="store_true")
    sweep.set_defaults(handler=_cmd_bench_s2_sweep)
    sentences = bench.add_parser("sentences", help="the offline instruction parser on its paraphrase suite")
    sentences.add_argument("--split", default="test", choices=("tune", "test", "all"))
    sentences.add_argument("--similarity", default="default", choices=("default", "minilm"),
                           help="word similarity for unknown verbs: the parser's offline default, or MiniLM cosines")
    sentences.add_argument("--similarity-threshold", type=float, default=None,
                           help="override ParseConfig.similarity_threshold (0.55 suits --similarity minilm)")
    sentences.add_argument("--per-trial", action="store_true", help="include every sentence's reading in the output")
    sentences.add_argument("--json", action="store_true")
    sentences.set_defaults(handler=_cmd_bench_sentences)
    report = bench.add_parser("report", help="one self-contained HTML page (tables, charts, trials) from benchmark "
                                             "JSON files")
    report.add_argument("results", nargs="+", metavar="RESULTS.json",
                        help="JSON written by `tograsp bench ... --json` (with --per-trial for the trials grid)")
    report.add_argument("--out", required=True, metavar="REPORT.html", help="the HTML file to write")
    report.add_argument("--title", default=None, help="the page's title (default 'tograsp benchmark report')")
    report.add_argument("--charts", default="auto", choices=("auto", "always", "never"),
                        help="auto: charts when matplotlib is installed, else the page says they are left out")
    report.set_defaults(handler=_cmd_bench_report)
    fuzz = bench.add_parser("fuzz", help="malformed scenes, instructions, configs and VLM replies through the real "
                                         "entry points: clean errors, runs, uncaught errors, hangs, workspace "
                                         "violations (exit status 1 unless the last three are 0)")
    fuzz.add_argument("--cases", type=_positive, default=200, help="number of cases (default 200)")
    fuzz.add_argument("--seed", type=_count, default=0)
    fuzz.add_argument("--kinds", type=_fuzz_kinds, default=("scene", "instruction", "config", "reply"),
                      help="comma-separated kinds among scene, instruction, config, reply (default all)")
    fuzz.add_argument("--time-limit", type=float, default=60.0, metavar="SECONDS",
                      help="per-case limit; a case still running then is a hang (default 60)")
    fuzz.add_argument("--cli-share", type=float, default=0.1,
                      help="share of scene, instruction and config cases run through `tograsp select` (default 0.1)")
    fuzz.add_argument("--replay", default=None, metavar="KIND:SEED",
                      help="run one case again (the 'replay' entry of a failing case) and show its traceback")
    fuzz.add_argument("--json", action="store_true")
    fuzz.set_defaults(handler=_cmd_bench_fuzz)
    return parser


def bench_progress(args: argparse.Namespace, stream: Any) -> logging.Handler | None:
    """A handler that shows a benchmark's per-trial log lines on ``stream`` as progress, or None.

    Only for ``tograsp bench ...`` on a terminal (``stream.isatty()``) without ``--json`` and without
    ``-v`` (which shows them anyway): a long benchmark then says where it is, and a pipe, a file or
    JSON output stays quiet.
    """
    if getattr(args, "command", None) != "bench" or getattr(args, "json", False) or args.verbose:
        return None
    isatty = getattr(stream, "isatty", None)
    if not callable(isatty) or not isatty():
        return None
    handler = logging.StreamHandler(stream)
    handler.setLevel(logging.INFO)
    handler.setFormatter(logging.Formatter("tograsp bench: %(message)s"))
    bench_logger = logging.getLogger("tograsp.bench")
    bench_logger.setLevel(logging.INFO)
    bench_logger.propagate = False  # the root handler shows warnings only; this one shows the progress
    bench_logger.addHandler(handler)
    return handler


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code (2 for a tograsp error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    bench_progress(args, sys.stderr)
    try:
        return int(args.handler(args))
    except KeyboardInterrupt:
        sys.stderr.write("tograsp: interrupted\n")
        return 130
    except Exception as exc:
        # one line for a person (the traceback with --debug); the decision record, if any, was written
        if args.debug:
            raise
        message = " ".join(_clean_text(str(exc)).split()) or repr(exc)
        kind = type(exc).__name__ if isinstance(exc, ToGraspError) else f"unexpected {type(exc).__name__}"
        sys.stderr.write(f"tograsp: {kind}: {message}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
