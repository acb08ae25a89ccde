"""Self-collision benchmark: the retarget stage without and with the ``self_collision`` family.

    python benchmarks/selfcollision_bench.py                        # every shipped clip, both robots
    python benchmarks/selfcollision_bench.py --robots unitree_g1 --clips 131_03 --no-validate
    python benchmarks/selfcollision_bench.py --merge a.json b.json   # one table of earlier runs
    python benchmarks/selfcollision_bench.py --stress --no-validate  # the stress set instead
    python benchmarks/selfcollision_bench.py --clips 131_01 --workers 2  # also on, workers 2

Per clip and robot, in one run and one process: the ``retarget`` stage (default params, the
banded solver) with ``self_collision: false`` and ``true`` on the same ingest, each output
then played by the ``validate`` stage of the default pipeline (free base, whole-body
controller). Columns: cpu fps (output frames per CPU second of the retarget: mapping, warm
start and solve; ``seconds.cpu`` of its metrics.json) and its ratio to ``false`` in the same
run; window iterations; ``self_collision_frames_pct`` and the deepest overlap (MuJoCo,
kinematic playback); the validate stage's ``self_collision_pct`` (simulated) and whether it
fell; keypoint error and limb-direction error (the family's cost in tracking); the hard
constraints (converged, ``max_violation`` of ground / velocity / self-collision, velocity
violations, frames under the floor). ``--stress``: the clips of the stress set
(``benchmarks/stress_set.py``) instead of the shipped ones. ``--workers N``: a third run per
clip, the family on with ``workers: N``, and its mean and largest joint difference to the
one-process run (rad). JSON: ``benchmarks/selfcollision_bench.json`` (the committed runs:
that file for the shipped clips, ``selfcollision_bench_stress.json`` for ``--stress``,
``selfcollision_bench_workers.json`` for ``--clips 131_01 01_01 --workers 2 --no-validate``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import numpy as np  # noqa: E402
from retarget_bench import CLIPS, load_clip  # noqa: E402


def run_stage(stage, item_dir: Path, out: Path, **params) -> dict:  # noqa: ANN001, ANN003
    from runner.stage import Inputs

    out.mkdir(parents=True)
    stage().run(Inputs(item="c", paths={"c": item_dir}, root=ROOT), stage.Params(**params), out)
    return json.loads((out / "metrics.json").read_text())


def run(robot: str, clip: str, motion, validate: bool, tmp: Path,  # noqa: ANN001
        workers: int = 1) -> list[dict]:  # fmt: skip
    from stages.motion import save_motion
    from stages.retarget.stage import RetargetStage
    from stages.validate.stage import ValidateStage

    src = tmp / f"{clip}_in"
    if not src.exists():
        save_motion(motion, src)
    rows = []
    runs = [(False, 1), (True, 1)] + ([(True, workers)] if workers > 1 else [])
    for on, n_workers in runs:
        tag = f"{robot}_{clip}_{'on' if on else 'off'}_{n_workers}"
        m = run_stage(RetargetStage, src, tmp / tag, robot=robot, self_collision=on,
                      workers=n_workers)  # fmt: skip
        v = (run_stage(ValidateStage, tmp / tag, tmp / f"{tag}_validate", mode="free",
                       controller="wbc", plots=False) if validate else {})  # fmt: skip
        rows.append({
            "clip": clip, "robot": robot, "self_collision": on, "workers": n_workers,
            "frames": m["frames"],
            "fps_cpu": m["frames"] / m["seconds"]["cpu"], "iterations": m["solver_iterations"],
            "converged": m["converged"], "max_violation": m["max_violation"],
            "self_collision_frames_pct": m["self_collision_frames_pct"],
            "self_collision_depth_max_m": m["self_collision_depth_max_m"],
            "self_collision_pairs_frames": m["self_collision_pairs_frames"],
            "validate_self_collision_pct": v.get("self_collision_pct"),
            "validate_fell": v.get("fell"),
            "validate_tracking_rmse_rad": v.get("tracking_rmse_rad"),
            "validate_self_collision_pairs_s": v.get("self_collision_pairs_s"),
            "keypoint_err_mean_m": m["keypoint_err_mean_m"],
            "limb_dir_err_deg": m["limb_dir_err_deg"],
            "velocity_violations": m["velocity_violations"],
            "penetration_frames_pct": m["penetration_frames_pct"],
        })  # fmt: skip
    for r in rows[1:]:
        r["fps_ratio_to_off"] = r["fps_cpu"] / rows[0]["fps_cpu"]
    if workers > 1:
        one, more = (_joints(tmp / f"{robot}_{clip}_on_{n}") for n in (1, workers))
        rows[2]["joint_diff_to_one_worker_rad"] = {
            "mean": float(np.abs(more - one).mean()),
            "max": float(np.abs(more - one).max()),
        }
    return rows


def _joints(out: Path) -> np.ndarray:
    """(T, n) joint angles of a retarget output folder, rad."""
    from stages.trajectory import load_trajectory

    return load_trajectory(out).qpos[:, 7:]


def _clips(stress: bool, names: list[str] | None, max_seconds: float | None) -> dict:
    """name -> motion: the shipped clips or the stress set, ``names`` of them, cut."""
    if stress:
        from stress_set import stress_set

        every = stress_set(load_clip)
    else:
        every = dict.fromkeys(CLIPS)
    unknown = sorted(set(names or ()) - set(every))
    if unknown:
        sys.exit(f"error: --clips: unknown {', '.join(unknown)}; one of {', '.join(every)}")
    out = {}
    for name in names or list(every):
        m = every[name] if stress else load_clip(name, None)
        if max_seconds:
            n = int(max_seconds * m.fps) + 1
            m = m.replace(root_pos=m.root_pos[:n], rotations=m.rotations[:n])
        out[name] = m
    return out


def table(rows: list[dict]) -> str:
    head = ("clip", "robot", "self_collision", "frames", "cpu fps", "ratio", "iter.", "converged",
            "self-coll % (kin.)", "depth mm", "validate self-coll %", "fell", "kp err cm",
            "limb err deg", "max viol. ground / vel. / self mm", "vel viol", "pen %")  # fmt: skip
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        mv = r["max_violation"]
        vs = r["validate_self_collision_pct"]
        out.append("| " + " | ".join([
            r["clip"], r["robot"],
            ("on" if r["self_collision"] else "off") + (f", workers {r['workers']}"
                                                        if r.get("workers", 1) > 1 else ""),
            str(r["frames"]),
            f"{r['fps_cpu']:.0f}", f"{r['fps_ratio_to_off']:.2f}" if "fps_ratio_to_off" in r else "",
            str(r["iterations"]), str(r["converged"]), f"{r['self_collision_frames_pct']:.1f}",
            f"{1e3 * r['self_collision_depth_max_m']:.1f}", "-" if vs is None else f"{vs:.1f}",
            "-" if r["validate_fell"] is None else str(r["validate_fell"]),
            f"{100 * r['keypoint_err_mean_m']:.2f}", f"{r['limb_dir_err_deg']['overall']:.2f}",
            f"{1e3 * mv['ground_m']:.2f} / {mv['velocity_ratio']:.4f} / {1e3 * mv['self_collision_m']:.2f}",
            str(r["velocity_violations"]), f"{r['penetration_frames_pct']:.1f}",
        ]) + " |")  # fmt: skip
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["qinglong", "unitree_g1"])
    ap.add_argument(
        "--clips",
        nargs="+",
        default=None,
        help="names among the shipped clips (default all) or, with --stress, the stress set's",
    )
    ap.add_argument(
        "--stress", action="store_true", help="the stress set instead of the shipped clips"
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=1,
        help="> 1: also the family on with this many workers, and its difference to one",
    )
    ap.add_argument("--max-seconds", type=float, default=None)
    ap.add_argument("--no-validate", dest="validate", action="store_false")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "selfcollision_bench.json")
    ap.add_argument(
        "--merge",
        nargs="+",
        type=Path,
        default=None,
        help="no runs: the table of these JSON files (e.g. one per robot, run at once)",
    )
    args = ap.parse_args()
    rows: list[dict] = []
    if args.merge:
        for path in args.merge:
            rows += json.loads(path.read_text())
    else:
        clips = _clips(args.stress, args.clips, args.max_seconds)
        with tempfile.TemporaryDirectory() as tmp:
            for clip, motion in clips.items():
                for robot in args.robots:
                    new = run(robot, clip, motion, args.validate, Path(tmp), args.workers)
                    rows += new
                    print("\n".join(table(new).splitlines()[2:]), flush=True)
    print("\n" + table(rows))
    on = [r for r in rows if r["self_collision"] and r.get("workers", 1) == 1]
    ratios = sorted(r["fps_ratio_to_off"] for r in on)
    print(
        f"self_collision_frames_pct == 0: {sum(r['self_collision_frames_pct'] == 0 for r in on)} of {len(on)}"
    )
    checked = [r for r in on if r["validate_self_collision_pct"] is not None]
    if checked:
        print(f"validate self_collision_pct < 5: "
              f"{sum(r['validate_self_collision_pct'] < 5 for r in checked)} of {len(checked)}")  # fmt: skip
    print(f"converged: {sum(r['converged'] for r in on)} of {len(on)}; cpu fps ratio on / off: "
          f"median {ratios[len(ratios) // 2]:.2f}, range {ratios[0]:.2f}-{ratios[-1]:.2f}")  # fmt: skip
    for r in rows:
        if "joint_diff_to_one_worker_rad" in r:
            d = r["joint_diff_to_one_worker_rad"]
            print(
                f"{r['clip']} {r['robot']} workers {r['workers']} vs 1 (family on): joint "
                f"difference mean {d['mean']:.4f} rad, max {d['max']:.3f} rad"
            )
    args.json.write_text(json.dumps(rows, indent=1, default=float) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
