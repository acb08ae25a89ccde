"""Leave-one-out choice of the fidelity weights: limb-direction weight x foot heading scale.

    python benchmarks/fidelity_loo.py                     # the grid below, every shipped clip, both robots
    python benchmarks/fidelity_loo.py --seconds 5 --directions 0 20 --foot-scales 1 0.1

Per shipped clip (its first ``--seconds``) and robot, in one run: mink and the NLP at every
grid point (``weights["direction"]`` x ``solve.HEADING_SCALE`` of both feet; every other
weight at its default), scored by the same ``trajectory_metrics``. Then for each held-out
clip-robot pair, the grid point chosen on the OTHER pairs: fewest pairs breaking a side rule
(keypoint error more than 1 cm above mink's, foot lift ratio off 1 by more than 10 %, foot
heading error, ``fidelity_bench.foot_heading_err_deg``: where the toes point, which the limb
metric does not see, more than 5 deg above mink's), then most pairs meeting issue 14's two
limb goals (overall error no worse than mink's, no limb worse by more than 1 deg), then the
least mean (NLP - mink) overall error. ``--from-json`` re-scores a saved run. Prints
the grid, the choice per fold and the held-out scores; writes ``fidelity_loo.json``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from fidelity_bench import foot_heading_err_deg  # noqa: E402
from retarget_bench import CLIPS, load_clip  # noqa: E402

LIMB_GAP_DEG = 1.0
KP_GAP_M = 0.01
LIFT_TOL = 0.10
HEADING_GAP_DEG = 5.0
FEET = ("left_foot", "right_foot")


def gaps(nlp: dict, mink: dict) -> dict[str, float]:
    """Per limb and overall: NLP minus mink limb-direction error, deg."""
    return {k: v - mink["limb_dir_err_deg"][k] for k, v in nlp["limb_dir_err_deg"].items()}


def score(nlp: dict, mink: dict) -> dict:
    g = gaps(nlp, mink)
    lift = nlp["foot_lift_ratio"]
    return {
        "overall_gap_deg": g["overall"],
        "worst_limb_gap_deg": max(v for k, v in g.items() if k != "overall"),
        "goals": g["overall"] <= 0.0 and all(v <= LIMB_GAP_DEG for k, v in g.items() if k != "overall"),
        "kp_gap_m": nlp["keypoint_err_mean_m"] - mink["keypoint_err_mean_m"],
        "lift_ok": lift is None or abs(lift - 1.0) <= LIFT_TOL,
        "heading_gap_deg": nlp["foot_heading_err_deg"] - mink["foot_heading_err_deg"],
    }  # fmt: skip


def choose(table: dict, pairs: list[str], points: list[str]) -> str:
    """The grid point that does best on ``pairs`` (module docstring)."""

    def key(pt: str) -> tuple:
        s = [table[p][pt] for p in pairs]
        broken = sum(x["kp_gap_m"] > KP_GAP_M or not x["lift_ok"]
                     or x["heading_gap_deg"] > HEADING_GAP_DEG for x in s)  # fmt: skip
        return (-broken, sum(x["goals"] for x in s), -np.mean([x["overall_gap_deg"] for x in s]))

    return max(points, key=key)


def leave_one_out(table: dict, points: list[str]) -> dict[str, dict]:
    """Held-out pair -> the point chosen on the others and the held-out pair's scores."""
    pairs = list(table)
    out = {}
    for held in pairs:
        pt = choose(table, [p for p in pairs if p != held], points)
        out[held] = {"chosen": pt, **table[held][pt]}
    return out


