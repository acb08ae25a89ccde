"""The CCD IK baseline (seed 5.2): chains, convergence on a real clip, limits, exact updates.

References: Pinocchio FK of the output joint angles (the CCD tracks keypoints by rigid
rotations, never by FK), targets made by FK of known configurations (reachable: CCD must
get there), the seed's rig (legs 6 joints, arms 7), and the robot limits.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from runner.errors import StageError
from runner.stage import Inputs
from stages.ingest.stage import IngestStage
from stages.motion import load_motion, save_motion
from stages.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
GOOSE = ROOT / "datasets/loong_retarget/goose-step/goose-step184_Skeleton0.bvh"


@pytest.fixture(scope="module")
def goose(tmp_path_factory: pytest.TempPathFactory):
    """2 s of the OpenLoong goose step (real mocap), as ingested."""
    d = tmp_path_factory.mktemp("goose")
    IngestStage().run(
        Inputs(item="g", paths={"g": GOOSE}, root=ROOT), IngestStage.Params(drop_tpose=True), d
    )
    m = load_motion(d)
    return m.replace(root_pos=m.root_pos[120:361], rotations=m.rotations[120:361])


@pytest.fixture(scope="module")
def robots() -> dict:
    return {n: load_robot(n) for n in ("qinglong", "unitree_g1")}


def _setup(robot, motion):
    from stages.retarget.baselines import start_joints
    from stages.retarget.mapping import map_motion
    from stages.retarget.solve import base_reference

    targets = map_motion(motion, robot, 30.0)
    q_ref, base = base_reference(robot, targets)
    return targets, np.hstack([base, q_ref]), start_joints(robot)


def test_chains_are_the_seeds_rig(robots: dict) -> None:
    from stages.retarget.ccd import ccd_chains

    for rname, trunk in (("qinglong", 5), ("unitree_g1", 3)):
        robot = robots[rname]
        chains = {c.name: c for c in ccd_chains(robot)}
        sizes = {name.split("_")[0] + ("_leg" if "thigh" in name else "_arm" if "arm" in name else ""): len(c.joints)
                 for name, c in chains.items()}  # fmt: skip
        assert sizes == {
            "trunk": trunk,
            "left_arm": 7,
            "right_arm": 7,
            "left_leg": 6,
            "right_leg": 6,
        }
        every = sorted(j for c in chains.values() for j in c.joints)
        assert every == list(range(robot.n_joints))  # each joint in exactly one chain
        kp = list(robot.keypoint_names)
        assert [kp[i] for i in chains["left_thigh+left_shank"].points] == ["left_knee", "left_foot"]
        assert [kp[i] for i in chains["left_upper_arm+left_forearm"].points] == [
            "left_elbow",
            "left_hand",
        ]
    # Qinglong's legs hang below the waist: the trunk is solved before them; G1's arms after it
    names = [c.name for c in ccd_chains(robots["qinglong"])]
    assert names.index("trunk") < names.index("left_thigh+left_shank")
    names = [c.name for c in ccd_chains(robots["unitree_g1"])]
    assert names.index("trunk") < names.index("left_upper_arm+left_forearm")


@pytest.mark.parametrize("rname", ["qinglong", "unitree_g1"])
def test_ccd_on_real_clip_errors_decrease_limits_hold(goose, robots: dict, rname: str) -> None:
    from stages.retarget.ccd import retarget_ccd
    from stages.retarget.metrics import robot_keypoints

    robot = robots[rname]
    targets, base, q0 = _setup(robot, goose)
    res = retarget_ccd(robot, targets, base, q0)
    lim = robot.limits
    q = res.qpos[:, 7:]
    assert res.qpos.shape == (targets.positions_m.shape[0], 7 + robot.n_joints)
    assert np.all(q >= lim.lower_rad) and np.all(q <= lim.upper_rad)
    assert np.array_equal(res.qpos[:, :7], base)  # the base follows the mapped root
    for name, hist in res.error_m.items():
        assert np.all(np.diff(hist) <= 1e-12), name  # every sweep lowers (or keeps) the error
        assert hist[-1] < (0.8 if name == "trunk" else 0.6) * hist[0], name
    kp = robot_keypoints(robot, res.qpos)  # CasADi FK, independent of the CCD's bookkeeping
    assert np.abs(kp - res.keypoints_m).max() < 1e-9
    err = np.linalg.norm(kp - targets.positions_m, axis=-1)
    start = np.linalg.norm(robot_keypoints(robot, np.hstack([base, np.tile(q0, (len(base), 1))])) - targets.positions_m, axis=-1)  # fmt: skip
    assert err.mean() < 0.5 * start.mean() and np.median(err) < 0.03


def test_ccd_reaches_reachable_targets(goose, robots: dict) -> None:
    """Targets = FK of known in-limit poses near the start: CCD must find them (within eps)."""
    from stages.retarget.ccd import retarget_ccd
    from stages.retarget.mapping import ORIENTED, Targets
    from stages.retarget.metrics import robot_keypoints
    from stages.robot.kinematics import kinematics

    robot = robots["unitree_g1"]
    targets, base, q0 = _setup(robot, goose)
    base = base[:30]
    rng = np.random.default_rng(3)
    lim = robot.limits
    known = np.clip(q0 + rng.uniform(-0.3, 0.3, (30, robot.n_joints)), lim.lower_rad, lim.upper_rad)
    qpos = np.hstack([base, known])
    kin = kinematics(robot)
    names = list(robot.keypoint_names)
    rot = np.stack([kin.keypoints(kin.q(q[7:], q[:3], q[3:7])).rotations[[names.index(k) for k in ORIENTED]]
                    for q in qpos])  # fmt: skip
    reach = Targets(
        30.0,
        robot_keypoints(robot, qpos),
        rot,
        targets.human_feet_m,
        targets.mapping,
        targets.human_m,
    )
    res = retarget_ccd(robot, reach, base, q0, epsilon_m=0.002, max_sweeps=200)
    err = np.linalg.norm(robot_keypoints(robot, res.qpos) - reach.positions_m, axis=-1)
    assert np.median(err) < 0.003 and np.percentile(err, 90) < 0.01


def test_ccd_stage_outputs(goose, tmp_path: Path) -> None:
    from stages.retarget.baselines import RetargetCcdStage
    from stages.trajectory import load_trajectory

    src = tmp_path / "in"
    save_motion(goose, src)
    out = tmp_path / "out"
    out.mkdir()
    RetargetCcdStage().run(Inputs(item="g", paths={"g": src}, root=ROOT),
                           RetargetCcdStage.Params(robot="unitree_g1"), out)  # fmt: skip
    traj = load_trajectory(out)
    assert (
        traj.robot == "unitree_g1"
        and traj.n_frames == 61  # 241 frames at 120 fps = 2 s: 0, 1/30, ..., 2 s at 30 fps
        and traj.provenance["csv_layout"] == "unitree_lafan"
    )
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("keypoint_err_mean_m", "limit_violations", "max_joint_speed_ratio", "penetration_frames_pct",
                "stance_slide_max_m", "jerk_mean", "solve_seconds", "fps_solved"):  # fmt: skip
        assert key in metrics
    assert metrics["method"] == "ccd" and metrics["limit_violations"] == 0
    assert {"limb_dir_err_deg", "foot_lift_ratio", "self_collision_frames_pct"} <= set(metrics)
    assert metrics["ccd_chains"] and all(
        metrics["ccd_error_end_m"][k] < metrics["ccd_error_start_m"][k]
        for k in metrics["ccd_chains"]
    )
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",")
    assert rows.shape == (61, 36)  # Unitree layout: no header, 7 + 29
    info = (out / "trajectory_info.csv").read_text().splitlines()
    assert info[0].startswith("time_s,com_x_m") and len(info) == 62
    with pytest.raises(StageError, match="30 fps"):
        RetargetCcdStage().run(Inputs(item="g", paths={"g": src}, root=ROOT),
                               RetargetCcdStage.Params(robot="unitree_g1", fps=50), tmp_path / "x")  # fmt: skip


def test_runner_run_ingest_then_ccd(tmp_path: Path) -> None:
    """ingest -> retarget_ccd through ``runner run``; the OpenLoong CSV loads back to the npz."""
    import subprocess
    import sys

    from stages.retarget.csv_layouts import read_openloong_csv
    from stages.trajectory import load_trajectory

    clip = ROOT / "datasets/bandai/dataset-2_wave-left-hand_normal_001.bvh"
    (tmp_path / "pipeline.yaml").write_text(
        f"datasets:\n  clips: {{path: {clip}}}\n"
        "stages:\n"
        "  ingest: {uses: ingest, input: clips}\n"
        "  retarget_ccd: {uses: retarget_ccd, input: ingest, params: {robot: qinglong}}\n"
    )
    cmd = [sys.executable, "-c", "from runner.cli import main; main()", "run", "pipeline.yaml"]
    res = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    out = tmp_path / "outputs/retarget_ccd" / clip.stem
    traj = load_trajectory(out)
    back = read_openloong_csv(out / "trajectory.csv", load_robot("qinglong"))
    assert back.fps == traj.fps == 30.0 and np.abs(back.qpos - traj.qpos).max() < 1e-15
    assert json.loads((out / "metrics.json").read_text())["method"] == "ccd"
