"""The ``self_collision_m`` constraint family: the robot's own bodies kept apart, by MuJoCo.

Geometry is MuJoCo's own: every pair of the robot's collision geoms that MuJoCo's contact
filter lets collide (``contype`` / ``conaffinity``, not the same body, not parent and
child, not an MJCF ``<exclude>`` nor a robot.yaml ``self_collision_exclude``) is a candidate,
and its signed distance ``d`` (convex hulls of the meshes, exact: ``mj_geomDistance``,
GJK / EPA) must stay above the pair's clearance:

    c = d - clearance >= 0,   clearance = min(margin, d_rest / 2)

(``d_rest``: the pair's distance at the rest pose, so a pair that is near at rest by design,
e.g. two links of a wrist, is held to half of that instead of being pushed apart), and at
most ``NEAR_CHAIN_CLEARANCE_M`` for two bodies at most two joints apart.

The distances are non-linear, their set of near pairs changes with the motion, and an exact
evaluation costs microseconds per pair, so the family is an active set linearised at a
point (``linearise``): per frame, a broad phase on bounding spheres (the geoms' AABB
spheres, from one ``mj_kinematics``) keeps the pairs within ``margin + DETECT_BUFFER_M`` (or
with a multiplier), and for those MuJoCo gives the distance and the witness points
``p_a``, ``p_b``; the row is ``c0 + dc/dx (x - x0)`` with ``dc/dx = n^T (J_b(p_b) - J_a(p_a))
dq/dx`` (``n`` the unit vector from ``p_a`` to ``p_b`` times the sign of ``d``; point
Jacobians from MuJoCo's joint axes and anchors; ``dq/dx`` maps the frame variables onto
MuJoCo's velocity coordinates). Frames with no near pair cost one ``mj_kinematics`` and a sphere test. At
every trial point a solver moves the rows (``update``: carried with the bodies while their
geoms moved little, exact again otherwise, new pairs where a frame moved) and judges
convergence on rows that are exact wherever a pair could be within its clearance
(``verify``); ``violation`` is a fresh exact measure.
"""

from __future__ import annotations

import copy
from typing import Any, NamedTuple

import numpy as np

#: Default clearance between two of the robot's own bodies, m (docs/retargeting.md,
#: "Self-collision": why 1 cm).
SELF_COLLISION_MARGIN_M = 0.01
#: Pairs within the clearance plus this are linearised, m: a step of the solver between
#: two linearisations moves a limb point by a few cm at most near the body.
DETECT_BUFFER_M = 0.03
#: A frame whose variables moved by more than this (m or rad) since the narrow phase last
#: ran on it is run again; below, its rows are carried with the bodies (``track``).
MOVE_TOL = 1e-2
#: The narrow phase measures a miss up to this far beyond the detection range, m (``slack``).
SLACK_RANGE_M = 0.05
#: A row whose two geoms moved relative to each other by at most this (m, ``_moved_by``)
#: since the narrow phase ran on it is carried with the bodies instead (second-order
#: error). Not 0: re-running the narrow phase on every near row at every trial point made
#: the rows jump between witness features and the solver thrash (Qinglong 86_01's second
#: window: 353 iterations against 38).
TRACK_TOL_M = 1e-2
#: Pairs whose bodies are at most this many joints apart in the tree (like parent and
#: child, which MuJoCo does not pair at all) are held to ``NEAR_CHAIN_CLEARANCE_M`` at most.
NEAR_CHAIN_JOINTS = 2
NEAR_CHAIN_CLEARANCE_M = 5e-3
#: The backends that take the family.
SELF_COLLISION_BACKENDS: tuple[str, ...] = ("banded",)


def self_collision_model(robot: Any, margin_m: float) -> SelfCollisionModel:
    """The robot's model for this clearance, built once per robot object and margin."""
    models = robot.derived(_models)
    if margin_m not in models:
        models[margin_m] = SelfCollisionModel(robot, margin_m)
    return models[margin_m]


