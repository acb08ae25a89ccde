"""Peer benchmark: holosoma-retargeting (Amazon FAR's OmniRetarget implementation) onto G1,
scored by our metrics beside our whole-trajectory retarget and the mink baseline.

    python benchmarks/holosoma_bench.py                        # every shipped clip, first 2 s
    python benchmarks/holosoma_bench.py --seconds 0 --clips goose_step --json out.json  # whole clip

The peer runs in its own virtual environment (``$MOTIONFORGE_CACHE`` or
``~/.cache/motionforge``, folder ``holosoma-venv``), created on first use with
``holosoma-retargeting==0.1.0``, ``mujoco==3.3.7`` (with mujoco >= 3.12, which pip picks by
default, it silently optimises only the floating base: a joint-type test fails on numpy
integers) and the CPU torch wheel when pip can find one (else the default wheel). If it
cannot be set up, the script prints why (the failing command and its last output lines)
and exits 2; a clip the peer fails on is reported (why, in the table and the JSON) and the
other clips are still scored.

Input: our ingest of each clip, resampled to 30 fps (the peer assumes 30), written in the
peer's ``lafan`` layout: (T, 22, 3) joint positions in its y-up convention (our world
positions with y and z swapped, which its ``transform_y_up_to_z_up`` swaps back), joints in
its ``LAFAN_DEMO_JOINTS`` order. Limb joints are our skeleton roles; the spine joints, which
no role names, are placed along the pelvis -> mid-shoulder line at LAFAN's proportions
(``SPINE_FRACTIONS``). The peer runs as shipped: task ``robot_only``, its fixed human scale
(1.27 / 1.7), its own G1 model; its output qpos is mapped onto our G1 by joint name.

Scores: the same ``trajectory_metrics`` on the same human (fidelity: limb directions, foot
lift; self-collision; floor penetration; joint limits and speed; jerk). The keypoint error
is against OUR scaled targets, which the peer does not track (it has its own scale), so it
is printed for ours and mink only.

Why excerpts: the peer solves a new cvxpy/Clarabel problem per SQP iteration, ~10 per frame
(50 on the first): ~1.2 output frames/s on a quiet core (issue 14), 0.04-0.27 measured here on
the shared 2-core machine (4-26 min per 61-frame excerpt). The six shipped clips are 2748
frames at 30 fps: 38 min of one quiet core, 3-19 h here. So the default is the first 2 s of
every clip (``--seconds 0``: whole clips, for a machine that has the hours).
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

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from retarget_bench import CLIPS, load_clip  # noqa: E402

VENV = Path(os.environ.get("MOTIONFORGE_CACHE", Path.home() / ".cache" / "motionforge")) / (
    "holosoma-venv"
)
RUNS = VENV.parent / "holosoma-runs"  # the peer's outputs, per input hash
PEER = "holosoma-retargeting==0.1.0"
PINS = ("mujoco==3.3.7",)
TORCH_CPU = "torch==2.13.0+cpu"  # the CPU wheel, when an index or find-links has it

#: The peer's lafan joint order (holosoma_retargeting.config_types.data_type.LAFAN_DEMO_JOINTS).
LAFAN_JOINTS = (
    "Hips", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "LeftUpLeg", "LeftLeg",
    "LeftFoot", "LeftToeBase", "Spine", "Spine1", "Spine2", "Neck", "Head", "RightShoulder",
    "RightArm", "RightForeArm", "RightHand", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
)  # fmt: skip
#: lafan joint -> our skeleton role (``mapping.human_points`` keys; pelvis = mid-hips).
ROLE_OF = {
    "Hips": "pelvis", "Head": "head",
    **{f"{S}{j}": f"{s}_{r}" for S, s in (("Left", "l"), ("Right", "r"))
       for j, r in (("UpLeg", "hip"), ("Leg", "knee"), ("Foot", "ankle"), ("ToeBase", "toe"),
                    ("Arm", "shoulder"), ("ForeArm", "elbow"), ("Hand", "wrist"))},
}  # fmt: skip
#: Spine joints as fractions of the pelvis -> mid-shoulder segment (LAFAN's proportions).
SPINE_FRACTIONS = {"Spine": 0.2, "Spine1": 0.4, "Spine2": 0.65, "Neck": 1.05}
#: The clavicle joints halfway from mid-shoulders to each shoulder.
CLAVICLE_FRACTION = 0.5

WORKER = r"""
import json, sys, time
from pathlib import Path
import holosoma_retargeting, mujoco
pkg = Path(holosoma_retargeting.__file__).parent
import os; os.chdir(pkg)  # the peer's model paths are relative to its package folder
from holosoma_retargeting.examples.robot_retarget import main
from holosoma_retargeting.config_types.retargeting import RetargetingConfig
args = json.loads(sys.argv[1])
m = mujoco.MjModel.from_xml_path(str(pkg / "models/g1/g1_29dof.xml"))
names = [m.joint(j).name for j in range(m.njnt) if m.jnt_type[j] != 0]
adr = [int(m.jnt_qposadr[j]) for j in range(m.njnt) if m.jnt_type[j] != 0]
out = {"mujoco": mujoco.__version__, "joint_names": names, "qpos_adr": adr, "seconds": {}}
for task in args["tasks"]:
    cfg = RetargetingConfig(task_type="robot_only", robot="g1", data_format="lafan",
                            task_name=task, data_path=Path(args["data"]), save_dir=Path(args["out"]))
    t0 = time.perf_counter()
    main(cfg)
    out["seconds"][task] = time.perf_counter() - t0
