"""The main job: `runner run pipeline.yaml` on a fresh copy of the repository runs every stage
on the shipped data, leaves a report that loads offline in headless Chromium, and a second
run is a no-op. Slow (minutes): `python -m pytest -m slow tests/test_default_pipeline.py`."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from browser import CHROMIUM, broken_links, load_page, open_page, relative_under

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (.ci/run installs it)")
def test_default_pipeline_end_to_end(tmp_path: Path) -> None:
    repo = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(repo)], check=True)
    for name in ("stages", "runner", "plugins"):  # the working tree, as a user would have it
        shutil.rmtree(repo / name)
        shutil.copytree(ROOT / name, repo / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pipeline.yaml", repo / "pipeline.yaml")
    cmd = [sys.executable, "-m", "runner.cli", "run", "pipeline.yaml", "--summary-json", "s.json"]
    cold = subprocess.run(cmd, cwd=repo, capture_output=True, text=True, timeout=1800, check=False)
    assert cold.returncode == 0, cold.stderr[-3000:]
    summary = json.loads((repo / "s.json").read_text())
    assert summary["ok"] and {t["status"] for t in summary["tasks"]} == {"ran"}
    stages = {t["stage"] for t in summary["tasks"]}
    assert {
        "ingest",
        "segment",
        "score",
        "synthesize",
        "retarget",
        "retarget_g1",
        "validate",
        "validate_g1",
        "mcap_qinglong",
        "rosbag_g1",
    } <= stages
    # the contract paths of the stage issues
    assert (repo / "outputs/ingest/01_01/motion.npz").is_file()
    assert (repo / "outputs/segment/86_01/segments.csv").is_file()
    assert (repo / "outputs/synthesize/synth/sources.csv").is_file()
    assert (repo / "outputs/retarget/01_01/trajectory.npz").is_file()
    assert (repo / "outputs/validate/synth/video.mp4").is_file()

    page = repo / "outputs" / "report" / "index.html"
    load = load_page(page)
    assert load.videos and all(d > 0 for _, d in load.videos), load.videos
    assert load.images and all(w > 0 for _, w in load.images)
    assert all(relative_under(page, src, repo / "outputs") for src, _ in load.images + load.videos)
    assert not load.errors and not load.failed_requests, (load.errors, load.failed_requests)
    _check_matrix_and_player(repo / "outputs")

    # The second run is a no-op: every task of the cold run found in the cache, none ran
    # (its speed is measured by benchmarks/cache_bench.py, not by a timed test).
    warm = subprocess.run(cmd, cwd=repo, capture_output=True, text=True, timeout=300, check=False)
    assert warm.returncode == 0, warm.stderr[-3000:]
    tasks = json.loads((repo / "s.json").read_text())["tasks"]
    assert sorted(t["key"] for t in tasks) == sorted(t["key"] for t in summary["tasks"])
    assert [t for t in tasks if t["status"] != "cached"] == []
    assert f"0 ran, {len(tasks)} cached, 0 failed" in warm.stderr, warm.stderr[-1000:]


def _check_matrix_and_player(outputs: Path) -> None:
    """The verdict matrix has a cell per clip and robot, every clip page resolves, and the
    synthesised sequence plays in 3D with both robots' meshes."""
    index = outputs / "report" / "index.html"
    with open_page(index) as p:
        assert broken_links(p.page, index, outputs) == []
        heads = p.page.eval_on_selector_all("table.matrix th", "hs => hs.map(h => h.innerText)")
        assert [h for h in heads if h] == ["qinglong", "unitree_g1"]
        rows = p.page.eval_on_selector_all("table.matrix td.clip", "cs => cs.map(c => c.innerText)")
        assert {"01_01", "synth", "goose-step184_Skeleton0", "arm_wave_qinglong"} <= set(rows)
        assert p.page.query_selector(".nounit") is None
        assert not p.errors and not p.failed_requests, (p.errors, p.failed_requests)
    for page_path in sorted((outputs / "report" / "clips").glob("*.html")):
        text = page_path.read_text()
        assert "mf-view" in text and "nounit" not in text, page_path
    synth = outputs / "report" / "clips" / "synth.html"
    with open_page(synth, height=900) as p:
        assert broken_links(p.page, synth, outputs) == []
        p.page.wait_for_function(
            "() => Number(document.getElementById('mf-view').dataset.meshes) > 60"
        )
        p.page.click("#mf-play")
        p.page.wait_for_function(
            "() => Number(document.getElementById('mf-frame').dataset.frame) > 10"
        )
        assert not p.errors and not p.failed_requests, (p.errors, p.failed_requests)
