"""Fidelity benchmark: does the retarget look like the human? NLP vs the mink baseline.

    python benchmarks/fidelity_bench.py                       # every shipped clip, both robots
    python benchmarks/fidelity_bench.py --stress              # and the stress set
    python benchmarks/fidelity_bench.py --robots unitree_g1 --clips goose_step --json out.json

Per clip and robot, in one run: the whole-trajectory NLP (``retarget_nlp``, default
weights) and mink (``retarget_mink``) on the same mapping, scored by the same
``trajectory_metrics`` (docs/metrics.md): limb-direction error per limb and overall (deg),
upper-arm abduction offset, foot lift ratio, self-collision frames, and the hard
constraints (limits, velocity, penetration) with the NLP's convergence. The goal columns of
issue 14: overall error no worse than mink's, no limb worse by more than 1 deg, lift ratio
within 10 % of 1 (``-`` when the human's feet do not lift), and >= 300 output frames per CPU
second (``cpu fps``: this process's CPU time, the per-core cost on a shared machine); of
issue 13: converged, keypoint error no worse than mink's by more than 1 cm. ``--stress``
adds every clip of the stress set (``benchmarks/stress_set.py``), none of which any weight
was chosen on.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from retarget_bench import CLIPS, load_clip  # noqa: E402

LIMB_GAP_DEG = 1.0  # a limb may be at most this much worse than mink's
LIFT_TOL = 0.10  # |lift ratio - 1| at most this
FPS_GOAL = 300.0
KP_GAP_M = 0.01  # keypoint error at most this much above mink's (issue 13)


def foot_heading_err_deg(robot, qpos: np.ndarray, targets) -> float:
    """Mean over frames and feet of the heading (yaw) difference between the robot foot's x
    axis and its target's (the human toe direction at the reference pitch), deg: what the
    feet's low heading weight (``solve.HEADING_SCALE``) trades for the leg directions."""
    from stages.retarget.mapping import ORIENTED
    from stages.robot.casadi_kin import casadi_kinematics

    ck = casadi_kinematics(robot)
    names = list(robot.keypoint_names)
    R_all = np.asarray(ck.keypoint_rotations.map(qpos.shape[0])(qpos.T))  # (3, 3K*T)
    R_all = R_all.reshape(3, qpos.shape[0], len(names), 3).transpose(1, 2, 0, 3)
    err = []
    for foot in ("left_foot", "right_foot"):
        x_r = R_all[:, names.index(foot), :, 0]
        x_t = targets.rotations[:, ORIENTED.index(foot), :, 0]
        d = np.arctan2(x_r[:, 1], x_r[:, 0]) - np.arctan2(x_t[:, 1], x_t[:, 0])
        err.append(np.abs(np.degrees((d + np.pi) % (2 * np.pi) - np.pi)))
    return float(np.mean(err))


def run(robot, clip: str, motion) -> list[dict]:
    from stages.retarget.baselines import start_joints
    from stages.retarget.metrics import trajectory_metrics
    from stages.retarget.mink_ik import retarget_mink
    from stages.retarget.solve import base_reference, retarget_nlp
    from stages.retarget.stage import convergence_metrics

    res = retarget_nlp(motion, robot, 30.0)
    q_ref, base = base_reference(robot, res.targets)
    mk = retarget_mink(robot, res.targets, np.concatenate([base[0], q_ref[0], start_joints(robot)]))
    rows = []
    for method, qpos, seconds in (("nlp", res.qpos, res.seconds["total"]),
                                  ("mink", mk.qpos, mk.seconds + res.seconds["map"])):  # fmt: skip
        row = trajectory_metrics(robot, qpos, 30.0, res.targets.positions_m, res.contact,
                                 res.targets.human_m)  # fmt: skip
        row.update(method=method, clip=clip, robot=robot.name,
                   fps_solved=qpos.shape[0] / max(seconds, 1e-9),
                   foot_heading_err_deg=foot_heading_err_deg(robot, qpos, res.targets))  # fmt: skip
        rows.append(row)
    rows[0].update(fps_cpu=res.qpos.shape[0] / max(res.seconds["cpu"], 1e-9),
                   iterations=sum(w.iterations for w in res.windows),
                   **convergence_metrics(res, robot))  # fmt: skip
    nlp, mink = rows
    gaps = {k: v - mink["limb_dir_err_deg"][k] for k, v in nlp["limb_dir_err_deg"].items()}
    lift = nlp["foot_lift_ratio"]
    nlp["goals"] = {
        "overall_le_mink": gaps["overall"] <= 0.0,
        "worst_limb_gap_deg": max(v for k, v in gaps.items() if k != "overall"),
        "limbs_within_1deg": all(v <= LIMB_GAP_DEG for k, v in gaps.items() if k != "overall"),
        "lift_within_10pct": None if lift is None else abs(lift - 1.0) <= LIFT_TOL,
        "fps_ge_300": nlp["fps_cpu"] >= FPS_GOAL,
        "converged": nlp["converged"],
        "kp_within_1cm": nlp["keypoint_err_mean_m"] - mink["keypoint_err_mean_m"] <= KP_GAP_M,
    }
    return rows


