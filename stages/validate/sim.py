"""MuJoCo PD tracking of a reference with a free, assisted or fixed base.

Control law per joint (config order), evaluated every simulation step from the state at
the start of the step: ``tau = clip(Kp (q_d - q) + Kd (qd_d - qd), -tau_max, tau_max)``.

It is executed by MuJoCo itself: each joint's MJCF actuator (a ``motor``, ``position`` or
``general`` one, whatever the file says) is rewritten into a joint-space affine servo
``force = ctrl - Kp q - Kd qd`` with gear 1 and ``forcerange = +-tau_max``, and ``ctrl`` is
the feed-forward part ``Kp q_d + Kd qd_d``, known in advance from the reference. So the loop
only copies one row per step, MuJoCo clips the torque, and the ``implicitfast``
integrator treats the ``Kd`` term implicitly (explicit Euler goes unstable when
``Kd dt / I`` exceeds 2, e.g. G1's wrists at 2 ms). ``tau_max`` is the smallest of the
robot config's torque limit and any limit the MJCF sets (motor ``ctrlrange``, actuator
``forcerange``, joint ``actuatorfrcrange``).

Modes:

* ``free``: the base is the MJCF free joint, unactuated. Does the robot stay up?
* ``assisted``: as ``free`` plus a spring-damper wrench on the base body pulling it to the
  reference pose (critically damped, natural frequency ``assist_freq_hz``, stiffness
  scaled by the robot's mass and rotational inertia); the wrench it needed is logged.
* ``fixed``: the free joint is removed (MjSpec) and the base body is bolted to the world at
  the first frame's base pose, for upper-body motions.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np

from stages.motion import quat
from stages.validate.reference import Reference

if TYPE_CHECKING:
    import mujoco

    from stages.robot import Robot
    from stages.validate.wbc import WbcController

Mode = Literal["free", "assisted", "fixed"]


class SimModelError(ValueError):
    """The robot's MuJoCo model cannot be simulated as asked (the message names the fix)."""


class SimModel(NamedTuple):
    """A compiled model ready for PD tracking, with name-resolved indices (config order)."""

    model: mujoco.MjModel
    mode: Mode
    qpos_index: np.ndarray  # (n,) into qpos
    dof_index: np.ndarray  # (n,) into qvel
    actuator_index: np.ndarray  # (n,) into ctrl
    base_body: int  # body id of the floating base
    base_qpos: int  # qpos address of the free joint (-1 in fixed mode)
    base_dof: int  # dof address of the free joint (-1 in fixed mode)
    torque_limit_nm: np.ndarray  # (n,)
    kp: np.ndarray  # (n,) N m/rad
    kd: np.ndarray  # (n,) N m s/rad
    mjcf_actuators: tuple[str, ...]  # (n,) kind of the MJCF actuator each servo replaced
    fixed_base_pos_m: np.ndarray  # (3,) fixed mode: where the base is bolted
    fixed_base_quat_wxyz: np.ndarray  # (4,)


class SimLog(NamedTuple):
    """What the loop recorded at ``L`` logged steps (state at the start of each)."""

    step_index: np.ndarray  # (L,) simulation step k, t = k dt
    t_s: np.ndarray  # (L,)
    base_pos_m: np.ndarray  # (L, 3)
    base_quat_wxyz: np.ndarray  # (L, 4)
    joints_rad: np.ndarray  # (L, n) config order
    joint_vel_rad_s: np.ndarray  # (L, n)
    torque_nm: np.ndarray  # (L, n) applied (clipped) joint torques
    assist_force_n: np.ndarray  # (L, 3) world, at the base origin (zeros unless assisted)
    assist_torque_nm: np.ndarray  # (L, 3) world, about the base origin
    foot_contact: np.ndarray  # (L, F) bool, foot F touching the floor
    sole_centre_m: np.ndarray  # (L, F, 3) centre of each foot's sole points, world
    ground_penetration_m: np.ndarray  # (L,) deepest robot-floor contact (>= 0)
    self_contacts: np.ndarray  # (L,) robot-robot contact count
    self_pairs: dict[str, int]  # "bodyA|bodyB" -> logged steps in contact
    dt_s: float
    n_steps: int  # steps simulated (fewer than the reference's when stopped on a fall)
    wall_s: float  # wall-clock time of the stepping loop
    cpu_s: float  # CPU time of this process during the loop (shared machines: time slices)
    assist_gains: dict[str, float]
    reference_steps: int  # steps the reference asked for
    stopped_on_fall: bool  # the loop ended at the first logged fallen instant


