"""Whole-body controller for ``validate`` (``controller: wbc``): task-space inverse dynamics.

Every control step one QP (solved to its exact optimum by ``wbc_qp.py``) over the
joint-space accelerations ``qdd`` (``nv``) and one 6-D contact wrench per foot ``w_f``
(force and moment at the sole centre, foot axes) -- the formulation of TSID (Del Prete et
al.), which does not install here (docs/validation.md says why):

* **equality**: the floating base's six rows of ``M qdd + h = S^T tau + J_c^T w``, i.e.
  ``M_b qdd + h_b = J_c,b^T w`` (the base is unactuated);
* **inequalities**: joint torques ``tau = M_j qdd + h_j - J_c,j^T w`` inside the torque
  limits; per foot ``f_z >= 0``, the inscribed friction pyramid ``|f_x|, |f_y| <= mu /
  sqrt 2 f_z``, the centre of pressure inside the sole's rectangle and a yaw-moment bound;
  a foot not in stance has ``f_z <= 0`` and so a zero wrench;
* **cost**, weighted least squares of task accelerations against PD references:
  stance-foot contacts (zero acceleration), centre of mass, angular momentum,
  base orientation, swing feet (6-D), hands (3-D), joint posture tracking the reference,
  and a small wrench regularisation.

Gains come from one bandwidth per task (``Kp = w^2``, ``Kd = 2 w``: critically damped),
ordered swing foot > posture > hands > base orientation > COM; the weights rank
the tasks. They are the same for every robot and clip (docs/validation.md).

Inputs per step are what a robot has: joint positions and velocities, base pose and
velocity, and per-foot contact switches. The reference's stance schedule (the trajectory's
``contacts`` or, without one, the soles' heights and speeds: ``stages.robot.dynamics``)
says which feet should be in stance; a foot is a stance foot when it should be *and* its
switch reports contact. A foot that should be down but is not yet aims 2 cm below the
floor, so it lands. World-frame targets (feet, hands, the DCM plan) move with the
stance feet: they are shifted by the low-passed horizontal offset between the stance feet
and their reference positions, so a robot that stepped a little off its reference keeps
balancing about where its feet are.

Balance (``balance.py``): the COM task's horizontal acceleration is the linear inverted
pendulum's about a commanded ZMP, the one that drives the measured DCM to a feasible DCM
plan of the reference, clamped into the stance feet's soles where the ankle torques can
hold the body weight; its height tracks the reference COM's.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from stages.robot.dynamics import (
    CONTACT_HEIGHT_M,
    GRAVITY_M_S2,
    closest_point_in_polygon,
    convex_hull,
)
from stages.validate.balance import (
    COMMAND_MARGIN_FRACTION,
    DcmPlan,
    ankle_cop_limits,
    dcm_plan,
    dcm_zmp_command,
    shrunk_sole_corners,
)
from stages.validate.wbc_qp import QP_SOLVER

if TYPE_CHECKING:
    from stages.robot import Robot
    from stages.validate.reference import Reference

# Bandwidths (Hz) of the task PD references; Kp = (2 pi f)^2, Kd = 2 (2 pi f).
# The stance feet get no feedback (their acceleration is zero): on MuJoCo's soft contacts a
# foot damped at 10 Hz fights the floor's own compliance and the loop diverges within 20 ms.
BANDWIDTH_HZ = {
    "foot": 4.0,
    "stance": 4.0,  # stance feet: sole normal back onto the reference's, velocity damped
    "posture": 3.0,
    "hand": 2.0,
    "base": 2.0,
    "com": 1.5,
    "momentum": 1.0,  # angular momentum: first order, rate = 2 pi f (L_ref - L)
    "dcm": 1.0,  # DCM error decay rate 2 pi f (balance.py); COM height: the "com" PD
}
WEIGHTS = {
    "contact": 1e3,
    "com": 300.0,
    "foot": 30.0,
    "base": 10.0,
    "hand": 1.0,
    "posture": 1.0,
    "momentum": 0.1,
    # contact wrenches in body weights (moments in body weight x 0.1 m): picks the least
    # internal force between the feet (no task sees it, and MuJoCo's contacts would not
    # hold an arbitrary one), negligible against the tasks
    "wrench": 1e-2,
}
WRENCH_MOMENT_UNIT_M = 0.1  # moments are scaled by body weight x this lever
SWITCH_DEBOUNCE_STEPS = 5  # a stance foot's switch must be off this many steps to drop it
SUPPORT_REFRESH_STEPS = 25  # the support polygon is rebuilt this often (and on a switch)
LANDING_DEPTH_M = 0.02  # a foot due in stance but not touching aims this far below the floor
FLOOR_Z_M = 0.0  # validate's floor plane
CATCH_HEIGHT_M = 0.06  # a swing foot this low is put down while the ZMP command is clamped
OFFSET_TIME_CONSTANT_S = 0.1  # low-pass of the stance feet's offset from their reference
FORCE_MAX_BW = 5.0  # bound of a foot's normal force, body weights (numerics only)
# yaw moment bound |m_z| <= mu / sqrt 2 f_z r, r this fraction of the mean of the sole's
# four half-sizes (a rectangle's corners resist yaw at their distance from the centre)
YAW_LEVER_FRACTION = 0.5


def _as_selection(index) -> np.ndarray | slice:
    """``index`` as a slice when it is a contiguous ascending run (numpy then makes views,
    not copies), else as an index array."""
    index = np.asarray(index, dtype=int)
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def _pd(task: str) -> tuple[float, float]:
    w = 2.0 * np.pi * BANDWIDTH_HZ[task]
    return w * w, 2.0 * w


class Targets(NamedTuple):
    """Reference task values at every simulation step (world frame)."""

    com: np.ndarray  # (N, 3)
    com_vel: np.ndarray
    com_acc: np.ndarray
    momentum: np.ndarray  # (N, 3) centroidal angular momentum
    momentum_rate: np.ndarray
    foot_pos: np.ndarray  # (N, F, 3) sole centre
    foot_vel: np.ndarray
    foot_acc: np.ndarray
    foot_rot: np.ndarray  # (N, F, 3, 3)
    foot_ang_vel: np.ndarray  # (N, F, 3)
    hand_pos: np.ndarray  # (N, H, 3)
    hand_vel: np.ndarray
    hand_acc: np.ndarray
    base_rot: np.ndarray  # (N, 3, 3)
    base_ang_vel: np.ndarray  # (N, 3) world
    joints: np.ndarray  # (N, n) config order
    joint_vel: np.ndarray
    joint_acc: np.ndarray
    stance: np.ndarray  # (N, F) bool: the schedule
    dcm: DcmPlan  # the feasible DCM plan of the schedule (balance.py)


class Frames(NamedTuple):
    """The controller's Pinocchio model with a frame at each sole centre and each hand."""

    model: object  # pin.Model (armature from the MJCF)
    sole: tuple[int, ...]  # (F,) frame ids
    hand: tuple[int, ...]  # (H,) frame ids
    sole_half_m: np.ndarray  # (F, 4) front, back, left, right extent from the centre
    cop_half_m: np.ndarray  # (F, 4) the part of it the ankles hold the body weight over


