"""The cache from the outside: what re-runs after each kind of change, and how failures look."""

from __future__ import annotations

import json
import os
from pathlib import Path

from conftest import run_cli, statuses


def test_cold_then_warm_then_param_change(tiny: Path) -> None:
    rc, s, _ = run_cli(tiny, "run", "pipeline.yaml")
    assert rc == 0 and s["ok"] and set(statuses(s).values()) == {"ran"}
    rc, s, _ = run_cli(tiny, "run", "pipeline.yaml")
    assert rc == 0 and set(statuses(s).values()) == {"cached"}
    rc, s, _ = run_cli(tiny, "run", "pipeline.yaml", "--set", "stages.scale.params.factor=3")
    st = statuses(s)
    assert {k for k, v in st.items() if v == "ran"} == {
        "scale@t1",
        "scale@t2",
        "scale@t3",
        "total@total",
    }
    assert json.loads((tiny / "outputs/total/total/total.json").read_text())["total"] == {
        "words": 45,
        "hits": 18,
    }


def test_input_change_reruns_only_that_item_and_downstream(tiny: Path) -> None:
    run_cli(tiny, "run", "pipeline.yaml")
    (tiny / "data" / "t2.txt").write_text("a a a")
    _, s, _ = run_cli(tiny, "run", "pipeline.yaml")
    assert {k for k, v in statuses(s).items() if v == "ran"} == {
        "count@t2",
        "scale@t2",
        "total@total",
    }


def test_early_cutoff_when_output_bytes_are_identical(tiny: Path) -> None:
    run_cli(tiny, "run", "pipeline.yaml")
    # same word counts and same hits of "a": count re-runs (input changed) but writes the same bytes
    (tiny / "data" / "t1.txt").write_text("a b a c 9")
    _, s, _ = run_cli(tiny, "run", "pipeline.yaml")
    st = statuses(s)
    assert st["count@t1"] == "ran" and st["scale@t1"] == "cached"
    assert st["total@total"] == "ran"  # the gather also reads the raw files as a side input


def test_comment_edits_do_not_count_but_code_edits_do(tiny: Path) -> None:
    run_cli(tiny, "run", "pipeline.yaml")
    plugin = tiny / "plugins" / "tiny_stages.py"
    src = plugin.read_text()
    plugin.write_text(
        "# a comment\n" + src.replace('"""Multiply the counts', '"""Now: multiply the counts')
    )
    _, s, _ = run_cli(tiny, "run", "pipeline.yaml")
    assert set(statuses(s).values()) == {"cached"}
    plugin.write_text(src.replace("v * params.factor", "params.factor * v + 0"))
    _, s, _ = run_cli(tiny, "run", "pipeline.yaml")
    assert "ran" in set(statuses(s).values())
    rc, _, out = run_cli(tiny, "status", "pipeline.yaml", "--why", "count@t1")
    assert rc == 0 and "cached" in out


def test_status_why_names_the_changed_param(tiny: Path) -> None:
    run_cli(tiny, "run", "pipeline.yaml")
    rc, _, out = run_cli(
        tiny, "status", "pipeline.yaml", "--why", "count@t3", "--set", "stages.count.params.word=b"
    )
    assert rc == 0 and 'param word changed: "a" -> "b"' in out
    (tiny / "data" / "t3.txt").write_text("zzz")
    _, _, out = run_cli(tiny, "status", "pipeline.yaml", "--json")
    rows = {f"{r['stage']}@{r['item']}": r for r in json.loads(out[out.index("[") :])}
    assert rows["count@t3"]["status"] == "stale" and rows["count@t3"]["reasons"] == [
        "input t3 content changed"
    ]
    assert rows["scale@t3"]["status"] == "pending"


def test_failure_is_one_line_leaves_nothing_and_keep_going_continues(tiny: Path) -> None:
    run_cli(tiny, "run", "pipeline.yaml")
    assert (tiny / "outputs/count/t2").exists()
    (tiny / "data" / "t2.txt").write_text("FAIL here")
    rc, s, err = run_cli(tiny, "run", "pipeline.yaml", "--keep-going", "--jobs", "1")
    st = statuses(s)
    assert rc == 1 and not s["ok"]
    assert (
        st["count@t2"] == "failed"
        and st["scale@t2"] == "skipped"
        and st["total@total"] == "skipped"
    )
    assert st["count@t1"] == "cached"
    failed = [t for t in s["tasks"] if t["status"] == "failed"][0]
    assert failed["error"] == f"{tiny / 'data' / 't2.txt'}:1: the file says FAIL; remove that word"
    assert "Traceback" not in err
    assert not (tiny / "outputs/count/t2").exists()  # the stale view of the old result is gone
    assert not any((tiny / "outputs/.cache/tmp").iterdir())


