"""Fidelity metric (stages.retarget.fidelity) on analytic cases, and self-collision of
trajectories in MuJoCo (stages.robot.collision) against known poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from stages.retarget.fidelity import LIMB_SEGMENTS, fidelity
from stages.robot.config import KEYPOINTS

NAMES = KEYPOINTS


def walker(T: int = 120, seed: int = 0) -> np.ndarray:
    """(T, 15, 3) a synthetic walking body: swinging limbs, lifting feet, turning heading."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / 30.0
    phase = 2 * np.pi * 1.0 * t
    yaw = 0.8 * t + 0.1 * rng.normal()  # turns while walking
    pts = {}
    pelvis = np.stack([0.5 * t, 0.1 * np.sin(phase / 2), 0.95 + 0.02 * np.sin(2 * phase)], -1)
    fwd = np.stack([np.cos(yaw), np.sin(yaw), 0 * yaw], -1)
    left = np.stack([-np.sin(yaw), np.cos(yaw), 0 * yaw], -1)
    up = np.array([0.0, 0.0, 1.0])
    pts["pelvis"] = pelvis
    pts["chest"] = pelvis + 0.45 * up + 0.05 * fwd
    pts["head"] = pts["chest"] + 0.25 * up
    for s, sign, ph in (("left", 1, 0.0), ("right", -1, np.pi)):
        swing = np.sin(phase + ph)[:, None]
        pts[f"{s}_hip"] = pelvis + sign * 0.1 * left
        pts[f"{s}_shoulder"] = pts["chest"] + sign * 0.18 * left
        elbow_dir = -up + 0.5 * swing * fwd + sign * 0.3 * left
        pts[f"{s}_elbow"] = pts[f"{s}_shoulder"] + 0.28 * elbow_dir / np.linalg.norm(
            elbow_dir, axis=-1, keepdims=True)  # fmt: skip
        pts[f"{s}_hand"] = pts[f"{s}_elbow"] + 0.25 * (-up + 0.8 * fwd)
        lift = 0.12 * np.maximum(0.0, np.sin(phase + ph))[:, None]
        pts[f"{s}_foot"] = pts[f"{s}_hip"] * [1, 1, 0] + 0.3 * swing * fwd + (0.08 + lift) * up
        pts[f"{s}_knee"] = 0.5 * (pts[f"{s}_hip"] + pts[f"{s}_foot"]) + 0.05 * fwd
    return np.stack([pts[k] for k in NAMES], axis=1)


def rot_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix."""
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_identical_motions_score_zero() -> None:
    human = walker()
    m = fidelity(NAMES, human, human).metrics
    assert max(m["limb_dir_err_deg"].values()) < 1e-6
    assert m["foot_lift_ratio"] == pytest.approx(1.0, abs=1e-12)
    assert m["foot_height_corr"] == pytest.approx(1.0, abs=1e-12)
    assert set(m["limb_dir_err_deg"]) == set(LIMB_SEGMENTS) | {"overall"}


def test_scaled_turned_moved_motion_scores_zero_and_lift_one() -> None:
    """A robot 0.7x the human, facing elsewhere and standing elsewhere: same directions."""
    human = walker()
    R = rot_about(np.array([0.0, 0.0, 1.0]), 1.3)
    robot = 0.7 * human @ R.T + np.array([2.0, -1.0, 0.0])
    m = fidelity(NAMES, robot, human).metrics
    assert max(m["limb_dir_err_deg"].values()) < 1e-6
    assert m["foot_lift_ratio"] == pytest.approx(1.0, abs=1e-9)


def test_known_rotation_of_one_limb_gives_that_angle() -> None:
    """The robot's left forearm turned by 25 deg about an axis normal to it: 25 deg there only."""
    human = walker()
    robot = human.copy()
    e, h = NAMES.index("left_elbow"), NAMES.index("left_hand")
    for t in range(len(robot)):
        v = human[t, h] - human[t, e]
        axis = np.cross(v, [0.3, 1.0, 0.2])
        robot[t, h] = human[t, e] + rot_about(axis, np.radians(25.0)) @ v
    m = fidelity(NAMES, robot, human).metrics
    assert m["limb_dir_err_deg"]["left_forearm"] == pytest.approx(25.0, abs=1e-9)
    others = [v for k, v in m["limb_dir_err_deg"].items() if k not in ("left_forearm", "overall")]
    assert max(others) < 1e-6
    assert m["limb_dir_err_deg"]["overall"] == pytest.approx(25.0 / len(LIMB_SEGMENTS), abs=1e-9)


