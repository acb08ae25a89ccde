"""The ``segment_sweep`` stage: the seed's Table 3, precision / recall over a parameter grid.

A gather over a features stage: every combination of ``R_values`` x ``tau_values`` x
``T_values`` x ``k_values`` x ``l_values`` segments every labelled item (with the other
segment params from ``segment``) and is scored pooled over the items, as the seed's
Table 3 does for its one recording; ``worst_precision`` / ``worst_recall`` are the lowest
per-item values (a setting must hold on every recording, not only pooled). Outputs
``sweep.csv`` (one row per combination) and ``sweep_items.csv`` (one row per combination
and item). The default grid brackets the recommended T 240, k 120, R_ratio 2, tau 0.9.
"""

from __future__ import annotations

import itertools
from pathlib import Path

from pydantic import Field, ValidationError

from runner.errors import StageError
from runner.stage import Inputs, ParamProblem, Params, Stage
from stages.segment.params import SegmentParams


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
    libraries = ("numpy", "scipy")

    @classmethod
    def check(cls, params: SweepParams, root: Path) -> list[ParamProblem]:
        from runner.checks import missing_files

        return missing_files(params, root, "labels")

    @classmethod
    def depends_on(cls, params: SweepParams, root: Path) -> list[Path]:
        return [root / params.labels]

    def run(self, inputs: Inputs, params: SweepParams, out_dir: Path) -> None:
        from stages.feature_matrix import load_feature_matrix
        from stages.labels import item_truth, match_cuts, read_labels
        from stages.segment.run import segment_matrix

        path = inputs.resolve(params.labels)
        labels = read_labels(path)
        clips = {}
        for item, folder in sorted(inputs.paths.items()):
            if item in labels:
                fm = load_feature_matrix(folder, params.segment.features)
                clips[item] = (
                    fm,
                    item_truth(fm.info, labels[item], params.label_fps, params.label_first_frame),
                )
        if not clips:
            raise StageError(f"{path}: labels name none of the items {sorted(inputs.paths)}")
        mode = params.segment.threshold
        head = "features,direction,threshold,R,tau,T,k,l"
        rows = [f"{head},A,Q,M,precision,recall,worst_precision,worst_recall"]
        item_rows = [f"{head},item,A,Q,M,precision,recall"]
        grid = itertools.product(
            params.R_values, params.tau_values, params.T_values, params.k_values,
            params.l_values,
        )  # fmt: skip
        for r, tau, t, k, l in grid:
            change = {"tau": tau, "T": t, "k": k, "l": l, "plot": False}
            change[{"chi2": "quantile", "ratio": "R_ratio", "absolute": "R"}[mode]] = r
            change["k"] = k if k is not None else t
            try:
                p = SegmentParams(**{**params.segment.model_dump(), **change})
            except ValidationError as exc:
                first = exc.errors()[0]
                raise StageError(
                    f"segment_sweep.params: grid point {change} is not a valid segment setting:"
                    f" {'.'.join(map(str, first['loc']))}: {first['msg']}"
                ) from None
            a = q = m = 0
            worst_p = worst_r = 1.0
            key = f"{p.features},{p.direction},{mode},{r:g},{tau:g},{t},{p.k},{l}"
            for item, (fm, truth) in clips.items():
                seg = segment_matrix(fm, p)
                res = match_cuts([c / fm.fps for c in seg.cuts], truth, params.tolerance_s)
                a, q, m = a + res.correct, q + res.detected, m + res.manual
                worst_p, worst_r = min(worst_p, res.precision), min(worst_r, res.recall)
                item_rows.append(
                    f"{key},{item},{res.correct},{res.detected},{res.manual},"
                    f"{res.precision:.4f},{res.recall:.4f}"
                )
            prec = a / q if q else float(m == 0)
            rows.append(
                f"{key},{a},{q},{m},{prec:.4f},{a / m if m else 1.0:.4f},"
                f"{worst_p:.4f},{worst_r:.4f}"
            )
        (out_dir / "sweep.csv").write_text("\n".join(rows) + "\n")
        (out_dir / "sweep_items.csv").write_text("\n".join(item_rows) + "\n")