def build_model(
    robot: Robot,
    mode: Mode,
    kp: np.ndarray,
    kd: np.ndarray,
    fixed_base_pos_m=(0.0, 0.0, 1.0),
    fixed_base_quat_wxyz=(1.0, 0.0, 0.0, 0.0),
    integrator: Literal["implicitfast", "euler"] = "implicitfast",
    timestep_s: float | None = None,
) -> SimModel:
    """Compile the floor scene for ``mode`` and turn every joint's actuator into a PD servo.

    ``timestep_s``: the simulation (and controller) step; None = the MJCF's ``<option>``."""
    import copy

    import mujoco

    if mode not in ("free", "assisted", "fixed"):
        raise SimModelError(f"mode must be 'free', 'assisted' or 'fixed', got {mode!r}")
    base_name = robot.config.base_body
    if mode == "fixed":
        spec = robot.mj_spec()  # robot.yaml's self-collision exclusions included
        body = spec.body(base_name)
        for j in list(body.joints):
            if j.type == mujoco.mjtJoint.mjJNT_FREE:
                spec.delete(j)
        for key in list(spec.keys):  # keyframes hold the free joint's qpos: now the wrong size
            spec.delete(key)
        body.pos = np.asarray(fixed_base_pos_m, dtype=float)
        body.quat = quat.normalize(np.asarray(fixed_base_quat_wxyz, dtype=float))
        m = spec.compile()
        src = robot.mj_model
        for name in robot.joint_names:  # carry robot.yaml's limit overrides across
            a, b = src.joint(name).id, m.joint(name).id
            m.jnt_range[b], m.jnt_limited[b] = src.jnt_range[a], src.jnt_limited[a]
            m.jnt_actfrcrange[b] = src.jnt_actfrcrange[a]
            m.jnt_actfrclimited[b] = src.jnt_actfrclimited[a]
    else:
        m = copy.copy(robot.mj_model)  # never touch the robot's cached model
    if timestep_s is not None:
        m.opt.timestep = float(timestep_s)
    m.opt.integrator = {
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
    }[integrator]
    m.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_ENERGY)  # not used; costs ~15 %

    jid = np.array([m.joint(n).id for n in robot.joint_names])
    by_joint = {
        int(m.actuator_trnid[a, 0]): a
        for a in range(m.nu)
        if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
    }
    missing = [n for n, j in zip(robot.joint_names, jid) if j not in by_joint]
    if missing:
        raise SimModelError(f"{robot.config.mjcf_path}: no actuator drives joints {missing}")
    act = np.array([by_joint[j] for j in jid])
    kinds = tuple(_actuator_kind(m, a) for a in act)
    limit = _torque_limits(robot, m, act, jid)

    driven = set(act.tolist())
    for a in range(m.nu):  # actuators on other transmissions: switched off
        if a not in driven:
            m.actuator_gainprm[a] = 0.0
            m.actuator_biasprm[a] = 0.0
    for i, a in enumerate(act):
        m.actuator_dyntype[a] = mujoco.mjtDyn.mjDYN_NONE
        m.actuator_gaintype[a] = mujoco.mjtGain.mjGAIN_FIXED
        m.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_gear[a] = (1.0, 0, 0, 0, 0, 0)
        m.actuator_gainprm[a] = 0.0
        m.actuator_gainprm[a, 0] = 1.0
        m.actuator_biasprm[a] = 0.0
        m.actuator_biasprm[a, 1] = -kp[i]
        m.actuator_biasprm[a, 2] = -kd[i]
        m.actuator_ctrllimited[a] = 0
        m.actuator_actlimited[a] = 0
        m.actuator_forcelimited[a] = 1
        m.actuator_forcerange[a] = (-limit[i], limit[i])

    base = m.body(base_name).id
    base_qpos = base_dof = -1
    if mode != "fixed":
        j = m.body_jntadr[base]
        if j < 0 or m.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE:
            raise SimModelError(
                f"{robot.config.mjcf_path}: base body {base_name} has no free joint"
            )
        base_qpos, base_dof = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
    return SimModel(
        model=m,
        mode=mode,
        qpos_index=m.jnt_qposadr[jid].copy(),
        dof_index=m.jnt_dofadr[jid].copy(),
        actuator_index=act,
        base_body=base,
        base_qpos=base_qpos,
        base_dof=base_dof,
        torque_limit_nm=limit,
        kp=np.asarray(kp, dtype=float),
        kd=np.asarray(kd, dtype=float),
        mjcf_actuators=kinds,
        fixed_base_pos_m=np.asarray(fixed_base_pos_m, dtype=float),
        fixed_base_quat_wxyz=quat.normalize(np.asarray(fixed_base_quat_wxyz, dtype=float)),
    )


