"""The verdict matrix: columns from the pipeline's trajectory stages, cells from the metrics
of the stages downstream, coloured by the thresholds of stages/report/report.yaml."""

from __future__ import annotations

import json
from pathlib import Path

from runner.report import ReportContext, StageInfo
from stages.report.config import Verdict, report_config
from stages.report.matrix import build_matrix


def _stage(name: str, uses: str, inp: tuple[str, ...] = (), **params) -> StageInfo:
    return StageInfo(name, uses, "1", params, inp, {})


def _write(outputs: Path, stage: str, item: str, metrics: dict) -> None:
    folder = outputs / stage / item
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps(metrics))


def test_cells_columns_and_failures(tmp_path: Path) -> None:
    out = tmp_path / "outputs"
    stages = {
        "ingest": _stage("ingest", "ingest", ("clips",)),
        "rt_a": _stage("rt_a", "retarget", ("ingest",), robot="alpha"),
        "rt_b": _stage("rt_b", "retarget", ("ingest",), robot="robots/beta/robot.yaml"),
        "free_a": _stage("free_a", "validate", ("rt_a",), mode="free"),
        "help_a": _stage("help_a", "validate", ("rt_a",), mode="assisted"),
        "free_b": _stage("free_b", "validate", ("rt_b",), mode="free"),
    }
    good = {"keypoint_err_mean_m": 0.01, "penetration_max_m": 0.0, "max_joint_speed_ratio": 0.5}
    _write(out, "rt_a", "walk", {**good, "converged": True})
    _write(out, "rt_a", "jump", {**good, "keypoint_err_mean_m": 0.045})  # between the thresholds
    _write(out, "rt_b", "walk", {**good, "penetration_max_m": 0.05})  # beyond bad
    _write(out, "free_a", "walk", {"fell": False, "fall_time_s": None})
    _write(out, "help_a", "walk", {"assist_force_mean_weight_ratio": 0.5})
    _write(out, "free_a", "jump", {"fell": True, "fall_time_s": 1.2})
    tasks = [
        {
            "stage": "rt_b",
            "item": "jump",
            "status": "failed",
            "error": "StageError: no solution\nmore",
        },
        {
            "stage": "free_b",
            "item": "jump",
            "status": "skipped",
            "error": "upstream rt_b@jump failed",
        },
        {"stage": "free_b", "item": "walk", "status": "failed", "error": "MuJoCo: unstable"},
    ]
    ctx = ReportContext(out, out / "report", "p.yaml", stages, tasks)
    m = build_matrix(ctx, report_config())

    assert [c.label for c in m.columns] == ["alpha", "beta"]  # a robot path names its folder
    assert m.rows == ["jump", "walk"]
    alpha, beta = m.columns
    walk_a = m.cell("walk", alpha)
    assert walk_a.group_status("kinematic") == "good"
    assert walk_a.group_status("physical") == "bad"  # assist 0.5 x body weight > 0.3
    assert {x.stage for x in walk_a.metrics} == {"rt_a", "free_a", "help_a"}
    jump_a = m.cell("jump", alpha)
    assert jump_a.group_status("kinematic") == "warn"
    assert [x.verdict.key for x in jump_a.metrics if x.verdict.group == "kinematic"] == [
        "keypoint_err_mean_m",
        "penetration_max_m",
        "max_joint_speed_ratio",
    ]  # `converged` not written for this clip: left out, not counted as bad
    assert jump_a.status == "bad"  # it fell
    jump_b = m.cell("jump", beta)
    assert jump_b.status == "failed" and jump_b.failures == [("rt_b", "StageError: no solution")]
    assert (
        ctx.failure("free_b", "jump") == "upstream rt_b@jump failed: StageError: no solution\nmore"
    )
    walk_b = m.cell("walk", beta)
    assert walk_b.group_status("kinematic") == "bad"
    assert walk_b.group_status("physical") == "failed"
    assert walk_b.failures == [("free_b", "MuJoCo: unstable")]


def test_two_retargeters_of_one_robot_get_a_column_each(tmp_path: Path) -> None:
    out = tmp_path / "outputs"
    stages = {
        "nlp": _stage("nlp", "retarget", ("ingest",), robot="alpha"),
        "mink": _stage("mink", "retarget_mink", ("ingest",), robot="alpha"),
        "keys": _stage("keys", "keyframes", (), robot="alpha"),
    }
    _write(out, "nlp", "walk", {"keypoint_err_mean_m": 0.01})
    _write(out, "mink", "walk", {"keypoint_err_mean_m": 0.02})
    _write(out, "keys", "wave", {})
    m = build_matrix(ReportContext(out, out / "report", "p.yaml", stages, []), report_config())
    assert [c.label for c in m.columns] == ["alpha · nlp", "alpha · mink", "alpha · keys"]


def test_verdict_status_at_the_thresholds() -> None:
    v = Verdict(group="kinematic", label="x", stage="trajectory", key="x_m", good=0.03, bad=0.06)
    assert [v.status(x) for x in (0.0, 0.03, 0.031, 0.06, 0.0601)] == [
        "good", "good", "warn", "warn", "bad",
    ]  # fmt: skip
    assert v.status("text") == "info" and v.status(True) == "info"
    up = Verdict(group="physical", label="y", stage="s", key="y_s", good=10, bad=5, higher=True)
    assert [up.status(x) for x in (12, 10, 7, 5, 4)] == ["good", "good", "warn", "warn", "bad"]
    flag = Verdict(group="physical", label="f", stage="s", key="fell", bad=True)
    assert (flag.status(True), flag.status(False), flag.status(None)) == ("bad", "good", "info")
    info = Verdict(group="physical", label="t", stage="s", key="t_s")
    assert info.status(3.0) == "info"


def test_a_failed_physical_stage_leaves_the_kinematic_half(tmp_path: Path) -> None:
    out = tmp_path / "outputs"
    stages = {
        "rt": _stage("rt", "retarget", ("ingest",), robot="alpha"),
        "dyn": _stage("dyn", "dynamics", ("rt",)),
        "free": _stage("free", "validate", ("rt",), mode="free"),
    }
    _write(out, "rt", "walk", {"keypoint_err_mean_m": 0.01})
    _write(out, "free", "walk", {"fall_time_s": None})  # only a metric that is not judged
    tasks = [{"stage": "dyn", "item": "walk", "status": "failed", "error": "QP infeasible"}]
    m = build_matrix(ReportContext(out, out / "report", "p.yaml", stages, tasks), report_config())
    cell = m.cell("walk", m.columns[0])
    assert cell.group_status("kinematic") == "good"
    assert cell.group_status("physical") == "failed"
    _write(out, "dyn", "walk", {"residual_force_mean_bw": 0.01})
    m = build_matrix(ReportContext(out, out / "report", "p.yaml", stages, []), report_config())
    assert (
        m.cell("walk", m.columns[0]).group_status("physical") == "good"
    )  # good beats "not judged"


def test_a_big_batch_shows_its_worst_clips(tmp_path: Path, monkeypatch) -> None:
    from stages.report import build

    out = tmp_path / "outputs"
    stages = {"rt": _stage("rt", "retarget", ("ingest",), robot="alpha")}
    for i, err in enumerate([0.01, 0.1, 0.02, 0.05, 0.0]):
        _write(out, "rt", f"c{i}", {"keypoint_err_mean_m": err})
    m = build_matrix(ReportContext(out, out / "report", "p.yaml", stages, []), report_config())
    monkeypatch.setattr(build, "MAX_ROWS", 2)
    assert build.shown_rows(m) == ["c1", "c3"]  # bad (0.1 m) and borderline (0.05 m), in id order
