"""Which joint of a mocap skeleton plays which anatomical role: one vocabulary, one rule.

Every mocap source names its joints differently, and the same name can mean different
bones (``LeftShoulder`` is the clavicle in the Motionbuilder-style CMU BVH and the upper
arm in the 3dsMax-style one). A *role* is an anatomical joint (``l_knee``, ``pelvis``); a
joint's position in the motion artifact is where its bone starts, so the role "knee" is the
joint whose bone is the shank (``ltibia``, ``LeftLeg``, ``LeftKnee``).

Detection: each skeleton family is a table role -> joint name; the family whose table
names the most joints of the motion wins (namespace prefixes such as ``mixamorig:`` are
ignored), so an ambiguous name is read in the family the rest of the skeleton belongs to.
``overrides`` (the stages' ``skeleton`` param, role -> joint name) then replace or add
entries, which is how a skeleton no family knows is described. Each consumer states the
roles it needs (:data:`FEATURE_ROLES`, :data:`RETARGET_ROLES`); a missing one is an error
that lists the skeleton's joints and names the fix. Used by features, retarget, synthesis
and the human-motion export.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping
from typing import NamedTuple

#: Every role, in a fixed order (used for output columns and tables).
ROLES: tuple[str, ...] = (
    "pelvis", "spine", "chest", "neck", "head",
    "l_clavicle", "l_shoulder", "l_elbow", "l_wrist",
    "r_clavicle", "r_shoulder", "r_elbow", "r_wrist",
    "l_hip", "l_knee", "l_ankle", "l_toe",
    "r_hip", "r_knee", "r_ankle", "r_toe",
)  # fmt: skip

_LIMBS = ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")

#: Roles without which no feature can be computed (toes default to the ankles).
FEATURE_ROLES: tuple[str, ...] = (
    "pelvis", "neck", "head", *(f"{s}_{k}" for s in "lr" for k in _LIMBS),
)  # fmt: skip

#: Roles the retargeter maps onto robot keypoints and foot frames (pelvis = mid-hips and
#: chest = mid-shoulders are derived from them).
RETARGET_ROLES: tuple[str, ...] = (
    "head", *(f"{s}_{k}" for s in "lr" for k in (*_LIMBS, "toe")),
)  # fmt: skip


class Family(NamedTuple):
    """A skeleton family: role -> joint name."""

    name: str
    joints: dict[str, str]
    description: str


def _table(spine: dict[str, str], left: dict[str, str], right: dict[str, str]) -> dict[str, str]:
    out = dict(spine)
    out.update({f"l_{k}": v for k, v in left.items()})
    out.update({f"r_{k}": v for k, v in right.items()})
    return {r: out[r] for r in ROLES if r in out}


def _motionbuilder(spine: dict[str, str], toe: str) -> dict[str, str]:
    """The Motionbuilder/Mixamo naming (``LeftArm``, ``LeftUpLeg``, ``LeftShoulder`` = clavicle)."""
    limb = {
        "clavicle": "{}Shoulder", "shoulder": "{}Arm", "elbow": "{}ForeArm",
        "wrist": "{}Hand", "hip": "{}UpLeg", "knee": "{}Leg", "ankle": "{}Foot", "toe": toe,
    }  # fmt: skip
    return _table(
        spine,
        {k: v.format("Left") for k, v in limb.items()},
        {k: v.format("Right") for k, v in limb.items()},
    )


def _suffixed(fmt: dict[str, str], left: str, right: str) -> tuple[dict, dict]:
    return {k: v.format(left) for k, v in fmt.items()}, {k: v.format(right) for k, v in fmt.items()}


FAMILIES: tuple[Family, ...] = (
    Family(
        "cmu_bvh_motionbuilder",
        _motionbuilder(
            {
                "pelvis": "Hips",
                "spine": "LowerBack",
                "chest": "Spine1",
                "neck": "Neck",
                "head": "Head",
            },
            "{}ToeBase",
        ),  # fmt: skip
        "cgspeed 'Motionbuilder-friendly' CMU BVH (e.g. 01_01)",
    ),
    Family(
        "cmu_bvh_3dsmax",
        _table(
            {
                "pelvis": "Hips",
                "spine": "lowerback",
                "chest": "Chest2",
                "neck": "lowerneck",
                "head": "Head",
            },
            *_suffixed(
                {
                    "clavicle": "{}Collar",
                    "shoulder": "{}Shoulder",
                    "elbow": "{}Elbow",
                    "wrist": "{}Wrist",
                    "hip": "{}Hip",
                    "knee": "{}Knee",
                    "ankle": "{}Ankle",
                    "toe": "{}Toe",
                },
                "Left",
                "Right",
            ),
        ),  # fmt: skip
        "cgspeed '3dsMax-friendly' CMU BVH (e.g. 131_01)",
    ),
    Family(
        "cmu_asf",
        _table(
            {
                "pelvis": "root",
                "spine": "lowerback",
                "chest": "thorax",
                "neck": "lowerneck",
                "head": "head",
            },
            *_suffixed(
                {
                    "clavicle": "{}clavicle",
                    "shoulder": "{}humerus",
                    "elbow": "{}radius",
                    "wrist": "{}wrist",
                    "hip": "{}femur",
                    "knee": "{}tibia",
                    "ankle": "{}foot",
                    "toe": "{}toes",
                },
                "l",
                "r",
            ),
        ),  # fmt: skip
        "CMU ASF/AMC (e.g. 86.asf)",
    ),
    Family(
        "lafan1",
        _motionbuilder(
            {"pelvis": "Hips", "spine": "Spine", "chest": "Spine2", "neck": "Neck", "head": "Head"},
            "{}Toe",
        ),  # fmt: skip
        "Ubisoft LAFAN1 BVH (Hips, Spine..Spine2, LeftToe)",
    ),
    Family(
        "openloong",
        _motionbuilder(
            {"pelvis": "Hips", "spine": "Spine", "chest": "Spine2", "neck": "Neck", "head": "Head"},
            "{}ToeBase",
        ),  # fmt: skip
        "OpenLoong loong_retarget BVH and Mixamo (Hips, Spine..Spine2/3, LeftToeBase)",
    ),
    Family(
        "bandai",
        _table(
            {"pelvis": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head"},
            *_suffixed(
                {
                    "clavicle": "Shoulder_{}",
                    "shoulder": "UpperArm_{}",
                    "elbow": "LowerArm_{}",
                    "wrist": "Hand_{}",
                    "hip": "UpperLeg_{}",
                    "knee": "LowerLeg_{}",
                    "ankle": "Foot_{}",
                    "toe": "Toes_{}",
                },
                "L",
                "R",
            ),
        ),  # fmt: skip
        "Bandai Namco Research Motiondataset BVH",
    ),
    Family(
        "cc_base",
        _table(
            {
                "pelvis": "CC_Base_Hip",
                "spine": "CC_Base_Waist",
                "chest": "CC_Base_Spine02",
                "neck": "CC_Base_NeckTwist01",
                "head": "CC_Base_Head",
            },
            *_suffixed(
                {
                    "clavicle": "CC_Base_{}_Clavicle",
                    "shoulder": "CC_Base_{}_Upperarm",
                    "elbow": "CC_Base_{}_Forearm",
                    "wrist": "CC_Base_{}_Hand",
                    "hip": "CC_Base_{}_Thigh",
                    "knee": "CC_Base_{}_Calf",
                    "ankle": "CC_Base_{}_Foot",
                    "toe": "CC_Base_{}_ToeBase",
                },
                "L",
                "R",
            ),
        ),  # fmt: skip
        "iClone Character Creator (CC_Base_*) BVH",
    ),
    Family(
        "xsens_mvn",
        _table(
            {"pelvis": "Pelvis", "spine": "L3", "chest": "T8", "neck": "Neck", "head": "Head"},
            *_suffixed(
                {
                    "clavicle": "{}Shoulder",
                    "shoulder": "{}UpperArm",
                    "elbow": "{}ForeArm",
                    "wrist": "{}Hand",
                    "hip": "{}UpperLeg",
                    "knee": "{}LowerLeg",
                    "ankle": "{}Foot",
                    "toe": "{}Toe",
                },
                "Left",
                "Right",
            ),
        ),  # fmt: skip
        "Xsens MVN BVH (Pelvis, L3, T8, LeftUpperLeg)",
    ),
)

#: Role names of the retarget ``skeleton`` param before the vocabulary was unified.
_DEPRECATED_PREFIX = {"left_": "l_", "right_": "r_"}


class SkeletonError(ValueError):
    """The skeleton lacks roles a consumer needs, or an override is wrong (message has the fix)."""


class SkeletonMap(NamedTuple):
    """Role -> joint index for one skeleton (``-1`` where the role is absent)."""

    family: str
    index: dict[str, int]

    def has(self, role: str) -> bool:
        return self.index.get(role, -1) >= 0

    def joints(self, joint_names: Iterable[str]) -> dict[str, str]:
        """Role -> joint name of the present roles."""
        names = list(joint_names)
        return {r: names[i] for r, i in self.index.items() if i >= 0}


def _strip(name: str) -> str:
    """Drop a namespace prefix (``mixamorig:LeftUpLeg`` -> ``LeftUpLeg``)."""
    return name.rsplit(":", 1)[-1]


def _canonical_role(role: str) -> str:
    for old, new in _DEPRECATED_PREFIX.items():
        renamed = new + role[len(old) :]
        if role.startswith(old) and renamed in ROLES:
            warnings.warn(
                f"skeleton: role {role!r} is deprecated, write {renamed!r}",
                FutureWarning,
                stacklevel=3,
            )
            return renamed
    return role


def detect_family(joint_names: Iterable[str]) -> Family:
    """The family whose table names the most of these joints (first in table order on ties)."""
    present = {_strip(n) for n in joint_names}
    return max(FAMILIES, key=lambda f: sum(j in present for j in f.joints.values()))


def map_skeleton(
    joint_names: tuple[str, ...] | list[str],
    overrides: Mapping[str, str] | None = None,
    required: tuple[str, ...] = FEATURE_ROLES,
) -> SkeletonMap:
    """Resolve every role to a joint index: detected family, then ``overrides``.

    Raises:
        SkeletonError: an override names an unknown role or joint, or a ``required`` role
            is missing (the message lists the joints and how to name them).
    """
    names = list(joint_names)
    by_name = {_strip(n): i for i, n in enumerate(names)}
    exact = {n: i for i, n in enumerate(names)}
    family = detect_family(names)
    index = {r: by_name.get(family.joints.get(r, ""), -1) for r in ROLES}
    for role, joint in (overrides or {}).items():
        role = _canonical_role(role)
        if role not in ROLES:
            raise SkeletonError(f"skeleton: unknown role {role!r}; roles: {', '.join(ROLES)}")
        i = exact.get(joint, by_name.get(_strip(joint), -1))
        if i < 0:
            raise SkeletonError(
                f"skeleton: {role}={joint!r} is not a joint; joints: {', '.join(names)}"
            )
        index[role] = i
    missing = [r for r in required if index[r] < 0]
    if missing:
        raise SkeletonError(
            f"skeleton (closest family {family.name!r}) lacks roles {', '.join(missing)};"
            f" joints: {', '.join(names)}. Fix: name them with params skeleton: {{role: joint}}"
            " (roles in docs/skeleton.md), or add a Family to stages/motion/skeleton.py"
        )
    name = family.name if not overrides else f"{family.name}+overrides"
    return SkeletonMap(name, index)
