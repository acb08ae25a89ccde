"""Stage types ``export_mcap`` and ``export_rosbag``: a robot trajectory for ROS tools.

Input: any stage that writes ``trajectory.npz`` (retarget, keyframes, a JointState ingest).
``export_mcap`` writes ``robot.mcap`` (open it in Foxglove); ``export_rosbag`` writes a
rosbag2 folder ``rosbag/`` (``ros2 bag play``, or rosbags in Python).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from runner import Inputs, ParamProblem, Params, Stage, StageError


class ExportParams(Params):
    robot: str | None = None  # robot config name; default: the one the trajectory names


class RosbagParams(ExportParams):
    storage: Literal["sqlite3", "mcap"] = "sqlite3"


def _load(inputs: Inputs, params: ExportParams):
    from stages.robot import RobotConfigError, load_robot
    from stages.trajectory import TRAJECTORY_FILE, load_trajectory

    path = inputs.path / TRAJECTORY_FILE
    if not path.is_file():
        raise StageError(
            f"{inputs.path}: no {TRAJECTORY_FILE}; the input must be a robot trajectory stage (e.g. retarget)"
        )
    traj = load_trajectory(path)
    name = params.robot or traj.robot
    if not name:
        raise StageError(f"{path}: the trajectory names no robot; set params.robot")
    try:
        robot = load_robot(name, inputs.root)
    except RobotConfigError as exc:
        raise StageError(str(exc)) from None
    missing = sorted(set(traj.joint_names) - set(robot.joint_names))
    if missing:
        raise StageError(
            f"{path}: joints {missing} are not joints of robot {name!r}; is params.robot right?"
        )
    if tuple(traj.joint_names) != tuple(robot.joint_names):
        raise StageError(
            f"{path}: joint order differs from robot {name!r}'s config order; re-run the producing stage"
        )
    return traj, robot


def _check(params: ExportParams, root: Path) -> list[ParamProblem]:
    from stages.robot.config import unknown_robots

    return unknown_robots(params, root, "robot")


class ExportMcapStage(Stage):
    """Robot trajectory -> MCAP with /joint_states, /tf and /robot_description (Foxglove)."""

    name = "export_mcap"
    Params = ExportParams
    outputs = ("robot.mcap",)
    libraries = ("numpy", "mcap", "rosbags", "pin")

    @classmethod
    def check(cls, params: ExportParams, root: Path) -> list[ParamProblem]:
        return _check(params, root)

    def run(self, inputs: Inputs, params: ExportParams, out_dir: Path) -> None:
        from stages import rosio
        from stages.export.messages import robot_messages

        traj, robot = _load(inputs, params)
        meta = {
            "robot": {
                "name": robot.name,
                "joint_names": ",".join(traj.joint_names),
                "fps": str(traj.fps),
            }
        }
        rosio.write_mcap(robot_messages(traj, robot), out_dir / "robot.mcap", meta)


class MotionMcapParams(Params):
    mode: Literal["tf", "pose"] = (
        "tf"  # tf: /tf tree + /skeleton; pose: one PoseStamped topic per joint
    )


class ExportMotionMcapStage(Stage):
    """Human motion -> MCAP with /tf (every joint) and /skeleton, for Foxglove or ROS tools."""

    name = "export_motion_mcap"
    Params = MotionMcapParams
    outputs = ("motion.mcap",)
    libraries = ("numpy", "mcap", "rosbags")

    def run(self, inputs: Inputs, params: MotionMcapParams, out_dir: Path) -> None:
        from stages.motion import MOTION_FILE, load_motion
        from stages.rosio.motion import write_mcap

        if not (inputs.path / MOTION_FILE).is_file():
            raise StageError(
                f"{inputs.path}: no {MOTION_FILE}; the input must be a motion stage (e.g. ingest)"
            )
        write_mcap(load_motion(inputs.path), out_dir / "motion.mcap", params.mode)


class ExportRosbagStage(Stage):
    """Robot trajectory -> a ROS 2 bag folder with /joint_states, /tf and /robot_description."""

    name = "export_rosbag"
    Params = RosbagParams
    outputs = ("rosbag/",)
    libraries = ("numpy", "rosbags", "pin")

    @classmethod
    def check(cls, params: RosbagParams, root: Path) -> list[ParamProblem]:
        return _check(params, root)

    def run(self, inputs: Inputs, params: RosbagParams, out_dir: Path) -> None:
        from stages import rosio
        from stages.export.messages import robot_messages

        traj, robot = _load(inputs, params)
        rosio.write_rosbag2(robot_messages(traj, robot), out_dir / "rosbag", params.storage)