def test_plugins_lists_origin(tiny: Path) -> None:
    rc, _, out = run_cli(tiny, "plugins", "pipeline.yaml", "--json")
    rows = {r["type"]: r for r in json.loads(out[out.index("[") :])}
    assert rows["total"]["gather"] is True and "plugin file" in rows["count"]["origin"]


def test_dag_mermaid_and_dot(tiny: Path) -> None:
    _, _, out = run_cli(tiny, "dag", "pipeline.yaml")
    assert "texts -->|raw| total" in out and "count --> scale" in out
    _, _, out = run_cli(tiny, "dag", "pipeline.yaml", "--format", "dot")
    assert '"scale" -> "total";' in out


def test_only_and_force(tiny: Path) -> None:
    rc, s, _ = run_cli(tiny, "run", "pipeline.yaml", "--only", "scale")
    assert rc == 0 and {t["stage"] for t in s["tasks"]} == {"count", "scale"}
    _, s, _ = run_cli(tiny, "run", "pipeline.yaml", "--force", "count")
    st = statuses(s)
    assert st["count@t1"] == "ran" and st["scale@t1"] == "cached"  # forced, same bytes: cutoff
    rc, _, out = run_cli(tiny, "run", "pipeline.yaml", "--only", "sacle")
    assert rc == 2 and "did you mean 'scale'?" in out


def test_dry_run_runs_nothing(tiny: Path) -> None:
    rc, _, out = run_cli(tiny, "run", "pipeline.yaml", "--dry-run")
    assert rc == 0 and "3 would run, 4 wait for upstream, 0 cached" in out
    assert not (tiny / "outputs" / "count").exists()


def test_clean_drops_unreferenced_entries(tiny: Path) -> None:
    run_cli(tiny, "run", "pipeline.yaml")
    run_cli(tiny, "run", "pipeline.yaml", "--set", "stages.scale.params.factor=5")
    objects = tiny / "outputs/.cache/objects"
    before = sum(1 for _ in objects.glob("*/*"))
    rc, _, out = run_cli(tiny, "clean", "pipeline.yaml")
    after = sum(1 for _ in objects.glob("*/*"))
    assert rc == 0 and before == 11 and after == 7 and "removed 4 entries" in out
    _, s, _ = run_cli(tiny, "run", "pipeline.yaml")
    assert set(statuses(s).values()) == {"cached"}
    run_cli(
        tiny, "clean", "pipeline.yaml", "--set", "stages.scale.params.factor=7"
    )  # keeps other keys only
    views = list((tiny / "outputs").glob("*/*"))
    assert all(v.exists() for v in views if v.is_symlink())  # no dangling outputs/<stage>/<item>


def test_outputs_view_is_under_the_pipeline_folder(tiny: Path) -> None:
    run_cli(tiny, "run", "pipeline.yaml")
    view = tiny / "outputs" / "count" / "t1"
    assert view.is_symlink() and not os.path.isabs(os.readlink(view))
    assert json.loads((view / "count.json").read_text()) == {"words": 5, "hits": 2}


def test_clean_prunes_a_stage_own_cache_folder(tiny: Path) -> None:
    """``Stage.own_cache_dir`` / ``own_cache_files``: ``runner clean`` removes the files of a
    stage's own cache that no configuration of the cleaned pipeline uses, keeps the rest."""
    own = tiny / "own_cache"
    own.mkdir()
    for name in ("model_a.bin", "model_b.bin", "model_stale.bin"):
        (own / name).write_text(name)
    (tiny / "plugins" / "own_cache_stage.py").write_text(
        "from pathlib import Path\n"
        "from runner.stage import Params, Stage\n\n\n"
        "class OwnParams(Params):\n    model: str = 'a'\n\n\n"
        "class OwnCacheStage(Stage):\n    name = 'own_cache'\n    Params = OwnParams\n\n"
        "    @classmethod\n    def own_cache_dir(cls):\n"
        "        return Path(__file__).resolve().parents[1] / 'own_cache'\n\n"
        "    @classmethod\n    def own_cache_files(cls, params, root):\n"
        "        return {f'model_{params.model}.bin'}\n\n"
        "    def run(self, inputs, params, out_dir):\n"
        "        (out_dir / 'x.txt').write_text(params.model)\n"
    )
    pipe = tiny / "pipeline.yaml"
    pipe.write_text(pipe.read_text() + "  own_a: {uses: own_cache, input: texts}\n"
                    "  own_b: {uses: own_cache, input: texts, params: {model: b}}\n")  # fmt: skip
    rc, _, out = run_cli(tiny, "clean", "-n", "pipeline.yaml")
    assert rc == 0 and "would remove 1 files" in out and len(list(own.iterdir())) == 3
    rc, _, out = run_cli(tiny, "clean", "pipeline.yaml")
    assert rc == 0 and "removed 1 files" in out, out
    assert sorted(p.name for p in own.iterdir()) == ["model_a.bin", "model_b.bin"]
