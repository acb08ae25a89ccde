"""Quality metrics of a retargeted trajectory (definitions: docs/metrics.md).

Every retargeter (the NLP and the per-frame baselines) is scored by the same function on
its output ``qpos``, its keypoint targets and the human contacts, so the benchmark table
compares like with like.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stages.retarget.contacts import contact_phases
from stages.retarget.fidelity import fidelity
from stages.robot.collision import scan_contacts

#: Tolerances below which a bound is not counted as violated (solver round-off).
LIMIT_TOL_RAD = 1e-6
PENETRATION_FRAME_M = 0.01


def robot_keypoints(robot: Any, qpos: np.ndarray) -> np.ndarray:
    """(T, K, 3) robot keypoint positions of a trajectory, m (CasADi FK, vectorised)."""
    from stages.robot.casadi_kin import casadi_kinematics

    ck = casadi_kinematics(robot)
    out = np.asarray(ck.keypoint_positions_over(qpos.shape[0])(qpos.T))  # (3, K*T)
    return out.reshape(3, qpos.shape[0], -1).transpose(1, 2, 0)


def floor_penetration(robot: Any, qpos: np.ndarray) -> np.ndarray:
    """(T,) deepest penetration of any robot collision geometry into the floor, m (>= 0).

    MuJoCo's own collision detection on the robot's floor scene: every contact between a
    plane geom and a robot geom, depth = -dist.
    """
    return penetration_by_body(robot, qpos)[0]


def penetration_by_body(robot: Any, qpos: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Like ``floor_penetration``, plus the MuJoCo body of the deepest geom per frame ("" if none)."""
    scan = scan_contacts(robot, qpos)
    return scan.floor_depth_m, scan.floor_body


def self_collision_metrics(scan: Any) -> dict[str, Any]:
    """% of frames with a (non-excluded) self-contact, the deepest overlap (MuJoCo contact
    distance, m) and the frames in contact per body pair."""
    pairs: dict[str, int] = {}
    for frame in scan.self_pairs:
        for key in frame:
            pairs[key] = pairs.get(key, 0) + 1
    depth = max((-d for frame in scan.self_pairs for d in frame.values()), default=0.0)
    return {
        "self_collision_frames_pct": float(100.0 * np.mean([bool(f) for f in scan.self_pairs])),
        "self_collision_depth_max_m": float(max(depth, 0.0)),
        "self_collision_pairs_frames": dict(sorted(pairs.items(), key=lambda kv: -kv[1])),
    }


def motion_metrics(robot: Any, qpos: np.ndarray, fps: float) -> dict[str, float | int | str]:
    """The metrics that need no targets: limits, joint speed, floor penetration, jerk,
    self-collision.

    Used alone for trajectories without a human source (e.g. the official ``walk.csv``).
    """
    lim = robot.limits
    q = qpos[:, 7:]
    excess = np.maximum(q - lim.upper_rad, lim.lower_rad - q)
    speed = np.abs(np.diff(q, axis=0)) * fps if len(q) > 1 else np.zeros((0, q.shape[1]))
    ratio = speed / lim.velocity_rad_s if len(speed) else np.zeros((1, q.shape[1]))
    jerk = np.abs(np.diff(q, n=3, axis=0)) * fps**3 if len(q) > 3 else np.zeros(1)
    scan = scan_contacts(robot, qpos)
    depth = scan.floor_depth_m
    return {
        "frames": int(qpos.shape[0]),
        "limit_violations": int(np.sum(excess > LIMIT_TOL_RAD)),
        "limit_max_excess_rad": float(max(excess.max(), 0.0)),
        "velocity_violations": int(np.sum(ratio > 1.0 + 1e-6)),
        "max_joint_speed_rad_s": float(speed.max()) if len(speed) else 0.0,
        "max_joint_speed_ratio": float(ratio.max()),
        "max_joint_speed_joint": robot.joint_names[int(np.argmax(ratio.max(axis=0)))],
        "penetration_max_m": float(depth.max()),
        "penetration_frames_pct": float(100.0 * np.mean(depth > PENETRATION_FRAME_M)),
        "jerk_mean": float(jerk.mean()),
        **self_collision_metrics(scan),
    }


#: The ``dynamics`` stage's metrics every retarget output also reports (docs/metrics.md).
DYNAMICS_KEYS: tuple[str, ...] = ("zmp_outside_pct", "residual_force_mean_bw")


def dynamics_summary(
    robot: Any,
    qpos: np.ndarray,
    fps: float,
    schedule: tuple[np.ndarray, tuple[str, ...]],
    mu: float,
) -> dict[str, float]:
    """``DYNAMICS_KEYS`` of ``qpos`` with its stance schedule, by the ``dynamics`` stage's
    own code (``stages.robot.dynamics``), so both report the same numbers."""
    from stages.robot.dynamics import dynamics_metrics, inverse_dynamics

    if len(qpos) < 3:  # no accelerations: nothing to measure
        return {k: float("nan") for k in DYNAMICS_KEYS}
    dyn = inverse_dynamics(robot, qpos, fps, mu, schedule)
    m = dynamics_metrics(dyn, robot.joint_names)
    return {k: m[k] for k in DYNAMICS_KEYS}


def trajectory_metrics(
    robot: Any,
    qpos: np.ndarray,
    fps: float,
    targets_m: np.ndarray,
    contact: np.ndarray,
    human_m: np.ndarray | None = None,
) -> dict[str, Any]:
    """All metrics of ``docs/metrics.md`` except timing (added by the caller).

    ``human_m``: (T, K, 3) the human's own keypoints (``mapping.Targets.human_m``); when
    given, the fidelity metrics (``fidelity.py``: limb directions, foot lift) are added.
    """
    kp = robot_keypoints(robot, qpos)
    err = np.linalg.norm(kp - targets_m, axis=-1)
    names = list(robot.keypoint_names)
    slides, stance_speed = [], []
    for side, start, end in contact_phases(contact):
        xy = kp[start:end, names.index(("left_foot", "right_foot")[side]), :2]
        slides.append(float(np.max(np.linalg.norm(xy - xy[0], axis=-1))))
        if end - start > 1:
            stance_speed.append(np.linalg.norm(np.diff(xy, axis=0), axis=-1) * fps)
    speeds = np.concatenate(stance_speed) if stance_speed else np.zeros(1)
    return {
        **motion_metrics(robot, qpos, fps),
        "keypoint_err_mean_m": float(err.mean()),
        "keypoint_err_p95_m": float(np.percentile(err, 95)),
        "keypoint_err_max_m": float(err.max()),
        "stance_phases": len(slides),
        "stance_slide_max_m": float(max(slides)) if slides else 0.0,
        "stance_slide_mean_m": float(np.mean(slides)) if slides else 0.0,
        "stance_foot_speed_mean_m_s": float(speeds.mean()),
        **(fidelity(names, kp, human_m).metrics if human_m is not None else {}),
    }
