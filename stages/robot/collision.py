"""Self-collision of a robot in MuJoCo: which of its own bodies touch, per pose.

Contacts come from MuJoCo's own collision pipeline on ``robot.mj_model`` (``mj_kinematics``
then ``mj_collision``: the contact filters of the MJCF apply, i.e. ``contype`` /
``conaffinity``, parent-child pairs and ``<exclude>``, plus robot.yaml's
``self_collision_exclude`` pairs, which ``robot.mj_model`` carries as excludes). A
self-contact is a contact whose two geoms are both on robot bodies (not the world); with the
shipped models' zero geom margins that means the geoms touch or overlap (``dist <= 0``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from stages.robot.model import Robot


class CollisionScan(NamedTuple):
    """Per-frame contacts of a trajectory: floor penetration and self-contacts."""

    floor_depth_m: np.ndarray  # (T,) deepest robot geom below a world plane, >= 0
    floor_body: list[str]  # (T,) MuJoCo body of that geom ("" when none)
    self_pairs: list[dict[str, float]]  # (T,) "bodyA|bodyB" (sorted names) -> deepest dist, m


def pair_name(model: Any, geom_a: int, geom_b: int) -> str:
    """``"bodyA|bodyB"`` of two geoms, body names sorted."""
    a, b = sorted(model.body(model.geom_bodyid[g]).name for g in (geom_a, geom_b))
    return f"{a}|{b}"


def scan_contacts(robot: Robot, qpos: np.ndarray) -> CollisionScan:
    """MuJoCo contacts of every frame of ``qpos`` (T, 7 + n: base xyz, quat wxyz, joints)."""
    import mujoco

    model = robot.mj_model
    data = mujoco.MjData(model)
    planes = model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    on_robot = model.geom_bodyid != 0
    qpos = np.atleast_2d(qpos)
    depth = np.zeros(qpos.shape[0])
    bodies = [""] * qpos.shape[0]
    pairs: list[dict[str, float]] = []
    for t in range(qpos.shape[0]):
        data.qpos[:] = robot.qpos_mj(qpos[t, :3], qpos[t, 3:7], qpos[t, 7:])
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        frame: dict[str, float] = {}
        for c in data.contact[: data.ncon]:
            g1, g2, dist = int(c.geom1), int(c.geom2), float(c.dist)
            if planes[g1] != planes[g2]:
                if -dist > depth[t]:
                    depth[t] = -dist
                    bodies[t] = model.body(model.geom_bodyid[g2 if planes[g1] else g1]).name
            elif on_robot[g1] and on_robot[g2]:
                key = pair_name(model, g1, g2)
                frame[key] = min(frame.get(key, dist), dist)
        pairs.append(frame)
    return CollisionScan(depth, bodies, pairs)


def self_contacts_at(robot: Robot, joints: np.ndarray) -> dict[str, float]:
    """Self-contact pairs of one joint configuration (base upright, 2 m above the floor)."""
    base = np.array([0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0])
    return scan_contacts(robot, np.concatenate([base, joints])[None]).self_pairs[0]


def rest_pose_report(robot: Robot) -> dict[str, Any]:
    """The rest pose against the joint limits and against self-collision (and q = 0's contacts).

    ``ok`` is false when a rest joint is outside its limits or a non-excluded pair touches
    at rest. Pairs touching at q = 0 are listed too: a pair touching at zero or at rest is
    a model artefact to declare in ``self_collision_exclude`` (with a reason).
    """
    q = np.zeros(robot.n_joints)
    for name, v in robot.config.rest_pose_rad.items():
        q[robot.joint_index(name)] = v
    lim = robot.limits
    outside = {
        robot.joint_names[i]: [float(q[i]), float(lim.lower_rad[i]), float(lim.upper_rad[i])]
        for i in np.flatnonzero((q < lim.lower_rad) | (q > lim.upper_rad))
    }
    at_rest = self_contacts_at(robot, q)
    at_zero = self_contacts_at(robot, np.zeros(robot.n_joints))
    return {
        "outside_limits": outside,  # joint -> [value, lower, upper]
        "self_contacts": at_rest,  # pair -> deepest distance, m (<= 0)
        "self_contacts_at_zero": at_zero,
        "excluded_pairs": [
            "|".join(sorted(ex.bodies)) for ex in robot.config.self_collision_exclude
        ],
        "ok": not outside and not at_rest,
    }
