"""The verdict matrix: which clip x robot pairs are good, from the stages' metrics.

Columns are the pipeline's trajectory stages (``report.yaml``), named by their robot;
every other stage whose ``input`` leads up to one of them adds the verdict metrics it
writes to that column's cells. Nothing here names a stage of the default pipeline: a new
column of metrics is a line in ``report.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from runner.report import ReportContext, StageInfo
from stages.report.config import TRAJECTORY, ReportConfig, Status, Verdict

RANK: dict[str, int] = {"info": -1, "good": 0, "warn": 1, "bad": 2, "failed": 3}


@dataclass(frozen=True)
class Column:
    """A robot (one trajectory stage, or several with disjoint items)."""

    robot: str
    label: str
    anchor: str
    trajectory_stages: tuple[str, ...]


@dataclass(frozen=True)
class Metric:
    verdict: Verdict
    stage: str
    value: Any
    status: Status


@dataclass
class Cell:
    item: str
    column: Column
    trajectory_stage: str | None  # None: no trajectory stage has this item
    metrics: list[Metric] = field(default_factory=list)
    failures: list[tuple[str, str]] = field(default_factory=list)  # (stage, one-line error)
    stage_groups: dict[str, set[str]] = field(default_factory=dict)  # the halves a stage feeds

    @property
    def empty(self) -> bool:
        return self.trajectory_stage is None and not self.failures

    def group_status(self, group: str) -> str | None:
        """Worst status of a group's metrics, ``failed`` when a stage of it failed, None if none."""
        if any(group in self.stage_groups.get(s, ()) for s, _ in self.failures):
            return "failed"
        found = [m.status for m in self.metrics if m.verdict.group == group]
        return max(found, key=RANK.__getitem__) if found else None

    @property
    def status(self) -> str | None:
        groups = [self.group_status(g) for g in ("kinematic", "physical")]
        found = [s for s in groups if s is not None]
        return max(found, key=RANK.__getitem__) if found else None


@dataclass
class Matrix:
    columns: list[Column]
    rows: list[str]
    cells: dict[tuple[str, str], Cell]  # (item, column anchor)
    verdict_stages: dict[str, list[tuple[Verdict, str]]]  # column anchor -> (verdict, stage)

    def cell(self, item: str, column: Column) -> Cell:
        return self.cells[(item, column.anchor)]


def trajectory_ancestors(
    stages: dict[str, StageInfo], name: str, kinds: tuple[str, ...]
) -> set[str]:
    """The trajectory stages a stage's ``input`` leads up to (itself, if it is one)."""
    seen: set[str] = set()
    found: set[str] = set()
    todo = [name]
    while todo:
        s = todo.pop()
        if s in seen or s not in stages:
            continue
        seen.add(s)
        if stages[s].uses in kinds:
            found.add(s)
            continue
        todo.extend(stages[s].input)
    return found


def robot_name(ctx: ReportContext, stage: StageInfo) -> str:
    """The robot of a trajectory stage: its ``robot`` param, else the one its trajectories name."""
    robot = str(stage.params.get("robot") or "")
    if robot:
        p = Path(robot)
        return p.parent.name if p.suffix in (".yaml", ".yml") else p.name
    for item in ctx.items(stage.name):
        path = ctx.item_dir(stage.name, item) / "trajectory.npz"
        if path.is_file():
            import numpy as np

            with np.load(path, allow_pickle=False) as data:
                name = str(data["robot"]) if "robot" in data else ""
            if name:
                return name
    return stage.name


