"""When a human foot is on the ground, from its joint positions (seed 3.3.2).

A foot supports when its ankle *or* its toe is both near the clip's floor and slow: the
toe alone carries the body at toe-off, the ankle alone at heel strike. "Near the floor" is
relative to the clip: each joint's floor level is a low percentile of its own height over
the clip (the ankle sits ~8 cm above the ground, the toe ~3 cm, and mocap floors are not
at z = 0), so no absolute height is assumed. Used by the features stage (support state,
gait cycles), by synthesis (foot locking) and by the retarget (its stance schedule, heel
and toe separately: ``stages/retarget/contacts.py``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.motion.body import Body


class ContactParams(NamedTuple):
    """Thresholds of the contact rule (relative to the clip or in SI units)."""

    contact_height_m: float = 0.05  # above the joint's own floor level
    contact_speed_mps: float = 0.6  # horizontal joint speed while on the ground
    floor_percentile: float = 2.0  # percentile of a joint's height taken as its floor level
    min_contact_s: float = 0.05  # contacts / gaps shorter than this are noise


def clean_runs(mask: np.ndarray, n: int) -> np.ndarray:
    """Remove on/off runs shorter than ``n`` frames (closing then opening)."""
    from scipy.ndimage import binary_closing, binary_opening

    if n <= 1:
        return mask
    st = np.ones(n, dtype=bool)
    m = binary_closing(np.pad(mask, n, mode="edge"), st)
    m = binary_opening(m, st)
    return m[n:-n]


def point_contact(x: np.ndarray, fps: float, p: ContactParams) -> np.ndarray:
    """Boolean (T,) of one joint ((T, 3) positions, m) near its floor level and slow;
    runs are not cleaned."""
    floor = np.percentile(x[:, 2], p.floor_percentile)
    if len(x) > 1:
        speed = np.linalg.norm(np.gradient(x[:, :2], 1.0 / fps, axis=0), axis=1)
    else:
        speed = np.zeros(len(x))
    return (x[:, 2] < floor + p.contact_height_m) & (speed < p.contact_speed_mps)


def min_run_frames(fps: float, p: ContactParams) -> int:
    """Shortest contact / gap kept, frames."""
    return int(round(p.min_contact_s * fps))


def foot_contacts(body: Body, fps: float, p: ContactParams) -> dict[str, np.ndarray]:
    """Boolean (T,) contact of each foot ("l", "r")."""
    n = min_run_frames(fps, p)
    return {
        s: clean_runs(
            point_contact(body.points[f"{s}_ankle"], fps, p)
            | point_contact(body.points[f"{s}_toe"], fps, p),
            n,
        )
        for s in ("l", "r")
    }