print("HOLOSOMA_RESULT " + json.dumps(out))
"""


class PeerUnavailable(RuntimeError):
    """The peer's venv could not be set up or the peer failed to run (message: why)."""


def _run(cmd: list[str], what: str, timeout: float | None = None) -> str:
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if res.returncode != 0:
        tail = "\n".join((res.stdout + res.stderr).strip().splitlines()[-12:])
        raise PeerUnavailable(f"{what} failed (exit {res.returncode}): {' '.join(cmd)}\n{tail}")
    return res.stdout


def venv_python() -> Path:
    """The venv's python with the peer importable and mujoco 3.3.7; set up when missing."""
    py = VENV / "bin" / "python"
    probe = "import holosoma_retargeting, mujoco; print(mujoco.__version__)"
    if py.is_file():
        res = subprocess.run([str(py), "-c", probe], capture_output=True, text=True)
        if res.returncode == 0 and res.stdout.strip() == PINS[0].split("==")[1]:
            return py
    print(f"setting up {VENV} ({PEER}, {', '.join(PINS)}, torch) ...", flush=True)
    _run([sys.executable, "-m", "venv", str(VENV)], "creating the venv")
    pip = [str(py), "-m", "pip", "install", "-q"]
    try:
        _run([*pip, TORCH_CPU], "installing the CPU torch wheel", timeout=1800)
    except PeerUnavailable as exc:
        print(f"no CPU torch wheel ({str(exc).splitlines()[0]}); the default wheel is larger")
    _run([*pip, PEER, *PINS], f"installing {PEER}", timeout=3600)
    res = subprocess.run([str(py), "-c", probe], capture_output=True, text=True)
    if res.returncode != 0 or res.stdout.strip() != PINS[0].split("==")[1]:
        raise PeerUnavailable(f"{VENV}: after install, `{probe}` gave {res.stdout}{res.stderr}")
    return py


def lafan_layout(motion, fps: float = 30.0) -> np.ndarray:
    """(T, 22, 3) the motion's joints in the peer's lafan layout (y-up convention), at ``fps``."""
    from stages.motion.skeleton import RETARGET_ROLES, map_skeleton
    from stages.retarget.mapping import human_points, resample_positions

    smap = map_skeleton(motion.joint_names, required=RETARGET_ROLES)
    pts = human_points(smap, resample_positions(motion.positions(), motion.fps, fps))
    pelvis, chest = pts["pelvis"], pts["chest"]
    out = {j: pts[r] for j, r in ROLE_OF.items()}
    out.update({j: pelvis + f * (chest - pelvis) for j, f in SPINE_FRACTIONS.items()})
    for S, s in (("Left", "l"), ("Right", "r")):
        out[f"{S}Shoulder"] = chest + CLAVICLE_FRACTION * (pts[f"{s}_shoulder"] - chest)
    z_up = np.stack([out[j] for j in LAFAN_JOINTS], axis=1)
    return z_up[..., [0, 2, 1]]


