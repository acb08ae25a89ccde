"""The banded solver's ZMP family (``dynamics: zmp``): a contact wrench the floor can supply.

``body.needed_wrench`` gives the contact wrench that frames t - 1, t, t + 1 need at frame
t (the links' masses and rotational inertia, body weights); ``win.support`` (the stance
schedule) the shrunk sole points in contact. ``ZmpFamily`` (``families.BandedFamily``) states "the ZMP is inside
their support polygon, the floor only pushes; in flight the COM is ballistic" as smooth
rows a Gauss-Newton model can follow:

* per interior frame in contact, for each edge ``s_j -> s_k`` (counter-clockwise) of the
  convex hull of the sole points in contact at the current variables,
  ``cross(s_k - s_j, N - f_z (s_j - o)) / |s_k - s_j| >= 0``, with ``N = f_z (zmp - o)``
  from the needed moment about ``o`` (the ZMP's distance inside that edge times the
  vertical force in body weights, m), and ``f_z >= 0``; collinear contact points (a heel
  or a toe edge alone) get the segment's two end rows as well, a single point two
  equalities;
* in flight the needed force is zero (a ballistic COM), three equalities.

Row slot ``j`` is the hull edge that starts at sole point ``j``, so a row keeps its
multiplier while the hull keeps its vertices (stance feet do not slide). Units: every row
is body weights x m: the edge rows the ZMP's distance inside the edge (m) times the
vertical force (body weights), i.e. the moment about the edge the floor supplies, the
flight and ``f_z`` rows the needed force (body weights) times the standing COM height
``l``. One unit for all rows gives them one stiffness per unit of COM acceleration: a
flight row in m per frame^2 of COM (the ``zmp_m`` measure's unit) would be ``l fps^2 / g``
(~50) times softer than the edge rows, whose ZMP moves by that much per unit of it, and
the augmented Lagrangian then needs hundreds of multiplier updates to lift a jump's COM
onto its ballistic arc against the tracking (CMU 01_01). The tolerance is half the
``zmp_m`` measure's (``constraints.py``: the ZMP's distance outside times the vertical
force when it is below one body weight; the COM's ballistic error in m per frame^2,
which a flight row within tolerance meets ~50 times over).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from stages.retarget.solver.body import BodyModel, Wrench, needed_wrench
from stages.retarget.solver.families import EQUALITY, INEQUALITY, Rows

#: Sole points closer than this (m) are one point of the support polygon.
SAME_POINT_M = 1e-6


class DynamicsModel(NamedTuple):
    """What a window needs of ``dynamics: zmp``: the mode and the body model (the
    stance schedule is the window's ``support``)."""

    mode: str  # zmp
    body: BodyModel


# --------------------------------------------------------------------------- banded family
def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def hull_edges(S: np.ndarray, on: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the counter-clockwise hull edge leaving each sole point in contact.

    S (R, P, 2), on (R, P) -> (next (R, P) int: the edge's end point, has (R, P) bool).
    ``j -> k`` is an edge when no point in contact is right of it; of collinear ends the
    farthest. Collinear or coincident points (no area) give edges both ways, or none.
    """
    E = S[:, None, :, :] - S[:, :, None, :]  # E[r, j, k] = S_k - S_j
    length = np.linalg.norm(E, axis=-1)
    cr = _cross2(E[:, :, :, None, :], E[:, :, None, :, :])  # [r, j, k, l]
    tol = 1e-9 * np.maximum(length[..., None], 1.0)
    left = (cr >= -tol) | ~on[:, None, None, :]
    valid = on[:, :, None] & on[:, None, :] & (length > SAME_POINT_M) & left.all(axis=-1)
    score = np.where(valid, length, -1.0)
    return score.argmax(axis=2), valid.any(axis=2)


class ZmpFamily:
    """``BandedFamily`` of ``dynamics: zmp`` (the module docstring), rows per interior frame:
    P hull edges, 2 segment ends (or point equalities), ``f_z >= 0``, 3 flight rows.

    Every row is a function of the group's needed wrench (6 numbers) and its sole points
    relative to ``o`` (2 P numbers, frame t): the rows' derivatives are taken in those
    (``D``, (R, m, 6 + 2 P)) and turned into Jacobians in the frame variables by one
    batched product with theirs."""

    span = 3
    key = "zmp_rows_m"

    def __init__(self, dm: DynamicsModel, rho: float = 1e4, tol: float = 5e-4) -> None:
        self.dm, self.rho, self.tol = dm, rho, tol
        self.n_points = len(dm.body.point_foot)
        self.m = self.n_points + 6

    def rows(self, X: np.ndarray, win: Any) -> Rows:
        w, nx = X.shape
        n, P = max(w - 2, 0), self.n_points
        c, D = np.zeros((n, self.m)), np.zeros((n, self.m, 6 + 2 * P))
        kind = np.zeros((n, self.m), int)
        if not n:
            return Rows(c, np.zeros((n, self.m, 3, nx)), kind)
        wr = needed_wrench(self.dm.body, X, win.P)
        on = np.asarray(win.support[1:-1], bool)
        contact = on.any(axis=1)
        fl = ~contact  # flight: the contact force is zero
        lever = self.dm.body.lever_m  # body weights -> the edge rows' unit
        c[fl, P + 3 :] = wr.w[fl, :3] * lever
        D[fl, P + 3 :, :3] = np.eye(3) * lever
        kind[fl, P + 3 :] = EQUALITY
        c[contact, P + 2] = wr.w[contact, 2] * lever  # f_z >= 0
        D[contact, P + 2, 2] = lever
        kind[contact, P + 2] = INEQUALITY
        q = wr.kin.soles[1:-1, :, :2] - wr.origin[:, None, :2]  # (R, P, 2) from o
        if contact.any():
            self._polygon_rows(wr, q, on, c, D, kind)
        J = (D[..., :6] @ wr.J.reshape(n, 6, 3 * nx)).reshape(n, self.m, 3, nx)
        Jq = wr.kin.J_soles[1:-1, :, :2].reshape(n, 2 * P, nx)  # in x(t)
        J[:, :, 1] += D[..., 6:] @ Jq
        return Rows(c, J, kind)

    def _polygon_rows(
        self,
        wr: Wrench,
        q: np.ndarray,
        on: np.ndarray,
        c: np.ndarray,
        D: np.ndarray,
        kind: np.ndarray,
    ) -> None:
        """The hull-edge, segment-end and point rows of the frames in contact, in place."""
        P, lever = self.n_points, self.dm.body.lever_m
        n = len(on)
        # N = f_z (zmp - o) = (-n_y, n_x) x lever, body weights x m; v_j = N - f_z q_j
        N = np.stack([-wr.w[:, 4], wr.w[:, 3]], axis=1) * lever  # (R, 2)
        fz = wr.w[:, 2]
        V = N[:, None, :] - fz[:, None, None] * q  # (R, P, 2)
        nxt, has = hull_edges(q, on)
        has &= on.any(axis=1)[:, None]
        both = has & np.take_along_axis(has, nxt, axis=1)
        flat = np.zeros(n, bool)  # frames whose contact points have no area
        for r in np.flatnonzero(both.any(axis=1)):
            flat[r] = bool((nxt[r, nxt[r]] == np.arange(P))[both[r]].any())
        single = on.any(axis=1) & ~has.any(axis=1)
        r_i, j_i = np.nonzero(has & ~flat[:, None])
        _edge_rows(r_i, j_i, nxt[r_i, j_i], j_i, q, V, fz, lever, c, D, kind)
        for r in np.flatnonzero(flat):  # a segment: both edges of its ends and the ends
            pts = np.flatnonzero(on[r])
            Q = q[r, pts]
            d = np.linalg.norm(Q[:, None] - Q[None], axis=-1)
            a, b = np.unravel_index(d.argmax(), d.shape)
            j0, j1 = pts[a], pts[b]
            ends = np.array([j0, j1])
            _edge_rows(np.array([r, r]), ends, ends[::-1], ends, q, V, fz, lever, c, D, kind)
            e = q[r, j1] - q[r, j0]
            L = np.linalg.norm(e)
            for slot, j, sign in ((P, j0, 1.0), (P + 1, j1, -1.0)):
                c[r, slot] = sign * V[r, j] @ e / L
                dcdv = sign * e / L
                dcde = sign * V[r, j] / L - c[r, slot] * e / L**2
                D[r, slot, :6] = _d_wrench(dcdv[None], q[r, j][None], lever)[0]
                D[r, slot, _q(j)] -= fz[r] * dcdv
                D[r, slot, _q(j1)] += dcde
                D[r, slot, _q(j0)] -= dcde
                kind[r, slot] = INEQUALITY
        for r in np.flatnonzero(single):  # one point: the ZMP on it
            j = np.flatnonzero(on[r])[0]
            c[r, P : P + 2] = V[r, j]
            D[r, P : P + 2, :6] = _d_wrench(np.eye(2), np.tile(q[r, j], (2, 1)), lever)
            D[r, P : P + 2, _q(j)] = -fz[r] * np.eye(2)
            kind[r, P : P + 2] = EQUALITY


def _q(j: int) -> slice:
    """Columns of sole point j's (x, y) in a row derivative ``D``."""
    return slice(6 + 2 * j, 8 + 2 * j)


def _d_wrench(dcdv: np.ndarray, qj: np.ndarray, lever: float) -> np.ndarray:
    """(n, 6) derivative in the wrench of rows with derivative ``dcdv`` (n, 2) in
    ``v_j = lever (-n_y, n_x) - f_z q_j`` (``qj`` (n, 2))."""
    out = np.zeros((len(dcdv), 6))
    out[:, 2] = -(dcdv * qj).sum(axis=1)
    out[:, 3] = dcdv[:, 1] * lever
    out[:, 4] = -dcdv[:, 0] * lever
    return out


def _edge_rows(
    r: np.ndarray,
    j: np.ndarray,
    k: np.ndarray,
    slot: np.ndarray,
    q: np.ndarray,
    V: np.ndarray,
    fz: np.ndarray,
    lever: float,
    c: np.ndarray,
    D: np.ndarray,
    kind: np.ndarray,
) -> None:
    """Rows ``cross(e, v_j) / |e| >= 0`` of edges j -> k (j != k) at frames r, in place."""
    if not len(r):
        return
    e = q[r, k] - q[r, j]  # (n, 2)
    L = np.linalg.norm(e, axis=1)
    v = V[r, j]
    c[r, slot] = _cross2(e, v) / L
    dcdv = np.stack([-e[:, 1], e[:, 0]], axis=1) / L[:, None]
    dcde = np.stack([v[:, 1], -v[:, 0]], axis=1) / L[:, None] - (c[r, slot] / L**2)[:, None] * e
    D[r, slot, :6] = _d_wrench(dcdv, q[r, j], lever)
    cols = 6 + 2 * j[:, None] + np.arange(2)
    D[r[:, None], slot[:, None], cols] = -fz[r, None] * dcdv - dcde
    D[r[:, None], slot[:, None], 6 + 2 * k[:, None] + np.arange(2)] = dcde
    kind[r, slot] = INEQUALITY
