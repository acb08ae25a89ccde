"""The ``self_collision_m`` constraint family: the robot's own bodies kept apart, by MuJoCo.

Geometry is MuJoCo's own: every pair of the robot's collision geoms that MuJoCo's contact
filter lets collide (``contype`` / ``conaffinity``, not the same body, not parent and
child, not an MJCF ``<exclude>`` nor a robot.yaml ``self_collision_exclude``) is a candidate,
and its signed distance ``d`` (convex hulls of the meshes, exact: ``mj_geomDistance``,
GJK / EPA) must stay above the pair's clearance:

    c = d - clearance >= 0,   clearance = min(margin, d_rest / 2)

(``d_rest``: the pair's distance at the rest pose, so a pair that is near at rest by design,
e.g. two links of a wrist, is held to half of that instead of being pushed apart).

The distances are non-linear, their set of near pairs changes with the motion, and an exact
evaluation costs microseconds per pair, so the family is an active set linearised at a
point (``linearise``): per frame, a broad phase on bounding spheres (the geoms' AABB
spheres, from one ``mj_kinematics``) keeps the pairs within ``margin + DETECT_BUFFER_M`` (or
with a multiplier), and for those MuJoCo gives the distance and the witness points
``p_a``, ``p_b``; the row is ``c0 + dc/dx (x - x0)`` with ``dc/dx = n^T (J_b(p_b) - J_a(p_a))
dq/dx`` (``n`` the unit vector from ``p_a`` to ``p_b`` times the sign of ``d``; point
Jacobians from ``mj_jacBody``; ``dq/dx`` maps the frame variables onto MuJoCo's velocity
coordinates). Frames with no near pair cost one ``mj_kinematics`` and a sphere test. A
solver re-linearises at every multiplier update and judges convergence on exact distances
(``violation``).
"""

from __future__ import annotations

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
MOVE_TOL = 2e-3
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
    frame: np.ndarray  # (R,) int
    pair: np.ndarray  # (R,) int, index into SelfCollisionModel.pairs
    c0: np.ndarray  # (R,) d - clearance at X0, m
    J: np.ndarray  # (R, nx) dc/dx at X0
    # The witness points in their bodies' frames and the normal in the first body's frame,
    # which ``SelfCollisionModel.track`` moves with the bodies.
    pa: np.ndarray  # (R, 3)
    pb: np.ndarray  # (R, 3)
    n: np.ndarray  # (R, 3)
    X_exact: np.ndarray  # (W, nx) where each frame's pairs were last found by the narrow phase

    @classmethod
    def empty(cls, X0: np.ndarray) -> Linearisation:
        z, z3 = np.zeros(0, int), np.zeros((0, 3))
        return cls(X0, z, z, np.zeros(0), np.zeros((0, X0.shape[1])), z3, z3, z3, X0)

    def values(self, X: np.ndarray) -> np.ndarray:
        """(R,) linearised ``c`` at X."""
        dx = X[self.frame] - self.X0[self.frame]
        return self.c0 + np.einsum("ri,ri->r", self.J, dx)

    def predicted(self, dx: np.ndarray) -> np.ndarray:
        """(R,) change of the linearised ``c`` under the step dx (W, nx)."""
        return np.einsum("ri,ri->r", self.J, dx[self.frame])


class _Kinematics(NamedTuple):
    """MuJoCo poses of the frames of a window, what the distances and Jacobians need."""

    geom_pos: np.ndarray  # (F, n_geom, 3)
    geom_mat: np.ndarray  # (F, n_geom, 3, 3)
    anchor: np.ndarray  # (F, n_hinge, 3) world position of each hinge axis
    axis: np.ndarray  # (F, n_hinge, 3) world direction of each hinge axis
    body_pos: np.ndarray  # (F, n_body, 3)
    body_mat: np.ndarray  # (F, n_body, 3, 3)


