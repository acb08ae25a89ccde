"""Retargeting benchmark: whole-trajectory NLP vs per-frame mink IK and CCD IK, both robots,
shipped clips and the stress set; the three NLP solvers side by side; the official
loong_retarget Qinglong CSVs scored by the same metrics.

Same mapping, targets and contacts for every method, scored by the same metrics
(docs/metrics.md). Sections (``--sections``, all by default):

* ``shipped``: every shipped clip, NLP (default solver) vs mink vs CCD;
* ``stress``: every clip of the stress set (``benchmarks/stress_set.py``), NLP vs mink,
  with the NLP's convergence, constraint violations and repairs;
* ``workers``: the stress clips longer than 60 s with ``workers`` 1 and 2 (both cores over
  segments of the clip): frames/s wall and per CPU-second of the process and its workers;
* ``solvers``: banded, fatrop and IPOPT on the same NLP and warm start, every shipped and
  stress clip cut to its first ``--compare-seconds`` s (one window), each solve in a child
  process stopped after ``--solver-budget`` CPU seconds (result ``time limit``; the NLP
  builds happen before, outside the budget): output frames/s (of the solves, wall, and per
  CPU-second of the child), final objective, largest violation relative to its tolerance,
  iterations, result; JSON ``--solvers-json``;
* ``official``: the loong_retarget CSVs.

``--self-collision`` solves the NLP of the shipped, stress and workers sections with
``self_collision: true``, as the default pipeline's retarget stages do (mink and CCD are
unchanged); write it to its own ``--json``.

    python benchmarks/retarget_bench.py                       # everything, both robots
    python benchmarks/retarget_bench.py --sections shipped --max-seconds 5 --robots unitree_g1
    python benchmarks/retarget_bench.py --sections official   # only the loong_retarget section

Rates: fps = output frames (30 fps) per second of mapping + warm start + solve (NLP) or
mapping + IK loop (mink), wall clock (``fps_solved``) and per CPU-second (``fps_cpu``: the
per-core cost, which a shared machine's wall clock does not show). Compiled
per-frame libraries are cached on disk, so the first NLP run of a robot pays a few seconds
of gcc once; run twice for steady-state numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # MUMPS/BLAS threads only contend on 2 shared cores

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CLIPS = {
    "01_01": ("cmu/bvh/01_01.bvh", {"drop_tpose": True}),
    "131_01": ("cmu/bvh/131_01.bvh", {"drop_tpose": True}),
    "131_03": ("cmu/bvh/131_03.bvh", {"drop_tpose": True}),
    "86_01": ("cmu/asf_amc/86_01.amc", {}),
    "bandai_wave": ("bandai/dataset-2_wave-left-hand_normal_001.bvh", {}),
    "goose_step": ("loong_retarget/goose-step/goose-step184_Skeleton0.bvh", {"drop_tpose": True}),
}
COLUMNS = ("fps_solved", "fps_cpu", "keypoint_err_mean_m", "limit_violations", "velocity_violations",
           "max_joint_speed_ratio", "penetration_frames_pct", "penetration_max_m",
           "stance_slide_max_m", "jerk_mean")  # fmt: skip


def load_clip(name: str, max_seconds: float | None):
    from runner.stage import Inputs
    from stages.ingest.stage import IngestStage
    from stages.motion import load_motion

    rel, params = CLIPS[name]
    with tempfile.TemporaryDirectory() as tmp:
        IngestStage().run(Inputs(item=name, paths={name: ROOT / "datasets" / rel}, root=ROOT),
                          IngestStage.Params(**params), Path(tmp))  # fmt: skip
        m = load_motion(tmp)
    if max_seconds:
        n = int(max_seconds * m.fps) + 1
        m = m.replace(root_pos=m.root_pos[:n], rotations=m.rotations[:n])
    return m


def nlp_row(res, robot, clip: str) -> dict:
    """Metrics of an NLP result, with its convergence (as the retarget stage writes them)."""
    from stages.retarget.metrics import trajectory_metrics
    from stages.retarget.stage import convergence_metrics

    n = res.qpos.shape[0]
    row = trajectory_metrics(robot, res.qpos, 30.0, res.targets.positions_m, res.contact)
    row.update(convergence_metrics(res, robot), method="nlp", robot=robot.name, clip=clip,
               fps_solved=n / res.seconds["total"], fps_cpu=n / res.seconds["cpu"],
               seconds=res.seconds)  # fmt: skip
    return row


def run(
    robot_name: str, clip: str, motion, stress: bool = False, self_collision: bool = False
) -> list[dict]:
    from stages.retarget.metrics import trajectory_metrics
    from stages.retarget.mink_ik import retarget_mink
    from stages.retarget.solve import base_reference, retarget_nlp
    from stages.robot import load_robot

    robot = load_robot(robot_name)
    res = retarget_nlp(motion, robot, 30.0, self_collision=self_collision)
    n = res.qpos.shape[0]
    nlp = nlp_row(res, robot, clip)
    nlp["self_collision"] = self_collision
    q_ref, base = base_reference(robot, res.targets)
    lim = robot.limits
    margin = 0.1 * (lim.upper_rad - lim.lower_rad)
    q0 = np.concatenate(
        [
            base[0],
            q_ref[0],
            np.clip(robot.rest_pose, lim.lower_rad + margin, lim.upper_rad - margin),
        ]
    )
    mk = retarget_mink(robot, res.targets, q0)
    mink = trajectory_metrics(robot, mk.qpos, 30.0, res.targets.positions_m, res.contact)
    mink.update(
        method="mink",
        fps_solved=n / (mk.seconds + res.seconds["map"]),
        fps_cpu=n / (mk.cpu_seconds + res.seconds["map"]),
        seconds={"total": mk.seconds},
    )
    if stress:
        for row in (nlp, mink):
            row.update(robot=robot_name, clip=clip)
        return [nlp, mink]
    # CCD baseline (seed 5.2): same targets, base = the mapped root, same start pose
    from stages.retarget.ccd import retarget_ccd

    cc = retarget_ccd(robot, res.targets, np.hstack([base, q_ref]), q0[7:])
    ccd = trajectory_metrics(robot, cc.qpos, 30.0, res.targets.positions_m, res.contact)
    ccd.update(method="ccd", fps_solved=n / (cc.seconds + res.seconds["map"]),
               seconds={"total": cc.seconds})  # fmt: skip
    for row in (nlp, mink, ccd):
        row.update(robot=robot_name, clip=clip)
    return [nlp, mink, ccd]


# ---------------------------------------------------------------- loong_retarget official
#: Official Qinglong retarget CSVs (datasets/loong_retarget/README.md) and the BVH of the first.
OFFICIAL = {
    "goose_step": "loong_retarget/goose-step/goose-step184_Skeleton0.csv",
    "walk": "loong_retarget/walk/walk.csv",
}
#: CSV row 0 is the home pose and rows 1..~20 the IK's start-up transient (README): skipped.
OFFICIAL_FIRST_ROW = 21
#: Our ingest drops BVH frame 0 (T-pose); BVH frame i is CSV row i + 1, so motion frame m
#: (BVH frame m + 1) is CSV row m + 2, and our 30 fps frame j (motion frame 4 j) is row 4 j + 2.
ROW_OF_MOTION_FRAME = 2


def _penetration_stats(robot, qpos: np.ndarray) -> dict:
    """Per-frame floor penetration distribution and which bodies are deepest."""
    from collections import Counter

    from stages.retarget.metrics import penetration_by_body

    depth, bodies = penetration_by_body(robot, qpos)
    return {"penetration_min_m": float(depth.min()), "penetration_median_m": float(np.median(depth)),
            "penetration_frames_any_pct": float(100 * np.mean(depth > 0)),
            "deepest_bodies": dict(Counter(b for b in bodies if b).most_common(4))}  # fmt: skip


def official_rows() -> list[dict]:
    """The official loong_retarget outputs scored by our metrics, beside our retargets of the BVH.

    goose_step, 30 fps: the official CSV decimated to our grid (rows 4 j + 2, j >= 5, i.e.
    from row 22) vs nlp / mink / ccd on the same frames, the same targets and contacts.
    Keypoint error is not reported for the official rows: its mapping (its own scaling, the
    unscaled capture position) differs from ours, so the distance to our targets measures the
    mapping difference, not tracking. goose_step, 120 fps: the official rows 21..771 at their
    own rate (speeds and jerk depend on the rate), contacts from our 120 fps mapping.
    goose_step_all_rows: penetration over every mocap row 1..771 (transient included).
    walk: no source motion ships, so only the target-free metrics (``motion_metrics``).
    """
    from stages.retarget.ccd import retarget_ccd
    from stages.retarget.contacts import foot_contacts
    from stages.retarget.csv_layouts import read_openloong_csv
    from stages.retarget.mapping import map_motion
    from stages.retarget.metrics import motion_metrics, trajectory_metrics
    from stages.retarget.mink_ik import retarget_mink
    from stages.retarget.solve import base_reference, retarget_nlp
    from stages.robot import load_robot

    robot = load_robot("qinglong")
    motion = load_clip("goose_step", None)
    off = read_openloong_csv(ROOT / "datasets" / OFFICIAL["goose_step"], robot)
    rows = []
    # --- 30 fps, aligned grid
    res = retarget_nlp(motion, robot, 30.0)
    n = res.qpos.shape[0]
    j0 = -(-(OFFICIAL_FIRST_ROW + 1 - ROW_OF_MOTION_FRAME) // 4)  # first j with row > 21
    rows_30 = 4 * np.arange(j0, n) + ROW_OF_MOTION_FRAME
    keep = rows_30 < off.n_frames
    frames = np.arange(j0, n)[keep]
    tg, ct = res.targets.positions_m[frames], res.contact[frames]
    q_ref, base = base_reference(robot, res.targets)
    q0 = np.concatenate([base[0], q_ref[0], _start(robot)])
    mk = retarget_mink(robot, res.targets, q0)
    cc = retarget_ccd(robot, res.targets, np.hstack([base, q_ref]), q0[7:])
    for method, qpos, secs in (("loong_retarget", off.qpos[rows_30[keep]], None),
                               ("nlp", res.qpos[frames], res.seconds["total"]),
                               ("mink", mk.qpos[frames], mk.seconds + res.seconds["map"]),
                               ("ccd", cc.qpos[frames], cc.seconds + res.seconds["map"])):  # fmt: skip
        row = trajectory_metrics(robot, qpos, 30.0, tg, ct)
        row.update(_penetration_stats(robot, qpos), method=method, robot="qinglong",
                   clip="goose_step_official", fps_solved=n / secs if secs else None,
                   official_rows=f"{rows_30[keep][0]}..{rows_30[keep][-1]} step 4")  # fmt: skip
        if method == "loong_retarget":
            for k in ("keypoint_err_mean_m", "keypoint_err_p95_m", "keypoint_err_max_m"):
                row[k] = None
        rows.append(row)
    # --- 120 fps, the official rate
    t120 = map_motion(motion, robot, off.fps)
    m0 = OFFICIAL_FIRST_ROW - ROW_OF_MOTION_FRAME
    m1 = min(t120.positions_m.shape[0], off.n_frames - ROW_OF_MOTION_FRAME)
    qpos = off.qpos[m0 + ROW_OF_MOTION_FRAME : m1 + ROW_OF_MOTION_FRAME]
    row = trajectory_metrics(robot, qpos, off.fps, t120.positions_m[m0:m1],
                             foot_contacts(t120.human_feet_m, off.fps)[m0:m1])  # fmt: skip
    row.update(_penetration_stats(robot, qpos), method="loong_retarget", robot="qinglong",
               clip="goose_step_official_120fps", fps_solved=None,
               official_rows=f"{OFFICIAL_FIRST_ROW}..{m1 + ROW_OF_MOTION_FRAME - 1}")  # fmt: skip
    for k in ("keypoint_err_mean_m", "keypoint_err_p95_m", "keypoint_err_max_m"):
        row[k] = None
    rows.append(row)
    all_rows = off.qpos[1:]
    rows.append({**_penetration_stats(robot, all_rows), **motion_metrics(robot, all_rows, off.fps),
                 "method": "loong_retarget", "robot": "qinglong", "clip": "goose_step_all_rows",
                 "official_rows": f"1..{off.n_frames - 1}"})  # fmt: skip
    walk = read_openloong_csv(ROOT / "datasets" / OFFICIAL["walk"], robot)
    rows.append({**_penetration_stats(robot, walk.qpos), **motion_metrics(robot, walk.qpos, walk.fps),
                 "method": "loong_retarget_smoothed", "robot": "qinglong", "clip": "walk_official",
                 "official_rows": f"0..{walk.n_frames - 1}"})  # fmt: skip
    return rows


SECTIONS = ("shipped", "stress", "workers", "solvers", "official")
#: Section workers: the stress clips longer than 60 s, solved with 1 and 2 worker processes.
LONG_CLIPS = ("131_dance_long", "01_01_long")
SOLVERS = ("banded", "fatrop", "ipopt")
#: Result of a solve stopped at its CPU-time budget (section solvers).
TIME_LIMIT = "time limit"


_BACKENDS: dict = {}  # (robot, solver) -> (robot, backend): NLPs built once per window length


def _backend(robot_name: str, solver: str, frames: int):  # noqa: ANN202
    """The backend, with its NLP for ``frames``-frame windows built (outside any budget)."""
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.solver import make_backend
    from stages.robot import load_robot

    if (robot_name, solver) not in _BACKENDS:
        robot = load_robot(robot_name)
        _BACKENDS[robot_name, solver] = (
            robot,
            make_backend(solver, compiled_frame_model(robot), robot),
        )
    robot, backend = _BACKENDS[robot_name, solver]
    if hasattr(backend, "prepare"):
        backend.prepare(frames)
    return robot, backend


def _with_cpu_budget(fn, seconds: float):  # noqa: ANN001, ANN202
    """``fn()`` in a forked process that the kernel stops after ``seconds`` of CPU time
    (RLIMIT_CPU); None if it was stopped. The parent's built NLPs are inherited."""
    import multiprocessing as mp
    import resource

    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)

    def child() -> None:
        resource.setrlimit(resource.RLIMIT_CPU, (int(seconds), int(seconds) + 5))
        try:
            send.send(fn())
        except BaseException as exc:  # re-raised in the parent
            send.send(exc)

    proc = ctx.Process(target=child)
    proc.start()
    send.close()
    try:
        out = recv.recv()
    except EOFError:  # killed by SIGXCPU at the budget
        out = None
    proc.join()
    if isinstance(out, BaseException):
        raise out
    return out


