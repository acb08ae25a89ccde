"""Contact-consistent inverse dynamics (``stages.robot.dynamics``) and the ``dynamics`` stage.

Analytic cases: standing still needs no residual; lifted off the floor the residual is the
weight; a rigid body translation at a known horizontal acceleration needs ``m a``. The
RNEA wrench is checked against MuJoCo's inverse dynamics (an independent model and code).
"""

import json

import numpy as np
import pytest

from runner.errors import StageError
from runner.stage import Inputs
from stages.dynamics.stage import DynamicsStage
from stages.robot import load_robot
from stages.robot.dynamics import GRAVITY_M_S2, dynamics_metrics, inverse_dynamics
from stages.trajectory import RobotTrajectory, save_trajectory
from stages.validate.placement import standing_trajectory

CONTRACT = (
    "residual_force_mean_bw", "residual_force_max_bw", "residual_torque_mean_nm",
    "residual_frames_pct", "zmp_outside_pct", "torque_ratio_max",
)  # fmt: skip


@pytest.fixture(scope="module", params=["unitree_g1", "qinglong"])
def robot(request):
    return load_robot(request.param)


def mass(robot) -> float:
    return float(sum(i.mass for i in robot.pin_model.inertias))


def test_standing_still_needs_no_residual(robot):
    traj = standing_trajectory(robot, 1.0, fps=30)
    dyn = inverse_dynamics(robot, traj.qpos, traj.fps)
    m = dynamics_metrics(dyn, robot.joint_names)
    assert dyn.contacts.source == "heights" and dyn.contacts.foot.all()
    assert m["residual_force_max_bw"] < 1e-5
    assert m["residual_torque_max_nm"] < 1e-2
    assert m["zmp_outside_pct"] == 0.0 and m["qp_failed_frames"] == 0
    # the feet carry the weight
    np.testing.assert_allclose(
        dyn.contact_force_n.sum(axis=1)[:, 2], mass(robot) * GRAVITY_M_S2, rtol=1e-5
    )


def test_lifted_off_the_floor_the_residual_is_the_weight(robot):
    traj = standing_trajectory(robot, 1.0, fps=30, lift_m=1.0)
    dyn = inverse_dynamics(robot, traj.qpos, traj.fps)
    m = dynamics_metrics(dyn, robot.joint_names)
    assert m["flight_pct"] == 100.0 and m["zmp_defined_pct"] == 0.0
    assert m["residual_force_mean_bw"] == pytest.approx(1.0, abs=1e-9)
    assert m["residual_frames_pct"] == 100.0
    np.testing.assert_allclose(
        dyn.residual_wrench[:, :3], [[0, 0, mass(robot) * GRAVITY_M_S2]] * traj.n_frames, atol=1e-6
    )


def accelerating(robot, accel: float, lift_m: float) -> RobotTrajectory:
    """The rest pose translated rigidly along x at ``accel`` m/s^2 from rest."""
    traj = standing_trajectory(robot, 1.0, fps=50, lift_m=lift_m)
    t = np.arange(traj.n_frames) / traj.fps
    qpos = traj.qpos.copy()
    qpos[:, 0] += 0.5 * accel * t**2
    both = np.ones((traj.n_frames, 2), dtype=bool)
    return RobotTrajectory(
        fps=traj.fps, joint_names=traj.joint_names, qpos=qpos, robot=robot.name,
        contacts=both if lift_m == 0 else None, foot_names=("left", "right") if lift_m == 0 else (),
    )  # fmt: skip


def test_horizontal_acceleration_needs_the_known_force(robot):
    a = 0.5  # m/s^2: CoP shift a h / g of a few cm, inside both robots' soles
    M = mass(robot)
    air = inverse_dynamics(robot, accelerating(robot, a, 1.0).qpos, 50.0)
    np.testing.assert_allclose(
        air.needed_wrench[:, :3], [[M * a, 0, M * GRAVITY_M_S2]] * 51, atol=1e-6
    )
    m = dynamics_metrics(air, robot.joint_names)
    assert m["residual_force_mean_bw"] == pytest.approx(np.hypot(a, GRAVITY_M_S2) / GRAVITY_M_S2)
    floor = accelerating(robot, a, 0.0)
    dyn = inverse_dynamics(
        robot, floor.qpos, floor.fps, schedule=(floor.contacts, floor.foot_names)
    )
    assert dyn.contacts.source == "trajectory"
    np.testing.assert_allclose(
        dyn.contact_force_n.sum(axis=1), [[M * a, 0, M * GRAVITY_M_S2]] * 51, atol=1e-2
    )
    mf = dynamics_metrics(dyn, robot.joint_names)
    assert mf["residual_force_max_bw"] < 1e-5
    # the whole robot uses a / (mu g) of the friction; the most loaded foot at least that
    use = a / (0.8 * GRAVITY_M_S2)
    assert np.all(dyn.friction_use >= use - 1e-6) and np.all(dyn.friction_use < 1.0)
    # beyond the inscribed pyramid (a > mu g / sqrt 2) the floor cannot push: residual
    fast = accelerating(robot, 7.0, 0.0)
    dyn = inverse_dynamics(robot, fast.qpos, fast.fps, schedule=(fast.contacts, fast.foot_names))
    assert dynamics_metrics(dyn, robot.joint_names)["residual_force_mean_bw"] > 0.05


