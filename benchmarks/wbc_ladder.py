"""Benchmark: the whole-body controller's bottom-up ladder on both robots, from a reference
that is easy by construction to the shipped walks' ingredients: standing in a crouch, a
weight shift onto one foot and back (feet planted), a step in place (3 cm lift) and a step
forward (8 cm). Each rung is a kinematic reference built here (damped least squares on the
legs with Pinocchio: soles flat on the floor or on their swing path to 1e-5 m, the COM put
over its target by moving the base), validated in free mode with ``controller: wbc`` like
any trajectory (``benchmarks/shipped_clips.validate_free``).

    OMP_NUM_THREADS=1 python benchmarks/wbc_ladder.py [--robots unitree_g1] [--json out.json]

Prints one row per robot and rung (survived, passed, keypoint error, planned stance steps
without contact) and writes them as JSON (default ``benchmarks/wbc_ladder.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from shipped_clips import REPO, ROBOTS, validate_free  # noqa: E402

if TYPE_CHECKING:
    from stages.robot import Robot
    from stages.trajectory import RobotTrajectory

#: rung -> single_step_trajectory keyword arguments
RUNGS: dict[str, dict] = {
    "crouch": {"shift_to": 0.0, "lift_m": 0.0, "step_m": 0.0},
    "weight shift": {"lift_m": 0.0, "step_m": 0.0},
    "step in place": {"lift_m": 0.03, "step_m": 0.0},
    "step forward": {"lift_m": 0.05, "step_m": 0.08},
}


def _smooth(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)


def single_step_trajectory(
    robot: Robot,
    swing: str = "left",
    step_m: float = 0.08,
    lift_m: float = 0.05,
    fps: float = 50.0,
    shift_s: float = 1.0,
    swing_s: float = 0.8,
    crouch_m: float = 0.05,
    shift_to: float = 1.0,
) -> RobotTrajectory:
    """Stand 0.3 s (base ``crouch_m`` below the rest pose's standing height), move the COM
    over the stance foot (``shift_to`` of the way, over ``shift_s``), swing ``swing``'s foot
    ``step_m`` forward with a ``lift_m`` sine bump (``swing_s``), move the COM back to
    between the feet (``shift_s``), stand 0.5 s. Quintic (C2) profiles throughout."""
    import pinocchio as pin

    from stages.trajectory import RobotTrajectory
    from stages.validate.placement import floor_base_height_m

    model, data = robot.pin_model, robot.pin_model.createData()
    joints = robot.rest_pose.copy()
    z0 = floor_base_height_m(robot, joints)
    q = robot.q_pin((0.0, 0.0, z0), (1.0, 0.0, 0.0, 0.0), joints)
    sides = list(robot.config.feet)
    frames = [model.getFrameId(robot.config.feet[s].body, pin.FrameType.BODY) for s in sides]
    pin.framesForwardKinematics(model, data, q)
    feet0 = [data.oMf[f].copy() for f in frames]
    q[2] -= crouch_m  # knees bent: the legs reach the soles with the base over one foot
    for name in robot.joint_names:  # start the knees bent the way their limits allow
        if "knee" in name.lower():
            j = model.getJointId(name)
            iq = model.joints[j].idx_q
            q[iq] += 0.5 * np.sign(model.upperPositionLimit[iq] + model.lowerPositionLimit[iq])
    pin.centerOfMass(model, data, q)
    com0 = data.com[0].copy()
    sw, st = sides.index(swing), 1 - sides.index(swing)
    mid = 0.5 * (feet0[0].translation + feet0[1].translation)
    over = feet0[st].translation[:2] + (com0[:2] - mid[:2])  # the COM over the stance foot
    stance_xy = com0[:2] + shift_to * (over - com0[:2])
    t_shift1, t_swing = 0.3, 0.3 + shift_s
    t_shift2, t_end = t_swing + swing_s, t_swing + swing_s + shift_s + 0.5
    t = np.arange(int(round(t_end * fps)) + 1) / fps
    a1, a2 = _smooth((t - t_shift1) / shift_s), _smooth((t - t_shift2) / shift_s)
    s = _smooth((t - t_swing) / swing_s)
    bump = lift_m * np.sin(np.pi * np.clip((t - t_swing) / swing_s, 0.0, 1.0))
    landed_mid = mid[:2] + np.array([0.5 * step_m, 0.0])
    # the two legs' joints only (the chains from the base to each foot): waist and arms
    # keep the rest pose
    legs = sorted({j for f in frames for j in model.supports[model.frames[f].parentJoint]} - {0, 1})
    leg_v = np.array([model.joints[j].idx_v for j in legs])
    lower, upper = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    qpos = np.zeros((len(t), 7 + robot.n_joints))
    for i in range(len(t)):
        goal_com = (1 - a1[i]) * com0[:2] + a1[i] * stance_xy
        goal_com = (1 - a2[i]) * goal_com + a2[i] * (landed_mid + (com0[:2] - mid[:2]))
        targets = [feet0[0].copy(), feet0[1].copy()]
        targets[sw].translation = feet0[sw].translation + np.array([step_m * s[i], 0.0, bump[i]])
        # base over the COM goal, legs to the soles (base fixed), until both hold at the
        # same q: the foot error is measured after the last COM shift, so no frame keeps
        # a partly converged shift (which alternated from frame to frame: a zig-zag at
        # half the frame rate in the base and legs, ~2 m/s^2 of COM acceleration)
        for _ in range(200):
            pin.framesForwardKinematics(model, data, q)
            err, jac = [], []
            for f, goal in zip(frames, targets):
                err.append(pin.log6(data.oMf[f].actInv(goal)).vector)
                J = pin.computeFrameJacobian(model, data, q, f, pin.ReferenceFrame.LOCAL)
                jac.append(J[:, leg_v])
            e, J = np.concatenate(err), np.vstack(jac)
            com = pin.centerOfMass(model, data, q)
            shift = goal_com - com[:2]
            if np.abs(e).max() < 1e-9 and np.abs(shift).max() < 1e-9:
                break
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(len(e)), e)
            dq *= min(1.0, 0.1 / max(np.abs(dq).max(), 1e-12))  # no jump across a singularity
            v = np.zeros(model.nv)
            v[leg_v] = dq
            q = pin.integrate(model, q, v)
            q[7:] = np.clip(q[7:], lower, upper)  # a knee bends the way its limits allow
            com = pin.centerOfMass(model, data, q)
            q[:2] += goal_com - com[:2]
        assert np.abs(e).max() < 1e-5, f"single-step IK did not converge at frame {i}"
        assert np.abs(shift).max() < 1e-5, f"single-step COM did not converge at frame {i}"
        qpos[i, :3] = q[:3]
        qpos[i, 3] = q[6]
        qpos[i, 4:7] = q[3:6]
        qpos[i, 7:] = q[robot.pin_q_index]
    return RobotTrajectory(
        fps=fps,
        joint_names=robot.joint_names,
        qpos=qpos,
        robot=robot.name,
        base_body=robot.config.base_body,
        provenance={"source": "benchmarks/wbc_ladder.py", "swing": swing, "step_m": step_m},
    )


def main() -> None:
    from stages.robot import load_robot

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS))
    ap.add_argument("--json", type=Path, default=REPO / "benchmarks/wbc_ladder.json")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.robots:
            robot = load_robot(name)
            for rung, kw in RUNGS.items():
                traj = single_step_trajectory(robot, **kw)
                m = validate_free(traj, "wbc", Path(tmp))
                rows.append(
                    {
                        "robot": name,
                        "rung": rung,
                        "seconds": round((traj.n_frames - 1) / traj.fps, 2),
                        "survived_s": m["survived_s"],
                        "passed": m["passed"],
                        "keypoint_err_root_rel_m": m["keypoint_err_root_rel_m"],
                        "wbc_stance_planned_not_touching_pct": m[
                            "wbc_stance_planned_not_touching_pct"
                        ],
                        "wbc_com_err_mean_m": m["wbc_com_err_mean_m"],
                        "base_drift_m": m["base_drift_m"],
                    }
                )
                r = rows[-1]
                print(f"{name:10s} {rung:14s} {'PASS' if r['passed'] else 'fail'} survived"
                      f" {r['survived_s']:5.2f}/{r['seconds']:.2f} s kp {r['keypoint_err_root_rel_m']:.3f} m"
                      f" planned-not-touching {r['wbc_stance_planned_not_touching_pct']:.0f} %", flush=True)  # fmt: skip
    args.json.write_text(json.dumps({"rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
