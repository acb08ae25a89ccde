"""Pinocchio kinematics of a configured robot: FK of all frames, Jacobians, COM.

Inputs are the project's layouts (see ``model.py``): a base pose with quaternion **wxyz**
and joints in config order; Pinocchio's own ``q`` (xyzw, URDF order) never leaks out.
Jacobians are ``LOCAL_WORLD_ALIGNED``: rows are world-frame linear then angular velocity,
columns Pinocchio ``v`` = (base linear velocity in the BASE frame, base angular velocity
in the base frame, joint rates in Pinocchio order); ``joint_columns`` picks the joints.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from stages.robot.model import Robot

IDENTITY_WXYZ = np.array([1.0, 0.0, 0.0, 0.0])


class Pose(NamedTuple):
    """World pose of every keypoint: positions ``(K, 3)`` m and rotations ``(K, 3, 3)``."""

    positions_m: np.ndarray
    rotations: np.ndarray


class Kinematics:
    """Pinocchio FK for one robot; holds one ``pin.Data`` (not thread-safe, cheap to copy)."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.model = robot.pin_model
        self.data = self.model.createData()
        self._kp_joint = [int(robot.keypoints[k].joint_id) for k in robot.keypoint_names]
        self._kp_offset = np.stack([robot.keypoints[k].offset_m for k in robot.keypoint_names])
        self._kp_rot = np.stack([robot.keypoints[k].rotation for k in robot.keypoint_names])
        self._kp_frames = [self._keypoint_frame(k) for k in robot.keypoint_names]

    def _keypoint_frame(self, name: str) -> int:
        """Add (once) an operational frame for a keypoint so Pinocchio Jacobians apply."""
        kp = self.robot.keypoints[name]
        fname = f"keypoint:{name}"
        if self.model.existFrame(fname):
            return self.model.getFrameId(fname)
        placement = pin.SE3(kp.rotation, kp.offset_m)
        parent_frame = self.model.getFrameId(kp.moving_body, pin.FrameType.BODY)
        fid = self.model.addFrame(
            pin.Frame(fname, kp.joint_id, parent_frame, placement, pin.FrameType.OP_FRAME)
        )
        self.data = self.model.createData()
        return fid

    def q(
        self, joints_rad: np.ndarray, base_pos_m=(0.0, 0.0, 0.0), base_quat_wxyz=IDENTITY_WXYZ
    ) -> np.ndarray:
        """Pinocchio ``q`` for config-order joints and a base pose (wxyz)."""
        return self.robot.q_pin(base_pos_m, base_quat_wxyz, joints_rad)

    def forward(self, q: np.ndarray) -> pin.Data:
        """Run FK of all joints and frames for a Pinocchio ``q``; returns the data."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data

    def frame_positions(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World position (m) of every body frame (URDF link) for a Pinocchio ``q``."""
        self.forward(q)
        return {
            f.name: self.data.oMf[i].translation.copy()
            for i, f in enumerate(self.model.frames)
            if f.type == pin.FrameType.BODY
        }

    def frame_pose(self, q: np.ndarray, frame: str) -> pin.SE3:
        """World pose of a named frame (body or keypoint frame ``keypoint:<name>``)."""
        self.forward(q)
        return self.data.oMf[self.model.getFrameId(frame)].copy()

    def keypoints(self, q: np.ndarray) -> Pose:
        """World keypoint positions and rotations, in ``robot.keypoint_names`` order."""
        pin.forwardKinematics(self.model, self.data, q)
        R = np.stack([self.data.oMi[j].rotation for j in self._kp_joint])  # (K, 3, 3)
        p = np.stack([self.data.oMi[j].translation for j in self._kp_joint])  # (K, 3)
        pos = p + np.einsum("kij,kj->ki", R, self._kp_offset)
        return Pose(pos, R @ self._kp_rot)

    def keypoint_jacobian(self, q: np.ndarray, name: str) -> np.ndarray:
        """``(6, nv)`` LOCAL_WORLD_ALIGNED Jacobian of a keypoint (at its offset point)."""
        fid = self._kp_frames[self.robot.keypoint_names.index(name)]
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """``(6, nv)`` LOCAL_WORLD_ALIGNED Jacobian of a named frame's origin."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(
            self.model, self.data, self.model.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED
        )

    def joint_columns(self, J: np.ndarray) -> np.ndarray:
        """The joint columns ``(rows, n)`` of a Jacobian, in config order."""
        return J[:, self.robot.pin_v_index]

    def com(self, q: np.ndarray) -> np.ndarray:
        """Whole-body centre of mass (m, world)."""
        return pin.centerOfMass(self.model, self.data, q).copy()

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``(3, nv)`` Jacobian of the centre of mass."""
        return pin.jacobianCenterOfMass(self.model, self.data, q).copy()

    @property
    def total_mass_kg(self) -> float:
        return float(pin.computeTotalMass(self.model))


def kinematics(robot: Robot) -> Kinematics:
    """A shared ``Kinematics`` of a robot (one per Robot object)."""
    return robot.derived(Kinematics)


def relative_point_jacobian(
    robot: Robot, joints_rad: np.ndarray, base: str, end: str
) -> np.ndarray:
    """``(3, n)`` Jacobian of keypoint ``end`` in the frame of keypoint ``base``'s body.

    Expressed in the base body's axes, columns in config order: joints above the base body
    (waist, the other limbs) give zero columns, so this isolates the limb.
    """
    kin = kinematics(robot)
    q = kin.q(joints_rad)
    J_end = kin.joint_columns(kin.keypoint_jacobian(q, end))  # (6, n) world
    J_base = kin.joint_columns(kin.keypoint_jacobian(q, base))
    pose = kin.keypoints(q)
    ib, ie = robot.keypoint_names.index(base), robot.keypoint_names.index(end)
    r = pose.positions_m[ie] - pose.positions_m[ib]
    # velocity of the end point relative to a point fixed to the base body at its position
    v_rel = J_end[:3] - J_base[:3] - np.cross(J_base[3:].T, r).T
    return pose.rotations[ib].T @ v_rel


def moving_joints(
    robot: Robot, base_keypoint: str, end_keypoint: str, n_samples: int = 16
) -> tuple[str, ...]:
    """Joints on the path between two keypoints that actually move the end point.

    A joint whose axis passes through the end point (a wrist roll at the wrist centre) is
    on the path but does not move it; sampling it would only multiply the work. The test is
    numeric: the end point's Jacobian column, relative to the base body, over random
    in-limit configurations.
    """
    path = robot.path_joints(
        robot.keypoints[base_keypoint].moving_body, robot.keypoints[end_keypoint].moving_body
    )
    rng = np.random.default_rng(0)
    lim = robot.limits
    norms = np.zeros(len(path))
    idx = [robot.joint_index(j) for j in path]
    for _ in range(n_samples):
        joints = rng.uniform(lim.lower_rad, lim.upper_rad)
        J = relative_point_jacobian(robot, joints, base_keypoint, end_keypoint)  # (3, n)
        norms = np.maximum(norms, np.linalg.norm(J[:, idx], axis=0))
    return tuple(j for j, nrm in zip(path, norms) if nrm > 1e-9)
