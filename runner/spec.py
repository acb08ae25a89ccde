"""The pipeline file: load, apply ``--set`` overrides, check structure, bind stage types.

Every mistake becomes a ``SpecError`` that names ``file:line``, the key path, what was
expected and, for misspelt names, the closest valid ones.
"""

from __future__ import annotations

import fnmatch
import glob
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from runner.errors import SpecError, suggest
from runner.plugins import Registry
from runner.stage import Params, Stage
from runner.yamlpos import KeyPath, line_of, load_with_lines

TOP_KEYS = ("datasets", "stages", "outputs", "cache", "plugins")
DATASET_KEYS = ("path", "exclude")
STAGE_KEYS = ("uses", "input", "side_inputs", "params")
# Provenance files that sit beside real data; never items.
DEFAULT_EXCLUDE = ("README*", "LICENSE*", "SHA256SUMS", "*.md", ".*")
BAG_MARKER = "metadata.yaml"  # a folder holding this file is a ROS 2 bag: one item
NEEDS = (
    "a pipeline file needs `stages:` mapping each stage name to {uses: TYPE, input: SOURCE,"
    " params: {...}} and, for stages that read files, `datasets:` mapping each name to"
    " {path: FOLDER or GLOB} (docs/pipeline.md; `runner plugins` lists the types)"
)


@dataclass(frozen=True)
class DatasetSpec:
    """A named set of input files; each file (or ROS 2 bag folder) is one item."""

    name: str
    path: str
    exclude: tuple[str, ...] = DEFAULT_EXCLUDE


@dataclass(frozen=True)
class StageSpec:
    """A stage as written in the pipeline file (params not yet validated)."""

    name: str
    uses: str
    input: tuple[str, ...]  # empty: no input; several: the union of their items
    side_inputs: dict[str, str]
    params: dict[str, Any]

    @property
    def sources(self) -> list[str]:
        """Every dataset or stage this stage reads."""
        return [*self.input, *self.side_inputs.values()]


@dataclass(frozen=True)
class BoundStage:
    """A stage with its type resolved and its params validated, defaults filled in."""

    spec: StageSpec
    cls: type[Stage]
    params: Params

    @property
    def name(self) -> str:
        return self.spec.name


@dataclass
class Pipeline:
    """A loaded pipeline file."""

    file: Path
    root: Path
    outputs_dir: Path
    cache_dir: Path
    plugin_paths: list[Path]
    datasets: dict[str, DatasetSpec]
    stages: dict[str, StageSpec]
    lines: dict[KeyPath, int] = field(default_factory=dict)
    overridden: set[KeyPath] = field(default_factory=set)

    def where(self, path: KeyPath) -> str:
        """``file:line`` (or ``--set``) for a key path, for error messages."""
        for n in range(len(path), 0, -1):
            if path[:n] in self.overridden:
                return f"--set {'.'.join(path[:n])}"
        line = line_of(self.lines, path)
        return f"{self.file}:{line}" if line else str(self.file)

    def error(self, path: KeyPath, message: str) -> SpecError:
        return SpecError(f"{self.where(path)}: {'.'.join(path)}: {message}")


