"""Backend ``fatrop``: the window NLP as an optimal-control problem for fatrop (in CasADi).

fatrop is a structure-exploiting interior-point solver: it factorises the KKT system by a
Riccati recursion over stages, so the variables must be ordered stage after stage and
couple only through gap-closing constraints ``z_{k+1} - F(z_k, u_k) = 0``. The window NLP
(``ipopt.py``) couples frames through accelerations (three frames) and velocity limits
and stance feet (two frames), so it is restated, without changing its solution, with a
state that carries the last velocity:

* stage 0: state ``x_0``, control ``v_0``; stage k = 1 .. W - 2: state ``z_k = [x_k,
  p_k]``, control ``v_k``; stage W - 1: state ``z_{W-1}``, no control;
* dynamics ``x_{k+1} = x_k + v_k``, ``p_{k+1} = v_k`` (so ``v_k`` is the frame difference
  ``x_{k+1} - x_k`` and ``p_k`` the previous one);
* stage cost: the frame's residual ``0.5 |r(x_k)|^2`` plus ``0.5 |s (v_k - p_k)|^2``, the
  acceleration of frames k - 1, k, k + 1;
* joint velocity limits are bounds on ``v_k``, joint position limits bounds on ``x_k``;
  ground heights of ``x_k`` and the stance equality ``F(x_k + v_k) - F(x_k) = 0`` (foot
  keypoints fixed horizontally between contact frames) are stage constraints.

The per-frame functions come from the SX frame model (``frame_model.py``) so that CasADi
differentiates them: fatrop evaluates the exact Hessian of the Lagrangian (IPOPT and the
banded backend use the Gauss-Newton one). A solver is built once per window length.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from stages.retarget.frame_model import FrameModel
from stages.retarget.solver.problem import (
    CONVERGED,
    FAILED,
    MAX_ITER,
    Window,
    WindowInfo,
    held_frames,
)

FATROP_DEFAULTS: dict[str, Any] = {
    "print_level": 0,
    "tol": 1e-4,
    "max_iter": 60,
    "mu_init": 1e-3,
    "constr_viol_tol": 1e-5,
    "bound_push": 1e-6,  # the warm start may sit on a bound: keep it where it is
}


class Layout(NamedTuple):
    """Index maps between the stage-ordered variables w and the blocks X, V, Pv."""

    n_frames: int
    x_idx: np.ndarray  # (W, nx) positions of x_k in w
    v_idx: np.ndarray  # (W - 1, nx) positions of v_k
    p_idx: np.ndarray  # (W - 1, nx) positions of p_k, k = 1 .. W - 1
    n_w: int


def layout(nx: int, w: int) -> Layout:
    """Stage k holds [x_k, p_k (k >= 1), v_k (k < W - 1)] contiguously."""
    x_idx, v_idx, p_idx, i = [], [], [], 0
    for k in range(w):
        x_idx.append(np.arange(i, i + nx))
        i += nx
        if k >= 1:
            p_idx.append(np.arange(i, i + nx))
            i += nx
        if k < w - 1:
            v_idx.append(np.arange(i, i + nx))
            i += nx
    return Layout(w, np.array(x_idx), np.array(v_idx), np.array(p_idx), i)


class FatropSolver(NamedTuple):
    solver: Any
    lay: Layout
    n_ground: int


def build_window_solver(fm: FrameModel, w: int, options: dict[str, Any]) -> FatropSolver:
    """The fatrop NLP of a window of ``w`` (>= 3) frames."""
    nx, ng = fm.nx, fm.n_ground
    lay = layout(nx, w)
    W = ca.MX.sym("w", lay.n_w)
    P = ca.MX.sym("P", fm.n_param, w)
    s_acc = ca.MX.sym("s_acc", nx)

    def block(idx: np.ndarray) -> ca.MX:
        return ca.reshape(W[idx.ravel().tolist()], nx, idx.shape[0])

    X, V, Pv = block(lay.x_idx), block(lay.v_idx), block(lay.p_idx)
    r = fm.residual.map(w)(X, P)
    A = ca.repmat(s_acc, 1, w - 2) * (V[:, 1:] - Pv[:, : w - 2])
    f = 0.5 * ca.sumsqr(r) + 0.5 * ca.sumsqr(A)
    G = fm.ground.map(w)(X, P)[0]  # (ng, w)
    Fa = fm.feet_xy.map(w - 1)(X[:, : w - 1], P[:, : w - 1])[0]
    Fb = fm.feet_xy.map(w - 1)(X[:, : w - 1] + V, P[:, 1:])[0]
    S = Fb - Fa  # (4, w - 1)
    rows = []
    for k in range(w - 1):  # gap-closing rows of stage k, then its stage constraints
        rows += [X[:, k + 1] - X[:, k] - V[:, k], Pv[:, k] - V[:, k], G[:, k], S[:, k]]
    rows.append(G[:, w - 1])
    g = ca.vertcat(*rows)
    nxs = [nx] + [2 * nx] * (w - 1)
    opts = {
        "structure_detection": "manual",
        "N": w - 1,
        "nx": nxs,
        "nu": [nx] * (w - 1) + [0],
        "ng": [ng + 4] * (w - 1) + [ng],
        "fatrop": options,
        "print_time": False,
        "expand": False,
    }
    p = ca.vertcat(ca.vec(P), s_acc)
    # fatrop's interface saves a debug copy of its Hessian function in the working folder
    with tempfile.TemporaryDirectory() as tmp, _cwd(tmp):
        solver = ca.nlpsol("retarget_fatrop", "fatrop", {"x": W, "p": p, "f": f, "g": g}, opts)
    return FatropSolver(solver, lay, ng)


@contextlib.contextmanager
def _cwd(path: str) -> Any:
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


class Fatrop:
    """The fatrop backend: one built OCP per window length (and effort), reused."""

    name = "fatrop"

    def __init__(self, fm_sx: FrameModel, options: dict[str, Any] | None = None) -> None:
        self.fm, self.options = fm_sx, {**FATROP_DEFAULTS, **(options or {})}
        self._solvers: dict[tuple[int, int], FatropSolver] = {}

    def prepare(self, w: int, effort: int = 1) -> None:
        """Build the solver of ``w``-frame windows now (a benchmark times solves apart)."""
        self._solver(w, effort)

    def _solver(self, w: int, effort: int) -> FatropSolver:
        if (w, effort) not in self._solvers:
            opts = {**self.options, "max_iter": int(self.options["max_iter"]) * effort}
            self._solvers[w, effort] = build_window_solver(self.fm, w, opts)
        return self._solvers[w, effort]

    def solve(
        self, win: Window, X0: np.ndarray, carry: None, effort: int = 1
    ) -> tuple[np.ndarray, None, WindowInfo]:
        """Solve one window from X0 (W, nx); held frames are fixed by equal bounds."""
        w, nx = X0.shape
        fs = self._solver(w, effort)
        lay = fs.lay
        held = held_frames(win, w)
        lbw, ubw, w0 = np.full(lay.n_w, -np.inf), np.full(lay.n_w, np.inf), np.zeros(lay.n_w)
        lbw[lay.x_idx] = np.where(held[:, None], X0, win.lower)
        ubw[lay.x_idx] = np.where(held[:, None], X0, win.upper)
        free_pair = ~(held[:-1] & held[1:])  # the velocity between two held frames is given
        vmax = np.concatenate([np.full(6, np.inf), win.vmax])
        lbw[lay.v_idx] = np.where(free_pair[:, None], -vmax, -np.inf)
        ubw[lay.v_idx] = np.where(free_pair[:, None], vmax, np.inf)
        dX = np.diff(X0, axis=0)
        w0[lay.x_idx], w0[lay.v_idx], w0[lay.p_idx] = X0, dX, dX
        zero_x, ng = np.zeros(2 * nx), fs.n_ground
        stance = np.repeat(win.stance, 2, axis=1)
        lbg, ubg = [], []
        for k in range(w - 1):
            st = np.where(stance[k], 0.0, -np.inf)
            lbg += [zero_x, win.ground_lower_m, st]
            ubg += [zero_x, np.full(ng, np.inf), -st]
        lbg.append(win.ground_lower_m)
        ubg.append(np.full(ng, np.inf))
        tic = time.perf_counter()
        sol = fs.solver(x0=w0, p=np.concatenate([win.P.ravel(), win.s_acc]), lbx=lbw, ubx=ubw,
                        lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))  # fmt: skip
        seconds = time.perf_counter() - tic
        st = fs.solver.stats()
        X = np.asarray(sol["x"]).ravel()[lay.x_idx]
        X[held] = X0[held]
        iterations = int(st.get("iter_count", 0))
        if st.get("success"):
            status = CONVERGED
        elif iterations >= int(self.options["max_iter"]) * effort:
            status = MAX_ITER
        else:
            status = FAILED
        detail = f"fatrop return flag {st.get('return_status')}"
        return X, None, WindowInfo(status, iterations, seconds, detail)

    def carry_over(self, carry: None, offset: int, w: int) -> None:
        return None
