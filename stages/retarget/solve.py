"""Whole-trajectory retargeting of one clip: mapping -> contacts -> warm start -> NLP.

``retarget_nlp(motion, robot, ...)`` is what the ``retarget`` stage and the benchmark call.
Weights are in physical units: position errors per m^2, rotation errors per squared
Frobenius norm, accelerations per (rad/s^2)^2 (or (m/s^2)^2), so they do not change with
the output frame rate.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np

from stages.motion import Motion, quat
from stages.retarget.compiled import compiled_frame_model
from stages.retarget.contacts import foot_contacts
from stages.retarget.frame_model import pack_params
from stages.retarget.mapping import ORIENTED, Targets, map_motion
from stages.retarget.solver import (
    DYNAMICS_BACKENDS,
    Backend,
    Problem,
    Windowing,
    WindowStats,
    make_backend,
    solve,
    unsupported,
)
from stages.retarget.solver.constraints import violated, violations
from stages.retarget.solver.problem import CONVERGED, objective
from stages.retarget.solver.selfcollision import (
    SELF_COLLISION_BACKENDS,
    SELF_COLLISION_MARGIN_M,
    self_collision_model,
)

#: Default cost weights; ``keypoint_scale`` multiplies ``position`` per keypoint.
#: Accelerations 2e-5 (was 2e-4): that smoothing weight priced a 100 rad/s^2 joint
#: acceleration like a 10 cm hand error and cut the amplitude of every fast limb motion
#: (docs/retargeting.md, "Fidelity to the human"; chosen by leave-one-out over the shipped
#: clips and both robots). The rest pull stays: without it the joints the keypoints do not
#: determine (wrists) wander. ``direction`` weighs the limb-direction residuals (squared
#: difference of unit vectors, ~ rad^2): 20, chosen by leave-one-out over the shipped clips
#: and both robots (benchmarks/fidelity_loo.py); without them a keypoint its chain cannot
#: reach is met by turning the limbs above it away from the human's directions.
DEFAULT_WEIGHTS: dict[str, float] = {
    "position": 100.0,
    "rotation": 2.0,
    "rest": 0.05,
    "base_rotation": 0.01,
    "acceleration": 2e-5,
    "base_acceleration": 2e-5,
    "direction": 20.0,
}
KEYPOINT_SCALE: dict[str, float] = {
    "pelvis": 2.0, "chest": 1.0, "head": 0.3,
    "left_shoulder": 0.5, "right_shoulder": 0.5, "left_elbow": 1.0, "right_elbow": 1.0,
    "left_hand": 2.0, "right_hand": 2.0, "left_hip": 0.5, "right_hip": 0.5,
    "left_knee": 1.0, "right_knee": 1.0, "left_foot": 4.0, "right_foot": 4.0,
}  # fmt: skip
#: ``rotation`` multiplied per oriented keypoint on its x and y axes (heading and tilt); the
#: up axis (tilt alone) always has the full weight. All 1 (the Frobenius norm of R - R*):
#: the leave-one-out over the shipped clips kept the feet's heading at full weight. Lower,
#: the legs follow the human's directions more closely and the toes turn away from the
#: human's (0.3: up to 9.5 deg more than mink's; benchmarks/fidelity_loo.py).
HEADING_SCALE: dict[str, float] = {
    "pelvis": 1.0, "chest": 1.0, "left_foot": 1.0, "right_foot": 1.0,
}  # fmt: skip


#: A repair after the solve (base lift, joint clip) larger than this is a violation.
LIFT_TOLERANCE_M = 1e-3  # the ground family's tolerance (solver.constraints)
CLIP_TOLERANCE_RAD = 1e-4  # the position family's tolerance


class Repair(NamedTuple):
    """What was changed after the solve: the base lift onto the floor, the joint clip."""

    lift_m: np.ndarray  # (T,) base raised, m
    clip_rad: np.ndarray  # (T, n) joint angle moved onto its limit, rad

    def metrics(self, joint_names: tuple[str, ...]) -> dict[str, Any]:
        """``post_lift_m`` / ``post_clip_rad`` (largest), the frames and values beyond the
        tolerances and the clipped joints with their largest amount."""
        per_joint = self.clip_rad.max(axis=0) if len(self.clip_rad) else np.zeros(len(joint_names))
        return {
            "post_lift_m": float(self.lift_m.max(initial=0.0)),
            "post_lift_frames": int(np.sum(self.lift_m > LIFT_TOLERANCE_M)),
            "post_clip_rad": float(self.clip_rad.max(initial=0.0)),
            "post_clip_values": int(np.sum(self.clip_rad > CLIP_TOLERANCE_RAD)),
            "post_clip_joints": {j: float(a) for j, a in zip(joint_names, per_joint) if a > 0},
        }


class Result(NamedTuple):
    """A retargeted clip."""

    qpos: np.ndarray  # (T, 7 + n): base xyz m, quat wxyz, joints rad (config order)
    targets: Targets
    contact: np.ndarray  # (T, 2) bool
    windows: list[WindowStats]
    seconds: dict[str, float]  # map, nlp (warm start + solve), total, cpu
    max_violation: dict[str, float]  # per constraint family, of the solver's own output
    repair: Repair
    objective: float  # the NLP's cost of the solver's output over the whole clip

    @property
    def converged(self) -> bool:
        """Every window converged and no constraint family is violated over the clip."""
        return all(w.status == CONVERGED for w in self.windows) and not violated(self.max_violation)


def base_reference(robot: Any, targets: Targets) -> tuple[np.ndarray, np.ndarray]:
    """Reference base orientation (T, 4) wxyz and base position guess (T, 3), m.

    The base body's orientation is taken from the oriented keypoint on the base body
    (Qinglong: the chest; G1: the pelvis), else from the pelvis target.
    """
    from stages.retarget.mapping import robot_reference

    base = robot.config.base_body
    on_base = [k for k in ORIENTED if robot.keypoints[k].moving_body == base]
    k = on_base[0] if on_base else "pelvis"
    R_kp = targets.rotations[:, ORIENTED.index(k)]
    R_base = R_kp @ robot.keypoints[k].rotation.T if on_base else R_kp
    q_ref = quat.canonical(quat.from_matrix(R_base))
    ref = robot_reference(robot)
    names = list(robot.keypoint_names)
    pelvis_t = targets.positions_m[:, names.index("pelvis")]
    pos = pelvis_t - np.einsum("tij,j->ti", R_base, ref["pos"]["pelvis"])
    return q_ref, pos


def make_params(
    robot: Any, targets: Targets, weights: dict[str, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame parameter matrix and the reference quaternions."""
    q_ref, _ = base_reference(robot, targets)
    w_pos = np.array(
        [weights["position"] * KEYPOINT_SCALE.get(k, 1.0) for k in robot.keypoint_names]
    )
    w_up = np.full(len(ORIENTED), weights["rotation"])
    w_rot = w_up * np.array([HEADING_SCALE.get(k, 1.0) for k in ORIENTED])
    P = pack_params(targets.positions_m, targets.rotations, q_ref, w_pos, w_rot, w_up,
                    weights["rest"], weights["base_rotation"], weights["direction"])  # fmt: skip
    return P, q_ref


