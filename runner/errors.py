"""Errors the engine reports as one line, without a traceback, and how they suggest the fix.

``RunnerError`` is the root; ``SpecError`` is a mistake in the pipeline file, ``StageError``
is raised by a stage for bad input (it is the error plugin authors raise: the message
should read ``file:line: what is wrong`` where a file and line apply, and say the fix).
"""

from __future__ import annotations

import difflib
from typing import NamedTuple


class RunnerError(Exception):
    """Root of every error the engine reports to the user as a single line."""


class SpecError(RunnerError):
    """The pipeline file (or a ``--set`` override) is wrong."""


class StageError(RunnerError):
    """A stage rejected its input or params; the message is shown to the user as is."""


class CycleError(SpecError):
    """The stages depend on each other in a circle."""


class ParamProblem(NamedTuple):
    """A param ``Stage.check`` found wrong before any task ran."""

    param: str  # the param's name (dotted for a nested key)
    message: str  # what is wrong and the fix, e.g. "no such file ..., did you mean ...?"


def closest(name: str, choices: list[str] | tuple[str, ...]) -> str | None:
    """The choice closest to a misspelt ``name``, or None when none is close."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return close[0] if close else None


def suggest(name: str, choices: list[str] | tuple[str, ...]) -> str:
    """`` did you mean 'x'?`` for the closest choice, else the list of valid choices."""
    close = closest(name, choices)
    if close:
        return f", did you mean {close!r}?"
    return f" (valid: {', '.join(sorted(choices)) or 'none'})"
