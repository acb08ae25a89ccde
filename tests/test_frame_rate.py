"""A file's rounded frame time means a nominal rate: BVH ``Frame Time: 0.033333`` is 30 fps,
and rates within ``SAME_RATE_RTOL`` of the requested one are not resampled (docs/ingest.md)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bvh_samples import two_joint_bvh

from stages.ingest.bvh_motion import read_bvh
from stages.ingest.resample import resample
from stages.motion import load_motion
from stages.motion.rate import SAME_RATE_RTOL, nominal_rate, same_rate
from stages.retarget.mapping import resample_positions
from stages.trajectory import load_trajectory

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("frame_time", "fps"),
    [("0.033333", 30.0), ("0.0083333", 120.0), ("0.008333", 120.0), ("0.016667", 60.0),
     ("0.04", 25.0), ("0.033367", 30000 / 1001)],
)  # fmt: skip
def test_rounded_frame_times_mean_nominal_rates(frame_time: str, fps: float) -> None:
    assert nominal_rate(1.0 / float(frame_time)) == fps


def test_rates_off_the_nominal_ones_stay_as_they_are() -> None:
    assert nominal_rate(30.01) == 30.01  # 3e-4 off 30: a different rate
    assert nominal_rate(1 / 0.0123) == 1 / 0.0123
    assert same_rate(30 * (1 + 0.9 * SAME_RATE_RTOL), 30) and not same_rate(30.01, 30)


def test_18000_frames_at_frame_time_0_033333_stay_18000_at_30_fps(tmp_path: Path) -> None:
    rows = [f"0 {k % 7} 0   {k % 90} 0 0   0 {k % 45} 0" for k in range(18000)]
    path = tmp_path / "long.bvh"
    path.write_text(two_joint_bvh(rows, frame_time="0.033333"))
    motion = read_bvh(path)
    assert motion.fps == 30.0 and motion.n_frames == 18000
    assert motion.provenance["fps_file"] == pytest.approx(30.0003, abs=1e-4)
    assert resample(motion, 30.0) is motion
    # a rate given literally (as a stage that reads fps_file would) is the same rate too
    positions = motion.positions()
    kept = resample_positions(positions, motion.provenance["fps_file"], 30.0)
    np.testing.assert_array_equal(kept, positions)
    # a real change of rate still resamples: 30 -> 10 fps over 599.97 s
    assert resample(motion, 10.0).n_frames == 6000


def test_clip_at_frame_time_0_033333_retargeted_at_30_fps_keeps_every_frame(tmp_path: Path) -> None:
    """61 frames of a real CMU take written with ``Frame Time: 0.033333``: ingest reads
    30 fps and ``retarget`` at ``fps: 30`` writes 61 frames (taken literally, 30.0003 fps
    resampled to 30 fps lost the last one)."""
    raw = (REPO / "datasets/cmu/bvh/131_01.bvh").read_bytes()
    head, rest = raw.split(b"Frames:", 1)
    rows = rest.split(b"\n", 2)[2].splitlines()[:61]
    clip = tmp_path / "data" / "slow.bvh"
    clip.parent.mkdir()
    clip.write_bytes(head + b"Frames: 61\nFrame Time: 0.033333\n" + b"\n".join(rows) + b"\n")
    (tmp_path / "pipeline.yaml").write_text(
        "datasets:\n  clips: {path: data}\nstages:\n"
        "  ingest: {uses: ingest, input: clips}\n"
        "  retarget: {uses: retarget, input: ingest, params: {robot: unitree_g1, fps: 30}}\n"
    )
    cmd = [sys.executable, "-m", "runner.cli", "run", "pipeline.yaml"]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert load_motion(tmp_path / "outputs/ingest/slow/motion.npz").fps == 30.0
    traj = load_trajectory(tmp_path / "outputs/retarget/slow")
    assert traj.fps == 30.0 and traj.n_frames == 61