def retarget_nlp(
    motion: Motion,
    robot: Any,
    fps: float = 30.0,
    weights: dict[str, float] | None = None,
    window: int = 200,
    overlap: int = 30,
    solver_options: dict[str, Any] | None = None,
    skeleton: dict[str, str] | None = None,
    mapping_overrides: dict[str, Any] | None = None,
    solver: str = "banded",
    workers: int = 1,
    backend: Backend | None = None,
    dynamics: str = "none",
    zmp_margin_m: float = 0.02,
    self_collision: bool = False,
    self_collision_margin_m: float = SELF_COLLISION_MARGIN_M,
    mu: float = 0.8,
) -> Result:
    """Retarget one clip by the windowed whole-trajectory NLP.

    ``solver``: a backend of ``stages.retarget.solver`` (``banded``, the default,
    ``fatrop`` or ``ipopt``; ``solver_options`` are that solver's own options). ``workers`` > 1 solves segments of
    the clip in that many processes (``solver.windows``). ``backend``: an already built
    backend for this robot (a benchmark reuses one so that IPOPT's and fatrop's NLPs are
    built once per window length, as within one long clip). ``seconds["cpu"]`` is the CPU time of
    this process and of the workers it forked for the solve: on a loaded machine it
    measures the per-core cost that wall time does not. ``dynamics``: ``none`` (kinematic) or
    ``zmp`` (the ZMP in the stance schedule's support polygon shrunk by ``zmp_margin_m``, a
    ballistic COM in flight: ``solver.zmp_banded``, ``solver.zmp``;
    ``solver.DYNAMICS_BACKENDS`` says which solver takes which mode).
    ``self_collision``: the ``self_collision_m`` family (``solver.selfcollision``: every
    pair of the robot's collision geoms at least ``self_collision_margin_m`` apart; the
    ``banded`` solver only).
    """
    cpu = time.process_time()
    w = {**DEFAULT_WEIGHTS, **(weights or {})}
    tic = time.perf_counter()
    targets = map_motion(motion, robot, fps, skeleton, mapping_overrides)
    contact = foot_contacts(targets.human_feet_m, fps)
    fm = compiled_frame_model(robot)
    support, dyn = None, None
    if dynamics != "none":
        from stages.retarget.contacts import stance_schedule
        from stages.retarget.solver.body import body_model
        from stages.retarget.solver.zmp import support_schedule
        from stages.retarget.solver.zmp_banded import DynamicsModel

        if dynamics not in DYNAMICS_BACKENDS:
            raise ValueError(unsupported(dynamics, solver))
        support = support_schedule(robot, *stance_schedule(robot, targets.human_feet_m, fps))
        # the banded family's needed wrench has the links' rotational inertia, IPOPT's point masses
        body = body_model(robot, fps, zmp_margin_m, rotational=solver == "banded")
        dyn = DynamicsModel(dynamics, body)
    if self_collision and solver not in SELF_COLLISION_BACKENDS:
        raise ValueError(f"solver {solver!r} has no self_collision family; use solver: banded")
    sc = self_collision_model(robot, self_collision_margin_m) if self_collision else None
    backend = backend or make_backend(solver, fm, robot, solver_options, dyn)
    P, q_ref = make_params(robot, targets, w)
    _, base_pos = base_reference(robot, targets)
    t_map = time.perf_counter() - tic
    n_frames = targets.positions_m.shape[0]
    lim = robot.limits
    lower = np.concatenate([np.full(6, -np.inf), lim.lower_rad])
    upper = np.concatenate([np.full(6, np.inf), lim.upper_rad])
    x0 = np.zeros((fm.nx, n_frames))
    x0[0:3] = base_pos.T
    margin = 0.1 * (lim.upper_rad - lim.lower_rad)  # start off the limits: no stuck joints
    x0[6:] = np.clip(robot.rest_pose, lim.lower_rad + margin, lim.upper_rad - margin)[:, None]
    s_acc = np.full(fm.nx, np.sqrt(w["acceleration"]) * fps**2)
    s_acc[0:6] = np.sqrt(w["base_acceleration"]) * fps**2
    vel = np.minimum(lim.velocity_rad_s, 1e3) * 0.99 / fps
    pr = Problem(fm, np.ascontiguousarray(P.T), x0.T.copy(), s_acc, lower, upper, vel, contact,
                 support, dyn, sc)  # fmt: skip
    tic, cpu_workers = time.perf_counter(), _children_cpu_seconds()
    x, stats = solve(pr, backend, Windowing(window, overlap), workers)
    t_nlp = time.perf_counter() - tic
    cpu_workers = _children_cpu_seconds() - cpu_workers
    whole = pr.window(0, n_frames, 0)
    max_violation, cost = violations(fm, x, whole), objective(fm, x, whole)
    x = x.T.copy()
    lift = lift_to_ground(fm, x, P, margin_m=0.0)  # within the solver's ground tolerance
    qpos = to_qpos(fm, x, P)
    clip = np.maximum(0.0, np.maximum(qpos[:, 7:] - lim.upper_rad, lim.lower_rad - qpos[:, 7:]))
    qpos[:, 7:] = np.clip(qpos[:, 7:], lim.lower_rad, lim.upper_rad)
    seconds = {"map": t_map, "nlp": t_nlp, "total": t_map + t_nlp,
               "cpu": time.process_time() - cpu + cpu_workers}  # fmt: skip
    return Result(qpos, targets, contact, stats, seconds, max_violation, Repair(lift, clip), cost)


