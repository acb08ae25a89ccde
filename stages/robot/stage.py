"""The ``workspace`` stage: reachable end points of each limb (seed 2.7).

No input: the stage runs once per pipeline, its item id is the robot name. It writes
``summary.json`` (limb -> points, extent, voxel volume, seconds), one ``<limb>.npz``
point cloud and one ``<limb>.png`` with three projections per limb.
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import Field

from runner.stage import Inputs, ParamProblem, Params, Stage


class WorkspaceParams(Params):
    """Params of ``workspace``."""

    robot: str = "qinglong"  # name under robots/, or a path to a robot.yaml
    step_deg: float = Field(default=15.0, gt=0.0, le=90.0)  # joint sampling step (seed: 15)
    voxel_size_m: float = Field(default=0.05, gt=0.0)  # voxel edge of the volume estimate
    max_saved_points: int = Field(default=200_000, ge=1000)  # random subset kept in the npz


class WorkspaceStage(Stage):
    """Sample each limb's moving joints at ``step_deg`` within limits; save clouds and plots."""

    name = "workspace"
    version = "1"
    Params = WorkspaceParams
    outputs = ("summary.json", "<limb>.npz", "<limb>.png")
    libraries = ("numpy", "pin", "matplotlib", "pyyaml")

    @classmethod
    def item_id(cls, params: WorkspaceParams) -> str:
        from stages.robot.config import load_config

        return load_config(params.robot).name if "/" in params.robot else params.robot

    @classmethod
    def check(cls, params: WorkspaceParams, root: Path) -> list[ParamProblem]:
        from stages.robot.config import unknown_robots

        return unknown_robots(params, root, "robot")

    @classmethod
    def depends_on(cls, params: WorkspaceParams, root: Path) -> list[Path]:
        from stages.robot.config import find_robot_yaml

        return [find_robot_yaml(params.robot, root).parent]

    def run(self, inputs: Inputs, params: WorkspaceParams, out_dir: Path) -> None:
        import numpy as np

        from stages.robot.config import LIMBS, RobotConfigError
        from stages.robot.model import load_robot
        from stages.robot.workspace import plot_limb, sample_limb

        robot = load_robot(params.robot, inputs.root)
        missing = [limb for limb in LIMBS if limb not in robot.config.workspace]
        if missing:
            raise RobotConfigError(
                f"{robot.config.root / 'robot.yaml'}: workspace: limbs {missing} are not"
                " configured; add e.g. 'left_arm: {base: left_shoulder, end: left_hand}'"
            )
        summary = {}
        for limb in LIMBS:
            ws = sample_limb(
                robot, limb, params.step_deg, params.voxel_size_m, params.max_saved_points
            )
            np.savez_compressed(
                out_dir / f"{limb}.npz",
                points_m=ws.sample_m,
                voxels=ws.voxels.astype(np.int32),
                voxel_size_m=ws.voxel_size_m,
                n_points=ws.n_points,
                joint_names=np.array(ws.joints),
                step_deg=params.step_deg,
                frame=np.array(f"{robot.config.workspace[limb].base} keypoint frame"),
            )
            plot_limb(ws, robot.name, out_dir / f"{limb}.png")
            summary[limb] = {
                "points": ws.n_points,
                "extent_m": [round(x, 6) for x in ws.extent_m],
                "volume_m3": round(ws.volume_m3, 6),
                "seconds": round(ws.seconds, 3),
                "joints": list(ws.joints),
                "step_deg": params.step_deg,
                "voxel_size_m": ws.voxel_size_m,
                "saved_points": len(ws.sample_m),
            }
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
