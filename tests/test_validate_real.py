"""``validate`` on real inputs, through ``runner run`` in a temporary folder:

* a JointState recording (MCAP written with ``write_joint_states``) -> ingest -> validate
  must give the same simulation as validating the trajectory it was written from;
* a real CMU clip -> ingest (2 s) -> retarget -> validate, both robots (the retargeting
  takes seconds per robot once its compiled kinematics are cached, ~70 s on a cold cache;
  earlier retarget tests fill that cache).
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from runner.stage import Inputs  # noqa: E402
from stages.robot import load_robot  # noqa: E402
from stages.trajectory import load_trajectory, save_trajectory  # noqa: E402
from stages.validate.placement import standing_trajectory  # noqa: E402
from stages.validate.stage import ValidateStage  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
WAVE = REPO / "datasets/keyframes/arm_wave_qinglong.yaml"
WALK = REPO / "datasets/cmu/bvh/131_01.bvh"  # "Start Walk Stop", 120 fps
CONTRACT = (
    "fell", "fall_time_s", "tracking_rmse_rad", "keypoint_err_root_rel_m",
    "torque_ratio_max", "assist_force_mean_n", "realtime_factor",
)  # fmt: skip


def runner_run(folder: Path, yaml_text: str) -> None:
    (folder / "pipeline.yaml").write_text(yaml_text)
    cmd = [sys.executable, "-c", "from runner.cli import main; main()", "run", "pipeline.yaml"]
    res = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr


def metrics(folder: Path, stage: str, item: str) -> dict:
    m = json.loads((folder / "outputs" / stage / item / "metrics.json").read_text())
    for key in CONTRACT:
        assert key in m, (stage, key)
    return m


def test_joint_state_bag_ingest_validate_equals_the_source_trajectory(tmp_path):
    """keyframes (the arm wave, 100 fps) -> validate, and the same joints written as a
    sensor_msgs/JointState MCAP -> ingest -> validate. The recording has no base pose
    (``base_known: false``): validate stands the robot on the floor, where the keyframe
    stage put it, so both simulations must agree."""
    from stages.rosio.motion import write_joint_states

    common = "mode: free, plots: false, stiffness_floor: 8, duration_s: 2.5"
    runner_run(
        tmp_path,
        "stages:\n"
        f"  wave: {{uses: keyframes, params: {{file: {WAVE}, plot: false}}}}\n"
        f"  direct: {{uses: validate, input: wave, params: {{{common}}}}}\n",
    )
    src = load_trajectory(tmp_path / "outputs/wave/arm_wave_qinglong/trajectory.npz")
    bags = tmp_path / "bags"
    bags.mkdir()
    start_ns = 1_700_000_000_000_000_000  # an epoch stamp, as a real recording has
    times_ns = start_ns + np.round(np.arange(src.n_frames) * 1e9 / src.fps).astype(np.int64)
    write_joint_states(bags / "wave.mcap", times_ns, list(src.joint_names), src.joints_rad)

    (tmp_path / "pipeline.yaml").unlink()
    runner_run(
        tmp_path,
        f"datasets:\n  bags: {{path: {bags}}}\n"
        "stages:\n"
        f"  wave: {{uses: keyframes, params: {{file: {WAVE}, plot: false}}}}\n"
        f"  direct: {{uses: validate, input: wave, params: {{{common}}}}}\n"
        f"  ingest: {{uses: ingest, input: bags, params: {{robot: qinglong, fps: {src.fps}}}}}\n"
        f"  bag: {{uses: validate, input: ingest, params: {{{common}}}}}\n",
    )
    ingested = load_trajectory(tmp_path / "outputs/ingest/wave/trajectory.npz")
    assert ingested.base_known is False and ingested.robot == "qinglong"
    assert ingested.n_frames == src.n_frames
    # The stamps are the frame times rounded to whole nanoseconds, below the stamps'
    # resolution: the ingest takes each sample as recorded, bit for bit.
    np.testing.assert_array_equal(ingested.joints_rad, src.joints_rad)

    direct, bag = metrics(tmp_path, "direct", "arm_wave_qinglong"), metrics(tmp_path, "bag", "wave")
    assert bag["base_known"] is False and bag["joints_missing_from_trajectory"] == []
    assert direct["fell"] is False and bag["fell"] is False
    assert bag["simulated_s"] == direct["simulated_s"] == pytest.approx(2.5, abs=0.002)
    # Same joints, same floor placement, a deterministic simulation: the same numbers.
    for key in ("tracking_rmse_rad", "keypoint_err_root_rel_m", "base_drift_m", "torque_ratio_max"):
        assert bag[key] == direct[key], key
    # The wave is tracked: the waving shoulder follows within a few hundredths of a radian.
    assert bag["tracking_rmse_per_joint_rad"]["J_arm_l_02"] < 0.05
    # The right arm holds the rest pose, clear of the hip; the key file starts the left arm
    # straight down (-90 deg), where its hand meets the hip: only left-arm contacts.
    pairs = bag["self_collision_pairs_s"]
    assert pairs == direct["self_collision_pairs_s"]
    assert pairs and all("arm_l" in pair and "hip_l" in pair for pair in pairs), pairs


def test_real_clip_ingest_retarget_validate_both_robots(tmp_path):
    """2 s of a real CMU walk, retargeted onto both robots and validated assisted and free.

    Assisted (the base spring holds the robot up): no fall, the joints tracked within
    0.2 rad RMS, the keypoints within 8 cm in the base frame, torques within their limits,
    and the residual force bounded by the weight but above what standing still needs.
    Free: joint PD alone cannot balance a walk: the robot falls within the 2 s and the run
    stops there; the fall time is checked against the simulation log."""
    pipeline = (
        f"datasets:\n  clips: {{path: {WALK}}}\n"
        "stages:\n"
        "  ingest: {uses: ingest, input: clips, params: {start_s: 2.0, end_s: 4.0}}\n"
    )
    for short, robot in (("q", "qinglong"), ("g", "unitree_g1")):
        pipeline += (
            f"  r{short}: {{uses: retarget, input: ingest, params: {{robot: {robot}}}}}\n"
            f"  a{short}: {{uses: validate, input: r{short}, params: {{mode: assisted, plots: false}}}}\n"
            f"  f{short}: {{uses: validate, input: r{short}, params: {{mode: free, plots: false}}}}\n"
        )  # fmt: skip
    runner_run(tmp_path, pipeline)
    for short, name in (("q", "qinglong"), ("g", "unitree_g1")):
        robot = load_robot(name)
        traj = load_trajectory(tmp_path / f"outputs/r{short}/131_01/trajectory.npz")
        length_s = (traj.n_frames - 1) / traj.fps
        assert 1.9 < length_s <= 2.0
        weight_n = 9.81 * float(robot.mj_model.body_subtreemass[1])  # the robot's root body

        a = metrics(tmp_path, f"a{short}", "131_01")
        assert a["robot"] == name and a["mode"] == "assisted"
        assert a["simulated_s"] == pytest.approx(length_s, abs=0.003)
        assert a["fell"] is False and a["fall_time_s"] is None
        assert a["tracking_rmse_rad"] < 0.2
        assert a["keypoint_err_root_rel_m"] < 0.08
        assert a["base_drift_m"] < 0.05
        assert 0.0 < a["torque_ratio_max"] <= 1.0 + 1e-9
        assert a["ground_penetration_max_m"] < 0.02
        standing = validate_in_process(standing_trajectory(robot, length_s), tmp_path / name)
        assert standing["fell"] is False
        assert standing["assist_force_mean_n"] < a["assist_force_mean_n"] < 1.2 * weight_n
        assert (
            a["realtime_factor"] > 0.0
        )  # a wall-clock figure: measured by validate_bench, not gated here

        f = metrics(tmp_path, f"f{short}", "131_01")
        assert f["mode"] == "free" and f["assist_force_mean_n"] is None
        assert f["fell"] is True and f["stopped_on_fall"] is True
        assert 0.0 < f["fall_time_s"] < length_s
        assert f["simulated_s"] == pytest.approx(f["fall_time_s"] + f["dt_s"], abs=1e-6)
        fallen_s = fall_times_from_log(tmp_path / f"outputs/f{short}/131_01/sim_log.npz", f)
        assert fallen_s[0] == pytest.approx(f["fall_time_s"], abs=1e-9), fallen_s[:3]


def fall_times_from_log(path: Path, m: dict) -> np.ndarray:
    """Logged times where the base is more than ``fall_height_drop_m`` below the reference
    base or its z axis more than ``fall_tilt_rad`` from the reference's (docs/metrics.md)."""

    def z_axis(q: np.ndarray) -> np.ndarray:
        w, x, y, z = q.T
        return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], 1)

    with np.load(path) as log:
        drop = log["ref_base_pos_m"][:, 2] - log["base_pos_m"][:, 2]
        cos = np.sum(z_axis(log["base_quat_wxyz"]) * z_axis(log["ref_base_quat_wxyz"]), axis=1)
        tilt = np.arccos(np.clip(cos, -1.0, 1.0))
        return log["t_s"][(drop > m["fall_height_drop_m"]) | (tilt > m["fall_tilt_rad"])]


def validate_in_process(traj, tmp: Path) -> dict:
    """Assisted validation of ``traj`` by calling the stage directly."""
    src, out = tmp / "in", tmp / "out"
    src.mkdir(parents=True)
    out.mkdir()
    save_trajectory(traj, src)
    params = ValidateStage.Params(mode="assisted", plots=False)
    ValidateStage().run(Inputs(item="standing", paths={"standing": src}), params, out)
    return json.loads((out / "metrics.json").read_text())
