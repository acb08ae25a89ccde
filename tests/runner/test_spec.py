"""Pipeline-file errors name file:line, the key path, what was expected, and close names."""

from __future__ import annotations

from pathlib import Path

import pytest

from runner.errors import CycleError, SpecError
from runner.graph import build_tasks
from runner.session import Session
from runner.spec import load_pipeline


def write(folder: Path, text: str) -> Path:
    path = folder / "pipeline.yaml"
    path.write_text(text)
    return path


def error_of(path: Path, overrides: list[str] = ()) -> str:
    with pytest.raises(SpecError) as exc:
        Session(path, overrides).close()
    return str(exc.value)


BASE = "datasets:\n  texts: {path: data}\nstages:\n"


def test_unknown_stage_type_suggests_close_name(tiny: Path) -> None:
    msg = error_of(write(tiny, BASE + "  c:\n    uses: cuont\n    input: texts\n"))
    assert (
        msg
        == f"{tiny / 'pipeline.yaml'}:5: stages.c.uses: unknown stage type 'cuont', did you mean 'count'?"
    )


def test_unknown_param_names_line_and_suggests(tiny: Path) -> None:
    msg = error_of(
        write(tiny, BASE + "  c:\n    uses: count\n    input: texts\n    params:\n      wrod: a\n")
    )
    assert msg.startswith(f"{tiny / 'pipeline.yaml'}:8: stages.c.params.wrod: unknown param 'wrod'")
    assert "did you mean 'word'?" in msg


def test_wrong_param_type_says_what_was_expected(tiny: Path) -> None:
    msg = error_of(
        write(tiny, BASE + "  c: {uses: count, input: texts, params: {sleep_s: soon}}\n")
    )
    assert ":4: stages.c.params.sleep_s: Input should be a valid number" in msg and "'soon'" in msg


def test_unknown_keys_are_errors_at_every_level(tiny: Path) -> None:
    assert ":1: stagse: unknown key 'stagse', did you mean 'stages'?" in error_of(
        write(tiny, "stagse: {}\n")
    )
    msg = error_of(write(tiny, BASE + "  c: {uses: count, inptu: texts}\n"))
    assert ":4: stages.c.inptu: unknown key 'inptu', did you mean 'input'?" in msg
    msg = error_of(write(tiny, "datasets:\n  texts: {path: data, exclud: []}\nstages: {}\n"))
    assert ":2: datasets.texts.exclud: unknown key" in msg


def test_unknown_input_suggests(tiny: Path) -> None:
    msg = error_of(write(tiny, BASE + "  c: {uses: count, input: txets}\n"))
    assert "stages.c.input: unknown dataset or stage 'txets', did you mean 'texts'?" in msg


def test_cycle_is_reported_with_members(tiny: Path) -> None:
    path = write(tiny, BASE + "  a: {uses: scale, input: b}\n  b: {uses: scale, input: a}\n")
    with pytest.raises(CycleError) as exc:
        Session(path).close()
    assert "cycle" in str(exc.value) and "a" in str(exc.value) and "b" in str(exc.value)


def test_invalid_yaml_names_line(tiny: Path) -> None:
    msg = error_of(write(tiny, BASE + "  c: {uses: count, input: texts\n  d: 1\n"))
    assert f"{tiny / 'pipeline.yaml'}:" in msg and "invalid YAML" in msg


def test_unclosed_brace_is_reported_where_it_opens(tiny: Path) -> None:
    """PyYAML finds an unclosed ``{`` at the end of the stream (line 5 of a 4-line file);
    the error names line 4, where the mapping opened."""
    msg = error_of(write(tiny, BASE + "  c: {uses: count, input: texts\n"))
    assert msg.startswith(f"{tiny / 'pipeline.yaml'}:4: invalid YAML: the flow mapping"), msg
    assert "(column 6) is not closed" in msg and "at line 5" in msg
    msg = error_of(write(tiny, "datasets:\n  texts: [data\nstages: {}\n"))
    assert ":2: invalid YAML: the flow sequence that starts here" in msg, msg
    msg = error_of(write(tiny, BASE + "  c:\n    uses: count\n   input: texts\n"))
    assert ":6: invalid YAML:" in msg, msg  # a misindented key: the problem line itself


@pytest.mark.parametrize("text", ["", "# only a comment\n", "datasets:\n  texts: {path: data}\n"])
def test_a_pipeline_without_stages_says_what_a_pipeline_file_needs(tiny: Path, text: str) -> None:
    from tests.runner.conftest import run_cli

    write(tiny, text)
    rc, summary, out = run_cli(tiny, "run", "pipeline.yaml")
    assert rc == 2 and summary is None
    lines = out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: pipeline.yaml"), out
    assert "a pipeline file needs `stages:`" in out and "`datasets:`" in out
    assert not (tiny / "outputs").exists()


def test_set_overrides_parse_yaml_and_name_the_flag(tiny: Path) -> None:
    path = tiny / "pipeline.yaml"
    session = Session(path, ["stages.count.params.word=c", "stages.count.params.sleep_s=0.5"])
    assert (
        session.bound["count"].params.word == "c" and session.bound["count"].params.sleep_s == 0.5
    )
    session.close()
    assert "--set stages.count.params.sleep_s: " in error_of(
        path, ["stages.count.params.sleep_s=[1]"]
    )
    assert "did you mean 'count'?" in error_of(path, ["stages.cuont.params.word=c"])


def test_dataset_path_override_and_items(tiny: Path) -> None:
    other = tiny / "more"
    other.mkdir()
    (other / "x.txt").write_text("a")
    (other / "README.md").write_text("provenance, not an item")
    pipe = load_pipeline(tiny / "pipeline.yaml", [f"datasets.texts.path={other}"])
    session = Session(tiny / "pipeline.yaml", [f"datasets.texts.path={other}"])
    assert sorted(t.id for t in session.tasks.values()) == ["count@x", "scale@x", "total@total"]
    session.close()
    assert pipe.datasets["texts"].path == str(other)


def test_glob_dataset_and_duplicate_item_ids(tiny: Path) -> None:
    (tiny / "data" / "t1.md5").write_text("same stem as t1.txt")
    msg = error_of(
        write(
            tiny,
            "datasets:\n  texts: {path: 'data/t*', exclude: []}\nstages:\n"
            "  c: {uses: count, input: texts}\n",
        )
    )
    assert "two inputs have the item id 't1'" in msg


def test_gather_and_side_inputs_shape_the_tasks(tiny: Path) -> None:
    session = Session(tiny / "pipeline.yaml")
    tasks = build_tasks(session.pipe, session.bound)
    total = tasks["total@total"]
    assert [s.task for s in total.primary] == ["scale@t1", "scale@t2", "scale@t3"]
    assert sorted(s.item for s in total.side["raw"]) == ["t1", "t2", "t3"]
    assert tasks["scale@t2"].deps == ["count@t2"]
    session.close()


def test_input_list_is_the_union_of_items(tiny: Path) -> None:
    other = tiny / "more"
    other.mkdir()
    (other / "x9.txt").write_text("a b")
    path = write(
        tiny,
        "datasets:\n  texts: {path: data}\n  more: {path: more}\nstages:\n"
        "  c: {uses: count, input: [texts, more]}\n  s: {uses: scale, input: c}\n",
    )
    session = Session(path)
    assert sorted(t.item for t in session.tasks.values() if t.stage == "s") == [
        "t1",
        "t2",
        "t3",
        "x9",
    ]
    session.close()
    (other / "t1.txt").write_text("clash")
    assert "item 't1' comes from two inputs" in error_of(path)
