"""A configured robot: its YAML config plus lazily built Pinocchio and MuJoCo models.

Joints are matched between the models and the config by NAME only: Qinglong's MJCF qpos
order (head, right arm, left arm, waist, right leg, left leg) differs from its URDF order
(left arm, right arm, head, waist, left leg, right leg), and nothing here assumes either.

Vector layouts used across the project (all joint vectors are in ``robot.joint_names``
order, the "config order"):

- config joints ``(n,)`` rad, in ``robot.joint_names`` order;
- Pinocchio ``q`` ``(7 + n,)``: base position, base quaternion **xyzw**, joints in
  Pinocchio (URDF depth-first) order; ``v`` ``(6 + n,)``;
- MuJoCo ``qpos`` ``(7 + n,)``: base position, base quaternion **wxyz**, joints in MJCF order;
- CasADi ``q`` ``(7 + n,)``: base position, base quaternion **wxyz**, joints in config order
  (see ``casadi_kin.py``).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np

from stages.robot.config import KEYPOINTS, RobotConfig, RobotConfigError, load_config

if TYPE_CHECKING:
    import mujoco
    import pinocchio as pin

_T = TypeVar("_T")


class JointLimits(NamedTuple):
    """Per-joint limits in config order, after the YAML overrides."""

    lower_rad: np.ndarray  # (n,)
    upper_rad: np.ndarray  # (n,)
    velocity_rad_s: np.ndarray  # (n,)
    torque_nm: np.ndarray  # (n,)


class KeypointFrame(NamedTuple):
    """A keypoint resolved onto the moving body that carries it.

    ``body`` is the URDF link named in the YAML (possibly a fixed link), ``moving_body``
    the link of the joint that moves it (also a MuJoCo body), and ``offset_m`` /
    ``rotation`` the keypoint pose in ``moving_body``'s frame.
    """

    name: str
    body: str
    moving_body: str
    joint_id: int  # Pinocchio joint carrying the point
    offset_m: np.ndarray  # (3,) in moving_body frame
    rotation: np.ndarray  # (3, 3) body frame in moving_body frame


def mjcf_actuator_joints(path: Path) -> list[str]:
    """Joint names of the MJCF's actuators in file order, following ``<include>``s."""
    order: list[str] = []

    def walk(p: Path) -> None:
        root = ET.parse(p).getroot()
        for el in root.iter():
            if el.tag == "include":
                walk(p.parent / el.attrib["file"])
            elif el.tag == "actuator":
                order.extend(a.attrib["joint"] for a in el if "joint" in a.attrib)

    walk(path)
    return order