def simulate(
    sm: SimModel,
    robot: Robot,
    ref: Reference,
    log_every: int = 5,
    assist_freq_hz: float = 3.0,
    stop_on_fall: tuple[float, float] | None = None,
    controller: WbcController | None = None,
) -> SimLog:
    """Track ``ref`` (sampled at the model's timestep) from its first instant.

    ``controller``: a whole-body controller (``wbc.WbcController``) computing the joint
    torques every step from the measured state and the feet's contact switches; the
    model's servos must then have zero gains (``ctrl`` = torque). None = the PD servos.

    ``stop_on_fall = (drop_m, tilt_rad)``: end the loop at the first logged instant where
    the base is more than ``drop_m`` below the reference base or its z axis more than
    ``tilt_rad`` from the reference's (the fall test of ``metrics.fall_check``; the logs
    end with that instant). Ignored in fixed mode, which cannot fall.
    """
    import copy

    import mujoco

    assisted = sm.mode == "assisted"
    m = copy.copy(sm.model) if assisted else sm.model  # the assist adds base damping
    d = mujoco.MjData(m)
    n_steps = ref.n
    _set_initial_state(sm, d, ref)

    if controller is None:
        ctrl = np.zeros((n_steps, m.nu))
        ctrl[:, sm.actuator_index] = sm.kp * ref.joints_rad + sm.kd * ref.joint_vel_rad_s

    feet = list(robot.config.feet.values())
    foot_body = np.array([m.body(f.body).id for f in feet], dtype=int)
    sole_centre_local = np.array([np.mean(f.sole_points_m, axis=0) for f in feet]).reshape(-1, 3)
    foot_of_body = np.full(m.nbody, -1)
    for fi, b in enumerate(foot_body):  # a foot is its body and everything below it
        for c in range(m.nbody):
            p = c
            while p > 0 and p != b:
                p = m.body_parentid[p]
            if p == b:
                foot_of_body[c] = fi
    geom_body = m.geom_bodyid
    robot_root = m.body_rootid[sm.base_body]
    on_robot = m.body_rootid[geom_body] == robot_root  # (ngeom,) geoms of the robot
    foot_of_geom = foot_of_body[geom_body]  # (ngeom,) foot index or -1
    # (ngeom, ngeom): the foot a contact between two geoms touches the floor with, or -1
    off_robot = ~on_robot
    foot_of_pair = np.where(
        off_robot[None, :],
        foot_of_geom[:, None],
        np.where(off_robot[:, None], foot_of_geom[None, :], -1),
    )
    touching = np.zeros(len(feet), dtype=bool)  # the feet's contact switches
    act = sm.actuator_index

    gains = _assist_gains(m, d, sm, assist_freq_hz) if assisted else {}
    assist = _Assist(m, sm, ref, gains) if assisted else None
    if assist is not None:
        assist.bind(d)

    log_k = np.arange(0, n_steps, max(1, int(log_every)))
    L, n, F = len(log_k), len(sm.qpos_index), len(feet)
    qpos_log = np.zeros((L, m.nq))
    qvel_log = np.zeros((L, m.nv))
    tau_log = np.zeros((L, n))
    applied_log = np.zeros((L, 6))  # assisted: qfrc_applied on the base dofs
    foot_contact = np.zeros((L, F), dtype=bool)
    foot_xpos, foot_xmat = np.zeros((L, F, 3)), np.zeros((L, F, 9))
    penetration = np.zeros(L)
    n_self = np.zeros(L, dtype=int)
    pair_steps: dict[tuple[int, int], int] = {}  # (body a, body b) -> logged steps
    check_fall = stop_on_fall is not None and sm.base_qpos >= 0
    if check_fall:
        drop_m, tilt_rad = stop_on_fall
        z_ref = quat.rotate(ref.base_quat_wxyz[log_k], np.array([0.0, 0.0, 1.0]))  # (L, 3)
        h_ref = ref.base_pos_m[log_k, 2]
        cos_tilt = float(np.cos(tilt_rad))
        a = sm.base_qpos
    stopped = False

    li = 0
    k = -1
    next_log = log_k[0] if L else -1
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n_steps):
        if controller is None:
            d.ctrl[:] = ctrl[k]
        else:
            touching[:] = False
            if d.ncon:  # contacts of the last step: a foot geom against a non-robot geom
                g = d.contact.geom
                f = foot_of_pair[g[:, 0], g[:, 1]]
                touching[f[f >= 0]] = True
            d.ctrl[act] = controller.step(k, d.qpos, d.qvel, touching)
        if assist is not None:
            assist.apply(k)
        logging = k == next_log
        if logging:
            qpos_log[li] = d.qpos
            qvel_log[li] = d.qvel
            if assist is not None:
                applied_log[li] = assist.f_all
            if check_fall:  # base z axis = 3rd column of R(w, x, y, z)
                w, x, y, z = d.qpos[a + 3 : a + 7]
                n2 = w * w + x * x + y * y + z * z
                zr = z_ref[li]
                cos_t = (
                    2.0 * (x * z + w * y) * zr[0]
                    + 2.0 * (y * z - w * x) * zr[1]
                    + (w * w - x * x - y * y + z * z) * zr[2]
                ) / n2
                stopped = h_ref[li] - d.qpos[a + 2] > drop_m or cos_t < cos_tilt
        mujoco.mj_step(m, d)
        if logging:  # after the step: forces, contacts and xpos belong to the state at t_k
            tau_log[li] = d.actuator_force[sm.actuator_index]
            foot_xpos[li] = d.xpos[foot_body]
            foot_xmat[li] = d.xmat[foot_body]
            if d.ncon:
                g = d.contact.geom
                dist = d.contact.dist
                robot_geom = on_robot[g]  # (ncon, 2)
                floor = robot_geom.sum(axis=1) == 1
                selfc = robot_geom.all(axis=1)
                if floor.any():
                    penetration[li] = max(0.0, float(-dist[floor].min()))
                    rg = np.where(robot_geom[floor, 0], g[floor, 0], g[floor, 1])
                    f = foot_of_body[geom_body[rg]]
                    foot_contact[li, f[f >= 0]] = True
                if selfc.any():
                    n_self[li] = int(selfc.sum())
                    for ba, bb in geom_body[g[selfc]].tolist():
                        key = (ba, bb) if ba < bb else (bb, ba)
                        pair_steps[key] = pair_steps.get(key, 0) + 1
            li += 1
            next_log = log_k[li] if li < L else -1
            if stopped:
                break
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if stopped:  # the logs end with the fallen instant
        log_k = log_k[:li]
        qpos_log, qvel_log, tau_log = qpos_log[:li], qvel_log[:li], tau_log[:li]
        applied_log, foot_contact = applied_log[:li], foot_contact[:li]
        foot_xpos, foot_xmat = foot_xpos[:li], foot_xmat[:li]
        penetration, n_self = penetration[:li], n_self[:li]
    R_feet = foot_xmat.reshape(-1, F, 3, 3)
    sole_centre = foot_xpos + np.einsum("lfij,fj->lfi", R_feet, sole_centre_local)
    if assist is not None:
        wrench_log = assist.wrench_world(qpos_log, qvel_log, applied_log)
    else:
        wrench_log = np.zeros((len(log_k), 6))
    pairs: dict[str, int] = {}
    for (ba, bb), c in pair_steps.items():
        na, nb = sorted((m.body(ba).name, m.body(bb).name))
        pairs[f"{na}|{nb}"] = pairs.get(f"{na}|{nb}", 0) + c

    base_pos, base_quat = _base_pose(sm, qpos_log)
    return SimLog(
        step_index=log_k,
        t_s=ref.t_s[log_k],
        base_pos_m=base_pos,
        base_quat_wxyz=base_quat,
        joints_rad=qpos_log[:, sm.qpos_index],
        joint_vel_rad_s=qvel_log[:, sm.dof_index],
        torque_nm=tau_log,
        assist_force_n=wrench_log[:, :3],
        assist_torque_nm=wrench_log[:, 3:],
        foot_contact=foot_contact,
        sole_centre_m=sole_centre,
        ground_penetration_m=penetration,
        self_contacts=n_self,
        self_pairs=pairs,
        dt_s=float(m.opt.timestep),
        n_steps=k + 1,
        wall_s=wall,
        cpu_s=cpu,
        assist_gains=gains,
        reference_steps=n_steps,
        stopped_on_fall=stopped,
    )


