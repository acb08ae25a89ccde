"""Per-frame differential IK with mink (the formulation of GMR, loong_retarget and seed 5.4).

Each frame: one QP step (``iterations``; more steps multiply the velocity bound, since
mink bounds each step's velocity)  (mink ``solve_ik``, DAQP) from the previous frame's
configuration toward the same keypoint targets as the NLP (``FrameTask`` on a site at each
keypoint: position for all, orientation for the pelvis, chest and feet), with mink's
configuration (joint position) and velocity limits. No ground, stance or smoothness terms:
this is the baseline the whole-trajectory NLP is compared with.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np

from stages.retarget.mapping import ORIENTED, Targets


class MinkResult(NamedTuple):
    qpos: np.ndarray  # (T, 7 + n), config joint order
    seconds: float  # wall time of the IK loop
    cpu_seconds: float = 0.0  # this process's CPU time of the IK loop


def keypoint_model(robot: Any) -> Any:
    """The robot's MuJoCo scene with one site per keypoint (``kp_<name>``)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(robot.config.mjcf_path))
    for name in robot.keypoint_names:
        kp = robot.keypoints[name]
        spec.body(kp.moving_body).add_site(name=f"kp_{name}", pos=np.asarray(kp.offset_m, float))
    model = spec.compile()
    lim = robot.limits  # write the config's limit overrides into the model
    for i, jn in enumerate(robot.joint_names):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)
        model.jnt_range[jid] = [lim.lower_rad[i], lim.upper_rad[i]]
        model.jnt_limited[jid] = 1
    return model


def retarget_mink(
    robot: Any,
    targets: Targets,
    q0: np.ndarray,
    iterations: int = 1,
    position_cost: float = 1.0,
    orientation_cost: float = 0.1,
    damping: float = 1e-3,
) -> MinkResult:
    """Track ``targets`` frame by frame from ``q0`` (7 + n, config order); one QP per iteration."""
    import mink
    import mujoco

    model = keypoint_model(robot)
    cfg = mink.Configuration(model)
    names = list(robot.keypoint_names)
    tasks = {
        k: mink.FrameTask(
            f"kp_{k}",
            "site",
            position_cost=position_cost,
            orientation_cost=orientation_cost if k in ORIENTED else 0.0,
        )  # fmt: skip
        for k in names
    }
    lim = robot.limits
    vel = {jn: float(min(v, 1e3)) for jn, v in zip(robot.joint_names, lim.velocity_rad_s)}
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, vel)]
    mj_idx = np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)]
                       for jn in robot.joint_names])  # fmt: skip
    free = int(model.jnt_qposadr[0])
    q = np.array(model.qpos0)
    q[free : free + 7] = q0[:7]
    q[mj_idx] = q0[7:]
    cfg.update(q)
    dt = 1.0 / targets.fps
    out = np.empty((targets.positions_m.shape[0], 7 + robot.n_joints))
    tic, cpu = time.perf_counter(), time.process_time()
    for t in range(out.shape[0]):
        for k, task in tasks.items():
            R = targets.rotations[t, ORIENTED.index(k)] if k in ORIENTED else np.eye(3)
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R),
                                                                   targets.positions_m[t, names.index(k)]))  # fmt: skip
        # Frame 0 converges without velocity limits (no start-up transient in the scores).
        for _ in range(iterations if t > 0 else 50):
            v = mink.solve_ik(cfg, list(tasks.values()), dt, "daqp", damping=damping,
                              limits=limits if t > 0 else limits[:1])  # fmt: skip
            cfg.integrate_inplace(v, dt)
        out[t, :7] = cfg.q[free : free + 7]
        out[t, 7:] = cfg.q[mj_idx]
    return MinkResult(out, time.perf_counter() - tic, time.process_time() - cpu)