def _solve_once(motion, robot, solver: str, backend) -> tuple:  # noqa: ANN001
    """What a child process sends back of ``retarget_nlp`` (the Result's arrays stay)."""
    from stages.retarget.solve import retarget_nlp

    res = retarget_nlp(motion, robot, 30.0, solver=solver, backend=backend)
    return (res.qpos.shape[0], res.windows, res.seconds, res.objective, res.max_violation,
            res.converged)  # fmt: skip


def solver_rows(robot_name: str, clip: str, motion, budget_cpu_s: float) -> list[dict]:
    """banded, fatrop and IPOPT on the same NLP and warm start (``retarget_nlp``), each
    solve in a child process stopped after ``budget_cpu_s`` CPU seconds."""
    from stages.retarget.solver.constraints import FAMILIES

    frames = int(round((motion.n_frames - 1) * 30.0 / motion.fps)) + 1
    rows = []
    for solver in SOLVERS:
        robot, backend = _backend(robot_name, solver, frames)
        row = {"section": "solvers", "clip": clip, "robot": robot_name, "solver": solver,
               "budget_cpu_s": budget_cpu_s}  # fmt: skip
        out = _with_cpu_budget(partial(_solve_once, motion, robot, solver, backend), budget_cpu_s)
        if out is None:
            row.update(result=TIME_LIMIT, frames=frames, converged=False)
            rows.append(row)
            continue
        n, windows, seconds, objective, max_violation, converged = out
        solve_s = sum(w.seconds for w in windows)
        row.update({
            "result": "converged" if converged else "not converged",
            "frames": n, "fps_solve": n / solve_s, "fps_total": n / seconds["total"],
            "fps_cpu": n / seconds["cpu"], "objective": objective, "max_violation": max_violation,
            "max_violation_rel": max(max_violation[f.key] / f.tolerance for f in FAMILIES),
            "iterations": sum(w.iterations for w in windows), "converged": converged,
            "window_status": [w.status for w in windows],
            "retries": [list(w.attempts) for w in windows if w.attempts],
        })  # fmt: skip
        rows.append(row)
    done = [r["objective"] for r in rows if r["result"] != TIME_LIMIT]
    for r in rows:
        if r["result"] != TIME_LIMIT:
            r["objective_rel"] = r["objective"] / min(done) - 1.0
    return rows


