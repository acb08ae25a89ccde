"""A robot added as a folder and a YAML file only (docs/robots.md, "Adding a third robot"):
it passes `runner robot check` and retargets a real clip, with no code change.

The model files are Unitree G1's, copied under a new name into a folder outside robots/,
with a robot.yaml written from the documented keys (not copied from the shipped one)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
G1 = ROOT / "robots" / "unitree_g1"


def third_robot(folder: Path) -> Path:
    folder.mkdir(parents=True)
    for name in ("g1_29dof_rev_1_0.urdf", "g1_29dof_rev_1_0.xml", "LICENSE"):
        shutil.copy(G1 / name, folder / name)
    (folder / "meshes").symlink_to(G1 / "meshes")
    side = {"left": 1, "right": -1}
    keypoints = {
        "pelvis": {"body": "pelvis", "offset_m": [0.0, 0.0, -0.1027]},
        "chest": {"body": "torso_link", "offset_m": [0.0039563, 0.0, 0.24778]},
        "head": {"body": "head_link", "offset_m": [0.004, 0.0, 0.428]},
    }
    for s, sign in side.items():
        keypoints[f"{s}_shoulder"] = {
            "body": "torso_link",
            "offset_m": [0.0039563, sign * 0.10022, 0.24778],
        }
        keypoints[f"{s}_elbow"] = {"body": f"{s}_elbow_link"}
        keypoints[f"{s}_hand"] = {"body": f"{s}_wrist_yaw_link"}
        keypoints[f"{s}_hip"] = {"body": "pelvis", "offset_m": [0.0, sign * 0.064452, -0.1027]}
        keypoints[f"{s}_knee"] = {"body": f"{s}_knee_link"}
        keypoints[f"{s}_foot"] = {"body": f"{s}_ankle_roll_link"}
    chains = {"trunk": {"points": ["pelvis", "chest", "head"]}}
    for s in side:
        chains[f"{s}_upper_arm"] = {"points": [f"{s}_shoulder", f"{s}_elbow"]}
        chains[f"{s}_forearm"] = {"points": [f"{s}_elbow", f"{s}_hand"]}
        chains[f"{s}_thigh"] = {"points": [f"{s}_hip", f"{s}_knee"]}
        chains[f"{s}_shank"] = {"points": [f"{s}_knee", f"{s}_foot"]}
    sole = [
        [0.12, 0.03, -0.035],
        [0.12, -0.03, -0.035],
        [-0.05, 0.025, -0.035],
        [-0.05, -0.025, -0.035],
    ]
    config = {
        "name": "my_humanoid",
        "urdf": "g1_29dof_rev_1_0.urdf",
        "mjcf": "g1_29dof_rev_1_0.xml",
        "base_body": "pelvis",
        "keypoints": keypoints,
        "chains": chains,
        "limits": {
            "left_elbow_joint": {
                "velocity_rad_s": 10.0,
                "reason": "documented override, for the test",
            }
        },
        # shoulders rolled out 0.15 rad: with the arms straight down the wrists touch the hips,
        # which `robot check` reports as a failed rest pose
        "rest_pose_rad": {
            "left_elbow_joint": 1.2,
            "right_elbow_joint": 1.2,
            "left_shoulder_roll_joint": 0.15,
            "right_shoulder_roll_joint": -0.15,
        },
        "pd_gains": [{"match": ".*", "kp": 60, "kd": 2}],
        "feet": {s: {"body": f"{s}_ankle_roll_link", "sole_points_m": sole} for s in side},
        "workspace": {
            f"{s}_{limb}": {"base": f"{s}_{a}", "end": f"{s}_{b}"}
            for s in side
            for limb, a, b in (("arm", "shoulder", "hand"), ("leg", "hip", "foot"))
        },
    }
    path = folder / "robot.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def test_third_robot_checks_and_retargets(tmp_path: Path) -> None:
    config = third_robot(tmp_path / "my_humanoid")
    check = subprocess.run(
        [sys.executable, "-m", "runner.cli", "robot", "check", str(config), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert check.returncode == 0, check.stderr
    result = json.loads(check.stdout)
    assert result["robot"] == "my_humanoid" and result["n_joints"] == 29 and result["ok"]
    (tmp_path / "pipeline.yaml").write_text(
        f"datasets:\n  clips: {{path: '{ROOT}/datasets/cmu/bvh/131_03.bvh'}}\n"
        "stages:\n"
        "  ingest: {uses: ingest, input: clips, params: {drop_tpose: true, end_s: 1.0}}\n"
        f"  retarget: {{uses: retarget, input: ingest, params: {{robot: {config}}}}}\n"
    )
    run = subprocess.run(
        [sys.executable, "-m", "runner.cli", "run", "pipeline.yaml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    metrics = json.loads((tmp_path / "outputs/retarget/131_03/metrics.json").read_text())
    assert metrics["limit_violations"] == 0 and metrics["max_joint_speed_ratio"] <= 1.0 + 1e-6
