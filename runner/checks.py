"""Checks of path params for ``Stage.check``: does the file a param names exist?

Paths in params are relative to the pipeline file's folder (``Inputs.resolve``). A missing
one is reported with the closest existing name in the folder it points into.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from runner.errors import ParamProblem, closest


def missing_files(params: Any, root: Path, *names: str) -> list[ParamProblem]:
    """A problem for each of the ``names`` params that is a path to nothing.

    Params whose value is None, empty or not a string (e.g. an inline mapping) are skipped.
    """
    problems = []
    for name in names:
        value = getattr(params, name)
        if isinstance(value, str) and value:
            message = missing_path(value, root)
            if message:
                problems.append(ParamProblem(name, message))
    return problems


def missing_path(value: str, root: Path) -> str | None:
    """Why ``value`` (relative to ``root``) names nothing, or None when it exists."""
    path = Path(value).expanduser()
    path = path if path.is_absolute() else root / path
    if path.exists():
        return None
    folder = path.parent
    while not folder.is_dir() and folder != folder.parent:
        folder = folder.parent
    if folder != path.parent:
        return f"{value}: no such file ({path}): the folder {path.parent} does not exist"
    close = closest(path.name, sorted(os.listdir(folder)))
    hint = f", did you mean {str(Path(value).with_name(close))!r}?" if close else ""
    return f"{value}: no such file ({path}){hint}"
