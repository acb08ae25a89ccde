"""A clip's data for the 3D player and its plots, as ``clips/<item>.data.js``.

One ``MF.clip({...})`` call (a ``<script src>`` works from ``file://``, fetch does not) with
the human skeleton and every robot's trajectory on one time grid (the first robot's fps),
the stance schedule when the trajectory has one, and, where a validation stage simulated
the clip, the simulated robot and its foot contacts. Arrays are int16 little-endian in
base64 with a ``scale`` (value = int / scale): positions in mm (+-32 m), angles in 1e-4 rad
(2e-4 or 1e-3 rad when larger than 3.2 or 6.5 rad), quaternions in 1/32767, which halves
the float32 size at a resolution far below what a screen shows.
"""

from __future__ import annotations

import base64
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stages.motion.motion import MOTION_FILE
from stages.trajectory import TRAJECTORY_FILE, load_trajectory

DATA_FORMAT = "2"  # bump when the data file's layout changes
SIM_LOG = "sim_log.npz"  # written by the validate stage (docs/validation.md)
LANE_M = 1.3  # spacing of the figures in the player, m, across the clip's direction of travel
PLOT_JOINTS = 6  # joints per robot in the plots: those that move most in the clip


@dataclass(frozen=True)
class RobotTrack:
    """One robot column of a clip: its trajectory stage and the stages simulating it."""

    label: str
    anchor: str
    robot: str
    trajectory_stage: str
    sim_stages: tuple[tuple[str, str], ...]  # (stage, mode) with a sim_log.npz for the item


def q16(values: np.ndarray, scale: float) -> dict[str, Any]:
    v = np.rint(np.asarray(values, np.float64) * scale)
    if np.abs(v).max(initial=0) > 32767:
        raise ValueError(
            f"values up to {np.abs(values).max():.3g} do not fit int16 at scale {scale:g}"
        )
    return {
        "scale": scale,
        "shape": list(v.shape),
        "b64": base64.b64encode(v.astype("<i2").tobytes()).decode(),
    }


def angles16(values: np.ndarray) -> dict[str, Any]:
    peak = float(np.abs(values).max(initial=0))
    return q16(values, 1e4 if peak < 3.2 else 5e3 if peak < 6.5 else 1e3)


def write_clip_data(
    path: Path, item: str, tracks: list[RobotTrack], human_dir: Path | None, ctx_dir
) -> dict:
    """Write the data file (unless its inputs are unchanged since it was written); return
    what the page needs to know (robots, frames, fps)."""
    sources = [ctx_dir(t.trajectory_stage, item) / TRAJECTORY_FILE for t in tracks]
    sources += [ctx_dir(s, item) / SIM_LOG for t in tracks for s, _ in t.sim_stages]
    sources += [human_dir / MOTION_FILE] if human_dir is not None else []
    stamp = _stamp(sources, tracks)
    facts_file = path.with_name(f".{path.name}.json")
    if path.is_file() and facts_file.is_file():
        old = json.loads(facts_file.read_text())
        if old.get("stamp") == stamp:
            return old["facts"]
    trajs = [load_trajectory(ctx_dir(t.trajectory_stage, item) / TRAJECTORY_FILE) for t in tracks]
    fps = trajs[0].fps
    n = max(t.n_frames for t in trajs)
    times = np.arange(n) / fps
    figures: list[dict[str, Any]] = []
    travel = _travel_direction(trajs[0].qpos[:, :2])
    across = np.array([-travel[1], travel[0]])  # lanes side by side, seen from the front
    lane = 0
    human = _human(human_dir / MOTION_FILE, times) if human_dir is not None else None
    if human is not None:
        human["lane_xy_m"] = [0.0, 0.0]
        lane = 1
    for track, traj in zip(tracks, trajs):
        q = _pad(traj.qpos, n)
        base0 = q[0, :2].copy()
        entry: dict[str, Any] = {
            "label": track.label,
            "anchor": track.anchor,
            "robot": track.robot,
            "stage": track.trajectory_stage,
            "joint_names": list(traj.joint_names),
            "frames": traj.n_frames,
            "origin_xy_m": base0.tolist(),
            "lane_xy_m": (LANE_M * lane * across).round(4).tolist(),
            "base_pos_m": q16(q[:, :3] - [*base0, 0.0], 1e3),
            "base_quat": q16(q[:, 3:7], 32767),
            "joints_rad": angles16(q[:, 7:]),
            "plot_joints": _moving_joints(traj.joints_rad, traj.joint_names),
            "sims": [],
        }
        if traj.contacts is not None:  # the stance schedule the trajectory was made for
            entry["contacts"] = q16(_pad(traj.contacts.astype(np.int8), n), 1)
            entry["foot_names"] = list(traj.foot_names)
        for stage, mode in track.sim_stages:
            sim = _sim(ctx_dir(stage, item) / SIM_LOG, times, traj.joint_names, base0)
            if sim is not None:
                entry["sims"].append({"stage": stage, "mode": mode, **sim})
        figures.append(entry)
        lane += 1
    data = {
        "item": item,
        "fps": fps,
        "frames": n,
        "travel_xy": travel.round(4).tolist(),
        "human": human,
        "robots": figures,
    }
    facts = {"fps": fps, "frames": n, "robots": sorted({t.robot for t in tracks})}
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(f"MF.clip({json.dumps(data, separators=(',', ':'))});\n")
    tmp.replace(path)
    facts_file.write_text(json.dumps({"stamp": stamp, "facts": facts}))
    return facts