def workers_rows_of(robot_name: str, clip: str, motion, self_collision: bool = False) -> list[dict]:
    """The NLP of one clip with ``workers`` 1 and 2: wall rate and rate per CPU-second
    (this process and its forked workers)."""
    from stages.retarget.solve import retarget_nlp
    from stages.robot import load_robot

    robot = load_robot(robot_name)
    rows = []
    for n in (1, 2):
        res = retarget_nlp(motion, robot, 30.0, workers=n, self_collision=self_collision)
        row = nlp_row(res, robot, clip)
        row.update(section="workers", workers=n, self_collision=self_collision)
        rows.append(row)
    return rows


def print_workers_table(rows: list[dict]) -> None:
    _print_head(["clip", "robot", "workers", "frames", "fps wall", "fps per cpu-s", "converged",
                 "windows", "kp err cm", "pen %", "vel. viol.", "limit viol."])  # fmt: skip
    for r in rows:
        print(f"| {r['clip']} | {r['robot']} | {r['workers']} | {r['frames']} | {r['fps_solved']:.0f} |"
              f" {r['fps_cpu']:.0f} | {r['converged']} | {r['windows']} | {100 * r['keypoint_err_mean_m']:.1f} |"
              f" {r['penetration_frames_pct']:.2f} | {r['velocity_violations']} | {r['limit_violations']} |")  # fmt: skip


