"""Foot support, gait cycles and the inverted-pendulum balance features (seed 3.3).

Support state per frame (seed 3.3.2): 0 double support, 1 left only, 2 right only, 3 none,
from the foot contacts of :mod:`stages.motion.contacts`.

A gait cycle of one foot runs from a touch-down of that foot to its next touch-down, and
the other foot must touch down once inside it, away from both ends (feet alternate).
That is what separates gait (walk, run, skip: the other foot lands near mid-cycle) from a
two-footed hop or jump, where both feet leave and land together, so the other foot's
touch-downs coincide with the cycle's ends (seed Table 5 counts walking cycles).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.motion.body import Body, odd_window
from stages.motion.contacts import ContactParams

DOUBLE, LEFT, RIGHT, NONE = 0, 1, 2, 3


class GaitParams(NamedTuple):
    """Thresholds of contact and cycle detection (all relative to the clip or in SI units)."""

    contact_height_m: float = 0.05  # above the joint's own floor level
    contact_speed_mps: float = 0.6  # horizontal joint speed while on the ground
    floor_percentile: float = 2.0  # percentile of a joint's height taken as its floor level
    min_contact_s: float = 0.05  # contacts / gaps shorter than this are noise
    min_cycle_s: float = 0.3
    max_cycle_s: float = 3.0
    # the other foot touches down inside (phase, 1 - phase) of the cycle; 0 disables the
    # check. 0.2: walking and running land it at ~0.5, even a strong limp stays inside
    # 0.3..0.7; a two-footed landing is within a few frames of the ends (phase < 0.05).
    alternation_phase: float = 0.2
    window_s: float = 1.0  # the per-frame gait features look at one nominal gait cycle

    @property
    def contact(self) -> ContactParams:
        """The foot-contact part (:func:`stages.motion.contacts.foot_contacts`)."""
        return ContactParams(
            self.contact_height_m, self.contact_speed_mps, self.floor_percentile,
            self.min_contact_s,
        )  # fmt: skip


class GaitCycle(NamedTuple):
    """One detected cycle of one foot (frames 0-based, inclusive)."""

    foot: str
    start_frame: int
    end_frame: int
    duration_s: float
    stride_length_m: float
    step_height_m: float
    duty_cycle: float


def support_state(contacts: dict[str, np.ndarray]) -> np.ndarray:
    """(T,) int: 0 double, 1 left, 2 right, 3 none."""
    lf, rf = contacts["l"], contacts["r"]
    state = np.full(len(lf), NONE, dtype=np.int64)
    state[lf & rf] = DOUBLE
    state[lf & ~rf] = LEFT
    state[~lf & rf] = RIGHT
    return state


def support_point(body: Body, state: np.ndarray) -> np.ndarray:
    """(T, 3) support foot position: the standing ankle, else the mid-point of the ankles."""
    la, ra = body.points["l_ankle"], body.points["r_ankle"]
    pf = 0.5 * (la + ra)
    pf[state == LEFT] = la[state == LEFT]
    pf[state == RIGHT] = ra[state == RIGHT]
    return pf


def pendulum(
    com: np.ndarray, foot: np.ndarray, forward: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Inverted pendulum length r (m) and angle theta (rad) in the sagittal plane.

    The seed's r = sqrt(dx^2 + dz^2) and theta = angle of COM from the vertical, with x the
    body's forward direction (not world X, so a turn does not change them) and z up.
    theta > 0 when the COM is ahead of the support foot.
    """
    d = com - foot
    d_fwd = np.einsum("ij,ij->i", d, forward)
    return np.hypot(d_fwd, d[:, 2]), np.arctan2(d_fwd, d[:, 2])


def _window_reduce(x: np.ndarray, win: int, how: str) -> np.ndarray:
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    if how == "mean":
        return uniform_filter1d(x.astype(float), win, mode="nearest")
    return maximum_filter1d(x.astype(float), win, mode="nearest")


