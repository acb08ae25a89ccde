"""The seed dissertation's experiments, one section each: the seed's number beside ours.

    OMP_NUM_THREADS=1 python benchmarks/seed_tables.py [--fast] [--json PATH]

Sections (seed section in brackets):
    fk          FK verification (2.5): seed "cm-level errors, a constant 0.03 m offset in Y for
                the lower limb" (its D-H formulas vs Blender). Ours: the D-H tables derived
                from the URDF vs Pinocchio, and Pinocchio vs MuJoCo, on random in-limit
                configurations.
    workspace   Workspace at 15 degree steps (2.7): seed "arms approximately spherical, legs
                approximately hemispherical with some unreachable regions". Ours: share of
                directions (from the limb's base) that are reached, over the whole sphere and
                the lower hemisphere, and the radial range.
    masses      Segment masses (Table 2): the seed's table as printed (sums to 139.99 % with
                bilateral segments twice) beside de Leva 1996 (ours, sums to 100 %).
    table3      R / tau / T sweep (Table 3) on the seed's grid, with the seed's absolute R and
                with R_ratio, on CMU 86_01 + 13_30 (the seed used its own Xsens recording).
    table4      Proposed features vs the raw-quaternion baseline (Table 4), same detector.
    table5      Gait cycles (Table 5): the seed's 14 cycles on its 6274-frame Xsens recording;
                ours on the CMU recordings.
    pd          The PD gains of 5.6 (seed Kp 0.5, Kd 0.3) vs the robot's configured gains,
                free-floating Qinglong in MuJoCo tracking the seed's arm wave.
    table7      Trajectory information (Table 7): each quantity the seed exported, ours
                computed from a Qinglong trajectory (the arm wave), with its range.

``--fast`` (the default test suite) runs each section on less: one labelled recording
(13_30), one grid row per threshold mode, 45 degree workspace steps, 1 s of simulation.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT / "datasets" / "cmu"
ARM_WAVE = ROOT / "datasets" / "keyframes" / "arm_wave_qinglong.yaml"
LIMB_CHAINS = {
    "left_arm": ("left_shoulder", "left_hand"),
    "right_arm": ("right_shoulder", "right_hand"),
    "left_leg": ("left_hip", "left_foot"),
    "right_leg": ("right_hip", "right_foot"),
}
SEED_TABLE3 = [  # R, tau, T, l, precision %, recall %
    (10000, 0.9, 300, 10, 52.38, 100.0),
    (60000, 0.9, 300, 10, 88.8, 100.0),
    (80000, 0.9, 300, 10, 76.92, 83.3),
    (60000, 0.8, 300, 10, 71.43, 83.3),
]
RATIO_FOR_SEED_R = {10000: 1.5, 60000: 2.0, 80000: 2.5}  # our scale-free R_ratio rows
SEED_TABLE5_S = [1.25, 4.58, 2.29, 1.871, 1.392, 2.025, 2.15, 1.623, 1.55, 1.246, 2.954,
                 1.6, 1.0, 0.571]  # fmt: skip


# ---------------------------------------------------------------- helpers


def _motion(item: str):
    from stages.ingest.asf_amc import read_amc, read_asf

    return read_amc(CMU / "asf_amc" / f"{item}.amc", read_asf(CMU / "asf_amc" / "86.asf"))


def _features(items: list[str]) -> dict[str, Any]:
    """item -> (Features, FeatureMatrix of each kind, motion provenance)."""
    from stages.feature_matrix import FeatureMatrix
    from stages.features.compute import compute_features

    out = {}
    for item in items:
        m = _motion(item)
        f = compute_features(m)
        info = dict(m.provenance)
        out[item] = {
            "features": f,
            "spatiotemporal": FeatureMatrix(f.fps, f.vector, f.columns, info),
            "quaternion": FeatureMatrix(f.fps, f.quaternions, f.quaternion_columns, info),
        }
    return out


def _score(feats: dict[str, Any], kind: str, params) -> dict[str, Any]:
    """Pooled A / Q / M, precision, recall, frame accuracy of one setting over the items."""
    from stages.labels import read_labels
    from stages.segment.sweep import labelled_clip, score_setting

    labels = read_labels(CMU / "labels.csv")
    clips = {i: labelled_clip(d[kind], labels[i], 120.0, None) for i, d in feats.items()}
    res = score_setting(clips, params, 0.5)
    return {
        "A": res.A, "Q": res.Q, "M": res.M, "precision": res.precision, "recall": res.recall,
        "frame_accuracy": res.frame_accuracy,
        "per_item": {i: f"{m.correct}/{m.detected}/{m.manual}" for i, (m, _) in res.items.items()},
    }  # fmt: skip


# ---------------------------------------------------------------- sections


def fk(fast: bool) -> dict[str, Any]:
    from stages.robot import load_robot
    from stages.robot.check import pinocchio_vs_mujoco, random_configurations
    from stages.robot.dh import derive_dh, dh_forward
    from stages.robot.kinematics import kinematics

    robot = load_robot("qinglong")
    kin = kinematics(robot)
    n = 20 if fast else 200
    rng = np.random.default_rng(0)
    lim = robot.limits
    q = rng.uniform(lim.lower_rad, lim.upper_rad, size=(n, robot.n_joints))
    rows = {}
    for limb, (base, end) in LIMB_CHAINS.items():
        chain = derive_dh(robot, base, end)
        idx = [robot.joint_index(r.joint) for r in chain.rows]
        m = robot.pin_model
        jb = m.frames[m.getFrameId(chain.base_body)].parentJoint
        kp = robot.keypoints[end]
        T = dh_forward(chain, q[:, idx])
        err = 0.0
        for t in range(n):
            data = kin.forward(kin.q(q[t]))
            rel = data.oMi[jb].inverse() * data.oMi[kp.joint_id]
            err = max(err, float(np.abs(T[t, :3, 3] - rel.act(kp.offset_m)).max()))
        rows[limb] = err
    pm_pos, _, n_bodies = pinocchio_vs_mujoco(robot, *random_configurations(robot, n, 0))
    return {
        "seed": "D-H formulas vs Blender: cm-level errors; lower limb a constant 0.03 m in Y",
        "ours": {
            "dh_vs_pinocchio_max_m": rows,
            "pinocchio_vs_mujoco_max_m": pm_pos,
            "bodies_compared": n_bodies,
            "configurations": n,
        },  # fmt: skip
        "note": "our D-H tables are derived from the URDF, so they agree to rounding; the"
        " seed's 0.03 m offset came from hand-measured geometry (its 'outermost point').",
    }


def workspace(fast: bool) -> dict[str, Any]:
    from stages.robot import load_robot
    from stages.robot.workspace import sample_limb

    robot = load_robot("qinglong")
    step = 45.0 if fast else 15.0
    out = {}
    for limb in robot.config.workspace:
        ws = sample_limb(robot, limb, step_deg=step, max_sample=100_000)
        p = ws.sample_m.astype(float)
        origin = np.zeros(3)  # the limb's base keypoint frame
        r = np.linalg.norm(p - origin, axis=1)
        u = (p - origin) / np.maximum(r[:, None], 1e-9)
        # direction coverage on a 10 x 20 (polar x azimuth) grid of equal-area bands
        pol = np.clip(((u[:, 2] + 1) / 2 * 10).astype(int), 0, 9)  # cos(polar) bands
        az = np.clip(((np.arctan2(u[:, 1], u[:, 0]) + np.pi) / (2 * np.pi) * 20).astype(int), 0, 19)
        grid = np.zeros((10, 20), dtype=bool)
        grid[pol, az] = True
        out[limb] = {
            "joints": len(ws.joints), "points": ws.n_points, "step_deg": step,
            "sphere_coverage": float(grid.mean()), "lower_hemisphere_coverage": float(grid[:5].mean()),
            "upper_hemisphere_coverage": float(grid[5:].mean()),
            "radius_m": [float(r.min()), float(r.max())], "volume_m3": ws.volume_m3,
        }  # fmt: skip
    return {
        "seed": "upper limbs approximately spherical; lower limbs approximately hemispherical"
        " with some unreachable regions (15 degree steps)",
        "ours": out,
        "note": "coverage = share of equal-area direction cells (from the limb's base"
        " keypoint) holding a reachable end point; 'hemispherical' = lower hemisphere covered,"
        " upper nearly empty.",
    }


def _per_segment(table: str) -> dict[str, float]:
    """Segment -> printed mass % (one side of a bilateral segment)."""
    from stages.features.mass_tables import MASS_TABLES

    return {s.name.removeprefix("l_").removeprefix("r_"): s.mass_pct for s in MASS_TABLES[table]}


def masses(fast: bool) -> dict[str, Any]:
    from stages.features.mass_tables import MASS_TABLES

    def total(table: str) -> float:
        return round(sum(s.mass_pct for s in MASS_TABLES[table]), 2)

    return {
        "seed": {"percent_one_side": _per_segment("seed_table2"), "sum_percent": total("seed_table2")},
        "ours": {"de_leva_1996_percent_one_side": _per_segment("de_leva_1996"),
                 "sum_percent": total("de_leva_1996")},
        "note": "the seed's upper arm 22.43 % is an order of magnitude above any published"
        " table; `mass_table: seed_table2` uses it normalised to 100 % (with a warning).",
    }  # fmt: skip


def table3(fast: bool, feats: dict[str, Any]) -> dict[str, Any]:
    from stages.segment.params import SegmentParams

    grid = SEED_TABLE3[1:2] if fast else SEED_TABLE3
    rows = []
    for r, tau, t, l, sp, sr in grid:
        common = {"tau": tau, "T": t, "k": t, "l": l, "plot": False}
        absolute = _score(
            feats,
            "spatiotemporal",
            SegmentParams(
                threshold="absolute", R=float(r), direction="forward", standardize=False, **common
            ),
        )
        ratio = _score(feats, "spatiotemporal", SegmentParams(
            threshold="ratio", R_ratio=RATIO_FOR_SEED_R[r], **common))  # fmt: skip
        rows.append({
            "R": r, "tau": tau, "T": t, "l": l, "seed_precision": sp, "seed_recall": sr,
            "ours_absolute_R": absolute, "R_ratio": RATIO_FOR_SEED_R[r], "ours_R_ratio": ratio,
        })  # fmt: skip
    default = _score(feats, "spatiotemporal", SegmentParams(plot=False))
    return {
        "seed": "its Xsens recording (6274 frames, 8 actions); R = 60000 best: P 88.8 %, R 100 %",
        "ours": {"rows": rows, "default_chi2": default, "items": sorted(feats)},
        "note": "ours on CMU 86_01 + 13_30, k = T as the seed; 'absolute R' is the seed's rule"
        " exactly (forward pass, unscaled features); the R_ratio rows use the scale-free rule"
        " (both directions, standardised) with R_ratio 1.5 / 2 / 2.5 in the places of R"
        " 10000 / 60000 / 80000.",
    }


def table4(fast: bool, feats: dict[str, Any]) -> dict[str, Any]:
    from stages.segment.params import SegmentParams

    p = SegmentParams(plot=False)
    return {
        "seed": {"baseline [15]": {"A": 8, "Q": 10, "M": 12, "precision": 0.8, "recall": 0.667},
                 "proposed": {"A": 12, "Q": 14, "M": 12, "precision": 0.888, "recall": 1.0}},
        "ours": {"baseline (raw quaternions)": _score(feats, "quaternion", p.model_copy(
                     update={"features": "quaternion"})),
                 "proposed (69-dim)": _score(feats, "spatiotemporal", p)},
        "note": f"same detector (defaults: {p.threshold}, quantile {p.quantile}, window"
        f" {p.window_s} s, model {p.model_s} s, both directions) on CMU {', '.join(sorted(feats))}.",
    }  # fmt: skip


def table5(fast: bool, feats: dict[str, Any]) -> dict[str, Any]:
    ours = {}
    for item, d in feats.items():
        cycles = d["features"].cycles
        ours[item] = {
            "cycles": len(cycles),
            "duration_s": [round(c.duration_s, 3) for c in cycles],
            "seconds": round(len(d["features"].vector) / d["features"].fps, 2),
        }
    return {
        "seed": {"cycles": 14, "duration_s": SEED_TABLE5_S, "frames": 6274},
        "ours": ours,
        "note": "ours count alternating-foot cycles (walking, jogging) only; the seed's 14"
        " 'cycles' span 0.57-4.58 s over every action of its recording (squats, kicks, jumps"
        " included), which is closer to a segmentation than to gait cycles.",
    }


def _arm_wave():
    """The keyframes stage's arm wave on Qinglong (folder, trajectory), made once."""
    from runner.stage import Inputs
    from stages.keyframes.stage import KeyframesStage
    from stages.trajectory import load_trajectory

    d = WORK / "arm_wave"
    if (d / "trajectory.npz").exists():
        return d, load_trajectory(d)
    d.mkdir(parents=True)
    p = KeyframesStage.Params(file=str(ARM_WAVE), plot=False)
    KeyframesStage().run(Inputs(item="arm_wave", paths={}, root=ROOT), p, d)
    return d, load_trajectory(d)


