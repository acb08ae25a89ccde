"""Per-frame body geometry from a motion: role points, heading, smoothed derivatives.

Everything here is in the motion artifact's frame: metres, Z up, X forward; heading is
the body's own forward direction (perpendicular to the hip line, horizontal), so features
built on it do not change when the actor turns.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.motion.motion import Motion
from stages.motion.skeleton import SkeletonMap

UP = np.array([0.0, 0.0, 1.0])


class ShortClipError(ValueError):
    """The clip has too few frames for a derivative filter."""


class Body(NamedTuple):
    """Role positions and body frame of every frame."""

    points: dict[str, np.ndarray]  # name -> (T, 3) m
    spine: list[np.ndarray]  # trunk polyline neck -> mid-hip, each (T, 3) m
    forward: np.ndarray  # (T, 3) unit horizontal heading
    left: np.ndarray  # (T, 3) unit horizontal, forward x left = up


def _first_child(parents: np.ndarray, j: int) -> int:
    kids = np.flatnonzero(parents == j)
    return int(kids[0]) if len(kids) else -1


def body_geometry(motion: Motion, smap: SkeletonMap, positions: np.ndarray) -> Body:
    """Role points plus derived points (mid-hip, head top, hand ends, missing toes).

    Derived points, because the mocap skeleton has no marker there:
        * ``head_end`` (vertex): the head's child joint (BVH end site) when present, else
          the head joint extended by its neck-to-head vector.
        * ``{l,r}_hand_end`` (3rd metacarpal head): wrist + 0.32 x forearm vector (de Leva's
          male hand-to-forearm length ratio 86.2 / 268.9 mm).
        * ``{l,r}_toe``: the ankle when the skeleton has no toe joint.
    """
    idx = smap.index
    pts = {lm: positions[:, j] for lm, j in idx.items() if j >= 0}
    pts["midhip"] = 0.5 * (pts["l_hip"] + pts["r_hip"])
    child = _first_child(motion.parents, idx["head"])
    if child >= 0:
        pts["head_end"] = positions[:, child]
    else:
        pts["head_end"] = 2.0 * pts["head"] - pts["neck"]
    for s in ("l", "r"):
        pts[f"{s}_hand_end"] = pts[f"{s}_wrist"] + 0.32 * (pts[f"{s}_wrist"] - pts[f"{s}_elbow"])
        pts.setdefault(f"{s}_toe", pts[f"{s}_ankle"])
    spine = [pts["neck"]] + [pts[k] for k in ("chest", "spine") if k in pts] + [pts["midhip"]]
    left = pts["l_hip"] - pts["r_hip"]
    left = left - left[:, 2:3] * UP
    norm = np.linalg.norm(left, axis=1, keepdims=True)
    left = left / np.maximum(norm, 1e-9)
    forward = np.cross(left, UP)
    return Body(pts, spine, forward, left)


def odd_window(window_s: float, fps: float, minimum: int) -> int:
    """An odd window length in frames covering ``window_s`` seconds (at least ``minimum``)."""
    n = max(int(round(window_s * fps)), minimum)
    return n if n % 2 == 1 else n + 1


def smoothed_derivatives(
    x: np.ndarray, fps: float, window_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivatives of (T, ...) signals by Savitzky-Golay filtering.

    A cubic fitted over ``window_s`` seconds differentiates the mocap noise away (plain
    finite differences of 120 fps positions give accelerations dominated by marker jitter)
    while keeping the timing of impacts. Returns (dx/dt, d2x/dt2) in units/s and units/s^2.
    """
    from scipy.signal import savgol_filter

    n = len(x)
    win = odd_window(window_s, fps, 5)
    if n < win:
        win = n if n % 2 == 1 else n - 1
    if win < 5:
        raise ShortClipError(f"clip of {n} frames is too short to differentiate (need >= 5)")
    dt = 1.0 / fps
    v = savgol_filter(x, win, 3, deriv=1, delta=dt, axis=0, mode="interp")
    a = savgol_filter(x, win, 3, deriv=2, delta=dt, axis=0, mode="interp")
    return v, a
