"""The ``features`` stage: spatio-temporal features of one ingested motion (seed 3.2-3.4).

Input: an ingest stage (its output directory holds ``motion.npz``). Outputs:
    * ``features.npz``: ``vector`` (T, 69) + ``columns``; ``quaternions`` (T, 4 J') +
      ``quaternion_columns`` (Barbic baseline); ``com_m``, ``support``, ``contact_l``,
      ``contact_r``, ``fps``, ``info`` (JSON: mass table, skeleton family, source).
    * ``features.csv``: frame, time_s, support and the 69 named columns.
    * ``gait_cycles.csv``: the seed's Table 5 (cycle, foot, frame range, duration, ...).
    * ``features.png``: COM, its velocity and acceleration, r, theta, support.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

from pydantic import Field, model_validator

from runner.errors import StageError
from runner.stage import Inputs, Params, Stage
from stages.feature_matrix import FEATURES_FILE


class FeaturesParams(Params):
    """Params of the features stage."""

    mass_table: str = "de_leva_1996"  # or "seed_table2" (normalised from 139.99 %, warns)
    smooth_window_s: float = Field(0.15, gt=0)  # Savitzky-Golay window of COM derivatives
    contact_height_m: float = Field(0.05, gt=0)  # foot contact: above the clip's floor
    contact_speed_mps: float = Field(0.6, gt=0)  # foot contact: horizontal speed below
    gait_window_s: float = Field(1.0, gt=0)  # window of per-frame D, h_s, d_h
    # a gait cycle needs the other foot to land inside (phase, 1 - phase) of it: no cycles
    # from two-footed hops, where both feet land together; 0 = every touch-down pair
    alternation_phase: float = Field(0.2, ge=0, lt=0.5)
    skeleton: dict[str, str] = {}  # role -> joint overrides (stages/motion/skeleton.py)
    plot: bool = True

    @model_validator(mode="before")
    @classmethod
    def _deprecated_joint_map(cls, data: Any) -> Any:
        """``joint_map`` is the old name of ``skeleton`` (kept as an alias, with a warning)."""
        if isinstance(data, dict) and "joint_map" in data:
            data = dict(data)
            old = data.pop("joint_map")
            if "skeleton" in data:
                raise ValueError("give either skeleton or its old name joint_map, not both")
            warnings.warn(
                "features: param joint_map is deprecated, write skeleton",
                FutureWarning,
                stacklevel=2,
            )
            data["skeleton"] = old
        return data


class FeaturesStage(Stage):
    """COM, pendulum, support, gait and the 69-dim frame vector of each motion."""

    name = "features"
    version = "2"
    Params = FeaturesParams
    outputs = (FEATURES_FILE, "features.csv", "gait_cycles.csv", "features.png")
    libraries = ("numpy", "scipy", "matplotlib")

    def run(self, inputs: Inputs, params: FeaturesParams, out_dir: Path) -> None:
        import numpy as np

        from stages.features import gait
        from stages.features.compute import compute_features
        from stages.features.mass_tables import MASS_TABLES
        from stages.features.write import write_cycles_csv, write_features_csv
        from stages.motion import MOTION_FILE, load_motion
        from stages.motion.body import ShortClipError
        from stages.motion.skeleton import SkeletonError

        src = inputs.path
        npz = src / MOTION_FILE if src.is_dir() else src
        if not npz.exists():
            raise StageError(f"{npz}: no motion artifact; give features an ingest stage as input")
        if params.mass_table not in MASS_TABLES:
            raise StageError(
                f"features.params.mass_table: unknown {params.mass_table!r}; use one of"
                f" {', '.join(MASS_TABLES)}"
            )
        motion = load_motion(npz)
        with np.load(npz, allow_pickle=False) as z:
            positions = z["positions"] if "positions" in z.files else None
        gp = gait.GaitParams(
            contact_height_m=params.contact_height_m,
            contact_speed_mps=params.contact_speed_mps,
            window_s=params.gait_window_s,
            alternation_phase=params.alternation_phase,
        )
        # the warnings are recorded in info (the artifact says what was assumed) and
        # re-issued, so that the engine shows them as the task's notes
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                f = compute_features(
                    motion, params.mass_table, params.smooth_window_s, gp,
                    params.skeleton, positions,
                )  # fmt: skip
            except (SkeletonError, ShortClipError) as e:
                raise StageError(f"{npz}: {e}") from None
        notes = [str(w.message) for w in caught]
        for w in caught:
            warnings.warn(w.message, w.category, stacklevel=1)
        info = {
            "item": inputs.item,
            "source": motion.provenance.get("source", str(npz)),
            "frame_range": motion.provenance.get("frame_range"),
            "first_frame_number": motion.provenance.get("first_frame_number", 0),
            "mass_table": params.mass_table,
            "skeleton_family": f.skeleton.family,
            "absent_segments": f.absent_segments,
            "warnings": notes,
        }
        with open(out_dir / FEATURES_FILE, "wb") as fh:
            np.savez(
                fh,
                fps=np.float64(f.fps),
                vector=f.vector,
                columns=np.array(f.columns, dtype=np.str_),
                quaternions=f.quaternions,
                quaternion_columns=np.array(f.quaternion_columns, dtype=np.str_),
                com_m=f.com_m,
                support=f.support,
                contact_l=f.contacts["l"],
                contact_r=f.contacts["r"],
                info=np.array(json.dumps(info, sort_keys=True, default=str)),
            )
        write_features_csv(out_dir / "features.csv", f)
        write_cycles_csv(out_dir / "gait_cycles.csv", f.cycles)
        if params.plot:
            from stages.features.plot import plot_features

            plot_features(out_dir / "features.png", f, title=inputs.item)
