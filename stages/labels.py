"""Ground-truth segment labels and how detected cuts are scored against them.

Labels files are ``file,start_frame,end_frame,label`` (datasets/cmu/labels.csv). Shared by
the segment, score and synthesis stage families.

Frames in the labels file are 1-based inclusive source (AMC) frame numbers at
``label_fps``. Motion frame i (0-based) is source frame number ``first + i``, where
``first`` comes from the motion's provenance: ``frame_range[0]`` (the file frame index
that became motion frame 0) plus ``first_frame_number`` (the number the file gives its
frame 0: 1 in AMC; 0 in BVH, whose cgspeed conversions number the T-pose 0 and then
follow the AMC numbers). Everything is compared in seconds, so resampled motions score
correctly too.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import NamedTuple

import numpy as np

from runner.errors import StageError


class LabelSegment(NamedTuple):
    start_frame: int
    end_frame: int
    label: str


def read_labels(path: Path) -> dict[str, list[LabelSegment]]:
    """Item (file stem) -> its segments sorted by start.

    Raises StageError naming the file and line (every stage that reads labels shows it as is).
    """
    try:
        return _read_labels(path)
    except OSError as e:
        raise StageError(
            f"{path}: cannot read the labels file ({e.strerror}); set params.labels"
        ) from None
    except ValueError as e:
        raise StageError(str(e)) from None


def _read_labels(path: Path) -> dict[str, list[LabelSegment]]:
    out: dict[str, list[LabelSegment]] = {}
    with open(path, newline="") as fh:
        rows = csv.reader(fh)
        header = next(rows, None)
        if header is None or [h.strip() for h in header[:4]] != [
            "file", "start_frame", "end_frame", "label"
        ]:  # fmt: skip
            raise ValueError(f"{path}:1: header must be file,start_frame,end_frame,label")
        for line, row in enumerate(rows, 2):
            if not row:
                continue
            try:
                item, a, b, lab = row[0].strip(), int(row[1]), int(row[2]), row[3].strip()
            except (IndexError, ValueError):
                raise ValueError(
                    f"{path}:{line}: expected file,int,int,label, got {','.join(row)!r}"
                ) from None
            if b < a:
                raise ValueError(f"{path}:{line}: end_frame {b} < start_frame {a}")
            out.setdefault(item, []).append(LabelSegment(a, b, lab))
    for segs in out.values():
        segs.sort()
    return out


def source_frame_of_first(info: dict) -> int:
    """Source frame number of motion frame 0 from provenance-derived ``info`` (default 1)."""
    fr = info.get("frame_range")
    if not fr:
        return 1
    return int(fr[0]) + int(info.get("first_frame_number") or 0)


def true_cuts_s(segs: list[LabelSegment], label_fps: float, first_frame: int) -> list[float]:
    """Times (s, from motion frame 0) of the first frame of every segment after the first."""
    return [(s.start_frame - first_frame) / label_fps for s in segs[1:]]


def item_truth(
    info: dict, segs: list[LabelSegment], label_fps: float, label_first_frame: int | None
) -> list[float]:
    """True cut times (s from motion frame 0) of one item; ``label_first_frame`` None: from
    the motion's provenance in ``info``."""
    first = source_frame_of_first(info) if label_first_frame is None else label_first_frame
    return true_cuts_s(segs, label_fps, first)


def item_spans(
    info: dict, segs: list[LabelSegment], label_fps: float, label_first_frame: int | None
) -> list[tuple[float, float]]:
    """True segments [start, end) (s from motion frame 0) of one item, as :func:`item_truth`."""
    first = source_frame_of_first(info) if label_first_frame is None else label_first_frame
    return true_spans_s(segs, label_fps, first)


def detected_accuracy(cuts_s: list[float], truth: list[tuple[float, float]]) -> float:
    """ACA frame accuracy of detected cuts over the labelled range of ``truth``."""
    if not truth:
        return 0.0
    return frame_accuracy(segment_spans(cuts_s, truth[0][0], truth[-1][1]), truth)


# ---------------------------------------------------------------- matching cuts
# One-to-one matching of detected and true cut times within a tolerance.
#
# Each true cut may be claimed by at most one detection and vice versa (a burst of three
# detections around one transition scores one hit and two false alarms). Among the
# matchings with the most pairs within the tolerance, the one with the smallest total time
# error is taken (Hungarian algorithm with a prohibitive cost for out-of-tolerance pairs).


class Match(NamedTuple):
    correct: int  # A
    detected: int  # Q
    manual: int  # M
    pairs: list[tuple[float, float]]  # (detected_s, true_s)

    @property
    def precision(self) -> float:
        return self.correct / self.detected if self.detected else float(self.manual == 0)

    @property
    def recall(self) -> float:
        return self.correct / self.manual if self.manual else 1.0


def match_cuts(detected_s: list[float], true_s: list[float], tolerance_s: float) -> Match:
    """Maximum one-to-one matching of |detected - true| <= tolerance_s."""
    from scipy.optimize import linear_sum_assignment

    d, t = np.asarray(detected_s, float), np.asarray(true_s, float)
    if len(d) == 0 or len(t) == 0:
        return Match(0, len(d), len(t), [])
    err = np.abs(d[:, None] - t[None, :])
    ok = err <= tolerance_s + 1e-9
    big = 1.0 + err[ok].sum() if ok.any() else 1.0
    cost = np.where(ok, err / (tolerance_s + 1e-9) * 1e-3, big * 1e3)
    rows, cols = linear_sum_assignment(cost)
    pairs = [(float(d[i]), float(t[j])) for i, j in zip(rows, cols) if ok[i, j]]
    return Match(len(pairs), len(d), len(t), sorted(pairs))


# ---------------------------------------------------------------- frame accuracy
# ACA-style accuracy (Zhou, De la Torre & Hodgins, "Aligned cluster analysis", 2008/2013):
# detected segments are matched one-to-one to true segments so that the matched pairs
# overlap in the most frames (Hungarian algorithm on the overlap matrix); the accuracy is
# that overlap over the labelled frames. With every segment its own cluster this scores
# where the boundaries are, frame by frame: a cut 0.3 s late costs 0.3 s of frames, a
# missing cut costs the whole shorter segment, an extra cut the smaller piece.


def segment_spans(cuts_s: list[float], start_s: float, end_s: float) -> list[tuple[float, float]]:
    """The segments [a, b) between ``start_s`` and ``end_s`` cut at ``cuts_s`` (s)."""
    inner = sorted(c for c in cuts_s if start_s < c < end_s)
    bounds = [start_s, *inner, end_s]
    return list(zip(bounds[:-1], bounds[1:]))


def frame_accuracy(detected: list[tuple[float, float]], truth: list[tuple[float, float]]) -> float:
    """Share of the labelled time covered by one-to-one matched (detected, true) segments."""
    from scipy.optimize import linear_sum_assignment

    total = sum(b - a for a, b in truth)
    if total <= 0 or not detected:
        return 0.0
    overlap = np.array(
        [[max(0.0, min(b, tb) - max(a, ta)) for ta, tb in truth] for a, b in detected]
    )
    rows, cols = linear_sum_assignment(overlap, maximize=True)
    return float(overlap[rows, cols].sum() / total)


def true_spans_s(
    segs: list[LabelSegment], label_fps: float, first_frame: int
) -> list[tuple[float, float]]:
    """Labelled segments as [start, end) times (s from motion frame 0)."""
    return [
        ((s.start_frame - first_frame) / label_fps, (s.end_frame + 1 - first_frame) / label_fps)
        for s in segs
    ]
