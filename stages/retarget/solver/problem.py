"""The retargeting problem of one clip, and the slice of it that one window solves.

``Problem`` holds everything a solver backend needs about a clip, in frame-major arrays
(frame t is row t): the per-frame parameters of ``frame_model`` (targets and weights), the
start guess, the acceleration weights, the variable bounds, the joint velocity limits and
the human foot contacts. ``Problem.window`` cuts the data of frames [start, end) with the
frames whose values are held (leading frames already committed by the previous window,
trailing frames at a seam between parallel segments).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from stages.retarget.frame_model import FrameModel


class Window(NamedTuple):
    """Data of one window of W frames; frame variables ``x = [base xyz, w, joints]``."""

    P: np.ndarray  # (W, n_param) per-frame parameters
    s_acc: np.ndarray  # (nx,) sqrt acceleration weights, per frame^2 units
    lower: np.ndarray  # (nx,) variable bounds (+-inf on the base)
    upper: np.ndarray
    vmax: np.ndarray  # (n_joint,) joint velocity limit per frame, rad
    ground_lower_m: np.ndarray  # (n_ground,) least height of each ground point
    stance: np.ndarray  # (W - 1, 2) bool: left/right foot fixed between t and t + 1
    n_fixed: int  # leading frames held at their start values
    n_fixed_tail: int = 0  # trailing frames held too (seams between parallel segments)
    support: np.ndarray | None = None  # (W, P) sole points in contact (dynamics != none)
    dynamics: Any = None  # zmp_banded.DynamicsModel, or None (dynamics: none)
    self_collision: Any = None  # selfcollision.SelfCollisionModel, or None (family off)


def held_frames(win: Window, w: int) -> np.ndarray:
    """(W,) bool: the frames a backend must leave at their start values."""
    held = np.zeros(w, bool)
    held[: win.n_fixed] = True
    held[w - win.n_fixed_tail :] = True
    return held


class Problem(NamedTuple):
    """The whole-trajectory problem of one clip (T frames)."""

    fm: FrameModel
    P: np.ndarray  # (T, n_param) per-frame parameters (frame_model.param_layout)
    x_init: np.ndarray  # (T, nx) start guess: base position from the targets, joints at rest
    s_acc: np.ndarray  # (nx,) sqrt acceleration weights, per frame^2 units
    lower: np.ndarray  # (nx,) variable bounds
    upper: np.ndarray
    vmax: np.ndarray  # (n_joint,) joint velocity limit x frame time, rad
    contact: np.ndarray  # (T, 2) bool human foot contact, left/right
    support: np.ndarray | None = None  # (T, P) sole points in contact (dynamics != none)
    dynamics: Any = None  # zmp_banded.DynamicsModel: a dynamics family is on
    self_collision: Any = None  # selfcollision.SelfCollisionModel: the family is on

    @property
    def n_frames(self) -> int:
        return self.P.shape[0]

    def window(self, start: int, end: int, n_fixed: int, n_fixed_tail: int = 0) -> Window:
        """Frames [start, end): a stance foot is fixed between two consecutive contact frames."""
        c = self.contact[start:end]
        sup = self.support[start:end] if self.support is not None else None
        return Window(self.P[start:end], self.s_acc, self.lower, self.upper, self.vmax,
                      self.fm.ground_lower_m, c[1:] & c[:-1], n_fixed, n_fixed_tail,
                      sup, self.dynamics, self.self_collision)  # fmt: skip

    def segment(self, start: int, end: int) -> Problem:
        """The same problem restricted to frames [start, end)."""
        sup = self.support[start:end] if self.support is not None else None
        return self._replace(P=self.P[start:end], x_init=self.x_init[start:end],
                             contact=self.contact[start:end], support=sup)  # fmt: skip


#: Window outcomes, whichever backend ran.
CONVERGED, MAX_ITER, STALLED, FAILED = "converged", "max_iter", "stalled", "failed"


class WindowInfo(NamedTuple):
    """What a backend did on one window.

    ``status``: ``converged`` (the backend's own test passed), ``max_iter`` (iteration
    limit reached while still making progress), ``stalled`` (no step was accepted: the
    method is stuck, more iterations will not help) or ``failed`` (the backend gave up,
    e.g. IPOPT's restoration failed); ``detail`` is the backend's own word for it.
    """

    status: str
    iterations: int
    seconds: float
    detail: str = ""


class WindowStats(NamedTuple):
    """What the solver did on one window of the clip (frames [start, end))."""

    start: int
    end: int
    status: str  # converged | max_iter | stalled | failed | violated (constraints.py)
    iterations: int  # over every attempt
    seconds: float
    attempts: tuple[str, ...] = ()  # the retries taken (windows.RETRIES), in order
    max_violation: dict[str, float] = {}  # per family, on the window's free frames
    detail: str = ""  # the backend's own status of the last attempt


def objective(fm: FrameModel, X: np.ndarray, win: Window) -> float:
    """The NLP's cost of X (W, nx): tracking residuals plus accelerations."""
    from stages.retarget.compiled import evaluate_full

    r = evaluate_full(fm, X, win.P)[0][:, :, 0]
    A = win.s_acc * (X[:-2] - 2.0 * X[1:-1] + X[2:])
    return float(0.5 * np.sum(r * r) + 0.5 * np.sum(A * A))
