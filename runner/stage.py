"""The stage contract: what a plugin author implements.

A stage is a class with a type name, a version, a params schema and one ``run`` method
that reads its input artifacts and writes its outputs into a directory it is given. That
is the whole contract (two things to write: ``Params`` and ``run``), in the spirit of
mink's two-method ``Task``. Everything else (caching, fan-out, scheduling, where the
files end up) belongs to the engine.

Stage modules are imported on every ``runner`` call, so they must be cheap to import:
import heavy libraries (casadi, pinocchio, mujoco, matplotlib, scipy) inside ``run`` or in
helper modules that ``run`` imports.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict

from runner.errors import ParamProblem, StageError


class Params(BaseModel):
    """Base class of every stage's params schema: unknown keys are errors, values frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class NoParams(Params):
    """Params schema of a stage that takes none."""


@dataclass(frozen=True)
class Inputs:
    """What one task of a stage receives.

    ``paths`` maps item id to the primary input of the task: a dataset file (or ROS 2 bag
    folder) when the input is a dataset, the upstream task's output directory when the
    input is a stage. A fan-out task has one entry, a gather task has every item of its
    input, a stage without ``input`` has none. ``side`` holds the named ``side_inputs`` of
    the stage, each as a full item-id-to-path mapping. ``root`` is the pipeline file's
    folder, against which relative paths in params are resolved.
    """

    item: str
    paths: dict[str, Path]
    side: dict[str, dict[str, Path]] = field(default_factory=dict)
    root: Path = Path(".")

    @property
    def path(self) -> Path:
        """The single primary input of a fan-out task."""
        if len(self.paths) != 1:
            raise StageError(
                f"item {self.item!r}: expected exactly one input, got {len(self.paths)}"
                " (is this a gather stage?)"
            )
        return next(iter(self.paths.values()))

    def resolve(self, path: str | Path) -> Path:
        """Resolve a path written in the pipeline file against the pipeline's folder."""
        p = Path(path)
        return p if p.is_absolute() else self.root / p


class Stage(ABC):
    """Base class of every stage type.

    Class attributes:
        name: the type name used in ``uses:`` of pipeline.yaml.
        version: bump it when the meaning of the outputs changes without a code change
            (code changes already invalidate the cache through the code fingerprint).
        Params: the pydantic params schema (a subclass of ``runner.Params``).
        gather: True when one task receives every item of the input (a motion graph needs
            every segment); False (the default) runs one task per input item.
        outputs: the files a task writes, for the docs and ``runner plugins``.
        libraries: distributions whose versions are part of the cache key.
        file_params: names of params whose string value is a path (relative to the
            pipeline file's folder) to a file the outputs depend on: the default ``check``
            reports it when it names nothing, the default ``depends_on`` hashes it into
            the cache key. Params left empty or given inline (not a string) are skipped.
    """

    name: ClassVar[str]
    version: ClassVar[str] = "1"
    Params: ClassVar[type[Params]] = NoParams
    gather: ClassVar[bool] = False
    outputs: ClassVar[tuple[str, ...]] = ()
    libraries: ClassVar[tuple[str, ...]] = ("numpy",)
    file_params: ClassVar[tuple[str, ...]] = ()

    @abstractmethod
    def run(self, inputs: Inputs, params: Any, out_dir: Path) -> None:
        """Read ``inputs``, compute, and write every output file into ``out_dir``."""

    @classmethod
    def item_id(cls, params: Any) -> str:
        """Item id of the single task of a gather stage or of a stage without input.

        Defaults to the ``name`` param when the schema has one, else ``all``.
        """
        return str(getattr(params, "name", "all"))

    @classmethod
    def check(cls, params: Any, root: Path) -> list[ParamProblem]:
        """Params that name something which must exist: checked when the pipeline loads.

        Return a problem for every param naming a file, a folder, a robot, a labels table
        ... that does not exist (``root`` is the pipeline file's folder), so that a typo
        stops the run before any task ran and wrote outputs. ``runner.checks.missing_files``
        checks path params with "did you mean"; domain helpers (e.g. a robot resolver) do
        the rest. Defaults to the ``file_params`` that name nothing; an override that adds
        problems of its own starts from ``super().check(params, root)``.
        """
        from runner.checks import missing_files

        return missing_files(params, root, *cls.file_params)

    @classmethod
    def depends_on(cls, params: Any, root: Path) -> list[Path]:
        """Files or folders outside the inputs whose content the outputs depend on.

        Their content hashes enter the cache key, so editing e.g. a robot's config YAML
        re-runs the stages that use it. Defaults to the files the ``file_params`` name.
        """
        values = (getattr(params, name) for name in cls.file_params)
        return [root / Path(v).expanduser() for v in values if isinstance(v, str) and v]

    @classmethod
    def item_depends_on(cls, params: Any, inputs: Inputs) -> list[Path]:
        """Like ``depends_on``, but for one task: files found from the task's own input.

        E.g. the skeleton file ``86.asf`` that ingest finds beside ``86_01.amc``. Defaults
        to none; the engine calls it only for stages that override it.
        """
        return []

    @classmethod
    def own_cache_dir(cls) -> Path | None:
        """A folder of files the stage keeps outside the engine's cache (e.g. compiled
        models shared by all its tasks), or None. ``runner clean`` prunes it: every file
        that no configuration of the cleaned pipelines lists in ``own_cache_files`` is
        removed."""
        return None

    @classmethod
    def own_cache_files(cls, params: Any, root: Path) -> set[str]:
        """Names of the files in ``own_cache_dir`` that tasks with these params would use."""
        return set()


def stage(
    name: str,
    *,
    params: type[Params] = NoParams,
    version: str = "1",
    gather: bool = False,
    outputs: tuple[str, ...] = (),
    libraries: tuple[str, ...] = ("numpy",),
) -> Callable[[Callable[[Inputs, Any, Path], None]], type[Stage]]:
    """Turn a function ``run(inputs, params, out_dir)`` into a stage class.

    >>> @stage("double", params=MyParams)
    ... def double(inputs, params, out_dir): ...
    """

    def wrap(fn: Callable[[Inputs, Any, Path], None]) -> type[Stage]:
        def run(self: Stage, inputs: Inputs, p: Any, out_dir: Path) -> None:
            fn(inputs, p, out_dir)

        attrs = {
            "name": name,
            "version": version,
            "Params": params,
            "gather": gather,
            "outputs": outputs,
            "libraries": libraries,
            "run": run,
            "__doc__": fn.__doc__,
            "__module__": fn.__module__,
            "__qualname__": fn.__qualname__,
        }
        return type(fn.__name__, (Stage,), attrs)

    return wrap
