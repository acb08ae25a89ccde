"""Benchmark: what ``dynamics: zmp`` costs and buys, beside ``dynamics: none``, same clips.

Per clip and robot, the retarget NLP twice on the same mapped human: ``dynamics: none``
(the default banded solver) and ``dynamics: zmp`` (the zmp constraint family,
``stages/retarget/solver/zmp.py``, IPOPT). Columns: keypoint error and jerk
(``trajectory_metrics``), the ``dynamics`` stage's residual metrics (``zmp_outside_pct``,
``zmp_outside_max_m``, ``residual_force_mean_bw``, p95) by its own code on the output with
its stance schedule, ``validate`` (free base) with ``controller: wbc``: passed and
``survived_s``, the solve's output frames per second (wall, one process) and whether it
converged. Also the NLP's point-mass ZMP against the exact multi-body ZMP (RNEA) of the
same output: their distance (mean, max over contact frames), the error of the family's
approximation (links' rotational inertia omitted).

    OMP_NUM_THREADS=1 python benchmarks/kinodynamic_bench.py [--robots qinglong] [--clips 01_01]
        [--start-s 0] [--seconds 4] [--json out.json]

``--seconds`` cuts each clip to that many seconds from ``--start-s`` (0: the whole clip).
Prints one table and writes the rows as JSON (default ``benchmarks/kinodynamic_bench.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
ROBOTS = ("qinglong", "unitree_g1")
CLIPS = {  # item id -> (dataset file, ingest params)
    "01_01": ("datasets/cmu/bvh/01_01.bvh", {"drop_tpose": True}),
    "131_01": ("datasets/cmu/bvh/131_01.bvh", {"drop_tpose": True}),
    "131_03": ("datasets/cmu/bvh/131_03.bvh", {"drop_tpose": True}),
    "goose-step184_Skeleton0": ("datasets/loong_retarget/goose-step/goose-step184_Skeleton0.bvh", {"drop_tpose": True}),
    "dataset-2_wave-left-hand_normal_001": ("datasets/bandai/dataset-2_wave-left-hand_normal_001.bvh", {}),
}  # fmt: skip
MODES = ("none", "zmp")
FPS = 30.0


def load_clip(clip: str, start_s: float, seconds: float, tmp: Path):
    """The ingested motion of ``clip``, cut to [start_s, start_s + seconds)."""
    from runner.stage import Inputs
    from stages.ingest.stage import IngestStage
    from stages.motion import load_motion

    path, params = CLIPS[clip]
    out = Path(tempfile.mkdtemp(dir=tmp))
    IngestStage().run(Inputs(item=clip, paths={clip: REPO / path}, root=REPO),
                      IngestStage.Params(**params), out)  # fmt: skip
    m = load_motion(out)
    if seconds <= 0:
        return m
    a = int(round(start_s * m.fps))
    b = a + int(round(seconds * m.fps))
    return m.replace(root_pos=m.root_pos[a:b], rotations=m.rotations[a:b])


def validate_wbc(traj, tmp: Path) -> dict:
    """``validate`` (free base, ``controller: wbc``) of one trajectory; its metrics."""
    from runner.stage import Inputs
    from stages.trajectory import save_trajectory
    from stages.validate.stage import ValidateStage

    src, out = Path(tempfile.mkdtemp(dir=tmp)), Path(tempfile.mkdtemp(dir=tmp))
    save_trajectory(traj, src)
    params = ValidateStage.Params(mode="free", controller="wbc", plots=False)
    ValidateStage().run(Inputs(item="t", paths={"t": src}), params, out)
    return json.loads((out / "metrics.json").read_text())


def zmp_model_error(robot, qpos, fps: float, support, exact_zmp) -> tuple[float, float]:
    """Mean and max distance (m) between the family's point-mass ZMP and the exact one
    over the frames with contact and a defined exact ZMP."""
    import numpy as np

    from stages.retarget.solver.zmp import build_zmp_model, frame_variables, point_mass_zmp

    zm = build_zmp_model(robot, fps, 0.0)
    X, P = frame_variables(robot, qpos)
    approx = point_mass_zmp(zm, X, P)[0]
    d = np.linalg.norm(approx - exact_zmp, axis=1)
    ok = np.isfinite(d) & support.any(axis=1)
    return (float(d[ok].mean()), float(d[ok].max())) if ok.any() else (float("nan"),) * 2


def row(clip: str, robot_name: str, mode: str, motion, tmp: Path) -> dict:
    from stages.retarget.contacts import stance_schedule
    from stages.retarget.metrics import trajectory_metrics
    from stages.retarget.solve import retarget_nlp
    from stages.retarget.solver.zmp import support_schedule
    from stages.robot import load_robot
    from stages.robot.dynamics import dynamics_metrics, inverse_dynamics
    from stages.trajectory import RobotTrajectory

    robot = load_robot(robot_name)
    tic = time.perf_counter()
    res = retarget_nlp(motion, robot, FPS, solver="ipopt" if mode == "zmp" else "banded",
                       dynamics=mode)  # fmt: skip
    wall = time.perf_counter() - tic
    n = len(res.qpos)
    km = trajectory_metrics(robot, res.qpos, FPS, res.targets.positions_m, res.contact)
    schedule = stance_schedule(robot, res.targets.human_feet_m, FPS)
    dyn = inverse_dynamics(robot, res.qpos, FPS, 0.8, schedule)
    dm = dynamics_metrics(dyn, robot.joint_names)
    err_mean, err_max = zmp_model_error(
        robot, res.qpos, FPS, support_schedule(robot, *schedule), dyn.zmp_m
    )
    traj = RobotTrajectory(FPS, robot.joint_names, res.qpos, robot.name,
                           robot.config.base_body, contacts=schedule[0],
                           foot_names=schedule[1])  # fmt: skip
    wbc = validate_wbc(traj, tmp)
    return {
        "clip": clip,
        "robot": robot_name,
        "dynamics": mode,
        "frames": n,
        "converged": bool(res.converged),
        "zmp_violation_m": res.max_violation.get("zmp_m", 0.0),
        "keypoint_err_mean_m": km["keypoint_err_mean_m"],
        "jerk_mean": km["jerk_mean"],
        "zmp_outside_pct": dm["zmp_outside_pct"],
        "zmp_outside_max_m": dm["zmp_outside_max_m"],
        "residual_force_mean_bw": dm["residual_force_mean_bw"],
        "residual_force_p95_bw": dm["residual_force_p95_bw"],
        "point_mass_zmp_err_mean_m": err_mean,
        "point_mass_zmp_err_max_m": err_max,
        "wbc_passed": wbc["passed"],
        "wbc_survived_s": wbc["survived_s"],
        "fps_solved": n / wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", nargs="*", default=list(ROBOTS))
    ap.add_argument("--clips", nargs="*", default=list(CLIPS))
    ap.add_argument("--start-s", type=float, default=0.0)
    ap.add_argument("--seconds", type=float, default=0.0)
    ap.add_argument("--json", type=Path, default=REPO / "benchmarks/kinodynamic_bench.json")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        for c in a.clips:
            motion = load_clip(c, a.start_s, a.seconds, tmp)
            for r in a.robots:
                for mode in MODES:
                    x = row(c, r, mode, motion, tmp)
                    rows.append(x)
                    print(f"{c:>12} {r:>10} {mode:>4} T {x['frames']:4d} conv {x['converged']!s:5}"
                          f" kp {x['keypoint_err_mean_m']:.4f} jerk {x['jerk_mean']:8.0f}"
                          f" zmp_out {x['zmp_outside_pct']:5.1f}% max {x['zmp_outside_max_m']:.3f}"
                          f" res {x['residual_force_mean_bw']:.3f} p95 {x['residual_force_p95_bw']:.3f}"
                          f" pm-err {x['point_mass_zmp_err_mean_m']:.4f}/{x['point_mass_zmp_err_max_m']:.4f}"
                          f" wbc {'PASS' if x['wbc_passed'] else 'fail'} {x['wbc_survived_s']:5.2f}s"
                          f" {x['fps_solved']:6.1f} fr/s", flush=True)  # fmt: skip
    args = {"clips": a.clips, "robots": a.robots, "start_s": a.start_s, "seconds": a.seconds}
    a.json.write_text(json.dumps({"args": args, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
