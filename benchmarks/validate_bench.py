"""Benchmark: realtime factor of PD tracking and of the whole-body controller in MuJoCo, per core.

For both robots: the rest pose held for ``--seconds`` (free, assisted and fixed base), a
two-arm shoulder sine (free base), and a real retargeted clip: ``--clip`` (default CMU
131_01, "Start Walk Stop", seconds 2-6) through ingest -> retarget with ``runner run`` in
``--work`` (cached after the first run), validated assisted (upright throughout) and free
without ``stop_on_fall`` (the robot falls and lies on the floor: contacts everywhere).
Every free-base case also runs with ``controller: wbc`` (the whole-body controller, one QP
per 2 ms step = 500 Hz, stopped at a fall): its goal is >= 5x realtime per core on G1. Its
rows split the CPU time per step into the controller's (``controller_us_cpu``) and the rest
(MuJoCo's ``mj_step`` and the loop: ``sim_us_cpu``), and a second table puts each wbc row
beside the PD row of the same case.
The realtime factor is simulated seconds per second of the stepping loop (model
compilation and metrics excluded; printed separately), by the wall clock and by this
process's CPU time (``_cpu``): on a machine shared with other jobs the CPU time is the
one-core cost, the wall clock also counts the time slices others took. Every case runs at
the stage's default step (``timestep_s``, 2 ms) and, for a robot whose MJCF asks for
another (Qinglong: 1 ms), also at that one. Goal: >= 20x.
Prints a table and one JSON line.

    OMP_NUM_THREADS=1 taskset -c 0 python benchmarks/validate_bench.py [--seconds 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from stages.robot import load_robot
from stages.trajectory import RobotTrajectory, load_trajectory
from stages.validate.gains import validation_gains
from stages.validate.metrics import compute_metrics
from stages.validate.placement import standing_trajectory
from stages.validate.reference import sample_reference
from stages.validate.sim import build_model, simulate
from stages.validate.stage import ValidateParams, whole_body_controller

REPO = Path(__file__).resolve().parents[1]
ROBOTS = ("qinglong", "unitree_g1")
SHOULDERS = {"qinglong": ("J_arm_l_01", "J_arm_r_01"), "unitree_g1": ("left_shoulder_pitch_joint", "right_shoulder_pitch_joint")}  # fmt: skip


def retargeted_clips(clip: Path, start_s: float, end_s: float, work: Path) -> dict[str, Path]:
    """robot name -> trajectory.npz of ``clip`` retargeted onto it (``runner run``, cached)."""
    work.mkdir(parents=True, exist_ok=True)
    lines = [
        f"datasets:\n  clips: {{path: {clip.resolve()}}}\nstages:\n",
        f"  ingest: {{uses: ingest, input: clips, params: {{start_s: {start_s}, end_s: {end_s}}}}}\n",
    ]
    lines += [
        f"  r_{r}: {{uses: retarget, input: ingest, params: {{robot: {r}}}}}\n" for r in ROBOTS
    ]
    (work / "pipeline.yaml").write_text("".join(lines))
    cmd = [sys.executable, "-c", "from runner.cli import main; main()", "run", "pipeline.yaml"]
    subprocess.run(cmd, cwd=work, check=True, capture_output=True)
    return {r: work / "outputs" / f"r_{r}" / clip.stem / "trajectory.npz" for r in ROBOTS}


def cases(robot, seconds: float, clip_traj: Path | None):
    """(name, mode, trajectory, stop_on_fall) for one robot."""
    yield "rest", "free", standing_trajectory(robot, seconds), True
    yield "rest", "assisted", standing_trajectory(robot, seconds), True
    yield "rest", "fixed", standing_trajectory(robot, seconds), True
    base = standing_trajectory(robot, seconds, fps=100.0)
    t = np.arange(base.n_frames) / base.fps
    qpos = base.qpos.copy()
    for name in SHOULDERS[robot.name]:
        qpos[:, 7 + robot.joint_index(name)] += 0.6 * np.sin(2 * np.pi * 0.5 * t)
    yield "arm_sine", "free", RobotTrajectory(100.0, robot.joint_names, qpos, robot.name), True
    if clip_traj is not None:
        traj = load_trajectory(clip_traj)
        yield "clip", "assisted", traj, True
        yield "clip", "free", traj, False


def bench(
    robot, name: str, mode: str, traj: RobotTrajectory, stop_on_fall: bool, timestep_s,
    controller: str = "pd",
) -> dict:  # fmt: skip
    q0 = traj.qpos[0]
    t0 = time.perf_counter()
    g = validation_gains(robot, "config", 4.0 if mode != "fixed" else 0.0, q0[:3], q0[3:7], q0[7:])
    wbc = controller == "wbc"
    kp, kd = (g.kp * 0.0, g.kd * 0.0) if wbc else (g.kp, g.kd)  # wbc: torques pass through
    sm = build_model(robot, mode, kp, kd, q0[:3], q0[3:7], timestep_s=timestep_s)
    ref = sample_reference(traj, sm.model.opt.timestep)
    ctrl = None
    controller_cpu = [0.0]
    if wbc:  # the stage's own construction (model, targets, stance schedule)
        params = ValidateParams(mode=mode, controller="wbc", timestep_s=timestep_s)
        ctrl = whole_body_controller(robot, traj, sm, ref, params, Path(name))
        step = ctrl.step

        def timed_step(*args):  # the controller's share of the loop's CPU time
            c0 = time.process_time()
            out = step(*args)
            controller_cpu[0] += time.process_time() - c0
            return out

        ctrl.step = timed_step
    build_s = time.perf_counter() - t0
    stop = (0.3, 1.0) if stop_on_fall else None
    log = simulate(
        sm, robot, ref, log_every=max(1, round(0.005 / sm.model.opt.timestep)), stop_on_fall=stop,
        controller=ctrl,
    )  # fmt: skip
    t1 = time.perf_counter()
    m = compute_metrics(robot, sm, log, ref.at(log.step_index))
    split = {}
    if wbc:
        controller_us = 1e6 * controller_cpu[0] / log.n_steps
        split = {
            "controller_us_cpu": round(controller_us, 1),
            "sim_us_cpu": round(1e6 * log.cpu_s / log.n_steps - controller_us, 1),
        }
    return {
        "robot": robot.name,
        "case": name,
        "mode": mode,
        "controller": controller,
        "dt_s": float(sm.model.opt.timestep),
        "simulated_s": m["simulated_s"],
        "loop_s": round(log.wall_s, 4),
        "realtime_factor": round(m["realtime_factor"], 2),
        "realtime_factor_cpu": round(m["realtime_factor_cpu"], 2),
        "us_per_step": round(1e6 * log.wall_s / log.n_steps, 1),
        "self_contacts_mean": round(float(log.self_contacts.mean()), 1),
        "build_s": round(build_s, 3),
        "metrics_s": round(time.perf_counter() - t1, 3),
        "fell": m["fell"],
        **split,
    }


def wbc_beside_pd(rows: list[dict]) -> None:
    """Print each wbc row beside the PD row of the same robot, case, mode and step."""
    print(
        "\nrobot | case | PD realtime (CPU) | wbc realtime (CPU) | PD / wbc"
        " | wbc us per step: controller | mj_step + loop | wbc fell"
    )
    key = ("robot", "case", "mode", "dt_s")
    pd = {tuple(r[k] for k in key): r for r in rows if r["controller"] == "pd"}
    for w in (r for r in rows if r["controller"] == "wbc"):
        p = pd[tuple(w[k] for k in key)]
        ratio = p["realtime_factor_cpu"] / max(w["realtime_factor_cpu"], 1e-9)
        print(
            f"{w['robot']} | {w['case']} | {p['realtime_factor_cpu']} | "
            f"{w['realtime_factor_cpu']} | {ratio:.1f} | {w['controller_us_cpu']} | "
            f"{w['sim_us_cpu']} | {w['fell']}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated length of each case")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    ap.add_argument("--clip", type=Path, default=REPO / "datasets/cmu/bvh/131_01.bvh")
    ap.add_argument("--clip-start-s", type=float, default=2.0)
    ap.add_argument("--clip-end-s", type=float, default=6.0)
    ap.add_argument("--no-clip", action="store_true", help="skip the retargeted clip")
    ap.add_argument("--work", type=Path, default=Path("/tmp/motionforge_validate_bench"))
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS))
    ap.add_argument(
        "--wbc-only",
        action="store_true",
        help="the wbc section only: wbc and PD at 2 ms (skip the MJCF-step PD rows)",
    )
    args = ap.parse_args()
    clips = (
        {}
        if args.no_clip
        else retargeted_clips(args.clip, args.clip_start_s, args.clip_end_s, args.work)
    )
    rows = []
    for name in args.robots:
        robot = load_robot(name)
        _ = robot.mj_model  # compile once, outside the timings
        default_dt = ValidateParams().timestep_s
        own_dt = float(robot.mj_model.opt.timestep)
        for case, mode, traj, stop in cases(robot, args.seconds, clips.get(name)):
            rows.append(bench(robot, case, mode, traj, stop, default_dt))
            if own_dt != default_dt and mode != "fixed" and not args.wbc_only:
                rows.append(bench(robot, case, mode, traj, stop, None))  # the MJCF's own step
            if mode == "free":  # the whole-body controller beside PD, same case, 500 Hz
                rows.append(bench(robot, case, mode, traj, True, default_dt, "wbc"))
    cols = ["robot", "case", "mode", "controller", "dt_s", "simulated_s", "realtime_factor", "realtime_factor_cpu", "us_per_step", "self_contacts_mean", "fell", "build_s", "metrics_s"]  # fmt: skip
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(str(r[c]) for c in cols))
    wbc_beside_pd(rows)
    print(json.dumps({"validate_bench": rows}))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
