"""CSV files of the features stage (``features.npz`` is :mod:`stages.feature_matrix`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from stages.features.compute import Features
    from stages.features.gait import GaitCycle


def write_features_csv(path: Path, f: Features) -> None:
    """frame, time_s, support, then the 69 named columns (one row per frame)."""
    n = len(f.vector)
    table = np.column_stack([np.arange(n), np.arange(n) / f.fps, f.support, f.vector])
    header = ",".join(["frame", "time_s", "support", *f.columns])
    fmt = ["%d", "%.5f", "%d"] + ["%.6g"] * f.vector.shape[1]
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt=fmt)


def write_cycles_csv(path: Path, cycles: list[GaitCycle]) -> None:
    """The seed's Table 5: one row per detected gait cycle (frames 0-based, inclusive)."""
    lines = ["cycle,foot,start_frame,end_frame,duration_s,stride_length_m,step_height_m,duty_cycle"]
    for k, c in enumerate(cycles, 1):
        lines.append(
            f"{k},{c.foot},{c.start_frame},{c.end_frame},{c.duration_s:.3f},"
            f"{c.stride_length_m:.3f},{c.step_height_m:.3f},{c.duty_cycle:.3f}"
        )
    path.write_text("\n".join(lines) + "\n")
