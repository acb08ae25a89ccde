"""Trimming and resampling of motions: linear for positions, slerp for rotations.

``resample_samples`` also serves the ROS readers, whose samples arrive at irregular
timestamps: it puts them on a uniform grid and reports the gaps it had to bridge.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.motion import Motion, quat
from stages.motion.rate import same_rate


class Resampled(NamedTuple):
    """Samples on a uniform grid ``times_s`` (grid starts at the first input time)."""

    times_s: np.ndarray  # (N,)
    positions: np.ndarray  # (N, ..., 3)
    rotations: np.ndarray  # (N, ..., 4) wxyz
    gaps_s: list[tuple[float, float]]  # input intervals longer than 1.5 x the median step


def uniform_grid(t0_s: float, t1_s: float, fps: float) -> np.ndarray:
    """Times ``t0, t0 + 1/fps, ...`` up to ``t1`` (inclusive within 1e-9 s)."""
    n = int(np.floor((t1_s - t0_s) * fps + 1e-9)) + 1
    return t0_s + np.arange(n) / fps


def snap_to_samples(query_s: np.ndarray, times_s: np.ndarray, resolution_s: float) -> np.ndarray:
    """``query_s`` with every time closer than ``resolution_s`` to a sample time moved onto it.

    Recorded time stamps have a finite resolution (ROS: integer nanoseconds), so a grid
    time that differs from a stamp by less than that is the same instant: the sample is
    then taken as recorded instead of being interpolated with a weight that only reflects
    rounding.
    """
    query_s = np.asarray(query_s, float)
    times_s = np.asarray(times_s, float)
    if times_s.size == 0:
        return query_s
    i = np.clip(np.searchsorted(times_s, query_s), 1, max(1, times_s.size - 1))
    left, right = times_s[i - 1], times_s[np.minimum(i, times_s.size - 1)]
    nearest = np.where(np.abs(query_s - left) <= np.abs(right - query_s), left, right)
    return np.where(np.abs(query_s - nearest) < resolution_s, nearest, query_s)


def interpolate(
    times_s: np.ndarray, positions: np.ndarray, rotations: np.ndarray, query_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (linear) and rotations (slerp) at ``query_s`` from samples at ``times_s``.

    ``times_s`` must be strictly increasing; queries outside are clamped to the ends.
    """
    times_s = np.asarray(times_s, float)
    q = np.clip(np.asarray(query_s, float), times_s[0], times_s[-1])
    if times_s.size == 1:
        idx = np.zeros(q.size, dtype=int)
        return positions[idx], rotations[idx]
    i = np.clip(np.searchsorted(times_s, q, side="right") - 1, 0, times_s.size - 2)
    alpha = (q - times_s[i]) / (times_s[i + 1] - times_s[i])
    a_pos = alpha.reshape(-1, *([1] * (positions.ndim - 1)))
    pos = (1.0 - a_pos) * positions[i] + a_pos * positions[i + 1]
    a_rot = alpha.reshape(-1, *([1] * (rotations.ndim - 2)))
    rot = quat.slerp(rotations[i], rotations[i + 1], a_rot)
    return pos, rot


def find_gaps(times_s: np.ndarray, factor: float = 1.5) -> list[tuple[float, float]]:
    """Intervals between samples longer than ``factor`` x the median sampling step."""
    dt = np.diff(np.asarray(times_s, float))
    if dt.size == 0:
        return []
    limit = factor * float(np.median(dt))
    return [(float(times_s[k]), float(times_s[k + 1])) for k in np.flatnonzero(dt > limit)]


def resample_samples(
    times_s: np.ndarray, positions: np.ndarray, rotations: np.ndarray, fps: float
) -> Resampled:
    """Irregular samples onto the uniform grid at ``fps`` from the first to the last time."""
    grid = uniform_grid(float(times_s[0]), float(times_s[-1]), fps)
    pos, rot = interpolate(times_s, positions, rotations, grid)
    return Resampled(grid, pos, rot, find_gaps(times_s))


def resample(motion: Motion, fps: float) -> Motion:
    """The motion on a new uniform time grid at ``fps`` (same start, duration <= original)."""
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if fps == motion.fps:
        return motion
    if same_rate(motion.fps, fps):  # the same rate, rounded differently: relabel, keep frames
        return motion.replace(fps=fps, provenance=dict(motion.provenance, rate_taken_as=fps))
    times = np.arange(motion.n_frames) / motion.fps
    grid = uniform_grid(0.0, float(times[-1]), fps)
    pos, rot = interpolate(times, motion.root_pos, motion.rotations, grid)
    prov = dict(motion.provenance, resampled_from_fps=motion.fps)
    return motion.replace(fps=fps, root_pos=pos, rotations=rot, provenance=prov)


def trim(
    motion: Motion,
    start_frame: int | None = None,
    end_frame: int | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
) -> Motion:
    """Keep frames ``[start, end)`` given as frame indices or as times (s) of this motion.

    Times round to the nearest frame. ``provenance["frame_range"]`` keeps counting in the
    source file's frames (valid as long as no resampling happened before).
    """
    n = motion.n_frames
    start = 0 if start_frame is None else start_frame
    end = n if end_frame is None else end_frame
    if start_s is not None:
        start = max(start, round(start_s * motion.fps))
    if end_s is not None:
        end = min(end, round(end_s * motion.fps) + 1)
    start, end = max(start, 0), min(end, n)
    if end - start < 1:
        raise ValueError(f"trim keeps no frames (range [{start}, {end}) of {n} frames)")
    if (start, end) == (0, n):
        return motion
    prov = dict(motion.provenance)
    first = prov.get("frame_range", [0, n])[0]
    prov["frame_range"] = [first + start, first + end]
    return motion.replace(
        root_pos=motion.root_pos[start:end], rotations=motion.rotations[start:end], provenance=prov
    )