def pd(fast: bool) -> dict[str, Any]:
    from runner.stage import Inputs
    from stages.validate.stage import ValidateStage

    folder, _ = _arm_wave()
    out = {}
    for mode in ("fixed", "free"):
        for gains in ("seed", "config"):
            d = WORK / f"validate_{mode}_{gains}"
            d.mkdir()
            p = ValidateStage.Params(mode=mode, gains=gains, plots=False,
                                     duration_s=1.0 if fast else None)  # fmt: skip
            ValidateStage().run(
                Inputs(item="arm_wave", paths={"arm_wave": folder}, root=ROOT), p, d
            )
            m = json.loads((d / "metrics.json").read_text())
            keys = ("fell", "fall_time_s", "tracking_rmse_rad", "tracking_max_abs_err_rad",
                    "simulated_s")  # fmt: skip
            out[f"{mode} base, {gains} gains"] = {k: m.get(k) for k in keys}
    return {
        "seed": "Kp 0.5, Kd 0.3 in Webots: the robot reproduced the palm strike (it sat, so"
        " its base was supported; a vertical arm offset)",
        "ours": out,
        "note": "Qinglong (80 kg) tracking the seed's arm wave in MuJoCo. Fixed base = the"
        " seed's supported robot: joint tracking error with Kp 0.5 / Kd 0.3 vs the robot.yaml"
        " gains (raised to 4 x the gravity stiffness). Free base: whether joint PD alone keeps"
        " it standing (no balance controller in either case).",
    }


