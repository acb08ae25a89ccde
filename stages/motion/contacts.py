"""When a human foot is on the ground, from its joint positions (seed 3.3.2).

A foot supports when its ankle *or* its toe is both near the clip's floor and slow: the
toe alone carries the body at toe-off, the ankle alone at heel strike. "Near the floor" is
relative to the clip: each joint's floor level is a low percentile of its own height over
the clip (the ankle sits ~8 cm above the ground, the toe ~3 cm, and mocap floors are not
at z = 0), so no absolute height is assumed. Used by the features stage (support state,
gait cycles) and by synthesis (foot locking).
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


def foot_contacts(body: Body, fps: float, p: ContactParams) -> dict[str, np.ndarray]:
    """Boolean (T,) contact of each foot ("l", "r")."""
    out = {}
    for s in ("l", "r"):
        on = np.zeros(len(body.forward), dtype=bool)
        for joint in (f"{s}_ankle", f"{s}_toe"):
            x = body.points[joint]
            floor = np.percentile(x[:, 2], p.floor_percentile)
            v = np.gradient(x[:, :2], 1.0 / fps, axis=0)
            speed = np.linalg.norm(v, axis=1)
            on |= (x[:, 2] < floor + p.contact_height_m) & (speed < p.contact_speed_mps)
        out[s] = clean_runs(on, int(round(p.min_contact_s * fps)))
    return out