def test_rnea_base_wrench_agrees_with_mujoco_inverse_dynamics(robot):
    """A smooth motion in the air: the needed wrench equals MuJoCo's mj_inverse on the
    free joint (MuJoCo's own model, velocities and accelerations by MuJoCo's differences)."""
    import mujoco

    fps, T = 400.0, 161
    t = np.arange(T) / fps
    traj = standing_trajectory(robot, 1.0, fps=fps, lift_m=1.0)
    qpos = traj.qpos[:T].copy()
    rng = np.random.default_rng(0)
    qpos[:, 7:] += 0.3 * np.sin(2 * np.pi * 1.5 * t[:, None] + rng.uniform(0, 6, robot.n_joints))
    qpos[:, 0] += 0.2 * np.sin(2 * np.pi * t)
    yaw = 0.4 * np.sin(2 * np.pi * t)
    qpos[:, 3:7] = np.stack([np.cos(yaw / 2), 0 * yaw, np.sin(yaw / 4), np.sin(yaw / 2)], axis=1)
    qpos[:, 3:7] /= np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
    dyn = inverse_dynamics(robot, qpos, fps)

    m = robot.mj_model
    d = mujoco.MjData(m)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    qmj = np.stack([robot.qpos_mj(q[:3], q[3:7], q[7:]) for q in qpos])
    v = np.zeros((T, m.nv))
    for k in range(1, T - 1):
        mujoco.mj_differentiatePos(m, v[k], 2.0 / fps, qmj[k - 1], qmj[k + 1])
    errs = []
    for k in range(2, T - 2):
        d.qpos[:] = qmj[k]
        d.qvel[:] = v[k]
        d.qacc[:] = (v[k + 1] - v[k - 1]) * fps / 2.0
        mujoco.mj_inverse(m, d)
        F = d.qfrc_inverse[:3]
        R = d.xmat[m.body(robot.config.base_body).id].reshape(3, 3)
        n_o = R @ d.qfrc_inverse[3:6]
        c = d.subtree_com[0]
        n_g = n_o + np.cross(d.qpos[:3] - c, F)
        errs.append(np.abs(np.concatenate([F, n_g]) - dyn.needed_wrench[k]))
    errs = np.array(errs)
    W = mass(robot) * GRAVITY_M_S2
    assert errs[:, :3].max() < 1e-3 * W  # N (measured: 1e-4)
    assert errs[:, 3:].max() < 1e-3 * np.abs(dyn.needed_wrench[:, 3:]).max()  # N m


def run_stage(traj, tmp_path, **params):
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    out.mkdir()
    save_trajectory(traj, src)
    DynamicsStage().run(Inputs(item="t", paths={"t": src}), DynamicsStage.Params(**params), out)
    return json.loads((out / "metrics.json").read_text()), out


def test_stage_contract_keys_files_and_the_stance_schedule(tmp_path):
    g1 = load_robot("unitree_g1")
    traj = accelerating(g1, 0.5, 0.0)
    m, out = run_stage(traj, tmp_path)
    for key in CONTRACT:
        assert key in m, key
    assert m["contacts_source"] == "trajectory" and m["robot"] == "unitree_g1"
    assert (out / "dynamics.png").stat().st_size > 5000
    with np.load(out / "dynamics.npz") as z:
        assert z["contact_force_n"].shape == (traj.n_frames, 8, 3)


def test_a_schedule_naming_unknown_feet_is_a_one_line_error(tmp_path):
    g1 = load_robot("unitree_g1")
    traj = standing_trajectory(g1, 0.5, fps=30)
    traj = RobotTrajectory(
        fps=traj.fps, joint_names=traj.joint_names, qpos=traj.qpos, robot=g1.name,
        contacts=np.ones((traj.n_frames, 1), bool), foot_names=("left_paw",),
    )  # fmt: skip
    with pytest.raises(StageError, match="left_paw.*is not a foot of robot unitree_g1"):
        run_stage(traj, tmp_path)


def test_support_polygon_geometry():
    from stages.robot.dynamics import (
        closest_point_in_polygon,
        convex_hull,
        distance_outside_polygon,
    )

    square = convex_hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float))
    assert len(square) == 4  # the interior point is dropped
    assert distance_outside_polygon(np.array([0.5, 0.5]), square) == 0.0
    assert distance_outside_polygon(np.array([2.0, 0.5]), square) == pytest.approx(1.0)
    np.testing.assert_allclose(closest_point_in_polygon(np.array([2.0, 0.5]), square), [1.0, 0.5])
    np.testing.assert_allclose(closest_point_in_polygon(np.array([-1.0, -1.0]), square), [0.0, 0.0])
    np.testing.assert_allclose(closest_point_in_polygon(np.array([0.3, 0.6]), square), [0.3, 0.6])


def test_zmp_analytic_static_and_accelerating(robot):
    """Standing still, the ZMP is the COM's ground projection; the rigid rest pose at a
    known horizontal acceleration a (no rotation) moves it by -z_com a / g along x."""
    still = standing_trajectory(robot, 1.0, fps=50)
    dyn = inverse_dynamics(robot, still.qpos, still.fps)
    np.testing.assert_allclose(dyn.zmp_m, dyn.com_m[:, :2], atol=1e-9)
    a = 0.5
    moving = accelerating(robot, a, 0.0)
    dyn = inverse_dynamics(
        robot, moving.qpos, moving.fps, schedule=(moving.contacts, moving.foot_names)
    )
    expected = dyn.com_m[:, 0] - dyn.com_m[:, 2] * a / GRAVITY_M_S2
    np.testing.assert_allclose(dyn.zmp_m[:, 0], expected, atol=1e-6)
    np.testing.assert_allclose(dyn.zmp_m[:, 1], dyn.com_m[:, 1], atol=1e-6)
