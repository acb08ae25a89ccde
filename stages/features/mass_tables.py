"""Body-segment mass tables and the whole-body centre of mass (COM).

A table lists segments as (name, proximal point, distal point, mass %, COM position as a
fraction of the way from proximal to distal). Points are skeleton roles
(:mod:`stages.motion.skeleton`) or points derived from them (``midhip``, ``head_end``,
``l_hand_end`` ...). Trunk segments lie on the spine polyline (mid-hip -> spine -> chest ->
neck) and give their COM as an arc-length fraction measured from the neck, so a bent
spine (toe touch, squat) moves the trunk COM with it.

Tables:
    * ``de_leva_1996`` (default): de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment
      inertia parameters", J. Biomech. 29(9) 1996, Table 4, males. It is the standard
      modern table, it sums to 100 %, and it gives each segment's COM location, not just
      its mass. Trunk COMs are placed by the segment lengths of that table (upper 170.7 mm,
      middle 215.5 mm, lower 145.7 mm of the trunk); the foot COM is put midway between
      ankle and toe joint (the mocap skeleton has no heel or toe-tip marker).
    * ``seed_table2``: the dissertation's Table 2 exactly as printed, COM at segment centres
      as the seed says ("segment centres weighted by their masses"). Its masses sum to
      139.99 % when bilateral segments count twice (96.33 % when once): the upper-arm value
      22.43 % is an order of magnitude above any published table. We normalise to 100 % and
      warn.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np


class Segment(NamedTuple):
    """One body segment: COM = proximal + frac * (distal - proximal) (or on the spine)."""

    name: str
    proximal: str
    distal: str
    mass_pct: float
    com_frac: float  # from proximal; for kind "trunk": arc-length fraction from the neck
    kind: str = "line"  # "line" or "trunk"


def _bilateral(name: str, prox: str, dist: str, mass: float, frac: float) -> list[Segment]:
    return [Segment(f"{s}_{name}", f"{s}_{prox}", f"{s}_{dist}", mass, frac) for s in ("l", "r")]


_TRUNK_MM = (170.7, 215.5, 145.7)  # de Leva 1996 male upper/middle/lower trunk lengths
_TRUNK_LEN = sum(_TRUNK_MM)


def _trunk_frac(start_mm: float, length_mm: float, com_frac: float) -> float:
    return (start_mm + com_frac * length_mm) / _TRUNK_LEN


def _limbs(
    arm: tuple[float, float, float],
    leg: tuple[float, float, float],
    fr_arm: tuple[float, float, float],
    fr_leg: tuple[float, float, float],
) -> list[Segment]:
    return [
        *_bilateral("upper_arm", "shoulder", "elbow", arm[0], fr_arm[0]),
        *_bilateral("forearm", "elbow", "wrist", arm[1], fr_arm[1]),
        *_bilateral("hand", "wrist", "hand_end", arm[2], fr_arm[2]),
        *_bilateral("thigh", "hip", "knee", leg[0], fr_leg[0]),
        *_bilateral("shank", "knee", "ankle", leg[1], fr_leg[1]),
        *_bilateral("foot", "ankle", "toe", leg[2], fr_leg[2]),
    ]  # fmt: skip


MASS_TABLES: dict[str, list[Segment]] = {
    "de_leva_1996": [
        # head: skull base (mocap head joint) -> vertex; de Leva COM is 59.76 % from vertex
        Segment("head", "head", "head_end", 6.94, 1.0 - 0.5976),
        Segment("upper_trunk", "neck", "midhip", 15.96, _trunk_frac(0.0, 170.7, 0.5066), "trunk"),
        Segment("middle_trunk", "neck", "midhip", 16.33, _trunk_frac(170.7, 215.5, 0.4502), "trunk"),
        Segment("lower_trunk", "neck", "midhip", 11.17, _trunk_frac(386.2, 145.7, 0.6115), "trunk"),
        *_limbs((2.71, 1.62, 0.61), (14.16, 4.33, 1.37), (0.5772, 0.4574, 0.7900),
                (0.4095, 0.4459, 0.5)),
    ],
    "seed_table2": [
        Segment("head_neck", "neck", "head_end", 8.62, 0.5),
        Segment("upper_torso", "neck", "midhip", 16.82, 0.25, "trunk"),
        Segment("lower_torso", "neck", "midhip", 27.23, 0.75, "trunk"),
        *_limbs((22.43, 1.25, 0.64), (14.19, 3.67, 1.48), (0.5, 0.5, 0.5), (0.5, 0.5, 0.5)),
    ],
}  # fmt: skip


def table_weights(table: str) -> tuple[list[Segment], np.ndarray]:
    """Segments of a named table and their masses as fractions summing to 1.

    Warns (UserWarning) when the printed percentages do not sum to 100 +- 0.5.
    """
    if table not in MASS_TABLES:
        raise ValueError(f"unknown mass table {table!r}; tables: {', '.join(MASS_TABLES)}")
    segs = MASS_TABLES[table]
    mass = np.array([s.mass_pct for s in segs])
    total = float(mass.sum())
    if abs(total - 100.0) > 0.5:
        warnings.warn(
            f"mass table {table!r} sums to {total:.2f} %, not 100 %; normalised to 100 %",
            UserWarning,
            stacklevel=2,
        )
    return segs, mass / total


def _polyline_point(chain: list[np.ndarray], frac: float) -> np.ndarray:
    """Point at arc-length fraction ``frac`` along a per-frame polyline (list of (T,3))."""
    pts = np.stack(chain, axis=1)  # (T, K, 3)
    seg = np.linalg.norm(np.diff(pts, axis=1), axis=-1)  # (T, K-1)
    cum = np.concatenate([np.zeros((len(pts), 1)), np.cumsum(seg, axis=1)], axis=1)
    target = frac * cum[:, -1:]  # (T, 1)
    k = np.clip((cum[:, 1:] < target).sum(axis=1), 0, seg.shape[1] - 1)  # segment index
    rows = np.arange(len(pts))
    a, b = pts[rows, k], pts[rows, k + 1]
    t = (target[:, 0] - cum[rows, k]) / np.maximum(seg[rows, k], 1e-12)
    return a + np.clip(t, 0.0, 1.0)[:, None] * (b - a)


def centre_of_mass(
    points: dict[str, np.ndarray], spine: list[np.ndarray], table: str
) -> np.ndarray:
    """Whole-body COM (T, 3), m.

    Args:
        points: landmark / derived point name -> (T, 3) world position, m.
        spine: the trunk polyline from the neck down to mid-hip, each (T, 3).
        table: a key of :data:`MASS_TABLES`.
    """
    segs, w = table_weights(table)
    com = np.zeros_like(spine[0])
    for seg, wi in zip(segs, w):
        if seg.kind == "trunk":
            p = _polyline_point(spine, seg.com_frac)
        else:
            a, b = points[seg.proximal], points[seg.distal]
            p = a + seg.com_frac * (b - a)
        com += wi * p
    return com
