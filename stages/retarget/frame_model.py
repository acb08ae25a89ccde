"""Per-frame SX functions of the retargeting problem, built once per robot.

The whole-trajectory NLP is T copies of one small problem coupled only by linear terms
(smoothness, velocity limits) and stance constraints between neighbours. So everything
non-linear lives in per-frame SX functions that the NLP maps over frames:

* ``residual(x, p) -> r``: weighted keypoint position errors, oriented-keypoint rotation
  errors (columns of R - R_target: the x and y axes, and the up axis weighted apart),
  limb-direction errors (the unit vectors of the limb segments of
  ``fidelity.LIMB_SEGMENTS``, robot minus target), a pull to the rest pose and to the
  reference base orientation;
* ``gn(x, p) -> (r, J, H)``: the same with its Jacobian and the Gauss-Newton block
  ``H = J^T J`` (the NLP's Hessian is these blocks plus the constant smoothness block);
* ``grad(x, p) -> (f, J^T r)``: the frame's cost ``0.5 |r|^2`` and its gradient;
* ``ground(x, p) -> (g, dg/dx)``: heights of the sole points and of the knee/elbow/hand/head
  points, and their Jacobian;
* ``feet_xy(x, p) -> (F, dF/dx)``: horizontal positions of the two foot keypoints (stance);
* ``full(x, p) -> (r, triu(J^T J), J^T r, g, dg/dx, F, dF/dx)``: all of the above in one
  function sharing one forward kinematics, every output dense (what the banded solver
  evaluates once per iteration, see ``banded.py``);

Derivatives are explicit outputs (not CasADi AD) so that the compiled functions need no
derivative code and the NLP assembles its gradient, Jacobian and Hessian from blocks.
* ``q_full(x, p) -> q``: the robot configuration ``[base xyz, quat wxyz, joints]``.

Frame variables ``x = [base xyz (3), w (3), joints (n)]``; the base orientation is the
reference quaternion (a parameter: the mapped human torso orientation) times the
non-normalised quaternion ``[1, w/2]``, which is smooth for every w and needs no norm
constraint. Per-frame parameters ``p = [q_ref wxyz (4), targets (3K), target rotations
(9M), sqrt position weights (K), sqrt rotation weights of the x, y axes (M) and of the up
axis (M), sqrt rest weight, sqrt base weight, sqrt limb-direction weight]``; weights are
parameters so that one compiled function serves every weighting. The direction weight is the
last parameter (``positions_only``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from stages.retarget.fidelity import LIMB_SEGMENTS
from stages.retarget.mapping import ORIENTED

#: Keypoints kept above the floor besides the soles (their bodies' collision radius, m).
GROUND_POINTS: dict[str, float] = {
    "left_knee": 0.07, "right_knee": 0.07, "left_elbow": 0.03, "right_elbow": 0.03,
    "left_hand": 0.03, "right_hand": 0.03, "head": 0.08,
}  # fmt: skip


#: Outputs of ``full`` in order (all dense, column-major when copied out per frame).
FULL_OUTPUTS: tuple[str, ...] = ("r", "H", "grad", "g", "Jg", "F", "JF")


def _box_corners(half: np.ndarray) -> np.ndarray:
    return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half


def foot_ground_points(robot: Any) -> list[tuple[str, np.ndarray, float]]:
    """(body, point in the body frame m, clearance m) of every foot point kept above the floor.

    The robot config's sole points plus every colliding MuJoCo geom on the foot bodies:
    the 8 corners of a box (clearance 0), the centre of a sphere and the two end centres
    of a capsule (clearance = radius), the rim points of a cylinder. The sole points alone
    are the bottom of the box: when the foot is pitched or rolled far (kneeling, feet
    turned under), the top corners go below the floor first, which the penetration metric
    (MuJoCo's own collisions) sees. Meshes are not collision geoms on either robot's
    feet; a mesh contributes its bounding box corners. Points within 1 mm of each other
    are merged (largest clearance kept).
    """
    import mujoco

    m, G = robot.mj_model, mujoco.mjtGeom
    out: list[tuple[str, np.ndarray, float]] = []
    for foot in robot.config.feet.values():
        pts: list[tuple[np.ndarray, float]] = [
            (np.array(p, float), 0.0) for p in foot.sole_points_m
        ]
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, foot.body)
        for gid in np.flatnonzero(m.geom_bodyid == bid) if bid >= 0 else []:
            if m.geom_contype[gid] == 0 and m.geom_conaffinity[gid] == 0:
                continue
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, m.geom_quat[gid])
            R, c, size = R.reshape(3, 3), m.geom_pos[gid], m.geom_size[gid]
            kind = G(int(m.geom_type[gid]))
            if kind in (G.mjGEOM_BOX, G.mjGEOM_MESH):  # a mesh's size is its box half-extents
                local, radius = _box_corners(size), 0.0
            elif kind == G.mjGEOM_SPHERE:
                local, radius = np.zeros((1, 3)), float(size[0])
            elif kind == G.mjGEOM_CAPSULE:
                local, radius = np.array([[0, 0, -size[1]], [0, 0, size[1]]]), float(size[0])
            elif kind == G.mjGEOM_CYLINDER:
                a = np.linspace(0, 2 * np.pi, 8, endpoint=False)
                rim = np.stack([size[0] * np.cos(a), size[0] * np.sin(a), np.zeros(8)], axis=1)
                local = np.concatenate([rim + [0, 0, -size[1]], rim + [0, 0, size[1]]])
                radius = 0.0
            else:
                continue
            pts += [(c + R @ pt, radius) for pt in local]
        merged: list[tuple[np.ndarray, float]] = []
        for pt, r in pts:
            for i, (q, rq) in enumerate(merged):
                if np.linalg.norm(pt - q) < 1e-3:
                    merged[i] = (q, max(r, rq))
                    break
            else:
                merged.append((pt, r))
        out += [(foot.body, pt, r) for pt, r in merged]
    return out


class FrameModel(NamedTuple):
    """The per-frame functions of one robot plus the layout of x and p."""

    nx: int
    n_param: int
    n_residual: int
    n_ground: int
    ground_lower_m: np.ndarray  # (n_ground,)
    residual: ca.Function
    gn: ca.Function
    grad: ca.Function
    ground: ca.Function
    feet_xy: ca.Function
    q_full: ca.Function
    keypoints: ca.Function  # (x, p) -> (3, K)
    full: ca.Function  # (x, p) -> FULL_OUTPUTS, dense
    loop: Any = None  # compiled per-window evaluator of ``full`` (compiled.py), or None


def _qmul(a: Any, b: Any) -> Any:
    """Hamilton product of wxyz quaternions (SX or numbers)."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return ca.vertcat(
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def param_layout(n_keypoints: int) -> dict[str, slice]:
    """Slices of the per-frame parameter vector."""
    k, m = n_keypoints, len(ORIENTED)
    sizes = [("q_ref", 4), ("pos", 3 * k), ("rot", 9 * m), ("w_pos", k), ("w_rot", m),
             ("w_up", m), ("w_rest", 1), ("w_base", 1), ("w_dir", 1)]  # fmt: skip
    out, i = {}, 0
    for name, size in sizes:
        out[name] = slice(i, i + size)
        i += size
    out["all"] = slice(0, i)
    return out


def build_frame_model(robot: Any) -> FrameModel:
    """Build the SX functions of one robot (tens of milliseconds)."""
    from stages.robot.casadi_kin import casadi_kinematics

    ck = casadi_kinematics(robot)
    n = robot.n_joints
    names = list(robot.keypoint_names)
    k = len(names)
    lay = param_layout(k)
    x = ca.SX.sym("x", 6 + n)
    p = ca.SX.sym("p", lay["all"].stop)
    q_ref = p[lay["q_ref"]]
    quat = _qmul(q_ref, ca.vertcat(1, 0.5 * x[3:6]))
    q = ca.vertcat(x[0:3], quat, x[6:])
    # Substitute the kinematics' q symbol by our expression of x (one flat SX graph).
    kp_pos = ca.substitute(ck.keypoint_positions(ck.q), ck.q, q)  # (3, K)
    kp_rot = ca.substitute(ck.keypoint_rotations(ck.q), ck.q, q)  # (3, 3K)
    w_pos, w_rot, w_up = p[lay["w_pos"]], p[lay["w_rot"]], p[lay["w_up"]]
    target = ca.reshape(p[lay["pos"]], 3, k)
    res = [ca.reshape((kp_pos - target) * ca.repmat(w_pos.T, 3, 1), -1, 1)]
    rot_t = p[lay["rot"]]
    for i, kp in enumerate(ORIENTED):
        j = names.index(kp)
        R = kp_rot[:, 3 * j : 3 * j + 3]
        Rt = ca.reshape(rot_t[9 * i : 9 * i + 9], 3, 3)
        # The up axis (z column: tilt) and the x, y columns (heading and tilt) weighted
        # apart; equal weights give the Frobenius norm of R - Rt.
        res.append(w_rot[i] * ca.reshape(R[:, 0:2] - Rt[:, 0:2], -1, 1))
        res.append(w_up[i] * (R[:, 2] - Rt[:, 2]))
    # Limb directions (the segments of the fidelity metric): robot unit vector minus the
    # target's, |.| = 2 sin(angle / 2). Both are normalised by their own length: a robot
    # segment between two keypoints changes length where the joint axes do not meet at the
    # keypoints (Qinglong's hip -> knee by up to 25 % with hip roll and yaw).
    for a, b in LIMB_SEGMENTS.values():
        ia, ib = names.index(a), names.index(b)
        seg_r = kp_pos[:, ib] - kp_pos[:, ia]
        seg_t = target[:, ib] - target[:, ia]
        unit_r = seg_r / ca.sqrt(ca.sumsqr(seg_r) + 1e-12)
        unit_t = seg_t / ca.sqrt(ca.sumsqr(seg_t) + 1e-12)
        res.append(p[lay["w_dir"]] * (unit_r - unit_t))
    rest = ca.DM(robot.rest_pose)
    res.append(p[lay["w_rest"]] * (x[6:] - rest))
    res.append(p[lay["w_base"]] * x[3:6])
    r = ca.vertcat(*res)
    J = ca.jacobian(r, x)
    H = ca.mtimes(J.T, J)
    # Ground: sole points of both feet, then the extra keypoints.
    g, lower = [], []
    import pinocchio as pin

    model = robot.pin_model
    for body, pt, clearance in foot_ground_points(robot):
        frame = model.frames[model.getFrameId(body, pin.FrameType.BODY)]
        Rj, pj = ck.joint_R[frame.parentJoint], ck.joint_p[frame.parentJoint]
        Rb = ca.mtimes(Rj, ca.DM(frame.placement.rotation))
        pb = pj + ca.mtimes(Rj, ca.DM(frame.placement.translation))
        g.append((pb + ca.mtimes(Rb, ca.DM(pt)))[2])
        lower.append(clearance)
    for kp, radius in GROUND_POINTS.items():
        g.append(ck.keypoint_positions(ck.q)[2, names.index(kp)])
        lower.append(radius)
    g = ca.substitute(ca.vertcat(*g), ck.q, q)
    feet = ca.vertcat(*(kp_pos[0:2, names.index(f"{s}_foot")] for s in ("left", "right")))
    opts = {"cse": True}
    Jg, JF = ca.jacobian(g, x), ca.jacobian(feet, x)
    full = [r, ca.triu(H), ca.mtimes(J.T, r), g, Jg, feet, JF]
    return FrameModel(
        nx=6 + n,
        n_param=lay["all"].stop,
        n_residual=int(r.numel()),
        n_ground=int(g.numel()),
        ground_lower_m=np.array(lower),
        residual=ca.Function("residual", [x, p], [r], opts),
        gn=ca.Function("gn", [x, p], [r, J, ca.triu(H)], opts),
        grad=ca.Function("grad", [x, p], [0.5 * ca.sumsqr(r), ca.mtimes(J.T, r)], opts),
        ground=ca.Function("ground", [x, p], [g, ca.jacobian(g, x)], opts),
        feet_xy=ca.Function("feet_xy", [x, p], [feet, ca.jacobian(feet, x)], opts),
        q_full=ca.Function("q_full", [x, p], [q], opts),
        keypoints=ca.Function("keypoints", [x, p], [kp_pos], opts),
        full=ca.Function(
            "full", [x, p], [ca.densify(e) for e in full], ["x", "p"], list(FULL_OUTPUTS), opts
        ),  # fmt: skip
    )


def frame_model(robot: Any) -> FrameModel:
    """The frame model of a robot, built once per Robot object."""
    return robot.derived(build_frame_model)


def positions_only(P: np.ndarray) -> np.ndarray:
    """Per-frame parameters (W, n_param) with the limb-direction weight (the last) set to 0."""
    out = P.copy()
    out[:, -1] = 0.0
    return out


def pack_params(
    targets_pos_m: np.ndarray,
    targets_rot: np.ndarray,
    q_ref_wxyz: np.ndarray,
    w_pos: np.ndarray,
    w_rot: np.ndarray,
    w_up: np.ndarray,
    w_rest: float,
    w_base: float,
    w_dir: float = 0.0,
) -> np.ndarray:
    """Per-frame parameter matrix (n_param, T) from targets and (non-sqrt) weights."""
    t = targets_pos_m.shape[0]
    cols = [
        q_ref_wxyz,
        targets_pos_m.reshape(t, -1),  # keypoint-major, xyz contiguous
        targets_rot.transpose(0, 1, 3, 2).reshape(t, -1),  # column-major 3x3 per rotation
        np.broadcast_to(np.sqrt(w_pos), (t, len(w_pos))),
        np.broadcast_to(np.sqrt(w_rot), (t, len(w_rot))),
        np.broadcast_to(np.sqrt(w_up), (t, len(w_up))),
        np.full((t, 1), np.sqrt(w_rest)),
        np.full((t, 1), np.sqrt(w_base)),
        np.full((t, 1), np.sqrt(w_dir)),
    ]
    return np.ascontiguousarray(np.concatenate(cols, axis=1).T)