def run_peer(py: Path, clips: dict[str, object], seconds_cap: float) -> dict[str, dict]:
    """Run the peer on every clip; clip -> {qpos (T, 36) in its MuJoCo order, seconds, ...},
    or {"error": why} for a clip the peer failed on (or ran past ``seconds_cap`` on).

    Each clip's result is kept under ``RUNS`` keyed by a hash of the peer's input and
    version, so rescoring (our metrics changed) does not re-run a peer at ~1 frame/s.
    """
    import hashlib

    layouts = {name: lafan_layout(motion) for name, motion in clips.items()}
    keys = {name: hashlib.sha1(PEER.encode() + PINS[0].encode() + a.tobytes()).hexdigest()[:16]
            for name, a in layouts.items()}  # fmt: skip
    todo = [name for name in clips if not (RUNS / f"{keys[name]}.npz").is_file()]
    errors: dict[str, str] = {}
    for name in todo:  # one peer process per clip: each result is kept as soon as it exists
        try:
            meta = _run_one(py, name, layouts[name], RUNS / f"{keys[name]}.npz", seconds_cap)
        except subprocess.TimeoutExpired as exc:
            errors[name] = f"the peer ran past --timeout {exc.timeout:.0f} s"
        except PeerUnavailable as exc:  # "<what> failed (exit n): <cmd>", then the output tail
            lines = str(exc).splitlines()
            errors[name] = lines[0].split(": ", 1)[0] + (f": {lines[-1]}" if len(lines) > 1 else "")
        if name in errors:
            print(f"holosoma: {name} failed: {errors[name]}", flush=True)
        else:
            print(f"holosoma: {name} done ({meta['seconds'][name]:.0f} s)", flush=True)
    runs = {name: np.load(RUNS / f"{keys[name]}.npz") for name in clips if name not in errors}
    out: dict[str, dict] = {name: {"error": why} for name, why in errors.items()}
    out.update({
        name: {"qpos": r["qpos"], "seconds": float(r["seconds"]),
               "joint_names": [str(j) for j in r["joint_names"]],
               "qpos_adr": [int(a) for a in r["qpos_adr"]], "mujoco": str(r["mujoco"]),
               "cached": name not in todo}
        for name, r in runs.items()
    })  # fmt: skip
    return out


def _run_one(py: Path, name: str, layout: np.ndarray, result: Path, seconds_cap: float) -> dict:
    """One peer process on one clip; its qpos and timing saved to ``result``; its metadata."""
    with tempfile.TemporaryDirectory() as tmp:
        data, out = Path(tmp, "data"), Path(tmp, "out")
        data.mkdir()
        np.save(data / f"{name}.npy", layout)
        arg = json.dumps({"tasks": [name], "data": str(data), "out": str(out)})
        stdout = _run([str(py), "-c", WORKER, arg], f"running holosoma-retargeting on {name}",
                      timeout=seconds_cap)  # fmt: skip
        line = next((x for x in stdout.splitlines() if x.startswith("HOLOSOMA_RESULT ")), None)
        if line is None:
            raise PeerUnavailable(f"{name}: the peer ran but printed no result line")
        meta = json.loads(line.split(" ", 1)[1])
        RUNS.mkdir(parents=True, exist_ok=True)
        part = result.with_name(f"{result.stem}.{os.getpid()}.part.npz")
        np.savez(part, qpos=np.load(out / f"{name}.npz")["qpos"], seconds=meta["seconds"][name],
                 joint_names=meta["joint_names"], qpos_adr=meta["qpos_adr"],
                 mujoco=meta["mujoco"])  # fmt: skip
        os.replace(part, result)  # never a half-written result in the cache
    return meta


def to_our_qpos(robot, peer: dict) -> np.ndarray:
    """Peer MuJoCo qpos (pos, quat wxyz, its joints) -> ours (pos, quat wxyz, config order)."""
    q = peer["qpos"]
    adr = dict(zip(peer["joint_names"], peer["qpos_adr"]))
    missing = [j for j in robot.joint_names if j not in adr]
    if missing:
        raise PeerUnavailable(f"the peer's G1 has no joints {missing}")
    joints = q[:, [adr[j] for j in robot.joint_names]]
    quat = q[:, 3:7] / np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
    return np.hstack([q[:, :3], quat, joints])


def score(robot, qpos, res, method: str, seconds: float) -> dict:
    from stages.retarget.metrics import trajectory_metrics

    n = min(len(qpos), len(res.qpos))
    row = trajectory_metrics(robot, qpos[:n], 30.0, res.targets.positions_m[:n], res.contact[:n],
                             res.targets.human_m[:n])  # fmt: skip
    row.update(method=method, fps_solved=n / max(seconds, 1e-9), frames=n)
    return row


