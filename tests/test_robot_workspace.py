"""Workspace sampling: points match Pinocchio FK; the stage writes the contract files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from runner.stage import Inputs
from stages.robot import load_robot
from stages.robot.kinematics import kinematics, moving_joints
from stages.robot.stage import WorkspaceStage
from stages.robot.workspace import joint_grid, limb_points


def test_joint_grid_covers_limits_with_at_most_the_step():
    g = joint_grid(-0.17453, 0.43633, np.deg2rad(15))
    assert g[0] == -0.17453 and g[-1] == 0.43633
    assert np.diff(g).max() <= np.deg2rad(15) + 1e-12


@pytest.mark.parametrize("name", ["qinglong", "unitree_g1"])
def test_limb_points_match_pinocchio(name):
    robot = load_robot(name)
    kin = kinematics(robot)
    rng = np.random.default_rng(6)
    lim = robot.limits
    for base, end in (("left_shoulder", "left_hand"), ("right_hip", "right_foot")):
        joints = moving_joints(robot, base, end)
        grids = {
            j: rng.uniform(
                lim.lower_rad[robot.joint_index(j)], lim.upper_rad[robot.joint_index(j)], size=2
            )
            for j in joints
        }
        pts = limb_points(robot, base, end, grids)
        assert len(pts) == 2 ** len(joints)
        # the last sample of the product = the last value of every joint
        q = robot.rest_pose.copy()
        for j, v in grids.items():
            q[robot.joint_index(j)] = v[-1]
        pose = kin.keypoints(kin.q(q))
        ib, ie = robot.keypoint_names.index(base), robot.keypoint_names.index(end)
        ref = pose.rotations[ib].T @ (pose.positions_m[ie] - pose.positions_m[ib])
        assert np.abs(pts[-1] - ref).max() < 1e-12


def test_moving_joints_skip_the_wrist():
    robot = load_robot("qinglong")
    assert moving_joints(robot, "left_shoulder", "left_hand") == (
        "J_arm_l_01",
        "J_arm_l_02",
        "J_arm_l_03",
        "J_arm_l_04",
    )


def test_workspace_stage_outputs(tmp_path):
    params = WorkspaceStage.Params(robot="qinglong", step_deg=30)
    assert WorkspaceStage.item_id(params) == "qinglong"
    WorkspaceStage().run(Inputs(item="qinglong", paths={}), params, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == {"left_arm", "right_arm", "left_leg", "right_leg"}
    for limb, s in summary.items():
        assert isinstance(s["points"], int) and s["points"] > 0
        assert len(s["extent_m"]) == 3 and s["volume_m3"] > 0 and s["seconds"] >= 0
        assert (tmp_path / f"{limb}.png").stat().st_size > 10_000
        with np.load(tmp_path / f"{limb}.npz") as z:
            assert z["points_m"].shape[1] == 3
    # 4 arm joints at 30 deg: ranges 5.934, 3.665 (7.0002 steps -> 8), 5.934, 2.967 rad
    arm = summary["left_arm"]
    assert arm["points"] == 13 * 9 * 13 * 7
    # the arm (0.3 + 0.3 m) reaches ~0.6 m each way from the shoulder
    assert 1.1 < arm["extent_m"][0] < 1.3
    # mirror symmetry of the two arms (the legs differ only by the hip-roll override)
    assert summary["right_arm"]["extent_m"] == pytest.approx(arm["extent_m"], abs=1e-9)


def test_workspace_through_the_engine(tmp_path):
    """`runner run` with a no-input workspace stage: item id = robot name, contract files."""
    import subprocess
    import sys

    (tmp_path / "pipeline.yaml").write_text(
        "stages:\n  ws: {uses: workspace, params: {robot: unitree_g1, step_deg: 60}}\n"
    )
    proc = subprocess.run(
        [sys.executable, "-m", "runner.cli", "run", "pipeline.yaml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((tmp_path / "outputs/ws/unitree_g1/summary.json").read_text())
    assert summary["left_leg"]["points"] > 0
    assert (tmp_path / "outputs/ws/unitree_g1/right_arm.png").is_file()
