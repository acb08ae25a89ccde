"""The ``keyframes`` stage: a keyframe YAML -> ``trajectory.npz`` + ``keyframes.png``.

No input; runs once (item id = ``name``, default the YAML file's stem). The YAML is a
file (``file``, resolved against the pipeline folder and hashed into the cache key) or
inline (``inline``). Frames run from the first to the last key; frame number f is at time
(f - first) / fps. Base: the robot's rest standing pose (identity orientation, height
from the feet by Pinocchio FK, see ``standing``), constant, ``base_known`` True.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import model_validator

from runner.errors import StageError
from runner.stage import Inputs, ParamProblem, Params, Stage


class KeyframesParams(Params):
    file: str | None = None  # keyframe YAML (see stages/keyframes/spec.py)
    inline: dict[str, Any] | None = None  # the same content inline in pipeline.yaml
    robot: str | None = None  # overrides the YAML's robot
    name: str | None = None  # item id; default the file stem, or "keyframes"
    plot: bool = True

    @model_validator(mode="after")
    def _one_source(self) -> KeyframesParams:
        if (self.file is None) == (self.inline is None):
            raise ValueError("give exactly one of 'file' (a keyframe YAML) or 'inline'")
        return self


def _robot_named(params: KeyframesParams, root: Path) -> str | None:
    """The robot of the keyframes: the param, else the one the key file or inline spec names."""
    if params.robot:
        return params.robot
    data = params.inline
    if params.file:
        path = root / params.file
        if not path.is_file():
            return None
        import yaml

        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError:
            return None  # run() reports the YAML error with its line
    robot = data.get("robot") if isinstance(data, dict) else None
    return robot if isinstance(robot, str) else None


class KeyframesStage(Stage):
    """Cubic Bezier keyframe interpolation of robot joint angles (seed 5.1)."""

    name = "keyframes"
    version = "1"
    Params = KeyframesParams
    outputs = ("trajectory.npz", "keyframes.png")
    file_params = ("file",)
    libraries = ("numpy", "pin", "pyyaml", "matplotlib")

    @classmethod
    def item_id(cls, params: KeyframesParams) -> str:
        if params.name:
            return params.name
        return Path(params.file).stem if params.file else "keyframes"

    @classmethod
    def check(cls, params: KeyframesParams, root: Path) -> list[ParamProblem]:
        """The key file exists and the robot (the param, else the file's) is a robot."""
        from stages.robot.config import RobotConfigError, find_robot_yaml

        problems = super().check(params, root)
        robot = _robot_named(params, root)
        if not problems and robot:
            try:
                find_robot_yaml(robot, root)
            except RobotConfigError as exc:
                named_in = "robot" if params.robot or not params.file else "file"
                problems.append(ParamProblem(named_in, str(exc)))
        return problems

    @classmethod
    def depends_on(cls, params: KeyframesParams, root: Path) -> list[Path]:
        """The keyframe YAML and the robot's folder (its limits and feet shape the result)."""
        deps = super().depends_on(params, root)
        robot = _robot_named(params, root)
        if robot:
            from stages.robot.config import find_robot_yaml

            deps.append(find_robot_yaml(robot, root).parent)
        return deps

    def run(self, inputs: Inputs, params: KeyframesParams, out_dir: Path) -> None:
        import numpy as np

        from stages.keyframes.bezier import evaluate
        from stages.keyframes.spec import check_against_robot, load_spec, read_spec
        from stages.keyframes.standing import standing_base_height_m
        from stages.robot import load_robot
        from stages.robot.config import RobotConfigError
        from stages.trajectory import RobotTrajectory, save_trajectory

        if params.file:
            spec = load_spec(inputs.resolve(params.file), params.robot)
        else:
            spec = read_spec(params.inline, "keyframes.params.inline", params.robot)
        try:
            robot = load_robot(spec.robot, inputs.root)
        except RobotConfigError as e:
            raise StageError(f"{spec.source}: robot {spec.robot!r}: {e}") from None
        lim = robot.limits
        check_against_robot(spec, robot.joint_names, lim.lower_rad, lim.upper_rad)
        frames = np.arange(spec.first_frame, spec.last_frame + 1, dtype=float)
        joints = np.tile(robot.rest_pose, (len(frames), 1))
        for joint, (kf, kv) in spec.keys.items():
            joints[:, robot.joint_names.index(joint)] = evaluate(kf, kv, frames)
        height = standing_base_height_m(robot)
        base = np.tile([0.0, 0.0, height, 1.0, 0.0, 0.0, 0.0], (len(frames), 1))
        traj = RobotTrajectory(
            fps=spec.fps,
            joint_names=robot.joint_names,
            qpos=np.hstack([base, joints]),
            robot=robot.config.name,
            base_body=robot.config.base_body,
            base_known=True,
            provenance={
                "source": spec.source,
                "kind": "keyframes",
                "first_frame": spec.first_frame,
                "interpolation": "cubic Bezier, auto-clamped monotone handles",
                "base": "rest standing pose",
                "base_height_m": height,
            },
        )
        save_trajectory(traj, out_dir)
        if params.plot:
            from stages.keyframes.plot import plot_curves

            plot_curves(out_dir / "keyframes.png", frames, joints, robot.joint_names, spec, lim)
