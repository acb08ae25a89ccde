"""``validate`` gives the same result for the same input whatever ran before it in the
process: two identical ``wbc`` runs with other runs between them log bit-identical states.

Chaotic contact dynamics amplify a 1e-12 difference in one control step into a different
verdict, so anything carried from run to run (a cached model changed in place, a solver
warm-started from another run) or a solver whose rounding depends on where its buffers
sit in memory (proxsuite's AVX2 build: stages/robot/qp.py) shows up here."""

import numpy as np

from runner.stage import Inputs
from stages.robot import load_robot
from stages.trajectory import RobotTrajectory, save_trajectory
from stages.validate.placement import standing_trajectory
from stages.validate.stage import ValidateStage

LOGGED = ("base_pos_m", "base_quat_wxyz", "joints_rad", "torque_nm")


def _arm_wave(robot, seconds: float) -> RobotTrajectory:
    """Standing, one shoulder swinging: the whole-body controller balances a moving arm."""
    base = standing_trajectory(robot, seconds, fps=100.0)
    t = np.arange(base.n_frames) / base.fps
    qpos = base.qpos.copy()
    qpos[:, 7 + robot.joint_index("J_arm_l_01")] += 0.8 * np.sin(2 * np.pi * 1.0 * t)
    return RobotTrajectory(100.0, robot.joint_names, qpos, robot.name)


def _run(src, out, **params) -> dict[str, np.ndarray]:
    out.mkdir()
    ValidateStage().run(
        Inputs(item="t", paths={"t": src}), ValidateStage.Params(plots=False, **params), out
    )
    with np.load(out / "sim_log.npz") as z:
        return {k: z[k].copy() for k in LOGGED}


def test_same_run_twice_in_one_process_is_bit_identical(tmp_path):
    robot = load_robot("qinglong")
    src = tmp_path / "in"
    src.mkdir()
    save_trajectory(_arm_wave(robot, 0.6), src)
    wbc = {"controller": "wbc", "duration_s": 0.6}
    first = _run(src, tmp_path / "a", **wbc)
    _run(src, tmp_path / "pd", controller="pd", duration_s=0.1)
    runs = [_run(src, tmp_path / f"b{i}", **wbc) for i in range(2)]
    for again in runs:
        for key in LOGGED:
            assert np.array_equal(first[key], again[key]), key
