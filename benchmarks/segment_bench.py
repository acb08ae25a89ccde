"""Benchmark: features + segmentation of a 10-minute 120 fps recording on one core.

The recording is CMU 86_01 (ASF/AMC, 4579 frames) repeated, root translation continued,
to 72 000 frames (600 s). Times FK + features, then segmentation: the seed's single
forward pass (T 300, k T, absolute R) and the defaults (both directions, 2 s window, 1 s
first model, chi2 threshold), and the quaternion baseline with the same detector. Each segmentation is timed
``--repeat`` times and the median is reported (the machine is shared). Prints a table and
a JSON line; the target (features + recommended segmentation) is < 10 s.

    OMP_NUM_THREADS=1 python benchmarks/segment_bench.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = [ROOT / "datasets/cmu/asf_amc", Path("/work/shared/datasets/cmu/asf_amc")]


def long_motion(minutes: float):
    from stages.ingest.asf_amc import read_amc, read_asf

    folder = next(d for d in DATA if (d / "86_01.amc").exists())
    m = read_amc(folder / "86_01.amc", read_asf(folder / "86.asf"))
    n = int(minutes * 60 * m.fps)
    reps = -(-n // m.n_frames)
    drift = m.root_pos[-1] - m.root_pos[0]
    drift[2] = 0.0
    root = np.concatenate([m.root_pos + r * drift for r in range(reps)])[:n]
    rot = np.tile(m.rotations, (reps, 1, 1))[:n]
    return m.replace(root_pos=root, rotations=rot)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from stages.feature_matrix import FeatureMatrix
    from stages.features.compute import compute_features
    from stages.segment.params import SegmentParams
    from stages.segment.run import segment_matrix

    m = long_motion(args.minutes)
    rows = []
    t0 = time.perf_counter()
    f = compute_features(m)
    t_feat = time.perf_counter() - t0
    rows.append(("features (FK, COM, gait, 69-dim)", t_feat, ""))
    rec: dict = {}  # the defaults: chi2, 2 s window, 1 s first model, both directions
    seed = {"T": 300, "k": 300, "l": 10, "threshold": "absolute", "standardize": False}
    configs = {
        "segment seed, forward only (T 300, k T)": SegmentParams(
            plot=False, direction="forward", **seed
        ),
        "segment defaults, both (2 s window, 1 s model)": SegmentParams(plot=False, **rec),
        "segment recommended, forward only": SegmentParams(plot=False, direction="forward", **rec),
        "segment quaternion baseline, both": SegmentParams(
            plot=False, features="quaternion", **rec
        ),
    }
    for label, p in configs.items():
        data = f.vector if p.features == "spatiotemporal" else f.quaternions
        times = []
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            seg = segment_matrix(FeatureMatrix(f.fps, data, [], {}), p)
            times.append(time.perf_counter() - t0)
        rows.append((label, float(np.median(times)), f"{len(seg.cuts)} cuts"))
    total = t_feat + rows[2][1]
    print(f"{m.n_frames} frames at {m.fps:g} fps ({m.n_frames / m.fps:.0f} s), one thread")
    print(f"{'step':44s} {'time_s':>8s}  note")
    for label, t, note in rows:
        print(f"{label:44s} {t:8.2f}  {note}")
    print(f"{'features + recommended segmentation':44s} {total:8.2f}  target < 10 s")
    print(json.dumps({
        "frames": m.n_frames, "fps": m.fps,
        "steps": {label: round(t, 3) for label, t, _ in rows},
        "features_plus_segment_s": round(total, 3), "target_s": 10.0, "pass": total < 10.0,
    }))  # fmt: skip


if __name__ == "__main__":
    main()
