"""The ``ingest`` stage: one input file (or ROS 2 bag folder) -> ``motion.npz``.

The reader is picked by suffix, like rosbags picks a storage plugin: ``.bvh``, ``.amc``
(skeleton from ``asf``), ``.mcap``, ``.bag``, or a folder holding a rosbag2
``metadata.yaml``. Human motion is written as ``motion.npz`` (see ``stages.motion``); a
``sensor_msgs/JointState`` recording is a robot trajectory and is written as
``trajectory.npz`` instead. Resampling (``fps``) and trimming apply to both.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from runner.stage import Inputs, ParamProblem, Params, Stage


class IngestParams(Params):
    """Params of the ingest stage (lengths in the file's units unless named ``_m``)."""

    units: Literal["auto", "m", "cm", "mm", "inch", "cmu"] = "auto"
    up: str = "y"  # the file's up axis (BVH, ASF/AMC); ROS is z up, x forward already
    forward: str = "z"  # the rest pose's facing axis in the file
    drop_tpose: bool = False  # drop BVH frame 0 (cgspeed CMU conversions, OpenLoong sample)
    end_sites: bool = True  # keep BVH End Sites as joints "<parent>_End"
    position_channels: Literal["auto", "replace", "add"] = "auto"
    asf: str | None = None  # skeleton for .amc; default <subject>.asf beside the .amc
    amc_fps: float = Field(120.0, gt=0)  # AMC has no rate field; CMU captured at 120 fps
    mapping: str | dict[str, Any] | None = None  # ROS: YAML file or inline mapping
    robot: str = ""  # JointState: robot config name recorded in trajectory.npz
    fps: float | None = Field(None, gt=0)  # resample to this rate (slerp); ROS default 30
    start_frame: int | None = Field(None, ge=0)
    end_frame: int | None = Field(None, ge=1)  # exclusive
    start_s: float | None = Field(None, ge=0)
    end_s: float | None = Field(None, ge=0)


class IngestStage(Stage):
    """Read BVH, ASF/AMC, MCAP or ROS 1/2 bags into the motion artifact."""

    name = "ingest"
    version = "1"
    Params = IngestParams
    outputs = ("motion.npz", "trajectory.npz")
    file_params = ("asf", "mapping")  # the ASF skeleton and the mapping YAML, when files
    libraries = ("numpy", "mcap", "rosbags", "pyyaml")

    @classmethod
    def check(cls, params: IngestParams, root: Path) -> list[ParamProblem]:
        """The ASF and mapping files exist; the JointState robot is a robot."""
        from stages.robot.config import unknown_robots

        return super().check(params, root) + unknown_robots(params, root, "robot")

    @classmethod
    def item_depends_on(cls, params: IngestParams, inputs: Inputs) -> list[Path]:
        """The default ``<subject>.asf`` beside an ``.amc`` item (when no ``asf`` is given)."""
        from stages.ingest.read import default_asf

        path = inputs.paths.get(inputs.item)
        if params.asf or path is None or path.suffix.lower() != ".amc":
            return []
        return [default_asf(path)]

    def run(self, inputs: Inputs, params: IngestParams, out_dir: Path) -> None:
        """Read ``inputs.path`` with the reader its suffix names, post-process, write."""
        from stages.ingest.read import read_any, write_result

        result = read_any(inputs.path, params, inputs.resolve)
        write_result(result, params, out_dir)
