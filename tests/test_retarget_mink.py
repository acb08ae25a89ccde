"""mink baseline: keypoint sites agree with Pinocchio; the stage writes the family's outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from runner.stage import Inputs
from stages.ingest.stage import IngestStage
from stages.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("rname", ["qinglong", "unitree_g1"])
def test_keypoint_sites_match_pinocchio(rname: str) -> None:
    import mujoco

    from stages.retarget.metrics import robot_keypoints
    from stages.retarget.mink_ik import keypoint_model

    robot = load_robot(rname)
    model = keypoint_model(robot)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    lim = robot.limits
    q = np.concatenate(
        [[0.1, -0.2, 1.0], [1.0, 0, 0, 0], rng.uniform(lim.lower_rad, lim.upper_rad)]
    )
    data.qpos[:] = robot.qpos_mj(q[:3], q[3:7], q[7:])
    mujoco.mj_kinematics(model, data)
    sites = np.array([data.site(f"kp_{k}").xpos for k in robot.keypoint_names])
    assert np.abs(sites - robot_keypoints(robot, q[None])[0]).max() < 2e-6  # G1 MJCF rounding
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, robot.joint_names[0])
    assert model.jnt_range[jid][0] == pytest.approx(lim.lower_rad[0])


def test_mink_stage_outputs_and_limits(tmp_path: Path) -> None:
    from stages.motion import load_motion, save_motion
    from stages.retarget.baselines import RetargetMinkStage
    from stages.trajectory import load_trajectory

    ing = tmp_path / "ing"
    ing.mkdir()
    path = ROOT / "datasets/cmu/bvh/131_03.bvh"
    IngestStage().run(
        Inputs(item="c", paths={"c": path}, root=ROOT), IngestStage.Params(drop_tpose=True), ing
    )
    m = load_motion(ing)
    save_motion(m.replace(root_pos=m.root_pos[:240], rotations=m.rotations[:240]), ing)
    out = tmp_path / "out"
    out.mkdir()
    RetargetMinkStage().run(
        Inputs(item="c", paths={"c": ing}, root=ROOT),
        RetargetMinkStage.Params(robot="unitree_g1"),
        out,
    )
    traj = load_trajectory(out)
    assert traj.robot == "unitree_g1" and traj.base_body == "pelvis" and traj.n_frames == 60
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["method"] == "mink" and metrics["limit_violations"] == 0
    assert {"limb_dir_err_deg", "foot_lift_ratio", "self_collision_frames_pct"} <= set(metrics)
    assert metrics["max_joint_speed_ratio"] <= 1.0 + 1e-6 and metrics["keypoint_err_mean_m"] < 0.05
