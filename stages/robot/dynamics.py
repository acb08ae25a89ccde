"""Contact-consistent inverse dynamics of a robot trajectory: can the robot do this motion?

Shared by the ``dynamics`` stage and (issue 16) the retarget stage, so that both report the
same numbers. Per frame (docs/dynamics.md):

1. **Velocities and accelerations** by central finite differences on the configuration
   manifold (``pin.difference``: the base twist in its own frame), second order at the
   ends, so a motion quadratic in time is differentiated exactly.
2. **Contact state**: which feet and which sole points (robot.yaml ``feet``) touch the
   floor, from the trajectory's stance schedule (``contacts`` / ``foot_names``) when it
   has one, else from the sole points' heights and horizontal speeds (``contact_state``).
3. **RNEA** (Pinocchio) gives the generalized forces the motion needs with no contact:
   its first six rows are the wrench the unactuated base would need, ``W`` (expressed here
   in world axes about the centre of mass, ``[F; n_G]``).
4. **Contact forces**: one 3-D force per sole point in contact, inside the linearised
   (inscribed, 4-sided) friction pyramid ``|f_x|, |f_y| <= mu / sqrt(2) f_z``
   ``f_z >= 0``; point forces at the sole's corners keep the centre of pressure inside
   the sole. A small QP (proxsuite) picks the forces minimising the residual base wrench
   ``r = W - sum_i [f_i; (p_i - c) x f_i]``, with the moment weighted by ``1 / l^2``
   (``l`` = the robot's standing COM height: a moment counts as the horizontal force at
   the floor that would cause it) plus ``1e-6`` x the forces' squared norm (a unique
   distribution among the points).
5. **Joint torques** ``tau = rnea[6:] - J_c^T f`` (the contact forces' share removed),
   against the robot's torque limits.

A motion the robot can perform has ``r = 0`` in every frame; ``|r_force| / (m g)`` is the
fraction of the body weight an invisible hand would have to supply. The ZMP of the
needed wrench (where the ground reaction would have to act, floor plane ``z = 0``) is
compared with the support polygon (convex hull of the sole points in contact).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from stages.robot import Robot

GRAVITY_M_S2 = 9.81
FORCE_REGULARISATION = 1e-6  # of the contact QP, forces in body weights
FRICTION_MIN_LOAD_BW = 0.01  # friction use counted for feet carrying at least this
CONTACT_HEIGHT_M = 0.03  # a sole point this close to the floor can be in contact
CONTACT_SPEED_M_S = 0.3  # ... when its foot moves slower than this
FLIGHT_FORCE_BW = 0.05  # needed vertical force below 5 % of the weight: no ZMP (flight)


class ContactState(NamedTuple):
    """Contact state per frame."""

    foot_names: tuple[str, ...]  # robot.yaml feet keys, (F,)
    point_foot: np.ndarray  # (P,) foot index of each sole point
    point_local_m: np.ndarray  # (P, 3) sole points in their foot body's frame
    foot: np.ndarray  # (T, F) bool foot touching the floor
    point: np.ndarray  # (T, P) bool sole point carrying force
    source: str  # "trajectory" (its stance schedule) or "heights" (detected)


class Dynamics(NamedTuple):
    """Per-frame results of ``inverse_dynamics``."""

    t_s: np.ndarray  # (T,)
    contacts: ContactState
    com_m: np.ndarray  # (T, 3)
    needed_wrench: np.ndarray  # (T, 6) world force (N), moment about the COM (N m)
    contact_force_n: np.ndarray  # (T, P, 3) world force at each sole point (0 off contact)
    residual_wrench: np.ndarray  # (T, 6) what the base still needs (world, about the COM)
    zmp_m: np.ndarray  # (T, 2) ZMP of the needed wrench on z = 0 (NaN in flight)
    zmp_outside_m: np.ndarray  # (T,) distance outside the support polygon (NaN: undefined)
    joint_torque_nm: np.ndarray  # (T, n) config order
    torque_limit_nm: np.ndarray  # (n,)
    friction_use: np.ndarray  # (T,) max over feet of |f_t| / (mu f_n); NaN without contact
    qp_ok: np.ndarray  # (T,) bool: proxsuite reported the QP solved
    weight_n: float
    mu: float


# --------------------------------------------------------------------------- kinematics
def pin_configurations(robot: Robot, qpos: np.ndarray) -> np.ndarray:
    """``(T, nq)`` Pinocchio configurations from ``(T, 7 + n)`` trajectory qpos (config order)."""
    return np.stack([robot.q_pin(q[:3], q[3:7], q[7:]) for q in qpos])


def finite_differences(model, q: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """``(v, a)`` of ``(T, nq)`` configurations: central differences, 2nd order at the ends."""
    import pinocchio as pin

    T, dt = len(q), 1.0 / fps
    if T < 3:
        z = np.zeros((T, model.nv))
        return z, z.copy()
    step = np.stack([pin.difference(model, q[k], q[k + 1]) for k in range(T - 1)])  # (T-1, nv)
    v = np.zeros((T, model.nv))
    v[1:-1] = (step[:-1] + step[1:]) / (2.0 * dt)
    far0 = pin.difference(model, q[0], q[2])
    farT = pin.difference(model, q[-3], q[-1])
    v[0] = (4.0 * step[0] - far0) / (2.0 * dt)
    v[-1] = (4.0 * step[-1] - farT) / (2.0 * dt)
    a = np.zeros((T, model.nv))
    a[1:-1] = (step[1:] - step[:-1]) / dt**2
    a[0], a[-1] = a[1], a[-2]
    return v, a


class SolePoints(NamedTuple):
    """robot.yaml's sole points, flattened over the feet."""

    foot_names: tuple[str, ...]
    foot_frame: tuple[int, ...]  # (F,) Pinocchio frame id of each foot body
    point_foot: np.ndarray  # (P,)
    local_m: np.ndarray  # (P, 3)