def _children_cpu_seconds() -> float:
    """CPU time of this process's finished (joined) children, s: the forked workers when
    taken around the solve (and not the compiler of a first run)."""
    import resource

    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ch.ru_utime + ch.ru_stime


def lift_to_ground(fm: Any, x: np.ndarray, P: np.ndarray, margin_m: float = 1e-4) -> np.ndarray:
    """Raise each frame's base until its foot collision points are on or above the floor.

    A vertical shift of the base moves every point by the same amount and changes no
    joint, velocity or horizontal foot position; it removes the sub-millimetre violations
    the solver's tolerance allows. Frames already clear are not moved. Returns the lift
    of each frame, m.
    """
    from stages.retarget.frame_model import GROUND_POINTS

    g = np.asarray(fm.ground.map(x.shape[1])(x, P)[0])
    n_feet = fm.n_ground - len(GROUND_POINTS)  # foot points first, then the limb points
    low = (g[:n_feet] - fm.ground_lower_m[:n_feet, None]).min(axis=0)
    lift = np.where(low < margin_m, margin_m - low, 0.0)
    x[2] += lift
    return lift


def to_qpos(fm: Any, x: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Frame variables (nx, T) -> qpos (T, 7 + n) with unit quaternions (w >= 0)."""
    q = np.asarray(fm.q_full.map(x.shape[1])(x, P)).T
    q[:, 3:7] = quat.canonical(quat.normalize(q[:, 3:7]))
    return q