def print_folds(folds: dict[str, dict]) -> None:
    print("\n| held-out pair | chosen on the other pairs | overall gap deg | worst limb gap deg | "
          "kp gap cm | foot heading gap deg | goals |\n|---|---|---|---|---|---|---|")  # fmt: skip
    for held, f in folds.items():
        print(
            f"| {held} | {f['chosen']} | {f['overall_gap_deg']:+.2f} | "
            f"{f['worst_limb_gap_deg']:+.2f} | {100 * f['kp_gap_m']:+.2f} | "
            f"{f['heading_gap_deg']:+.1f} | {f['goals']} |"
        )
    chosen = sorted({f["chosen"] for f in folds.values()})
    print(
        f"\nchosen: {', '.join(chosen)}; held-out goals met on "
        f"{sum(f['goals'] for f in folds.values())} of {len(folds)}"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["qinglong", "unitree_g1"])
    ap.add_argument("--clips", nargs="+", default=list(CLIPS), choices=list(CLIPS))
    ap.add_argument("--seconds", type=float, default=10.0, help="first seconds of each clip")
    ap.add_argument("--directions", nargs="+", type=float, default=[0.0, 10.0, 20.0, 50.0])
    ap.add_argument("--foot-scales", nargs="+", type=float, default=[1.0, 0.3])
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "fidelity_loo.json")
    ap.add_argument("--from-json", type=Path, default=None, help="re-score a saved run")
    args = ap.parse_args()
    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        saved["folds"] = leave_one_out(saved["table"], saved["points"])
        print_folds(saved["folds"])
        args.json.write_text(json.dumps(saved, indent=1, default=float) + "\n")
        print(f"wrote {args.json}")
        return 0
    import stages.retarget.solve as solve
    from stages.retarget.baselines import start_joints
    from stages.retarget.metrics import trajectory_metrics
    from stages.retarget.mink_ik import retarget_mink
    from stages.robot import load_robot

    points = {f"direction={d:g} foot={f:g}": (d, f)
              for d, f in itertools.product(args.directions, args.foot_scales)}  # fmt: skip
    default_feet = {k: solve.HEADING_SCALE[k] for k in FEET}
    table: dict[str, dict[str, dict]] = {}
    rows = []
    for name in args.robots:
        robot = load_robot(name)
        for clip in args.clips:
            motion = load_clip(clip, args.seconds)
            pair, mink = f"{clip}/{name}", None
            table[pair] = {}
            for pt, (d, f) in points.items():
                solve.HEADING_SCALE.update({k: f for k in FEET})
                try:
                    res = solve.retarget_nlp(motion, robot, 30.0, weights={"direction": d})
                finally:
                    solve.HEADING_SCALE.update(default_feet)
                m = trajectory_metrics(robot, res.qpos, 30.0, res.targets.positions_m,
                                       res.contact, res.targets.human_m)  # fmt: skip
                m["foot_heading_err_deg"] = foot_heading_err_deg(robot, res.qpos, res.targets)
                if mink is None:
                    q_ref, base = solve.base_reference(robot, res.targets)
                    q0 = np.concatenate([base[0], q_ref[0], start_joints(robot)])
                    mk = retarget_mink(robot, res.targets, q0)
                    mink = trajectory_metrics(robot, mk.qpos, 30.0, res.targets.positions_m,
                                              res.contact, res.targets.human_m)  # fmt: skip
                    mink["foot_heading_err_deg"] = foot_heading_err_deg(robot, mk.qpos, res.targets)
                    rows.append({"pair": pair, "method": "mink", **mink})
                s = score(m, mink)
                s.update(converged=res.converged, penetration_frames_pct=m["penetration_frames_pct"],
                         velocity_violations=m["velocity_violations"])  # fmt: skip
                table[pair][pt] = s
                rows.append({"pair": pair, "method": "nlp", "point": pt, **m})
                print(f"{pair:22s} {pt:24s} overall gap {s['overall_gap_deg']:+.2f} worst limb "
                      f"{s['worst_limb_gap_deg']:+.2f} kp gap {100 * s['kp_gap_m']:+.2f} cm heading gap "
                      f"{s['heading_gap_deg']:+.1f} "
                      f"goals {s['goals']} converged {res.converged}", flush=True)  # fmt: skip
    folds = leave_one_out(table, list(points))
    print_folds(folds)
    args.json.write_text(json.dumps({"seconds": args.seconds, "points": list(points),
                                     "table": table, "folds": folds, "rows": rows},
                                    indent=1, default=float) + "\n")  # fmt: skip
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
