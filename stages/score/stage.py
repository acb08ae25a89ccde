"""The ``score_segments`` stage: precision / recall of cuts against labels (seed Table 4)
and the ACA-style frame accuracy (:func:`stages.labels.frame_accuracy`).

A gather over a segment stage: one task sees every item's ``segment.json`` and reads the
labels file named in params (default ``datasets/cmu/labels.csv``, resolved against the
pipeline folder and hashed into the cache key). Items without labels are listed but left
out of the pooled numbers. Outputs ``scores.csv`` (one row per item plus ``pooled``),
``matches.csv`` (every detected and true cut with its partner) and ``scores.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import Field

from runner.errors import StageError
from runner.stage import Inputs, Params, Stage


class ScoreParams(Params):
    """Params of the scoring stage."""

    name: str = "scores"  # item id of the single task
    labels: str = "datasets/cmu/labels.csv"
    tolerance_s: float = Field(0.5, gt=0)  # one-to-one match window, +- s
    label_fps: float = Field(120.0, gt=0)  # frame rate of the labels' frame numbers
    label_first_frame: int | None = None  # None: from the motion's provenance


class ScoreSegmentsStage(Stage):
    """Score every item's cuts against ground truth, per item and pooled."""

    name = "score_segments"
    version = "1"
    Params = ScoreParams
    gather = True
    outputs = ("scores.csv", "matches.csv", "scores.json")
    file_params = ("labels",)
    libraries = ("numpy", "scipy")

    def run(self, inputs: Inputs, params: ScoreParams, out_dir: Path) -> None:
        from stages.labels import detected_accuracy, item_spans, item_truth, match_cuts, read_labels

        path = inputs.resolve(params.labels)
        labels = read_labels(path)
        rows, match_rows, report = [], [], {"items": {}, "tolerance_s": params.tolerance_s}
        pooled = [0, 0, 0]
        acc_time = [0.0, 0.0]  # matched labelled seconds, labelled seconds
        for item, folder in sorted(inputs.paths.items()):
            meta_path = Path(folder) / "segment.json"
            if not meta_path.exists():
                raise StageError(
                    f"{meta_path}: missing; score_segments needs a segment stage input"
                )
            meta = json.loads(meta_path.read_text())
            if item not in labels:
                report["items"][item] = {"labelled": False}
                continue
            detected = [c / meta["fps"] for c in meta["cuts"]]
            truth = item_truth(meta, labels[item], params.label_fps, params.label_first_frame)
            m = match_cuts(detected, truth, params.tolerance_s)
            spans = item_spans(meta, labels[item], params.label_fps, params.label_first_frame)
            acc = detected_accuracy(detected, spans)
            labelled_s = sum(b - a for a, b in spans)
            acc_time = [acc_time[0] + acc * labelled_s, acc_time[1] + labelled_s]
            pooled = [pooled[0] + m.correct, pooled[1] + m.detected, pooled[2] + m.manual]
            rows.append((item, m.correct, m.detected, m.manual, m.precision, m.recall, acc))
            report["items"][item] = {
                "labelled": True, "A": m.correct, "Q": m.detected, "M": m.manual,
                "precision": m.precision, "recall": m.recall, "frame_accuracy": acc,
                "detected_s": detected, "true_s": truth,
            }  # fmt: skip
            paired_d = {d: t for d, t in m.pairs}
            paired_t = {t: d for d, t in m.pairs}
            for d in detected:
                t = paired_d.get(d)
                match_rows.append((item, d, t, None if t is None else d - t))
            for t in truth:
                if t not in paired_t:
                    match_rows.append((item, None, t, None))
        a, q, mm = pooled
        prec = a / q if q else float(mm == 0)
        rec = a / mm if mm else 1.0
        acc = acc_time[0] / acc_time[1] if acc_time[1] else 0.0
        report["pooled"] = {
            "A": a, "Q": q, "M": mm, "precision": prec, "recall": rec, "frame_accuracy": acc,
        }  # fmt: skip
        lines = ["item,A,Q,M,precision,recall,frame_accuracy"]
        lines += [f"{r[0]},{r[1]},{r[2]},{r[3]},{r[4]:.4f},{r[5]:.4f},{r[6]:.4f}" for r in rows]
        lines.append(f"pooled,{a},{q},{mm},{prec:.4f},{rec:.4f},{acc:.4f}")
        (out_dir / "scores.csv").write_text("\n".join(lines) + "\n")

        def fmt(v: float | None) -> str:
            return "" if v is None else f"{v:.4f}"

        ml = ["item,detected_s,true_s,error_s"]
        ml += [f"{i},{fmt(d)},{fmt(t)},{fmt(e)}" for i, d, t, e in match_rows]
        (out_dir / "matches.csv").write_text("\n".join(ml) + "\n")
        (out_dir / "scores.json").write_text(json.dumps(report, indent=1))