def _stamp(sources: list[Path], tracks: list[RobotTrack]) -> str:
    """What the data file was made from: the inputs' paths, sizes and times (cache entries
    never change in place), the tracks and this format."""
    parts = [DATA_FORMAT, repr(tracks)]
    for p in sources:
        st = p.resolve().stat() if p.exists() else None
        parts.append(f"{p.resolve()}:{st.st_size}:{st.st_mtime_ns}" if st else f"{p}:missing")
    return hashlib.sha256("|".join(parts).encode()).hexdigest()


def _travel_direction(base_xy: np.ndarray) -> np.ndarray:
    """Unit xy direction of the clip's overall travel; +x (the motion artifact's forward) when
    it stays within half a metre of its start."""
    d = base_xy[-1] - base_xy[0]
    far = np.linalg.norm(base_xy - base_xy[0], axis=1)
    if far.max() > 0.5 and np.linalg.norm(d) < 0.25 * far.max():  # out and back: the far point
        d = base_xy[int(far.argmax())] - base_xy[0]
    length = float(np.linalg.norm(d))
    return d / length if far.max() > 0.5 and length > 0 else np.array([1.0, 0.0])


def _pad(q: np.ndarray, n: int) -> np.ndarray:
    """A trajectory held at its last frame up to ``n`` frames (robots of one clip may differ by one)."""
    return q if len(q) >= n else np.vstack([q, np.repeat(q[-1:], n - len(q), axis=0)])


def _human(path: Path, times: np.ndarray) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as d:
        if "positions" not in d:
            return None
        pos, fps = d["positions"], float(d["fps"])
        names, parents = [str(x) for x in d["joint_names"]], d["parents"].astype(int).tolist()
    idx = np.clip(np.rint(times * fps).astype(int), 0, len(pos) - 1)
    p = pos[idx].astype(np.float64)
    p[:, :, :2] -= p[0, 0, :2]  # start over the origin of its lane
    p[:, :, 2] -= p[:, :, 2].min()  # lowest point of the clip on the floor
    return {"joint_names": names, "parents": parents, "positions_m": q16(p, 1e3)}


def _sim(
    path: Path, times: np.ndarray, joint_names: tuple[str, ...], base0: np.ndarray
) -> dict[str, Any] | None:
    """The simulated robot sampled on the clip's grid, up to where the simulation stopped."""
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as d:
        t, names = d["t_s"], [str(x) for x in d["joint_names"]]
        if [n for n in joint_names if n not in names]:
            return None
        cols = [names.index(n) for n in joint_names]
        keep = times <= t[-1] + 1e-9
        idx = np.clip(np.searchsorted(t, times[keep]), 0, len(t) - 1)
        base = d["base_pos_m"][idx] - [*base0, 0.0]
        out = {
            "frames": int(keep.sum()),
            "base_pos_m": q16(base, 1e3),
            "base_quat": q16(d["base_quat_wxyz"][idx], 32767),
            "joints_rad": angles16(d["joints_rad"][idx][:, cols]),
        }
        if "foot_contact" in d:
            out["foot_contact"] = q16(d["foot_contact"][idx].astype(np.int8), 1)
    return out


def _moving_joints(joints: np.ndarray, names: tuple[str, ...]) -> list[int]:
    span = joints.max(axis=0) - joints.min(axis=0)
    return sorted(np.argsort(-span)[:PLOT_JOINTS].tolist())
