"""The whole-body controller's QP, solved to its exact optimum in a few tens of microseconds.

The QP (``wbc.WbcController``): minimise ``x^T H x / 2 + g^T x`` over ``x = (qdd, w)``
(``nv`` accelerations, then a scaled 6-D wrench per foot) subject to the base rows of the
dynamics ``A x = b`` and ``l <= C x <= u``, where ``C``'s first ``nv - 6`` rows are the joint
torques and the rest, per foot, its wrench rows (normal force first), acting on that foot's
wrench only. ``H`` is block diagonal: a dense ``H_qq`` and a constant ``rho I`` on the
wrenches. Solved, with the same optimum, as:

1. a foot out of stance has the bounds ``0 <= f_z <= 0``, so its wrench is zero: its
   columns and rows are dropped;
2. without the torque rows the accelerations have a closed form given the wrenches
   (``H_qq`` Cholesky, the Schur complement of the six base rows), which leaves a QP over
   the stance wrenches and their wrench rows (6 or 12 variables), solved by DAQP;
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
    """Index sets of one stance pattern (which feet carry weight)."""

    wrench_cols: np.ndarray  # columns of the stance feet's wrenches in x
    wrench_rows: np.ndarray  # their wrench rows in C
    full_cols: np.ndarray  # accelerations and stance wrenches
    full_rows: np.ndarray  # torque rows and stance wrench rows


class WbcQp:
    """Solver of the controller's QP for its sizes: ``nv`` accelerations, ``F`` feet with
    ``rows_per_foot`` wrench rows each."""

    def __init__(self, nv: int, F: int, rows_per_foot: int) -> None:
        import daqp
        from scipy.linalg import lapack

        self.daqp, self.potrf, self.potrs = daqp.solve, lapack.dpotrf, lapack.dpotrs
        self.nv, self.F, self.per_foot = nv, F, rows_per_foot
        self.nj = nv - 6
        self.x = np.zeros(nv + 6 * F)
        self.rhs = np.zeros((nv, 7))  # [M_b^T | g_q]: H_qq^-1 of both in one solve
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
                cols, rows, np.r_[np.arange(nv), cols], np.r_[np.arange(nj), rows]
            )
        return self.patterns[stance]

    def solve(self, H, g, A, b, C, l, u, stance: np.ndarray) -> np.ndarray | None:
        """The optimum ``x`` (zero wrenches for the feet out of stance), or None when the QP
        has none (DAQP's exit flag: infeasible, cycling)."""
        key = tuple(bool(s) for s in stance)
        pat = self._pattern(key)
        if not self.used_full:  # else a torque limit held at the last step: straight to 3.
            x = self._relaxed(H, g, A, b, C, l, u, pat)
            if x is not None:
                tau, nj = C[: self.nj] @ x, self.nj
                if np.all(tau <= u[:nj] + TORQUE_SLACK) and np.all(tau >= l[:nj] - TORQUE_SLACK):
                    return x
        return self._full(H, g, A, b, C, l, u, pat, key)

    def _relaxed(self, H, g, A, b, C, l, u, pat: Pattern) -> np.ndarray | None:
        """Optimum without the torque rows: accelerations in closed form, wrenches by DAQP."""
        nv = self.nv
        U, info = self.potrf(H[:nv, :nv], lower=0, clean=0)
        if info:
            return None
        rhs = self.rhs
        rhs[:, :6] = A[:, :nv].T
        rhs[:, 6] = g[:nv]
        Z, _ = self.potrs(U, rhs, lower=0)  # H_qq^-1 [M_b^T | g_q]
        Mb = A[:, :nv]
        S = Mb @ Z[:, :6]  # Schur complement of the base rows
        r = b + Mb @ Z[:, 6]  # qdd = -z + Z_b S^-1 (r - A_w w)
        Aw = A[:, pat.wrench_cols]
        Ls, info = self.potrf(S, lower=0, clean=0)
        if info:
            return None
        P, _ = self.potrs(Ls, np.column_stack([Aw, r]), lower=0)  # S^-1 [A_w | r]
        x = self.x
        x[nv:] = 0.0
        ns = len(pat.wrench_cols)
        if ns:
            Hw = Aw.T @ P[:, :ns]
            Hw += H[pat.wrench_cols[:, None], pat.wrench_cols]
            gw = Aw.T @ P[:, ns]
            gw = -gw
            Cw = C[pat.wrench_rows[:, None], pat.wrench_cols]
            w, _, flag, _ = self.daqp(Hw, gw, Cw, u[pat.wrench_rows], l[pat.wrench_rows])
            if flag != 1:
                return None
            x[pat.wrench_cols] = w
            x[:nv] = Z[:, :6] @ (P[:, ns] - P[:, :ns] @ w)
        else:
            x[:nv] = Z[:, :6] @ P[:, 0]
        x[:nv] -= Z[:, 6]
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
