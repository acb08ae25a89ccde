"""Edits of a motion that keep it a valid motion: time reversal, speed-up, mirroring, splicing.

Used to build motions nobody tuned a retargeter on from the shipped clips (the stress set
of ``benchmarks/stress_set.py``). Every edit returns a new ``Motion`` with the same
skeleton and frame rate and records itself in the provenance.
"""

from __future__ import annotations

import re

import numpy as np

from stages.motion.motion import Motion

#: Left/right spellings in joint names, tried in order (a swap must name an existing joint).
_SIDE_SWAPS: tuple[tuple[str, str], ...] = (
    (r"Left", "Right"), (r"Right", "Left"), (r"left", "right"), (r"right", "left"),
    (r"_L\b|_L(?=_)", "_R"), (r"_R\b|_R(?=_)", "_L"),
    (r"^L(?=[A-Z])", "R"), (r"^R(?=[A-Z])", "L"), (r"^l(?=[a-z])", "r"), (r"^r(?=[a-z])", "l"),
)  # fmt: skip


class MirrorError(ValueError):
    """The skeleton has no consistent left/right pairing."""


def _tag(m: Motion, edit: str) -> dict:
    return {**m.provenance, "edits": [*m.provenance.get("edits", []), edit]}


def reverse(m: Motion) -> Motion:
    """The clip played backwards."""
    return m.replace(root_pos=m.root_pos[::-1].copy(), rotations=m.rotations[::-1].copy(),
                     provenance=_tag(m, "reversed"))  # fmt: skip


def speed_up(m: Motion, factor: int) -> Motion:
    """Every ``factor``-th frame at the same rate: the motion ``factor`` times faster."""
    return m.replace(root_pos=m.root_pos[::factor].copy(), rotations=m.rotations[::factor].copy(),
                     provenance=_tag(m, f"sped_up_{factor}x"))  # fmt: skip


def side_partners(names: tuple[str, ...]) -> list[int]:
    """Index of each joint's left/right partner (itself for joints on the midline)."""
    index = {n: i for i, n in enumerate(names)}
    out = []
    for i, n in enumerate(names):
        partner = i
        for pattern, repl in _SIDE_SWAPS:
            cand = re.sub(pattern, repl, n)
            if cand != n and cand in index:
                partner = index[cand]
                break
        out.append(partner)
    return out


def mirror(m: Motion) -> Motion:
    """The clip reflected through the sagittal plane (y -> -y): each joint does what its
    left/right partner did, mirrored. Exact: the world positions are the reflected
    positions of the partner joints (rotations R -> M R M, quaternion (w, -x, y, -z),
    offsets taken from the partner, reflected)."""
    partner = side_partners(m.joint_names)
    if any(partner[partner[j]] != j for j in range(m.n_joints)):
        raise MirrorError("left/right joint pairing is not one-to-one")
    for j, p in enumerate(m.parents):
        if p >= 0 and m.parents[partner[j]] != partner[p]:
            raise MirrorError(
                f"joint {m.joint_names[j]!r}: its partner {m.joint_names[partner[j]]!r} has"
                " another parent; the skeleton is not left/right symmetric"
            )
    flip = np.array([1.0, -1.0, 1.0])
    rot = m.rotations[:, partner] * np.array([1.0, -1.0, 1.0, -1.0])
    return m.replace(root_pos=m.root_pos * flip, rotations=rot, offsets=m.offsets[partner] * flip,
                     provenance=_tag(m, "mirrored"))  # fmt: skip


def splice(parts: list[Motion]) -> Motion:
    """Clips of one skeleton played one after the other, each moved horizontally to start
    where the last one ended (the pose changes abruptly at every junction)."""
    first = parts[0]
    roots, rots = [first.root_pos], [first.rotations]
    for m in parts[1:]:
        if m.joint_names != first.joint_names or abs(m.fps - first.fps) > 1e-6 * first.fps:
            raise ValueError("splice: every part needs the same skeleton and frame rate")
        shift = roots[-1][-1] - m.root_pos[0]
        shift[2] = 0.0
        roots.append(m.root_pos + shift)
        rots.append(m.rotations)
    sources = [p.provenance.get("edits", []) for p in parts]
    return first.replace(root_pos=np.concatenate(roots), rotations=np.concatenate(rots),
                         provenance={**first.provenance, "edits": ["spliced"], "parts": sources})  # fmt: skip
