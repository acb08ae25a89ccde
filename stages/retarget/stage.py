"""The ``retarget`` stage: human motion.npz -> robot trajectory by whole-trajectory NLP.

Outputs per item: ``trajectory.npz`` (the shared robot trajectory artifact),
``trajectory.csv`` (layout: param ``csv_layout``, ``csv_layouts.py``), ``trajectory_info.csv``
(seed Table 7), ``metrics.json`` (docs/metrics.md) and ``joints.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from runner.stage import Inputs, Params, Stage


class RetargetParams(Params):
    """Params of the retarget stage."""

    robot: str = "qinglong"  # robots/<name>, or a path to a robot.yaml
    fps: float = Field(30.0, gt=0)  # output frame rate
    window: int = Field(300, ge=10)  # NLP window, frames
    overlap: int = Field(30, ge=2)  # frames re-solved by the next window
    weights: dict[str, float] = {}  # overrides of solve.DEFAULT_WEIGHTS
    # backends of stages.retarget.solver, same NLP and warm start (docs/retargeting.md)
    solver: Literal["banded", "ipopt"] = "banded"
    # processes solving segments of a clip at once (seams re-solved after)
    workers: int = Field(1, ge=1)
    ipopt: dict[str, float | int | str] = {}  # extra IPOPT options, e.g. {"ipopt.max_iter": 100}
    skeleton: dict[str, str] | None = None  # role -> joint for skeletons no profile knows
    mapping: dict[str, Any] = {}  # {"alpha": {chain: x}, "beta_m": {keypoint: [x, y, z]}}
    # trajectory.csv layout; auto: openloong for qinglong, unitree_lafan for unitree_g1, else plain
    csv_layout: Literal["auto", "openloong", "unitree_lafan", "plain"] = "auto"


def robot_ref(robot: str, root: Path | None) -> str | Path:
    """A robot param as given, or as a path against the pipeline folder when it is one."""
    if root is not None and ("/" in robot or robot.endswith((".yaml", ".yml"))):
        return root / robot
    return robot


def load_inputs(inputs: Inputs, robot_param: str) -> tuple[Any, Any]:
    """The motion of the item and the robot, with stage errors for bad input."""
    from runner.errors import StageError
    from stages.motion import load_motion
    from stages.robot import load_robot

    path = inputs.path
    npz = path / "motion.npz" if path.is_dir() else path
    if not npz.is_file():
        raise StageError(
            f"{npz}: no motion.npz; the retarget input must be an ingest stage (human motion)"
        )
    return load_motion(npz), load_robot(robot_ref(robot_param, inputs.root))


class RetargetStage(Stage):
    """Retarget human motion onto a robot by windowed whole-trajectory optimisation."""

    name = "retarget"
    version = "5"
    Params = RetargetParams
    outputs = ("trajectory.npz", "trajectory.csv", "trajectory_info.csv", "metrics.json",
               "joints.png")  # fmt: skip
    libraries = ("numpy", "casadi", "pin", "mujoco")

    @classmethod
    def depends_on(cls, params: RetargetParams, root: Path) -> list[Path]:
        from stages.robot.config import find_robot_yaml

        return [find_robot_yaml(robot_ref(params.robot, root)).parent]

    @classmethod
    def own_cache_dir(cls) -> Path | None:
        from stages.retarget.compiled import cache_dir

        return cache_dir()

    @classmethod
    def own_cache_files(cls, params: RetargetParams, root: Path) -> set[str]:
        """The robot's compiled per-frame library and its sidecar (``compiled.py``)."""
        from stages.retarget.compiled import library_path
        from stages.robot import load_robot

        lib = library_path(load_robot(robot_ref(params.robot, root)))
        return {lib.name, lib.with_suffix(".json").name}

    def run(self, inputs: Inputs, params: RetargetParams, out_dir: Path) -> None:
        from runner.errors import StageError
        from stages.retarget.mapping import MappingParamError
        from stages.retarget.metrics import trajectory_metrics
        from stages.retarget.profiles import SkeletonProfileError
        from stages.retarget.solve import DEFAULT_WEIGHTS, retarget_nlp
        from stages.retarget.write import check_layout, write_item

        unknown = sorted(set(params.weights) - set(DEFAULT_WEIGHTS))
        if unknown:
            raise StageError(f"params.weights: unknown {unknown}; known: {sorted(DEFAULT_WEIGHTS)}")
        motion, robot = load_inputs(inputs, params.robot)
        layout = check_layout(params.csv_layout, params.fps, robot.name)
        try:
            res = retarget_nlp(
                motion, robot, params.fps, dict(params.weights), params.window, params.overlap,
                dict(params.ipopt), params.skeleton, dict(params.mapping), solver=params.solver,
                workers=params.workers,
            )  # fmt: skip
        except (SkeletonProfileError, MappingParamError) as exc:
            raise StageError(f"{inputs.path}: {exc}") from None
        n = res.qpos.shape[0]
        metrics = trajectory_metrics(
            robot, res.qpos, params.fps, res.targets.positions_m, res.contact, res.targets.human_m
        )
        metrics.update(
            method="nlp",
            solver=params.solver,
            robot=robot.name,
            solve_seconds=res.seconds["total"],
            seconds=res.seconds,
            fps_solved=n / max(res.seconds["total"], 1e-9),
            ipopt_status=sorted({w.status for w in res.windows}),
            ipopt_iterations=sum(w.iterations for w in res.windows),
            windows=len(res.windows),
            contact_frames_pct=[float(100 * c) for c in res.contact.mean(axis=0)],
            profile=res.targets.mapping.profile,
        )
        mp = res.targets.mapping
        provenance = {
            "stage": "retarget",
            "source": motion.provenance,
            "profile": mp.profile,
            "alpha": mp.alpha,
            "chain_alpha": mp.chain_alpha,
            "human_floor_m": mp.human_floor_m,
        }
        write_item(out_dir, robot, res.qpos, params.fps, metrics, provenance, layout)
