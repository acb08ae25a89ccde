"""The report's configuration: the verdict table of docs/metrics.md is the one in
stages/report/report.yaml, and the unit table answers nested and suffixed keys."""

from __future__ import annotations

from pathlib import Path

from stages.report.config import report_config, unit_table
from stages.report.fmt import unit_of, value

DOC = Path(__file__).resolve().parents[2] / "docs" / "metrics.md"


def _doc_rows() -> list[list[str]]:
    text = DOC.read_text().split("# Verdicts", 1)[1]
    rows = [line for line in text.splitlines() if line.startswith("| ") and "`" in line]
    return [[c.strip() for c in line.strip("|").split("|")] for line in rows]


def test_docs_verdict_table_is_the_config() -> None:
    doc = _doc_rows()
    config = report_config().verdicts
    assert len(doc) == len(config)
    for row, v in zip(doc, config):
        good, bad = v.rule()
        unit = unit_of(v.key)
        if not isinstance(v.good, bool) and not isinstance(v.bad, bool) and unit:
            good, bad = (f"{good} {unit}", f"{bad} {unit}") if bad else (good, bad)
        where = "".join(f" ({k}: {val})" for k, val in v.where.items())
        stage = f"{v.stage}{where}"
        assert row[:5] == [v.label, f"`{v.key}`", stage, good, bad if bad else ""], row


def test_units_of_nested_and_suffixed_keys() -> None:
    units = unit_table()
    assert units.unit("keypoint_err_mean_m") == "m"
    assert units.unit("max_joint_speed_rad_s") == "rad/s"  # the longest suffix wins over _s
    assert units.unit("stance_foot_speed_mean_m_s") == "m/s"
    assert units.unit("tracking_rmse_per_joint_rad.J_knee_l_pitch") == "rad"  # the parent's
    assert units.unit("seconds.total") == "s"
    assert units.unit("limit_violations") == "count"
    assert units.unit("fell") == ""
    assert units.unit("mystery_number") is None
    assert value(0.01666, "keypoint_err_mean_m") == "0.0167 m"
    assert "nounit" in value(3.0, "mystery_number")
    assert value(True, "fell") == "yes" and value(None, "fall_time_s") == "–"


def test_no_key_is_given_twice() -> None:
    """YAML keeps the last of two equal keys silently: the tables must not rely on that."""
    import yaml

    from stages.report.config import REPORT_FILE, UNITS_FILE

    for path in (UNITS_FILE, REPORT_FILE):
        for node in yaml.compose(path.read_text()).value:
            if isinstance(node[1], yaml.MappingNode):
                keys = [k.value for k, _ in node[1].value]
                assert len(keys) == len(set(keys)), (
                    path.name,
                    sorted({k for k in keys if keys.count(k) > 1}),
                )