def _models(robot: Any) -> dict[float, SelfCollisionModel]:
    return {}


class Linearisation(NamedTuple):
    """The near pairs of a window at ``X0``: row k is frame ``frame[k]``, pair ``pair[k]``."""

    X0: np.ndarray  # (W, nx) the linearisation point
    frame: np.ndarray  # (R,) int, sorted
    pair: np.ndarray  # (R,) int, index into SelfCollisionModel.pairs
    c0: np.ndarray  # (R,) d - clearance at X0, m
    J: np.ndarray  # (R, nx) dc/dx at X0
    # The witness points in their bodies' frames and the normal in the first body's frame,
    # which ``SelfCollisionModel.track`` moves with the bodies.
    pa: np.ndarray  # (R, 3)
    pb: np.ndarray  # (R, 3)
    n: np.ndarray  # (R, 3)
    # The second body's pose in the first body's frame when the narrow phase last ran on
    # the row (``_relative``): how far the pair moved since bounds the change of d.
    rel_R: np.ndarray  # (R, 3, 3)
    rel_p: np.ndarray  # (R, 3)
    c_exact: np.ndarray  # (R,) c there
    X_exact: np.ndarray  # (W, nx) where the broad phase last ran on each frame
    # (W, n_pairs) a lower bound on d - detect there (0: unknown or near), from the narrow
    # phase's misses: such a pair need not run again until its bodies moved that much.
    slack: np.ndarray
    body_R: np.ndarray  # (W, n_body, 3, 3) the bodies' orientations at X_exact
    body_p: np.ndarray  # (W, n_body, 3) and positions

    @classmethod
    def empty(cls, X0: np.ndarray, n_pairs: int = 0) -> Linearisation:
        z, z3, w = np.zeros(0, int), np.zeros((0, 3)), len(X0)
        return cls(X0, z, z, np.zeros(0), np.zeros((0, X0.shape[1])), z3, z3, z3,
                   np.zeros((0, 3, 3)), z3, np.zeros(0), X0, np.zeros((w, n_pairs)),
                   np.zeros((w, 0, 3, 3)), np.zeros((w, 0, 3)))  # fmt: skip

    def values(self, X: np.ndarray) -> np.ndarray:
        """(R,) linearised ``c`` at X."""
        dx = X[self.frame] - self.X0[self.frame]
        return self.c0 + np.einsum("ri,ri->r", self.J, dx)

    def predicted(self, dx: np.ndarray) -> np.ndarray:
        """(R,) change of the linearised ``c`` under the step dx (W, nx)."""
        return np.einsum("ri,ri->r", self.J, dx[self.frame])

    def rows(self, keep: np.ndarray) -> Linearisation:
        """The rows marked in ``keep``."""
        return self._replace(frame=self.frame[keep], pair=self.pair[keep], c0=self.c0[keep],
                             J=self.J[keep], pa=self.pa[keep], pb=self.pb[keep],
                             n=self.n[keep], rel_R=self.rel_R[keep],
                             rel_p=self.rel_p[keep], c_exact=self.c_exact[keep])  # fmt: skip


class _Kinematics(NamedTuple):
    """MuJoCo poses of some frames of a window, what the distances and Jacobians need."""

    frames: np.ndarray  # (F,) the window frames
    geom_pos: np.ndarray  # (F, n_geom, 3)
    geom_mat: np.ndarray  # (F, n_geom, 3, 3)
    anchor: np.ndarray  # (F, n_hinge, 3) world position of each hinge axis
    axis: np.ndarray  # (F, n_hinge, 3) world direction of each hinge axis
    body_pos: np.ndarray  # (F, n_body, 3)
    body_mat: np.ndarray  # (F, n_body, 3, 3)


