"""``runner robot frames NAME``: where every joint and every collision body of a robot is.

What a new robot.yaml needs read off the model: keypoint offsets sit on joint axes (so
each joint's origin and axis, in its parent link and in the base frame), sole points sit on
the underside of the foot's collision geometry (so each body's collision bounds).

* Joints (from the URDF, through Pinocchio, at q = 0 with the base at the identity): the
  joint frame's origin and its axis in the parent link's frame and in the base body's frame.
* Collision bounds (from the MJCF, through MuJoCo): per body, the axis-aligned box around
  its collision geoms (``contype`` or ``conaffinity`` non-zero), in the body's frame and in
  the base frame at q = 0.

``model_frames(urdf, mjcf)`` gives the same from the model files alone, before a
robot.yaml exists (the first step of adding a robot). Meshes use their vertices (exact); primitives the corners of
  their local bounding box (a box, a sphere's cube, a capsule's or cylinder's prism).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from stages.robot.model import Robot


def _r(v: np.ndarray, digits: int = 6) -> list[float]:
    return [round(float(x), digits) + 0.0 for x in v]


def joint_frames(model: Any, joint_names: list[str] | tuple[str, ...]) -> list[dict[str, Any]]:
    """Per joint of a Pinocchio model (free-flyer root): parent/child link, origin and axis
    in the parent link's frame and in the base frame, at q = 0."""
    import pinocchio as pin

    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q)
    out = []
    for name in joint_names:
        jid = model.getJointId(name)
        jframe = model.frames[model.getFrameId(name, pin.FrameType.JOINT)]
        parent = model.frames[jframe.parentFrame].name
        child = next(f.name for f in model.frames
                     if f.type == pin.FrameType.BODY and f.parentJoint == jid
                     and model.frames[f.parentFrame].name == name)  # fmt: skip
        o_base = data.oMi[jid]
        o_parent = data.oMf[model.getFrameId(parent)]
        J = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.WORLD)
        col = J[:, model.idx_vs[jid]]
        axis_base = col[3:] if np.linalg.norm(col[3:]) > 0 else col[:3]  # revolute / prismatic
        axis_base = axis_base / np.linalg.norm(axis_base)
        out.append({
            "joint": name,
            "type": model.joints[jid].shortname().replace("JointModel", "")
                    .replace("RevoluteUnaligned", "R(axis)").replace("PrismaticUnaligned", "P(axis)"),
            "parent": parent,
            "child": child,
            "origin_parent_m": _r(o_parent.rotation.T @ (o_base.translation - o_parent.translation)),
            "axis_parent": _r(o_parent.rotation.T @ axis_base),
            "origin_base_m": _r(o_base.translation),
            "axis_base": _r(axis_base),
        })  # fmt: skip
    return out


def _geom_points(m: Any, g: int) -> np.ndarray:
    """(N, 3) points bounding geom ``g`` in its body's frame."""
    import mujoco

    kind = mujoco.mjtGeom(int(m.geom_type[g]))
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mid = m.geom_dataid[g]
        local = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
    else:
        s = m.geom_size[g]
        half = {
            mujoco.mjtGeom.mjGEOM_SPHERE: (s[0], s[0], s[0]),
            mujoco.mjtGeom.mjGEOM_CAPSULE: (s[0], s[0], s[1] + s[0]),
            mujoco.mjtGeom.mjGEOM_CYLINDER: (s[0], s[0], s[1]),
            mujoco.mjtGeom.mjGEOM_BOX: (s[0], s[1], s[2]),
            mujoco.mjtGeom.mjGEOM_ELLIPSOID: (s[0], s[1], s[2]),
        }[kind]
        local = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * half
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.geom_quat[g])
    return local @ R.reshape(3, 3).T + m.geom_pos[g]


def collision_bounds(m: Any, base_body: str) -> list[dict[str, Any]]:
    """Per MuJoCo body with collision geoms: geom kinds and bounds in body and base frames,
    at the model's ``qpos0`` (joints at 0)."""
    import mujoco

    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    base = m.body(base_body).id
    Rb, pb = d.xmat[base].reshape(3, 3), d.xpos[base]
    collides = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
    out = []
    for b in range(1, m.nbody):
        geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b and collides[g]]
        if not geoms:
            continue
        pts = np.concatenate([_geom_points(m, g) for g in geoms])
        in_base = (pts @ d.xmat[b].reshape(3, 3).T + d.xpos[b] - pb) @ Rb
        kinds = [mujoco.mjtGeom(m.geom_type[g]).name.removeprefix("mjGEOM_").lower() for g in geoms]
        out.append({
            "body": m.body(b).name,
            "geoms": kinds,
            "min_body_m": _r(pts.min(axis=0), 4), "max_body_m": _r(pts.max(axis=0), 4),
            "min_base_m": _r(in_base.min(axis=0), 4), "max_base_m": _r(in_base.max(axis=0), 4),
        })  # fmt: skip
    return out


def robot_frames(robot: Robot) -> dict[str, Any]:
    """The ``robot frames --json`` object of a configured robot."""
    return {
        "robot": robot.name,
        "base_body": robot.config.base_body,
        "joints": joint_frames(robot.pin_model, robot.joint_names),
        "collision_bounds": collision_bounds(robot.mj_model, robot.config.base_body),
    }


def model_frames(urdf: Path, mjcf: Path | None = None) -> dict[str, Any]:
    """The same from the model files alone, before any robot.yaml exists: every non-fixed
    URDF joint in URDF order, the root link as base, bounds when an MJCF is given."""
    import mujoco
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    base = next(f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == 1)
    return {
        "robot": urdf.stem,
        "base_body": base,
        "joints": joint_frames(model, [model.names[j] for j in range(2, model.njoints)]),
        "collision_bounds": [] if mjcf is None
        else collision_bounds(mujoco.MjModel.from_xml_path(str(mjcf)), base),
    }  # fmt: skip


def _v(x: list[float], width: int = 7, digits: int = 4) -> str:
    return " ".join(f"{c:{width}.{digits}f}" for c in x)


def format_frames(result: dict[str, Any]) -> str:
    """The readable table of ``robot frames``."""
    lines = [
        f"robot {result['robot']}: joints at q = 0, base body {result['base_body']!r} at the"
        " identity (m; axes are unit vectors)",
        "",
        f"{'joint':<28}{'type':<11}{'parent -> child':<46}"
        f"{'origin in parent':>24}  {'axis in parent':>22}  {'origin in base':>24}"
        f"  {'axis in base':>22}",
    ]
    for j in result["joints"]:
        lines.append(
            f"{j['joint']:<28}{j['type']:<11}{j['parent'] + ' -> ' + j['child']:<46}"
            f"{_v(j['origin_parent_m'])} | {_v(j['axis_parent'])} | {_v(j['origin_base_m'])}"
            f" | {_v(j['axis_base'])}"
        )
    lines += [
        "",
        "collision bounds (axis-aligned box around the body's collision geoms):",
        f"{'body':<28}{'geoms':<16}{'min in body':>24}  {'max in body':>24}"
        f"  {'min in base':>24}  {'max in base':>24}",
    ]
    for b in result["collision_bounds"]:
        kinds = ",".join(sorted(set(b["geoms"])))
        lines.append(
            f"{b['body']:<28}{kinds + ' x' + str(len(b['geoms'])):<16}{_v(b['min_body_m'])} |"
            f" {_v(b['max_body_m'])} | {_v(b['min_base_m'])} | {_v(b['max_base_m'])}"
        )
    return "\n".join(lines)