def table7(fast: bool) -> dict[str, Any]:
    from stages.robot import load_robot
    from stages.robot.kinematics import kinematics

    _, traj = _arm_wave()
    robot = load_robot(traj.robot)
    kin = kinematics(robot)
    dt = 1.0 / traj.fps
    frames = range(0, traj.n_frames, 4 if fast else 1)
    com, pos, rot = [], [], []
    for t in frames:
        qp = traj.qpos[t]
        q = kin.q(qp[7:], qp[:3], qp[3:7])
        com.append(kin.com(q))
        pose = kin.keypoints(q)
        pos.append(pose.positions_m)
        rot.append(pose.rotations)
    step = dt * (4 if fast else 1)
    com, pos, rot = np.array(com), np.array(pos), np.array(rot)
    names = list(robot.keypoint_names)

    def vel(x):
        return np.gradient(x, step, axis=0)

    def ang_vel(r):  # world angular velocity from successive rotations
        d = np.einsum("tij,tkj->tik", r[1:], r[:-1])
        angle = np.arccos(np.clip((np.trace(d, axis1=1, axis2=2) - 1) / 2, -1, 1))
        return angle / step

    def rng(x):
        n = np.linalg.norm(x, axis=-1) if x.ndim > 1 else x
        return [round(float(n.min()), 4), round(float(n.max()), 4)]

    pelvis = names.index("pelvis")
    feet = [names.index(k) for k in ("left_foot", "right_foot")]
    hands = [names.index(k) for k in ("left_hand", "right_hand")]
    ours = {
        "Torso: COM position (m, |p|)": rng(com),
        "Torso: COM velocity (m/s)": rng(vel(com)),
        "Torso: orientation (pelvis tilt, rad)": rng(np.arccos(np.clip(rot[:, pelvis, 2, 2], -1, 1))),
        "Torso: angular velocity (rad/s)": rng(ang_vel(rot[:, pelvis])),
        "Foot: position (m)": rng(pos[:, feet].reshape(-1, 3)),
        "Foot: velocity (m/s)": rng(vel(pos[:, feet]).reshape(-1, 3)),
        "Foot: acceleration (m/s^2)": rng(vel(vel(pos[:, feet])).reshape(-1, 3)),
        "Arm end: position (m)": rng(pos[:, hands].reshape(-1, 3)),
        "Arm end: velocity (m/s)": rng(vel(pos[:, hands]).reshape(-1, 3)),
        "Arm end: angular velocity (rad/s)": np.maximum.reduce(
            [np.array(rng(ang_vel(rot[:, h]))) for h in hands]).tolist(),
    }  # fmt: skip
    return {
        "seed": [
            "Torso: COM position, COM velocity, torso orientation, torso angular velocity",
            "Foot: position, velocity, acceleration",
            "Arm end: pose, velocity, angular velocity",
        ],  # fmt: skip
        "ours": ours,
        "note": "every quantity from trajectory.npz by Pinocchio FK (stages.robot.kinematics);"
        f" here the arm wave ({traj.n_frames} frames at {traj.fps:g} fps), [min, max] of the"
        " norm; retarget and validate write the same per clip (docs/metrics.md).",
    }