def controller_model(robot: Robot, mj_model, torque_limit_nm: np.ndarray) -> Frames:
    """Pinocchio model for control: the robot's, with MuJoCo's joint armature and frames
    at the sole centres (foot axes) and at the hand keypoints; ``torque_limit_nm`` (config
    order) bounds the centre of pressure each foot's ankle joints can hold."""
    import pinocchio as pin

    model = pin.Model(robot.pin_model)
    for name, vi in zip(robot.joint_names, robot.pin_v_index):
        model.armature[vi] = mj_model.dof_armature[mj_model.jnt_dofadr[mj_model.joint(name).id]]
    sole, half = [], []
    for side, foot in robot.config.feet.items():
        body = model.frames[model.getFrameId(foot.body, pin.FrameType.BODY)]
        pts = np.asarray(foot.sole_points_m, dtype=float).reshape(-1, 3)
        centre = pts.mean(axis=0)
        rel = pts - centre
        # the rectangle inside the sole points' hull (G1's sole narrows at the heel)
        front, back = rel[:, 0].max(), -rel[:, 0].min()
        ys = np.abs(rel[:, 1])
        half.append((front, back, ys.min(), ys.min()))
        placement = body.placement * pin.SE3(np.eye(3), centre)
        sole.append(
            model.addFrame(
                pin.Frame(f"wbc_sole_{side}", body.parentJoint, placement, pin.FrameType.OP_FRAME)
            )
        )
    hand = []
    for name in ("left_hand", "right_hand"):
        if name not in robot.keypoints:
            continue
        kp = robot.keypoints[name]
        body = model.frames[model.getFrameId(kp.moving_body, pin.FrameType.BODY)]
        placement = body.placement * pin.SE3(np.eye(3), np.asarray(kp.offset_m, dtype=float))
        hand.append(
            model.addFrame(
                pin.Frame(f"wbc_{name}", body.parentJoint, placement, pin.FrameType.OP_FRAME)
            )
        )
    half = np.array(half)
    cop = _ankle_cop_half(robot, model, sole, half, torque_limit_nm)
    return Frames(model, tuple(sole), tuple(hand), half, cop)


def _ankle_cop_half(
    robot: Robot, model, sole: list[int], half: np.ndarray, torque_limit_nm: np.ndarray
) -> np.ndarray:
    """(F, 4) each sole rectangle cut to where its foot's two nearest joints (the ankle)
    can hold the whole body weight at the rest pose (``ankle_cop_limits``)."""
    import pinocchio as pin

    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    weight = float(sum(i.mass for i in model.inertias)) * GRAVITY_M_S2
    limit_v = np.full(model.nv, np.inf)
    limit_v[np.asarray(robot.pin_v_index)] = torque_limit_nm
    out = []
    for f, fid in enumerate(sole):
        oMs = data.oMf[fid]
        j, axes, origins, limits = model.frames[fid].parentJoint, [], [], []
        for _ in range(2):  # the foot's joint and its parent: the ankle
            J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.WORLD)
            iv = model.joints[j].idx_v
            axes.append(oMs.rotation.T @ J[3:, iv])
            origins.append(oMs.actInv(data.oMi[j].translation))
            limits.append(limit_v[iv])
            j = model.parents[j]
        out.append(
            ankle_cop_limits(half[f], np.array(axes), np.array(origins), np.array(limits), weight)
        )
    return np.array(out)


