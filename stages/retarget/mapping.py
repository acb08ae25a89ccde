"""Human-to-robot keypoint mapping (seed 5.4): P_r = alpha P_h + beta, R_r = F_h R*.

Positions are mapped chain by chain, from the pelvis outwards: each robot keypoint is its
parent keypoint plus the human's segment vector scaled by that segment's alpha, plus an
optional offset beta (world axes, m). The pelvis itself is the human pelvis (height above
the human's floor) scaled by the ratio of standing hip heights. So limb proportions follow
the robot while directions follow the human, and steps shrink with the legs (no skating
from a mismatched stride).

alpha comes from measured lengths, never typed by hand: for each of the robot config's
chains, L_robot is the summed keypoint distances at the robot's zero configuration and
L_human the summed median distances of the matching human keypoints over the clip (the
median is robust to marker noise and works whatever the file's rest pose is). Segments not
in a chain (chest -> shoulder, pelvis -> hip widths) get their own ratio.

Orientation: the human pelvis, chest and feet get canonical frames built from joint
positions (x forward, y left, z up; independent of each file's bone-axis conventions). R*
is fixed per keypoint from a rest-pose alignment: the human reference posture (upright
trunk; the median stance pitch of the foot) corresponds to the robot at q = 0, so
``R* = F_h(ref)^T R_body(q0)`` and the target is ``R_r(t) = F_h(t) R*`` (body-frame form; the
seed's ``R* R_h`` is the same at the reference posture). Hands and head are tracked by
position only (a wrist point does not fix the hand's twist).

Every alpha and beta can be overridden (``overrides``: ``{"alpha": {chain or segment: x},
"beta_m": {keypoint: [x, y, z]}}``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from stages.motion import Motion
from stages.motion.skeleton import RETARGET_ROLES, SkeletonMap, map_skeleton

#: Parent of each robot keypoint in the mapping tree (pelvis is the root).
PARENT: dict[str, str] = {
    "chest": "pelvis", "head": "chest",
    "left_shoulder": "chest", "left_elbow": "left_shoulder", "left_hand": "left_elbow",
    "right_shoulder": "chest", "right_elbow": "right_shoulder", "right_hand": "right_elbow",
    "left_hip": "pelvis", "left_knee": "left_hip", "left_foot": "left_knee",
    "right_hip": "pelvis", "right_knee": "right_hip", "right_foot": "right_knee",
}  # fmt: skip

#: Robot keypoint -> human role (pelvis and chest are midpoints of two roles).
ROLE_OF: dict[str, str] = {
    "head": "head",
    **{f"{s}_{k}": f"{s[0]}_{r}" for s in ("left", "right")
       for k, r in (("shoulder", "shoulder"), ("elbow", "elbow"), ("hand", "wrist"),
                    ("hip", "hip"), ("knee", "knee"), ("foot", "ankle"))},
}  # fmt: skip

#: Keypoints whose orientation is tracked.
ORIENTED: tuple[str, ...] = ("pelvis", "chest", "left_foot", "right_foot")


class MappingParamError(ValueError):
    """A ``mapping`` override names no chain, segment or keypoint of the robot."""


class Mapping(NamedTuple):
    """The fixed human -> robot map of one (skeleton, robot) pair."""

    profile: str
    alpha: dict[str, float]  # segment "parent->child" and "root" -> scale
    chain_alpha: dict[str, float]  # robot chain -> L_r / L_h
    beta_m: dict[str, np.ndarray]  # keypoint -> (3,) world offset
    r_star: dict[str, np.ndarray]  # oriented keypoint -> (3, 3)
    human_floor_m: float
    human_lengths_m: dict[str, float]
    robot_lengths_m: dict[str, float]


class Targets(NamedTuple):
    """Robot-space targets on the output time grid."""

    fps: float
    positions_m: np.ndarray  # (T, K, 3) in robot.keypoint_names order
    rotations: np.ndarray  # (T, len(ORIENTED), 3, 3) world
    human_feet_m: dict[str, np.ndarray]  # side -> (T, 2, 3) ankle, toe (human, floor at 0)
    mapping: Mapping
    human_m: np.ndarray  # (T, K, 3) the human's own keypoints (unscaled, floor at 0), same order


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def frame_yz(y_hint: np.ndarray, z_hint: np.ndarray) -> np.ndarray:
    """Right-handed frames (..., 3, 3) with y along ``y_hint`` and z closest to ``z_hint``."""
    y = _unit(y_hint)
    z = _unit(z_hint - np.sum(z_hint * y, axis=-1, keepdims=True) * y)
    return np.stack([np.cross(y, z), y, z], axis=-1)


def frame_xz(x_hint: np.ndarray, z_hint: np.ndarray) -> np.ndarray:
    """Right-handed frames with x along ``x_hint`` and z closest to ``z_hint``."""
    x = _unit(x_hint)
    y = _unit(np.cross(z_hint, x))
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def human_points(skeleton: SkeletonMap, positions: np.ndarray) -> dict[str, np.ndarray]:
    """Positions (T, 3) of the retargeted roles plus the derived ``pelvis`` and ``chest``
    midpoints (the hips' and the shoulders')."""
    pts = {role: positions[:, skeleton.index[role]] for role in RETARGET_ROLES}
    pts["pelvis"] = 0.5 * (pts["l_hip"] + pts["r_hip"])
    pts["chest"] = 0.5 * (pts["l_shoulder"] + pts["r_shoulder"])
    return pts


def human_keypoints(pts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Human positions of the 15 robot keypoints, (T, 3) each."""
    out = {"pelvis": pts["pelvis"], "chest": pts["chest"]}
    out.update({kp: pts[role] for kp, role in ROLE_OF.items()})
    return out


