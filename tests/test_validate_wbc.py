"""``validate`` with ``controller: wbc`` (task-space inverse dynamics on proxsuite) and the
honest verdict ``passed`` (no fall and root-relative keypoints within the threshold)."""

import json

import numpy as np
import pytest
from pydantic import ValidationError

from runner.stage import Inputs
from stages.robot import load_robot
from stages.trajectory import save_trajectory
from stages.validate.placement import standing_trajectory
from stages.validate.stage import ValidateStage


def run(traj, tmp_path, **params):
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir(exist_ok=True)
    out.mkdir(exist_ok=True)
    save_trajectory(traj, src)
    params.setdefault("plots", False)
    ValidateStage().run(Inputs(item="t", paths={"t": src}), ValidateStage.Params(**params), out)
    return json.loads((out / "metrics.json").read_text())


def keys_without_unit(metrics: dict, prefix: str = "") -> list[str]:
    """Numeric metric keys the report's unit table does not know (shown with "?")."""
    from stages.report.fmt import unit_of

    out = []
    for key, v in metrics.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(v, dict):
            out += keys_without_unit(v, name)
        elif isinstance(v, int | float) and not isinstance(v, bool) and unit_of(name) is None:
            out.append(name)
    return out


@pytest.mark.parametrize("name", ["unitree_g1", "qinglong"])
def test_wbc_stands_still_and_passes(name, tmp_path):
    robot = load_robot(name)
    m = run(standing_trajectory(robot, 1.0), tmp_path, controller="wbc")
    assert m["controller"] == "wbc" and m["gains"] == "none (wbc torques)"
    assert m["fell"] is False and m["passed"] is True
    assert m["survived_s"] == pytest.approx(m["reference_s"])
    assert m["wbc_qp_failed_steps"] == 0
    assert m["wbc_com_err_max_m"] < 0.01  # measured: 1-2 mm
    assert m["wbc_base_orientation_err_max_rad"] < 0.02
    assert m["keypoint_err_root_rel_m"] < 0.005
    assert m["torque_ratio_max"] < 1.0
    assert keys_without_unit(m) == []


def test_wbc_holds_a_shifted_weight(tmp_path):
    """G1 bending its knees and hips by 0.2 rad over 1 s (the COM moves): the controller
    follows the pose within the pass threshold and stays up."""
    g1 = load_robot("unitree_g1")
    traj = standing_trajectory(g1, 1.5, fps=50)
    t = np.arange(traj.n_frames) / traj.fps
    bend = 0.2 * np.clip(t, 0.0, 1.0)[:, None]
    qpos = traj.qpos.copy()
    for side in ("left", "right"):
        qpos[:, 7 + g1.joint_index(f"{side}_hip_pitch_joint")] -= bend[:, 0]
        qpos[:, 7 + g1.joint_index(f"{side}_knee_joint")] += 2 * bend[:, 0]
        qpos[:, 7 + g1.joint_index(f"{side}_ankle_pitch_joint")] -= bend[:, 0]
    # keep the soles on the floor: lower the base by what the bend costs in height
    from stages.validate.placement import floor_base_height_m

    qpos[:, 2] = [floor_base_height_m(g1, q[7:]) for q in qpos]
    from stages.trajectory import RobotTrajectory

    squat = RobotTrajectory(fps=traj.fps, joint_names=traj.joint_names, qpos=qpos, robot=g1.name)
    m = run(squat, tmp_path, controller="wbc")
    assert m["fell"] is False and m["passed"] is True
    assert m["keypoint_err_root_rel_m"] < 0.02


def test_a_fall_does_not_pass_and_survived_is_the_fall_time(tmp_path):
    g1 = load_robot("unitree_g1")
    m = run(standing_trajectory(g1, 1.0, lift_m=1.0), tmp_path, controller="pd")
    assert m["controller"] == "pd" and m["fell"] is True and m["passed"] is False
    assert m["survived_s"] == pytest.approx(m["fall_time_s"])


def test_wbc_needs_a_floating_base():
    with pytest.raises(ValidationError, match="controller: wbc balances a floating base"):
        ValidateStage.Params(controller="wbc", mode="fixed")
