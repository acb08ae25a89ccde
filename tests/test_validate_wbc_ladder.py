"""The whole-body controller on the first rungs of ``benchmarks/wbc_ladder.py``: the
ladder's kinematic reference is smooth (no zig-zag at half the frame rate), and G1 shifts
its whole weight onto one foot and back, both feet planted, without falling."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from runner.stage import Inputs
from stages.robot import load_robot
from stages.trajectory import save_trajectory
from stages.validate.stage import ValidateStage

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def ladder():
    sys.path.insert(0, str(BENCH))  # wbc_ladder imports its sibling shipped_clips
    spec = importlib.util.spec_from_file_location("wbc_ladder", BENCH / "wbc_ladder.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def g1_weight_shift(ladder):
    robot = load_robot("unitree_g1")
    return robot, ladder.single_step_trajectory(robot, **ladder.RUNGS["weight shift"])


def test_ladder_reference_has_no_half_frame_rate_zigzag(g1_weight_shift):
    _, traj = g1_weight_shift
    # during the shift (0.3-1.3 s) the base moves sideways on a quintic: its frame-to-frame
    # acceleration keeps its sign for many frames; the IK that stopped before its last COM
    # shift made it alternate every frame (second differences +-1e-3 m on a 1e-4 m trend)
    y = traj.qpos[int(0.32 * traj.fps) : int(1.28 * traj.fps), 1]
    d2 = np.diff(y, 2)
    flips = np.mean(np.sign(d2[1:]) != np.sign(d2[:-1]))
    assert flips < 0.1, f"base y second differences flip sign at {flips:.0%} of frames"
    step = np.abs(np.diff(y))
    assert np.abs(np.diff(step)).max() < 0.2 * step.max()


def test_g1_weight_shift_survives_its_whole_duration(g1_weight_shift, tmp_path):
    _, traj = g1_weight_shift
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    out.mkdir()
    save_trajectory(traj, src)
    params = ValidateStage.Params(mode="free", controller="wbc", plots=False)
    ValidateStage().run(Inputs(item="t", paths={"t": src}), params, out)
    m = json.loads((out / "metrics.json").read_text())
    seconds = (traj.n_frames - 1) / traj.fps
    # measured (benchmarks/wbc_ladder.json): 3.6 of 3.6 s, keypoints 1.2 mm, COM 1.9 mm;
    # before the stance-foot feedback and the CoP margin it fell at 2.1-2.6 s
    assert m["survived_s"] == pytest.approx(seconds, abs=0.01)
    assert m["passed"]
    assert m["keypoint_err_root_rel_m"] < 0.005
    assert m["wbc_com_err_mean_m"] < 0.005
    assert m["wbc_qp_failed_steps"] == 0
