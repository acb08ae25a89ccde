"""Load YAML and remember the line of every key, so errors can say ``file:line``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from runner.errors import SpecError

KeyPath = tuple[str, ...]


def load_with_lines(path: Path) -> tuple[Any, dict[KeyPath, int]]:
    """Parse ``path`` and return the data and a map from key path to its 1-based line."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"{path}: cannot read the pipeline file ({exc.strerror})") from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        raise SpecError(yaml_error_message(path, exc)) from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{path}: invalid YAML: {exc}") from None
    lines: dict[KeyPath, int] = {}
    if node is not None:
        _collect_lines(node, (), lines)
    return data, lines


# Constructs with an opening delimiter: when one is never closed, PyYAML finds the problem
# where the file (or the next key) ends; the line to fix is where the construct opened.
UNCLOSED_CONTEXTS = ("flow mapping", "flow sequence", "quoted scalar")


def yaml_error_message(path: Path, exc: yaml.MarkedYAMLError) -> str:
    """``file:line: invalid YAML: ...`` naming the line the user has to fix."""
    problem, mark, context = exc.problem or str(exc), exc.problem_mark, exc.context or ""
    opened = exc.context_mark
    construct = next((c for c in UNCLOSED_CONTEXTS if c in context), None)
    if construct and opened is not None and mark is not None:
        return (
            f"{path}:{opened.line + 1}: invalid YAML: the {construct} that starts here"
            f" (column {opened.column + 1}) is not closed: {problem} at line {mark.line + 1}"
        )
    where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
    return f"{where}: invalid YAML: {problem}"


def _collect_lines(node: yaml.Node, prefix: KeyPath, out: dict[KeyPath, int]) -> None:
    out.setdefault(prefix, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = (*prefix, str(key_node.value))
            out[key] = key_node.start_mark.line + 1
            _collect_lines(value_node, key, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _collect_lines(item, (*prefix, str(i)), out)


def line_of(lines: dict[KeyPath, int], path: KeyPath) -> int | None:
    """Line of ``path``, or of its nearest ancestor that is in the file."""
    for n in range(len(path), -1, -1):
        if path[:n] in lines:
            return lines[path[:n]]
    return None
