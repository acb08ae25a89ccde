"""Fidelity of a retarget to the human: limb directions and foot lift (docs/metrics.md).

Robot-agnostic and scale-free: both bodies are reduced to the same 15 named keypoints
(``stages.robot.KEYPOINTS``: the robot's by forward kinematics, the human's from its
skeleton roles), and only directions and length-normalised heights are compared, so a
robot twice the human's size that moves like the human scores 0 deg and a lift ratio of 1.

Limb directions. Each limb is a segment between two keypoints (upper arm = shoulder ->
elbow, forearm = elbow -> hand, thigh = hip -> knee, shin = knee -> foot, left and right;
trunk = mid-hips -> mid-shoulders). Per frame its unit vector is expressed in a
heading-free pelvis frame: y along the hip-to-hip line projected on the floor plane (right
hip -> left hip), z world up, x = y x z (forward). The error is the angle between the
robot's and the human's unit vector of the same limb, in degrees. The frame removes where
the body faces (a robot that turns with the human is not penalised for the turn), but not
pelvis tilt: a robot whose pelvis leans differently shows it in every limb. The trunk is
one segment between midpoints, not hip -> shoulder per side: those directions depend on the
shoulder-to-hip width ratio, so a robot built narrower than the human would score 5-10 deg
on the shipped clips even when it tracks its scaled targets exactly.

Foot lift. The height of each ankle (robot: foot keypoint; human: ankle role) above its
floor (z = 0), divided by that body's leg length (median hip->knee + knee->foot over the
clip). Amplitude = 95th - 5th percentile of that normalised height per foot; the lift
ratio = summed robot amplitude / summed human amplitude over both feet. When the human's
feet barely move (amplitude below ``MIN_LIFT_LEG`` leg lengths: a standing clip) the ratio
says nothing and is ``None``. The height correlation is Pearson's r of robot vs human
ankle height per foot, averaged over the feet that move.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

#: Limbs compared, as (from keypoint, to keypoint): four per side and the trunk.
LIMB_SEGMENTS: dict[str, tuple[str, str]] = {
    **{
        f"{side}_{limb}": (f"{side}_{a}", f"{side}_{b}")
        for side in ("left", "right")
        for limb, a, b in (
            ("upper_arm", "shoulder", "elbow"),
            ("forearm", "elbow", "hand"),
            ("thigh", "hip", "knee"),
            ("shin", "knee", "foot"),
        )
    },
    "trunk": ("pelvis", "chest"),
}

#: Below this ankle-height amplitude (in leg lengths) the human's feet do not lift.
MIN_LIFT_LEG = 0.02

#: Shortest projection of an upper-arm direction on the frontal plane with an abduction angle.
FRONTAL_MIN = 0.5

#: Percentiles of the height amplitude (robust to a single spike).
LIFT_PERCENTILES = (5.0, 95.0)


class Fidelity(NamedTuple):
    """Per-frame limb errors and the summary numbers written to metrics.json."""

    error_deg: dict[str, np.ndarray]  # limb -> (T,)
    metrics: dict[str, Any]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def pelvis_frames(left_hip: np.ndarray, right_hip: np.ndarray) -> np.ndarray:
    """(T, 3, 3) heading-free pelvis frames: columns x forward, y left (hips, level), z up."""
    y = (left_hip - right_hip) * np.array([1.0, 1.0, 0.0])
    y = _unit(y)
    z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), y.shape)
    return np.stack([np.cross(y, z), y, z], axis=-1)


def limb_directions(points: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Limb unit vectors (T, 3) in each frame's heading-free pelvis frame.

    ``points``: keypoint name -> (T, 3) world positions (z up), at least the limb ends and
    both hips.
    """
    frames = pelvis_frames(points["left_hip"], points["right_hip"])
    return {
        limb: _unit(np.einsum("tji,tj->ti", frames, points[b] - points[a]))
        for limb, (a, b) in LIMB_SEGMENTS.items()
    }


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors (..., 3), deg (atan2 form: exact near 0 and 180)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def upper_arm_abduction_deg(directions: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Upper-arm abduction in the pelvis frontal plane, deg (0 = hanging, + = away from the body).

    The angle of the arm's projection on the lateral-vertical plane from straight down; NaN
    where that projection is shorter than ``FRONTAL_MIN`` (the arm points forward or back,
    so it has no side-to-side angle).
    """
    out = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        d = directions[f"{side}_upper_arm"]
        ang = np.degrees(np.arctan2(sign * d[:, 1], -d[:, 2]))
        out[side] = np.where(np.hypot(d[:, 1], d[:, 2]) >= FRONTAL_MIN, ang, np.nan)
    return out


def leg_length(points: dict[str, np.ndarray]) -> float:
    """Median over frames and sides of hip->knee + knee->foot, m."""
    legs = [
        np.linalg.norm(points[f"{s}_knee"] - points[f"{s}_hip"], axis=-1)
        + np.linalg.norm(points[f"{s}_foot"] - points[f"{s}_knee"], axis=-1)
        for s in ("left", "right")
    ]
    return float(np.median(np.concatenate(legs)))


def _amplitude(h: np.ndarray) -> float:
    lo, hi = np.percentile(h, LIFT_PERCENTILES)
    return float(hi - lo)


def foot_lift(
    robot: dict[str, np.ndarray], human: dict[str, np.ndarray]
) -> dict[str, float | None]:
    """Lift ratio and height correlation of the ankles, normalised by leg length."""
    lr, lh = leg_length(robot), leg_length(human)
    amp_r, amp_h, corr = 0.0, 0.0, []
    for s in ("left", "right"):
        hr = robot[f"{s}_foot"][:, 2] / lr
        hh = human[f"{s}_foot"][:, 2] / lh
        a_h = _amplitude(hh)
        if a_h < MIN_LIFT_LEG:
            continue
        amp_r += _amplitude(hr)
        amp_h += a_h
        if np.std(hr) > 0:
            corr.append(float(np.corrcoef(hr, hh)[0, 1]))
    return {
        "foot_lift_ratio": amp_r / amp_h if amp_h > 0 else None,
        "foot_height_corr": float(np.mean(corr)) if corr else None,
    }


def _nanmean(x: np.ndarray) -> float | None:
    ok = np.isfinite(x)
    return float(x[ok].mean()) if ok.any() else None


def as_points(names: tuple[str, ...] | list[str], positions: np.ndarray) -> dict[str, np.ndarray]:
    """(T, K, 3) positions in ``names`` order -> name -> (T, 3)."""
    return {k: positions[:, i] for i, k in enumerate(names)}


def fidelity(
    names: tuple[str, ...] | list[str], robot_m: np.ndarray, human_m: np.ndarray
) -> Fidelity:
    """Limb-direction errors and foot lift of a robot motion against its human source.

    Args:
        names: keypoint names of the second axis of both arrays (``robot.keypoint_names``).
        robot_m: (T, K, 3) robot keypoints, world, floor at z = 0.
        human_m: (T, K, 3) human keypoints on the same frames, floor at z = 0.
    """
    robot, human = as_points(names, robot_m), as_points(names, human_m)
    d_r, d_h = limb_directions(robot), limb_directions(human)
    err = {limb: angle_deg(d_r[limb], d_h[limb]) for limb in LIMB_SEGMENTS}
    every = np.concatenate(list(err.values()))
    ab_r, ab_h = upper_arm_abduction_deg(d_r), upper_arm_abduction_deg(d_h)
    metrics: dict[str, Any] = {
        "limb_dir_err_deg": {**{k: float(v.mean()) for k, v in err.items()},
                             "overall": float(every.mean())},
        "limb_dir_err_p95_deg": {**{k: float(np.percentile(v, 95)) for k, v in err.items()},
                                 "overall": float(np.percentile(every, 95))},
        "upper_arm_abduction_offset_deg": {
            s: _nanmean(ab_r[s] - ab_h[s]) for s in ("left", "right")
        },
        **foot_lift(robot, human),
    }  # fmt: skip
    return Fidelity(err, metrics)