def _world_ang_vel(R: np.ndarray, dt: float) -> np.ndarray:
    """``(N, 3)`` world angular velocity of a rotation sequence ``(N, 3, 3)`` (central)."""
    import pinocchio as pin

    N = len(R)
    w = np.zeros((N, 3))
    for k in range(N - 1):
        w[k] = R[k] @ pin.log3(R[k].T @ R[k + 1]) / dt
    w[1:-1] = 0.5 * (w[:-2] + w[1:-1])
    w[-1] = w[-2] if N > 1 else 0.0
    return w


def reference_targets(
    robot: Robot, frames: Frames, ref: Reference, stance_frames: np.ndarray, fps: float
) -> Targets:
    """Task references at every step of ``ref`` (Pinocchio on the reference), with the
    stance schedule ``stance_frames`` (T x F, at the trajectory's ``fps``) per step."""
    import pinocchio as pin

    from stages.motion import quat

    model = frames.model
    data = model.createData()
    N, dt = ref.n, float(ref.t_s[1] - ref.t_s[0]) if ref.n > 1 else 1.0
    F, H = len(frames.sole), len(frames.hand)
    com = np.zeros((N, 3))
    mom = np.zeros((N, 3))
    foot = np.zeros((N, F, 3))
    foot_R = np.zeros((N, F, 3, 3))
    hand = np.zeros((N, H, 3))
    base_R = quat.to_matrix(quat.normalize(ref.base_quat_wxyz))  # (N, 3, 3)
    vi = robot.pin_v_index
    for k in range(N):
        q = robot.q_pin(ref.base_pos_m[k], ref.base_quat_wxyz[k], ref.joints_rad[k])
        R = base_R[k]
        v = np.zeros(model.nv)
        v[:3] = R.T @ ref.base_lin_vel_m_s[k]
        v[3:6] = R.T @ ref.base_ang_vel_rad_s[k]
        v[vi] = ref.joint_vel_rad_s[k]
        pin.ccrba(model, data, q, v)
        com[k] = data.com[0]
        mom[k] = data.hg.angular
        pin.updateFramePlacements(model, data)
        for f, fid in enumerate(frames.sole):
            foot[k, f] = data.oMf[fid].translation
            foot_R[k, f] = data.oMf[fid].rotation
        for h, fid in enumerate(frames.hand):
            hand[k, h] = data.oMf[fid].translation

    def d(x):
        return np.gradient(x, dt, axis=0) if N > 1 else np.zeros_like(x)

    com_vel = d(com)
    foot_vel = d(foot)
    hand_vel = d(hand)
    joint_vel = ref.joint_vel_rad_s
    idx = np.minimum(np.round(ref.t_s * fps).astype(int), len(stance_frames) - 1)
    stance = stance_frames[idx]
    com_acc = d(com_vel)
    return Targets(
        com=com,
        com_vel=com_vel,
        com_acc=com_acc,
        momentum=mom,
        momentum_rate=d(mom),
        foot_pos=foot,
        foot_vel=foot_vel,
        foot_acc=d(foot_vel),
        foot_rot=foot_R,
        foot_ang_vel=np.stack([_world_ang_vel(foot_R[:, f], dt) for f in range(F)], axis=1),
        hand_pos=hand,
        hand_vel=hand_vel,
        hand_acc=d(hand_vel),
        base_rot=base_R,
        base_ang_vel=ref.base_ang_vel_rad_s,
        joints=ref.joints_rad,
        joint_vel=joint_vel,
        joint_acc=d(joint_vel),
        stance=stance,
        dcm=dcm_plan(com, com_acc, foot, foot_R, stance, frames.cop_half_m, dt),
    )


class WbcLog(NamedTuple):
    """Per control step: task errors (vectors, world frame) and solver outcome."""

    com_err_m: np.ndarray  # (N, 3) c_des - c
    base_err_rad: np.ndarray  # (N, 3) rotation vector from the base to its reference
    foot_err_m: np.ndarray  # (N, F, 3) swing-foot position error (NaN in stance)
    hand_err_m: np.ndarray  # (N, H, 3)
    stance: np.ndarray  # (N, F) bool: the stance feet the controller used
    qp_ok: np.ndarray  # (N,) bool
    solve_s: np.ndarray  # (N,) controller time per step (model terms + QP)


def planned_cop_half_m(frames: Frames) -> np.ndarray:
    """(F, 4) the rectangle each stance foot's planned centre of pressure stays in: the
    sole rectangle shrunk by the commanded ZMP's margin (``COMMAND_MARGIN_FRACTION``), so
    a planned CoP is never on the sole's edge, where MuJoCo's soft floor tips the foot
    (and the QP, whose stance feet are rigid, keeps planning about a foot that has rolled
    onto its edge). Not the ankle-limited cut (``Frames.cop_half_m``, for the whole body
    weight on one foot): the QP's torque rows bound the ankles exactly at any load."""
    return (1.0 - COMMAND_MARGIN_FRACTION) * frames.sole_half_m