def sole_points(robot: Robot) -> SolePoints:
    import pinocchio as pin

    model = robot.pin_model
    names, frames, foot, local = [], [], [], []
    for fi, (name, f) in enumerate(robot.config.feet.items()):
        names.append(name)
        frames.append(model.getFrameId(f.body, pin.FrameType.BODY))
        pts = np.asarray(f.sole_points_m, dtype=float).reshape(-1, 3)
        foot += [fi] * len(pts)
        local.append(pts)
    return SolePoints(tuple(names), tuple(frames), np.array(foot, dtype=int), np.concatenate(local))


def sole_points_world(robot: Robot, q: np.ndarray, soles: SolePoints | None = None) -> np.ndarray:
    """``(T, P, 3)`` world positions of the sole points for ``(T, nq)`` configurations."""
    import pinocchio as pin

    soles = soles or sole_points(robot)
    model, data = robot.pin_model, robot.pin_model.createData()
    out = np.zeros((len(q), len(soles.local_m), 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        for fi, fid in enumerate(soles.foot_frame):
            M = data.oMf[fid]
            sel = soles.point_foot == fi
            out[k, sel] = M.translation + soles.local_m[sel] @ M.rotation.T
    return out


def detect_contacts(
    points_m: np.ndarray,
    point_foot: np.ndarray,
    fps: float,
    height_m: float = CONTACT_HEIGHT_M,
    speed_m_s: float = CONTACT_SPEED_M_S,
    point_tol_m: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """``(foot (T, F), point (T, P))`` contact from sole point heights and speeds.

    A foot is in contact when its lowest sole point is within ``height_m`` of the floor
    (``z = 0``) and the horizontal speed of its sole centre is below ``speed_m_s``; its
    points within ``point_tol_m`` of its lowest point carry force (a heel strike: the
    heel points only).
    """
    T, F = len(points_m), int(point_foot.max()) + 1
    foot = np.zeros((T, F), dtype=bool)
    point = np.zeros((T, len(point_foot)), dtype=bool)
    for fi in range(F):
        pts = points_m[:, point_foot == fi]  # (T, p, 3)
        low = pts[:, :, 2].min(axis=1)
        centre = pts[:, :, :2].mean(axis=1)
        speed = np.linalg.norm(np.gradient(centre, axis=0), axis=1) * fps if T > 1 else np.zeros(T)
        foot[:, fi] = (low <= height_m) & (speed <= speed_m_s)
        point[:, point_foot == fi] = foot[:, fi, None] & (
            pts[:, :, 2] <= low[:, None] + point_tol_m
        )
    return foot, point


def schedule_points(
    robot: Robot, soles: SolePoints, contacts: np.ndarray, names: tuple[str, ...], where: str
) -> tuple[np.ndarray, np.ndarray]:
    """``(foot (T, F), point (T, P))`` from a stance schedule ``contacts`` (T x len(names)).

    A column named after a robot.yaml foot covers its sole points; ``<foot>_heel`` and
    ``<foot>_toe`` the points behind / in front of (or at) the foot's sole centre.
    """
    T = len(contacts)
    point = np.zeros((T, len(soles.local_m)), dtype=bool)
    for c, name in enumerate(names):
        foot, _, part = name.rpartition("_") if name.endswith(("_heel", "_toe")) else (name, "", "")
        if foot not in soles.foot_names:
            raise ValueError(
                f"{where}: foot_names entry {name!r} is not a foot of robot {robot.name}"
                f" (feet: {list(soles.foot_names)}, or <foot>_heel / <foot>_toe)"
            )
        sel = soles.point_foot == soles.foot_names.index(foot)
        if part:
            x = soles.local_m[:, 0]
            centre = x[sel].mean()
            sel = sel & ((x < centre) if part == "heel" else (x >= centre))
        point[:, sel] |= contacts[:, c : c + 1]
    foot = np.stack(
        [point[:, soles.point_foot == fi].any(axis=1) for fi in range(len(soles.foot_names))],
        axis=1,
    )
    return foot, point


# --------------------------------------------------------------------------- dynamics
def standing_com_height_m(robot: Robot) -> float:
    """COM height above the lowest sole point at the rest pose (the moment weight's lever)."""
    import pinocchio as pin

    q = robot.q_pin((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), robot.rest_pose)
    c = pin.centerOfMass(robot.pin_model, robot.pin_model.createData(), q)
    return float(c[2] - sole_points_world(robot, q[None])[0, :, 2].min())


def _skew(p: np.ndarray) -> np.ndarray:
    x, y, z = p
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def pyramid_generators(mu: float) -> np.ndarray:
    """``(3, 4)`` edges of the inscribed friction pyramid ``|f_x|, |f_y| <= mu / sqrt 2 f_z``:
    a force is inside it exactly when it is a non-negative combination of them."""
    m = mu / np.sqrt(2.0)
    return np.array([[m, m, 1.0], [m, -m, 1.0], [-m, m, 1.0], [-m, -m, 1.0]]).T


def contact_forces_qp(
    needed: np.ndarray, points_rel_m: np.ndarray, mu: float, lever_m: float, weight_n: float
) -> tuple[np.ndarray, bool]:
    """Point forces ``(p, 3)`` minimising the weighted residual of ``needed`` (6, about the
    COM) inside the friction pyramid; ``points_rel_m`` = points - COM.

    Each force is ``G lambda_i`` with ``lambda_i >= 0`` (``pyramid_generators``), so the QP
    has box constraints only (proxsuite's general inequality form reported spurious
    primal infeasibility on ~1 % of real frames; this form solves every one). Units: body
    weights and the lever (a well-scaled problem)."""
    from stages.robot.qp_solver import load_proxsuite

    proxsuite = load_proxsuite()  # the bit-reproducible build

    p = len(points_rel_m)
    if p == 0:
        return np.zeros((0, 3)), True
    A = np.zeros((6, 3 * p))
    for i, r in enumerate(points_rel_m / lever_m):
        A[:3, 3 * i : 3 * i + 3] = np.eye(3)
        A[3:, 3 * i : 3 * i + 3] = _skew(r)
    b = needed / weight_n
    b[3:] /= lever_m
    gen = np.kron(np.eye(p), pyramid_generators(mu))  # (3p, 4p)
    AG = A @ gen
    H = AG.T @ AG + FORCE_REGULARISATION * np.eye(4 * p)
    qp = proxsuite.proxqp.dense.QP(4 * p, 0, 0, True)
    qp.settings.eps_abs = 1e-9
    qp.settings.max_iter = 10000
    qp.init(H, -AG.T @ b, None, None, None, None, None, np.zeros(4 * p), np.full(4 * p, 1e3))
    qp.solve()
    ok = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return (gen @ qp.results.x).reshape(p, 3) * weight_n, bool(ok)


def contact_state(
    robot: Robot,
    q: np.ndarray,
    fps: float,
    schedule: tuple[np.ndarray, tuple[str, ...]] | None = None,
    where: str = "trajectory",
) -> tuple[ContactState, np.ndarray]:
    """The contact state and the ``(T, P, 3)`` sole points; ``schedule`` = (contacts, names)."""
    soles = sole_points(robot)
    pts = sole_points_world(robot, q, soles)
    if schedule is not None and schedule[0] is not None:
        foot, point = schedule_points(
            robot, soles, np.asarray(schedule[0], bool), schedule[1], where
        )
        source = "trajectory"
    else:
        foot, point = detect_contacts(pts, soles.point_foot, fps)
        source = "heights"
    return ContactState(soles.foot_names, soles.point_foot, soles.local_m, foot, point, source), pts


def inverse_dynamics(
    robot: Robot,
    qpos: np.ndarray,
    fps: float,
    mu: float = 0.8,
    schedule: tuple[np.ndarray, tuple[str, ...]] | None = None,
    where: str = "trajectory",
) -> Dynamics:
    """Contact-consistent inverse dynamics of ``(T, 7 + n)`` qpos (config order) at ``fps``."""
    import pinocchio as pin

    model = robot.pin_model
    data = model.createData()
    q = pin_configurations(robot, qpos)
    v, a = finite_differences(model, q, fps)
    contacts, pts = contact_state(robot, q, fps, schedule, where)
    soles = sole_points(robot)
    mass = float(sum(inert.mass for inert in model.inertias))
    weight = mass * GRAVITY_M_S2
    lever = standing_com_height_m(robot)
    T, P, n = len(q), len(soles.local_m), robot.n_joints
    jv = robot.pin_v_index
    com = np.zeros((T, 3))
    needed = np.zeros((T, 6))
    forces = np.zeros((T, P, 3))
    tau_j = np.zeros((T, n))
    ok = np.ones(T, dtype=bool)
    for k in range(T):
        tau = pin.rnea(model, data, q[k], v[k], a[k])
        c = pin.centerOfMass(model, data, q[k], False)
        base = data.oMi[1]
        F = base.rotation @ tau[:3]
        n_o = base.rotation @ tau[3:6]
        com[k] = c
        needed[k, :3] = F
        needed[k, 3:] = n_o + np.cross(base.translation - c, F)
        act = np.flatnonzero(contacts.point[k])
        f, ok[k] = contact_forces_qp(needed[k], pts[k, act] - c, mu, lever, weight)
        forces[k, act] = f
        tau_c = tau.copy()
        if len(act):
            pin.computeJointJacobians(model, data, q[k])
            pin.updateFramePlacements(model, data)
            for fi, fid in enumerate(soles.foot_frame):
                mine = act[soles.point_foot[act] == fi]
                if not len(mine):
                    continue
                J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                o = data.oMf[fid].translation
                for i in mine:  # J_point = J_lin - [p - o]x J_ang
                    Jp = J[:3] - _skew(pts[k, i] - o) @ J[3:]
                    tau_c -= Jp.T @ forces[k, i]
        tau_j[k] = tau_c[jv]
    wrench_c = np.zeros((T, 6))
    rel = pts - com[:, None, :]
    wrench_c[:, :3] = forces.sum(axis=1)
    wrench_c[:, 3:] = np.cross(rel, forces).sum(axis=1)
    residual = needed - wrench_c
    zmp, outside = _zmp(needed, com, pts, contacts.point, weight)
    return Dynamics(
        t_s=np.arange(T) / fps,
        contacts=contacts,
        com_m=com,
        needed_wrench=needed,
        contact_force_n=forces,
        residual_wrench=residual,
        zmp_m=zmp,
        zmp_outside_m=outside,
        joint_torque_nm=tau_j,
        torque_limit_nm=np.asarray(robot.limits.torque_nm, dtype=float),
        friction_use=_friction_use(forces, contacts, mu, weight),
        qp_ok=ok,
        weight_n=weight,
        mu=mu,
    )


def _friction_use(
    forces: np.ndarray, contacts: ContactState, mu: float, weight_n: float
) -> np.ndarray:
    """Per frame, max over loaded feet in contact of |tangential| / (mu normal) of the
    foot's total force (a foot carrying under 1 % of the weight is left out: its ratio is
    the solver tolerance over almost nothing)."""
    T, F = contacts.foot.shape
    use = np.full((T, F), np.nan)
    for fi in range(F):
        tot = forces[:, contacts.point_foot == fi].sum(axis=1)  # (T, 3)
        fz = tot[:, 2]
        on = contacts.foot[:, fi] & (fz > FRICTION_MIN_LOAD_BW * weight_n)
        use[on, fi] = np.linalg.norm(tot[on, :2], axis=1) / (mu * fz[on])
    out = np.full(T, np.nan)
    have = ~np.all(np.isnan(use), axis=1)
    out[have] = np.nanmax(use[have], axis=1)
    return out


# --------------------------------------------------------------------------- ZMP
def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise) of 2-D points, monotone chain."""
    pts = sorted(map(tuple, np.round(points, 12)))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq):
        out: list[tuple[float, float]] = []
        for p in seq:
            while (
                len(out) >= 2
                and (
                    (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                    - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])
                )
                <= 0
            ):
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def closest_point_in_polygon(p: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """The point of the convex polygon ``hull`` (ccw, >= 1 vertex) closest to ``p``."""
    m = len(hull)
    if m == 1:
        return hull[0].copy()
    inside = m > 2
    best, best_d = hull[0], np.inf
    for i in range(m if m > 2 else 1):
        a, b = hull[i], hull[(i + 1) % m]
        e = b - a
        if m > 2 and e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0]) < 0:
            inside = False
        t = min(max(float(np.dot(p - a, e) / max(np.dot(e, e), 1e-18)), 0.0), 1.0)
        c = a + t * e
        dist = float(np.hypot(*(p - c)))
        if dist < best_d:
            best, best_d = c, dist
    return p.copy() if inside else best


def distance_outside_polygon(p: np.ndarray, hull: np.ndarray) -> float:
    """Distance (m) from ``p`` to the convex polygon ``hull`` (ccw); 0 inside."""
    if len(hull) == 0:
        return float("nan")
    if len(hull) == 1:
        return float(np.linalg.norm(p - hull[0]))
    inside = True
    best = np.inf
    m = len(hull)
    for i in range(m if m > 2 else 1):
        a, b = hull[i], hull[(i + 1) % m]
        e = b - a
        if m > 2 and e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0]) < 0:
            inside = False
        t = np.clip(np.dot(p - a, e) / max(np.dot(e, e), 1e-18), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(p - (a + t * e))))
    return 0.0 if (m > 2 and inside) else best


def _zmp(
    needed: np.ndarray, com: np.ndarray, pts: np.ndarray, point_on: np.ndarray, weight: float
) -> tuple[np.ndarray, np.ndarray]:
    """ZMP of the needed wrench on ``z = 0`` and its distance outside the support polygon."""
    T = len(needed)
    F = needed[:, :3]
    n_origin = needed[:, 3:] + np.cross(com, F)  # moment about the world origin
    zmp = np.full((T, 2), np.nan)
    outside = np.full(T, np.nan)
    for k in range(T):
        if F[k, 2] < FLIGHT_FORCE_BW * weight or not point_on[k].any():
            continue
        zmp[k] = (-n_origin[k, 1] / F[k, 2], n_origin[k, 0] / F[k, 2])
        outside[k] = distance_outside_polygon(zmp[k], convex_hull(pts[k, point_on[k], :2]))
    return zmp, outside


# --------------------------------------------------------------------------- metrics
def _stats(x: np.ndarray) -> tuple[float, float, float]:
    x = x[np.isfinite(x)]
    if not len(x):
        return float("nan"), float("nan"), float("nan")
    return float(np.mean(x)), float(np.percentile(x, 95)), float(np.max(x))


def dynamics_metrics(dyn: Dynamics, joint_names: tuple[str, ...]) -> dict:
    """The ``metrics.json`` entries of docs/dynamics.md."""
    res_f = np.linalg.norm(dyn.residual_wrench[:, :3], axis=1) / dyn.weight_n
    res_t = np.linalg.norm(dyn.residual_wrench[:, 3:], axis=1)
    ratio = np.abs(dyn.joint_torque_nm) / dyn.torque_limit_nm
    worst = ratio.max(axis=1) if ratio.size else np.zeros(len(res_f))
    contact_any = dyn.contacts.foot.any(axis=1)
    defined = np.isfinite(dyn.zmp_outside_m)
    fm, fp, fx = _stats(res_f)
    tm, tp, tx = _stats(res_t)
    zm, zp, zx = _stats(dyn.zmp_outside_m)
    um, up, ux = _stats(dyn.friction_use)
    both = dyn.contacts.foot.all(axis=1)
    return {
        "frames": len(res_f),
        "body_weight_n": dyn.weight_n,
        "mu": dyn.mu,
        "contacts_source": dyn.contacts.source,
        "residual_force_mean_bw": fm,
        "residual_force_p95_bw": fp,
        "residual_force_max_bw": fx,
        "residual_torque_mean_nm": tm,
        "residual_torque_p95_nm": tp,
        "residual_torque_max_nm": tx,
        "residual_frames_pct": 100.0 * float(np.mean(res_f > 0.05)),
        "zmp_outside_pct": 100.0 * float(np.mean(dyn.zmp_outside_m[defined] > 1e-9))
        if defined.any()
        else 0.0,
        "zmp_outside_mean_m": zm,
        "zmp_outside_p95_m": zp,
        "zmp_outside_max_m": zx if defined.any() else 0.0,
        "zmp_defined_pct": 100.0 * float(np.mean(defined)),
        "torque_ratio_max": float(worst.max()),
        "torque_ratio_p95": float(np.percentile(worst, 95)),
        "torque_over_pct": 100.0 * float(np.mean(worst > 1.0)),
        "torque_ratio_max_per_joint": dict(zip(joint_names, ratio.max(axis=0).tolist())),
        "friction_use_mean": um,
        "friction_use_p95": up,
        "friction_use_max": ux,
        "contact_pct": dict(
            zip(dyn.contacts.foot_names, (100.0 * dyn.contacts.foot.mean(axis=0)).tolist())
        ),
        "double_support_pct": 100.0 * float(np.mean(both)),
        "flight_pct": 100.0 * float(np.mean(~contact_any)),
        "qp_failed_frames": int(np.sum(~dyn.qp_ok)),
    }