def parse_override(text: str) -> tuple[KeyPath, Any]:
    """Split ``a.b.c=VALUE`` into a key path and a YAML-parsed value."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise SpecError(
            f"--set {text}: expected KEY.PATH=VALUE, e.g. stages.retarget.params.robot=unitree_g1"
        )
    try:
        parsed = yaml.safe_load(value) if value.strip() else ""
    except yaml.YAMLError as exc:
        raise SpecError(f"--set {text}: the value is not valid YAML ({exc})") from None
    return tuple(key.strip().split(".")), parsed


def apply_override(data: dict[str, Any], path: KeyPath, value: Any, origin: str) -> None:
    """Set ``data[path] = value``, creating mappings on the way; the top key must exist."""
    if path[0] not in TOP_KEYS:
        raise SpecError(
            f"--set {origin}: unknown top-level key {path[0]!r}{suggest(path[0], TOP_KEYS)}"
        )
    if path[0] in ("datasets", "stages") and len(path) >= 2:
        names = list((data.get(path[0]) or {}).keys())
        if path[1] not in names:
            raise SpecError(
                f"--set {origin}: no {path[0][:-1]} named {path[1]!r}{suggest(path[1], names)}"
            )
    node: Any = data
    for key in path[:-1]:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[path[-1]] = value


def load_pipeline(file: str | Path, overrides: list[str] = ()) -> Pipeline:
    """Read and structurally check a pipeline file, with ``--set`` overrides applied."""
    file = Path(file)
    data, lines = load_with_lines(file)
    if data is None:
        if not overrides:
            raise SpecError(f"{file}: the pipeline file is empty; {NEEDS}")
        data = {}
    if not isinstance(data, dict):
        raise SpecError(f"{file}:1: expected a mapping with keys {', '.join(TOP_KEYS)}")
    overridden: set[KeyPath] = set()
    for text in overrides:
        path, value = parse_override(text)
        apply_override(data, path, value, text)
        overridden.add(path)
    root = file.resolve().parent
    pipe = Pipeline(file, root, root, root, [], {}, {}, lines, overridden)
    _check_keys(pipe, (), data, TOP_KEYS)
    pipe.outputs_dir = _resolve(root, _string(pipe, ("outputs",), data.get("outputs", "outputs")))
    pipe.cache_dir = _resolve(
        root, _string(pipe, ("cache",), data.get("cache", str(pipe.outputs_dir / ".cache")))
    )
    plugin_paths = data.get("plugins") or []
    if not isinstance(plugin_paths, list):
        raise pipe.error(("plugins",), "expected a list of folders or .py files")
    pipe.plugin_paths = [
        _resolve(root, _string(pipe, ("plugins", str(i)), p)) for i, p in enumerate(plugin_paths)
    ]
    pipe.datasets = _datasets(pipe, data.get("datasets") or {})
    pipe.stages = _stages(pipe, data.get("stages") or {})
    if not pipe.stages:
        raise pipe.error(("stages",), f"the pipeline has no stages; {NEEDS}")
    return pipe


def _resolve(root: Path, path: str) -> Path:
    p = Path(path).expanduser()
    return p if p.is_absolute() else root / p


def _string(pipe: Pipeline, path: KeyPath, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise pipe.error(path, f"expected a non-empty string, got {value!r}")
    return value


def _mapping(pipe: Pipeline, path: KeyPath, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise pipe.error(path, f"expected a mapping, got {type(value).__name__} {value!r}")
    return value


def _check_keys(
    pipe: Pipeline, path: KeyPath, value: dict[str, Any], allowed: tuple[str, ...]
) -> None:
    for key in value:
        if key not in allowed:
            raise pipe.error((*path, str(key)), f"unknown key {key!r}{suggest(str(key), allowed)}")


def _datasets(pipe: Pipeline, raw: Any) -> dict[str, DatasetSpec]:
    out = {}
    for name, body in _mapping(pipe, ("datasets",), raw).items():
        path = ("datasets", str(name))
        if isinstance(body, str):  # shorthand: `clips: datasets/cmu/bvh`
            body = {"path": body}
        body = _mapping(pipe, path, body)
        _check_keys(pipe, path, body, DATASET_KEYS)
        if "path" not in body:
            raise pipe.error(path, "missing key 'path' (a folder or a glob of input files)")
        exclude = body.get("exclude", list(DEFAULT_EXCLUDE))
        if not isinstance(exclude, list) or not all(isinstance(e, str) for e in exclude):
            raise pipe.error((*path, "exclude"), "expected a list of glob patterns")
        out[str(name)] = DatasetSpec(
            str(name), _string(pipe, (*path, "path"), body["path"]), tuple(exclude)
        )
    return out


def _stages(pipe: Pipeline, raw: Any) -> dict[str, StageSpec]:
    out = {}
    stages = _mapping(pipe, ("stages",), raw)
    sources = list(pipe.datasets) + [str(s) for s in stages]
    for name, body in stages.items():
        name = str(name)
        path = ("stages", name)
        if name in pipe.datasets:
            raise pipe.error(path, f"{name!r} names both a dataset and a stage; rename one")
        body = _mapping(pipe, path, body)
        _check_keys(pipe, path, body, STAGE_KEYS)
        if "uses" not in body:
            raise pipe.error(path, "missing key 'uses' (the stage type, see `runner plugins`)")
        uses = _string(pipe, (*path, "uses"), body["uses"])
        raw_input = body.get("input")
        if raw_input is None:
            source: tuple[str, ...] = ()
        elif isinstance(raw_input, list):
            source = tuple(
                _source(pipe, (*path, "input", str(i)), v, sources, name)
                for i, v in enumerate(raw_input)
            )
        else:
            source = (_source(pipe, (*path, "input"), raw_input, sources, name),)
        side_raw = _mapping(pipe, (*path, "side_inputs"), body.get("side_inputs") or {})
        side = {
            str(k): _source(pipe, (*path, "side_inputs", str(k)), v, sources, name)
            for k, v in side_raw.items()
        }
        params = _mapping(pipe, (*path, "params"), body.get("params") or {})
        out[name] = StageSpec(name, uses, source, side, params)
    return out


def _source(pipe: Pipeline, path: KeyPath, value: Any, sources: list[str], me: str) -> str:
    value = _string(pipe, path, value)
    if value == me:
        raise pipe.error(path, f"stage {me!r} cannot read its own output")
    if value not in sources:
        raise pipe.error(path, f"unknown dataset or stage {value!r}{suggest(value, sources)}")
    return value


def bind(pipe: Pipeline, registry: Registry) -> dict[str, BoundStage]:
    """Resolve every ``uses:`` to a stage class and validate its params."""
    bound = {}
    for name, spec in pipe.stages.items():
        path = ("stages", name)
        if spec.uses not in registry:
            raise pipe.error(
                (*path, "uses"),
                f"unknown stage type {spec.uses!r}{suggest(spec.uses, registry.names())}",
            )
        cls = registry.load(spec.uses)
        if cls.gather and not spec.input:
            raise pipe.error(
                path, f"stage type {spec.uses!r} gathers the items of its input: add `input:`"
            )
        try:
            params = cls.Params(**spec.params)
        except ValidationError as exc:
            raise _params_error(pipe, (*path, "params"), cls, exc) from None
        problems = cls.check(params, pipe.root)
        if problems:
            first = problems[0]
            raise pipe.error((*path, "params", *first.param.split(".")), first.message)
        bound[name] = BoundStage(spec, cls, params)
    return bound


def _params_error(
    pipe: Pipeline, path: KeyPath, cls: type[Stage], exc: ValidationError
) -> SpecError:
    err = exc.errors()[0]
    loc = tuple(str(p) for p in err["loc"])
    fields = list(cls.Params.model_fields)
    if err["type"] == "extra_forbidden":
        message = f"unknown param {loc[-1]!r} for stage type {cls.name!r}{suggest(loc[-1], fields)}"
    elif err["type"] == "missing":
        message = f"missing required param {loc[-1]!r} of stage type {cls.name!r}"
    else:
        message = f"{err['msg']}, got {err.get('input')!r}"
    return pipe.error((*path, *loc), message)


def dataset_items(pipe: Pipeline, ds: DatasetSpec) -> dict[str, Path]:
    """Item id (file stem) -> path for every file or ROS 2 bag folder of a dataset."""
    root = _resolve(pipe.root, ds.path)
    if glob.has_magic(ds.path):
        candidates = sorted(glob.glob(str(root)))
    elif root.is_dir():
        candidates = sorted(os.path.join(root, name) for name in os.listdir(root))
    elif root.is_file():
        candidates = [str(root)]
    else:
        raise pipe.error(
            ("datasets", ds.name, "path"), f"{root} does not exist (a folder, a file or a glob)"
        )
    excluded = re.compile("|".join(fnmatch.translate(p) for p in ds.exclude) or "(?!)")
    items: dict[str, Path] = {}
    for p in candidates:
        name = os.path.basename(p)
        if excluded.match(name):
            continue
        if os.path.isdir(p):
            if not os.path.isfile(os.path.join(p, BAG_MARKER)):
                continue
            item = name
        else:
            item = os.path.splitext(name)[0]
        if item in items:
            raise pipe.error(
                ("datasets", ds.name),
                f"two inputs have the item id {item!r}: {items[item]} and {p}",
            )
        items[item] = Path(p)
    return items