def table(rows: list[dict]) -> str:
    head = ("clip", "robot", "method", "fps", "cpu fps", "iter.", "overall", "up.arm L/R", "forearm L/R",
            "thigh L/R", "shin L/R", "trunk", "abd. off L/R", "foot head.", "lift", "self-coll %", "pen %",
            "vel viol", "kp err cm", "jerk", "goals")  # fmt: skip
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        d, ab, lift = (
            r["limb_dir_err_deg"],
            r["upper_arm_abduction_offset_deg"],
            r["foot_lift_ratio"],
        )

        def lr(limb: str, d=d) -> str:
            return f"{d['left_' + limb]:.1f}/{d['right_' + limb]:.1f}"

        g = r.get("goals")
        goals = "" if g is None else " ".join([
            "overall" if g["overall_le_mink"] else "OVERALL",
            "limbs" if g["limbs_within_1deg"] else f"LIMB+{g['worst_limb_gap_deg']:.1f}",
            {None: "", True: "lift", False: "LIFT"}[g["lift_within_10pct"]],
            "fps" if g["fps_ge_300"] else "FPS",
            "" if g["converged"] else "UNCONVERGED",
            "" if g["kp_within_1cm"] else "KP",
        ]).strip()  # fmt: skip
        out.append("| " + " | ".join([
            r["clip"], r["robot"], r["method"], f"{r['fps_solved']:.0f}",
            f"{r['fps_cpu']:.0f}" if "fps_cpu" in r else "", str(r.get("iterations", "")),
            f"{d['overall']:.2f}",
            lr("upper_arm"), lr("forearm"), lr("thigh"), lr("shin"), f"{d['trunk']:.1f}",
            "/".join("-" if ab[s] is None else f"{ab[s]:+.1f}" for s in ("left", "right")),
            f"{r['foot_heading_err_deg']:.1f}", "-" if lift is None else f"{lift:.2f}", f"{r['self_collision_frames_pct']:.0f}",
            f"{r['penetration_frames_pct']:.1f}", str(r["velocity_violations"]),
            f"{100 * r['keypoint_err_mean_m']:.1f}", f"{r['jerk_mean']:.0f}", goals,
        ]) + " |")  # fmt: skip
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["qinglong", "unitree_g1"])
    ap.add_argument("--clips", nargs="+", default=list(CLIPS), choices=list(CLIPS))
    ap.add_argument("--stress", action="store_true", help="also every clip of the stress set")
    ap.add_argument("--max-seconds", type=float, default=None)
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "fidelity_bench.json")
    args = ap.parse_args()
    from stages.robot import load_robot

    motions = {clip: load_clip(clip, args.max_seconds) for clip in args.clips}
    shipped = set(motions)
    if args.stress:
        from stress_set import stress_set

        motions.update(stress_set(load_clip))
    rows = []
    for name in args.robots:
        robot = load_robot(name)
        for clip, motion in motions.items():
            rows += run(robot, clip, motion)
            for r in rows[-2:]:
                r["set"] = "shipped" if clip in shipped else "stress"
            print(table(rows[-2:]).splitlines()[-2:], flush=True)
    for part in ("shipped", "stress"):
        sel = [r for r in rows if r["set"] == part]
        if not sel:
            continue
        print(f"\n{part}:\n" + table(sel))
        nlp = [r for r in sel if r["method"] == "nlp"]
        for key in nlp[0]["goals"]:
            if key == "worst_limb_gap_deg":
                continue
            vals = [r["goals"][key] for r in nlp if r["goals"][key] is not None]
            print(f"{part} {key}: {sum(vals)} of {len(vals)}")
    args.json.write_text(json.dumps(rows, indent=1, default=float) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
