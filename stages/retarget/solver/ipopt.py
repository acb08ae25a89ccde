"""Backend ``ipopt``: the window NLP through CasADi + IPOPT (MUMPS).

One window of W frames is one NLP: variables are every frame's ``x = [base xyz, base
rotation increment w, joints]``; the cost is the per-frame residuals of ``frame_model``
plus weighted joint accelerations; hard constraints are joint position limits (bounds),
joint velocity limits (linear), ground heights of the sole and limb points, and stance
feet fixed horizontally between consecutive contact frames, and with ``dynamics: zmp`` the
rows of the ``zmp`` family (``zmp.py``: its sole-point weights are extra variables after
the frames'; its Jacobian and the Hessian of its Lagrangian term by CasADi AD of the
per-frame SX functions). Structure is exploited
throughout: the non-linear parts are per-frame SX functions mapped over the window, the
Hessian is Gauss-Newton (block-diagonal ``J^T J`` from the per-frame residual Jacobians
plus the constant banded smoothness block) supplied to IPOPT as ``hess_lag``, and MUMPS
uses the QAMD ordering (``mumps_pivot_order`` 6). A solver is built once per window length
and reused for every window of every clip (targets, weights and bounds are parameters).
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from stages.retarget.frame_model import FrameModel
from stages.retarget.solver.problem import (
    CONVERGED,
    FAILED,
    MAX_ITER,
    STALLED,
    Window,
    WindowInfo,
    held_frames,
)

IPOPT_DEFAULTS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-4,
    "ipopt.acceptable_tol": 1e-3,
    "ipopt.acceptable_iter": 3,
    "ipopt.constr_viol_tol": 1e-5,
    "ipopt.max_iter": 60,
    "ipopt.mumps_pivot_order": 6,
    "ipopt.mu_init": 1e-3,
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.bound_relax_factor": 0.0,
    "print_time": 0,
    "calc_lam_p": False,  # these two would need AD through the compiled functions
    "calc_lam_x": False,
    "no_nlp_grad": True,
}


class WindowSolver(NamedTuple):
    """A built NLP for one window length, and the sizes of its constraint blocks."""

    solver: Any
    n_frames: int
    n_ground: int
    n_vel: int
    n_stance: int
    n_zmp: int = 0  # rows of the zmp family (0: no dynamics)
    n_lambda: int = 0  # its extra variables


def _blockdiag(blocks: ca.MX, n_cols: int) -> ca.MX:
    """Horizontally concatenated per-frame blocks (r, c*T) -> block-diagonal (r*T, c*T)."""
    parts = ca.horzsplit(blocks, n_cols)
    return ca.diagcat(*parts) if len(parts) > 1 else blocks


def _difference(n_rows: int, n_frames: int) -> ca.DM:
    """Sparse (n_rows (T-1), n_rows T) matrix of frame differences v_t - v_{t-1}."""
    import scipy.sparse as sp

    d = sp.diags([-np.ones(n_frames - 1), np.ones(n_frames - 1)], [0, 1], (n_frames - 1, n_frames))
    m = sp.kron(d, sp.identity(n_rows)).tocsc()
    return ca.DM(ca.Sparsity(m.shape[0], m.shape[1], m.indptr, m.indices), m.data)


def build_window_solver(
    fm: FrameModel, n_frames: int, options: dict[str, Any], zm: Any = None
) -> WindowSolver:
    """Build the NLP of a window of ``n_frames`` (>= 2) frames.

    The objective, its gradient, the constraint Jacobian and the Gauss-Newton Hessian
    are all assembled from the per-frame functions' explicit derivative outputs, so the
    compiled functions are used as they are (no automatic differentiation through them).
    """
    nx, w = fm.nx, n_frames
    n_joint = nx - 6
    X = ca.MX.sym("X", nx, w)
    P = ca.MX.sym("P", fm.n_param, w)
    s_acc = ca.MX.sym("s_acc", nx)  # sqrt acceleration weights
    x = ca.vec(X)
    p = ca.vertcat(ca.vec(P), s_acc)
    # Smoothness: A = s_acc * (second difference over frames), linear in x: A = D2 x.
    d1 = _difference(nx, w)
    d2 = ca.mtimes(_difference(nx, w - 1), d1) if w >= 3 else ca.DM(0, nx * w)
    D2 = ca.mtimes(ca.diag(ca.repmat(s_acc, max(w - 2, 0), 1)), d2) if w >= 3 else ca.MX(d2)
    A = ca.mtimes(D2, x)
    cost, grad = fm.grad.map(w)(X, P)
    f = ca.sum2(cost) + 0.5 * ca.sumsqr(A)
    grad_f = ca.vec(grad) + ca.mtimes(D2.T, A)
    G, JG = fm.ground.map(w)(X, P)
    sel = ca.DM(np.eye(nx)[6:])  # joints of one frame
    dV = ca.mtimes(_difference(n_joint, w), ca.DM(ca.kron(ca.DM.eye(w), sel)))
    V = ca.mtimes(dV, x)
    F, JF = fm.feet_xy.map(w)(X, P)
    dS = _difference(4, w)
    S = ca.mtimes(dS, ca.vec(F))
    g = ca.vertcat(ca.vec(G), V, S)
    jac_g = ca.vertcat(_blockdiag(JG, nx), ca.MX(dV), ca.mtimes(dS, _blockdiag(JF, nx)))
    lam_f = ca.MX.sym("lam_f")
    H = _blockdiag(fm.gn.map(w)(X, P)[2], nx) + ca.triu(ca.mtimes(D2.T, D2))
    n_zmp = n_lambda = 0
    if zm is not None:
        from stages.retarget.solver.zmp import ROWS, zmp_rows

        Lam = ca.MX.sym("Lam", zm.n_points, w)
        n_lambda = zm.n_points * w
        n_zmp = ROWS * (w - 2)
        lam_z = ca.MX.sym("lam_z", n_zmp)
        zr = zmp_rows(zm, X, P, Lam, lam_z)
        Z, E = zr.rows, zr.select
        JZ = ca.mtimes(_blockdiag(zr.jac, zr.nv), E)
        HZ = ca.mtimes(E.T, ca.mtimes(_blockdiag(zr.hess, zr.nv), E))
        jac_g = ca.vertcat(ca.horzcat(jac_g, ca.MX(jac_g.shape[0], n_lambda)), JZ)
        g = ca.vertcat(g, Z)
        H = ca.diagcat(H, ca.MX(n_lambda, n_lambda))
        x = ca.vertcat(x, ca.vec(Lam))
    lam_g = ca.MX.sym("lam_g", g.numel())
    hess = lam_f * H
    if zm is not None:  # the constraint curvature of the zmp rows (the others: GN, linear)
        hess = hess + ca.substitute(HZ, lam_z, lam_g[-n_zmp:])
    opts = {**IPOPT_DEFAULTS, **options}
    opts["grad_f"] = ca.Function("grad_f", [x, p], [f, grad_f])
    opts["jac_g"] = ca.Function("jac_g", [x, p], [g, jac_g])
    opts["hess_lag"] = ca.Function("hess_gn", [x, p, lam_f, lam_g], [ca.triu(hess)])
    solver = ca.nlpsol("retarget", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)
    return WindowSolver(solver, w, int(G.numel()), int(V.numel()), int(S.numel()), n_zmp, n_lambda)


#: IPOPT return statuses by window outcome (anything else is ``failed``).
IPOPT_STATUS: dict[str, str] = {
    "Solve_Succeeded": CONVERGED,
    "Solved_To_Acceptable_Level": CONVERGED,
    "Maximum_Iterations_Exceeded": MAX_ITER,
    "Maximum_CpuTime_Exceeded": MAX_ITER,
    "Search_Direction_Becomes_Too_Small": STALLED,
    "Restoration_Failed": STALLED,
}


class Ipopt:
    """The IPOPT backend: one built NLP per window length (and effort), reused."""

    name = "ipopt"

    def __init__(
        self, fm: FrameModel, options: dict[str, Any] | None = None, zm: Any = None
    ) -> None:
        self.fm, self.options, self.zm = fm, {**IPOPT_DEFAULTS, **(options or {})}, zm
        self._solvers: dict[tuple[int, int], WindowSolver] = {}

    def prepare(self, w: int, effort: int = 1) -> None:
        """Build the solver of ``w``-frame windows now (a benchmark times solves apart)."""
        self._solver(w, effort)

    def _solver(self, w: int, effort: int) -> WindowSolver:
        if (w, effort) not in self._solvers:
            opts = dict(self.options)
            opts["ipopt.max_iter"] = int(opts["ipopt.max_iter"]) * effort
            self._solvers[w, effort] = build_window_solver(self.fm, w, opts, self.zm)
        return self._solvers[w, effort]

    def solve(
        self, win: Window, X0: np.ndarray, carry: None, effort: int = 1
    ) -> tuple[np.ndarray, None, WindowInfo]:
        """Solve one window from X0 (W, nx); held frames are fixed by equal bounds."""
        w, nx = X0.shape
        ws = self._solver(w, effort)
        held = held_frames(win, w)
        lbx = np.where(held[:, None], X0, win.lower)
        ubx = np.where(held[:, None], X0, win.upper)
        free_pair = ~(held[:-1] & held[1:])  # the velocity between two held frames is given
        vmax = np.where(free_pair[:, None], win.vmax, np.inf).ravel()
        fixed = np.repeat(win.stance, 2, axis=1).ravel()  # rows: lx, ly, rx, ry per pair
        lbg = np.concatenate([np.tile(win.ground_lower_m, w), -vmax, np.where(fixed, 0.0, -np.inf)])
        ubg = np.concatenate([np.full(ws.n_ground, np.inf), vmax, np.where(fixed, 0.0, np.inf)])
        x0, lbx, ubx = X0.ravel(), lbx.ravel(), ubx.ravel()
        if ws.n_zmp:
            from stages.retarget.solver.zmp import bounds

            on = win.support.astype(float)  # (W, P): weights only on points in contact
            lam0 = on / np.maximum(on.sum(axis=1, keepdims=True), 1.0)
            # Lam is (P, W) column-major: frame t's weights are contiguous
            x0 = np.concatenate([x0, lam0.ravel()])
            lbx = np.concatenate([lbx, np.zeros(ws.n_lambda)])
            ubx = np.concatenate([ubx, on.ravel()])
            zl, zu = bounds(win.support, held)
            lbg, ubg = np.concatenate([lbg, zl]), np.concatenate([ubg, zu])
        tic = time.perf_counter()
        sol = ws.solver(x0=x0, p=np.concatenate([win.P.ravel(), win.s_acc]),
                        lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)  # fmt: skip
        seconds = time.perf_counter() - tic
        st = ws.solver.stats()
        X = np.asarray(sol["x"])[: w * nx].reshape(w, nx)
        detail = str(st.get("return_status"))
        status = IPOPT_STATUS.get(detail, FAILED)
        return X, None, WindowInfo(status, int(st.get("iter_count", 0)), seconds, detail)

    def carry_over(self, carry: None, offset: int, w: int) -> None:
        return None
