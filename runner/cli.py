"""``runner``: run, status, dag, plugins, clean, schema, and commands added by packages.

Packages add subcommands through the entry-point group ``runner.commands``: each entry is
a function ``register(subparsers)`` that adds its parser and sets ``func(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

from runner.errors import RunnerError
from runner.progress import print_table, stderr_console
from runner.report import LAST_RUN

COMMAND_GROUP = "runner.commands"
# 141: a reader closed the pipe (SIGPIPE, as a shell reports it)
EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 1, 2, 130, 141


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except RunnerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader left (`runner robot frames g1 | head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no error at exit flush
        return EXIT_BROKEN_PIPE


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="runner", description="Run cached, plugin-based motion pipelines."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="run a pipeline (only what changed is recomputed)")
    _pipeline_args(run)
    run.add_argument(
        "--only",
        nargs="+",
        action="extend",
        default=[],
        metavar="STAGE",
        help="run only these stages (and what they need upstream)",
    )
    run.add_argument(
        "--force",
        nargs="+",
        action="extend",
        default=[],
        metavar="STAGE",
        help="re-run these stages even when cached",
    )
    run.add_argument(
        "--jobs",
        "-j",
        type=int,
        default=os.cpu_count() or 1,
        help="parallel tasks (default: all cores)",
    )
    run.add_argument("--executor", choices=("serial", "process", "dask"), default="process")
    run.add_argument("--dask-address", metavar="tcp://HOST:PORT", help="an existing Dask scheduler")
    run.add_argument("--keep-going", "-k", action="store_true", help="continue past failed items")
    run.add_argument("--dry-run", "-n", action="store_true", help="say what would run, run nothing")
    run.add_argument(
        "--summary-json", type=Path, metavar="PATH", help="write the run summary as JSON"
    )
    run.set_defaults(func=cmd_run)

    status = sub.add_parser("status", help="what is cached, what is stale and why")
    _pipeline_args(status)
    status.add_argument("--why", metavar="STAGE@ITEM", help="explain one task")
    status.add_argument("--json", action="store_true")
    status.set_defaults(func=cmd_status)

    dag = sub.add_parser("dag", help="draw the pipeline per stage")
    _pipeline_args(dag)
    dag.add_argument("--format", choices=("mermaid", "dot"), default="mermaid")
    dag.set_defaults(func=cmd_dag)

    plugins = sub.add_parser("plugins", help="list stage types and where each comes from")
    plugins.add_argument(
        "pipeline",
        nargs="?",
        type=Path,
        default=None,
        help="include the plugin paths of this pipeline file",
    )
    plugins.add_argument("--json", action="store_true")
    plugins.set_defaults(func=cmd_plugins)

    clean = sub.add_parser("clean", help="drop cache entries no given pipeline references")
    clean.add_argument("pipelines", nargs="*", type=Path, default=[Path("pipeline.yaml")])
    clean.add_argument(
        "--set", dest="overrides", nargs="+", action="extend", default=[], metavar="K=V"
    )
    clean.add_argument("--dry-run", "-n", action="store_true")
    clean.set_defaults(func=cmd_clean)

    report = sub.add_parser(
        "report", help="write outputs/report/index.html from the current outputs"
    )
    _pipeline_args(report)
    report.add_argument(
        "--zip",
        type=Path,
        metavar="FILE",
        help="also write FILE: the report and every file it links to, to send or archive",
    )
    report.set_defaults(func=cmd_report)

    schema = sub.add_parser("schema", help="write the JSON Schema of pipeline files")
    schema.add_argument("pipeline", nargs="?", type=Path, default=None)
    schema.add_argument("-o", "--output", type=Path, help="file to write (default: stdout)")
    schema.set_defaults(func=cmd_schema)

    for ep in importlib.metadata.entry_points(group=COMMAND_GROUP):
        try:
            ep.load()(sub)
        except ImportError as exc:
            print(f"warning: command {ep.name!r} unavailable: {exc}", file=sys.stderr)
    return parser


def _pipeline_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("pipeline", type=Path, help="the pipeline file, e.g. pipeline.yaml")
    p.add_argument(
        "--set",
        dest="overrides",
        nargs="+",
        action="extend",
        default=[],
        metavar="K=V",
        help="override a value, e.g. stages.retarget.params.robot=unitree_g1 (YAML)",
    )


def _session(args: argparse.Namespace):
    from runner.session import Session

    return Session(args.pipeline, args.overrides)


def _check_stage_names(session, names: list[str], flag: str) -> None:
    from runner.errors import suggest

    for name in names:
        if name not in session.pipe.stages:
            raise RunnerError(
                f"{flag} {name}: no such stage{suggest(name, list(session.pipe.stages))}"
            )


def cmd_run(args: argparse.Namespace) -> int:
    from runner.executors import make_executor
    from runner.progress import Progress
    from runner.scheduler import Scheduler

    start = time.perf_counter()
    session = _session(args)
    try:
        _check_stage_names(session, args.only, "--only")
        _check_stage_names(session, args.force, "--force")
        tasks = session.select(args.only)
        if args.dry_run:
            return _print_plan(session, session.plan(tasks, set(args.force)))
        if args.jobs < 1:
            raise RunnerError(f"--jobs {args.jobs}: expected 1 or more")
        totals = Counter(t.stage for t in tasks)
        executor = make_executor(args.executor, args.jobs, args.dask_address)
        with Progress(dict(totals)) as progress:
            scheduler = Scheduler(session, executor, progress, set(args.force), args.keep_going)
            try:
                outcomes = scheduler.run(tasks)
            finally:
                executor.shutdown(cancel=scheduler.interrupted)
        ok = all(o.status in ("ran", "cached") for o in outcomes)
        summary = {"ok": ok, "tasks": [o.as_json() for o in outcomes]}
        if args.summary_json:
            _write_json(args.summary_json, summary)
        _write_json(session.pipe.outputs_dir / LAST_RUN, summary, indent=None)
        report = _write_report(session)  # before close: provenance comes from the cache index
    finally:
        session.close()
    _print_summary(outcomes, time.perf_counter() - start, args)
    stderr_console().print(f"report: {report}", markup=False)
    if scheduler.interrupted:
        return EXIT_INTERRUPTED
    return 0 if ok else EXIT_FAILED


def _write_report(session) -> Path:
    from runner.report import write_report

    return write_report(session.report_context())


def cmd_report(args: argparse.Namespace) -> int:
    from runner.session import Session

    session = Session(args.pipeline, args.overrides)
    try:
        page = _write_report(session)
    finally:
        session.close()
    print(page)
    if args.zip:
        from runner.report import write_bundle

        n, size = write_bundle(page.parent, session.pipe.outputs_dir, args.zip)
        print(f"{args.zip}: {n} files, {size / 1e6:.1f} MB before compression")
    return 0


def _write_json(path: Path, data: dict, indent: int | None = 2) -> None:
    from runner.report import write_atomic

    write_atomic(path, json.dumps(data, indent=indent))


def _print_summary(outcomes, seconds: float, args: argparse.Namespace) -> None:
    console = stderr_console()
    per_stage: dict[str, Counter] = {}
    times: Counter = Counter()
    for o in outcomes:
        per_stage.setdefault(o.stage, Counter())[o.status] += 1
        times[o.stage] += o.seconds
    print_table(console, [(s, c, times[s]) for s, c in per_stage.items()])
    failed = [o for o in outcomes if o.status == "failed"]
    for o in failed:
        console.print(f"failed {o.stage}@{o.item}: {o.error}", markup=False)
    skipped = sum(1 for o in outcomes if o.status == "skipped")
    total = Counter(o.status for o in outcomes)
    console.print(
        f"{total['ran']} ran, {total['cached']} cached, {total['failed']} failed, {skipped} skipped in {seconds:.2f} s",
        markup=False,
    )
    if failed:
        console.print(
            f"fix the inputs above and rerun `runner run {args.pipeline}`: finished tasks stay cached",
            markup=False,
        )


def _print_plan(session, rows) -> int:
    for row in rows:
        if row.status != "cached":
            print(f"{row.status:8} {row.task.id}: {'; '.join(row.reasons)}")
    counts = Counter(r.status for r in rows)
    print(
        f"{counts['stale']} would run, {counts['pending']} wait for upstream, {counts['cached']} cached"
    )
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    session = _session(args)
    try:
        rows = session.plan(list(session.tasks.values()))
    finally:
        session.close()
    if args.why:
        match = [r for r in rows if r.task.id == args.why]
        if not match:
            from runner.errors import suggest

            raise RunnerError(
                f"--why {args.why}: no such task{suggest(args.why, [r.task.id for r in rows])}"
            )
        row = match[0]
        print(f"{row.task.id}: {row.status}" + "".join(f"\n  - {r}" for r in row.reasons))
        return 0
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "stage": r.task.stage,
                        "item": r.task.item,
                        "status": r.status,
                        "key": r.key,
                        "reasons": r.reasons,
                    }
                    for r in rows
                ],
                indent=2,
            )
        )
        return 0
    per_stage: dict[str, Counter] = {}
    for r in rows:
        per_stage.setdefault(r.task.stage, Counter())[r.status] += 1
    for stage, c in per_stage.items():
        print(f"{stage:24} cached {c['cached']:5}  stale {c['stale']:5}  pending {c['pending']:5}")
    for r in rows:
        if r.status == "stale":
            print(f"  stale {r.task.id}: {'; '.join(r.reasons)}")
    return 0


def cmd_dag(args: argparse.Namespace) -> int:
    from runner.graph import stage_edges
    from runner.spec import load_pipeline

    pipe = load_pipeline(args.pipeline, args.overrides)
    edges = stage_edges(pipe)
    if args.format == "mermaid":
        lines = ["flowchart LR"]
        lines += [f"  {d}[({d})]" for d in pipe.datasets]
        lines += [f'  {n}["{n}<br/><i>{s.uses}</i>"]' for n, s in pipe.stages.items()]
        lines += [f"  {a} -->{'|' + label + '|' if label else ''} {b}" for a, b, label in edges]
    else:
        lines = ["digraph pipeline {", "  rankdir=LR;"]
        lines += [f'  "{d}" [shape=cylinder];' for d in pipe.datasets]
        lines += [f'  "{n}" [shape=box, label="{n}\\n({s.uses})"];' for n, s in pipe.stages.items()]
        lines += [
            f'  "{a}" -> "{b}"' + (f' [label="{label}"]' if label else "") + ";"
            for a, b, label in edges
        ]
        lines.append("}")
    print("\n".join(lines))
    return 0


def _registry(pipeline: Path | None):
    from runner.plugins import build_registry
    from runner.spec import load_pipeline

    if pipeline is None:
        local = Path("plugins")
        return build_registry([local] if local.is_dir() else [])
    pipe = load_pipeline(pipeline)
    local = pipe.root / "plugins"
    return build_registry(([local] if local.is_dir() else []) + pipe.plugin_paths)


def cmd_plugins(args: argparse.Namespace) -> int:
    registry = _registry(args.pipeline)
    rows = []
    for name in registry.names():
        cls = registry.load(name)
        rows.append(
            {
                "type": name,
                "version": cls.version,
                "gather": cls.gather,
                "origin": registry.entry(name).origin,
                "outputs": list(cls.outputs),
                "summary": (cls.__doc__ or "").strip().split("\n")[0],
            }
        )
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    from rich.table import Table

    table = Table(show_edge=False)
    for col in ("type", "version", "gather", "origin", "summary"):
        table.add_column(col)
    for r in rows:
        table.add_row(
            r["type"], r["version"], "yes" if r["gather"] else "", r["origin"], r["summary"]
        )
    from rich.console import Console

    Console().print(table)
    return 0


def cmd_clean(args: argparse.Namespace) -> int:
    from runner.cache import remove_dangling_views
    from runner.session import Session

    by_cache: dict[Path, set[str]] = {}
    sessions = []
    for file in args.pipelines:
        s = Session(file, args.overrides)
        sessions.append(s)
        keep = {r.key for r in s.plan(list(s.tasks.values())) if r.status == "cached"}
        by_cache.setdefault(s.cache.root, set()).update(keep)
    try:
        for s in sessions:
            s.cache.lock_exclusive()
        done = set()
        for s in sessions:
            if s.cache.root in done:
                continue
            done.add(s.cache.root)
            keep = by_cache[s.cache.root]
            if args.dry_run:
                print(f"{s.cache.root}: would keep {len(keep)} entries")
                continue
            removed, freed = s.cache.clean(keep)
            print(
                f"{s.cache.root}: removed {removed} entries ({freed / 1e6:.1f} MB), kept {len(keep)}"
            )
        prune_own_caches(sessions, args.dry_run)
        if not args.dry_run:
            for s in sessions:
                remove_dangling_views(s.pipe.outputs_dir)
    finally:
        for s in sessions:
            s.close()
    return 0


def prune_own_caches(sessions: list, dry_run: bool) -> None:
    """Remove the files of stages' own cache folders (``Stage.own_cache_dir``) that no
    stage of the given pipelines would use."""
    keep: dict[Path, set[str]] = {}
    for s in sessions:
        for bound in s.bound.values():
            folder = bound.cls.own_cache_dir()
            if folder is not None:
                names = bound.cls.own_cache_files(bound.params, s.pipe.root)
                keep.setdefault(folder, set()).update(names)
    for folder, names in keep.items():
        stale = (
            sorted(f for f in folder.iterdir() if f.is_file() and f.name not in names)
            if folder.is_dir()
            else []
        )
        size = sum(f.stat().st_size for f in stale)
        if dry_run:
            print(
                f"{folder}: would remove {len(stale)} files ({size / 1e6:.1f} MB), keep {len(names)}"
            )
            continue
        for f in stale:
            f.unlink(missing_ok=True)
        print(f"{folder}: removed {len(stale)} files ({size / 1e6:.1f} MB), kept {len(names)}")


def cmd_schema(args: argparse.Namespace) -> int:
    from runner.schema import pipeline_schema

    text = json.dumps(pipeline_schema(_registry(args.pipeline)), indent=2) + "\n"
    if args.output:
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
