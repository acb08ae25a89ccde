"""The retarget's stance schedule: the human's heel and toe contacts, by the shared rule.

The rule is ``stages.motion.contacts`` (a joint is in contact when it is near its own floor
level over the clip and slow); the retarget applies it with stricter thresholds than the
features stage, because a foot in contact is *held fixed* on the floor by the NLP's stance
constraint: a point 3 cm above its low level (not 5) and slower than 0.35 m/s (not 0.6),
low level the 5th percentile of its height, runs and gaps shorter than 0.1 s removed. The
heel is the human ankle joint (it is low at heel strike), the toe the ball of the foot; a
foot is in stance when its heel or its toe is. The positions are the human's on the
output time grid (``mapping.Targets.human_feet_m``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stages.motion.contacts import ContactParams, clean_runs, min_run_frames, point_contact

#: The thresholds of the shared contact rule for the retarget's stance schedule.
RETARGET_CONTACT = ContactParams(
    contact_height_m=0.03, contact_speed_mps=0.35, floor_percentile=5.0, min_contact_s=0.1
)
SIDES: tuple[str, ...] = ("left", "right")
PARTS: tuple[str, ...] = ("heel", "toe")  # the columns of ``human_feet_m[side]``: ankle, toe


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of the True runs of a 1-D mask, end exclusive."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def sole_contacts(
    feet_m: dict[str, np.ndarray], fps: float, p: ContactParams = RETARGET_CONTACT
) -> np.ndarray:
    """(T, 4) bool contact of the left heel, left toe, right heel, right toe.

    Args:
        feet_m: side -> (T, 2, 3) ankle and toe positions, m, floor at z = 0.
        fps: frame rate of the positions.
    """
    n = min_run_frames(fps, p)
    cols = [
        clean_runs(point_contact(feet_m[side][:, j], fps, p), n)
        for side in SIDES
        for j in range(len(PARTS))
    ]
    return np.stack(cols, axis=1)


def foot_contacts(
    feet_m: dict[str, np.ndarray], fps: float, p: ContactParams = RETARGET_CONTACT
) -> np.ndarray:
    """(T, 2) bool stance of the left and right foot: its heel or its toe in contact."""
    return sole_contacts(feet_m, fps, p).reshape(-1, len(SIDES), len(PARTS)).any(axis=2)


def schedule_names(robot: Any) -> tuple[str, ...]:
    """``foot_names`` of the ``sole_contacts`` columns on ``robot``: ``<foot>_heel`` and
    ``<foot>_toe`` of the robot.yaml foot carrying the ``left_foot`` / ``right_foot``
    keypoint (``stages/trajectory.py``)."""
    feet = robot.config.feet
    names = []
    for side in SIDES:
        body = robot.keypoints[f"{side}_foot"].moving_body
        keys = [k for k, f in feet.items() if f.body == body]
        if not keys:
            raise ValueError(
                f"robot {robot.name}: no robot.yaml foot on body {body!r} of keypoint"
                f" {side}_foot (feet: {list(feet)}); add it under feet:"
            )
        names += [f"{keys[0]}_{part}" for part in PARTS]
    return tuple(names)


def stance_schedule(
    robot: Any, feet_m: dict[str, np.ndarray], fps: float
) -> tuple[np.ndarray, tuple[str, ...]]:
    """``(contacts (T, 4) bool, foot_names)``: the ``trajectory.npz`` stance schedule."""
    return sole_contacts(feet_m, fps), schedule_names(robot)


def contact_phases(contact: np.ndarray) -> list[tuple[int, int, int]]:
    """(side 0/1, start, end) of every contact phase, end exclusive."""
    return [(i, int(s), int(e)) for i in range(contact.shape[1]) for s, e in _runs(contact[:, i])]
