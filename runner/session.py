"""A loaded pipeline with everything the commands share: registry, tasks, cache, keys."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from runner.cache import Cache
from runner.graph import Task, build_tasks
from runner.keys import KeyMaker, explain
from runner.plugins import Registry, build_registry
from runner.spec import BoundStage, Pipeline, bind, load_pipeline


@dataclass
class PlanRow:
    """What a task would do now: ``cached``, ``stale`` (would run) or ``pending``."""

    task: Task
    status: str
    key: str | None
    reasons: list[str]


class Session:
    def __init__(self, file: str | Path, overrides: list[str] = ()) -> None:
        self.pipe: Pipeline = load_pipeline(file, overrides)
        plugin_paths = [self.pipe.root / "plugins"] if (self.pipe.root / "plugins").is_dir() else []
        self.registry: Registry = build_registry([*plugin_paths, *self.pipe.plugin_paths])
        self.bound: dict[str, BoundStage] = bind(self.pipe, self.registry)
        self.tasks: dict[str, Task] = build_tasks(self.pipe, self.bound)
        self.cache = Cache(self.pipe.cache_dir)
        self.keys = KeyMaker(self.pipe, self.bound, self.registry, self.cache)
        self.pipeline_id = str(self.pipe.file.resolve())
        self.sys_path = tuple(p for p in sys.path if p)

    def select(self, only: list[str]) -> list[Task]:
        """Tasks of the ``only`` stages and of every stage upstream of them (all when empty)."""
        if not only:
            return list(self.tasks.values())
        wanted: set[str] = set()
        todo = list(only)
        while todo:
            name = todo.pop()
            if name in wanted:
                continue
            wanted.add(name)
            todo.extend(s for s in self.pipe.stages[name].sources if s in self.pipe.stages)
        return [t for t in self.tasks.values() if t.stage in wanted]

    def plan(self, tasks: list[Task], force: set[str] = frozenset()) -> list[PlanRow]:
        """Status of each task without running anything (``runner status``, ``--dry-run``)."""
        out_hashes: dict[str, str] = {}
        rows = []
        for task in tasks:
            parts = self.keys.parts(task, out_hashes)
            if parts is None:
                waiting = [d for d in task.deps if d not in out_hashes]
                rows.append(
                    PlanRow(
                        task,
                        "pending",
                        None,
                        [
                            f"waits for {waiting[0]}"
                            + (f" and {len(waiting) - 1} more" if len(waiting) > 1 else "")
                        ],
                    )
                )
                continue
            key = self.keys.key(task, parts)
            out_hash = None if task.stage in force else self.cache.lookup(key)
            if out_hash is not None:
                out_hashes[task.id] = out_hash
                rows.append(PlanRow(task, "cached", key, []))
                continue
            last = self.cache.last(self.pipeline_id, task.stage, task.item)
            reasons = (
                ["forced (--force)"]
                if task.stage in force
                else explain(last[1] if last else None, parts)
            )
            rows.append(PlanRow(task, "stale", key, reasons))
        return rows

    def report_context(self):
        """What the report and its extensions read (``runner.report.ReportContext``)."""
        import json

        from runner.graph import stage_order
        from runner.report import LAST_RUN, ReportContext, StageInfo, read_json

        self.cache.flush()
        last = read_json(self.pipe.outputs_dir / LAST_RUN) or {}
        stages = {}
        for name in stage_order(self.pipe):
            bound = self.bound[name]
            stages[name] = StageInfo(
                name=name,
                uses=bound.spec.uses,
                version=bound.cls.version,
                params=bound.params.model_dump(mode="json"),
                input=bound.spec.input,
                side_inputs=dict(bound.spec.side_inputs),
            )
        keys = self.cache.last_all(self.pipeline_id)

        def task_inputs(stage: str, item: str) -> dict[str, Path]:
            task = self.tasks.get(f"{stage}@{item}")
            return {} if task is None else {s.item: s.path for s in task.primary if s.path}

        def task_key_parts(stage: str, item: str) -> tuple[str, dict] | None:
            row = keys.get((stage, item))
            return None if row is None else (row[0], json.loads(row[1]))

        return ReportContext(
            outputs_dir=self.pipe.outputs_dir,
            report_dir=self.pipe.outputs_dir / "report",
            pipeline_name=self.pipe.file.name,
            stages=stages,
            tasks=list(last.get("tasks", [])),
            run_ok=last.get("ok"),
            root=self.pipe.root,
            datasets=frozenset(self.pipe.datasets),
            task_inputs=task_inputs,
            task_key_parts=task_key_parts,
        )

    def close(self) -> None:
        self.cache.close()
