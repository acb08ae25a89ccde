"""The whole-body controller's QP, solved to its exact optimum in a few tens of microseconds.

The QP (``wbc.WbcController``): minimise ``x^T H x / 2 + g^T x`` over ``x = (qdd, w)``
(``nv`` accelerations, then a scaled 6-D wrench per foot) subject to the base rows of the
dynamics ``A x = b`` and ``l <= C x <= u``, where ``C``'s first ``nv - 6`` rows are the joint
torques and the rest, per foot, its wrench rows (normal force first), acting on that foot's
wrench only. ``H`` is block diagonal: a dense ``H_qq`` and a constant ``rho I`` on the
wrenches. Solved, with the same optimum, as:

1. a foot out of stance has the bounds ``0 <= f_z <= 0``, so its wrench is zero: its
   columns and rows are dropped;
2. without the torque rows the accelerations have a closed form given the wrenches (one
   KKT solve with the six base rows, LAPACK), which leaves a QP over the stance wrenches
   and their wrench rows (6 or 12 variables), solved by DAQP;
3. a convex QP's relaxed optimum that satisfies the dropped rows is the optimum: if the
   torques are inside their limits that is the answer, else the whole QP (stance columns)
   goes to DAQP, warm-started with the last such solve's active set.

DAQP (a dual active-set solver, plain C, already the mink baseline's solver) returns the
exact optimum; it needs no tolerance and no warm start from the last step, so a step's
torques depend only on that step's QP. Measured against proxsuite on the same QPs in
benchmarks/validate_bench.py and docs/validation.md.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

QP_SOLVER = "daqp (condensed, exact)"  # the metric wbc_qp_solver
EQUALITY = 5  # DAQP's sense flags: immutable and active
ACTIVE_UPPER, ACTIVE_LOWER = 1, 3
TORQUE_SLACK = 1e-9  # N m: a relaxed solution this close to a torque limit is inside it


class Pattern(NamedTuple):
    """Index sets of one stance pattern (which feet carry weight), and its KKT buffers."""

    wrench_cols: np.ndarray  # columns of the stance feet's wrenches in x
    wrench_rows: np.ndarray  # their wrench rows in C
    full_cols: np.ndarray  # accelerations and stance wrenches
    full_rows: np.ndarray  # torque rows and stance wrench rows
    kkt: np.ndarray  # (nv + 6, nv + 6) [[H_qq, M_b^T], [M_b, 0]] (Fortran order: LAPACK's)
    rhs: np.ndarray  # (nv + 6, 1 + ns) [[-g_q, 0], [b, A_w]]


class WbcQp:
    """Solver of the controller's QP for its sizes: ``nv`` accelerations, ``F`` feet with
    ``rows_per_foot`` wrench rows each."""

    def __init__(self, nv: int, F: int, rows_per_foot: int) -> None:
        import daqp
        from scipy.linalg import lapack

        self.daqp, self.sysv = daqp.solve, lapack.dsysv
        self.nv, self.F, self.per_foot = nv, F, rows_per_foot
        self.nj = nv - 6
        self.x = np.zeros(nv + 6 * F)
        self.excess = np.zeros(self.nj)
        self.patterns: dict[tuple[bool, ...], Pattern] = {}
        self.sense: dict[tuple[bool, ...], np.ndarray] = {}  # last full solve's active set
        self.used_full = False  # the last solve needed the torque rows

    def _pattern(self, stance: tuple[bool, ...]) -> Pattern:
        if stance not in self.patterns:
            nv, nj, per = self.nv, self.nj, self.per_foot
            feet = [f for f in range(self.F) if stance[f]]
            cols = np.array([nv + 6 * f + i for f in feet for i in range(6)], dtype=int)
            rows = np.array([nj + per * f + i for f in feet for i in range(per)], dtype=int)
            self.patterns[stance] = Pattern(
                cols, rows, np.r_[np.arange(nv), cols], np.r_[np.arange(nj), rows],
                np.zeros((nv + 6, nv + 6), order="F"), np.zeros((nv + 6, 1 + len(cols)), order="F"),
            )  # fmt: skip
        return self.patterns[stance]

    def solve(self, H, g, A, b, C, l, u, stance: np.ndarray) -> np.ndarray | None:
        """The optimum ``x`` (zero wrenches for the feet out of stance), or None when the QP
        has none (DAQP's exit flag: infeasible, cycling)."""
        key = tuple(bool(s) for s in stance)
        pat = self._pattern(key)
        if not self.used_full:  # else a torque limit held at the last step: straight to 3.
            x = self._relaxed(H, g, A, b, C, l, u, pat)
            if x is not None:
                return x
        return self._full(H, g, A, b, C, l, u, pat, key)

    def _relaxed(self, H, g, A, b, C, l, u, pat: Pattern) -> np.ndarray | None:
        """Optimum without the torque rows, None when its torques leave their limits (or
        DAQP fails). Given the stance wrenches ``w``, the accelerations and the base rows'
        multipliers solve the KKT system ``K [qdd; lam] = [-g_q; b - A_w w]``: with
        ``K^-1 [[-g_q, 0], [b, A_w]] = Y`` they are ``Y_0 - Y_w w``, and the cost left over
        ``w`` has Hessian ``H_ww - A_w^T Y_w,lam`` and gradient ``A_w^T Y_0,lam``."""
        nv, nj = self.nv, self.nj
        cols, K, Y = pat.wrench_cols, pat.kkt, pat.rhs
        K[:nv, :nv] = H[:nv, :nv]
        K[nv:, :nv] = A[:, :nv]  # LAPACK reads the lower triangle
        K[nv:, nv:] = 0.0
        Aw = A[:, cols]
        np.negative(g[:nv], out=Y[:nv, 0])
        Y[:nv, 1:] = 0.0
        Y[nv:, 0] = b
        Y[nv:, 1:] = Aw
        *_, info = self.sysv(K, Y, lower=1, overwrite_a=1, overwrite_b=1)
        if info:
            return None
        x = self.x
        x[nv:] = 0.0
        if len(cols):
            Hw = H[cols[:, None], cols] - Aw.T @ Y[nv:, 1:]
            gw = Aw.T @ Y[nv:, 0]
            rows = pat.wrench_rows
            w, _, flag, _ = self.daqp(Hw, gw, C[rows[:, None], cols], u[rows], l[rows])
            if flag != 1:
                return None
            x[:nv] = Y[:nv, 0] - Y[:nv, 1:] @ w
            x[cols] = w
        else:
            x[:nv] = Y[:nv, 0]
        tau = C[:nj] @ x
        if np.subtract(tau, u[:nj], out=self.excess).max() > TORQUE_SLACK:
            return None
        if np.subtract(l[:nj], tau, out=self.excess).max() > TORQUE_SLACK:
            return None
        return x

    def _full(self, H, g, A, b, C, l, u, pat: Pattern, key) -> np.ndarray | None:
        """The whole QP over the accelerations and stance wrenches (DAQP, warm-started with
        the active set of the last full solve of this stance pattern)."""
        cols, rows = pat.full_cols, pat.full_rows
        Hs = H[cols[:, None], cols]
        As = np.vstack([A[:, cols], C[rows[:, None], cols]])
        bu, bl = np.concatenate([b, u[rows]]), np.concatenate([b, l[rows]])
        sense = self.sense.get(key)
        if sense is None:
            sense = np.zeros(len(bu), dtype=np.int32)
            sense[: len(b)] = EQUALITY
        x_s, _, flag, info = self.daqp(Hs, g[cols], As, bu, bl, sense.copy())
        if flag != 1:
            self.sense.pop(key, None)
            self.used_full = False
            return None
        lam = info["lam"]
        sense = np.where(lam > 0, ACTIVE_UPPER, np.where(lam < 0, ACTIVE_LOWER, 0)).astype(np.int32)
        sense[: len(b)] = EQUALITY
        self.sense[key] = sense
        tau_active = sense[len(b) : len(b) + self.nj] != 0
        self.used_full = bool(tau_active.any())  # a torque limit holds: start there next step
        x = self.x
        x[:] = 0.0
        x[cols] = x_s
        return x
