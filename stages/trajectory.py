"""The robot trajectory artifact: what retargeting, keyframe design and JointState ingest
write, and what validation and the exports read.

``trajectory.npz`` keys:

* ``fps`` (scalar), ``robot`` (robot config name, so later stages find the model; empty
  when unknown), ``base_body`` (the body the base pose refers to, e.g. Qinglong's chest
  ``base_link``), ``joint_names`` (n strings, the robot config's joint order);
* ``qpos`` (T x (7 + n)): base position x y z (m), base orientation quaternion **w x y z**,
  then the n joint angles (rad) in ``joint_names`` order (MuJoCo free-joint layout);
* ``base_known`` (bool): False when the source had no base pose (the base is then the origin
  with identity orientation, e.g. a JointState recording);
* ``provenance`` (JSON string);
* optional ``contacts`` (T x F bool) and ``foot_names`` (F strings): the stance schedule
  of the motion, when its producer knows one (a foot name is a robot.yaml ``feet`` key, or
  ``<foot>_heel`` / ``<foot>_toe`` for the sole points behind / in front of that foot's sole
  centre). The ``dynamics`` stage and the ``wbc`` controller use it instead of detecting
  contacts from the soles' heights and speeds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

TRAJECTORY_FILE = "trajectory.npz"


@dataclass(frozen=True)
class RobotTrajectory:
    """A robot configuration trajectory on a uniform time grid."""

    fps: float
    joint_names: tuple[str, ...]
    qpos: np.ndarray  # (T, 7 + n): base xyz m, base quat wxyz, joints rad
    robot: str = ""
    base_body: str = ""
    base_known: bool = True
    provenance: dict[str, Any] = field(default_factory=dict)
    contacts: np.ndarray | None = None  # (T, F) bool stance schedule, or None
    foot_names: tuple[str, ...] = ()  # (F,) names of the contacts' columns

    def __post_init__(self) -> None:
        object.__setattr__(self, "qpos", np.ascontiguousarray(self.qpos, dtype=np.float64))
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))
        n = len(self.joint_names)
        if self.qpos.ndim != 2 or self.qpos.shape[1] != 7 + n:
            raise ValueError(
                f"qpos has shape {self.qpos.shape}, expected (T, {7 + n}) for {n} joints"
            )
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        object.__setattr__(self, "foot_names", tuple(str(n) for n in self.foot_names))
        if self.contacts is not None:
            c = np.asarray(self.contacts, dtype=bool)
            if c.shape != (self.qpos.shape[0], len(self.foot_names)):
                raise ValueError(
                    f"contacts has shape {c.shape}, expected ({self.qpos.shape[0]},"
                    f" {len(self.foot_names)}) for foot_names {list(self.foot_names)}"
                )
            object.__setattr__(self, "contacts", c)

    @property
    def n_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def base_pos_m(self) -> np.ndarray:
        """(T, 3) base position, m."""
        return self.qpos[:, :3]

    @property
    def base_quat_wxyz(self) -> np.ndarray:
        """(T, 4) base orientation, w x y z."""
        return self.qpos[:, 3:7]

    @property
    def joints_rad(self) -> np.ndarray:
        """(T, n) joint angles in ``joint_names`` order, rad."""
        return self.qpos[:, 7:]


def save_trajectory(traj: RobotTrajectory, out_dir: Path | str) -> Path:
    """Write ``out_dir/trajectory.npz`` (no pickles) and return its path."""
    path = Path(out_dir) / TRAJECTORY_FILE
    schedule = (
        {"contacts": traj.contacts, "foot_names": np.array(traj.foot_names, dtype=np.str_)}
        if traj.contacts is not None
        else {}
    )
    with open(path, "wb") as f:
        np.savez(
            f,
            **schedule,
            fps=np.float64(traj.fps),
            robot=np.array(traj.robot),
            base_body=np.array(traj.base_body),
            joint_names=np.array(traj.joint_names, dtype=np.str_),
            qpos=traj.qpos,
            base_known=np.bool_(traj.base_known),
            provenance=np.array(json.dumps(traj.provenance, sort_keys=True, default=str)),
        )
    return path


def load_trajectory(path: Path | str) -> RobotTrajectory:
    """Read ``trajectory.npz`` or the directory holding it."""
    path = Path(path)
    if path.is_dir():
        path = path / TRAJECTORY_FILE
    with np.load(path, allow_pickle=False) as z:
        return RobotTrajectory(
            fps=float(z["fps"]),
            joint_names=tuple(str(n) for n in z["joint_names"]),
            qpos=z["qpos"],
            robot=str(z["robot"]) if "robot" in z else "",
            base_body=str(z["base_body"]) if "base_body" in z else "",
            base_known=bool(z["base_known"]) if "base_known" in z else True,
            provenance=json.loads(str(z["provenance"])) if "provenance" in z else {},
            contacts=z.get("contacts", None),
            foot_names=tuple(str(n) for n in z["foot_names"]) if "foot_names" in z else (),
        )


def conform_to_robot(
    traj: RobotTrajectory, robot, where: Path | str
) -> tuple[RobotTrajectory, list[str]]:
    """The trajectory with joints in ``robot``'s config order, missing joints at rest.

    Returns ``(trajectory, missing joint names)``; joint names the robot does not have are
    an error naming ``where`` (the trajectory file). The stance schedule is kept.
    """
    from runner.errors import StageError

    unknown = [n for n in traj.joint_names if n not in robot.joint_names]
    if unknown:
        raise StageError(
            f"{where}: joints {unknown} are not joints of robot {robot.name}; its joints:"
            f" {list(robot.joint_names)} (wrong robot? set params.robot)"
        )
    if tuple(traj.joint_names) == tuple(robot.joint_names):
        return traj, []
    col = {n: i for i, n in enumerate(traj.joint_names)}
    joints = np.tile(robot.rest_pose, (traj.n_frames, 1))
    for j, name in enumerate(robot.joint_names):
        if name in col:
            joints[:, j] = traj.joints_rad[:, col[name]]
    qpos = np.concatenate([traj.qpos[:, :7], joints], axis=1)
    missing = [n for n in robot.joint_names if n not in col]
    return (
        RobotTrajectory(
            fps=traj.fps,
            joint_names=robot.joint_names,
            qpos=qpos,
            robot=robot.name,
            base_body=traj.base_body,
            base_known=traj.base_known,
            provenance=traj.provenance,
            contacts=traj.contacts,
            foot_names=traj.foot_names,
        ),
        missing,
    )
