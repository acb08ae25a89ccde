"""Per-frame baseline retargeters as stages of the retarget family (same outputs, same metrics).

``retarget_mink``: mink differential IK, one QP per frame (stages.retarget.mink_ik).
``retarget_ccd``: the seed's cyclic coordinate descent IK (seed 5.2, stages.retarget.ccd).
Both use the NLP's mapping, targets and contacts (``map_item``) and score with the same
``trajectory_metrics``, so ``metrics.json`` compares like with like.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal, NamedTuple

from pydantic import Field

from runner.stage import Inputs, ParamProblem, Params, Stage
from stages.retarget.stage import load_inputs

OUTPUTS = ("trajectory.npz", "trajectory.csv", "trajectory_info.csv", "metrics.json", "joints.png")
CsvLayout = Literal["auto", "openloong", "unitree_lafan", "plain"]


class Mapped(NamedTuple):
    """One item mapped onto the robot: what every per-frame baseline starts from."""

    motion: Any
    robot: Any
    targets: Any  # mapping.Targets
    contact: Any  # (T, 2) bool
    layout: str  # resolved csv layout
    seconds: float  # mapping + contacts


def map_item(inputs: Inputs, params: Any) -> Mapped:
    """Load the item and the robot, check the CSV layout, map and detect contacts."""
    import time

    from runner.errors import StageError
    from stages.motion.skeleton import SkeletonError
    from stages.retarget.contacts import foot_contacts
    from stages.retarget.mapping import MappingParamError, map_motion
    from stages.retarget.write import check_layout

    motion, robot = load_inputs(inputs, params.robot)
    layout = check_layout(params.csv_layout, params.fps, robot.name)
    tic = time.perf_counter()
    try:
        targets = map_motion(motion, robot, params.fps, params.skeleton, dict(params.mapping))
    except (SkeletonError, MappingParamError) as exc:
        raise StageError(f"{inputs.path}: {exc}") from None
    contact = foot_contacts(targets.human_feet_m, params.fps)
    return Mapped(motion, robot, targets, contact, layout, time.perf_counter() - tic)


def start_joints(robot: Any) -> Any:
    """(n,) rest pose kept 10 % of each range off the limits (the NLP's start too)."""
    import numpy as np

    lim = robot.limits
    margin = 0.1 * (lim.upper_rad - lim.lower_rad)
    return np.clip(robot.rest_pose, lim.lower_rad + margin, lim.upper_rad - margin)


def finish_item(
    out_dir: Path, m: Mapped, qpos: Any, fps: float, seconds: float, method: str, stage: str,
    mu: float, extra: dict[str, Any] | None = None,
) -> None:  # fmt: skip
    """Score ``qpos`` with the shared metrics and write the item's outputs."""
    from stages.retarget.contacts import stance_schedule
    from stages.retarget.metrics import dynamics_summary, trajectory_metrics
    from stages.retarget.write import write_item

    metrics = trajectory_metrics(
        m.robot, qpos, fps, m.targets.positions_m, m.contact, m.targets.human_m
    )
    schedule = stance_schedule(m.robot, m.targets.human_feet_m, fps)
    metrics.update(dynamics_summary(m.robot, qpos, fps, schedule, mu))
    metrics.update(method=method, robot=m.robot.name, solve_seconds=seconds,
                   fps_solved=qpos.shape[0] / max(seconds, 1e-9),
                   profile=m.targets.mapping.profile, **(extra or {}))  # fmt: skip
    provenance = {"stage": stage, "source": m.motion.provenance,
                  "profile": m.targets.mapping.profile}  # fmt: skip
    write_item(out_dir, m.robot, qpos, fps, metrics, provenance, m.layout, schedule)


def _check(params: Any, root: Path) -> list[ParamProblem]:
    from stages.robot.config import unknown_robots

    return unknown_robots(params, root, "robot")


def _depends(params: Any, root: Path) -> list[Path]:
    from stages.robot.config import find_robot_yaml

    return [find_robot_yaml(params.robot, root).parent]


class MinkParams(Params):
    """Params of the mink baseline."""

    robot: str = "qinglong"
    fps: float = Field(30.0, gt=0)
    iterations: int = Field(1, ge=1)  # QP steps per frame
    orientation_cost: float = Field(0.1, ge=0)
    skeleton: dict[str, str] | None = None
    mapping: dict[str, Any] = {}
    csv_layout: CsvLayout = "auto"  # see RetargetParams
    mu: float = Field(0.8, gt=0)  # floor friction of the dynamics metrics (see RetargetParams)


class RetargetMinkStage(Stage):
    """Per-frame differential IK with mink (GMR / loong_retarget formulation)."""

    name = "retarget_mink"
    version = "3"
    Params = MinkParams
    outputs = OUTPUTS
    libraries = ("numpy", "mink", "mujoco", "casadi", "pin")

    @classmethod
    def check(cls, params: MinkParams, root: Path) -> list[ParamProblem]:
        return _check(params, root)

    @classmethod
    def depends_on(cls, params: MinkParams, root: Path) -> list[Path]:
        return _depends(params, root)

    def run(self, inputs: Inputs, params: MinkParams, out_dir: Path) -> None:
        import numpy as np

        from stages.retarget.mink_ik import retarget_mink
        from stages.retarget.solve import base_reference

        m = map_item(inputs, params)
        q_ref, base_pos = base_reference(m.robot, m.targets)
        q0 = np.concatenate([base_pos[0], q_ref[0], start_joints(m.robot)])
        res = retarget_mink(
            m.robot, m.targets, q0, params.iterations, orientation_cost=params.orientation_cost
        )
        # mapping + IK loop (the MuJoCo model build is excluded)
        finish_item(out_dir, m, res.qpos, params.fps, m.seconds + res.seconds, "mink",
                    "retarget_mink", params.mu)  # fmt: skip


class CcdParams(Params):
    """Params of the CCD baseline (seed 5.2)."""

    robot: str = "qinglong"
    fps: float = Field(30.0, gt=0)
    alpha: float = Field(1.0, gt=0, le=2)  # step constant of the update
    epsilon_m: float = Field(0.005, gt=0)  # stop when a chain's error norm is below this
    max_sweeps: int = Field(50, ge=1)  # passes over a chain's joints per frame, at most
    orientation_weight: float = Field(
        0.1, ge=0
    )  # m per rad on oriented keypoints; 0 = seed's position-only
    skeleton: dict[str, str] | None = None
    mapping: dict[str, Any] = {}
    csv_layout: CsvLayout = "auto"  # see RetargetParams
    mu: float = Field(0.8, gt=0)  # floor friction of the dynamics metrics (see RetargetParams)


class RetargetCcdStage(Stage):
    """Per-frame cyclic coordinate descent IK per limb chain (the seed's Blender baseline)."""

    name = "retarget_ccd"
    version = "2"
    Params = CcdParams
    outputs = OUTPUTS
    libraries = ("numpy", "pin", "mujoco", "casadi")

    @classmethod
    def check(cls, params: CcdParams, root: Path) -> list[ParamProblem]:
        return _check(params, root)

    @classmethod
    def depends_on(cls, params: CcdParams, root: Path) -> list[Path]:
        return _depends(params, root)

    def run(self, inputs: Inputs, params: CcdParams, out_dir: Path) -> None:
        import numpy as np

        from stages.retarget.ccd import retarget_ccd
        from stages.retarget.solve import base_reference

        m = map_item(inputs, params)
        q_ref, base_pos = base_reference(m.robot, m.targets)
        res = retarget_ccd(m.robot, m.targets, np.hstack([base_pos, q_ref]), start_joints(m.robot),
                           alpha=params.alpha, epsilon_m=params.epsilon_m,
                           max_sweeps=params.max_sweeps,
                           orientation_weight=params.orientation_weight)  # fmt: skip
        extra = {
            "ccd_chains": [c.name for c in res.chains],
            "ccd_sweeps_mean": {k: float(v.mean()) for k, v in res.sweeps.items()},
            "ccd_error_start_m": {k: float(v[0]) for k, v in res.error_m.items()},
            "ccd_error_end_m": {k: float(v[-1]) for k, v in res.error_m.items()},
        }
        finish_item(out_dir, m, res.qpos, params.fps, m.seconds + res.seconds, "ccd",
                    "retarget_ccd", params.mu, extra)  # fmt: skip
