"""The ``retarget`` stage: human motion.npz -> robot trajectory by whole-trajectory NLP.

Outputs per item: ``trajectory.npz`` (the shared robot trajectory artifact),
``trajectory.csv`` (layout: param ``csv_layout``, ``csv_layouts.py``), ``trajectory_info.csv``
(seed Table 7), ``metrics.json`` (docs/metrics.md) and ``joints.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from runner.stage import Inputs, ParamProblem, Params, Stage


class RetargetParams(Params):
    """Params of the retarget stage."""

    robot: str = "qinglong"  # robots/<name>, or a path to a robot.yaml
    fps: float = Field(30.0, gt=0)  # output frame rate
    window: int = Field(200, ge=10)  # NLP window, frames (measured: docs/retargeting.md)
    overlap: int = Field(30, ge=2)  # frames re-solved by the next window
    weights: dict[str, float] = {}  # overrides of solve.DEFAULT_WEIGHTS
    # backends of stages.retarget.solver, same NLP and warm start (docs/retargeting.md)
    solver: Literal["banded", "fatrop", "ipopt"] = "banded"
    # keep (and mark red) a result whose windows did not converge instead of failing the task
    allow_unconverged: bool = False
    # processes solving segments of a clip at once (seams re-solved after)
    workers: int = Field(1, ge=1)
    ipopt: dict[str, float | int | str] = {}  # extra IPOPT options, e.g. {"ipopt.max_iter": 100}
    fatrop: dict[str, float | int | str] = {}  # extra fatrop options, e.g. {"max_iter": 100}
    skeleton: dict[str, str] | None = None  # role -> joint overrides (stages/motion/skeleton.py)
    mapping: dict[str, Any] = {}  # {"alpha": {chain: x}, "beta_m": {keypoint: [x, y, z]}}
    # trajectory.csv layout; auto: openloong for qinglong, unitree_lafan for unitree_g1, else plain
    csv_layout: Literal["auto", "openloong", "unitree_lafan", "plain"] = "auto"
    # floor friction coefficient of the dynamics metrics (the ``dynamics`` stage's ``mu``)
    mu: float = Field(0.8, gt=0)
    # dynamics in the NLP: none (kinematic), zmp (ZMP in the shrunk support polygon,
    # ballistic COM in flight) or centroidal (contact forces at the sole points in friction
    # cones); solver.DYNAMICS_BACKENDS says which solver runs which (docs/retargeting.md)
    dynamics: Literal["none", "zmp", "centroidal"] = "none"
    zmp_margin_m: float = Field(0.02, ge=0)  # the support polygon shrunk by this, m
    # every pair of the robot's own collision geoms kept self_collision_margin_m apart
    # (solver/selfcollision.py; solver: banded only)
    self_collision: bool = False
    self_collision_margin_m: float = Field(0.01, ge=0)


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
    return load_motion(npz), load_robot(robot_param, inputs.root)


def solver_problems(params: RetargetParams) -> list[ParamProblem]:
    """The constraint families ``params`` asks for that ``params.solver`` does not have."""
    from stages.retarget.solver import unsupported
    from stages.retarget.solver.selfcollision import SELF_COLLISION_BACKENDS

    problems = []
    why = unsupported(params.dynamics, params.solver)
    if why:
        problems.append(ParamProblem("dynamics", f"{why}; set params.solver"))
    if params.self_collision and params.solver not in SELF_COLLISION_BACKENDS:
        problems.append(ParamProblem(
            "self_collision",
            f"true needs solver: {' or '.join(SELF_COLLISION_BACKENDS)} (solver"
            f" {params.solver} has no self_collision family); set params.solver or"
            " params.self_collision: false",
        ))  # fmt: skip
    return problems


class RetargetStage(Stage):
    """Retarget human motion onto a robot by windowed whole-trajectory optimisation."""

    name = "retarget"
    version = "6"
    Params = RetargetParams
    outputs = ("trajectory.npz", "trajectory.csv", "trajectory_info.csv", "metrics.json",
               "joints.png")  # fmt: skip
    libraries = ("numpy", "casadi", "pin", "mujoco")

    @classmethod
    def check(cls, params: RetargetParams, root: Path) -> list[ParamProblem]:
        from stages.robot.config import unknown_robots

        return unknown_robots(params, root, "robot") + solver_problems(params)

    @classmethod
    def depends_on(cls, params: RetargetParams, root: Path) -> list[Path]:
        from stages.robot.config import find_robot_yaml

        return [find_robot_yaml(params.robot, root).parent]

    @classmethod
    def own_cache_dir(cls) -> Path | None:
        from stages.retarget.compiled import cache_dir

        return cache_dir()

    @classmethod
    def own_cache_files(cls, params: RetargetParams, root: Path) -> set[str]:
        """The robot's compiled per-frame library and its sidecar (``compiled.py``), and the
        body model's when the NLP has dynamics (``solver/body.py``)."""
        from stages.retarget.compiled import library_path
        from stages.retarget.solver.body import library_files
        from stages.robot import load_robot

        robot = load_robot(params.robot, root)
        lib = library_path(robot)
        files = {lib.name, lib.with_suffix(".json").name}
        if params.dynamics != "none":
            files |= library_files(robot, params.zmp_margin_m)
        return files

    def run(self, inputs: Inputs, params: RetargetParams, out_dir: Path) -> None:
        from runner.errors import StageError
        from stages.motion.skeleton import SkeletonError
        from stages.retarget.contacts import stance_schedule
        from stages.retarget.mapping import MappingParamError
        from stages.retarget.metrics import dynamics_summary, trajectory_metrics
        from stages.retarget.solve import DEFAULT_WEIGHTS, retarget_nlp
        from stages.retarget.write import check_layout, write_item

        for problem in solver_problems(params):  # when run without the pipeline's load check
            raise StageError(f"params.{problem.param}: {problem.message}")
        unknown = sorted(set(params.weights) - set(DEFAULT_WEIGHTS))
        if unknown:
            raise StageError(f"params.weights: unknown {unknown}; known: {sorted(DEFAULT_WEIGHTS)}")
        motion, robot = load_inputs(inputs, params.robot)
        layout = check_layout(params.csv_layout, params.fps, robot.name)
        try:
            res = retarget_nlp(
                motion, robot, params.fps, dict(params.weights), params.window, params.overlap,
                dict(getattr(params, params.solver, {})), params.skeleton, dict(params.mapping),
                solver=params.solver,
                workers=params.workers,
                dynamics=params.dynamics,
                zmp_margin_m=params.zmp_margin_m,
                self_collision=params.self_collision,
                self_collision_margin_m=params.self_collision_margin_m,
            )  # fmt: skip
        except (SkeletonError, MappingParamError) as exc:
            raise StageError(f"{inputs.path}: {exc}") from None
        n = res.qpos.shape[0]
        metrics = trajectory_metrics(
            robot, res.qpos, params.fps, res.targets.positions_m, res.contact, res.targets.human_m
        )
        metrics.update(
            method="nlp",
            solver=params.solver,
            dynamics=params.dynamics,
            self_collision_constrained=params.self_collision,
            self_collision_margin_m=params.self_collision_margin_m,
            robot=robot.name,
            solve_seconds=res.seconds["total"],
            seconds=res.seconds,
            fps_solved=n / max(res.seconds["total"], 1e-9),
            **convergence_metrics(res, robot),
            contact_frames_pct=[float(100 * c) for c in res.contact.mean(axis=0)],
            profile=res.targets.mapping.profile,
        )
        schedule = stance_schedule(robot, res.targets.human_feet_m, params.fps)
        metrics.update(dynamics_summary(robot, res.qpos, params.fps, schedule, params.mu))
        mp = res.targets.mapping
        provenance = {
            "stage": "retarget",
            "source": motion.provenance,
            "profile": mp.profile,
            "alpha": mp.alpha,
            "chain_alpha": mp.chain_alpha,
            "human_floor_m": mp.human_floor_m,
        }
        if not res.converged and not params.allow_unconverged:
            raise StageError(f"{inputs.path}: {unconverged_message(res)}")
        write_item(out_dir, robot, res.qpos, params.fps, metrics, provenance, layout, schedule)


