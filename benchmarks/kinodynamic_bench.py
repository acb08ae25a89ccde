"""Benchmark: what ``dynamics: zmp`` costs and buys, beside ``dynamics: none``, same clips.

Per clip and robot, the retarget NLP once per mode on the same mapped human: ``none``
(kinematic), ``zmp`` (the ZMP family on the default banded solver,
``stages/retarget/solver/zmp_banded.py``) and, with ``--modes zmp@ipopt``, the zmp
family's IPOPT form (``stages/retarget/solver/zmp.py``). Columns: keypoint error and jerk
(``trajectory_metrics``), the ``dynamics`` stage's residual metrics (``zmp_outside_pct``,
``zmp_outside_max_m``, ``residual_force_mean_bw``, p95) by its own code on the output with
its stance schedule, ``validate`` (free base) with ``controller: wbc``: passed and
``survived_s``, the solve's output frames per CPU-second (per core, the solving process)
and whether it converged. Also two body models' ZMP against the exact multi-body ZMP (RNEA)
of the same output, their distance (mean, max over contact frames): point-mass links (the
IPOPT form's, ``point_mass_zmp_err_*``) and with the links' rotational inertia (the banded
family's, ``rigid_body_zmp_err_*``).

    OMP_NUM_THREADS=1 python benchmarks/kinodynamic_bench.py [--robots qinglong] [--clips 01_01]
        [--modes none zmp zmp@ipopt] [--start-s 0] [--seconds 4] [--json out.json]

``--seconds`` cuts each clip to that many seconds from ``--start-s`` (0: the whole clip).
Prints one table and writes the rows as JSON (default ``benchmarks/kinodynamic_bench.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from shipped_clips import CLIPS, REPO, ROBOTS, ingest, validate_free  # noqa: E402

#: ``dynamics`` mode, ``@solver`` when not the default banded one
MODES = ("none", "zmp")
FPS = 30.0


def load_clip(clip: str, start_s: float, seconds: float, tmp: Path):
    """The ingested motion of ``clip``, cut to [start_s, start_s + seconds) (0: whole)."""
    m = ingest(clip, tmp)
    if seconds <= 0:
        return m
    a = int(round(start_s * m.fps))
    b = a + int(round(seconds * m.fps))
    return m.replace(root_pos=m.root_pos[a:b], rotations=m.rotations[a:b])


def zmp_model_error(
    robot, qpos, fps: float, support, exact_zmp, rotational: bool
) -> tuple[float, float]:
    """Mean and max distance (m) between the body model's ZMP (point masses, or with the
    links' rotational inertia: the banded family's) and the exact one over the frames with
    contact and a defined exact ZMP."""
    import numpy as np

    from stages.retarget.solver.body import body_model
    from stages.retarget.solver.zmp import frame_variables, point_mass_zmp

    zm = body_model(robot, fps, 0.0, rotational)
    X, P = frame_variables(robot, qpos)
    approx = point_mass_zmp(zm, X, P)[0]
    d = np.linalg.norm(approx - exact_zmp, axis=1)
    ok = np.isfinite(d) & support.any(axis=1)
    return (float(d[ok].mean()), float(d[ok].max())) if ok.any() else (float("nan"),) * 2


_BACKENDS: dict[tuple[str, str], object] = {}  # (robot, mode) -> a backend built once


def backend_for(robot, mode: str):
    """The backend of ``mode`` for ``robot``, built once per run: IPOPT's NLP is built per
    window length, as within one long clip (None: ``retarget_nlp`` builds the banded one)."""
    dynamics, _, solver = mode.partition("@")
    if solver != "ipopt":
        return None
    if (robot.name, mode) not in _BACKENDS:
        from stages.retarget.compiled import compiled_frame_model
        from stages.retarget.solver import make_backend
        from stages.retarget.solver.body import body_model
        from stages.retarget.solver.zmp_banded import DynamicsModel

        body = body_model(robot, FPS, 0.02, rotational=False)  # IPOPT's form: point masses
        dyn = DynamicsModel(dynamics, body) if dynamics != "none" else None
        fm = compiled_frame_model(robot)
        _BACKENDS[robot.name, mode] = make_backend(solver, fm, robot, None, dyn)
    return _BACKENDS[robot.name, mode]


def row(clip: str, robot_name: str, mode: str, motion, tmp: Path) -> dict:
    from stages.retarget.contacts import stance_schedule
    from stages.retarget.metrics import trajectory_metrics
    from stages.retarget.solve import retarget_nlp
    from stages.retarget.solver.zmp import support_schedule
    from stages.robot import load_robot
    from stages.robot.dynamics import dynamics_metrics, inverse_dynamics
    from stages.trajectory import RobotTrajectory

    robot = load_robot(robot_name)
    dynamics, _, solver = mode.partition("@")
    res = retarget_nlp(motion, robot, FPS, solver=solver or "banded", dynamics=dynamics,
                       backend=backend_for(robot, mode))  # fmt: skip
    n = len(res.qpos)
    km = trajectory_metrics(robot, res.qpos, FPS, res.targets.positions_m, res.contact)
    schedule = stance_schedule(robot, res.targets.human_feet_m, FPS)
    dyn = inverse_dynamics(robot, res.qpos, FPS, 0.8, schedule)
    dm = dynamics_metrics(dyn, robot.joint_names)
    support = support_schedule(robot, *schedule)
    err = {rot: zmp_model_error(robot, res.qpos, FPS, support, dyn.zmp_m, rot)
           for rot in (False, True)}  # fmt: skip
    traj = RobotTrajectory(FPS, robot.joint_names, res.qpos, robot.name,
                           robot.config.base_body, contacts=schedule[0],
                           foot_names=schedule[1])  # fmt: skip
    wbc = validate_free(traj, "wbc", tmp)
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
        "point_mass_zmp_err_mean_m": err[False][0],
        "point_mass_zmp_err_max_m": err[False][1],
        "rigid_body_zmp_err_mean_m": err[True][0],
        "rigid_body_zmp_err_max_m": err[True][1],
        "wbc_passed": wbc["passed"],
        "wbc_survived_s": wbc["survived_s"],
        "fps_solved_cpu": n / res.seconds["cpu"],
        "windows_converged": sum(w.status == "converged" for w in res.windows),
        "windows": len(res.windows),
    }


def warm_up(robot_name: str) -> None:
    """Compile (or load) the robot's per-frame libraries before any solve is timed."""
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.solver.body import body_model
    from stages.robot import load_robot

    robot = load_robot(robot_name)
    compiled_frame_model(robot)
    body_model(robot, FPS, 0.02)
    body_model(robot, FPS, 0.0)


