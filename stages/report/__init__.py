"""The report's domain sections, plugged into the engine's report (``stages.REPORT``).

The engine (``runner.report``) calls ``sections(ctx)`` and ``unit(key)``. What is shown is
configured in ``report.yaml`` (the verdict matrix, the summaries) and ``units.yaml`` (the
unit of every metric key); docs/metrics.md defines the metrics and the thresholds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from runner.report import ReportContext, Section


def sections(ctx: ReportContext) -> list[Section]:
    from stages.report.build import build_sections

    return build_sections(ctx)


def unit(key: str) -> str:
    from stages.report.fmt import unit_of

    return unit_of(key) or ""
