"""Batch at scale: shipped clips x both robots on a local Dask cluster give the same
trajectories, byte for byte, as a serial run (short excerpts keep the default run fast;
`benchmarks/batch_bench.py` does the whole clips and reports throughput)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = f"""
datasets:
  clips: {{path: "{ROOT}/datasets/cmu/bvh/131_0*.bvh"}}
  openloong: {{path: "{ROOT}/datasets/loong_retarget/goose-step/*.bvh"}}
stages:
  ingest: {{uses: ingest, input: [clips, openloong], params: {{drop_tpose: true, end_s: 1.0}}}}
  qinglong: {{uses: retarget, input: ingest, params: {{robot: qinglong}}}}
  g1: {{uses: retarget, input: ingest, params: {{robot: unitree_g1}}}}
"""


def run(folder: Path, *args: str) -> dict:
    folder.mkdir()
    (folder / "pipeline.yaml").write_text(PIPELINE)
    cmd = [
        sys.executable,
        "-m",
        "runner.cli",
        "run",
        "pipeline.yaml",
        "--summary-json",
        "s.json",
        *args,
    ]
    proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads((folder / "s.json").read_text())


def test_dask_batch_equals_serial(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    serial = run(tmp_path / "serial", "--executor", "serial")
    dask = run(tmp_path / "dask", "--executor", "dask", "--jobs", "2")
    assert {t["key"] for t in serial["tasks"]} == {t["key"] for t in dask["tasks"]}
    trajectories = sorted((tmp_path / "serial").glob("outputs/*/*/trajectory.npz"))
    assert len(trajectories) == 6  # 3 clips x 2 robots
    for a in trajectories:
        b = tmp_path / "dask" / a.relative_to(tmp_path / "serial")
        assert a.read_bytes() == b.read_bytes(), a
