"""`runner robot frames` against MuJoCo's own joint anchors and axes, and the rest-pose line of
`runner robot check` on a broken rest pose."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["qinglong", "unitree_g1"])
def test_joint_frames_match_mujoco(name: str) -> None:
    """Origins and axes in the base frame (from the URDF) = MuJoCo xanchor / xaxis (from the MJCF)."""
    import mujoco

    from stages.robot import load_robot
    from stages.robot.frames import robot_frames

    robot = load_robot(name)
    out = robot_frames(robot)
    m = robot.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.qpos_mj(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(robot.n_joints))
    mujoco.mj_kinematics(m, d)
    assert [j["joint"] for j in out["joints"]] == list(robot.joint_names)
    for j in out["joints"]:
        jid = m.joint(j["joint"]).id
        assert np.allclose(j["origin_base_m"], d.xanchor[jid], atol=2e-6), j["joint"]
        assert np.allclose(j["axis_base"], d.xaxis[jid], atol=2e-6), j["joint"]
        assert m.body(m.jnt_bodyid[jid]).name == j["child"]


def test_foot_box_bounds_are_the_sole_points() -> None:
    """Qinglong's sole points were read off its foot collision boxes: the bounds give them."""
    from stages.robot import load_robot
    from stages.robot.frames import collision_bounds

    robot = load_robot("qinglong")
    bounds = {b["body"]: b for b in collision_bounds(robot.mj_model, robot.config.base_body)}
    for foot in robot.config.feet.values():
        sole = np.array(foot.sole_points_m)
        b = bounds[foot.body]
        assert b["geoms"] == ["box"]
        assert np.allclose(sole.min(axis=0), b["min_body_m"], atol=1e-4)
        assert np.allclose(sole.max(axis=0)[:2], b["max_body_m"][:2], atol=1e-4)


def test_frames_cli_json() -> None:
    run = subprocess.run([sys.executable, "-m", "stages.robot.cli", "frames", "unitree_g1", "--json"],
                         capture_output=True, text=True, cwd=ROOT, check=True)  # fmt: skip
    out = json.loads(run.stdout)
    hip = next(j for j in out["joints"] if j["joint"] == "left_hip_pitch_joint")
    assert hip["parent"] == "pelvis" and hip["origin_parent_m"] == [0.0, 0.064452, -0.1027]
    assert {b["body"] for b in out["collision_bounds"]} >= {"pelvis", "torso_link"}


def test_frames_cli_stops_quietly_when_the_reader_leaves() -> None:
    """`runner robot frames g1 | head`: a closed pipe ends the command with 141, no traceback."""
    run = subprocess.Popen([sys.executable, "-m", "runner.cli", "robot", "frames", "unitree_g1"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)  # fmt: skip
    run.stdout.close()  # no reader: the first write fails with EPIPE
    err = run.stderr.read().decode()
    assert run.wait() == 141 and "Traceback" not in err, err


def test_check_reports_a_bad_rest_pose(tmp_path: Path) -> None:
    """A rest pose outside the limits and inside the body fails `robot check` with a rest line."""
    src = ROOT / "robots" / "qinglong"
    cfg = yaml.safe_load((src / "robot.yaml").read_text())
    cfg["urdf"], cfg["mjcf"] = str(src / cfg["urdf"]), str(src / cfg["mjcf"])
    cfg["rest_pose_rad"] = {"J_arm_l_02": -1.5708, "J_knee_l_pitch": 3.5}
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(cfg))
    run = subprocess.run([sys.executable, "-m", "stages.robot.cli", "check",
                          str(tmp_path / "robot.yaml")],
                         capture_output=True, text=True, cwd=ROOT)  # fmt: skip
    assert run.returncode == 1, run.stderr
    line = next(x for x in run.stdout.splitlines() if x.startswith("rest pose:"))
    assert "OUTSIDE the limits: J_knee_l_pitch 3.5000" in line
    assert "SELF-CONTACT" in line and "Link_hip_l" in line
    assert "REST POSE FAILED" in run.stdout


def test_package_uris_are_reported_unresolvable(tmp_path: Path) -> None:
    """An upstream URDF with package:// mesh URIs: kinematics fine, meshes not findable."""
    from stages.robot import load_robot
    from stages.robot.check import urdf_mesh_report

    src = ROOT / "robots" / "qinglong"
    cfg = yaml.safe_load((src / "robot.yaml").read_text())
    text = (
        (src / cfg["urdf"])
        .read_text()
        .replace('filename="meshes/', 'filename="package://loong/meshes/')
    )
    (tmp_path / "q.urdf").write_text(text)
    (tmp_path / "meshes").symlink_to(src / "meshes")
    cfg["urdf"], cfg["mjcf"] = "q.urdf", str(src / cfg["mjcf"])
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(cfg))
    report = urdf_mesh_report(load_robot(tmp_path / "robot.yaml"))
    assert report["referenced"] == 31 and len(report["unresolvable"]) == 31
    assert urdf_mesh_report(load_robot("qinglong"))["unresolvable"] == []


def test_frames_from_model_files_alone() -> None:
    """Before a robot.yaml exists: the URDF (and MJCF) give the same joints and bounds."""
    from stages.robot import load_robot
    from stages.robot.frames import model_frames, robot_frames

    robot = load_robot("unitree_g1")
    full = robot_frames(robot)
    bare = model_frames(robot.config.urdf_path, robot.config.mjcf_path)
    by_name = {j["joint"]: j for j in bare["joints"]}
    assert set(by_name) == set(robot.joint_names) and bare["base_body"] == "pelvis"
    for j in full["joints"]:
        assert by_name[j["joint"]] == j
    assert bare["collision_bounds"] == full["collision_bounds"]
