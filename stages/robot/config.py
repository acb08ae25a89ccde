"""The ``robot.yaml`` schema: everything about a robot that is data, not code.

A robot is a folder ``robots/<name>/`` holding its model files and one ``robot.yaml``.
This module only parses and checks the YAML against itself (keys, types, units); the
checks that need the models (does a keypoint's body exist?) live in ``model.py``, which
reports them with the model's own names. Importing this module is cheap (pydantic + yaml).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from runner.errors import StageError
from runner.stage import ParamProblem

Vec3 = tuple[float, float, float]

#: Required keypoint names: the root ``pelvis`` plus the seed's 14 key points (dissertation
#: 5.4 counts 14 and names none; the issue lists these). Same order everywhere.
KEYPOINTS: tuple[str, ...] = (
    "pelvis",
    "chest",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_foot",
)

#: Workspace limbs (seed 2.7) and the stage's summary keys.
LIMBS: tuple[str, ...] = ("left_arm", "right_arm", "left_leg", "right_leg")


class RobotConfigError(StageError):
    """robot.yaml is wrong or does not match the robot's model files."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Keypoint(_Strict):
    """A point rigidly attached to a model body (a URDF link, fixed links allowed).

    ``offset_m`` is expressed in the body's frame. The keypoint's rotation is the body's.
    """

    body: str
    offset_m: Vec3 = (0.0, 0.0, 0.0)


class Chain(_Strict):
    """A kinematic chain through consecutive keypoints (seed 5.4: 9 chains).

    ``joints`` defaults to the joints on the model-tree path from the body of the first
    point (exclusive) to the body of the last point (inclusive); give it only to override.
    """

    points: tuple[str, ...] = Field(min_length=2)
    joints: tuple[str, ...] | None = None