def _print_head(head: list[str]) -> None:
    print("\n| " + " | ".join(head) + " |\n|" + "---|" * len(head))


def print_solver_table(rows: list[dict]) -> None:
    _print_head(["clip", "robot", "solver", "frames", "result", "fps solve", "fps cpu",
                 "objective", "obj. vs best", "max viol. / tol", "iterations"])  # fmt: skip
    for r in rows:
        if r["result"] == TIME_LIMIT:
            print(f"| {r['clip']} | {r['robot']} | {r['solver']} | {r['frames']} |"
                  f" {TIME_LIMIT} (> {r['budget_cpu_s']:.0f} cpu-s) | | | | | | |")  # fmt: skip
            continue
        print(f"| {r['clip']} | {r['robot']} | {r['solver']} | {r['frames']} | {r['result']} |"
              f" {r['fps_solve']:.1f} | {r['fps_cpu']:.1f} | {r['objective']:.5g} |"
              f" {100 * r['objective_rel']:+.2f} % | {r['max_violation_rel']:.2f} | {r['iterations']} |")  # fmt: skip
    print("\nper solver: median fps solve (finished solves), median objective vs best, results")
    for s in SOLVERS:
        mine = [r for r in rows if r["solver"] == s]
        done = [r for r in mine if r["result"] != TIME_LIMIT]
        if mine:
            fps = np.median([r["fps_solve"] for r in done]) if done else float("nan")
            rel = np.median([r["objective_rel"] for r in done]) if done else float("nan")
            counts = {
                k: sum(r["result"] == k for r in mine)
                for k in ("converged", "not converged", TIME_LIMIT)
            }
            print(f"  {s:7s} {fps:8.1f} fps  {100 * rel:+.3f} %  " + ", ".join(f"{v} {k}" for k, v in counts.items()))  # fmt: skip


