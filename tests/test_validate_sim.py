"""Physics validation in MuJoCo: standing, the impossible base in the air, PD tracking bound,
the servo implementation against a hand-written PD loop, and the gravity stiffness floor."""

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from runner.stage import Inputs  # noqa: E402
from stages.robot import load_robot  # noqa: E402
from stages.trajectory import RobotTrajectory, save_trajectory  # noqa: E402
from stages.validate.gains import gravity_stiffness, joint_gains  # noqa: E402
from stages.validate.placement import floor_base_height_m, standing_trajectory  # noqa: E402
from stages.validate.reference import sample_reference  # noqa: E402
from stages.validate.sim import build_model, simulate  # noqa: E402
from stages.validate.stage import ValidateStage  # noqa: E402

G = 9.81
ROBOTS = ["qinglong", "unitree_g1"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


@pytest.fixture(scope="module")
def g1():
    return load_robot("unitree_g1")


def run_stage(traj: RobotTrajectory, tmp: Path, **params) -> dict:
    src, out = tmp / "in", tmp / "out"
    src.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    save_trajectory(traj, src)
    params.setdefault("plots", False)
    ValidateStage().run(Inputs(item="t", paths={"t": src}), ValidateStage.Params(**params), out)
    return json.loads((out / "metrics.json").read_text())


def test_standing_in_the_rest_pose_does_not_fall_for_5_s(robot, tmp_path):
    m = run_stage(standing_trajectory(robot, 5.0), tmp_path, mode="free")
    assert m["fell"] is False and m["fall_time_s"] is None
    assert m["simulated_s"] == pytest.approx(5.0, abs=m["dt_s"])
    assert m["base_height_drop_max_m"] < 0.02
    assert m["base_tilt_err_max_rad"] < 0.2  # G1 rocks ~0.1 rad on its ankles, then settles
    assert m["base_drift_m"] < 0.05
    assert m["keypoint_err_root_rel_m"] < 0.03
    assert m["foot_contact_pct"]["left"] > 95 and m["foot_contact_pct"]["right"] > 95
    assert m["ground_penetration_max_m"] < 0.01
    assert (
        m["realtime_factor"] > 0.0
    )  # a wall-clock figure: measured by validate_bench, not gated here


def test_base_one_metre_in_the_air_falls_free_and_needs_its_weight_assisted(robot, tmp_path):
    traj = standing_trajectory(robot, 2.0, lift_m=1.0)
    free = run_stage(traj, tmp_path / "free", mode="free")
    # From rest at the reference, the base drops fall_height_drop_m in free fall first:
    # t = sqrt(2 h / g), detected at the next logged instant (5 ms).
    t_fall = math.sqrt(2 * free["fall_height_drop_m"] / G)
    assert free["fell"] is True and free["fall_reason"] == "height"
    assert t_fall - 0.006 <= free["fall_time_s"] <= t_fall + 0.006
    # stop_on_fall (default): the simulation ends at that instant, the logs with it
    assert free["stopped_on_fall"] is True and free["reference_s"] == pytest.approx(2.0, abs=0.01)
    dt = free["dt_s"]  # the step from the fallen instant is simulated
    assert free["simulated_s"] == pytest.approx(free["fall_time_s"] + dt, abs=0.1 * dt)
    assert free["fall_height_drop_m"] < free["base_height_drop_max_m"] < 0.32
    full = run_stage(traj, tmp_path / "full", mode="free", stop_on_fall=False)
    assert full["stopped_on_fall"] is False and full["simulated_s"] == pytest.approx(2.0, abs=0.01)
    assert full["fall_time_s"] == free["fall_time_s"]  # same physics up to the fall
    assert full["base_height_drop_max_m"] > 0.9  # it lies on the floor

    assisted = run_stage(traj, tmp_path / "assisted", mode="assisted")
    weight_n = _pinocchio_mass_kg(robot) * G
    assert assisted["fell"] is False
    assert assisted["assist_force_mean_n"] == pytest.approx(weight_n, rel=0.03)
    assert assisted["assist_force_max_n"] >= assisted["assist_force_mean_n"]
    standing = run_stage(standing_trajectory(robot, 2.0), tmp_path / "stand", mode="assisted")
    assert standing["assist_force_mean_n"] < 0.15 * weight_n  # a feasible pose needs little


def _pinocchio_mass_kg(robot) -> float:
    import pinocchio as pin

    return float(pin.computeTotalMass(robot.pin_model))


def test_seed_gains_cannot_hold_the_robot_up(tmp_path):
    """Kp = 0.5 N m/rad against a knee that carries tens of N m: the robot collapses."""
    robot = load_robot("qinglong")
    m = run_stage(
        standing_trajectory(robot, 2.0), tmp_path, mode="free", gains="seed", stop_on_fall=False
    )
    assert m["gains"] == "seed"
    assert m["fell"] is True
    assert m["tracking_rmse_rad"] > 0.1


def test_slow_single_joint_sine_in_fixed_mode_is_within_the_pd_bound(g1, tmp_path):
    """Derived bound. Joint i with inertia I (joint-space, with armature), damping b, friction
    loss f_c and gravity torque tau_g, under tau = Kp e + Kd e' (e = q_d - q):

        I e'' + Kd e' + Kp e = I q_d'' + tau_g + b q' + f_c sign(q')  =: F(t),

    |F| <= I w^2 A + |tau_g|max + b w A + f_c. At w the error amplitude is at most
    |F| / |Kp - I w^2 + j Kd w|; starting on the reference adds a transient no larger than
    that, so |e| (and the RMSE) <= 2 |F| / |Kp - I w^2 + j Kd w|.
    """
    robot = g1
    joint, amp, freq_hz, duration = "left_elbow_joint", 0.4, 0.5, 4.0
    j = robot.joint_index(joint)
    fps = 100.0
    t = np.arange(int(duration * fps) + 1) / fps
    base = standing_trajectory(robot, duration, fps=fps)
    qpos = base.qpos.copy()
    qpos[:, 7 + j] = robot.rest_pose[j] + amp * np.sin(2 * np.pi * freq_hz * t)
    traj = RobotTrajectory(fps=fps, joint_names=robot.joint_names, qpos=qpos, robot=robot.name)

    kp, kd = joint_gains(robot, "config")
    sm = build_model(robot, "fixed", kp, kd, qpos[0, :3], qpos[0, 3:7])
    m, d = sm.model, mujoco.MjData(sm.model)
    dof = sm.dof_index[j]
    inertia, tau_g = [], []
    for q in np.linspace(-amp, amp, 9) + robot.rest_pose[j]:
        d.qpos[sm.qpos_index] = robot.rest_pose
        d.qpos[sm.qpos_index[j]] = q
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        inertia.append(full[dof, dof])
        tau_g.append(abs(d.qfrc_bias[dof]))
    w = 2 * np.pi * freq_hz
    forcing = max(inertia) * w**2 * amp + max(tau_g) + m.dof_damping[dof] * w * amp
    forcing += m.dof_frictionloss[dof]
    gain = 1.0 / abs(kp[j] - min(inertia) * w**2 + 1j * kd[j] * w)
    bound = 2.0 * forcing * gain
    assert bound < 0.2 * amp  # the bound says something

    res = run_stage(traj, tmp_path / "config", mode="fixed")
    rmse = res["tracking_rmse_per_joint_rad"][joint]
    assert rmse < bound
    assert res["fell"] is False
    seed = run_stage(traj, tmp_path / "seed", mode="fixed", gains="seed")
    # Kp 0.5 cannot track it: the error is of the order of the motion (RMS amp / sqrt 2)
    assert seed["tracking_rmse_per_joint_rad"][joint] > 0.5 * amp / math.sqrt(2)
    assert seed["tracking_rmse_per_joint_rad"][joint] > 2 * bound


def test_servo_actuators_match_a_hand_written_pd_loop():
    """The MuJoCo affine servo (ctrl = Kp q_d + Kd qd_d, bias -Kp q - Kd qd, forcerange) must
    give the same motion as tau = clip(Kp e + Kd e') applied through qfrc_applied, with
    MuJoCo's actuators switched off. Explicit Euler, so that both paths integrate alike
    (implicitfast would treat only the servo's Kd implicitly); fixed base, 1 ms: stable."""
    robot = load_robot("qinglong")
    j = robot.joint_index("J_arm_l_01")
    fps, duration = 200.0, 0.5
    t = np.arange(int(duration * fps) + 1) / fps
    qpos = standing_trajectory(robot, duration, fps=fps).qpos.copy()
    qpos[:, 7 + j] += 1.5 * np.sin(2 * np.pi * 2.0 * t)  # fast enough to hit the 80 N m limit
    traj = RobotTrajectory(fps=fps, joint_names=robot.joint_names, qpos=qpos, robot=robot.name)
    kp, kd = joint_gains(robot, "config")
    sm = build_model(robot, "fixed", kp, kd, qpos[0, :3], qpos[0, 3:7], integrator="euler")
    ref = sample_reference(traj, sm.model.opt.timestep)
    log = simulate(sm, robot, ref, log_every=1)
    assert np.abs(log.torque_nm[:, j]).max() == pytest.approx(80.0)  # clipping exercised
    np.testing.assert_allclose(sm.torque_limit_nm, robot.limits.torque_nm)

    m = copy.copy(sm.model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    d = mujoco.MjData(m)
    qi, di, lim = sm.qpos_index, sm.dof_index, robot.limits.torque_nm
    d.qpos[qi] = ref.joints_rad[0]
    d.qvel[di] = ref.joint_vel_rad_s[0]
    joints = np.zeros((ref.n, robot.n_joints))
    for k in range(ref.n):
        joints[k] = d.qpos[qi]
        tau = kp * (ref.joints_rad[k] - d.qpos[qi]) + kd * (ref.joint_vel_rad_s[k] - d.qvel[di])
        d.qfrc_applied[di] = np.clip(tau, -lim, lim)
        mujoco.mj_step(m, d)
    assert np.abs(log.joint_vel_rad_s).max() < 50  # stable
    assert np.abs(log.joints_rad - joints).max() < 1e-8


def test_gravity_stiffness_of_the_ankle_against_pinocchio(g1):
    """Ankle pitch (axis y): k = (M - m_below) g (z_com_above - z_ankle) / 2 feet, with the
    masses and centres of mass from Pinocchio's URDF model (not MuJoCo's)."""
    import pinocchio as pin

    robot = g1
    z0 = floor_base_height_m(robot, robot.rest_pose)
    k = gravity_stiffness(robot, (0, 0, z0), (1, 0, 0, 0), robot.rest_pose)
    model = robot.pin_model
    data = model.createData()
    q = robot.q_pin((0, 0, z0), (1, 0, 0, 0), robot.rest_pose)
    pin.centerOfMass(model, data, q, True)  # subtree masses and CoMs too
    pin.forwardKinematics(model, data, q)
    jid = model.getJointId("left_ankle_pitch_joint")
    total, below = data.mass[0], data.mass[jid]
    com_below = data.oMi[jid].act(data.com[jid])  # subtree CoMs are in the joint frames
    com_above = (total * data.com[0] - below * com_below) / (total - below)
    expect = (total - below) * G * (com_above[2] - data.oMi[jid].translation[2]) / 2
    got = k[robot.joint_index("left_ankle_pitch_joint")]
    assert got == pytest.approx(expect, rel=1e-3)
    assert got > robot.pd_gains[0][robot.joint_index("left_ankle_pitch_joint")]  # config too soft
    # Hanging arms are stable: their gravity stiffness is negative.
    assert k[robot.joint_index("left_shoulder_pitch_joint")] < 0


def test_floor_height_matches_pinocchio_sole_points(robot):
    from stages.robot.kinematics import kinematics

    z0 = floor_base_height_m(robot, robot.rest_pose)
    kin = kinematics(robot)
    q = kin.q(robot.rest_pose, np.array([0.0, 0.0, z0]), np.array([1.0, 0, 0, 0]))
    lowest = min(
        float((kin.frame_pose(q, f.body).act(np.asarray(p, dtype=float)))[2])
        for f in robot.config.feet.values()
        for p in f.sole_points_m
    )
    assert abs(lowest) < 2e-6


def test_fixed_mode_removes_the_free_joint_and_keeps_limit_overrides():
    robot = load_robot("qinglong")
    kp, kd = joint_gains(robot, "config")
    sm = build_model(robot, "fixed", kp, kd, (0, 0, 1.5), (1, 0, 0, 0))
    assert sm.model.nq == robot.n_joints and sm.base_qpos == -1
    name = "J_hip_r_roll"  # robot.yaml overrides its range
    i = robot.joint_index(name)
    expect = [robot.limits.lower_rad[i], robot.limits.upper_rad[i]]
    np.testing.assert_allclose(sm.model.jnt_range[sm.model.joint(name).id], expect)
    assert expect[0] < -0.4  # the mirrored override, not the upstream range
    assert set(sm.mjcf_actuators) == {"motor"}


def test_the_default_2_ms_step_agrees_with_qinglongs_own_1_ms(tmp_path):
    """Qinglong's MJCF asks for 1 ms; validate steps at 2 ms by default (twice as fast). On
    a shoulder sine with the base free the metrics must not depend on that choice."""
    robot = load_robot("qinglong")
    base = standing_trajectory(robot, 2.0, fps=100.0)
    t = np.arange(base.n_frames) / base.fps
    qpos = base.qpos.copy()
    for name in ("J_arm_l_01", "J_arm_r_01"):
        qpos[:, 7 + robot.joint_index(name)] += 0.6 * np.sin(2 * np.pi * 0.5 * t)
    traj = RobotTrajectory(100.0, robot.joint_names, qpos, robot.name)
    own = run_stage(traj, tmp_path / "own", mode="free", timestep_s=None)
    fast = run_stage(traj, tmp_path / "fast", mode="free")
    assert own["dt_s"] == robot.mj_model.opt.timestep == 0.001 and fast["dt_s"] == 0.002
    assert own["fell"] is fast["fell"] is False
    for key in ("tracking_rmse_rad", "keypoint_err_root_rel_m", "torque_ratio_max"):
        assert fast[key] == pytest.approx(own[key], rel=0.01), key  # measured: < 1e-3
    assert abs(fast["base_drift_m"] - own["base_drift_m"]) < 0.005