class Robot:
    """One robot: config, models (built on first use) and name-based joint maps."""

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self.name = config.name
        self._check_files()
        model = self.pin_model  # cheap (ms); needed for every name check below
        self._pin_joint_names = [model.names[j] for j in range(2, model.njoints)]
        self._bodies = [f.name for f in model.frames if f.type == _pin().FrameType.BODY]
        self.joint_names: tuple[str, ...] = self._joint_order()
        self._check_names()
        self.keypoints: dict[str, KeypointFrame] = {
            k: self._resolve_keypoint(k) for k in self.config.keypoints
        }
        self.chain_joints: dict[str, tuple[str, ...]] = self._derive_chains()
        self._derived: dict[Callable[[Robot], Any], Any] = {}

    def derived(self, build: Callable[[Robot], _T]) -> _T:
        """``build(self)``, computed once per Robot object and kept on it.

        Models derived from a robot (kinematics, per-frame functions) live and die with the
        robot they describe: no module-level table that keeps robots alive or can hand one
        robot's model to another that reuses its ``id``.
        """
        if build not in self._derived:
            self._derived[build] = build(self)
        return self._derived[build]

    # ------------------------------------------------------------------ models
    @cached_property
    def pin_model(self) -> pin.Model:
        """Pinocchio model from the URDF with a free-flyer root joint (``root_joint``)."""
        pin = _pin()
        return pin.buildModelFromUrdf(str(self.config.urdf_path), pin.JointModelFreeFlyer())

    @cached_property
    def mj_model(self) -> mujoco.MjModel:
        """MuJoCo model of the floor scene, with the YAML limit overrides written into it.

        Position overrides go to ``jnt_range``, torque overrides to ``jnt_actfrcrange``
        (MuJoCo has no joint velocity limit); ``self_collision_exclude`` pairs become MJCF
        ``<exclude>`` elements. Joint names are checked against the URDF's.
        """
        try:
            model = self.mj_spec().compile()
        except ValueError as exc:
            raise RobotConfigError(f"{self.config.mjcf_path}: {exc}") from None
        names = {model.joint(j).name for j in range(model.njnt)}
        missing = [j for j in self.joint_names if j not in names]
        if missing:
            raise RobotConfigError(
                f"{self.config.mjcf_path}: joints {missing} of the URDF are not in the MJCF;"
                f" MJCF joints: {sorted(names)}"
            )
        for name, o in self.config.limits.items():  # the YAML overrides hold in MuJoCo too
            jid = model.joint(name).id
            if o.position_rad is not None:
                model.jnt_range[jid] = o.position_rad
                model.jnt_limited[jid] = 1
            if o.torque_nm is not None:
                model.jnt_actfrcrange[jid] = (-o.torque_nm, o.torque_nm)
                model.jnt_actfrclimited[jid] = 1
        return model

    def mj_spec(self) -> mujoco.MjSpec:
        """A fresh ``MjSpec`` of the floor scene with robot.yaml's ``self_collision_exclude``
        pairs added (for models derived from it, e.g. a fixed base; limits are not in it)."""
        import mujoco

        spec = mujoco.MjSpec.from_file(str(self.config.mjcf_path))
        for ex in self.config.self_collision_exclude:
            spec.add_exclude(bodyname1=ex.bodies[0], bodyname2=ex.bodies[1])
        return spec

    # -------------------------------------------------------------- joint maps
    @property
    def n_joints(self) -> int:
        """Number of actuated joints."""
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        """Index of a joint in config order."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise RobotConfigError(
                f"{self.name}: no joint {name!r}; joints: {list(self.joint_names)}"
            ) from None

    @cached_property
    def pin_q_index(self) -> np.ndarray:
        """``(n,)`` index into Pinocchio ``q`` of each config joint."""
        m = self.pin_model
        return np.array([m.idx_qs[m.getJointId(n)] for n in self.joint_names])

    @cached_property
    def pin_v_index(self) -> np.ndarray:
        """``(n,)`` index into Pinocchio ``v`` of each config joint."""
        m = self.pin_model
        return np.array([m.idx_vs[m.getJointId(n)] for n in self.joint_names])

    @cached_property
    def mj_qpos_index(self) -> np.ndarray:
        """``(n,)`` index into MuJoCo ``qpos`` of each config joint."""
        m = self.mj_model
        return np.array([m.jnt_qposadr[m.joint(n).id] for n in self.joint_names])

    @cached_property
    def mj_dof_index(self) -> np.ndarray:
        """``(n,)`` index into MuJoCo ``qvel`` of each config joint."""
        m = self.mj_model
        return np.array([m.jnt_dofadr[m.joint(n).id] for n in self.joint_names])

    @cached_property
    def mj_actuator_index(self) -> np.ndarray:
        """``(n,)`` index into MuJoCo ``ctrl`` of the actuator driving each config joint."""
        import mujoco

        m = self.mj_model
        by_joint = {
            m.joint(m.actuator_trnid[a, 0]).name: a
            for a in range(m.nu)
            if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        }
        missing = [j for j in self.joint_names if j not in by_joint]
        if missing:
            raise RobotConfigError(f"{self.config.mjcf_path}: no actuator for joints {missing}")
        return np.array([by_joint[j] for j in self.joint_names])

    def q_pin(self, base_pos_m: Any, base_quat_wxyz: Any, joints_rad: Any) -> np.ndarray:
        """Pinocchio ``q`` from base pose (quaternion wxyz) and config-order joints."""
        q = np.zeros(self.pin_model.nq)
        w, x, y, z = np.asarray(base_quat_wxyz, dtype=float)
        q[:3] = base_pos_m
        q[3:7] = (x, y, z, w)
        q[self.pin_q_index] = joints_rad
        return q

    def qpos_mj(self, base_pos_m: Any, base_quat_wxyz: Any, joints_rad: Any) -> np.ndarray:
        """MuJoCo ``qpos`` from base pose (quaternion wxyz) and config-order joints."""
        q = np.zeros(self.mj_model.nq)
        q[:3] = base_pos_m
        q[3:7] = base_quat_wxyz
        q[self.mj_qpos_index] = joints_rad
        return q

    def joints_from_qpos_mj(self, qpos: np.ndarray) -> np.ndarray:
        """Config-order joints ``(..., n)`` from MuJoCo ``qpos`` ``(..., nq)``."""
        return np.asarray(qpos)[..., self.mj_qpos_index]

    # ----------------------------------------------------------------- limits
    @cached_property
    def limits(self) -> JointLimits:
        """Limits from the URDF (via Pinocchio), with the YAML ``limits`` overrides applied."""
        m = self.pin_model
        lo = m.lowerPositionLimit[self.pin_q_index].copy()
        hi = m.upperPositionLimit[self.pin_q_index].copy()
        vel = m.velocityLimit[self.pin_v_index].copy()
        tau = m.effortLimit[self.pin_v_index].copy()
        for name, o in self.config.limits.items():
            i = self.joint_index(name)
            if o.position_rad is not None:
                lo[i], hi[i] = o.position_rad
            if o.velocity_rad_s is not None:
                vel[i] = o.velocity_rad_s
            if o.torque_nm is not None:
                tau[i] = o.torque_nm
        return JointLimits(lo, hi, vel, tau)

    @cached_property
    def rest_pose(self) -> np.ndarray:
        """``(n,)`` rest joint angles (rad, config order): YAML ``rest_pose_rad``, else 0."""
        q = np.zeros(self.n_joints)
        for name, v in self.config.rest_pose_rad.items():
            q[self.joint_index(name)] = v
        lim = self.limits
        bad = [
            self.joint_names[i] for i in np.flatnonzero((q < lim.lower_rad) | (q > lim.upper_rad))
        ]
        if bad:
            raise RobotConfigError(f"{self.name}: rest_pose_rad outside the limits for {bad}")
        return q

    @cached_property
    def pd_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """``(kp, kd)`` per joint in config order (N m/rad, N m s/rad); first rule wins."""
        kp, kd = np.zeros(self.n_joints), np.zeros(self.n_joints)
        for i, name in enumerate(self.joint_names):
            rule = next((r for r in self.config.pd_gains if re.fullmatch(r.match, name)), None)
            kp[i], kd[i] = rule.kp, rule.kd  # every joint is covered: checked at load
        return kp, kd

    # --------------------------------------------------------------- geometry
    @property
    def bodies(self) -> list[str]:
        """Every URDF link name (Pinocchio body frames), fixed links included."""
        return list(self._bodies)

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """Keypoint names: the required ones in ``KEYPOINTS`` order, then any extras."""
        extra = tuple(k for k in self.config.keypoints if k not in KEYPOINTS)
        return KEYPOINTS + extra

    def path_joints(self, body_from: str, body_to: str) -> tuple[str, ...]:
        """Actuated joints crossed walking the tree from ``body_from`` to ``body_to``.

        Going down the tree a body's own joint is crossed on entering it (so ``body_to``'s
        joint is included, ``body_from``'s is not); going up it is crossed on leaving it
        (the path pelvis -> chest of Qinglong crosses waist yaw, roll, pitch in that order).
        """
        m = self.pin_model
        ja = self._body_joint(body_from)
        jb = self._body_joint(body_to)
        sa = list(m.supports[ja])
        sb = list(m.supports[jb])
        common = [j for j in sa if j in sb]
        up = [j for j in reversed(sa) if j not in common]  # from body_from toward the root
        down = [j for j in sb if j not in common]  # from the ancestor toward body_to
        return tuple(m.names[j] for j in up + down if j > 1)

    # ---------------------------------------------------------------- private
    def _body_joint(self, body: str) -> int:
        m = self.pin_model
        return int(m.frames[m.getFrameId(body, _pin().FrameType.BODY)].parentJoint)

    def _check_files(self) -> None:
        for label, p in (("urdf", self.config.urdf_path), ("mjcf", self.config.mjcf_path)):
            if not p.is_file():
                raise RobotConfigError(f"{self.config.root / 'robot.yaml'}: {label}: no file {p}")

    def _joint_order(self) -> tuple[str, ...]:
        urdf_joints = set(self._pin_joint_names)
        order = (
            list(self.config.joints)
            if self.config.joints
            else mjcf_actuator_joints(self.config.mjcf_path)
        )
        extra = [j for j in order if j not in urdf_joints]
        missing = sorted(urdf_joints - set(order))
        if extra or missing:
            src = "joints" if self.config.joints else f"actuators of {self.config.mjcf}"
            raise RobotConfigError(
                f"{self.name}: {src} do not match the URDF's actuated joints: not in URDF {extra},"
                f" missing {missing}"
            )
        return tuple(order)

    def _yaml(self) -> Path:
        return self.config.root / "robot.yaml"

    def _check_names(self) -> None:
        cfg, where = self.config, self._yaml()
        bodies = set(self._bodies)

        def need_body(key: str, body: str) -> None:
            if body not in bodies:
                raise RobotConfigError(
                    f"{where}: {key}: body {body!r} is not in {cfg.urdf}; its bodies are:"
                    f" {', '.join(self._bodies)}"
                )

        need_body("base_body", cfg.base_body)
        root_link = next(
            f.name
            for f in self.pin_model.frames
            if f.type == _pin().FrameType.BODY and f.parentJoint == 1
        )
        if cfg.base_body != root_link:
            raise RobotConfigError(
                f"{where}: base_body: {cfg.base_body!r} is not the URDF root link {root_link!r}"
                " (the free-flyer is attached to the root link)"
            )
        for k, kp in cfg.keypoints.items():
            need_body(f"keypoints.{k}.body", kp.body)
        for side, foot in cfg.feet.items():
            need_body(f"feet.{side}.body", foot.body)
        for c, shape in cfg.collision.items():
            need_body(f"collision.{c}.body", shape.body)
        for i, ex in enumerate(cfg.self_collision_exclude):
            for body in ex.bodies:
                need_body(f"self_collision_exclude[{i}].bodies", body)
        joints = set(self.joint_names)
        for section, names in (("limits", cfg.limits), ("rest_pose_rad", cfg.rest_pose_rad)):
            bad = [n for n in names if n not in joints]
            if bad:
                raise RobotConfigError(
                    f"{where}: {section}: unknown joints {bad}; joints: {list(self.joint_names)}"
                )
        uncovered = [
            n for n in self.joint_names if not any(re.fullmatch(r.match, n) for r in cfg.pd_gains)
        ]
        if uncovered:
            raise RobotConfigError(f"{where}: pd_gains: no rule matches joints {uncovered}")

    def _resolve_keypoint(self, name: str) -> KeypointFrame:
        pin = _pin()
        m = self.pin_model
        kp = self.config.keypoints[name]
        frame = m.frames[m.getFrameId(kp.body, pin.FrameType.BODY)]
        jid = int(frame.parentJoint)
        moving = next(
            f.name
            for f in m.frames
            if f.type == pin.FrameType.BODY
            and f.parentJoint == jid
            and np.allclose(f.placement.homogeneous, np.eye(4))
        )
        offset = frame.placement.act(np.asarray(kp.offset_m, dtype=float))
        return KeypointFrame(name, kp.body, moving, jid, offset, frame.placement.rotation.copy())

    def _derive_chains(self) -> dict[str, tuple[str, ...]]:
        out: dict[str, tuple[str, ...]] = {}
        owner: dict[str, str] = {}
        for cname, chain in self.config.chains.items():
            if chain.joints is not None:
                joints = tuple(chain.joints)
                bad = [j for j in joints if j not in self.joint_names]
                if bad:
                    raise RobotConfigError(f"{self._yaml()}: chains.{cname}.joints: unknown {bad}")
            else:
                first = self.keypoints[chain.points[0]].moving_body
                last = self.keypoints[chain.points[-1]].moving_body
                joints = self.path_joints(first, last)
            for j in joints:
                if j in owner:
                    raise RobotConfigError(
                        f"{self._yaml()}: chains: joint {j!r} is in both {owner[j]!r} and {cname!r}"
                    )
                owner[j] = cname
            out[cname] = joints
        return out


def _pin() -> Any:
    import pinocchio

    return pinocchio


def load_robot(name_or_path: str | Path, root: Path | None = None) -> Robot:
    """Load a robot by name (``robots/<name>/robot.yaml``) or from a robot.yaml path
    (relative to ``root``, see ``config.find_robot_yaml``).

    The YAML is parsed and checked against the URDF at once (Pinocchio builds in ms);
    the MuJoCo model is compiled on first use of ``robot.mj_model`` (~2 s with meshes).
    """
    return Robot(load_config(name_or_path, root))
