"""The ``segment_sweep`` stage: the seed's Table 3, precision / recall over a parameter grid.

A gather over a features stage: every combination of ``R_values`` x ``tau_values`` x
``T_values`` x ``k_values`` x ``l_values`` segments every labelled item (with the other
segment params from ``segment``) and is scored pooled over the items, as the seed's
Table 3 does for its one recording; ``worst_precision`` / ``worst_recall`` are the lowest
per-item values (a setting must hold on every recording, not only pooled). Outputs
``sweep.csv`` (one row per combination) and ``sweep_items.csv`` (one row per combination
and item), both with the ACA frame accuracy. The default grid brackets T 240, k 120 (the
default 2 s / 1 s windows), R_ratio 2, tau 0.9.

:func:`score_setting` scores one setting over labelled clips; the seed-tables and the
leave-one-recording-out benchmarks use it too.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from pydantic import Field, ValidationError

from runner.errors import StageError
from runner.stage import Inputs, Params, Stage
from stages.segment.params import SegmentParams

if TYPE_CHECKING:
    from stages.feature_matrix import FeatureMatrix
    from stages.labels import Match


class SweepParams(Params):
    """Grid and scoring params of the sweep."""

    name: str = "sweep"
    labels: str = "datasets/cmu/labels.csv"
    tolerance_s: float = Field(0.5, gt=0)
    label_fps: float = Field(120.0, gt=0)
    label_first_frame: int | None = None
    # the other segment params; R_values are read per its threshold mode (R_ratio, R, quantile)
    segment: SegmentParams = SegmentParams(plot=False, threshold="ratio")
    R_values: list[float] = [1.5, 2.0, 2.5, 3.0]  # R_ratio, R or quantile, per segment.threshold
    tau_values: list[float] = [0.8, 0.9, 0.95]
    T_values: list[int] = [210, 240, 270]
    k_values: list[int | None] = [90, 120, 150]  # None: k = T (the seed's)
    l_values: list[int] = [10]


class SegmentSweepStage(Stage):
    """Precision / recall of the segmentation over a grid of (R, tau, T, l)."""

    name = "segment_sweep"
    version = "2"
    Params = SweepParams
    gather = True
    outputs = ("sweep.csv", "sweep_items.csv")
    file_params = ("labels",)
    libraries = ("numpy", "scipy")

    def run(self, inputs: Inputs, params: SweepParams, out_dir: Path) -> None:
        from stages.feature_matrix import load_feature_matrix
        from stages.labels import read_labels

        path = inputs.resolve(params.labels)
        labels = read_labels(path)
        clips = {
            item: labelled_clip(
                load_feature_matrix(folder, params.segment.features), labels[item],
                params.label_fps, params.label_first_frame,
            )
            for item, folder in sorted(inputs.paths.items())
            if item in labels
        }  # fmt: skip
        if not clips:
            raise StageError(f"{path}: labels name none of the items {sorted(inputs.paths)}")
        mode = params.segment.threshold
        head = "features,direction,threshold,R,tau,T,k,l"
        rows = [f"{head},A,Q,M,precision,recall,worst_precision,worst_recall,frame_accuracy"]
        item_rows = [f"{head},item,A,Q,M,precision,recall,frame_accuracy"]
        grid = itertools.product(
            params.R_values, params.tau_values, params.T_values, params.k_values,
            params.l_values,
        )  # fmt: skip
        for r, tau, t, k, l in grid:
            change = {"tau": tau, "T": t, "k": k if k is not None else t, "l": l, "plot": False}
            change[{"chi2": "quantile", "ratio": "R_ratio", "absolute": "R"}[mode]] = r
            try:
                p = SegmentParams(**{**params.segment.model_dump(), **change})
            except ValidationError as exc:
                first = exc.errors()[0]
                raise StageError(
                    f"segment_sweep.params: grid point {change} is not a valid segment setting:"
                    f" {'.'.join(map(str, first['loc']))}: {first['msg']}"
                ) from None
            res = score_setting(clips, p, params.tolerance_s)
            key = f"{p.features},{p.direction},{mode},{r:g},{tau:g},{t},{p.k},{l}"
            for item, (m, acc) in res.items.items():
                item_rows.append(
                    f"{key},{item},{m.correct},{m.detected},{m.manual},{m.precision:.4f},"
                    f"{m.recall:.4f},{acc:.4f}"
                )
            worst_p = min(m.precision for m, _ in res.items.values())
            worst_r = min(m.recall for m, _ in res.items.values())
            rows.append(
                f"{key},{res.A},{res.Q},{res.M},{res.precision:.4f},{res.recall:.4f},"
                f"{worst_p:.4f},{worst_r:.4f},{res.frame_accuracy:.4f}"
            )
        (out_dir / "sweep.csv").write_text("\n".join(rows) + "\n")
        (out_dir / "sweep_items.csv").write_text("\n".join(item_rows) + "\n")


class LabelledClip(NamedTuple):
    """One clip's features and its ground truth, in seconds from motion frame 0."""

    features: FeatureMatrix
    cuts_s: list[float]
    spans_s: list[tuple[float, float]]


def labelled_clip(
    fm: FeatureMatrix, segs: list, label_fps: float, label_first_frame: int | None
) -> LabelledClip:
    """A clip's truth from its labels (frame numbering from its provenance in ``fm.info``)."""
    from stages.labels import item_spans, item_truth

    return LabelledClip(
        fm,
        item_truth(fm.info, segs, label_fps, label_first_frame),
        item_spans(fm.info, segs, label_fps, label_first_frame),
    )


class SettingScore(NamedTuple):
    """One segment setting scored over labelled clips: per item and pooled."""

    items: dict[str, tuple[Match, float]]  # item -> (cut matching, frame accuracy)
    A: int
    Q: int
    M: int
    frame_accuracy: float  # pooled, weighted by labelled time

    @property
    def precision(self) -> float:
        return self.A / self.Q if self.Q else float(self.M == 0)

    @property
    def recall(self) -> float:
        return self.A / self.M if self.M else 1.0


def score_setting(
    clips: dict[str, LabelledClip], p: SegmentParams, tolerance_s: float
) -> SettingScore:
    """Segment every clip with ``p`` and score its cuts (one-to-one within the tolerance)
    and its segments (ACA frame accuracy) against the truth."""
    from stages.labels import detected_accuracy, match_cuts
    from stages.segment.run import segment_matrix

    items = {}
    for item, clip in clips.items():
        fm = clip.features
        cuts = [c / fm.fps for c in segment_matrix(fm, p).cuts]
        items[item] = (match_cuts(cuts, clip.cuts_s, tolerance_s),
                       detected_accuracy(cuts, clip.spans_s))  # fmt: skip
    a, q, m = (
        sum(getattr(x, k) for x, _ in items.values()) for k in ("correct", "detected", "manual")
    )
    weight = {i: sum(e - s for s, e in c.spans_s) for i, c in clips.items()}
    total = sum(weight.values())
    acc = sum(items[i][1] * weight[i] for i in items) / total if total else 0.0
    return SettingScore(items, a, q, m, acc)
