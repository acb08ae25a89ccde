"""What the dynamics benchmarks share: the shipped clips, the robots, ingesting one clip and
validating one trajectory in free mode (``benchmarks/dynamics_bench.py``,
``benchmarks/kinodynamic_bench.py``)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
ROBOTS: tuple[str, ...] = ("qinglong", "unitree_g1")
#: item id -> (dataset file, ingest params)
CLIPS: dict[str, tuple[str, dict[str, Any]]] = {
    "01_01": ("datasets/cmu/bvh/01_01.bvh", {"drop_tpose": True}),
    "131_01": ("datasets/cmu/bvh/131_01.bvh", {"drop_tpose": True}),
    "131_03": ("datasets/cmu/bvh/131_03.bvh", {"drop_tpose": True}),
    "goose-step184_Skeleton0": ("datasets/loong_retarget/goose-step/goose-step184_Skeleton0.bvh", {"drop_tpose": True}),
    "dataset-2_wave-left-hand_normal_001": ("datasets/bandai/dataset-2_wave-left-hand_normal_001.bvh", {}),
}  # fmt: skip


def ingest(clip: str, tmp: Path) -> Any:
    """The ingested motion of a shipped clip."""
    from runner.stage import Inputs
    from stages.ingest.stage import IngestStage
    from stages.motion import load_motion

    path, params = CLIPS[clip]
    out = Path(tempfile.mkdtemp(dir=tmp))
    IngestStage().run(Inputs(item=clip, paths={clip: REPO / path}, root=REPO),
                      IngestStage.Params(**params), out)  # fmt: skip
    return load_motion(out)


def validate_free(traj: Any, controller: str, tmp: Path) -> dict:
    """``validate`` (free base) of one trajectory with ``controller``; its metrics."""
    from runner.stage import Inputs
    from stages.trajectory import save_trajectory
    from stages.validate.stage import ValidateStage

    src, out = Path(tempfile.mkdtemp(dir=tmp)), Path(tempfile.mkdtemp(dir=tmp))
    save_trajectory(traj, src)
    params = ValidateStage.Params(mode="free", controller=controller, plots=False)
    ValidateStage().run(Inputs(item="t", paths={"t": src}), params, out)
    return json.loads((out / "metrics.json").read_text())
