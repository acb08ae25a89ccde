"""Constraint family ``zmp`` (retarget param ``dynamics: zmp``): a ZMP the floor can produce.

In every frame where the human has ground contact, the zero-moment point of the robot's
motion lies inside the support polygon of its sole points in contact, shrunk by a margin
(``zmp_margin_m``); in flight (no contact) the centre of mass follows a ballistic arc.

**The ZMP in the NLP** is the multi-body ZMP of point-mass links: each Pinocchio body's
mass at its centre of mass, accelerations by central differences over frames t - 1, t,
t + 1 (so each constraint couples three neighbouring frames)::

    zmp_xy = sum_i m_i ((a_iz + g) p_ixy - p_iz a_ixy) / sum_i m_i (a_iz + g)

(floor ``z = 0``). It omits the links' own rotational inertia (``d/dt R_i I_i R_i^T w_i``),
which the banded form (``zmp_banded.py``, ``body.py``) and the exact multi-body ZMP
(``stages.robot.dynamics``, RNEA) include; the benchmark ``benchmarks/kinodynamic_bench.py``
measures both models against the exact one. ``violation`` (the ``zmp_m`` measure) judges
each form by its own body model.

**Inside the polygon** is written without the polygon: the ZMP is a convex combination of
the shrunk sole points in contact, ``zmp = sum_j lambda_j s_j``, ``lambda_j >= 0``,
``sum_j lambda_j = 1``, ``lambda_j = 0`` on points not in contact (the convex hull of the
points is exactly the set of such combinations). The weights ``lambda`` (P per frame) are
extra variables of the window NLP. Multiplied out by the vertical force (so no division):

    sum_i m_i ((a_iz + g) p_ixy - p_iz a_ixy) - M (a_cz + g) sum_j lambda_j s_jxy = 0
    a_cz + g >= 0                                          (the floor only pushes)

A sole point is shrunk by ``margin`` towards its foot's sole centre along both sole axes,
so one foot's polygon is its sole shrunk by the margin and a double support polygon is
inside the hull of the two soles shrunk by the margin (conservative). In flight the rows
are ``a_cx = a_cy = 0``, ``a_cz = -g``.

The rows of every interior frame are always present (one NLP per window length); the
schedule enters through their bounds (``bounds``), so frames whose three frames are all
held get no constraint.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from stages.retarget.solver.body import (
    BodyModel,
    kinematics,
    link_and_sole_expressions,
    mass_links,
    spin_rate,
)
from stages.robot.dynamics import (
    GRAVITY_M_S2,
    convex_hull,
    distance_outside_polygon,
    schedule_points,
    sole_points,
)

#: Rows per interior frame: ZMP x, ZMP y (stance, = 0), vertical force (>= 0 in stance,
#: = 0 in flight), COM acceleration x, y (= 0 in flight), sum of lambda (= 1 in stance).
ROWS = 6


class ZmpModel(NamedTuple):
    """Per-frame SX functions of the ZMP family for one robot, margin and frame rate."""

    n_points: int  # P sole points (robot.yaml ``feet``), lambda variables per frame
    links: ca.Function  # (x, p) -> (3, L) link COM positions
    soles: ca.Function  # (x, p) -> (3, P) shrunk sole points
    masses: np.ndarray  # (L,) kg
    fps: float
    margin_m: float


def build_zmp_model(robot: Any, fps: float, margin_m: float) -> ZmpModel:
    """The family's functions of the frame model's variables ``(x, p)`` (``frame_model``)."""
    x, p, links, soles = link_and_sole_expressions(robot, margin_m)
    opts = {"cse": True}
    return ZmpModel(
        n_points=soles.shape[1],
        links=ca.Function("links", [x, p], [links], opts),
        soles=ca.Function("soles", [x, p], [soles], opts),
        masses=np.array([robot.pin_model.inertias[j].mass for j in mass_links(robot)]),
        fps=fps,
        margin_m=margin_m,
    )


def _triplet_rows(zm: ZmpModel, nx: int, n_param: int) -> tuple[ca.Function, ...]:
    """SX functions of one interior frame t from ``v = [x(t-1); x(t); x(t+1); lambda(t)]``
    and ``p(t-1), p(t), p(t+1)``: its ``ROWS`` rows, their Jacobian in v and the Hessian in
    v of ``mult . rows``."""
    xs = [ca.SX.sym(f"x{k}", nx) for k in range(3)]
    ps = [ca.SX.sym(f"p{k}", n_param) for k in range(3)]
    lam = ca.SX.sym("lam", zm.n_points)
    L = [zm.links(x, p) for x, p in zip(xs, ps)]  # (3, n_links) each
    m = ca.DM(zm.masses)
    M = float(zm.masses.sum())
    a = (L[0] - 2.0 * L[1] + L[2]) * zm.fps**2  # (3, n_links) link accelerations
    fz = a[2, :] + GRAVITY_M_S2
    num_x = ca.mtimes(fz * L[1][0, :] - L[1][2, :] * a[0, :], m)
    num_y = ca.mtimes(fz * L[1][1, :] - L[1][2, :] * a[1, :], m)
    a_c = ca.mtimes(a, m) / M  # (3,) COM acceleration
    vert = M * (a_c[2] + GRAVITY_M_S2)
    st = zm.soles(xs[1], ps[1])  # (3, P)
    rows = ca.vertcat(num_x - vert * ca.mtimes(st[0, :], lam),
                      num_y - vert * ca.mtimes(st[1, :], lam),
                      a_c[2] + GRAVITY_M_S2, a_c[0], a_c[1], ca.sum1(lam))  # fmt: skip
    v = ca.vertcat(*xs, lam)
    mult = ca.SX.sym("mult", ROWS)
    args = [v, *ps]
    opts = {"cse": True}
    return (
        ca.Function("zmp_rows", args, [rows], opts),
        ca.Function("zmp_jac", args, [ca.densify(ca.jacobian(rows, v))], opts),
        ca.Function("zmp_hess", [*args, mult], [ca.densify(ca.hessian(ca.dot(mult, rows), v)[0])],
                    opts),
    )  # fmt: skip


def _selection(w: int, nx: int, n_p: int) -> ca.DM:
    """Sparse E ((W-2)(3 nx + P), W nx + W P): row block t - 1 picks ``v`` of interior frame
    t from the window's variables ``[vec(X); vec(Lam)]``."""
    import scipy.sparse as sp

    nv = 3 * nx + n_p
    rows, cols = [], []
    for t in range(1, w - 1):
        base = (t - 1) * nv
        rows += range(base, base + 3 * nx)
        cols += range((t - 1) * nx, (t + 2) * nx)
        rows += range(base + 3 * nx, base + nv)
        cols += range(w * nx + t * n_p, w * nx + (t + 1) * n_p)
    m = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=((w - 2) * nv, w * nx + w * n_p))
    return ca.DM(ca.Sparsity(m.shape[0], m.shape[1], m.indptr, m.indices), m.data)