def test_arm_held_closer_to_the_body_shows_as_abduction_offset() -> None:
    """Both upper arms rotated 12 deg toward the body (about the pelvis x axis)."""
    human = walker()
    robot = human.copy()
    for t in range(len(robot)):
        lh, rh = human[t, NAMES.index("left_hip")], human[t, NAMES.index("right_hip")]
        y = (lh - rh) * [1, 1, 0]
        x = np.cross(y, [0, 0, 1.0])
        for s, sign in (("left", 1), ("right", -1)):
            sh, el = NAMES.index(f"{s}_shoulder"), NAMES.index(f"{s}_elbow")
            v = human[t, el] - human[t, sh]
            robot[t, el] = human[t, sh] + rot_about(x, -sign * np.radians(12.0)) @ v  # adduct
            robot[t, NAMES.index(f"{s}_hand")] += robot[t, el] - human[t, el]
    m = fidelity(NAMES, robot, human).metrics
    for s in ("left", "right"):
        assert m["upper_arm_abduction_offset_deg"][s] == pytest.approx(-12.0, abs=1e-6)
        # a vector at angle phi to the rotation axis turns by 2 asin(sin phi sin(theta / 2))
        v = human[:, NAMES.index(f"{s}_elbow")] - human[:, NAMES.index(f"{s}_shoulder")]
        y = (human[:, NAMES.index("left_hip")] - human[:, NAMES.index("right_hip")]) * [1, 1, 0]
        x = np.cross(y, [0, 0, 1.0])
        cos_phi = np.sum(v * x, -1) / np.linalg.norm(v, axis=-1) / np.linalg.norm(x, axis=-1)
        turn = 2 * np.arcsin(np.sqrt(1 - cos_phi**2) * np.sin(np.radians(6.0)))
        assert m["limb_dir_err_deg"][f"{s}_upper_arm"] == pytest.approx(
            np.degrees(turn).mean(), abs=1e-9)  # fmt: skip


def test_feet_lifting_less_give_that_ratio() -> None:
    human = walker()
    robot = human.copy()
    for s in ("left_foot", "right_foot"):
        k = NAMES.index(s)
        robot[:, k, 2] = 0.08 + 0.84 * (human[:, k, 2] - 0.08)  # 16 % less lift
    m = fidelity(NAMES, robot, human).metrics
    # the leg length changes a little with the foot: the ratio is 0.84 within that
    assert m["foot_lift_ratio"] == pytest.approx(0.84, abs=0.02)


def test_standing_human_has_no_lift_ratio() -> None:
    human = walker()
    for s in ("left_foot", "right_foot"):
        human[:, NAMES.index(s), 2] = 0.08
    m = fidelity(NAMES, human, human).metrics
    assert m["foot_lift_ratio"] is None and m["foot_height_corr"] is None


# ------------------------------------------------------------------ self-collision
def _joints(robot, values: dict[str, float]) -> np.ndarray:
    q = robot.rest_pose.copy()
    for k, v in values.items():
        q[robot.joint_index(k)] = v
    return q


