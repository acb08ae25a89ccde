"""The ``dynamics`` stage: is a robot trajectory dynamically possible?

Input: any stage writing ``trajectory.npz`` (retarget and its baselines, keyframes, a
JointState ingest). One task per item. Outputs in ``outputs/<stage>/<item>/``:
``metrics.json`` (docs/dynamics.md defines every key), ``dynamics.npz`` (per-frame
wrenches, contact forces, ZMP, torques, contact state) and ``dynamics.png`` (over time,
contact phases shaded).
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from runner.stage import Inputs, Params
from stages.trajectory_input import TrajectoryStage


class DynamicsParams(Params):
    """Params of ``dynamics``."""

    mu: float = Field(default=0.8, gt=0.0)  # friction coefficient of the floor
    robot: str = ""  # robot name or robot.yaml path; "" = the trajectory's own ``robot``
    plots: bool = True


class DynamicsStage(TrajectoryStage):
    """RNEA + a contact-force QP per frame: the residual base wrench, ZMP, joint torques."""

    name = "dynamics"
    version = "1"
    Params = DynamicsParams
    outputs = ("metrics.json", "dynamics.npz", "dynamics.png")
    libraries = ("numpy", "pin", "proxsuite", "matplotlib", "pyyaml")

    def run(self, inputs: Inputs, params: DynamicsParams, out_dir: Path) -> None:
        import numpy as np

        from runner.errors import StageError
        from stages.metrics_json import write_metrics
        from stages.robot.dynamics import dynamics_metrics, inverse_dynamics
        from stages.trajectory_input import trajectory_for_robot

        traj, robot, missing, path = trajectory_for_robot(inputs, params.robot, self.name)
        if traj.n_frames < 3:
            raise StageError(f"{path}: {traj.n_frames} frames; dynamics needs at least 3")
        schedule = (traj.contacts, traj.foot_names) if traj.contacts is not None else None
        try:
            dyn = inverse_dynamics(robot, traj.qpos, traj.fps, params.mu, schedule, str(path))
        except ValueError as exc:  # a stance schedule naming feet the robot lacks
            raise StageError(str(exc)) from None

        metrics = {
            "item": inputs.item,
            "robot": robot.name,
            "trajectory_fps": traj.fps,
            "base_known": traj.base_known,
            "joints_missing_from_trajectory": missing,
        }
        metrics.update(dynamics_metrics(dyn, robot.joint_names))
        files = ["metrics.json", "dynamics.npz"]
        np.savez_compressed(
            out_dir / "dynamics.npz",
            t_s=dyn.t_s,
            joint_names=np.array(robot.joint_names),
            foot_names=np.array(dyn.contacts.foot_names),
            foot_contact=dyn.contacts.foot,
            point_contact=dyn.contacts.point,
            point_foot=dyn.contacts.point_foot,
            com_m=dyn.com_m,
            needed_wrench=dyn.needed_wrench,
            residual_wrench=dyn.residual_wrench,
            contact_force_n=dyn.contact_force_n,
            zmp_m=dyn.zmp_m,
            zmp_outside_m=dyn.zmp_outside_m,
            joint_torque_nm=dyn.joint_torque_nm,
            torque_limit_nm=dyn.torque_limit_nm,
            friction_use=dyn.friction_use,
            qp_ok=dyn.qp_ok,
        )
        if params.plots:
            from stages.dynamics.plots import plot_dynamics

            files.append(
                plot_dynamics(dyn, out_dir / "dynamics.png", f"{robot.name}: {inputs.item}")
            )
        metrics["files"] = files
        write_metrics(out_dir / "metrics.json", metrics)
