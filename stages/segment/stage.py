"""The ``segment`` stage: cut one clip into behaviours (seed 3.4).

Input: a features stage (``features.npz``). Outputs:
    * ``segments.csv``: ``start_frame,end_frame,label``; 0-based inclusive frame indices of
      the ingested motion at its fps, covering the clip without gaps; label = ``seg<i>``.
    * ``trace.csv``: the H sequence (pass, k, time_s, H, model_start, ppca_dims); pass is
      ``forward`` or ``backward`` (the reversed pass, its k and model_start mapped to
      forward frame indices).
    * ``segment.json``: params in clip frames, cuts, the cuts of each pass (``passes``),
      fps, n_frames, source frame_range.
    * ``segment.png``: H of both passes with the cuts and, when ``labels`` is given, the
      true transitions.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

from runner.errors import StageError
from runner.stage import Inputs, Stage
from stages.segment.params import SegmentParams


class SegmentStage(Stage):
    """Online PPCA segmentation of each clip's features."""

    name = "segment"
    version = "2"
    Params = SegmentParams
    outputs = ("segments.csv", "trace.csv", "segment.json", "segment.png")
    file_params = ("labels",)
    libraries = ("numpy", "matplotlib")

    def run(self, inputs: Inputs, params: SegmentParams, out_dir: Path) -> None:
        from stages.feature_matrix import FEATURES_FILE, load_feature_matrix
        from stages.segment.run import segment_matrix, segments_table

        src = inputs.path
        npz = src / FEATURES_FILE if src.is_dir() else src
        if not npz.exists():
            raise StageError(f"{npz}: no features.npz; give segment a features stage as input")
        fm = load_feature_matrix(npz, params.features)
        seg = segment_matrix(fm, params)
        if seg.n_frames < seg.frames["k"] + seg.frames["T"]:
            warnings.warn(
                f"{inputs.item}: {seg.n_frames} frames < k + T = "
                f"{seg.frames['k'] + seg.frames['T']}: too short to cut, one segment",
                stacklevel=2,
            )
        rows = segments_table(seg.cuts, seg.n_frames)
        lines = ["start_frame,end_frame,label"]
        lines += [f"{a},{b},seg{i}" for i, (a, b) in enumerate(rows)]
        (out_dir / "segments.csv").write_text("\n".join(lines) + "\n")
        lines = ["pass,k,time_s,H,model_start,ppca_dims"]
        for name, tr in (("forward", seg.trace), ("backward", seg.backward)):
            if tr is None:
                continue
            lines += [
                f"{name},{k},{k / seg.fps:.4f},{h:.6g},{s},{d}"
                for k, h, s, d in zip(tr.k.tolist(), tr.h.tolist(), tr.start.tolist(),
                                      tr.dims.tolist())
            ]  # fmt: skip
        (out_dir / "trace.csv").write_text("\n".join(lines) + "\n")
        meta = {
            "item": inputs.item,
            "fps": seg.fps,
            "n_frames": seg.n_frames,
            "cuts": seg.cuts,
            "passes": seg.passes or {"forward": seg.cuts},
            "frames": seg.frames,
            "used_columns": seg.used_columns,
            "params": params.model_dump(),
            "frame_range": fm.info.get("frame_range"),
            "first_frame_number": fm.info.get("first_frame_number", 0),
            "source": fm.info.get("source"),
        }
        (out_dir / "segment.json").write_text(json.dumps(meta, indent=1))
        if params.plot:
            from stages.segment.plot import plot_trace

            truth = None
            if params.labels:
                truth = _truth_frames(inputs, params, meta)
            plot_trace(
                out_dir / "segment.png", seg, truth, title=f"{inputs.item} ({params.features})"
            )


def _truth_frames(inputs: Inputs, params: SegmentParams, meta: dict) -> list[float] | None:
    """True cut times (s) of this item from the labels file, or None when it has none."""
    from stages.labels import read_labels, source_frame_of_first, true_cuts_s

    path = inputs.resolve(params.labels)
    labels = read_labels(path)
    if inputs.item not in labels:
        return None
    first = params.label_first_frame
    if first is None:
        first = source_frame_of_first(meta)
    return true_cuts_s(labels[inputs.item], params.seed_fps, first)
