"""Compute every spatio-temporal feature of one motion (seed 3.2-3.4), no file I/O."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.features import gait
from stages.features.mass_tables import centre_of_mass
from stages.features.vector import column_names, joint_rotations
from stages.motion import Motion, quat
from stages.motion.body import body_geometry, smoothed_derivatives
from stages.motion.contacts import foot_contacts
from stages.motion.skeleton import SkeletonMap, map_skeleton


class Features(NamedTuple):
    """Features of one clip; arrays are per frame (T leading)."""

    fps: float
    vector: np.ndarray  # (T, 69) the seed's frame vector, columns ``columns``
    columns: list[str]
    quaternions: np.ndarray  # (T, 4 J') raw local joint quaternions wxyz (Barbic baseline)
    quaternion_columns: list[str]
    com_m: np.ndarray  # (T, 3)
    support: np.ndarray  # (T,) int 0 double, 1 left, 2 right, 3 none
    contacts: dict[str, np.ndarray]  # "l"/"r" -> (T,) bool
    cycles: list[gait.GaitCycle]
    skeleton: SkeletonMap
    absent_segments: list[str]


def compute_features(
    motion: Motion,
    mass_table: str = "de_leva_1996",
    smooth_window_s: float = 0.15,
    gait_params: gait.GaitParams = gait.GaitParams(),  # noqa: B008 (immutable NamedTuple)
    skeleton: dict[str, str] | None = None,
    positions: np.ndarray | None = None,
) -> Features:
    """All features of ``motion``.

    Args:
        mass_table: key of :data:`stages.features.mass_tables.MASS_TABLES`.
        smooth_window_s: Savitzky-Golay window of the COM derivatives, s.
        skeleton: role -> joint name overrides (:mod:`stages.motion.skeleton`).
        positions: (T, J, 3) world joint positions when already known (saves one FK).
    """
    smap = map_skeleton(motion.joint_names, skeleton)
    world = motion.world()
    pos = world.positions if positions is None else positions
    body = body_geometry(motion, smap, pos)
    com = centre_of_mass(body.points, body.spine, mass_table)
    vel, acc = smoothed_derivatives(com, motion.fps, smooth_window_s)
    contacts = foot_contacts(body, motion.fps, gait_params.contact)
    state = gait.support_state(contacts)
    foot = gait.support_point(body, state)
    r, theta = gait.pendulum(com, foot, body.forward)
    g = gait.gait_features(body, state, motion.fps, gait_params)
    rots, absent = joint_rotations(world.rotations, smap, body)
    vector = np.column_stack(
        [com, vel, acc, theta, r, g["D"], g["h"], g["h_s"], g["d_h"],
         rots.reshape(len(com), -1)]
    )  # fmt: skip
    cycles = gait.gait_cycles(body, contacts, state, motion.fps, gait_params)
    # Barbic baseline: local quaternions of every joint that moves, root excluded (its
    # rotation holds the heading, which the baseline paper also leaves out).
    q = quat.continuous(motion.rotations)[:, 1:]
    moving = np.flatnonzero(q.std(axis=0).max(axis=1) > 1e-9)
    qcols = [f"{motion.joint_names[j + 1]}.{c}" for j in moving for c in "wxyz"]
    return Features(
        fps=motion.fps, vector=vector, columns=column_names(),
        quaternions=q[:, moving].reshape(len(com), -1), quaternion_columns=qcols,
        com_m=com, support=state, contacts=contacts, cycles=cycles, skeleton=smap,
        absent_segments=absent,
    )  # fmt: skip