def print_stress_table(rows: list[dict]) -> None:
    _print_head(["clip", "robot", "frames", "nlp fps", "nlp cpu fps", "mink fps", "mink cpu fps",
                 "converged", "windows", "retries", "kp err nlp / mink cm", "pen % nlp / mink",
                 "vel. viol. nlp / mink", "limit viol.", "slide max cm", "post lift mm"])  # fmt: skip
    for i in range(0, len(rows), 2):
        a, b = rows[i], rows[i + 1]
        n_retry = sum(bool(x) for x in a["window_retries"])
        print(f"| {a['clip']} | {a['robot']} | {a['frames']} | {a['fps_solved']:.0f} | {a['fps_cpu']:.0f} |"
              f" {b['fps_solved']:.0f} | {b['fps_cpu']:.0f} | {a['converged']} | {a['windows']} | {n_retry} |"
              f" {100 * a['keypoint_err_mean_m']:.1f} / {100 * b['keypoint_err_mean_m']:.1f} |"
              f" {a['penetration_frames_pct']:.2f} / {b['penetration_frames_pct']:.2f} |"
              f" {a['velocity_violations']} / {b['velocity_violations']} | {a['limit_violations']} |"
              f" {100 * a['stance_slide_max_m']:.2f} | {1000 * a['post_lift_m']:.2f} |")  # fmt: skip