def _wrench_rows(mu: float, half: np.ndarray, fmax: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``C w`` (foot axes, at the sole centre) and their lower bounds for one foot's
    6-D wrench ``w = (f, m)``, every row ``lower <= C w <= 0``; the normal-force row comes
    first (its bounds are set per step). The lower bounds are finite but never active
    (every row of the QP bounded on both sides)."""
    m = mu / np.sqrt(2.0)
    front, back, left, right = half
    yaw = m * YAW_LEVER_FRACTION * 0.5 * (front + back + left + right)
    C = np.array(
        [
            [0, 0, -1, 0, 0, 0],  # f_z >= 0 (bounds per step)
            [1, 0, -m, 0, 0, 0],  # f_x <= m f_z
            [-1, 0, -m, 0, 0, 0],
            [0, 1, -m, 0, 0, 0],
            [0, -1, -m, 0, 0, 0],
            [0, 0, -front, 0, -1, 0],  # CoP x = -m_y / f_z <= front
            [0, 0, -back, 0, 1, 0],  # CoP x >= -back
            [0, 0, -left, 1, 0, 0],  # CoP y = m_x / f_z <= left
            [0, 0, -right, -1, 0, 0],
            [0, 0, -yaw, 0, 0, 1],  # |m_z| <= yaw f_z
            [0, 0, -yaw, 0, 0, -1],
        ],
        dtype=float,
    )
    return C, np.full(len(C), -4.0 * fmax)


class WbcController:
    """One QP per step; ``step`` returns the joint torques (config order).

    The loop is lean: every array is preallocated, the selection tasks (base orientation,
    posture) enter the Hessian as a constant diagonal, and per step only the Jacobian
    rows of the feet, COM, angular momentum and hands are multiplied out.
    """

    def __init__(
        self, robot: Robot, frames: Frames, targets: Targets, sm, mu: float = 0.8,
    ) -> None:  # fmt: skip
        import mujoco
        import pinocchio as pin

        from stages.validate.wbc_qp import WbcQp

        self.pin, self.quat2mat = pin, mujoco.mju_quat2Mat
        self.LWA, self.LOCAL = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, pin.ReferenceFrame.LOCAL
        self.fr, self.tg = frames, targets
        model = frames.model
        self.model, self.data = model, model.createData()
        nv, n = model.nv, robot.n_joints
        F, H = len(frames.sole), len(frames.hand)
        self.nv, self.n, self.F, self.H = nv, n, F, H
        self.vi = _as_selection(robot.pin_v_index)  # joints' entries in v and q
        self.qi = _as_selection(robot.pin_q_index)
        self.vi_j = _as_selection(np.asarray(robot.pin_v_index) - 6)  # ... and in v[6:]
        self.a = sm.base_qpos  # MuJoCo's free joint
        tau_max = np.zeros(nv)
        tau_max[self.vi] = sm.torque_limit_nm
        self.tau_max_j = tau_max[6:]
        self.neg_tau_max_j = -self.tau_max_j
        damping = np.zeros(nv)
        damping[self.vi] = sm.model.dof_damping[sm.dof_index]
        self.damping = damping if damping.any() else None
        self.mass = float(sum(i.mass for i in model.inertias))
        weight = self.mass * GRAVITY_M_S2
        nw = 6 * F
        self.nx = nx = nv + nw
        self.unit6 = np.array([weight] * 3 + [weight * WRENCH_MOMENT_UNIT_M] * 3)

        # inequalities: joint torques (nv - 6 rows), then per foot its wrench rows
        cop_half = planned_cop_half_m(frames)
        rows = [_wrench_rows(mu, cop_half[f], FORCE_MAX_BW) for f in range(F)]
        per_foot = len(rows[0][0])
        n_in = (nv - 6) + per_foot * F
        self.qp = WbcQp(nx, 6, n_in)  # the QP's arrays, filled in place
        self.Hq, self.g, self.A, self.b, self.C, self.l, self.u = self.qp.problem()
        r0 = nv - 6
        for f, (Cw, lw) in enumerate(rows):
            Cw = Cw * self.unit6  # on the scaled wrench; rows normalised (homogeneous cones)
            Cw = Cw / np.abs(Cw).max(axis=1, keepdims=True)
            sl = slice(r0 + f * per_foot, r0 + (f + 1) * per_foot)
            self.C[sl, nv + 6 * f : nv + 6 * f + 6] = Cw
            self.l[sl] = lw
        self.fz_row = r0 + per_foot * np.arange(F)
        self.neg_unit6 = -self.unit6  # the contact Jacobians enter A and C as -J_c^T
        self.foot_cols = [slice(nv + 6 * f, nv + 6 * f + 6) for f in range(F)]

        # the cost: constant part (base orientation, posture, wrench regularisation) ...
        gains = {k: _pd(k) for k in BANDWIDTH_HZ}
        self.kp = {k: g[0] for k, g in gains.items()}
        self.kd = {k: g[1] for k, g in gains.items()}
        self.kp_stance, self.kd_stance = self.kp["stance"], self.kd["stance"]
        self.floor_normal = np.array([0.0, 0.0, 1.0])
        self.k_momentum = 2.0 * np.pi * BANDWIDTH_HZ["momentum"]  # a first-order loop
        self.k_dcm = 2.0 * np.pi * BANDWIDTH_HZ["dcm"]
        self.w_base, self.w_post = WEIGHTS["base"], WEIGHTS["posture"]
        self.H_const = np.zeros((nx, nx))
        self.H_const[3:6, 3:6] += self.w_base * np.eye(3)
        joints_v = np.asarray(robot.pin_v_index)
        self.H_const[joints_v, joints_v] += self.w_post  # the diagonal
        self.H_const[nv:, nv:] = WEIGHTS["wrench"] * np.eye(nw)
        # ... and the rows multiplied out per step: feet 6F, COM 3, angular momentum 3, hands 3H
        self.n_rows = 6 * F + 6 + 3 * H
        self.Jv, self.bv = np.zeros((self.n_rows, nv)), np.zeros(self.n_rows)
        self.wv = np.zeros(self.n_rows)
        self.wv[6 * F : 6 * F + 3] = np.sqrt(WEIGHTS["com"])
        self.wv[6 * F + 3 : 6 * F + 6] = np.sqrt(WEIGHTS["momentum"])
        self.wv[6 * F + 6 :] = np.sqrt(WEIGHTS["hand"])
        self.w_contact, self.w_foot = np.sqrt(WEIGHTS["contact"]), np.sqrt(WEIGHTS["foot"])
        self.Jw = np.zeros_like(self.Jv)
        self.wv_col = self.wv[:, None]  # a view: the weights as a column
        self.wb, self.JwTJw = np.zeros(self.n_rows), np.zeros((nv, nv))
        self.Hq[:] = self.H_const  # the wrench block is constant
        self.H_const_q = self.H_const[:nv, :nv].copy()
        probe = model.createData()
        pin.computeAllTerms(model, probe, pin.neutral(model), np.zeros(nv))
        self.upper_only = not np.allclose(probe.M, probe.M.T)

        # per-step reference terms of the PD laws, e.g. com_acc + Kp com + Kd com_vel, so
        # that the loop only adds the measured part
        def ff(task, pos, vel, acc):
            return acc + self.kp[task] * pos + self.kd[task] * vel

        self.com_ff = ff("com", targets.com, targets.com_vel, targets.com_acc)
        self.mom_ff = targets.momentum_rate + self.k_momentum * targets.momentum
        self.foot_ff = ff("foot", targets.foot_pos, targets.foot_vel, targets.foot_acc)
        self.foot_rot_ff = self.kd["foot"] * targets.foot_ang_vel
        self.hand_ff = ff("hand", targets.hand_pos, targets.hand_vel, targets.hand_acc)
        self.joint_ff = ff("posture", targets.joints, targets.joint_vel, targets.joint_acc)
        self.joint_ff *= -self.w_post  # enters the gradient directly
        self.wp_kp = self.w_post * self.kp["posture"]
        self.wp_kd = self.w_post * self.kd["posture"]
        self.base_w_ff = self.kd["base"] * targets.base_ang_vel

        # a touching foot whose reference sole is near the floor carries weight too
        self.low_ref = targets.foot_pos[:, :, 2] < CONTACT_HEIGHT_M
        # sole rectangles shrunk by the command margin, corners in the sole frames (z = 0)
        self.corners = shrunk_sole_corners(frames.cop_half_m, COMMAND_MARGIN_FRACTION)
        self.untouched = np.zeros(F, dtype=int)  # steps since each switch last saw contact
        self.last_stance = np.zeros(F, dtype=bool)
        self.hull = None
        self.hull_key = None
        self.hull_age = 0

        self.q, self.v = np.zeros(model.nq), np.zeros(nv)
        # MuJoCo -> Pinocchio state, one gather each: free joint x y z, quaternion x y z w
        # (MuJoCo: w x y z), joints; the base's linear velocity is rotated per step
        a, vb = sm.base_qpos, sm.base_dof
        self.q_src = np.zeros(model.nq, dtype=int)
        self.q_src[:7] = [a, a + 1, a + 2, a + 4, a + 5, a + 6, a + 3]
        self.q_src[self.qi] = sm.qpos_index
        self.v_src = np.zeros(nv, dtype=int)
        self.v_src[:6] = np.arange(vb, vb + 6)
        self.v_src[self.vi] = sm.dof_index
        self.gravity_force = self.mass * model.gravity.linear  # in computeAllTerms' dh_g
        self.root_force = self.data.f[0]  # a reference into data (cleared every step)
        self.sole_pos, self.hand_pos = np.zeros((F, 3)), np.zeros((H, 3))
        self.sole_rot = np.zeros((F, 3, 3))
        self.R9 = np.zeros(9)
        self.R = self.R9.reshape(3, 3)
        self.offset = np.zeros(3)
        self.alpha = min(1.0, float(sm.model.opt.timestep) / OFFSET_TIME_CONSTANT_S)
        self.tau = np.zeros(n)
        N = len(targets.com)
        self.log = WbcLog(
            np.zeros((N, 3)), np.zeros((N, 3)), np.full((N, F, 3), np.nan),
            np.zeros((N, H, 3)), np.zeros((N, F), dtype=bool), np.ones(N, dtype=bool),
            np.zeros(N),
        )  # fmt: skip

    def _support_target(self, stance: np.ndarray, target: np.ndarray) -> np.ndarray | None:
        """The horizontal point of the support feet's polygon (sole rectangles shrunk
        by ``COMMAND_MARGIN_FRACTION``, ankle-limited) closest to ``target``; None when ``target`` is inside or
        no foot is in stance. The polygon is rebuilt on a contact switch and every
        ``SUPPORT_REFRESH_STEPS`` steps (stance feet do not move)."""
        if not stance.any():
            return None
        key = tuple(stance)
        self.hull_age += 1
        if key != self.hull_key or self.hull_age >= SUPPORT_REFRESH_STEPS:
            pts = [
                self.sole_pos[f] + self.corners[f] @ self.sole_rot[f].T
                for f in np.flatnonzero(stance)
            ]
            self.hull = convex_hull(np.concatenate(pts)[:, :2])
            self.hull_key, self.hull_age = key, 0
            # inside test: n_i . p <= c_i for every edge (outward normals of the ccw hull)
            e = np.roll(self.hull, -1, axis=0) - self.hull
            self.edge_n = np.stack([e[:, 1], -e[:, 0]], axis=1)
            self.edge_c = np.einsum("ij,ij->i", self.edge_n, self.hull)
            self.edge, self.edge_len2 = e, np.maximum(np.einsum("ij,ij->i", e, e), 1e-18)
        p = target[:2]
        hull = self.hull
        if len(hull) <= 2:
            return closest_point_in_polygon(p, hull)
        if np.all(self.edge_n @ p <= self.edge_c):
            return None
        # closest_point_in_polygon over every edge at once: the nearest of the points of
        # the edges closest to p (the first one on a tie)
        t = np.einsum("ij,ij->i", p - hull, self.edge) / self.edge_len2
        np.clip(t, 0.0, 1.0, out=t)
        points = hull + t[:, None] * self.edge
        return points[np.argmin(np.hypot(*(p - points).T))]

    def _balance_zmp(
        self, k: int, c: np.ndarray, vc: np.ndarray, stance: np.ndarray, off: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The commanded ZMP (horizontal, world) of the DCM tracking law (balance.py),
        clamped into the stance feet's support polygon, and the clamped point again when
        the clamp was active (the DCM is leaving what the feet can hold), else None.
        No stance foot: (None, None)."""
        if not stance.any():
            return None, None
        plan = self.tg.dcm
        xi = c[:2] + vc[:2] / plan.omega
        p = dcm_zmp_command(xi, plan, k, self.k_dcm, off[:2])
        clamped = self._support_target(stance, p)
        return (p, None) if clamped is None else (clamped, clamped)

    def _state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Pinocchio ``q``, ``v`` from MuJoCo's (free joint: world linear velocity, body
        angular velocity; Pinocchio: both in the base frame)."""
        np.take(qpos, self.q_src, out=self.q)
        np.take(qvel, self.v_src, out=self.v)
        a = self.a
        self.quat2mat(self.R9, qpos[a + 3 : a + 7])
        self.v[:3] = self.v[:3] @ self.R  # R^T v_world

    def _robot_terms(self) -> None:
        """One Pinocchio pass at the current ``q``, ``v``: the mass matrix, nonlinear
        effects, centroidal momentum and its drift, and the task frames' placements."""
        model, data = self.model, self.data
        # computeAllTerms adds the root's force into data.f[0] without clearing it first
        # (Pinocchio 4.1; a fresh Data starts at zero), and dh_g is read from it
        self.root_force.setZero()
        self.pin.computeAllTerms(model, data, self.q, self.v)
        self.pin.updateFramePlacements(model, data)
        # computeAllTerms' joint accelerations are those at zero qdd (its RNEA pass): the
        # frames' drifts; its dh_g counts gravity, the momentum's drift does not
        self.dhg_lin = data.dhg.linear + self.gravity_force
        self.dhg_ang = data.dhg.angular
        for f, fid in enumerate(self.fr.sole):
            oMf = data.oMf[fid]
            self.sole_pos[f] = oMf.translation
            self.sole_rot[f] = oMf.rotation
        for i, fid in enumerate(self.fr.hand):
            self.hand_pos[i] = data.oMf[fid].translation

    def qp_problem(self) -> tuple[np.ndarray, ...]:
        """The last step's QP ``(H, g, A, b, C, l, u)``: minimise ``x^T H x / 2 + g^T x``
        subject to ``A x = b`` and ``l <= C x <= u``, ``x`` = (qdd, scaled wrenches)."""
        return self.qp.problem()

    def torques(self, x: np.ndarray) -> np.ndarray:
        """Joint torques (config order) of a solution ``x`` of the last step's QP:
        ``M_j qdd + h_j - J_c,j^T w``."""
        nj = self.nv - 6
        tau_v = self.C[:nj] @ x
        tau_v += self.h[6:]
        return tau_v[self.vi_j]  # Pinocchio v order -> config order

    def _stance_foot_reference(
        self, f: int, J: np.ndarray, drift: np.ndarray, out: np.ndarray
    ) -> None:
        """The stance foot's task acceleration (world-aligned, at the sole centre) into
        ``out``: ``-drift`` plus a critically damped pull of the sole's normal back onto
        the floor's (roll and pitch only: a yaw offset is the floor's business; not the
        reference sole's, which a per-frame retarget may tilt) and damping of the foot's
        velocity."""
        np.negative(drift, out=out)
        kp, kd = self.kp_stance, self.kd_stance
        vel = J @ self.v
        n = self.sole_rot[f][:, 2]
        tilt = np.cross(n, self.floor_normal)  # rotation vector taking n onto it (small angles)
        out[:3] -= kd * vel[:3]
        out[3:] += kp * tilt - kd * vel[3:]

    def step(self, k: int, qpos: np.ndarray, qvel: np.ndarray, touching: np.ndarray) -> np.ndarray:
        """Joint torques (config order) for step ``k`` from the measured state and the
        feet's contact switches."""
        t0 = time.perf_counter()
        pin, model, data, tg, lg = self.pin, self.model, self.data, self.tg, self.log
        self._state(qpos, qvel)
        self._robot_terms()
        q, v, nv, F = self.q, self.v, self.nv, self.F
        M = data.M
        if self.upper_only:  # older Pinocchio fills only the upper triangle
            M = np.triu(M) + np.triu(M, 1).T
        h = self.h = data.nle if self.damping is None else data.nle + self.damping * v
        # contact switches debounced: a stance foot stays in stance through a short
        # loss of contact (MuJoCo's soft contacts flicker at the sole's corners)
        self.untouched = np.where(touching, 0, self.untouched + 1)
        held = touching | (self.last_stance & (self.untouched <= SWITCH_DEBOUNCE_STEPS))
        stance = (tg.stance[k] | self.low_ref[k]) & held
        self.last_stance = stance

        # the stance feet's horizontal offset from their reference (targets move with them)
        sole_pos = self.sole_pos
        n_stance = int(stance.sum())
        if n_stance:
            d = (sole_pos[stance] - tg.foot_pos[k, stance]).sum(axis=0)
            d *= 1.0 / n_stance
            d[2] = 0.0
            self.offset += self.alpha * (d - self.offset)
        off = self.offset

        # balance: the ZMP that drives the DCM to its plan, inside the stance feet
        c = data.com[0]
        zmp_cmd, inside = self._balance_zmp(k, c, data.vcom[0], stance, off)

        Jv, bv, wv, A, C = self.Jv, self.bv, self.wv, self.A, self.C
        nj = nv - 6
        kp, kd = self.kp["foot"], self.kd["foot"]
        for f, fid in enumerate(self.fr.sole):
            J = pin.getFrameJacobian(model, data, fid, self.LWA)
            drift = pin.getFrameClassicalAcceleration(model, data, fid, self.LWA).vector
            # the foot's wrench (scaled) in the dynamics rows: -J_c^T w, J_c in the foot axes
            JcT = pin.getFrameJacobian(model, data, fid, self.LOCAL).T
            cols = self.foot_cols[f]
            np.multiply(JcT[:6], self.neg_unit6, out=A[:, cols])
            np.multiply(JcT[6:], self.neg_unit6, out=C[:nj, cols])
            r = 6 * f
            Jv[r : r + 6] = J
            if stance[f]:
                self._stance_foot_reference(f, J, drift, bv[r : r + 6])
                wv[r : r + 6] = self.w_contact
                continue
            p = sole_pos[f]
            e_p = tg.foot_pos[k, f] + off - p
            vel = J @ v
            vel *= kd
            vel += drift
            bv[r : r + 3] = self.foot_ff[k, f] + kp * (off - p) - vel[:3]
            if tg.stance[k, f]:
                # due down but not touching: straight down, to below the floor (a
                # reference sole hovering above the floor would never land)
                e_p[2] = FLOOR_Z_M - LANDING_DEPTH_M - p[2]
                bv[r + 2] = kp * e_p[2] - vel[2]
            elif inside is not None and p[2] < CATCH_HEIGHT_M:
                # the COM has left the support polygon and this foot is close to the
                # floor: put it down (a recovery step) instead of following the reference
                drop = p[2] + LANDING_DEPTH_M - tg.foot_pos[k, f, 2]
                e_p[2] -= drop
                bv[r + 2] -= kp * drop
            e_r = pin.log3(tg.foot_rot[k, f] @ self.sole_rot[f].T)
            e_r *= kp
            bv[r + 3 : r + 6] = self.foot_rot_ff[k, f] + e_r - vel[3:]
            wv[r : r + 6] = self.w_foot
            lg.foot_err_m[k, f] = e_p

        r = 6 * F  # centre of mass and angular momentum
        Ag = data.Ag
        inv_m = 1.0 / self.mass
        np.multiply(Ag[:3], inv_m, out=Jv[r : r + 3])
        kp, kd = self.kp["com"], self.kd["com"]
        e_c = tg.com[k] + off - c
        # height (and, in flight, everything): the reference COM's PD
        drift_c = inv_m * self.dhg_lin
        bv[r : r + 3] = self.com_ff[k] + kp * (off - c) - kd * data.vcom[0] - drift_c
        if zmp_cmd is not None:  # horizontal: the pendulum's acceleration about that ZMP
            w2 = tg.dcm.omega**2
            bv[r : r + 2] = w2 * (c[:2] - zmp_cmd) - drift_c[:2]
        Jv[r + 3 : r + 6] = Ag[3:]
        bv[r + 3 : r + 6] = self.mom_ff[k] - self.k_momentum * data.hg.angular - self.dhg_ang
        r += 6
        kp, kd = self.kp["hand"], self.kd["hand"]
        for i, fid in enumerate(self.fr.hand):
            J = Jv[r : r + 3]
            J[:] = pin.getFrameJacobian(model, data, fid, self.LWA)[:3]
            drift = pin.getFrameClassicalAcceleration(model, data, fid, self.LWA).linear
            p = self.hand_pos[i]
            lg.hand_err_m[k, i] = tg.hand_pos[k, i] + off - p
            bv[r : r + 3] = self.hand_ff[k, i] + kp * (off - p) - kd * (J @ v) - drift
            r += 3

        # cost: the rows above weighted, plus base orientation and posture (selections)
        Jw = np.multiply(Jv, self.wv_col, out=self.Jw)
        Hq, g = self.Hq, self.g
        np.matmul(Jw.T, Jw, out=self.JwTJw)
        np.add(self.H_const_q, self.JwTJw, out=Hq[:nv, :nv])
        np.multiply(wv, bv, out=self.wb)
        np.matmul(self.wb, Jw, out=g[:nv])
        np.negative(g[:nv], out=g[:nv])
        R = self.R
        e_b = pin.log3(tg.base_rot[k] @ R.T)
        w_des = self.base_w_ff[k] + self.kp["base"] * e_b - self.kd["base"] * (R @ v[3:6])
        g[3:6] -= self.w_base * (R.T @ w_des)
        vi = self.vi
        g[vi] += self.joint_ff[k] + self.wp_kp * q[self.qi] + self.wp_kd * v[vi]

        # dynamics: the base rows are equalities, the joint rows' torques inside the limits
        l, u = self.l, self.u
        A[:, :nv] = M[:6]
        np.negative(h[:6], out=self.b)
        C[:nj, :nv] = M[6:]
        np.subtract(self.neg_tau_max_j, h[6:], out=l[:nj])
        np.subtract(self.tau_max_j, h[6:], out=u[:nj])
        l[self.fz_row] = np.where(stance, -FORCE_MAX_BW, 0.0)  # -f_z; swing feet: f_z = 0

        x = self.qp.solve()
        ok = x is not None
        if ok:  # else: the last torques again (counted)
            self.tau = self.torques(x)
        lg.com_err_m[k] = e_c
        lg.base_err_rad[k] = e_b
        lg.stance[k] = stance
        lg.qp_ok[k] = ok
        lg.solve_s[k] = time.perf_counter() - t0
        return self.tau