SECTIONS = {
    "fk": fk, "workspace": workspace, "masses": masses, "table3": table3, "table4": table4,
    "table5": table5, "pd": pd, "table7": table7,
}  # fmt: skip
WORK = Path(".")  # the run's scratch folder (set by main)


# ---------------------------------------------------------------- printing


def _print(name: str, section: dict[str, Any]) -> None:
    print(f"\n== {name} ({section['seconds']:.1f} s)")
    seed, ours = section["seed"], section["ours"]
    if name == "table3":
        print(f"{'R':>6} {'tau':>4} {'T':>4} {'l':>3} | seed P    R    | ours abs R: A/Q/M  P     R    "
              f"| R_ratio: A/Q/M  P     R     acc")  # fmt: skip
        for r in ours["rows"]:
            a, b = r["ours_absolute_R"], r["ours_R_ratio"]
            print(
                f"{r['R']:>6} {r['tau']:>4} {r['T']:>4} {r['l']:>3} | {r['seed_precision']:5.1f}"
                f" {r['seed_recall']:5.1f} | {a['A']}/{a['Q']}/{a['M']:<3} {a['precision']:.3f}"
                f" {a['recall']:.3f} | {r['R_ratio']:<4} {b['A']}/{b['Q']}/{b['M']:<3}"
                f" {b['precision']:.3f} {b['recall']:.3f} {b['frame_accuracy']:.3f}"
            )
        d = ours["default_chi2"]
        print(f"ours default (chi2): {d['A']}/{d['Q']}/{d['M']} P {d['precision']:.3f}"
              f" R {d['recall']:.3f} frame accuracy {d['frame_accuracy']:.3f}")  # fmt: skip
    else:
        print(f"seed: {json.dumps(seed)}")
        for k, v in ours.items() if isinstance(ours, dict) else [("ours", ours)]:
            print(f"ours {k}: {json.dumps(v)}")
    print(f"note: {section['note']}")


def _section(name: str, fast: bool, feats: Any, report: dict[str, Any]) -> Any:
    """Run, time, store and print one section; returns the (maybe computed) features."""
    t0 = time.perf_counter()
    if name in ("table3", "table4", "table5"):
        if feats is None:
            feats = _features(["13_30"] if fast else ["86_01", "13_30"])
        section = SECTIONS[name](fast, feats)
    else:
        section = SECTIONS[name](fast)
    section["seconds"] = time.perf_counter() - t0
    report[name] = section
    _print(name, section)
    return feats


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="less data per section (tests)")
    ap.add_argument("--only", nargs="*", default=None, help="sections to run")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)
    wanted = args.only or list(SECTIONS)
    unknown = sorted(set(wanted) - set(SECTIONS))
    if unknown:
        ap.error(f"unknown sections {unknown}; sections: {', '.join(SECTIONS)}")
    feats = None
    report: dict[str, Any] = {"fast": args.fast}
    global WORK
    with tempfile.TemporaryDirectory(prefix="seed_tables_") as tmp:
        WORK = Path(tmp)
        for name in wanted:
            feats = _section(name, args.fast, feats, report)
    if args.json:
        args.json.write_text(json.dumps(report, indent=1, default=float) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