class ZmpRows(NamedTuple):
    """The family's rows over a window and their per-frame derivative blocks."""

    rows: Any  # (ROWS (W - 2),) frame after frame
    jac: Any  # (ROWS, nv (W - 2)): the Jacobian block of each interior frame in its v
    hess: Any  # (nv, nv (W - 2)): the Hessian block of mult . rows of each frame in its v
    select: ca.DM  # E: the v of every interior frame from [vec(X); vec(Lam)] (``_selection``)
    nv: int  # 3 nx + P


def zmp_rows(zm: ZmpModel, X: Any, P: Any, Lam: Any, mult: Any) -> ZmpRows:
    """The ``ROWS`` rows of each interior frame t = 1 .. W - 2 of the window variables
    X (nx, W), parameters P (n_param, W), weights Lam (P, W), and their derivative blocks
    (Hessian of ``mult . rows``): one mapped SX function of three neighbouring frames each;
    the global Jacobian is ``blockdiag(jac) E``, the Hessian ``E^T blockdiag(hess) E``."""
    nx, w = X.shape
    f_rows, f_jac, f_hess = _triplet_rows(zm, nx, P.shape[0])
    E = _selection(w, nx, zm.n_points)
    nv = 3 * nx + zm.n_points
    n = w - 2
    V = ca.reshape(ca.mtimes(E, ca.vertcat(ca.vec(X), ca.vec(Lam))), nv, n)
    Ps = [P[:, k : k + n] for k in range(3)]
    return ZmpRows(
        ca.vec(f_rows.map(n)(V, *Ps)),
        f_jac.map(n)(V, *Ps),
        f_hess.map(n)(V, *Ps, ca.reshape(mult, ROWS, n)),
        E,
        nv,
    )


