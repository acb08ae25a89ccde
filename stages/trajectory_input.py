"""The input of a stage that reads a robot trajectory: the trajectory of its one input item
and the robot it is for, with the errors a user can act on.

Shared by the stages that take ``trajectory.npz`` from any trajectory stage (retarget,
keyframes, a JointState ingest) and have a ``robot`` param ("" = the trajectory's own)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from runner.stage import Inputs, ParamProblem, Stage


class TrajectoryStage(Stage):
    """Base of the stages above: the ``robot`` param is checked when the pipeline loads and
    the robot folders it may name are hashed into the cache key."""

    @classmethod
    def check(cls, params: Any, root: Path) -> list[ParamProblem]:
        from stages.robot.config import unknown_robots

        return super().check(params, root) + unknown_robots(params, root, "robot")

    @classmethod
    def depends_on(cls, params: Any, root: Path) -> list[Path]:
        return super().depends_on(params, root) + robot_dependencies(params.robot, root)


def robot_dependencies(robot_param: str, root: Path) -> list[Path]:
    """What a stage's outputs depend on: the named robot's folder, or every robot folder
    when the robot is named inside the trajectory."""
    from stages.robot.config import find_robot_yaml, robots_dir

    if robot_param:
        return [find_robot_yaml(robot_param, root).parent]
    return [robots_dir()]


def trajectory_for_robot(
    inputs: Inputs, robot_param: str, stage: str
) -> tuple[Any, Any, list[str], Path]:
    """``(trajectory in the robot's joint order, robot, joints missing from the trajectory,
    the trajectory file)``."""
    from runner.errors import StageError
    from stages.robot import load_robot
    from stages.trajectory import TRAJECTORY_FILE, conform_to_robot, load_trajectory

    src = inputs.path
    path = src / TRAJECTORY_FILE if src.is_dir() else src
    if not path.is_file():
        raise StageError(
            f"{path}: no {TRAJECTORY_FILE}; give {stage} a stage that writes robot"
            " trajectories (retarget, keyframes, a JointState ingest) as its input"
        )
    traj = load_trajectory(path)
    robot_ref = robot_param or traj.robot
    if not robot_ref:
        raise StageError(f"{path}: the trajectory names no robot; set params.robot (e.g. qinglong)")
    robot = load_robot(robot_ref, inputs.root)
    traj, missing = conform_to_robot(traj, robot, path)
    return traj, robot, missing, path