def build_columns(ctx: ReportContext, config: ReportConfig) -> list[Column]:
    traj = [s for s in ctx.stages.values() if s.uses in config.trajectory_stages]
    by_robot: dict[str, list[StageInfo]] = {}
    for s in traj:
        by_robot.setdefault(robot_name(ctx, s), []).append(s)
    columns = []
    for robot, group in by_robot.items():
        items = [set(ctx.items(s.name)) | set(ctx.failed_items(s.name)) for s in group]
        disjoint = sum(len(i) for i in items) == len(set().union(*items))
        if disjoint:
            columns.append(Column(robot, robot, _anchor(robot), tuple(s.name for s in group)))
        else:  # two retargeters of one robot on the same clips: one column each
            columns += [
                Column(robot, f"{robot} · {s.name}", _anchor(f"{robot}-{s.name}"), (s.name,))
                for s in group
            ]
    return columns


def _anchor(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in text)


def _matches(stage: StageInfo, verdict: Verdict) -> bool:
    return stage.uses == verdict.stage and all(
        stage.params.get(k) == v for k, v in verdict.where.items()
    )


def build_matrix(ctx: ReportContext, config: ReportConfig) -> Matrix:
    columns = build_columns(ctx, config)
    kinds = config.trajectory_stages
    ancestors = {name: trajectory_ancestors(ctx.stages, name, kinds) for name in ctx.stages}
    verdict_stages: dict[str, list[tuple[Verdict, str]]] = {}
    for col in columns:
        pairs = []
        for v in config.verdicts:
            if v.stage == TRAJECTORY:
                pairs += [(v, s) for s in col.trajectory_stages]
            else:
                pairs += [
                    (v, s.name)
                    for s in ctx.stages.values()
                    if _matches(s, v) and ancestors[s.name] & set(col.trajectory_stages)
                ]
        verdict_stages[col.anchor] = pairs
    rows = sorted(
        {
            i
            for c in columns
            for s in c.trajectory_stages
            for i in ctx.items(s) + ctx.failed_items(s)
        }
    )
    metrics_cache: dict[Path, Any] = {}
    cells = {}
    for item in rows:
        for col in columns:
            cells[(item, col.anchor)] = _cell(
                ctx, item, col, verdict_stages[col.anchor], metrics_cache
            )
    return Matrix(columns, rows, cells, verdict_stages)


def _cell(
    ctx: ReportContext,
    item: str,
    col: Column,
    pairs: list[tuple[Verdict, str]],
    cache: dict[Path, Any],
) -> Cell:
    own = [
        s for s in col.trajectory_stages if (ctx.item_dir(s, item)).is_dir() or ctx.failure(s, item)
    ]
    cell = Cell(item, col, own[0] if own else None)
    if cell.trajectory_stage is None:
        return cell
    stages_of_cell = [cell.trajectory_stage] + [
        s for _, s in pairs if s not in col.trajectory_stages
    ]
    cell.stage_groups = {cell.trajectory_stage: {"kinematic", "physical"}}  # it feeds both
    for verdict, s in pairs:
        if s not in col.trajectory_stages:
            cell.stage_groups.setdefault(s, set()).add(verdict.group)
    for s in dict.fromkeys(stages_of_cell):
        status = ctx.status(s, item)
        # a skipped task stands for a failure upstream: shown once, at the trajectory stage
        if status and (
            status[0] == "failed" or (status[0] == "skipped" and s == cell.trajectory_stage)
        ):
            cell.failures.append((s, first_line(ctx.failure(s, item) or "") or status[0]))
    for verdict, s in pairs:
        if s in col.trajectory_stages and s != cell.trajectory_stage:
            continue
        path = ctx.item_dir(s, item) / "metrics.json"
        if path not in cache:
            cache[path] = ctx.read_json(path) if path.is_file() else None
        found, value = lookup(cache[path], verdict.key)
        if found:
            cell.metrics.append(Metric(verdict, s, value, verdict.status(value)))
    return cell


def lookup(data: Any, key: str) -> tuple[bool, Any]:
    """(found, value) of a dotted key in nested JSON."""
    for part in key.split("."):
        if not isinstance(data, dict) or part not in data:
            return False, None
        data = data[part]
    return True, data


def first_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return lines[0] if lines else ""