def gait_features(
    body: Body, state: np.ndarray, fps: float, p: GaitParams
) -> dict[str, np.ndarray]:
    """Per-frame D, h, h_s, d_h (seed 3.3.2), each (T,).

    h: step length |(x_rf - x_lf) . forward|, m. D, h_s and d_h are defined over a gait
    cycle; per frame they are taken over a centred window of one nominal cycle
    (``window_s``), so they exist in every frame, also where nobody walks:
        D   duty cycle: mean of s_j / 2 (s_j = number of supporting feet);
        h_s stride length: horizontal distance the mid-hip travels in the window (one
            stride per cycle in periodic gait), m;
        d_h step height: highest ankle above its floor level in the window, m.
    """
    win = odd_window(p.window_s, fps, 3)
    n_support = np.where(state == DOUBLE, 2, np.where(state == NONE, 0, 1))
    duty = _window_reduce(n_support / 2.0, win, "mean")
    la, ra = body.points["l_ankle"], body.points["r_ankle"]
    step = np.abs(np.einsum("ij,ij->i", ra - la, body.forward))
    hip = body.points["midhip"][:, :2]
    half = win // 2
    idx = np.arange(len(hip))
    lo, hi = np.clip(idx - half, 0, len(hip) - 1), np.clip(idx + half, 0, len(hip) - 1)
    stride = np.linalg.norm(hip[hi] - hip[lo], axis=1) * win / np.maximum(hi - lo, 1)
    lift = np.maximum(
        la[:, 2] - np.percentile(la[:, 2], p.floor_percentile),
        ra[:, 2] - np.percentile(ra[:, 2], p.floor_percentile),
    )
    height = _window_reduce(lift, win, "max")
    return {"D": duty, "h": step, "h_s": stride, "d_h": height}


def gait_cycles(
    body: Body, contacts: dict[str, np.ndarray], state: np.ndarray, fps: float, p: GaitParams
) -> list[GaitCycle]:
    """Cycles of both feet, touch-down to next touch-down, sorted by start frame.

    A cycle counts only when the other foot touches down inside it at a phase in
    (``alternation_phase``, 1 - ``alternation_phase``): feet that land together (hops,
    jumps) make no gait cycle.
    """
    n_support = np.where(state == DOUBLE, 2, np.where(state == NONE, 0, 1))
    downs = {s: touch_downs(contacts[s]) for s in ("l", "r")}
    cycles = []
    for s, name in (("l", "left"), ("r", "right")):
        down, other = downs[s], downs["r" if s == "l" else "l"]
        ankle = body.points[f"{s}_ankle"]
        floor = np.percentile(ankle[:, 2], p.floor_percentile)
        for a, b in zip(down[:-1], down[1:]):
            dur = (b - a) / fps
            if not p.min_cycle_s <= dur <= p.max_cycle_s:
                continue
            if not _alternates(a, b, other, p.alternation_phase):
                continue
            stride = float(np.linalg.norm(ankle[b, :2] - ankle[a, :2]))
            cycles.append(GaitCycle(
                name, int(a), int(b - 1), float(dur), stride,
                float(ankle[a:b, 2].max() - floor), float(n_support[a:b].mean() / 2.0),
            ))  # fmt: skip
    return sorted(cycles, key=lambda c: (c.start_frame, c.foot))


def touch_downs(contact: np.ndarray) -> np.ndarray:
    """Frames where a foot's contact switches on (0-based, the first frame on the ground)."""
    return np.flatnonzero(np.diff(contact.astype(np.int8)) == 1) + 1


def _alternates(a: int, b: int, other_downs: np.ndarray, phase: float) -> bool:
    """Does the other foot touch down inside (a, b) at a phase in (phase, 1 - phase)?"""
    if phase <= 0:
        return True
    x = (other_downs - a) / float(b - a)
    return bool(np.any((x > phase) & (x < 1.0 - phase)))