def test_self_collision_found_in_a_known_pose_and_not_at_rest() -> None:
    """Qinglong's arms straight down put the hands inside the hip hulls (docs/validation.md)."""
    from stages.retarget.metrics import motion_metrics
    from stages.robot import load_robot
    from stages.robot.collision import rest_pose_report, self_contacts_at

    robot = load_robot("qinglong")
    down = _joints(robot, {"J_arm_l_02": -1.5708, "J_arm_r_02": -1.5708})
    pairs = self_contacts_at(robot, down)
    assert any("Link_arm_l_0" in p and "Link_hip_l" in p for p in pairs), pairs
    assert all(d <= 0 for d in pairs.values())
    report = rest_pose_report(robot)
    assert report["ok"] and not report["self_contacts"] and not report["outside_limits"]
    base = np.array([0.0, 0.0, 1.2, 1.0, 0.0, 0.0, 0.0])
    qpos = np.stack([np.concatenate([base, robot.rest_pose])] * 3 + [np.concatenate([base, down])])
    m = motion_metrics(robot, qpos, 30.0)
    assert m["self_collision_frames_pct"] == pytest.approx(25.0)
    assert set(m["self_collision_pairs_frames"]) == set(pairs)
    assert m["self_collision_depth_max_m"] == pytest.approx(-min(pairs.values()))


def test_collision_scan_equals_mj_forward() -> None:
    """mj_kinematics + mj_collision give the contacts that a full mj_forward gives."""
    import mujoco

    from stages.robot import load_robot
    from stages.robot.check import random_configurations
    from stages.robot.collision import pair_name, scan_contacts

    robot = load_robot("unitree_g1")
    base, quat, joints = random_configurations(robot, 20, seed=4)
    base[:, 2] = 0.75
    qpos = np.hstack([base, quat, joints])
    scan = scan_contacts(robot, qpos)
    m = robot.mj_model
    d = mujoco.MjData(m)
    for t in range(len(qpos)):
        d.qpos[:] = robot.qpos_mj(qpos[t, :3], qpos[t, 3:7], qpos[t, 7:])
        mujoco.mj_forward(m, d)
        ref = {pair_name(m, c.geom1, c.geom2) for c in d.contact[: d.ncon]
               if m.geom_bodyid[c.geom1] and m.geom_bodyid[c.geom2]}  # fmt: skip
        assert set(scan.self_pairs[t]) == ref
    assert sum(map(len, scan.self_pairs)) > 0  # random poses do self-collide


def test_excluded_pair_is_not_counted(tmp_path: Path) -> None:
    """A pair declared in self_collision_exclude disappears from the contacts (and the model)."""
    from stages.robot import load_robot
    from stages.robot.collision import rest_pose_report, self_contacts_at

    src = Path(__file__).resolve().parents[1] / "robots" / "qinglong"
    cfg = yaml.safe_load((src / "robot.yaml").read_text())
    cfg["urdf"], cfg["mjcf"] = str(src / cfg["urdf"]), str(src / cfg["mjcf"])
    cfg["self_collision_exclude"] = [
        {"bodies": ["Link_arm_l_07", "Link_hip_l_roll"], "reason": "test"}
    ]
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(cfg))
    plain, excl = load_robot("qinglong"), load_robot(tmp_path / "robot.yaml")
    down = _joints(plain, {"J_arm_l_02": -1.5708, "J_arm_r_02": -1.5708})
    before, after = self_contacts_at(plain, down), self_contacts_at(excl, down)
    assert "Link_arm_l_07|Link_hip_l_roll" in before
    assert set(after) == set(before) - {"Link_arm_l_07|Link_hip_l_roll"}
    assert excl.mj_model.nexclude == plain.mj_model.nexclude + 1
    assert rest_pose_report(excl)["excluded_pairs"] == ["Link_arm_l_07|Link_hip_l_roll"]


def test_rest_pose_outside_limits_is_reported(tmp_path: Path) -> None:
    from stages.robot import load_robot
    from stages.robot.collision import rest_pose_report

    src = Path(__file__).resolve().parents[1] / "robots" / "qinglong"
    cfg = yaml.safe_load((src / "robot.yaml").read_text())
    cfg["urdf"], cfg["mjcf"] = str(src / cfg["urdf"]), str(src / cfg["mjcf"])
    cfg["rest_pose_rad"] = {"J_arm_l_02": -1.5708, "J_arm_r_02": -1.5708, "J_knee_l_pitch": 3.5}
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(cfg))
    report = rest_pose_report(load_robot(tmp_path / "robot.yaml"))
    assert not report["ok"]
    assert list(report["outside_limits"]) == ["J_knee_l_pitch"]
    assert any("Link_hip_l" in p for p in report["self_contacts"])
