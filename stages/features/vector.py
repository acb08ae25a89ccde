"""The seed's 69-dimensional frame vector and the raw-quaternion baseline vector.

f_i = [P_com(3) V_com(3) A_com(3) theta r D h h_s d_h o_1..o_18(3 each)] (seed 3.4).
The seed's o_j are "the original joint rotations of 18 joints"; skeletons differ in how
many bones sit between two anatomical joints (CMU ASF has lowerback/upperback/thorax, the
CC_Base rig has twist bones), so o_j here is the rotation of an anatomical segment
relative to its anatomical parent segment (the product of the local rotations in between),
as a rotation vector (axis x angle, rad). The pelvis entry is the pelvis orientation with
the heading removed (its tilt): the absolute heading changes whenever the actor turns and
is not a property of the behaviour.
"""

from __future__ import annotations

import numpy as np

from stages.motion import quat
from stages.motion.body import Body
from stages.motion.skeleton import SkeletonMap

# (segment landmark, parent landmarks in order of preference); "world" = heading frame.
ROTATION_JOINTS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("pelvis", ("world",)),
    ("spine", ("pelvis",)),
    ("chest", ("spine", "pelvis")),
    ("head", ("chest", "spine", "pelvis")),
    ("l_clavicle", ("chest", "spine", "pelvis")),
    ("l_shoulder", ("l_clavicle", "chest", "spine", "pelvis")),
    ("l_elbow", ("l_shoulder",)),
    ("l_wrist", ("l_elbow",)),
    ("r_clavicle", ("chest", "spine", "pelvis")),
    ("r_shoulder", ("r_clavicle", "chest", "spine", "pelvis")),
    ("r_elbow", ("r_shoulder",)),
    ("r_wrist", ("r_elbow",)),
    ("l_hip", ("pelvis",)),
    ("l_knee", ("l_hip",)),
    ("l_ankle", ("l_knee",)),
    ("r_hip", ("pelvis",)),
    ("r_knee", ("r_hip",)),
    ("r_ankle", ("r_knee",)),
)

SCALAR_COLUMNS: tuple[str, ...] = (
    "com_x_m", "com_y_m", "com_z_m",
    "com_vx_mps", "com_vy_mps", "com_vz_mps",
    "com_ax_mps2", "com_ay_mps2", "com_az_mps2",
    "theta_rad", "r_m", "D", "h_m", "h_s_m", "d_h_m",
)  # fmt: skip


def column_names() -> list[str]:
    """The 69 column names of the frame vector, in order."""
    rot = [f"rot_{j}_{a}_rad" for j, _ in ROTATION_JOINTS for a in "xyz"]
    return [*SCALAR_COLUMNS, *rot]


def heading_quat(forward: np.ndarray) -> np.ndarray:
    """(T, 4) wxyz rotation about Z taking world X to ``forward``."""
    yaw = np.arctan2(forward[:, 1], forward[:, 0])
    return quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)


def joint_rotations(
    global_rot: np.ndarray, smap: SkeletonMap, body: Body
) -> tuple[np.ndarray, list[str]]:
    """(T, 18, 3) rotation vectors (rad) of the anatomical segments; names of absent ones.

    A segment absent from the skeleton gets a zero (constant) column; the PPCA ignores
    constant columns after centring.
    """
    n = global_rot.shape[0]
    out = np.zeros((n, len(ROTATION_JOINTS), 3))
    absent = []
    for k, (seg, parents) in enumerate(ROTATION_JOINTS):
        if not smap.has(seg):
            absent.append(seg)
            continue
        q = global_rot[:, smap.index[seg]]
        ref = None
        for par in parents:
            if par == "world":
                ref = heading_quat(body.forward)
                break
            if smap.has(par):
                ref = global_rot[:, smap.index[par]]
                break
        rel = q if ref is None else quat.multiply(quat.conjugate(ref), q)
        out[:, k] = quat.log(quat.canonical(rel))
    return out, absent