def human_frames(pts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Canonical human frames (T, 3, 3) of the oriented keypoints (x fwd, y left, z up)."""
    up = pts["chest"] - pts["pelvis"]
    out = {
        "pelvis": frame_yz(pts["l_hip"] - pts["r_hip"], up),
        "chest": frame_yz(pts["l_shoulder"] - pts["r_shoulder"], up),
    }
    for s in ("left", "right"):
        toe, ankle, knee = (pts[f"{s[0]}_{r}"] for r in ("toe", "ankle", "knee"))
        out[f"{s}_foot"] = frame_xz(toe - ankle, knee - ankle)
    return out


def robot_reference(robot: Any) -> dict[str, Any]:
    """Robot keypoints and rotations at q = 0 (identity base), and its ankle height, m."""
    from stages.robot.kinematics import kinematics

    kin = kinematics(robot)
    pose = kin.keypoints(kin.q(np.zeros(robot.n_joints), np.zeros(3), np.array([1.0, 0, 0, 0])))
    names = list(robot.keypoint_names)
    pos = {k: pose.positions_m[names.index(k)] for k in names}
    rot = {k: pose.rotations[names.index(k)] for k in names}
    sole_z = []
    for side, foot in robot.config.feet.items():
        pts = np.asarray(foot.sole_points_m)
        sole_z.append(np.min(pos[f"{side}_foot"][2] + (pts @ rot[f"{side}_foot"].T)[:, 2]))
    return {"pos": pos, "rot": rot, "ankle_height_m": float(pos["left_foot"][2] - min(sole_z))}


def _seg(a: str, b: str) -> str:
    return f"{a}->{b}"


def build_mapping(
    motion: Motion,
    positions: np.ndarray,
    robot: Any,
    skeleton: SkeletonMap,
    overrides: dict[str, Any] | None = None,
) -> Mapping:
    """Measure both skeletons and derive alpha, beta and R* (see the module docstring)."""
    overrides = overrides or {}
    ref = robot_reference(robot)
    pts = human_points(skeleton, positions)
    hk = human_keypoints(pts)
    floor = float(np.percentile(np.minimum.reduce(
        [pts[f"{s}_{r}"][:, 2] for s in "lr" for r in ("ankle", "toe")]), 2))  # fmt: skip
    h_len = {
        _seg(p, c): float(np.median(np.linalg.norm(hk[c] - hk[p], axis=-1)))
        for c, p in PARENT.items()
    }
    r_len = {
        _seg(p, c): float(np.linalg.norm(ref["pos"][c] - ref["pos"][p])) for c, p in PARENT.items()
    }
    alpha = {s: r_len[s] / max(h_len[s], 1e-6) for s in h_len}
    chain_alpha: dict[str, float] = {}
    for cname, chain in robot.config.chains.items():
        segs = [
            _seg(a, b) for a, b in zip(chain.points[:-1], chain.points[1:]) if PARENT.get(b) == a
        ]
        if not segs:
            continue
        chain_alpha[cname] = sum(r_len[s] for s in segs) / max(sum(h_len[s] for s in segs), 1e-6)
        for s in segs:
            alpha[s] = chain_alpha[cname]
    h_ankle = float(np.percentile(
        np.concatenate([pts[f"{s}_ankle"][:, 2] for s in "lr"]) - floor, 5))  # fmt: skip
    legs_h = [h_len[_seg("left_hip", "left_knee")] + h_len[_seg("left_knee", "left_foot")],
              h_len[_seg("right_hip", "right_knee")] + h_len[_seg("right_knee", "right_foot")]]  # fmt: skip
    legs_r = [r_len[_seg("left_hip", "left_knee")] + r_len[_seg("left_knee", "left_foot")],
              r_len[_seg("right_hip", "right_knee")] + r_len[_seg("right_knee", "right_foot")]]  # fmt: skip
    alpha["root"] = (np.mean(legs_r) + ref["ankle_height_m"]) / (np.mean(legs_h) + h_ankle)
    for key, value in dict(overrides.get("alpha", {})).items():
        targets = [s for s in alpha if s == key]
        if key in robot.config.chains:
            chain = robot.config.chains[key]
            targets = [_seg(a, b) for a, b in zip(chain.points[:-1], chain.points[1:])]
            chain_alpha[key] = float(value)
        if not targets:
            raise MappingParamError(
                f"mapping.alpha: unknown {key!r}; use a chain ({', '.join(robot.config.chains)})"
                f" or a segment ({', '.join(alpha)})"
            )
        for s in targets:
            alpha[s] = float(value)
    beta = {k: np.zeros(3) for k in robot.keypoint_names}
    for key, value in dict(overrides.get("beta_m", {})).items():
        if key not in beta:
            raise MappingParamError(
                f"mapping.beta_m: unknown keypoint {key!r}; use {', '.join(beta)}"
            )
        if np.shape(value) != (3,):
            raise MappingParamError(f"mapping.beta_m.{key}: {value!r} is not [x, y, z] in metres")
        beta[key] = np.asarray(value, dtype=float)
    # R*: human reference frames <-> robot at q0.
    up = ref["pos"]["chest"] - ref["pos"]["pelvis"]
    f_ref = {
        "pelvis": frame_yz(ref["pos"]["left_hip"] - ref["pos"]["right_hip"], up),
        "chest": frame_yz(ref["pos"]["left_shoulder"] - ref["pos"]["right_shoulder"], up),
    }
    frames = human_frames(pts)
    for s in ("left", "right"):
        low = pts[f"{s[0]}_ankle"][:, 2] - floor < h_ankle + 0.03  # near-stance frames
        x = frames[f"{s}_foot"][low if low.any() else slice(None), :, 0]
        pitch = float(np.median(np.arcsin(np.clip(-x[:, 2], -1, 1))))
        c, sn = np.cos(pitch), np.sin(pitch)
        f_ref[f"{s}_foot"] = np.array([[c, 0, sn], [0, 1, 0], [-sn, 0, c]])
    r_star = {k: f_ref[k].T @ ref["rot"][k] for k in ORIENTED}
    return Mapping(skeleton.family, alpha, chain_alpha, beta, r_star, floor, h_len, r_len)


def resample_positions(positions: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Linear resampling of (T, J, 3) positions onto the output grid (same start, end).

    Rates that are the same rate (``stages.motion.rate.same_rate``) keep every frame as is.
    """
    from stages.motion.rate import same_rate

    if same_rate(fps_in, fps_out):
        return positions
    n_in = positions.shape[0]
    duration = (n_in - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-9)) + 1
    t = np.arange(n_out) / fps_out * fps_in  # in input frames
    i0 = np.clip(np.floor(t).astype(int), 0, n_in - 1)
    i1 = np.minimum(i0 + 1, n_in - 1)
    w = (t - i0)[:, None, None]
    return (1 - w) * positions[i0] + w * positions[i1]


