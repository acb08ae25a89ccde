"""The constraint families of the retargeting NLP and how far a solution violates each.

A family is a residual of the frame variables, its bounds and a violation measure in
physical units with the tolerance under which it counts as held. Every backend is judged
by these measures on the frames it was free to move (not by its own stopping test), so
"converged" means the same whichever solver ran. Families:

* ``ground_m``: ground points (foot collision points, knee/elbow/hand/head points) below
  their least height, m;
* ``velocity_ratio``: joint speed above the velocity bound (0.99 x the URDF limit), as a
  fraction of the bound (0.003: 0.3 % over the bound, still under the URDF limit);
* ``position_rad``: joint angles outside their limits, rad;
* ``stance_m``: horizontal motion of a stance foot keypoint between two contact frames, m;
* ``zmp_m`` (only with ``dynamics: zmp``, ``zmp.py``): the body model's multi-body ZMP's
  distance outside the shrunk support polygon in contact frames (times the vertical force
  in body weights where that is below one: the unsupported moment over the weight), or in
  flight the COM's deviation from the ballistic acceleration times dt^2, m;
* ``self_collision_m`` (only with ``self_collision``, ``selfcollision.py``): how far a pair of
  the robot's own collision geoms is inside its clearance (exact MuJoCo distances), m.

A new family adds a ``Family`` here with its per-frame measure, and its rows to the
per-frame inequality function of ``frame_model`` (the backends take every row of ``ground``
with its lower bound) or, when its rows change with the solution, to a backend's own
active set (``selfcollision.py`` in ``banded.py``); it appears in ``max_violation``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from stages.retarget.compiled import evaluate_full
from stages.retarget.solver.problem import Window


class Evaluation(NamedTuple):
    """What the measures need of a solution X (W, nx) of a window."""

    X: np.ndarray  # (W, nx)
    g: np.ndarray  # (W, n_ground) ground point heights, m
    F: np.ndarray  # (W, 4) foot keypoints xy, m
    win: Window


class Family(NamedTuple):
    """One constraint family: a per-frame violation measure and its tolerance."""

    key: str  # key in ``max_violation`` (name and unit)
    tolerance: float
    measure: Callable[[Evaluation], np.ndarray]  # (W,) violation per frame, >= 0
    pairs: bool = False  # a measure of frame pairs (t, t + 1), stored on frame t + 1


def _ground(e: Evaluation) -> np.ndarray:
    return np.maximum(0.0, (e.win.ground_lower_m - e.g).max(axis=1))


def _pairs_to_frames(v: np.ndarray, w: int) -> np.ndarray:
    """(W - 1,) per frame pair -> (W,) on the later frame of each pair."""
    out = np.zeros(w)
    out[1:] = v
    return out


def _velocity(e: Evaluation) -> np.ndarray:
    dq = np.abs(np.diff(e.X[:, 6:], axis=0))
    ratio = (dq / e.win.vmax).max(axis=1) if len(dq) else np.zeros(0)
    return _pairs_to_frames(np.maximum(0.0, ratio - 1.0), len(e.X))


def _position(e: Evaluation) -> np.ndarray:
    q, lo, hi = e.X[:, 6:], e.win.lower[6:], e.win.upper[6:]
    return np.maximum(0.0, np.maximum(lo - q, q - hi).max(axis=1))


def _stance(e: Evaluation) -> np.ndarray:
    mask = np.repeat(e.win.stance, 2, axis=1)
    slide = np.abs(np.diff(e.F, axis=0)) * mask
    return _pairs_to_frames(slide.max(axis=1) if len(slide) else np.zeros(0), len(e.X))


def _zmp(e: Evaluation) -> np.ndarray:
    if e.win.dynamics is None:
        return np.zeros(len(e.X))
    from stages.retarget.solver.zmp import violation

    return violation(e.win.dynamics.body, e.X, e.win.P, e.win.support)


def _self_collision(e: Evaluation) -> np.ndarray:
    if e.win.self_collision is None:
        return np.zeros(len(e.X))
    return e.win.self_collision.violation(e.X, e.win.P)


FAMILIES: tuple[Family, ...] = (
    Family("ground_m", 1e-3, _ground),
    Family("velocity_ratio", 3e-3, _velocity, pairs=True),
    Family("position_rad", 1e-4, _position),
    Family("stance_m", 1e-4, _stance, pairs=True),
    Family("zmp_m", 1e-3, _zmp),
    Family("self_collision_m", 1e-3, _self_collision),
)


def evaluate(fm, X: np.ndarray, win: Window) -> Evaluation:  # noqa: ANN001 (FrameModel)
    """Ground heights and foot positions of X (one compiled call over the window)."""
    out = evaluate_full(fm, X, win.P)
    return Evaluation(X, out[3][:, :, 0], out[5][:, :, 0], win)


def violations(fm, X: np.ndarray, win: Window) -> dict[str, float]:  # noqa: ANN001
    """Largest violation of each family over the frames the window was free to move."""
    e = evaluate(fm, X, win)
    a, b = win.n_fixed, len(X) - win.n_fixed_tail
    out = {}
    for fam in FAMILIES:
        v = fam.measure(e)
        hi = min(b + 1, len(X)) if fam.pairs else b  # pair (t, t+1) is on t + 1
        out[fam.key] = float(v[a:hi].max()) if hi > a else 0.0
    return out


def violated(v: dict[str, float]) -> list[str]:
    """The families whose violation exceeds their tolerance."""
    tol = {f.key: f.tolerance for f in FAMILIES}
    return [k for k, x in v.items() if x > tol[k]]