class SelfCollisionModel:
    """Candidate geom pairs of a robot and the exact evaluation of their distances."""

    def __init__(self, robot: Any, margin_m: float) -> None:
        import mujoco

        self.robot, self.margin_m = robot, float(margin_m)
        m = copy.deepcopy(robot.mj_model)  # robot.yaml's exclusions included
        world = m.geom_bodyid == 0
        m.geom_contype[world] = 0  # the floor is the ground family's
        m.geom_conaffinity[world] = 0
        self.model, self.data = m, mujoco.MjData(m)
        self.pairs = candidate_pairs(m)  # (n_pairs, 2) geom ids
        self.body = m.geom_bodyid[self.pairs]  # (n_pairs, 2)
        self.centre = m.geom_aabb[:, :3].copy()  # the geoms' bounding boxes, geom frame
        self.half = m.geom_aabb[:, 3:].copy()
        self.radius = np.linalg.norm(self.half, axis=1)
        free = np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
        self.root = int(m.jnt_bodyid[free[0]])
        self.hinge = np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
        self.hinge_dof = m.jnt_dofadr[self.hinge]
        self.ancestor = _ancestor_joints(m, self.hinge)  # (n_body, n_hinge) bool
        self.dof = np.asarray(robot.mj_dof_index)
        rest = np.zeros(robot.n_joints)
        for name, v in robot.config.rest_pose_rad.items():
            rest[robot.joint_index(name)] = v
        X_rest = np.concatenate([[0.0, 0.0, 2.0, 0.0, 0.0, 0.0], rest])[None]
        kin = self._kinematics(X_rest, np.array([[1.0, 0, 0, 0]]))
        # Each geom's bounding sphere in its body's frame (``_moved_by``).
        self.sphere = m.geom_pos + np.einsum("gij,gj->gi", _geom_mats(m), self.centre)
        every = np.arange(self.n_pairs)
        # (1 m: or farther)
        self.rest_distance = self._narrow(
            kin, np.zeros(self.n_pairs, int), every, np.ones(self.n_pairs)
        )[0]
        self.clearance = np.minimum(self.margin_m, 0.5 * np.maximum(self.rest_distance, 0.0))
        # joints between the pair's two bodies (moving one and not the other)
        self.n_between = (self.ancestor[self.body[:, 0]] ^ self.ancestor[self.body[:, 1]]).sum(1)
        near = self.n_between <= NEAR_CHAIN_JOINTS
        self.clearance[near] = np.minimum(self.clearance[near], NEAR_CHAIN_CLEARANCE_M)
        self.detect = self.clearance + DETECT_BUFFER_M

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    def pair_names(self) -> list[str]:
        """``"bodyA|bodyB"`` per candidate pair."""
        from stages.robot.collision import pair_name

        return [pair_name(self.model, a, b) for a, b in self.pairs]

    def _moved_by(self, k: np.ndarray, R0: np.ndarray, p0: np.ndarray, R1: np.ndarray,
                  p1: np.ndarray) -> np.ndarray:  # fmt: skip
        """(N,) how far, at most, any point of pair k's geoms moved relative to the other geom
        when the second body's pose in the first body's frame went from (R0, p0) to (R1, p1),
        m: ``|(R1 - R0) c + p1 - p0| + |R1 - R0| r`` for the bounding sphere (c, r) of the
        second geom (or of the first, in the inverse poses, whichever is smaller; ``|R1 - R0|``
        = 2 sin(angle / 2) = sqrt(3 - tr(R0^T R1))). A signed distance changes by at most
        that (it is 1-Lipschitz in the points of either body)."""
        turn = np.sqrt(np.maximum(3.0 - np.einsum("nij,nij->n", R0, R1), 0.0))
        ga, gb = self.pairs[k, 0], self.pairs[k, 1]
        cb, ca = self.sphere[gb], self.sphere[ga]
        shift_b = np.einsum("nij,nj->ni", R1 - R0, cb) + p1 - p0
        # the first geom in the second body's frame: R^T (c - p)
        shift_a = np.einsum("nji,nj->ni", R1, ca - p1) - np.einsum("nji,nj->ni", R0, ca - p0)
        return np.minimum(np.linalg.norm(shift_b, axis=1) + turn * self.radius[gb],
                          np.linalg.norm(shift_a, axis=1) + turn * self.radius[ga])  # fmt: skip

    def _kinematics(
        self, X: np.ndarray, P: np.ndarray, frames: np.ndarray | None = None
    ) -> _Kinematics:
        """One ``mj_kinematics`` per frame in ``frames`` (default all) of X (W, nx) with
        parameters P (W, n_param)."""
        import mujoco

        frames = np.arange(len(X)) if frames is None else frames
        m, d = self.model, self.data
        f, ng, nh, nb = len(frames), m.ngeom, len(self.hinge), m.nbody
        out = _Kinematics(frames, np.empty((f, ng, 3)), np.empty((f, ng, 3, 3)),
                          np.empty((f, nh, 3)), np.empty((f, nh, 3)), np.empty((f, nb, 3)),
                          np.empty((f, nb, 3, 3)))  # fmt: skip
        Q = np.zeros((f, m.nq))
        Q[:, :3] = X[frames, :3]
        Q[:, 3:7] = base_quaternion(P[frames, :4], X[frames, 3:6])
        Q[:, self.robot.mj_qpos_index] = X[frames, 6:]
        for i in range(f):
            d.qpos[:] = Q[i]
            mujoco.mj_kinematics(m, d)
            out.geom_pos[i] = d.geom_xpos
            out.geom_mat[i] = d.geom_xmat.reshape(ng, 3, 3)
            out.anchor[i] = d.xanchor[self.hinge]
            out.axis[i] = d.xaxis[self.hinge]
            out.body_pos[i] = d.xpos
            out.body_mat[i] = d.xmat.reshape(nb, 3, 3)
        return out

    def _broad_phase(self, kin: _Kinematics, sel: np.ndarray, reach: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """(kin frame, pair) candidates among the kin frames ``sel``: bounding spheres, then
        the boxes' face axes (a lower bound on the distance of two oriented boxes), within
        ``reach`` (per pair; default the detection range)."""
        reach = self.detect if reach is None else reach
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        C = kin.geom_pos[sel] + (kin.geom_mat[sel] @ self.centre[:, :, None])[..., 0]
        gap = np.linalg.norm(C[:, a] - C[:, b], axis=2) - self.radius[a] - self.radius[b]
        i, k = np.nonzero(gap < reach)
        t = sel[i]
        ga, gb = a[k], b[k]
        Ra, Rb = kin.geom_mat[t, ga], kin.geom_mat[t, gb]
        ha, hb = self.half[ga], self.half[gb]
        Rab = np.abs(Ra.transpose(0, 2, 1) @ Rb)  # |Ra^T Rb|
        d_ab = C[i, gb] - C[i, ga]
        in_a = np.abs((d_ab[:, None] @ Ra)[:, 0]) - ha - (Rab @ hb[:, :, None])[..., 0]
        in_b = np.abs((d_ab[:, None] @ Rb)[:, 0]) - hb - (ha[:, None] @ Rab)[:, 0]
        keep = np.maximum(in_a.max(axis=1), in_b.max(axis=1)) < reach[k]
        return t[keep], k[keep]

    def _narrow(self, kin: _Kinematics, t: np.ndarray, k: np.ndarray,
                limit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """MuJoCo's distance (at most ``limit``: farther pairs return it) and witness points
        (R, 6) of pairs k in kin frames t (sorted): (dist, points)."""
        import mujoco

        m, d = self.model, self.data
        dist, ft, pts = np.empty(len(t)), np.zeros(6), np.empty((len(t), 6))
        last, distance = -1, mujoco.mj_geomDistance
        ga, gb = self.pairs[k, 0].tolist(), self.pairs[k, 1].tolist()
        for i, (ti, lim) in enumerate(zip(t.tolist(), limit.tolist())):
            if ti != last:
                last = ti
                d.geom_xpos[:] = kin.geom_pos[ti]  # all the narrow phase reads
                d.geom_xmat[:] = kin.geom_mat[ti].reshape(-1, 9)
            dist[i] = distance(m, d, ga[i], gb[i], lim, ft)
            pts[i] = ft
        return dist, pts

    def _relative(self, kin: _Kinematics, t: np.ndarray, k: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """Pair k's second body's pose in its first body's frame, in kin frames t."""
        ba, bb = self.body[k, 0], self.body[k, 1]
        return _relative(kin.body_mat[t, ba], kin.body_pos[t, ba], kin.body_mat[t, bb],
                         kin.body_pos[t, bb])  # fmt: skip

    def _found(self, X: np.ndarray, kin: _Kinematics, t: np.ndarray, k: np.ndarray,
               mu: np.ndarray | None, slack: np.ndarray) -> Linearisation:  # fmt: skip
        """Rows of the candidates (kin frame t, pair k) that the narrow phase finds within
        their detection range (or within 1 m, with a multiplier); the others' distance
        beyond it (up to ``SLACK_RANGE_M``) goes into ``slack`` (W, n_pairs), in place."""
        forced = np.zeros(len(t), bool) if mu is None else mu[kin.frames[t], k] > 0
        limit = np.where(forced, 1.0, self.detect[k] + SLACK_RANGE_M)
        dist, pts = self._narrow(kin, t, k, limit)
        hit = np.flatnonzero(forced | (dist < self.detect[k]))
        slack[kin.frames[t], k] = np.maximum(dist - self.detect[k], 0.0)
        slack[kin.frames[t[hit]], k[hit]] = 0.0
        t, k, dist, pa_w, pb_w = t[hit], k[hit], dist[hit], pts[hit, :3], pts[hit, 3:]
        v = pb_w - pa_w
        n = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
        n *= np.where(dist >= 0, 1.0, -1.0)[:, None]  # the direction in which d grows
        ba, bb = self.body[k, 0], self.body[k, 1]
        Ra, Rb = kin.body_mat[t, ba], kin.body_mat[t, bb]
        local = lambda R, v: np.einsum("rji,rj->ri", R, v)  # noqa: E731 (R^T v)
        frame = kin.frames[t]
        c = dist - self.clearance[k]
        rel_R, rel_p = self._relative(kin, t, k)
        return Linearisation(X, frame, k, c, self._jacobian(X, kin, t, k, pa_w, pb_w, n),
                             local(Ra, pa_w - kin.body_pos[t, ba]),
                             local(Rb, pb_w - kin.body_pos[t, bb]), local(Ra, n),
                             rel_R, rel_p, c, X, slack, kin.body_mat, kin.body_pos)  # fmt: skip

    def linearise(
        self, X: np.ndarray, P: np.ndarray, mu: np.ndarray | None = None
    ) -> Linearisation:
        """Rows of the near pairs of every frame of X (W, nx) with per-frame parameters
        P (W, n_param); ``mu`` (W, n_pairs) forces the pairs with a multiplier in."""
        kin = self._kinematics(X, P)
        t, k = self._broad_phase(kin, np.arange(len(X)))
        t, k = self._with_forced(t, k, kin, mu)
        return self._found(X.copy(), kin, t, k, mu, np.zeros((len(X), self.n_pairs)))

    def _with_forced(self, t: np.ndarray, k: np.ndarray, kin: _Kinematics,
                     mu: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """The candidates plus the pairs with a multiplier in the kin frames, sorted."""
        if mu is None:
            return t, k
        i, fk = np.nonzero(mu[kin.frames] > 0)
        both = np.unique(np.concatenate([t * self.n_pairs + k, i * self.n_pairs + fk]))
        return np.divmod(both, self.n_pairs)

    def update(self, lin: Linearisation, X: np.ndarray, P: np.ndarray, mu: np.ndarray,
               move_tol: float = MOVE_TOL, track_tol: float = TRACK_TOL_M) -> Linearisation:  # fmt: skip
        """The rows at X. A row whose two geoms moved relative to each other by at most
        ``track_tol`` since the narrow phase last ran on it (``_moved_by``: from the two
        bodies' relative pose then and now), or that cannot be active (no multiplier, and
        its exact clearance then exceeds that motion), is carried with the bodies
        (``track``); the others run the narrow phase again, and so do the new pairs of the
        frames whose variables moved by more than ``move_tol`` since the broad phase last
        ran there (but not the narrow phase's earlier misses that are still farther than
        the detection range by more than their geoms moved since: ``slack``)."""
        X = X.copy()
        moved = np.abs(X - lin.X_exact).max(axis=1) > move_tol
        frames = np.union1d(np.flatnonzero(moved), lin.frame)
        if not frames.size:
            return lin._replace(X0=X)
        kin = self._kinematics(X, P, frames)
        at = np.searchsorted(frames, lin.frame)  # each row's kin frame
        drift = self._moved_by(lin.pair, lin.rel_R, lin.rel_p, *self._relative(kin, at, lin.pair))
        idle = (mu[lin.frame, lin.pair] <= 0) & (lin.c_exact > drift)
        carried = (drift <= track_tol) | idle
        slack, body_R, body_p = lin.slack.copy(), lin.body_R.copy(), lin.body_p.copy()
        mf = np.flatnonzero(moved)
        mk = np.searchsorted(frames, mf)  # the moved frames' kin frames
        i, k = np.nonzero(slack[mf] > 0)  # still lower bounds once their geoms' motion is off
        if i.size:
            f, ba, bb = mf[i], self.body[k, 0], self.body[k, 1]
            before = _relative(body_R[f, ba], body_p[f, ba], body_R[f, bb], body_p[f, bb])
            now = self._relative(kin, mk[i], k)
            slack[f, k] = np.maximum(slack[f, k] - self._moved_by(k, *before, *now), 0.0)
        body_R[mf], body_p[mf] = kin.body_mat[mk], kin.body_pos[mk]
        t, k = self._broad_phase(kin, mk)
        far = slack[kin.frames[t], k] > 0  # the narrow phase's misses that cannot be near
        t, k = self._with_forced(t[~far], k[~far], kin, np.where(moved[:, None], mu, 0.0))
        key = t * self.n_pairs + k
        keep = lin.rows(carried)
        redo = np.unique(np.concatenate([key, (at * self.n_pairs + lin.pair)[~carried]]))
        redo = redo[~np.isin(redo, (at * self.n_pairs + lin.pair)[carried])]
        t, k = np.divmod(redo, self.n_pairs)
        new = self._found(X, kin, t, k, mu, slack)
        old = self._tracked(keep, X, kin, at[carried])
        X_exact = lin.X_exact.copy()
        X_exact[moved] = X[moved]
        frame = np.concatenate([old.frame, new.frame])
        order = np.argsort(frame, kind="stable")
        cat = lambda a, b: np.concatenate([a, b])[order]  # noqa: E731
        return Linearisation(X, frame[order], cat(old.pair, new.pair), cat(old.c0, new.c0),
                             cat(old.J, new.J), cat(old.pa, new.pa), cat(old.pb, new.pb),
                             cat(old.n, new.n), cat(old.rel_R, new.rel_R),
                             cat(old.rel_p, new.rel_p), cat(old.c_exact, new.c_exact),
                             X_exact, slack, body_R, body_p)  # fmt: skip

    def verify(self, lin: Linearisation, X: np.ndarray, P: np.ndarray, mu: np.ndarray
               ) -> Linearisation:  # fmt: skip
        """The rows at X with nothing left to a model: every pair with a multiplier, every
        row that moved and could be within its clearance, and every candidate of a frame
        that moved without a lower bound on its distance (``slack``) runs the narrow
        phase; what is carried is bounded there by its exact distance minus how far its
        geoms moved since. What a solver's convergence test reads (instead of a fresh
        ``linearise``, which runs the narrow phase on every candidate again)."""
        return self.update(lin, X, P, mu, move_tol=0.0, track_tol=0.0)

    def track(self, lin: Linearisation, X: np.ndarray, P: np.ndarray) -> Linearisation:
        """The rows of ``lin`` re-evaluated at X with their witness points carried by the
        bodies: ``d = n . (p_b - p_a)`` with the normal turning with the first body (exact at
        the point the narrow phase ran, same first derivative; no narrow phase, so no new
        pair: ``linearise`` finds those). Costs one ``mj_kinematics`` per frame with rows."""
        if not len(lin.frame):
            return lin._replace(X0=X.copy())
        frames, at = np.unique(lin.frame, return_inverse=True)
        return self._tracked(lin, X.copy(), self._kinematics(X, P, frames), at)

    def _tracked(
        self, lin: Linearisation, X: np.ndarray, kin: _Kinematics, t: np.ndarray
    ) -> Linearisation:
        """``track`` with the kinematics at hand (row r in kin frame t[r])."""
        ba, bb = self.body[lin.pair, 0], self.body[lin.pair, 1]
        world = lambda b, v: np.einsum("rij,rj->ri", kin.body_mat[t, b], v)  # noqa: E731
        pa = kin.body_pos[t, ba] + world(ba, lin.pa)
        pb = kin.body_pos[t, bb] + world(bb, lin.pb)
        n = world(ba, lin.n)
        dist = np.einsum("ri,ri->r", n, pb - pa)
        J = self._jacobian(X, kin, t, lin.pair, pa, pb, n)
        return lin._replace(X0=X, c0=dist - self.clearance[lin.pair], J=J)

    def _jacobian(self, X: np.ndarray, kin: _Kinematics, t: np.ndarray, pair: np.ndarray,
                  pa: np.ndarray, pb: np.ndarray, n: np.ndarray) -> np.ndarray:  # fmt: skip
        """(R, nx) ``n^T (J_b(p_b) - J_a(p_a)) dq/dx`` of rows in kin frames t."""
        g = self._point_rows(kin, t, self.body[pair, 1], pb, n)
        g -= self._point_rows(kin, t, self.body[pair, 0], pa, n)
        J = np.empty((len(t), X.shape[1]))
        J[:, :3] = g[:, :3]
        J[:, 3:6] = np.einsum("ri,rij->rj", g[:, 3:6], base_rate_map(X[kin.frames[t], 3:6]))
        J[:, 6:] = g[:, self.dof]
        return J

    def _point_rows(self, kin: _Kinematics, t: np.ndarray, body: np.ndarray, p: np.ndarray,
                    n: np.ndarray) -> np.ndarray:  # fmt: skip
        """(R, nv) n^T dp/dqvel of points p (R, 3) fixed on ``body`` in kin frames t."""
        out = np.zeros((len(t), self.model.nv))
        out[:, :3] = n  # free joint: world linear velocity
        r = p - kin.body_pos[t, self.root]
        out[:, 3:6] = np.einsum("rji,rj->ri", kin.body_mat[t, self.root], np.cross(r, n))  # body w
        # hinge j: n . (axis_j x (p - anchor_j)) = (p - anchor_j) . (n x axis_j)
        ax = kin.axis[t]
        na = np.stack([n[:, None, 1] * ax[..., 2] - n[:, None, 2] * ax[..., 1],
                       n[:, None, 2] * ax[..., 0] - n[:, None, 0] * ax[..., 2],
                       n[:, None, 0] * ax[..., 1] - n[:, None, 1] * ax[..., 0]], axis=-1)  # fmt: skip
        rel = p[:, None, :] - kin.anchor[t]
        out[:, self.hinge_dof] = np.einsum("rjk,rjk->rj", rel, na) * self.ancestor[body]
        return out

    def violation(self, X: np.ndarray, P: np.ndarray) -> np.ndarray:
        """(W,) exact clearance violation per frame, max over pairs of ``clearance - d``, >= 0."""
        kin = self._kinematics(X, P)
        t, k = self._broad_phase(kin, np.arange(len(X)), self.clearance)
        dist, _ = self._narrow(kin, t, k, self.clearance[k])
        out = np.zeros(len(X))
        np.maximum.at(out, t, np.maximum(self.clearance[k] - dist, 0.0))
        return out


def _ancestor_joints(m: Any, hinge: np.ndarray) -> np.ndarray:
    """(n_body, n_hinge) bool: hinge j moves body b (j on the path from the root to b)."""
    out = np.zeros((m.nbody, len(hinge)), bool)
    col = {int(j): i for i, j in enumerate(hinge)}
    for b in range(m.nbody):
        a = b
        while a > 0:
            for j in range(m.body_jntadr[a], m.body_jntadr[a] + m.body_jntnum[a]):
                if j in col:
                    out[b, col[j]] = True
            a = m.body_parentid[a]
    return out


def _relative(Ra: np.ndarray, pa: np.ndarray, Rb: np.ndarray, pb: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Poses (Rb, pb) in the frames (Ra, pa): ``Ra^T Rb``, ``Ra^T (pb - pa)``."""
    return Ra.transpose(0, 2, 1) @ Rb, ((pb - pa)[:, None] @ Ra)[:, 0]


def _geom_mats(m: Any) -> np.ndarray:
    """(n_geom, 3, 3) each geom's orientation in its body's frame."""
    import mujoco

    out = np.empty((m.ngeom, 9))
    for g in range(m.ngeom):
        mujoco.mju_quat2Mat(out[g], m.geom_quat[g])
    return out.reshape(-1, 3, 3)


def base_quaternion(q_ref: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(..., 4) unit base quaternions wxyz ``q_ref * [1, w/2]`` (frame_model's parametrisation)."""
    from stages.motion import quat

    e = np.concatenate([np.ones(np.shape(w)[:-1] + (1,)), 0.5 * np.asarray(w)], axis=-1)
    return quat.normalize(quat.multiply(q_ref, e))


def base_rate_map(w: np.ndarray) -> np.ndarray:
    """(..., 3, 3) d(body-frame angular velocity)/dw of the base quaternion
    ``q_ref * [1, w/2]``: ``(I - [w/2]x) / (1 + |w|^2 / 4)``."""
    h = 0.5 * np.asarray(w, float)
    z = np.zeros(h.shape[:-1])
    skew = np.stack([np.stack([z, -h[..., 2], h[..., 1]], -1),
                     np.stack([h[..., 2], z, -h[..., 0]], -1),
                     np.stack([-h[..., 1], h[..., 0], z], -1)], -2)  # fmt: skip
    return (np.eye(3) - skew) / (1.0 + np.einsum("...i,...i->...", h, h))[..., None, None]


def candidate_pairs(m: Any) -> np.ndarray:
    """(n, 2) geom pairs of robot bodies that MuJoCo's contact filter lets collide."""
    excluded = {int(s) for s in m.exclude_signature}
    geoms = [g for g in range(m.ngeom)
             if m.geom_bodyid[g] != 0 and (m.geom_contype[g] or m.geom_conaffinity[g])]  # fmt: skip
    out = []
    for i, a in enumerate(geoms):
        for b in geoms[i + 1 :]:
            ba, bb = int(m.geom_bodyid[a]), int(m.geom_bodyid[b])
            if ba == bb or m.body_parentid[ba] == bb or m.body_parentid[bb] == ba:
                continue
            if not (
                m.geom_contype[a] & m.geom_conaffinity[b]
                or m.geom_contype[b] & m.geom_conaffinity[a]
            ):
                continue
            if (min(ba, bb) << 16) + max(ba, bb) in excluded:
                continue
            out.append((a, b))
    return np.array(out, int).reshape(-1, 2)
