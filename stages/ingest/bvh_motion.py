"""Turn parsed BVH channels into a :class:`Motion` (metres, Z up, X forward, wxyz).

Rotation channels are intrinsic Euler angles in degrees, in the order the joint lists
them (``Zrotation Xrotation Yrotation`` is ``Rz @ Rx @ Ry``). Position channels give the
joint's translation from its parent (they replace the OFFSET axis they name). The motion
artifact has one moving translation, the root's; so:

* a static root (constant channels) whose single child carries moving position channels
  (Bandai's ``joint_Root`` -> ``Hips``) is folded into that child, which becomes the root;
* position channels replace the OFFSET or add to it (``position_channels``; files differ);
* other joints' position channels become a fixed offset (their mean over the clip); the
  largest deviation from it is reported in ``provenance["translation_dropped_m"]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from stages.ingest.bvh import _POS, _ROT, BvhData, read_bvh_data
from stages.ingest.errors import input_error
from stages.ingest.units import UNIT_SCALE_M, axes_matrix, detect_units
from stages.motion import Motion, quat
from stages.motion.rate import nominal_rate

Units = Literal["auto", "m", "cm", "mm", "inch", "cmu"]
_BLOCK_VALUES = 8192  # joints x frames per block of the Euler conversion
PositionMode = Literal["auto", "replace", "add"]


def _signed_axes(c: np.ndarray) -> tuple[dict[str, str], dict[str, float]]:
    """For a signed-permutation basis change C: file axis -> (our axis, sign)."""
    letters = "XYZ"
    axis, sign = {}, {}
    for a in range(3):
        ours = int(np.argmax(np.abs(c[:, a])))
        axis[letters[a]], sign[letters[a]] = letters[ours], float(np.sign(c[ours, a]))
    return axis, sign


def _rotations(data: BvhData, values: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Local rotations of every joint, already in our axes, COMPONENT-MAJOR (4, J, T) wxyz.

    A rotation by angle a about file axis A is, after the change of basis C, a rotation by
    sign * a about our axis C(A) (C is a signed permutation), so each joint's Euler
    sequence is re-labelled instead of conjugating every quaternion afterwards. Joints are
    grouped by Euler order (one vectorised call per order). Joints without rotation
    channels (End Sites) are the identity, and joints whose angles are the same in every
    frame (CMU's hip joints, collars, hands: ~1/4 of the channels) are computed once:
    neither costs trigonometry. The caller's ``(T, J, 4)`` view of the result
    (``.transpose(2, 1, 0)``) is Fortran-ordered, which forward kinematics reads row by row.
    """
    axis, sign = _signed_axes(c)
    n_frames, n_joints = values.shape[0], len(data.joints)
    rot = np.empty((4, n_joints, n_frames))
    constant = np.all(values == values[:1], axis=0)  # (C,) channel never changes
    identity: list[int] = []
    groups: dict[tuple[str, bool], list[tuple[int, list[int], list[float]]]] = {}
    for j, joint in enumerate(data.joints):
        order, cols, signs = "", [], []
        for k, ch in enumerate(joint.channels):
            if ch in _ROT:
                order += axis[_ROT[ch]]
                cols.append(joint.first_column + k)
                signs.append(sign[_ROT[ch]])
        if not cols:
            identity.append(j)
            continue
        missing = [a for a in "XYZ" if a not in order]
        order += "".join(missing)
        is_constant = bool(constant[cols].all())
        groups.setdefault((order, is_constant), []).append(
            (j, cols + [0] * len(missing), signs + [0.0] * len(missing))
        )
    if identity:
        rot[0, identity] = 1.0
        rot[1:, identity] = 0.0
    vt = values.T  # (C, T) view; the gathers below read it once per used channel
    for (order, is_constant), members in groups.items():
        idx = [j for j, _, _ in members]
        k = len(idx)
        cols = np.array([m[1] for m in members]).T.ravel()  # (3k): channel of slot n, joint m
        to_rad = np.array([m[2] for m in members]).T[..., None] * (np.pi / 180.0)
        if is_constant:
            rot[:, idx] = quat.from_euler_cm(vt[cols, :1].reshape(3, k, 1), order, to_rad)
            continue
        # Blocks of frames: the ~8 scratch rows per joint stay small (cache-resident and
        # reused by the allocator) instead of ~2x the output in fresh pages per clip.
        run = idx == list(range(idx[0], idx[0] + k))  # consecutive joints: write in place
        step = max(_BLOCK_VALUES // k, 64)
        for t0 in range(0, n_frames, step):
            t1 = min(t0 + step, n_frames)
            angles = vt[cols, t0:t1].reshape(3, k, t1 - t0)
            if run:
                quat.from_euler_cm(angles, order, to_rad, rot[:, idx[0] : idx[0] + k, t0:t1], True)
            else:
                rot[:, idx, t0:t1] = quat.from_euler_cm(angles, order, to_rad, overwrite=True)
    return rot


def _translations(
    data: BvhData, values: np.ndarray, position_channels: PositionMode, modes: dict[str, str]
) -> dict[int, np.ndarray]:
    """Local translations (T, 3), file units and axes, of the joints with position channels.

    ``modes`` receives, per such joint, whether the channels replaced or added to OFFSET.
    """
    out = {}
    for j, joint in enumerate(data.joints):
        pos = [(k, _POS[ch]) for k, ch in enumerate(joint.channels) if ch in _POS]
        if not pos:
            continue
        cols = [joint.first_column + k for k, _ in pos]
        axes = [a for _, a in pos]
        channel = values[:, cols]  # (T, k)
        rest = joint.offset[axes]
        mode = position_channels
        if mode == "auto":
            # Values around the OFFSET -> they include it (replace); around 0 -> add.
            near_rest = np.median(np.abs(channel - rest).sum(axis=1))
            near_zero = np.median(np.abs(channel).sum(axis=1))
            mode = "replace" if near_rest <= near_zero else "add"
        modes[joint.name] = mode
        t = np.tile(joint.offset, (values.shape[0], 1))
        t[:, axes] = channel if mode == "replace" else channel + rest
        out[j] = t
    return out


def _is_static(a: np.ndarray) -> bool:
    return bool(np.all(np.abs(a - a[:1]) <= 1e-9 * (1.0 + np.abs(a[:1]))))


def bvh_to_motion(
    data: BvhData,
    units: Units = "auto",
    up: str = "y",
    forward: str = "z",
    drop_tpose: bool = False,
    end_sites: bool = True,
    position_channels: PositionMode = "auto",
) -> Motion:
    """Convert parsed BVH channels to a motion in metres, Z up, X forward.

    Args:
        data: the parsed file.
        units: file length unit, or ``auto`` (from the rest-pose size, see ``detect_units``).
        up, forward: the file's up axis and the rest pose's facing axis (BVH: y, z).
        drop_tpose: drop frame 0 (the T-pose cgspeed's CMU conversions prepend).
        end_sites: keep End Sites as joints ``<parent>_End``.
        position_channels: whether a joint's position channels replace its OFFSET
            (Blender, bvhio, Bandai) or are added to it (iClone CC_Base roots); ``auto``
            picks per joint whichever the values sit closer to.
    """
    values = data.values
    first_frame = 0
    if drop_tpose:
        if values.shape[0] < 2:
            raise input_error(data.path, data.data_line, "drop_tpose needs at least 2 frames")
        values, first_frame = values[1:], 1
    try:
        c = axes_matrix(up, forward)
    except ValueError as e:
        raise input_error(data.path, None, f"{e} (params up/forward)") from None
    n_frames = values.shape[0]
    modes: dict[str, str] = {}
    file_trans = _translations(data, values, position_channels, modes)
    rot = _rotations(data, values, c)  # our axes, (4, J, T)
    names = [j.name for j in data.joints]
    parents = np.array([j.parent for j in data.joints])
    is_end = [j.is_end_site for j in data.joints]
    offsets_file = np.stack([j.offset for j in data.joints])

    # Rest-pose extent in file units (before any folding), for unit detection.
    rest = np.zeros((len(names), 3))
    for j in range(1, len(names)):
        rest[j] = rest[parents[j]] + offsets_file[j]
    extent = float(np.max(np.ptp(rest, axis=0)))

    offsets = offsets_file @ c.T  # our axes, file units
    trans = {j: t @ c.T for j, t in file_trans.items()}
    if 0 not in trans:
        trans[0] = np.tile(offsets[0], (n_frames, 1))
    collapsed: list[str] = []
    while True:
        children = [j for j in range(len(names)) if parents[j] == 0 and not is_end[j]]
        if not (
            children == [1]
            and 1 in trans
            and _is_static(trans[0])
            and _is_static(rot[:, 0].T)
            and not _is_static(trans[1])
        ):
            break
        # World pose of the child: root pose (constant) composed with the child's local pose.
        t1 = trans[0] + quat.rotate(rot[:, 0].T, trans[1])
        rot[:, 1] = quat.multiply(rot[:, 0].T, rot[:, 1].T).T
        collapsed.append(names[0])
        keep = np.arange(1, len(names))
        names = [names[k] for k in keep]
        is_end = [is_end[k] for k in keep]
        parents = np.where(parents[keep] > 0, parents[keep] - 1, -1)
        offsets = offsets[keep]
        trans = {j - 1: t for j, t in trans.items() if j > 1}
        trans[0] = t1
        rot = rot[:, keep]

    if not end_sites and any(is_end):
        keep = np.array([k for k in range(len(names)) if not is_end[k]])
        remap = -np.ones(len(names), dtype=int)
        remap[keep] = np.arange(keep.size)
        parents = np.where(parents[keep] >= 0, remap[np.maximum(parents[keep], 0)], -1)
        names = [names[k] for k in keep]
        is_end = [False] * keep.size
        offsets = offsets[keep]
        trans = {int(remap[j]): t for j, t in trans.items() if remap[j] >= 0}
        rot = rot[:, keep]

    if units == "auto":
        try:
            unit = detect_units(extent)
        except ValueError as e:
            raise input_error(data.path, None, str(e)) from None
    else:
        unit = units
    scale = UNIT_SCALE_M[unit]
    offsets = offsets * scale
    root_pos = trans.pop(0) * scale
    dropped = {}
    for j, t in trans.items():  # non-root translation channels -> fixed mean offset
        offsets[j] = t.mean(axis=0) * scale
        dropped[names[j]] = float(np.max(np.abs(t * scale - offsets[j])))
    offsets[0] = 0.0
    orders = sorted({"".join(_ROT[c] for c in j.channels if c in _ROT) for j in data.joints} - {""})
    provenance = {
        "source": str(data.path),
        "format": "bvh",
        "units": unit,
        "units_auto": units == "auto",
        "scale_m_per_unit": scale,
        "skeleton_extent_file_units": extent,
        "up_axis": up,
        "forward_axis": forward,
        "fps_file": 1.0 / data.frame_time_s,
        "frames_file": int(data.values.shape[0]),
        "frame_range": [first_frame, int(data.values.shape[0])],
        "dropped_tpose": drop_tpose,
        "rotation_orders": orders,
        "end_sites": [n for n, e in zip(names, is_end) if e],
        "collapsed_roots": collapsed,
        "position_channels": modes,
        "translation_dropped_m": {k: v for k, v in dropped.items() if v > 0},
    }
    return Motion(
        fps=nominal_rate(1.0 / data.frame_time_s),
        joint_names=tuple(names),
        parents=parents,
        offsets=offsets,
        root_pos=root_pos,
        rotations=rot.transpose(2, 1, 0),  # (T, J, 4), Fortran-ordered
        provenance=provenance,
    )


def read_bvh(
    path: Path | str,
    units: Units = "auto",
    up: str = "y",
    forward: str = "z",
    drop_tpose: bool = False,
    end_sites: bool = True,
    position_channels: PositionMode = "auto",
) -> Motion:
    """Read a BVH file into a motion (see :func:`bvh_to_motion` for the arguments)."""
    return bvh_to_motion(
        read_bvh_data(path), units, up, forward, drop_tpose, end_sites, position_channels
    )
