"""Extra constraint families of the banded solver: a small interface any family implements.

The banded solver (``banded.py``) keeps its own families (ground, velocity, bounds, stance)
and takes any number of further ones, each a ``BandedFamily``: rows grouped by frame, every
group coupling ``span`` consecutive frames (1: one frame, e.g. a self-collision distance;
3: frames t - 1, t, t + 1, e.g. dynamics by central differences). A family returns, at the
window's current variables, the values of its rows and their Jacobians in the group's
frames (``Rows``); rows are inequalities ``c >= 0``, equalities ``c = 0`` or absent, per
row and group. The solver does everything else: augmented-Lagrangian multipliers and
penalties (``rho`` per squared unit of the row, continued from soft to ``rho`` as its own
families are), Gauss-Newton curvature ``rho J^T J`` placed in the band (whose half-width
grows to ``span nx - 1`` when ``span`` > 2), held frames, carrying multipliers to the next
window, and the stopping test (largest violation <= ``tol``, reported under ``key``).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import numpy as np

#: Row kinds of ``Rows.kind``.
ABSENT, INEQUALITY, EQUALITY = 0, 1, 2


class Rows(NamedTuple):
    """A family's rows over a window of W frames: group r couples frames r .. r + span - 1."""

    c: np.ndarray  # (W - span + 1, m) values
    J: np.ndarray  # (W - span + 1, m, span, nx) their Jacobians in the group's frames
    kind: np.ndarray  # (W - span + 1, m) int: ABSENT, INEQUALITY (c >= 0), EQUALITY (c = 0)


class BandedFamily(Protocol):
    """A constraint family the banded solver takes (``Banded(fm, families=...)``)."""

    key: str  # name and unit of its violation in the solver's report
    span: int  # frames each group couples
    m: int  # rows per group
    rho: float  # penalty per squared row unit at full stiffness
    tol: float  # a row violated by at most this holds

    def rows(self, X: np.ndarray, win: Any) -> Rows:
        """The rows at X (W, nx) of the window ``win`` (``problem.Window``)."""
        ...
