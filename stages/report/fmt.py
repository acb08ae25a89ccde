"""Numbers with their units, as HTML text: the one formatting rule of every report page."""

from __future__ import annotations

import functools
import html
from typing import Any

from stages.report.config import unit_table

MAX_LIST = 8  # longer lists of numbers are summarised


@functools.lru_cache(maxsize=4096)
def unit_of(key: str) -> str | None:
    """The unit of a metric key (units.yaml); None when the table does not know it."""
    return unit_table().unit(key)


def value(v: Any, key: str) -> str:
    """``v`` as escaped text with the unit of ``key``: ``0.0167 m``, ``yes``, ``12 frames``.

    A number whose unit is unknown gets a visible ``?`` (class ``nounit``) so that the gap
    shows in the page and in the tests instead of passing as a bare number."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return _with_unit(_num(v), key)
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            if len(v) > MAX_LIST:  # a per-frame or per-joint series: its size and range
                return _with_unit(f"{len(v)} values, {_num(min(v))} to {_num(max(v))}", key)
            return _with_unit("[" + ", ".join(_num(x) for x in v) + "]", key)
        return html.escape(", ".join(str(x) for x in v))
    return html.escape(str(v))


def _num(v: float | int) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _with_unit(text: str, key: str) -> str:
    unit = unit_of(key)
    if unit is None:
        return f"{text} <span class='nounit' title='no unit in stages/report/units.yaml'>?</span>"
    return f"{text} {html.escape(unit)}" if unit else text


def esc(text: Any) -> str:
    return html.escape(str(text), quote=True)
