"""The whole-body controller's QP, solved to its exact optimum by DAQP.

The QP (``wbc.WbcController``): minimise ``x^T H x / 2 + g^T x`` over ``x = (qdd, w)``
(``nv`` accelerations, then a scaled 6-D wrench per foot) subject to the base rows of the
dynamics ``A x = b`` and ``l <= C x <= u`` (the joint torques, then each foot's wrench
rows). DAQP (a dual active-set solver, plain C, already the mink baseline's solver)
returns the exact optimum: no tolerance, no warm start from the last step, so a step's
torques depend only on that step's QP. ``A`` and ``C`` are the two blocks of one stacked
matrix, and ``b``, ``l``, ``u`` parts of its bound vectors, so nothing is copied per step.

Measured against proxsuite (dense, warm-started, as the controller used it before) on the
reference runs' QPs: ``benchmarks/wbc_qp_bench.py`` (docs/validation.md, "Speed").
"""

from __future__ import annotations

import numpy as np

QP_SOLVER = "daqp (exact)"  # the metric wbc_qp_solver
EQUALITY = 5  # DAQP's sense flag of an equality row (immutable, active)


class WbcQp:
    """The QP's arrays for ``n`` variables, ``n_eq`` equality and ``n_in`` inequality rows,
    written in place by the controller, and their solve."""

    def __init__(self, n: int, n_eq: int, n_in: int) -> None:
        import daqp

        self.daqp = daqp.solve
        self.H, self.g = np.zeros((n, n)), np.zeros(n)
        self.rows = np.zeros((n_eq + n_in, n))  # [A; C]
        self.upper, self.lower = np.zeros(n_eq + n_in), np.zeros(n_eq + n_in)  # [b; u], [b; l]
        self.A, self.C = self.rows[:n_eq], self.rows[n_eq:]
        self.b, self.u, self.l = self.upper[:n_eq], self.upper[n_eq:], self.lower[n_eq:]
        self.b_lower = self.lower[:n_eq]
        self.sense = np.zeros(n_eq + n_in, dtype=np.int32)
        self.sense[:n_eq] = EQUALITY

    def problem(self) -> tuple[np.ndarray, ...]:
        """``(H, g, A, b, C, l, u)``."""
        return self.H, self.g, self.A, self.b, self.C, self.l, self.u

    def solve(self) -> np.ndarray | None:
        """The optimum ``x``, or None when the QP has none (DAQP's exit flag: infeasible,
        cycling, iteration limit)."""
        self.b_lower[:] = self.b
        x, _, flag, _ = self.daqp(self.H, self.g, self.rows, self.upper, self.lower, self.sense)
        return x if flag == 1 else None