def wbc_metrics(ctrl: WbcController, n_steps: int) -> dict:
    """Task errors and solver outcome over the simulated steps (docs/validation.md)."""
    lg = ctrl.log
    sl = slice(0, n_steps)

    def stats(vectors: np.ndarray) -> tuple[float | None, float | None]:
        norms = np.linalg.norm(vectors[sl], axis=-1).ravel()
        norms = norms[np.isfinite(norms)]
        return (float(norms.mean()), float(norms.max())) if len(norms) else (None, None)

    com = stats(lg.com_err_m)
    base = stats(lg.base_err_rad)
    foot = stats(lg.foot_err_m)
    hand = stats(lg.hand_err_m)
    planned = ctrl.tg.stance[sl]
    late = (planned & ~lg.stance[sl]).any(axis=1)
    return {
        "wbc_com_err_mean_m": com[0],
        "wbc_com_err_max_m": com[1],
        "wbc_base_orientation_err_mean_rad": base[0],
        "wbc_base_orientation_err_max_rad": base[1],
        "wbc_swing_foot_err_mean_m": foot[0],
        "wbc_hand_err_mean_m": hand[0],
        "wbc_stance_planned_not_touching_pct": 100.0 * float(late.mean()) if n_steps else 0.0,
        "wbc_qp_failed_steps": int(np.sum(~lg.qp_ok[sl])),
        "wbc_step_us_mean": 1e6 * float(lg.solve_s[sl].mean()) if n_steps else None,
        "wbc_qp_solver": QP_SOLVER,
        "wbc_bandwidth_hz": dict(BANDWIDTH_HZ),
        "wbc_weights": dict(WEIGHTS),
    }
