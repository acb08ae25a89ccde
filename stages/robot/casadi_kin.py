"""CasADi SX forward kinematics built by walking the Pinocchio model tree.

The PyPI ``pin`` wheel has no ``pinocchio.casadi``, so the retargeting NLP gets its
kinematics from here: every joint's fixed placement and axis is read from the Pinocchio
model (``tree.py``) and composed symbolically. SX keeps the graph flat and fast to
evaluate and differentiate; the results are exposed as ``casadi.Function`` objects, which
also accept MX arguments, so an NLP built on MX variables can call them directly.

Input layout ``q`` ``(7 + n,)``: base position (m), base quaternion **wxyz** (need not be
unit: the rotation is built scale-invariantly, so a drifting quaternion stays a rotation),
then joint angles (rad) in ``robot.joint_names`` (config) order.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from stages.robot.tree import read_tree

if TYPE_CHECKING:
    from stages.robot.model import Robot


def quat_wxyz_to_rotation(quat: ca.SX) -> ca.SX:
    """Rotation matrix of a quaternion wxyz, invariant to the quaternion's norm."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    s = w * w + x * x + y * y + z * z
    R = ca.vertcat(
        ca.horzcat(w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z),
    )
    return R / s


def _axis_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    K = ca.DM([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


class CasadiKinematics:
    """Symbolic FK of one robot.

    Attributes:
        q: the SX symbol ``(7 + n,)`` every expression depends on.
        joint_R, joint_p: world rotation ``(3, 3)`` / position ``(3,)`` SX of every
            Pinocchio joint frame (index = Pinocchio joint id; 0 is the world).
        keypoint_positions: Function ``q -> (3, K)`` m, columns in ``robot.keypoint_names``.
        keypoint_rotations: Function ``q -> (3, 3K)``: the K world rotations side by side.
        keypoint_jacobian: Function ``q -> (3K, 7+n)`` of the stacked keypoint positions.
        com: Function ``q -> (3,)`` whole-body centre of mass.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        n = robot.n_joints
        self.q = ca.SX.sym("q", 7 + n)
        model = robot.pin_model
        tree = read_tree(model)
        cfg_index = {name: i for i, name in enumerate(robot.joint_names)}
        Rs: list[ca.SX] = [ca.SX.eye(3)]
        ps: list[ca.SX] = [ca.SX.zeros(3)]
        for tj in tree:  # joint ids 1.. in order: Rs[k], ps[k] are joint k's pose
            R_parent, p_parent = Rs[tj.parent], ps[tj.parent]
            R0 = ca.mtimes(R_parent, ca.DM(tj.rotation))
            p0 = p_parent + ca.mtimes(R_parent, ca.DM(tj.translation_m))
            if tj.kind == "free":
                R_m = quat_wxyz_to_rotation(self.q[3:7])
                R, p = ca.mtimes(R0, R_m), p0 + ca.mtimes(R0, self.q[0:3])
            else:
                theta = self.q[7 + cfg_index[tj.name]]
                if tj.kind == "revolute":
                    R, p = ca.mtimes(R0, _axis_rotation(tj.axis, theta)), p0
                else:  # prismatic
                    R, p = R0, p0 + ca.mtimes(R0, ca.DM(tj.axis)) * theta
            Rs.append(R)
            ps.append(p)
        self.joint_R, self.joint_p = Rs, ps

        pos, rot = [], []
        for name in robot.keypoint_names:
            kp = robot.keypoints[name]
            R = Rs[kp.joint_id]
            pos.append(ps[kp.joint_id] + ca.mtimes(R, ca.DM(kp.offset_m)))
            rot.append(ca.mtimes(R, ca.DM(kp.rotation)))
        P = ca.horzcat(*pos)
        self.keypoint_positions = ca.Function("keypoint_positions", [self.q], [P], ["q"], ["p"])
        self.keypoint_rotations = ca.Function(
            "keypoint_rotations", [self.q], [ca.horzcat(*rot)], ["q"], ["R"]
        )
        P_flat = ca.reshape(P, -1, 1)  # column-major: keypoint k at rows 3k..3k+2
        self.keypoint_jacobian = ca.Function(
            "keypoint_jacobian", [self.q], [ca.jacobian(P_flat, self.q)], ["q"], ["J"]
        )
        mass = sum(model.inertias[j].mass for j in range(1, model.njoints))
        com = (
            sum(
                model.inertias[j].mass * (ps[j] + ca.mtimes(Rs[j], ca.DM(model.inertias[j].lever)))
                for j in range(1, model.njoints)
            )
            / mass
        )
        self.com = ca.Function("com", [self.q], [com], ["q"], ["com"])

    def body_pose(self, body: str) -> ca.Function:
        """Function ``q -> (p (3,), R (3, 3))`` of a body frame (any URDF link)."""
        import pinocchio as pin

        model = self.robot.pin_model
        frame = model.frames[model.getFrameId(body, pin.FrameType.BODY)]
        R, p = self.joint_R[frame.parentJoint], self.joint_p[frame.parentJoint]
        M = frame.placement
        return ca.Function(
            f"pose_{body}",
            [self.q],
            [p + ca.mtimes(R, ca.DM(M.translation)), ca.mtimes(R, ca.DM(M.rotation))],
            ["q"],
            ["p", "R"],
        )

    def q_from(self, base_pos_m, base_quat_wxyz, joints_rad) -> np.ndarray:
        """Numeric ``q`` in this module's layout."""
        return np.concatenate(
            [
                np.asarray(base_pos_m, float),
                np.asarray(base_quat_wxyz, float),
                np.asarray(joints_rad, float),
            ]
        )

    def keypoint_positions_over(self, n_frames: int) -> ca.Function:
        """``keypoint_positions`` over a trajectory: ``(7+n, T) -> (3, K*T)``, frame-major."""
        return self.keypoint_positions.map(n_frames)


def casadi_kinematics(robot: Robot) -> CasadiKinematics:
    """The (cached) CasADi kinematics of a robot; building takes tens of milliseconds."""
    return robot.derived(CasadiKinematics)
