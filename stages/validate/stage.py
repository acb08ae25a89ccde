"""The ``validate`` stage: does a robot trajectory survive physics?

Input: any stage writing ``trajectory.npz`` (``stages.trajectory``): retargeting, keyframe
design, or a JointState bag ingest. One task per item. Outputs in
``outputs/validate/<item>/``: ``metrics.json`` (docs/validation.md defines every key),
``sim_log.npz`` (the logged simulated and reference states and torques), the plots
``tracking.png``, ``base_height.png``, ``torques.png`` (``plots: true``), and with
``render: true`` ``video.mp4`` and ``contact_sheet.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from runner.stage import Inputs, Params
from stages.trajectory_input import TrajectoryStage


class ValidateParams(Params):
    """Params of ``validate``."""

    mode: Literal["free", "assisted", "fixed"] = "free"
    # pd: joint PD servos (the seed's); wbc: whole-body controller (task-space inverse dynamics)
    controller: Literal["pd", "wbc"] = "pd"
    mu: float = Field(default=0.8, gt=0.0)  # wbc: floor friction coefficient the QP assumes
    # passed = no fall and mean root-relative keypoint error below this (m)
    pass_keypoint_err_m: float = Field(default=0.05, gt=0.0)
    robot: str = ""  # robot name or robot.yaml path; "" = the trajectory's own ``robot``
    gains: Literal["config", "seed"] = "config"  # robot.yaml pd_gains, or seed Kp 0.5 Kd 0.3
    stiffness_floor: float = Field(default=4.0, ge=0.0)  # config gains >= f * gravity stiffness
    interpolation: Literal["linear", "cubic"] = "cubic"
    duration_s: float | None = Field(default=None, gt=0.0)  # default: the trajectory length
    log_hz: float = Field(default=200.0, gt=0.0)  # logging rate of the metrics (<= sim rate)
    fall_height_drop_m: float = Field(default=0.3, gt=0.0)
    fall_tilt_rad: float = Field(default=1.0, gt=0.0)
    stop_on_fall: bool = True  # end the simulation at the fall: later seconds mean nothing
    assist_freq_hz: float = Field(default=3.0, gt=0.0)  # assisted: base spring bandwidth
    integrator: Literal["implicitfast", "euler"] = "implicitfast"
    # simulation = controller step (s); null = the MJCF's <option timestep> (Qinglong 1 ms)
    timestep_s: float | None = Field(default=0.002, gt=0.0, le=0.01)
    plots: bool = True
    render: bool | list[str] = False  # true: every item; a list: only these item ids
    ghost: bool = True  # draw the reference beside the robot in the video
    video_fps: float = Field(default=25.0, gt=0.0)
    video_width: int = Field(default=480, ge=64)
    video_height: int = Field(default=352, ge=64)
    contact_sheet_frames: int = Field(default=8, ge=1, le=32)

    @model_validator(mode="after")
    def _wbc_needs_a_floating_base(self) -> ValidateParams:
        if self.controller == "wbc" and self.mode == "fixed":
            raise ValueError(
                "controller: wbc balances a floating base; use mode: free or assisted"
                " (or controller: pd with mode: fixed)"
            )
        return self


class ValidateStage(TrajectoryStage):
    """Track the trajectory with joint PD in MuJoCo (free / assisted / fixed base)."""

    name = "validate"
    version = "2"
    Params = ValidateParams
    outputs = (
        "metrics.json",
        "sim_log.npz",
        "tracking.png",
        "base_height.png",
        "torques.png",
        "video.mp4",
        "contact_sheet.png",
    )
    libraries = (
        "numpy",
        "scipy",
        "mujoco",
        "pin",
        "daqp",
        "matplotlib",
        "imageio-ffmpeg",
        "pyyaml",
    )

    def run(self, inputs: Inputs, params: ValidateParams, out_dir: Path) -> None:
        import dataclasses

        import numpy as np

        from runner.errors import StageError
        from stages.metrics_json import write_metrics
        from stages.trajectory_input import trajectory_for_robot
        from stages.validate.gains import validation_gains
        from stages.validate.metrics import compute_metrics
        from stages.validate.reference import sample_reference
        from stages.validate.sim import SimModelError, build_model, simulate

        traj, robot, missing, path = trajectory_for_robot(inputs, params.robot, self.name)

        from stages.validate.placement import floor_base_height_m

        if not traj.base_known:  # e.g. a JointState bag: stand the robot where it is
            z = floor_base_height_m(robot, traj.joints_rad[0])
            qpos = traj.qpos.copy()
            qpos[:, :3] = (0.0, 0.0, z)
            qpos[:, 3:7] = (1.0, 0.0, 0.0, 0.0)
            traj = dataclasses.replace(traj, qpos=qpos)

        q0 = traj.qpos[0]
        wbc = params.controller == "wbc"
        gains = validation_gains(
            robot,
            params.gains,
            params.stiffness_floor if params.mode != "fixed" else 0.0,
            q0[:3],
            q0[3:7],
            q0[7:],
        )
        try:
            sm = build_model(
                robot,
                params.mode,
                gains.kp * 0.0 if wbc else gains.kp,  # wbc: the servos pass torques through
                gains.kd * 0.0 if wbc else gains.kd,
                q0[:3],
                q0[3:7],
                params.integrator,
                params.timestep_s,
            )
        except SimModelError as exc:
            raise StageError(str(exc)) from None
        dt = float(sm.model.opt.timestep)
        ref = sample_reference(traj, dt, params.duration_s, params.interpolation)
        log_every = max(1, int(round(1.0 / (params.log_hz * dt))))
        stop = (params.fall_height_drop_m, params.fall_tilt_rad) if params.stop_on_fall else None
        controller = whole_body_controller(robot, traj, sm, ref, params, path) if wbc else None
        log = simulate(
            sm,
            robot,
            ref,
            log_every=log_every,
            assist_freq_hz=params.assist_freq_hz,
            stop_on_fall=stop,
            controller=controller,
        )
        ref_log = ref.at(log.step_index)

        metrics = {
            "item": inputs.item,
            "robot": robot.name,
            "trajectory_fps": traj.fps,
            "trajectory_frames": traj.n_frames,
            "base_known": traj.base_known,
            "joints_missing_from_trajectory": missing,
            "controller": params.controller,
            "gains": "none (wbc torques)" if wbc else gains.source,
            "gains_raised_kp": {} if wbc else gains.raised,
            "interpolation": params.interpolation,
            "integrator": params.integrator,
            "mjcf_actuators": {
                k: sm.mjcf_actuators.count(k) for k in sorted(set(sm.mjcf_actuators))
            },
        }
        metrics.update(
            compute_metrics(
                robot, sm, log, ref_log, params.fall_height_drop_m, params.fall_tilt_rad
            )
        )
        metrics.update(_verdict(metrics, params.pass_keypoint_err_m))
        if controller is not None:
            from stages.validate.wbc import wbc_metrics

            metrics.update(wbc_metrics(controller, log.n_steps))
        files = ["metrics.json", "sim_log.npz"]
        np.savez_compressed(
            out_dir / "sim_log.npz",
            t_s=log.t_s,
            joint_names=np.array(robot.joint_names),
            base_pos_m=log.base_pos_m,
            base_quat_wxyz=log.base_quat_wxyz,
            joints_rad=log.joints_rad,
            torque_nm=log.torque_nm,
            torque_limit_nm=sm.torque_limit_nm,
            ref_base_pos_m=ref_log.base_pos_m,
            ref_base_quat_wxyz=ref_log.base_quat_wxyz,
            ref_joints_rad=ref_log.joints_rad,
            assist_force_n=log.assist_force_n,
            assist_torque_nm=log.assist_torque_nm,
            foot_contact=log.foot_contact,
            kp=sm.kp,
            kd=sm.kd,
        )
        if params.plots:
            from stages.validate.plots import plot_run

            files += plot_run(robot, sm, log, ref_log, out_dir)
        if params.render is True or (
            isinstance(params.render, list) and inputs.item in params.render
        ):
            from stages.validate.render import egl_available, render_run

            why = egl_available()
            if why is not None:
                raise StageError(
                    f"item {inputs.item}: render: true needs headless OpenGL (EGL): {why};"
                    " install Mesa EGL (libegl1) or set render: false"
                )
            files += render_run(
                robot,
                sm,
                log,
                ref_log,
                out_dir,
                fps=params.video_fps,
                width=params.video_width,
                height=params.video_height,
                ghost=params.ghost,
                sheet_frames=params.contact_sheet_frames,
            )
        metrics["files"] = files
        write_metrics(out_dir / "metrics.json", metrics)


def whole_body_controller(robot, traj, sm, ref, params: ValidateParams, path: Path):
    """The ``wbc`` controller for this run: its model, the reference's task targets and
    the stance schedule (the trajectory's ``contacts``, else detected from its soles)."""
    from runner.errors import StageError
    from stages.robot.dynamics import contact_state, pin_configurations
    from stages.validate.wbc import WbcController, controller_model, reference_targets

    schedule = (traj.contacts, traj.foot_names) if traj.contacts is not None else None
    try:
        contacts, _ = contact_state(
            robot, pin_configurations(robot, traj.qpos), traj.fps, schedule, str(path)
        )
    except ValueError as exc:  # a stance schedule naming feet the robot lacks
        raise StageError(str(exc)) from None
    frames = controller_model(robot, sm.model, sm.torque_limit_nm)
    targets = reference_targets(robot, frames, ref, contacts.foot, traj.fps)
    return WbcController(robot, frames, targets, sm, params.mu)


def _verdict(metrics: dict, keypoint_threshold_m: float) -> dict:
    """``survived_s`` and ``passed``: no fall for the whole duration and the mean
    root-relative keypoint error under the threshold (standing still is no pass)."""
    fell = bool(metrics["fell"])
    survived = metrics["fall_time_s"] if fell else metrics["simulated_s"]
    return {
        "survived_s": survived,
        "pass_keypoint_err_m": keypoint_threshold_m,
        "passed": (not fell) and metrics["keypoint_err_root_rel_m"] < keypoint_threshold_m,
    }