COLUMNS = ("fps", "dir err", "up.arm L/R", "forearm L/R", "thigh L/R", "shin L/R", "trunk",
           "abd. off L/R", "lift", "self-coll %", "pen %", "lim viol", "vel viol", "jerk",
           "kp err cm")  # fmt: skip


def cells(row: dict) -> list[str]:
    d = row["limb_dir_err_deg"]
    ab = row["upper_arm_abduction_offset_deg"]
    lift = row["foot_lift_ratio"]
    return [
        f"{row['fps_solved']:.1f}",
        f"{d['overall']:.1f}",
        f"{d['left_upper_arm']:.1f}/{d['right_upper_arm']:.1f}",
        f"{d['left_forearm']:.1f}/{d['right_forearm']:.1f}",
        f"{d['left_thigh']:.1f}/{d['right_thigh']:.1f}",
        f"{d['left_shin']:.1f}/{d['right_shin']:.1f}",
        f"{d['trunk']:.1f}",
        "/".join("-" if ab[s] is None else f"{ab[s]:+.1f}" for s in ("left", "right")),
        "-" if lift is None else f"{lift:.2f}",
        f"{row['self_collision_frames_pct']:.0f}",
        f"{row['penetration_frames_pct']:.1f}",
        str(row["limit_violations"]),
        str(row["velocity_violations"]),
        f"{row['jerk_mean']:.0f}",
        "n/a" if row["method"] == "holosoma" else f"{100 * row['keypoint_err_mean_m']:.1f}",
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", nargs="+", default=list(CLIPS), choices=list(CLIPS))
    ap.add_argument("--seconds", type=float, default=2.0,
                    help="first seconds of each clip (0: the whole clip)")  # fmt: skip
    ap.add_argument("--timeout", type=float, default=3600.0, help="peer run cap per clip, s")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "holosoma_bench.json")
    args = ap.parse_args()

    from stages.retarget.baselines import start_joints
    from stages.retarget.mink_ik import retarget_mink
    from stages.retarget.solve import base_reference, retarget_nlp
    from stages.robot import load_robot

    robot = load_robot("unitree_g1")
    clips = {c: load_clip(c, args.seconds or None) for c in args.clips}
    try:
        py = venv_python()
        t0 = time.perf_counter()
        peer = run_peer(py, clips, args.timeout)
        fresh = [c for c, r in peer.items() if not r.get("cached", True)]
        print(f"holosoma: {len(fresh)} clips run ({time.perf_counter() - t0:.0f} s), "
              f"{len(peer) - len(fresh)} from {RUNS}", flush=True)  # fmt: skip
    except (PeerUnavailable, subprocess.TimeoutExpired) as exc:
        print(f"holosoma-retargeting cannot run here: {exc}", file=sys.stderr)
        return 2
    rows, failed = [], {c: r["error"] for c, r in peer.items() if "error" in r}
    for name, motion in clips.items():
        if name in failed:
            continue
        res = retarget_nlp(motion, robot, 30.0)
        q_ref, base = base_reference(robot, res.targets)
        mk = retarget_mink(
            robot, res.targets, np.concatenate([base[0], q_ref[0], start_joints(robot)])
        )
        for method, qpos, secs in (
            ("nlp", res.qpos, res.seconds["total"]),
            ("mink", mk.qpos, mk.seconds + res.seconds["map"]),
            ("holosoma", to_our_qpos(robot, peer[name]), peer[name]["seconds"]),
        ):
            row = score(robot, qpos, res, method, secs)
            row.update(clip=name, robot=robot.name)
            rows.append(row)
    head = ["clip", "method", *COLUMNS]
    print("\n| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        print(f"| {r['clip']} ({r['frames']} fr) | {r['method']} | " + " | ".join(cells(r)) + " |")
    for name, why in failed.items():
        print(f"| {name} | holosoma | cannot run: {why} |")
    ok = [r for r in peer.values() if "error" not in r]
    meta = {"seconds_per_clip": args.seconds, "peer": PEER,
            "peer_mujoco": ok[0]["mujoco"] if ok else None, "failed": failed, "rows": rows}  # fmt: skip
    args.json.write_text(json.dumps(meta, indent=1, default=float) + "\n")
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
