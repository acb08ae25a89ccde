"""Benchmark: is each retargeted motion physically possible, and can a controller perform it?

Side by side on the same clips: the whole-trajectory retarget (``retarget``, the NLP), the
mink per-frame baseline (``retarget_mink``) and, for Qinglong's goose-step, OpenLoong's
official retarget CSV (``datasets/loong_retarget``, read with
``stages.retarget.csv_layouts.read_openloong_csv``; rows 22, 26, ... = our 30 fps grid, the
start-up transient of rows 0..20 dropped; its ``walk.csv`` too, which has no source clip).
Every trajectory goes through the ``dynamics`` stage's computation (residual base wrench,
ZMP, torques) and ``validate`` in free mode with ``controller: pd`` and ``controller: wbc``.
The shipped clips (CMU 01_01, 131_01, 131_03, OpenLoong's goose-step BVH, the Bandai arm
wave) are retargeted with ``runner run`` in ``--work`` (cached after the first run).

    OMP_NUM_THREADS=1 python benchmarks/dynamics_bench.py [--robots qinglong] [--clips 131_01] [--json out.json]

Prints one table and writes the rows as JSON (default ``benchmarks/dynamics_bench.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


sys.path.insert(0, str(Path(__file__).resolve().parent))
from shipped_clips import CLIPS, REPO, ROBOTS, validate_free  # noqa: E402

#: official CSV rows on our 30 fps grid: BVH frame 0 (T-pose) is dropped by our ingest, so
#: our frame j is CSV row 4 j + 2; rows 0..20 are the home pose and the IK's transient
OFFICIAL_ROWS = slice(22, None, 4)


def retarget_all(clips: list[str], robots: list[str], work: Path) -> None:
    """Retarget ``clips`` with the NLP and mink onto ``robots`` (``runner run``, cached)."""
    work.mkdir(parents=True, exist_ok=True)
    lines = ["datasets:\n"]
    for c in clips:
        lines.append(f"  d_{c.replace('-', '_')}: {{path: {(REPO / CLIPS[c][0]).resolve()}}}\n")
    lines.append("stages:\n")
    for c in clips:
        key = c.replace("-", "_")
        lines.append(
            f"  i_{key}: {{uses: ingest, input: d_{key}, params: {json.dumps(CLIPS[c][1])}}}\n"
        )
    inputs = "[" + ", ".join(f"i_{c.replace('-', '_')}" for c in clips) + "]"
    for r in robots:
        lines.append(
            f"  nlp_{r}: {{uses: retarget, input: {inputs}, params: {{robot: {r}, fps: 30}}}}\n"
        )
        lines.append(
            f"  mink_{r}: {{uses: retarget_mink, input: {inputs}, params: {{robot: {r}, fps: 30}}}}\n"
        )
    (work / "pipeline.yaml").write_text("".join(lines))
    cmd = [
        sys.executable,
        "-c",
        "from runner.cli import main; main()",
        "run",
        "pipeline.yaml",
        "-j",
        "1",
    ]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    subprocess.run(cmd, cwd=work, check=True, capture_output=True, env=env)


def trajectories(clips: list[str], robots: list[str], work: Path):
    """(clip, robot, method, RobotTrajectory) for every retarget and the official CSVs."""
    from stages.retarget.csv_layouts import read_openloong_csv
    from stages.robot import load_robot
    from stages.trajectory import RobotTrajectory, load_trajectory

    for c in clips:
        for r in robots:
            for method in ("nlp", "mink"):
                path = work / "outputs" / f"{method}_{r}" / c / "trajectory.npz"
                yield c, r, method, load_trajectory(path)
            if r == "qinglong" and c == "goose-step184_Skeleton0":
                robot = load_robot(r)
                csv = REPO / "datasets/loong_retarget/goose-step/goose-step184_Skeleton0.csv"
                off = read_openloong_csv(csv, robot)
                qpos = off.qpos[OFFICIAL_ROWS]
                yield c, r, "loong_retarget", RobotTrajectory(30.0, off.joint_names, qpos, robot.name, off.base_body)  # fmt: skip
    if "qinglong" in robots:
        robot = load_robot("qinglong")
        walk = read_openloong_csv(REPO / "datasets/loong_retarget/walk/walk.csv", robot)
        yield "walk (official only)", "qinglong", "loong_retarget", walk


def row(clip: str, robot_name: str, method: str, traj, tmp: Path) -> dict:
    from stages.robot import load_robot
    from stages.robot.dynamics import dynamics_metrics, inverse_dynamics
    from stages.trajectory import conform_to_robot

    robot = load_robot(robot_name)
    traj, _ = conform_to_robot(traj, robot, clip)
    t0 = time.process_time()
    schedule = (traj.contacts, traj.foot_names) if traj.contacts is not None else None
    dyn = dynamics_metrics(
        inverse_dynamics(robot, traj.qpos, traj.fps, 0.8, schedule), robot.joint_names
    )
    dyn_s = time.process_time() - t0
    pd = validate_free(traj, "pd", tmp)
    wbc = validate_free(traj, "wbc", tmp)
    return {
        "clip": clip,
        "robot": robot_name,
        "method": method,
        "seconds": round((traj.n_frames - 1) / traj.fps, 2),
        "residual_force_mean_bw": dyn["residual_force_mean_bw"],
        "residual_force_p95_bw": dyn["residual_force_p95_bw"],
        "residual_frames_pct": dyn["residual_frames_pct"],
        "residual_torque_mean_nm": dyn["residual_torque_mean_nm"],
        "zmp_outside_pct": dyn["zmp_outside_pct"],
        "zmp_outside_max_m": dyn["zmp_outside_max_m"],
        "torque_ratio_max": dyn["torque_ratio_max"],
        "torque_over_pct": dyn["torque_over_pct"],
        "friction_use_p95": dyn["friction_use_p95"],
        "flight_pct": dyn["flight_pct"],
        "dynamics_frames_per_s": round(dyn["frames"] / dyn_s, 1) if dyn_s > 0 else None,
        "pd_fell": pd["fell"],
        "pd_survived_s": pd["survived_s"],
        "pd_passed": pd["passed"],
        "wbc_fell": wbc["fell"],
        "wbc_survived_s": wbc["survived_s"],
        "wbc_passed": wbc["passed"],
        "wbc_keypoint_err_root_rel_m": wbc["keypoint_err_root_rel_m"],
        "wbc_com_err_mean_m": wbc["wbc_com_err_mean_m"],
        "wbc_qp_failed_steps": wbc["wbc_qp_failed_steps"],
        "wbc_realtime_factor_cpu": wbc["realtime_factor_cpu"],
        "pd_realtime_factor_cpu": pd["realtime_factor_cpu"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS))
    ap.add_argument("--clips", nargs="+", default=list(CLIPS))
    ap.add_argument("--work", type=Path, default=Path("/tmp/motionforge_dynamics_bench"))
    ap.add_argument("--json", type=Path, default=REPO / "benchmarks/dynamics_bench.json")
    args = ap.parse_args()
    retarget_all(args.clips, args.robots, args.work)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for clip, robot, method, traj in trajectories(args.clips, args.robots, args.work):
            rows.append(row(clip, robot, method, traj, Path(tmp)))
            r = rows[-1]
            print(f"{clip:38s} {robot:10s} {method:15s} resF {r['residual_force_mean_bw']:.3f}"
                  f" zmp_out {r['zmp_outside_pct']:5.1f}% pd {'fell' if r['pd_fell'] else 'up  '}"
                  f" {r['pd_survived_s']:6.2f}s wbc {'PASS' if r['wbc_passed'] else 'fail'}"
                  f" {r['wbc_survived_s']:6.2f}s kp {r['wbc_keypoint_err_root_rel_m']:.3f}"
                  f" rt {r['wbc_realtime_factor_cpu']:.2f}x", flush=True)  # fmt: skip
    cols = list(rows[0])
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(f"{r[c]:.3f}" if isinstance(r[c], float) else str(r[c]) for c in cols))
    passed = [
        r for r in rows if r["method"] != "loong_retarget" or r["clip"] != "walk (official only)"
    ]
    summary = {
        "wbc_passed": sum(r["wbc_passed"] for r in passed),
        "pd_passed": sum(r["pd_passed"] for r in passed),
        "trajectories": len(passed),
    }
    print(json.dumps({"summary": summary}))
    args.json.write_text(json.dumps({"rows": rows, "summary": summary}, indent=2) + "\n")


if __name__ == "__main__":
    main()
