"""Params that name a robot, a file or a labels table are checked when the pipeline loads
(``Stage.check``), before any task runs, with ``file:line`` and "did you mean"."""

from __future__ import annotations

from pathlib import Path

import pytest

from runner.errors import SpecError
from runner.session import Session
from tests.runner.conftest import run_cli

REPO = Path(__file__).resolve().parents[1]
CLIPS = REPO / "datasets/cmu/bvh"
LABELS = REPO / "datasets/cmu/labels.csv"
WAVE = REPO / "datasets/keyframes/arm_wave_qinglong.yaml"
HEAD = f"datasets:\n  clips: {{path: {CLIPS}}}\nstages:\n  ingest: {{uses: ingest, input: clips}}\n"
G2 = "unknown robot 'unitree_g2', did you mean 'unitree_g1'?"


def load_error(tmp_path: Path, stages: str) -> str:
    (tmp_path / "pipeline.yaml").write_text(HEAD + stages)
    with pytest.raises(SpecError) as exc:
        Session(tmp_path / "pipeline.yaml").close()
    return str(exc.value)


ROBOT_STAGES = ("retarget", "retarget_mink", "retarget_ccd", "validate", "dynamics", "preview",
                "export_mcap", "export_rosbag")  # fmt: skip


@pytest.mark.parametrize("uses", ROBOT_STAGES)
def test_unknown_robot_of_every_robot_stage(tmp_path: Path, uses: str) -> None:
    source = "ingest" if uses.startswith("retarget") else "t"
    stages = "  t: {uses: keyframes, params: {file: " + str(WAVE) + "}}\n"
    stages += f"  s:\n    uses: {uses}\n    input: {source}\n    params:\n      robot: unitree_g2\n"
    msg = load_error(tmp_path, stages)
    assert msg.startswith(f"{tmp_path / 'pipeline.yaml'}:10: stages.s.params.robot: {G2}"), msg


def test_workspace_and_ingest_robots(tmp_path: Path) -> None:
    msg = load_error(tmp_path, "  w: {uses: workspace, params: {robot: quinglong}}\n")
    assert ":5: stages.w.params.robot: unknown robot 'quinglong', did you mean 'qinglong'?" in msg
    msg = load_error(tmp_path, "  j: {uses: ingest, input: clips, params: {robot: unitree_g2}}\n")
    assert f"stages.j.params.robot: {G2}" in msg


def test_robot_path_is_relative_to_the_pipeline_file(tmp_path: Path) -> None:
    msg = load_error(tmp_path, "  r: {uses: retarget, input: ingest, params: {robot: my/robot}}\n")
    assert f"robot 'my/robot': {tmp_path / 'my/robot'} is no such file" in msg
    # the same robot folder given by path loads
    (tmp_path / "my").mkdir()
    (tmp_path / "my/robot").symlink_to(REPO / "robots/unitree_g1")
    Session(tmp_path / "pipeline.yaml").close()


def test_keyframes_file_and_the_robot_it_names(tmp_path: Path) -> None:
    msg = load_error(
        tmp_path,
        f"  k: {{uses: keyframes, params: {{file: {WAVE.with_name('arm_wav_qinglong.yaml')}}}}}\n",
    )
    assert "stages.k.params.file:" in msg and f"did you mean '{WAVE}'?" in msg
    keys = tmp_path / "keys.yaml"
    keys.write_text(WAVE.read_text().replace("robot: qinglong", "robot: qinglog"))
    msg = load_error(tmp_path, "  k: {uses: keyframes, params: {file: keys.yaml}}\n")
    assert "stages.k.params.file: unknown robot 'qinglog', did you mean 'qinglong'?" in msg


@pytest.mark.parametrize(
    ("uses", "source"),
    [("score_segments", "g"), ("segment_sweep", "f"), ("segment", "f"), ("synthesize", "g")],
)
def test_labels_tables(tmp_path: Path, uses: str, source: str) -> None:
    stages = (
        "  f: {uses: features, input: ingest}\n  g: {uses: segment, input: f}\n"
        f"  x: {{uses: {uses}, input: {source}, params: {{labels: {LABELS.with_name('label.csv')}}}}}\n"
    )
    msg = load_error(tmp_path, stages)
    assert f"stages.x.params.labels: {LABELS.with_name('label.csv')}: no such file" in msg
    assert f"did you mean '{LABELS}'?" in msg


def test_ingest_asf_and_mapping_files(tmp_path: Path) -> None:
    msg = load_error(tmp_path, "  a: {uses: ingest, input: clips, params: {asf: skel/86.asf}}\n")
    assert "stages.a.params.asf: skel/86.asf: no such file" in msg
    assert f"the folder {tmp_path / 'skel'} does not exist" in msg
    (tmp_path / "map.yaml").write_text("type: tf\n")
    msg = load_error(tmp_path, "  a: {uses: ingest, input: clips, params: {mapping: mapp.yaml}}\n")
    assert "stages.a.params.mapping: mapp.yaml: no such file" in msg
    assert "did you mean 'map.yaml'?" in msg


def test_an_unknown_robot_stops_the_run_before_any_task(tmp_path: Path) -> None:
    """Formerly ingest ran and wrote outputs before retarget found the robot missing."""
    (tmp_path / "pipeline.yaml").write_text(
        HEAD.replace(str(CLIPS), str(CLIPS / "131_01.bvh"))
        + "  r: {uses: retarget, input: ingest, params: {robot: unitree_g2}}\n"
    )
    rc, summary, out = run_cli(tmp_path, "run", "pipeline.yaml")
    assert rc == 2 and summary is None, out
    assert f"pipeline.yaml:5: stages.r.params.robot: {G2}" in out
    assert not (tmp_path / "outputs").exists()