def _start(robot) -> np.ndarray:
    from stages.retarget.baselines import start_joints

    return start_joints(robot)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["qinglong", "unitree_g1"])
    ap.add_argument(
        "--clips", nargs="*", default=list(CLIPS), help="shipped clips (none: only stress)"
    )
    ap.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=SECTIONS)
    ap.add_argument("--stress-clips", nargs="+", default=None, help="a subset of the stress set")
    ap.add_argument(
        "--max-seconds", type=float, default=None, help="cut each clip to its first N s"
    )
    ap.add_argument(
        "--compare-seconds",
        type=float,
        default=1.0,
        help="section solvers: cut each clip to its first N s",
    )
    ap.add_argument(
        "--solver-budget",
        type=float,
        default=20.0,
        help="section solvers: CPU seconds per solve before it is stopped",
    )
    ap.add_argument("--self-collision", action="store_true",
                    help="sections shipped, stress, workers: the NLP with self_collision: true "
                    "(the default pipeline's retarget params)")  # fmt: skip
    ap.add_argument("--solvers-json", type=Path, default=ROOT / "benchmarks" / "retarget_solvers.json")  # fmt: skip
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "retarget_bench.json")
    ap.add_argument("--merge-solvers", nargs="+", type=Path, default=None,
                    help="print the solver table of these JSONs (runs split over processes) "
                    "and write them as one --solvers-json")  # fmt: skip
    args = ap.parse_args()
    if args.merge_solvers:
        parts = [json.loads(p.read_text()) for p in args.merge_solvers]
        rows = {
            (r["clip"], r["robot"], r["solver"]): r for p in reversed(parts) for r in p["solvers"]
        }
        merged = {**parts[0], "solvers": list(reversed(rows.values())),
                  "merged_from": [p.name for p in args.merge_solvers]}  # fmt: skip
        print_solver_table(merged["solvers"])
        args.solvers_json.write_text(json.dumps(merged, indent=1, default=str))
        print(f"wrote {args.solvers_json}")
        return
    rows = []
    tic = time.perf_counter()
    shipped = {c: load_clip(c, args.max_seconds) for c in args.clips}
    stress: dict = {}
    if {"stress", "workers", "solvers"} & set(args.sections):
        from benchmarks.stress_set import stress_set

        stress = stress_set(load_clip)
        if args.stress_clips:
            stress = {k: v for k, v in stress.items() if k in args.stress_clips}
        if args.max_seconds:
            stress = {k: _cut(v, args.max_seconds) for k, v in stress.items()}
    for clip, motion in shipped.items() if "shipped" in args.sections else []:
        for robot in args.robots:
            r = run(robot, clip, motion, self_collision=args.self_collision)
            rows += r
            print(f"{clip:12s} {robot:11s} " + "  ".join(
                f"{x['method']}: {x['fps_solved']:.0f} fps err {x['keypoint_err_mean_m']*100:.1f} cm "
                f"pen {x['penetration_frames_pct']:.1f}% slide {x['stance_slide_max_m']*100:.1f} cm "
                f"vel {x['max_joint_speed_ratio']:.2f} jerk {x['jerk_mean']:.0f}" for x in r), flush=True)  # fmt: skip
    stress_rows = []
    for clip, motion in stress.items() if "stress" in args.sections else []:
        for robot in args.robots:
            r = run(robot, clip, motion, stress=True, self_collision=args.self_collision)
            for x in r:
                x["section"] = "stress"
            stress_rows += r
            print(f"stress {clip:22s} {robot:11s} converged {r[0]['converged']} "
                  f"{r[0]['fps_cpu']:.0f} cpu fps (mink {r[1]['fps_cpu']:.0f})", flush=True)  # fmt: skip
    workers_rows = []
    for clip in [c for c in LONG_CLIPS if c in stress] if "workers" in args.sections else []:
        for robot in args.robots:
            workers_rows += workers_rows_of(robot, clip, stress[clip], args.self_collision)
            print(f"workers {clip:22s} {robot:11s} " + "  ".join(
                f"{x['workers']}: {x['fps_solved']:.0f} fps wall {x['fps_cpu']:.0f} cpu fps"
                for x in workers_rows[-2:]), flush=True)  # fmt: skip
    compare = []
    if "solvers" in args.sections:
        for clip, motion in {**shipped, **stress}.items():
            cut = _cut(motion, args.compare_seconds)
            for robot in args.robots:
                r = solver_rows(robot, clip, cut, args.solver_budget)
                compare += r
                _write_solvers(args, compare)  # after every clip: a stopped run keeps its rows
                print(f"solvers {clip:22s} {robot:11s} " + "  ".join(
                    f"{x['solver']}: {TIME_LIMIT}" if x["result"] == TIME_LIMIT else
                    f"{x['solver']}: {x['fps_solve']:.1f} fps obj {x['objective']:.5g} "
                    f"viol/tol {x['max_violation_rel']:.2f} it {x['iterations']} {x['result']}"
                    for x in r), flush=True)  # fmt: skip
    if "official" in args.sections and "qinglong" in args.robots:
        rows += official_rows()
    if rows:
        head = ["clip", "robot", "method", *COLUMNS]
        print("\n| " + " | ".join(head) + " |\n|" + "---|" * len(head))
        for row in rows:
            vals = [row["clip"], row["robot"], row["method"]] + [
                f"{row[c]:.4g}" if isinstance(row.get(c), float) else str(row.get(c, "n/a")).replace("None", "n/a")
                for c in COLUMNS
            ]  # fmt: skip
            print("| " + " | ".join(vals) + " |")
    official = [r for r in rows if "official_rows" in r]
    if official:
        print("\nloong_retarget official (Qinglong): per-frame floor penetration, fastest joint")
        for r in official:
            print(f"  {r['clip']:28s} {r['method']:24s} rows {r['official_rows']:16s} pen frames>1cm"
                  f" {r['penetration_frames_pct']:5.1f}%  min/median/max {r['penetration_min_m']*100:.1f}/"
                  f"{r['penetration_median_m']*100:.1f}/{r['penetration_max_m']*100:.1f} cm  deepest"
                  f" {r['deepest_bodies']}  speed {r['max_joint_speed_ratio']:.2f}x limit"
                  f" ({r['max_joint_speed_joint']})")  # fmt: skip
    if stress_rows:
        print_stress_table(stress_rows)
    if workers_rows:
        print_workers_table(workers_rows)
    if compare:
        print_solver_table(compare)
    if rows or stress_rows or workers_rows:
        args.json.write_text(json.dumps({"rows": rows, "stress": stress_rows, "workers": workers_rows,
                                         "seconds": time.perf_counter() - tic,
                                         "self_collision": args.self_collision,
                                         "max_seconds": args.max_seconds}, indent=1, default=str))  # fmt: skip
        print(f"\nwrote {args.json}")
    if compare:
        _write_solvers(args, compare)
        print(f"wrote {args.solvers_json}")


def _write_solvers(args: argparse.Namespace, rows: list[dict]) -> None:
    args.solvers_json.write_text(json.dumps({"solvers": rows, "compare_seconds": args.compare_seconds,
                                             "budget_cpu_s": args.solver_budget}, indent=1, default=str))  # fmt: skip


def _cut(m, seconds: float):  # noqa: ANN001, ANN202
    n = int(seconds * m.fps) + 1
    return m.replace(root_pos=m.root_pos[:n], rotations=m.rotations[:n])


if __name__ == "__main__":
    main()
