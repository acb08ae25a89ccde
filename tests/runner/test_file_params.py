"""``Stage.file_params``: the default check and depends_on of params that name files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from runner.stage import Inputs, Params, Stage


class TableParams(Params):
    table: str | None = None
    inline: dict[str, int] | str = {}


class TableStage(Stage):
    name = "table_user"
    Params = TableParams
    file_params = ("table", "inline")

    def run(self, inputs: Inputs, params: Any, out_dir: Path) -> None:  # pragma: no cover
        raise AssertionError("never run")


def test_a_missing_file_is_a_problem_and_an_existing_one_a_dependency(tmp_path: Path) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "labels.csv").write_text("x\n")

    problems = TableStage.check(TableParams(table="data/lables.csv"), tmp_path)
    assert [p.param for p in problems] == ["table"]
    assert "data/lables.csv" in problems[0].message and "labels.csv" in problems[0].message

    params = TableParams(table="data/labels.csv")
    assert TableStage.check(params, tmp_path) == []
    assert TableStage.depends_on(params, tmp_path) == [tmp_path / "data" / "labels.csv"]


def test_unset_and_inline_values_are_skipped(tmp_path: Path) -> None:
    params = TableParams(table=None, inline={"a": 1})
    assert TableStage.check(params, tmp_path) == []
    assert TableStage.depends_on(params, tmp_path) == []
