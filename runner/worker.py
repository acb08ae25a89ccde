"""Runs one task in whatever process the executor chose, and publishes its outputs.

Everything crossing the process boundary is plain data (``TaskSpec``, ``TaskResult``),
so the same function serves the serial, process-pool and Dask executors.
"""

from __future__ import annotations

import shutil
import sys
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from runner.cache import MANIFEST, entry_dir, key_lock, new_temp_dir, publish, read_manifest
from runner.errors import RunnerError
from runner.plugins import StageRef
from runner.stage import Inputs, Stage
from runner.threads import limit_task_threads


@dataclass(frozen=True)
class TaskSpec:
    task_id: str
    stage: str
    item: str
    key: str
    ref: StageRef
    params: dict
    inputs: dict[str, str]
    side: dict[str, dict[str, str]]
    root: str
    cache_root: str
    sys_path: tuple[str, ...] = ()
    force: bool = False


@dataclass
class TaskResult:
    task_id: str
    status: str  # "ran" | "cached" | "failed"
    out_hash: str | None = None
    seconds: float = 0.0
    error: str | None = None
    warnings: list[str] = field(default_factory=list)


_CLASSES: dict[StageRef, type[Stage]] = {}


def execute(spec: TaskSpec) -> TaskResult:
    """Run a task unless a concurrent run already published its key."""
    for p in spec.sys_path:
        if p not in sys.path:
            sys.path.append(p)
    cache_root = Path(spec.cache_root)
    start = time.perf_counter()
    with key_lock(cache_root, spec.key):
        final = entry_dir(cache_root, spec.key)
        if (final / MANIFEST).is_file() and not spec.force:
            return TaskResult(spec.task_id, "cached", read_manifest(final)["out_hash"])
        tmp = new_temp_dir(cache_root, spec.key)
        try:
            limit_task_threads()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                _run_stage(spec, tmp)
            seconds = time.perf_counter() - start
            meta = {"stage": spec.stage, "item": spec.item, "seconds": seconds}
            out_hash = publish(cache_root, spec.key, tmp, meta, replace=spec.force)
        except RunnerError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            return TaskResult(
                spec.task_id, "failed", seconds=time.perf_counter() - start, error=str(exc)
            )
        except Exception as exc:  # a bug in a stage: keep the traceback, show one line
            shutil.rmtree(tmp, ignore_errors=True)
            log = cache_root / "logs" / f"{spec.task_id.replace('/', '_')}.log"
            log.write_text(traceback.format_exc())
            message = f"{type(exc).__name__}: {exc} (traceback: {log})"
            return TaskResult(
                spec.task_id, "failed", seconds=time.perf_counter() - start, error=message
            )
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    notes = [f"{w.category.__name__}: {w.message}" for w in caught]
    return TaskResult(spec.task_id, "ran", out_hash, seconds, warnings=notes)


def _run_stage(spec: TaskSpec, out_dir: Path) -> None:
    cls = _CLASSES.get(spec.ref)
    if cls is None:
        cls = _CLASSES[spec.ref] = spec.ref.load()
    params = cls.Params(**spec.params)
    inputs = Inputs(
        item=spec.item,
        paths={k: Path(v) for k, v in spec.inputs.items()},
        side={name: {k: Path(v) for k, v in group.items()} for name, group in spec.side.items()},
        root=Path(spec.root),
    )
    cls().run(inputs, params, out_dir)