class JointLimitOverride(_Strict):
    """Replace limits read from the model for one joint; ``reason`` is mandatory."""

    position_rad: tuple[float, float] | None = None
    velocity_rad_s: float | None = Field(default=None, gt=0)
    torque_nm: float | None = Field(default=None, gt=0)
    reason: str

    @field_validator("position_rad")
    @classmethod
    def _ordered(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None and not v[0] < v[1]:
            raise ValueError(f"position_rad lower {v[0]} must be below upper {v[1]}")
        return v


class PdRule(_Strict):
    """PD gains for every joint whose name fully matches the regex ``match``."""

    match: str
    kp: float = Field(gt=0)  # N m / rad
    kd: float = Field(ge=0)  # N m s / rad

    @field_validator("match")
    @classmethod
    def _regex(cls, v: str) -> str:
        try:
            re.compile(v)
        except re.error as exc:
            raise ValueError(f"bad regex {v!r}: {exc}") from None
        return v


class Foot(_Strict):
    """A foot: its body and sole contact points (body frame, m) for ground constraints."""

    body: str
    sole_points_m: tuple[Vec3, ...] = Field(min_length=1)


class CollisionShape(_Strict):
    """A self-collision primitive on a body: a sphere (one point) or capsule (two)."""

    body: str
    kind: Literal["sphere", "capsule"]
    points_m: tuple[Vec3, ...]
    radius_m: float = Field(gt=0)

    @model_validator(mode="after")
    def _n_points(self) -> CollisionShape:
        need = 1 if self.kind == "sphere" else 2
        if len(self.points_m) != need:
            raise ValueError(f"a {self.kind} needs {need} point(s), got {len(self.points_m)}")
        return self


class CollisionExclusion(_Strict):
    """A body pair whose self-contacts are model artefacts (they touch at rest or at zero).

    Written into ``robot.mj_model`` as an MJCF ``<exclude>``, so neither the simulation nor
    the self-collision metrics see the pair. ``reason`` says why it is an artefact.
    """

    bodies: tuple[str, str]
    reason: str = Field(min_length=1)


class Limb(_Strict):
    """A workspace limb: end point ``end`` moving relative to the body of ``base``."""

    base: str
    end: str


class RobotConfig(_Strict):
    """The parsed ``robot.yaml`` (see docs/robots.md for every key)."""

    name: str
    description: str = ""
    urdf: str
    mjcf: str
    base_body: str
    joints: tuple[str, ...] | None = None
    keypoints: dict[str, Keypoint]
    chains: dict[str, Chain]
    limits: dict[str, JointLimitOverride] = {}
    rest_pose_rad: dict[str, float] = {}
    pd_gains: tuple[PdRule, ...] = Field(min_length=1)
    feet: dict[Literal["left", "right"], Foot]
    collision: dict[str, CollisionShape] = {}
    self_collision_exclude: tuple[CollisionExclusion, ...] = ()
    workspace: dict[str, Limb] = {}

    #: Folder of the robot.yaml; model paths are relative to it. Set by ``load_config``.
    root: Path = Path(".")

    @model_validator(mode="after")
    def _self_consistent(self) -> RobotConfig:
        missing = [k for k in KEYPOINTS if k not in self.keypoints]
        if missing:
            raise ValueError(f"keypoints: missing {missing}; the 14 required are {list(KEYPOINTS)}")
        for cname, chain in self.chains.items():
            for end in chain.points:
                if end not in self.keypoints:
                    raise ValueError(
                        f"chains.{cname}: unknown keypoint {end!r}; known: {sorted(self.keypoints)}"
                    )
        for lname, limb in self.workspace.items():
            if lname not in LIMBS:
                raise ValueError(f"workspace: unknown limb {lname!r}; use {list(LIMBS)}")
            for end in (limb.base, limb.end):
                if end not in self.keypoints:
                    raise ValueError(
                        f"workspace.{lname}: unknown keypoint {end!r}; known: {sorted(self.keypoints)}"
                    )
        if self.joints is not None and len(set(self.joints)) != len(self.joints):
            raise ValueError("joints: a joint is listed twice")
        return self

    @property
    def urdf_path(self) -> Path:
        """Absolute path of the URDF (loaded by Pinocchio)."""
        return (self.root / self.urdf).resolve()

    @property
    def mjcf_path(self) -> Path:
        """Absolute path of the MJCF scene with a floor (loaded by MuJoCo)."""
        return (self.root / self.mjcf).resolve()


def robots_dir() -> Path:
    """The project's ``robots/`` folder, located relative to the installed package."""
    import stages

    return Path(stages.__file__).resolve().parents[1] / "robots"


def known_robots() -> list[str]:
    """Names of the project's robots: the folders of ``robots/`` that hold a robot.yaml."""
    return sorted(d.name for d in robots_dir().glob("*") if (d / "robot.yaml").is_file())


def is_robot_path(ref: str | Path) -> bool:
    """A robot param is a path when it contains ``/`` or names a YAML file; else a name."""
    return isinstance(ref, Path) or "/" in ref or ref.endswith((".yaml", ".yml"))


def find_robot_yaml(ref: str | Path, root: Path | None = None) -> Path:
    """The robot.yaml a robot param means: the one rule every stage and command uses.

    A bare name is a project robot, ``robots/<name>/robot.yaml``; a value containing ``/``
    (or ending in ``.yaml``) is a robot.yaml or a folder holding one, relative to ``root``
    (the pipeline file's folder; the working directory when None).
    """
    if is_robot_path(ref):
        p = Path(ref).expanduser()
        p = p if p.is_absolute() else (root or Path.cwd()) / p
        if p.is_file() and p.suffix in (".yaml", ".yml"):
            return p.resolve()
        if (p / "robot.yaml").is_file():
            return (p / "robot.yaml").resolve()
        what = "neither a robot.yaml nor a folder with one" if p.exists() else "no such file"
        raise RobotConfigError(
            f"robot {str(ref)!r}: {p} is {what}; give a robot folder or its robot.yaml,"
            f" or a project robot by name ({', '.join(known_robots())})"
        )
    cand = robots_dir() / ref / "robot.yaml"
    if cand.is_file():
        return cand
    from runner.errors import closest

    known = known_robots()
    close = closest(ref, known)
    hint = f", did you mean {close!r}?" if close else ""
    raise RobotConfigError(
        f"unknown robot {ref!r}{hint} (known robots: {', '.join(known)}, in {robots_dir()};"
        " a robot elsewhere is a path containing '/', relative to the pipeline file)"
    )


def unknown_robots(params: Any, root: Path, *names: str) -> list[ParamProblem]:
    """For ``Stage.check``: a problem for each of the ``names`` params naming no robot.

    Params left empty (None or "": "the robot the input names") are skipped.
    """
    problems = []
    for name in names:
        ref = getattr(params, name)
        if ref:
            try:
                find_robot_yaml(ref, root)
            except RobotConfigError as exc:
                problems.append(ParamProblem(name, str(exc)))
    return problems


def load_config(name_or_path: str | Path, root: Path | None = None) -> RobotConfig:
    """Parse and check a robot.yaml (no model loading); ``find_robot_yaml`` resolves the name."""
    path = find_robot_yaml(name_or_path, root)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise RobotConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise RobotConfigError(f"{path}: expected a mapping at top level")
    try:
        return RobotConfig(**raw, root=path.parent)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(x) for x in first["loc"]) or "(top level)"
        raise RobotConfigError(
            f"{path}: {where}: {first['msg']} ({len(exc.errors())} error(s) in total)"
        ) from None