def _set_initial_state(sm: SimModel, d, ref: Reference) -> None:
    """Start at the reference's first instant, with its velocities."""
    d.qpos[sm.qpos_index] = ref.joints_rad[0]
    d.qvel[sm.dof_index] = ref.joint_vel_rad_s[0]
    if sm.base_qpos >= 0:
        a, v = sm.base_qpos, sm.base_dof
        d.qpos[a : a + 3] = ref.base_pos_m[0]
        d.qpos[a + 3 : a + 7] = ref.base_quat_wxyz[0]
        d.qvel[v : v + 3] = ref.base_lin_vel_m_s[0]  # free joint: linear velocity in world
        # ... and angular velocity in the body frame
        d.qvel[v + 3 : v + 6] = quat.rotate(
            quat.conjugate(ref.base_quat_wxyz[0]), ref.base_ang_vel_rad_s[0]
        )


def _base_pose(sm: SimModel, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Logged base position and orientation (wxyz); the bolted pose in fixed mode."""
    if sm.base_qpos < 0:
        L = len(qpos)
        return np.tile(sm.fixed_base_pos_m, (L, 1)), np.tile(sm.fixed_base_quat_wxyz, (L, 1))
    a = sm.base_qpos
    return qpos[:, a : a + 3].copy(), quat.normalize(qpos[:, a + 3 : a + 7])


def _assist_gains(m, d, sm: SimModel, freq_hz: float) -> dict[str, float]:
    """Critically damped base spring: ``k = M w^2``, ``c = 2 M w`` (linear, M = total mass)
    and ``k = I w^2``, ``c = 2 I w`` (rotational, I = mean principal value of the joint-space
    inertia's rotational block of the free joint at the first frame)."""
    import mujoco

    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    v = sm.base_dof
    mass = float(full[v, v])  # the free joint's translational block is M * I3
    inertia = float(np.mean(np.linalg.eigvalsh(full[v + 3 : v + 6, v + 3 : v + 6])))
    w = 2.0 * np.pi * freq_hz
    return {
        "freq_hz": freq_hz,
        "mass_kg": mass,
        "inertia_kg_m2": inertia,
        "k_lin_n_m": mass * w * w,
        "c_lin_n_s_m": 2.0 * mass * w,
        "k_rot_nm_rad": inertia * w * w,
        "c_rot_nm_s_rad": 2.0 * inertia * w,
    }


class _Assist:
    """The base spring-damper of ``assisted`` mode, split so that MuJoCo stays stable.

    Wrench at the base origin: force ``k_lin (p_d - p) + c_lin (v_d - v)``, torque
    ``k_rot e + c_rot (w_d - w)`` with ``e`` the rotation vector from the base to the
    reference orientation. The ``-c v`` and ``-c w`` parts are the free joint's
    ``dof_damping`` (integrated implicitly: the base alone is light, an explicit damper
    scaled by the whole robot's inertia would diverge), the rest goes to ``qfrc_applied``
    on the free joint's dofs (translation: world force at the origin; rotation: torque
    in the body frame), computed with MuJoCo's quaternion routines to keep the loop cheap.
    """

    def __init__(self, m, sm: SimModel, ref: Reference, gains: dict[str, float]) -> None:
        self.a, self.v = sm.base_qpos, sm.base_dof
        self.kl, self.cl = gains["k_lin_n_m"], gains["c_lin_n_s_m"]
        self.kr, self.cr = gains["k_rot_nm_rad"], gains["c_rot_nm_s_rad"]
        m.dof_damping[self.v : self.v + 3] += self.cl
        m.dof_damping[self.v + 3 : self.v + 6] += self.cr
        self.P = np.ascontiguousarray(ref.base_pos_m)
        self.V = np.ascontiguousarray(ref.base_lin_vel_m_s)
        self.Q = np.ascontiguousarray(ref.base_quat_wxyz)
        self.W = np.ascontiguousarray(ref.base_ang_vel_rad_s)
        self.CV = self.cl * self.V  # the reference-velocity parts of the damping
        self.CW = self.cr * self.W
        self.err = np.zeros(3)
        self.tmp = np.zeros(3)
        self.w_ref_body = np.zeros(3)
        self.q_inv = np.zeros(4)

    def bind(self, d) -> None:
        """Keep views into ``d`` (the loop then allocates nothing per step)."""
        import mujoco

        a, v = self.a, self.v
        self.p, self.q = d.qpos[a : a + 3], d.qpos[a + 3 : a + 7]
        self.f_lin, self.f_rot = d.qfrc_applied[v : v + 3], d.qfrc_applied[v + 3 : v + 6]
        self.f_all = d.qfrc_applied[v : v + 6]
        self.sub_quat, self.neg_quat = mujoco.mju_subQuat, mujoco.mju_negQuat
        self.rot_vec = mujoco.mju_rotVecQuat

    def apply(self, k: int) -> None:
        """Set ``qfrc_applied`` on the base dofs for step ``k`` (the explicit part):
        ``k_lin (P - p) + c_lin V`` and ``k_rot e + R^T c_rot W`` (body frame)."""
        np.subtract(self.P[k], self.p, out=self.tmp)
        self.tmp *= self.kl
        np.add(self.tmp, self.CV[k], out=self.f_lin)
        self.sub_quat(self.err, self.Q[k], self.q)  # body frame: q * exp(err) = q_ref
        self.neg_quat(self.q_inv, self.q)
        self.rot_vec(self.w_ref_body, self.CW[k], self.q_inv)
        self.err *= self.kr
        np.add(self.err, self.w_ref_body, out=self.f_rot)

    def wrench_world(self, qpos: np.ndarray, qvel: np.ndarray, applied: np.ndarray) -> np.ndarray:
        """``(L, 6)`` whole wrench (force, torque; world axes, at the base origin) from logged
        states and the logged explicit part ``applied`` (``qfrc_applied`` of the base dofs)."""
        v, a = self.v, self.a
        force = applied[:, :3] - self.cl * qvel[:, v : v + 3]
        torque_body = applied[:, 3:] - self.cr * qvel[:, v + 3 : v + 6]
        return np.concatenate([force, quat.rotate(qpos[:, a + 3 : a + 7], torque_body)], axis=1)


def _actuator_kind(m, a: int) -> str:
    """What the MJCF declared: ``motor``, ``position``, ``velocity`` or ``general``."""
    import mujoco

    gain, bias = m.actuator_gaintype[a], m.actuator_biastype[a]
    if m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE and gain == mujoco.mjtGain.mjGAIN_FIXED:
        if bias == mujoco.mjtBias.mjBIAS_NONE:
            return "motor"
        if bias == mujoco.mjtBias.mjBIAS_AFFINE:
            bp = m.actuator_biasprm[a]
            if bp[1] < 0 and np.isclose(-bp[1], m.actuator_gainprm[a, 0]):
                return "position"
            if bp[1] == 0 and bp[2] < 0:
                return "velocity"
    return "general"


def _torque_limits(robot: Robot, m, act: np.ndarray, jid: np.ndarray) -> np.ndarray:
    """Smallest positive limit among the config, the actuator and the joint (N m)."""
    cands = [np.where(robot.limits.torque_nm > 0, robot.limits.torque_nm, np.inf)]
    gear = np.abs(m.actuator_gear[act, 0])
    motor = np.array([_actuator_kind(m, a) == "motor" for a in act])
    ctrl_lim = np.abs(m.actuator_ctrlrange[act]).max(axis=1) * gear
    cands.append(np.where(motor & (m.actuator_ctrllimited[act] == 1), ctrl_lim, np.inf))
    force_lim = np.abs(m.actuator_forcerange[act]).max(axis=1) * gear
    cands.append(np.where(m.actuator_forcelimited[act] == 1, force_lim, np.inf))
    jnt_lim = np.abs(m.jnt_actfrcrange[jid]).max(axis=1)
    cands.append(np.where(m.jnt_actfrclimited[jid] == 1, jnt_lim, np.inf))
    limit = np.min(np.where(np.stack(cands) > 0, np.stack(cands), np.inf), axis=0)
    bad = [robot.joint_names[i] for i in np.flatnonzero(~np.isfinite(limit))]
    if bad:
        raise SimModelError(
            f"{robot.name}: no torque limit for joints {bad}; set limits.<joint>.torque_nm"
            " in robot.yaml"
        )
    return limit