def bounds(support: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the rows of ``zmp_rows`` for a window: ``support`` (W, P)
    sole points in contact, ``held`` (W,) frames held at their values."""
    w = len(support)
    lo = np.full((max(w - 2, 0), ROWS), -np.inf)
    hi = np.full((max(w - 2, 0), ROWS), np.inf)
    for t in range(1, w - 1):
        if held[t - 1 : t + 2].all():
            continue
        r = t - 1
        if support[t].any():
            lo[r, 0:2] = hi[r, 0:2] = 0.0
            lo[r, 2] = 0.0
            lo[r, 5] = hi[r, 5] = 1.0
        else:
            lo[r, 2:5] = hi[r, 2:5] = 0.0
    return lo.ravel(), hi.ravel()


def support_schedule(robot: Any, contacts: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """(T, P) bool: the sole points in contact by a heel/toe stance schedule."""
    return schedule_points(robot, sole_points(robot), contacts, names, "stance schedule")[1]


# --------------------------------------------------------------------------- violation
def frame_variables(robot: Any, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(X (T, nx), P (T, n_param))`` of a trajectory's qpos for the family's functions:
    the reference quaternion is the base's own, ``w = 0`` (targets and weights unused)."""
    from stages.retarget.frame_model import frame_model, param_layout

    fm = frame_model(robot)
    P = np.zeros((len(qpos), fm.n_param))
    P[:, param_layout(len(robot.keypoint_names))["q_ref"]] = qpos[:, 3:7]
    X = np.concatenate([qpos[:, :3], np.zeros((len(qpos), 3)), qpos[:, 7:]], axis=1)
    return X, P


def point_mass_zmp(bm: BodyModel, X: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, ...]:
    """Numeric ``(zmp (W, 2), com acceleration (W, 3), shrunk soles (W, P, 3))`` of X (W, nx):
    the multi-body ZMP of ``bm`` (the links' rotational inertia in it unless ``bm`` is point
    masses, ``body.body_model``); the ZMP and acceleration are NaN on the first and last
    frame."""
    w = len(X)
    kin = kinematics(bm, X, P)
    L, S, m = kin.links, kin.soles, bm.masses
    zmp = np.full((w, 2), np.nan)
    acc = np.full((w, 3), np.nan)
    if w >= 3:
        a = (L[:-2] - 2.0 * L[1:-1] + L[2:]) * bm.fps**2  # (W-2, L, 3)
        fz = (a[..., 2] + GRAVITY_M_S2) * m
        p = L[1:-1]
        tot = fz.sum(axis=1)
        spin = spin_rate(bm, kin)[0]  # the links' rotational inertia (zero: point masses)
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(2):
                num = (fz * p[..., k] - m * p[..., 2] * a[..., k]).sum(axis=1)
                zmp[1:-1, k] = (num + (-1.0, 1.0)[k] * spin[:, 1 - k]) / tot
        acc[1:-1] = np.einsum("tlk,l->tk", a, m) / m.sum()
    return zmp, acc, S


def violation(bm: BodyModel, X: np.ndarray, P: np.ndarray, support: np.ndarray) -> np.ndarray:
    """(W,) per frame: the ZMP's distance outside the hull of the shrunk sole points in
    contact (m) times the vertical force in body weights when that is below one (the
    moment about the polygon the floor cannot supply, over the weight: as the force
    vanishes at a take-off the ZMP runs off to infinity while that moment goes to zero),
    or in flight the COM acceleration's distance from (0, 0, -g) x dt^2 (m of deviation per
    frame)."""
    zmp, acc, S = point_mass_zmp(bm, X, P)
    out = np.zeros(len(X))
    for t in range(1, len(X) - 1):
        on = support[t]
        if on.any():
            dz = acc[t, 2] + GRAVITY_M_S2
            if dz < 0:  # the floor would have to pull
                out[t] = -dz / bm.fps**2
            elif dz > 0:
                outside = distance_outside_polygon(zmp[t], convex_hull(S[t, on, :2]))
                out[t] = outside * min(1.0, dz / GRAVITY_M_S2)
        else:
            out[t] = np.linalg.norm(acc[t] - [0.0, 0.0, -GRAVITY_M_S2]) / bm.fps**2
    return out