def write(a: argparse.Namespace, rows: list[dict]) -> None:
    args = {
        "clips": a.clips,
        "robots": a.robots,
        "modes": a.modes,
        "start_s": a.start_s,
        "seconds": a.seconds,
    }
    a.json.write_text(json.dumps({"args": args, "rows": rows}, indent=1) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", nargs="*", default=list(ROBOTS))
    ap.add_argument("--clips", nargs="*", default=list(CLIPS))
    ap.add_argument("--modes", nargs="*", default=list(MODES))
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
                warm_up(r)
                for mode in a.modes:
                    x = row(c, r, mode, motion, tmp)
                    rows.append(x)
                    write(a, rows)  # after every row: a stopped run keeps what it measured
                    print(f"{c:>12} {r:>10} {mode:>9} T {x['frames']:4d} conv {x['converged']!s:5}"
                          f" ({x['windows_converged']}/{x['windows']} windows)"
                          f" kp {x['keypoint_err_mean_m']:.4f} jerk {x['jerk_mean']:8.0f}"
                          f" zmp_out {x['zmp_outside_pct']:5.1f}% max {x['zmp_outside_max_m']:.3f}"
                          f" res {x['residual_force_mean_bw']:.3f} p95 {x['residual_force_p95_bw']:.3f}"
                          f" pm-err {x['point_mass_zmp_err_mean_m']:.4f}/{x['point_mass_zmp_err_max_m']:.4f}"
                          f" rb-err {x['rigid_body_zmp_err_mean_m']:.4f}/{x['rigid_body_zmp_err_max_m']:.4f}"
                          f" wbc {'PASS' if x['wbc_passed'] else 'fail'} {x['wbc_survived_s']:5.2f}s"
                          f" {x['fps_solved_cpu']:6.1f} fr/cpu-s", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