class _Hits(NamedTuple):
    """Exact distances of the near (frame, pair)s: row k is frame ``t[k]``, pair ``pair[k]``."""

    t: np.ndarray  # (R,) index into the frames evaluated
    pair: np.ndarray  # (R,)
    dist: np.ndarray  # (R,) signed distance, m
    pa: np.ndarray  # (R, 3) witness point on the pair's first geom, world
    pb: np.ndarray  # (R, 3) on the second


class SelfCollisionModel:
    """Candidate geom pairs of a robot and the exact evaluation of their distances."""

    def __init__(self, robot: Any, margin_m: float) -> None:
        import mujoco

        self.robot, self.margin_m = robot, float(margin_m)
        m = robot.mj_spec().compile()  # robot.yaml's exclusions included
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
        base = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
        self.clearance = np.zeros(self.n_pairs)  # no clearance while measuring the rest pose
        self.detect = np.full(self.n_pairs, 1.0)
        X_rest = np.concatenate([base, rest])[None]
        hits = self._hits(X_rest, np.array([[1.0, 0, 0, 0]]))
        self.rest_distance = np.full(self.n_pairs, 1.0)
        self.rest_distance[hits.pair] = hits.dist
        self.clearance = np.minimum(self.margin_m, 0.5 * np.maximum(self.rest_distance, 0.0))
        self.detect = self.clearance + DETECT_BUFFER_M

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    def pair_names(self) -> list[str]:
        """``"bodyA|bodyB"`` per candidate pair."""
        from stages.robot.collision import pair_name

        return [pair_name(self.model, a, b) for a, b in self.pairs]

    def _kinematics(self, X: np.ndarray, P: np.ndarray) -> _Kinematics:
        """One ``mj_kinematics`` per frame of X (F, nx) with parameters P (F, n_param)."""
        import mujoco

        m, d = self.model, self.data
        f, ng, nh, nb = len(X), m.ngeom, len(self.hinge), m.nbody
        out = _Kinematics(np.empty((f, ng, 3)), np.empty((f, ng, 3, 3)), np.empty((f, nh, 3)),
                          np.empty((f, nh, 3)), np.empty((f, nb, 3)), np.empty((f, nb, 3, 3)))  # fmt: skip
        Q = np.zeros((f, m.nq))
        Q[:, :3] = X[:, :3]
        Q[:, 3:7] = base_quaternion(P[:, :4], X[:, 3:6])
        Q[:, self.robot.mj_qpos_index] = X[:, 6:]
        for t in range(f):
            d.qpos[:] = Q[t]
            mujoco.mj_kinematics(m, d)
            out.geom_pos[t] = d.geom_xpos
            out.geom_mat[t] = d.geom_xmat.reshape(ng, 3, 3)
            out.anchor[t] = d.xanchor[self.hinge]
            out.axis[t] = d.xaxis[self.hinge]
            out.body_pos[t] = d.xpos
            out.body_mat[t] = d.xmat.reshape(nb, 3, 3)
        return out

    def _broad_phase(self, kin: _Kinematics, forced: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """(frame, pair) candidates: bounding spheres, then the boxes' face axes (a lower
        bound on the distance of the two oriented boxes), within the pair's detection range;
        ``forced`` (F, n_pairs) bool adds pairs regardless."""
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        C = kin.geom_pos + np.einsum("tgij,gj->tgi", kin.geom_mat, self.centre)
        gap = np.linalg.norm(C[:, a] - C[:, b], axis=2) - self.radius[a] - self.radius[b]
        t, k = np.nonzero(gap < self.detect)
        ga, gb = a[k], b[k]
        Ra, Rb = kin.geom_mat[t, ga], kin.geom_mat[t, gb]
        ha, hb = self.half[ga], self.half[gb]
        Rab = np.abs(np.einsum("nji,njk->nik", Ra, Rb))  # |Ra^T Rb|
        d_ab = C[t, gb] - C[t, ga]
        in_a = np.abs(np.einsum("nji,nj->ni", Ra, d_ab)) - ha - np.einsum("nij,nj->ni", Rab, hb)
        in_b = np.abs(np.einsum("nji,nj->ni", Rb, d_ab)) - hb - np.einsum("nji,nj->ni", Rab, ha)
        sep = np.maximum(in_a.max(axis=1), in_b.max(axis=1))
        keep = sep < self.detect[k]
        t, k = t[keep], k[keep]
        if forced is not None:
            ft, fk = np.nonzero(forced)
            both = np.unique(np.concatenate([t * self.n_pairs + k, ft * self.n_pairs + fk]))
            t, k = np.divmod(both, self.n_pairs)
        return t, k

    def _hits(self, X: np.ndarray, P: np.ndarray, forced: np.ndarray | None = None,
              kin: _Kinematics | None = None) -> _Hits:  # fmt: skip
        """Exact distances (MuJoCo's narrow phase) of the broad phase's candidates that are
        within their detection range (or forced)."""
        import mujoco

        kin = kin if kin is not None else self._kinematics(X, P)
        t, k = self._broad_phase(kin, forced)
        m, d = self.model, self.data
        dist, ft = np.empty(len(t)), np.zeros(6)
        pts = np.empty((len(t), 6))
        limit = self.detect[k].copy()  # mj_geomDistance returns this when farther
        if forced is not None:
            limit[forced[t, k]] = 1.0
        last = -1
        for i in range(len(t)):
            if t[i] != last:
                last = t[i]
                d.geom_xpos[:] = kin.geom_pos[last]  # all the narrow phase reads
                d.geom_xmat[:] = kin.geom_mat[last].reshape(-1, 9)
            ga, gb = self.pairs[k[i]]
            dist[i] = mujoco.mj_geomDistance(m, d, ga, gb, limit[i], ft)
            pts[i] = ft
        hit = np.flatnonzero(dist < limit)
        return _Hits(t[hit], k[hit], dist[hit], pts[hit, :3], pts[hit, 3:])

    def linearise(self, X: np.ndarray, P: np.ndarray, mu: np.ndarray | None = None) -> Linearisation:
        """Rows of the near pairs of every frame of X (W, nx) with per-frame parameters
        P (W, n_param); ``mu`` (W, n_pairs) forces the pairs with a multiplier in."""
        kin = self._kinematics(X, P)
        h = self._hits(X, P, None if mu is None else mu > 0, kin)
        if not len(h.t):
            return Linearisation.empty(X.copy())
        v = h.pb - h.pa
        n = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
        n *= np.where(h.dist >= 0, 1.0, -1.0)[:, None]  # the direction in which d grows
        ba, bb = self.body[h.pair, 0], self.body[h.pair, 1]
        Ra, Rb = kin.body_mat[h.t, ba], kin.body_mat[h.t, bb]
        local = lambda R, v: np.einsum("rji,rj->ri", R, v)  # noqa: E731 (R^T v)
        pa, pb = local(Ra, h.pa - kin.body_pos[h.t, ba]), local(Rb, h.pb - kin.body_pos[h.t, bb])
        J = self._rows(X, kin, h.t, h.pair, h.pa, h.pb, n)
        return Linearisation(X.copy(), h.t, h.pair, h.dist - self.clearance[h.pair], J,
                             pa, pb, local(Ra, n), X.copy())  # fmt: skip

    def update(self, lin: Linearisation, X: np.ndarray, P: np.ndarray, mu: np.ndarray,
               move_tol: float = MOVE_TOL) -> Linearisation:  # fmt: skip
        """The rows at X: the narrow phase again on the frames that moved by more than
        ``move_tol`` (any variable, m or rad) since it last ran there, ``track`` on the others."""
        moved = np.abs(X - lin.X_exact).max(axis=1) > move_tol
        if not moved.any():
            return self.track(lin, X, P)
        idx = np.flatnonzero(moved)
        new = self.linearise(X[idx], P[idx], mu[idx])
        keep = ~moved[lin.frame]
        old = self.track(_rows(lin, keep), X, P)
        X_exact = lin.X_exact.copy()
        X_exact[idx] = X[idx]
        frame = np.concatenate([old.frame, idx[new.frame]])
        order = np.argsort(frame, kind="stable")
        cat = lambda a, b: np.concatenate([a, b])[order]  # noqa: E731
        return Linearisation(X.copy(), frame[order], cat(old.pair, new.pair), cat(old.c0, new.c0),
                             cat(old.J, new.J), cat(old.pa, new.pa), cat(old.pb, new.pb),
                             cat(old.n, new.n), X_exact)  # fmt: skip

    def track(self, lin: Linearisation, X: np.ndarray, P: np.ndarray) -> Linearisation:
        """The rows of ``lin`` re-evaluated at X with their witness points carried by the
        bodies: ``d = n . (p_b - p_a)`` with the normal turning with the first body (exact at
        the linearisation point, same first derivative; no narrow phase, so no new pair:
        ``linearise`` finds those). Costs one ``mj_kinematics`` per frame with rows."""
        if not len(lin.frame):
            return lin._replace(X0=X.copy())
        frames, t = np.unique(lin.frame, return_inverse=True)
        kin = self._kinematics(X[frames], P[frames])
        ba, bb = self.body[lin.pair, 0], self.body[lin.pair, 1]
        world = lambda b, v: np.einsum("rij,rj->ri", kin.body_mat[t, b], v)  # noqa: E731
        pa = kin.body_pos[t, ba] + world(ba, lin.pa)
        pb = kin.body_pos[t, bb] + world(bb, lin.pb)
        n = world(ba, lin.n)
        dist = np.einsum("ri,ri->r", n, pb - pa)
        J = self._rows(X[frames], kin, t, lin.pair, pa, pb, n)
        return lin._replace(X0=X.copy(), c0=dist - self.clearance[lin.pair], J=J)

    def _rows(self, X: np.ndarray, kin: _Kinematics, t: np.ndarray, pair: np.ndarray,
              pa: np.ndarray, pb: np.ndarray, n: np.ndarray) -> np.ndarray:  # fmt: skip
        """(R, nx) ``n^T (J_b(p_b) - J_a(p_a)) dq/dx`` of rows in frames t of X / kin."""
        g = self._point_rows(kin, t, self.body[pair, 1], pb, n)
        g -= self._point_rows(kin, t, self.body[pair, 0], pa, n)
        J = np.empty((len(t), X.shape[1]))
        J[:, :3] = g[:, :3]
        J[:, 3:6] = np.einsum("ri,rij->rj", g[:, 3:6], base_rate_map(X[t, 3:6]))
        J[:, 6:] = g[:, self.dof]
        return J

    def _point_rows(self, kin: _Kinematics, t: np.ndarray, body: np.ndarray, p: np.ndarray,
                    n: np.ndarray) -> np.ndarray:  # fmt: skip
        """(R, nv) n^T dp/dqvel of points p (R, 3) fixed on ``body`` in frames t."""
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
        h = self._hits(X, P)
        out = np.zeros(len(X))
        np.maximum.at(out, h.t, self.clearance[h.pair] - h.dist)
        return out


def _rows(lin: Linearisation, keep: np.ndarray) -> Linearisation:
    """The rows of ``lin`` marked in ``keep``."""
    return lin._replace(frame=lin.frame[keep], pair=lin.pair[keep], c0=lin.c0[keep],
                        J=lin.J[keep], pa=lin.pa[keep], pb=lin.pb[keep], n=lin.n[keep])  # fmt: skip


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
            if not (m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a]):
                continue
            if (min(ba, bb) << 16) + max(ba, bb) in excluded:
                continue
            out.append((a, b))
    return np.array(out, int).reshape(-1, 2)