def convergence_metrics(res: Any, robot: Any) -> dict[str, Any]:
    """The metrics of docs/metrics.md "Convergence" from a ``solve.Result``."""
    w = res.windows
    return {
        "converged": bool(res.converged),
        "windows": len(w),
        "window_frames": [[s.start, s.end] for s in w],
        "window_status": [s.status for s in w],
        "window_iterations": [s.iterations for s in w],
        "window_retries": [list(s.attempts) for s in w],
        "window_max_violation": [s.max_violation for s in w],
        "solver_status": sorted({s.detail for s in w}),
        "solver_iterations": sum(s.iterations for s in w),
        "max_violation": res.max_violation,
        "objective": res.objective,
        **res.repair.metrics(tuple(robot.joint_names)),
    }


def unconverged_message(res: Any) -> str:
    """One line: the first failing window's frames and status, the violated families."""
    from stages.retarget.solver.constraints import FAMILIES

    tol = {f.key: f.tolerance for f in FAMILIES}
    bad = [s for s in res.windows if s.status != "converged"]
    worst = {k: v for k, v in res.max_violation.items() if v > tol[k]}
    where = (
        f"window frames {bad[0].start}-{bad[0].end - 1} ended {bad[0].status} ({bad[0].detail})"
        f" after retries {', '.join(bad[0].attempts) or 'none'}"
        if bad
        else "every window converged but the clip"
    )
    families = ", ".join(f"{k} {v:.3g} > {tol[k]:g}" for k, v in worst.items()) or "none violated"
    more = f" ({len(bad) - 1} more windows)" if len(bad) > 1 else ""
    return (
        f"retargeting did not converge: {where}{more}; constraint families: {families};"
        " set params.allow_unconverged: true to keep the result (marked unconverged)"
    )
