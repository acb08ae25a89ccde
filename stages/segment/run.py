"""Segment one feature matrix with given params (no file I/O): used by the stage and sweep."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.feature_matrix import FeatureMatrix
from stages.segment.barbic import Trace, segment_both, segment_ppca
from stages.segment.params import SegmentParams


class Segmentation(NamedTuple):
    """Cuts of one clip and how they were found."""

    fps: float
    n_frames: int
    cuts: list[int]  # 0-based first frame of every segment after the first
    trace: Trace  # of the forward run
    frames: dict[str, int]  # T, k, l in the clip's frames
    used_columns: int
    backward: Trace | None = None  # the reversed pass (direction "both"), forward frames
    passes: dict[str, list[int]] | None = None  # forward / backward / both cut sets


def prepare(data: np.ndarray, standardize: bool) -> tuple[np.ndarray, int]:
    """Centre (and z-score) the columns; drop constant ones. Returns (x, kept columns)."""
    x = np.asarray(data, dtype=float)
    sd = x.std(axis=0)
    keep = sd > 1e-9 * max(float(sd.max()), 1e-300)
    x = x[:, keep] - x[:, keep].mean(axis=0)
    if standardize:
        x = x / sd[keep]
    return x, int(keep.sum())


def segment_matrix(fm: FeatureMatrix, p: SegmentParams) -> Segmentation:
    """Run the online PPCA segmentation of :mod:`stages.segment.barbic` on one clip."""
    x, used = prepare(fm.data, p.standardize)
    frames = p.frames(fm.fps)
    window, k0, step = frames["T"], frames["k"], frames["l"]
    r = p.detector_value()
    if p.direction == "forward":
        cuts, trace = segment_ppca(x, p.tau, window, k0, step, r, p.threshold)
        return Segmentation(fm.fps, len(x), cuts, trace, frames, used)
    res = segment_both(x, p.tau, window, k0, step, r, p.threshold)
    passes = {"forward": res.forward, "backward": res.backward, "both": res.both}
    return Segmentation(
        fm.fps, len(x), res.cuts, res.forward_trace, frames, used, res.backward_trace, passes
    )


def segments_table(cuts: list[int], n_frames: int) -> list[tuple[int, int]]:
    """Inclusive (start, end) frame ranges covering [0, n_frames) without gaps."""
    bounds = [0, *sorted(cuts), n_frames]
    return [(a, b - 1) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
