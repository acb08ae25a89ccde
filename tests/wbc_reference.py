"""Reference runs of the whole-body controller, for tests/test_validate_wbc_equivalence.py.

A reference holds a short closed-loop ``validate`` run (``controller: wbc``, free base):
the trajectory it tracked, and per control step the controller's inputs (MuJoCo ``qpos``,
``qvel``, the feet's contact switches) and outputs (torques and its log). Replaying the
inputs through the current controller must give the same outputs: the loop is chaotic, so
runs are compared open loop, one step at a time, from the same states.

Two torque columns per step: ``tau``, as the controller computed them (its QP solved to
its own tolerance, so within that tolerance of the optimum), and ``tau_exact``, the torques
of the exact optimum of the same QP (DAQP's active-set solution, NaN where it failed): the
control law itself, which a change of the QP's computational form must keep.

A deliberate change of the control law changes both: rewrite the files with

    PYTHONPATH=$PWD python tests/wbc_reference.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from stages.robot import load_robot
from stages.trajectory import RobotTrajectory, load_trajectory
from stages.validate.reference import sample_reference
from stages.validate.sim import build_model, simulate
from stages.validate.stage import ValidateParams, whole_body_controller

FIXTURES = Path(__file__).parent / "fixtures" / "wbc"
LOGGED = ("com_err_m", "base_err_rad", "foot_err_m", "hand_err_m", "stance", "qp_ok")
# name: (robot, seconds of CMU 131_01 s 2-6 retargeted: both feet, one foot and no foot
# in stance; the G1 run falls at 0.71 s)
CASES = {"g1_walk": ("unitree_g1", 0.7), "qinglong_walk": ("qinglong", 0.6)}


def controller_for(robot, traj: RobotTrajectory):
    """The free-base ``wbc`` set-up of ``validate`` at its default step (model, reference,
    controller)."""
    params = ValidateParams(mode="free", controller="wbc")
    q0 = traj.qpos[0]
    zeros = np.zeros(robot.n_joints)
    sm = build_model(robot, "free", zeros, zeros, q0[:3], q0[3:7], timestep_s=params.timestep_s)
    ref = sample_reference(traj, sm.model.opt.timestep)
    ctrl = whole_body_controller(robot, traj, sm, ref, params, Path("reference"))
    return sm, ref, ctrl


def trajectory_of(z) -> RobotTrajectory:
    """The stored trajectory of a reference file."""
    contacts = z["contacts"] if z["contacts"].size else None
    return RobotTrajectory(
        float(z["fps"]), tuple(z["joint_names"]), z["qpos"], str(z["robot"]),
        contacts=contacts, foot_names=tuple(z["foot_names"]),
    )  # fmt: skip


def exact_torques(ctrl) -> np.ndarray:
    """Torques of the exact optimum of ``ctrl``'s last QP (DAQP, an active-set solver);
    NaN where it reports no solution."""
    import daqp

    H, g, A, b, C, l, u = ctrl.qp_problem()
    sense = np.concatenate([np.full(len(b), 5), np.zeros(len(l))]).astype(np.int32)  # 5: equality
    x, _, flag, _ = daqp.solve(H, g, np.vstack([A, C]), np.r_[b, u], np.r_[b, l], sense)
    return ctrl.torques(x) if flag == 1 else np.full(len(ctrl.tau), np.nan)


def replay(ctrl, qpos: np.ndarray, qvel: np.ndarray, touching: np.ndarray):
    """``(K, n)`` torques of ``ctrl`` for the recorded inputs, one step at a time, and those
    of the exact optimum of each step's QP."""
    tau, exact = [], []
    for k in range(len(qpos)):
        tau.append(ctrl.step(k, qpos[k], qvel[k], touching[k]).copy())
        exact.append(exact_torques(ctrl))
    return np.array(tau), np.array(exact)


def trimmed(traj: RobotTrajectory, seconds: float) -> RobotTrajectory:
    """The first ``seconds`` of ``traj``."""
    T = int(round(seconds * traj.fps)) + 1
    contacts = None if traj.contacts is None else traj.contacts[:T]
    return RobotTrajectory(
        traj.fps, traj.joint_names, traj.qpos[:T], traj.robot, contacts=contacts,
        foot_names=traj.foot_names,
    )  # fmt: skip


def record(robot_name: str, traj: RobotTrajectory) -> dict[str, np.ndarray]:
    """Run the closed loop over ``traj`` and record the controller's inputs and outputs."""
    robot = load_robot(robot_name)
    sm, ref, ctrl = controller_for(robot, traj)
    inputs: list[tuple[np.ndarray, ...]] = []
    step = ctrl.step

    def recording(k, qpos, qvel, touching):
        inputs.append((qpos.copy(), qvel.copy(), touching.copy()))
        return step(k, qpos, qvel, touching)

    ctrl.step = recording
    simulate(sm, robot, ref, log_every=1, controller=ctrl)
    qpos, qvel, touching = (np.array(x) for x in zip(*inputs))
    _, _, fresh = controller_for(robot, traj)
    tau, tau_exact = replay(fresh, qpos, qvel, touching)  # the closed loop's own torques
    out = {
        "robot": robot_name, "fps": traj.fps, "joint_names": np.array(traj.joint_names),
        "qpos": traj.qpos, "foot_names": np.array(traj.foot_names),
        "contacts": traj.contacts if traj.contacts is not None else np.zeros((0, 0), bool),
        "in_qpos": qpos, "in_qvel": qvel, "in_touching": touching,
        "tau": tau, "tau_exact": tau_exact,
    }  # fmt: skip
    for key in LOGGED:
        out[key] = getattr(fresh.log, key)[: len(qpos)]
    return out


def main(retargets: Path | None) -> None:
    """Rewrite every reference from its own stored trajectory, or, given ``retargets`` (the
    ``outputs`` of benchmarks/validate_bench.py's work directory), from ``r_<robot>/131_01``."""
    FIXTURES.mkdir(parents=True, exist_ok=True)
    for name, (robot_name, seconds) in CASES.items():
        path = FIXTURES / f"{name}.npz"
        if retargets is not None:
            src = retargets / f"r_{robot_name}" / "131_01" / "trajectory.npz"
            traj = trimmed(load_trajectory(src), seconds)
        else:
            with np.load(path) as z:
                traj = trajectory_of(z)
        np.savez_compressed(path, **record(robot_name, traj))
        print(f"wrote {path}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