def map_motion(
    motion: Motion,
    robot: Any,
    fps: float,
    skeleton: dict[str, str] | None = None,
    overrides: dict[str, Any] | None = None,
) -> Targets:
    """Robot keypoint targets (positions, oriented-keypoint rotations) at ``fps``."""
    smap = map_skeleton(motion.joint_names, skeleton, required=RETARGET_ROLES)
    positions = resample_positions(motion.positions(), motion.fps, fps)
    mapping = build_mapping(motion, positions, robot, smap, overrides)
    pts = human_points(smap, positions - [0.0, 0.0, mapping.human_floor_m])
    hk = human_keypoints(pts)
    out = {"pelvis": mapping.alpha["root"] * hk["pelvis"] + mapping.beta_m["pelvis"]}
    for child, parent in PARENT.items():  # dict order is parents first
        out[child] = (
            out[parent]
            + mapping.alpha[_seg(parent, child)] * (hk[child] - hk[parent])
            + mapping.beta_m[child]
        )
    frames = human_frames(pts)
    rot = np.stack([frames[k] @ mapping.r_star[k] for k in ORIENTED], axis=1)
    feet = {
        s: np.stack([pts[f"{s[0]}_ankle"], pts[f"{s[0]}_toe"]], axis=1) for s in ("left", "right")
    }
    pos = np.stack([out[k] for k in robot.keypoint_names], axis=1)
    human = np.stack([hk[k] for k in robot.keypoint_names], axis=1)
    return Targets(float(fps), pos, rot, feet, mapping, human)
