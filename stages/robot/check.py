"""Cross-checks of a robot's three kinematic models on random in-limit configurations.

Three independent implementations must agree on the same NAMED joint values:
Pinocchio (from the URDF), MuJoCo ``mj_kinematics`` (from the MJCF) and our CasADi tree
walk (from Pinocchio's tree, but with its own composition code). Jacobians are checked
against central finite differences on the configuration manifold (``pin.integrate``).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from stages.robot.model import Robot

#: Contract keys of ``runner robot check --json`` and their tolerances.
TOLERANCES: dict[str, float] = {
    "pinocchio_vs_mujoco_max_m": 1e-6,
    "casadi_vs_pinocchio_max_m": 1e-9,
    "jacobian_vs_fd_max": 1e-6,
}
#: Further agreements reported (and held to) beside the contract keys.
EXTRA_TOLERANCES: dict[str, float] = {
    "pinocchio_vs_mujoco_rot_max": 1e-5,  # max |R_pin - R_mj| element
    "casadi_vs_pinocchio_rot_max": 1e-9,
    "casadi_jacobian_vs_pinocchio_max": 1e-9,  # m/rad, joint columns
}


def random_configurations(robot: Robot, n: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """``n`` random base poses (position (n,3) m, quaternion wxyz (n,4)) and joints (n,nj).

    Joints are uniform within the (overridden) limits, so they are valid in every model.
    """
    rng = np.random.default_rng(seed)
    lim = robot.limits
    joints = rng.uniform(lim.lower_rad, lim.upper_rad, size=(n, robot.n_joints))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    base = rng.uniform(-1.0, 1.0, size=(n, 3))
    return base, quat, joints


def pinocchio_vs_mujoco(robot: Robot, base, quat, joints) -> tuple[float, float, int]:
    """Max position (m) and rotation-element differences over bodies in both models."""
    import mujoco

    from stages.robot.kinematics import kinematics

    kin, m = kinematics(robot), robot.mj_model
    d = mujoco.MjData(m)
    pin_bodies = set(robot.bodies)
    common = [b for b in range(1, m.nbody) if m.body(b).name in pin_bodies]
    fids = [kin.model.getFrameId(m.body(b).name) for b in common]
    dp = dr = 0.0
    for b_pos, b_quat, j in zip(base, quat, joints):
        d.qpos[:] = robot.qpos_mj(b_pos, b_quat, j)
        mujoco.mj_kinematics(m, d)
        data = kin.forward(robot.q_pin(b_pos, b_quat, j))
        P = np.stack([data.oMf[f].translation for f in fids])
        R = np.stack([data.oMf[f].rotation for f in fids])
        dp = max(dp, float(np.abs(P - d.xpos[common]).max()))
        dr = max(dr, float(np.abs(R - d.xmat[common].reshape(-1, 3, 3)).max()))
    return dp, dr, len(common)


def casadi_vs_pinocchio(robot: Robot, base, quat, joints) -> tuple[float, float, float]:
    """Max keypoint position / rotation and joint-column Jacobian differences."""
    from stages.robot.casadi_kin import casadi_kinematics
    from stages.robot.kinematics import kinematics

    ck, kin = casadi_kinematics(robot), kinematics(robot)
    K = len(robot.keypoint_names)
    dp = dr = dj = 0.0
    for b_pos, b_quat, j in zip(base, quat, joints):
        qc = ck.q_from(b_pos, b_quat, j)
        qp = robot.q_pin(b_pos, b_quat, j)
        pose = kin.keypoints(qp)
        P = np.array(ck.keypoint_positions(qc)).T  # (K, 3)
        Rc = np.array(ck.keypoint_rotations(qc)).reshape(3, K, 3).transpose(1, 0, 2)
        dp = max(dp, float(np.abs(P - pose.positions_m).max()))
        dr = max(dr, float(np.abs(Rc - pose.rotations).max()))
        Jc = np.array(ck.keypoint_jacobian(qc))[:, 7:]  # (3K, n) joint columns, config order
        for k, name in enumerate(robot.keypoint_names):
            Jp = kin.joint_columns(kin.keypoint_jacobian(qp, name))[:3]
            dj = max(dj, float(np.abs(Jc[3 * k : 3 * k + 3] - Jp).max()))
    return dp, dr, dj


def jacobian_vs_fd(robot: Robot, base, quat, joints, eps: float = 1e-6) -> float:
    """Max difference of Pinocchio keypoint Jacobians (6 x nv) and central differences."""
    import pinocchio as pin

    from stages.robot.kinematics import kinematics

    kin = kinematics(robot)
    model, nv = kin.model, kin.model.nv
    err = 0.0
    for b_pos, b_quat, j in zip(base, quat, joints):
        q = robot.q_pin(b_pos, b_quat, j)
        J = np.stack([kin.keypoint_jacobian(q, k) for k in robot.keypoint_names])  # (K, 6, nv)
        fd = np.zeros_like(J)
        for i in range(nv):
            dv = np.zeros(nv)
            dv[i] = eps
            plus = kin.keypoints(pin.integrate(model, q, dv))
            minus = kin.keypoints(pin.integrate(model, q, -dv))
            fd[:, :3, i] = (plus.positions_m - minus.positions_m) / (2 * eps)
            for k in range(len(robot.keypoint_names)):
                fd[k, 3:, i] = pin.log3(plus.rotations[k] @ minus.rotations[k].T) / (2 * eps)
        err = max(err, float(np.abs(J - fd).max()))
    return err


def urdf_mesh_report(robot: Robot) -> dict[str, Any]:
    """Mesh files the URDF names, and those a viewer cannot find from the URDF's folder.

    Pinocchio's kinematics never opens them, but the URDF that ``export_mcap`` publishes
    (and a Foxglove URDF layer given its file URL) resolves each ``filename`` relative to the
    URDF's folder: ``package://`` URIs and missing files leave the robot without meshes.
    """
    import xml.etree.ElementTree as ET

    urdf = robot.config.urdf_path
    names = sorted({el.attrib["filename"] for el in ET.parse(urdf).getroot().iter("mesh")
                    if "filename" in el.attrib})  # fmt: skip
    bad = [n for n in names if "://" in n or not (urdf.parent / n).is_file()]
    return {"referenced": len(names), "unresolvable": bad}


def run_checks(robot: Robot, n_configs: int = 100, seed: int = 0) -> dict[str, Any]:
    """All agreements for one robot, as the ``robot check --json`` object."""
    t0 = time.perf_counter()
    cfgs = random_configurations(robot, n_configs, seed)
    pm_p, pm_r, n_bodies = pinocchio_vs_mujoco(robot, *cfgs)
    cp_p, cp_r, cp_j = casadi_vs_pinocchio(robot, *cfgs)
    fd = jacobian_vs_fd(robot, *cfgs)
    out: dict[str, Any] = {
        "robot": robot.name,
        "n_joints": robot.n_joints,
        "pinocchio_vs_mujoco_max_m": pm_p,
        "casadi_vs_pinocchio_max_m": cp_p,
        "jacobian_vs_fd_max": fd,
        "pinocchio_vs_mujoco_rot_max": pm_r,
        "casadi_vs_pinocchio_rot_max": cp_r,
        "casadi_jacobian_vs_pinocchio_max": cp_j,
        "n_configurations": n_configs,
        "n_bodies_compared": n_bodies,
        "n_keypoints": len(robot.keypoint_names),
        "limit_overrides": sorted(robot.config.limits),
        "tolerances": {**TOLERANCES, **EXTRA_TOLERANCES},
    }
    failed = [k for k, tol in {**TOLERANCES, **EXTRA_TOLERANCES}.items() if not out[k] <= tol]
    out["failed"] = failed
    out["ok"] = not failed
    out["seconds"] = round(time.perf_counter() - t0, 3)
    return out
