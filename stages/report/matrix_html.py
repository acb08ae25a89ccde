"""The verdict matrix as HTML: coloured cells, the numbers on hover, a legend of the thresholds."""

from __future__ import annotations

from collections import Counter

from stages.report.config import Verdict
from stages.report.fmt import esc, value
from stages.report.matrix import Cell, Matrix

SYMBOL = {"good": "✓", "warn": "!", "bad": "✗", "failed": "✗", "info": "·"}
GROUPS = (("kinematic", "kinematic"), ("physical", "physical"))
STATUS_WORD = {
    "good": "good",
    "warn": "borderline",
    "bad": "bad",
    "failed": "failed",
    "info": "not judged",
    "none": "no verdict",
}


def matrix_html(m: Matrix, rows: list[str], clip_href) -> str:
    """The matrix table of ``rows``; ``clip_href(item, column)`` is the link of a cell."""
    if not m.columns or not rows:
        return "<p>No robot trajectories in this pipeline's outputs yet.</p>"
    head = "".join(f"<th scope='col'>{esc(c.label)}</th>" for c in m.columns)
    body = []
    for item in rows:
        tds = "".join(_cell(m.cell(item, c), clip_href(item, c)) for c in m.columns)
        link = clip_href(item, None)
        body.append(f"<tr><td class='clip'><a href='{esc(link)}'>{esc(item)}</a></td>{tds}</tr>")
    return f"<table class='matrix'><tr><th></th>{head}</tr>{''.join(body)}</table>"


def counts_html(m: Matrix, shown: int) -> str:
    c = Counter(cell.status or "none" for cell in m.cells.values() if not cell.empty)
    names = {k: v for k, v in STATUS_WORD.items() if k != "none"}
    spans = "".join(f"<span class='s-{k}'>{c[k]} {names[k]}</span>" for k in names if c[k])
    return (
        f"<p class='counts'>{_n(len(m.rows), 'clip')} × {_n(len(m.columns), 'robot')}: {spans}"
        + (f" (the {shown} worst shown)" if shown < len(m.rows) else "")
        + " — hover a cell for its numbers, click it for the clip's page and 3D player.</p>"
    )


def _cell(cell: Cell, href: str) -> str:
    if cell.empty:
        return "<td class='cell s-none' title='not run for this robot'>–</td>"
    status = cell.status or "none"
    chips = []
    for group, label in GROUPS:
        g = cell.group_status(group)
        if g is None:
            continue
        worst = _worst_label(cell, group) if g in ("warn", "bad") else ""
        text = (
            f"{label} {SYMBOL[g]}"
            + (f" {worst}" if worst else "")
            + (" failed" if g == "failed" else "")
        )
        chips.append(f"<span class='chip s-{g}'>{esc(text)}</span>")
    if not chips:
        chips.append("<span class='chip s-none'>no verdict metrics</span>")
    return (
        f"<td class='cell s-{status}' data-status='{status}'>"
        f"<a href='{esc(href)}'>{''.join(chips)}</a>{_tip(cell)}</td>"
    )


def _worst_label(cell: Cell, group: str) -> str:
    ms = [x for x in cell.metrics if x.verdict.group == group]
    order = {"bad": 0, "warn": 1}
    ms = sorted((x for x in ms if x.status in order), key=lambda x: order[x.status])
    return ms[0].verdict.label if ms else ""


def _tip(cell: Cell) -> str:
    head = (
        f"<tr><td colspan='3'><b>{esc(cell.item)}</b> on <b>{esc(cell.column.label)}</b></td></tr>"
    )
    return f"<div class='tip' role='tooltip'>{verdict_table(cell, head)}</div>"


def verdict_table(cell: Cell, head: str = "") -> str:
    """The cell's failures and verdict metrics: status dot, label, value with unit, stage."""
    rows = [head] if head else []
    for stage, error in cell.failures:
        rows.append(
            f"<tr><td><span class='dot s-failed'></span> {esc(stage)} failed</td>"
            f"<td colspan='2' class='err'>{esc(error)}</td></tr>"
        )
    for x in cell.metrics:
        rows.append(
            f"<tr><td><span class='dot s-{x.status}'></span> {esc(x.verdict.label)}</td>"
            f"<td>{value(x.value, x.verdict.key)}</td><td>{esc(x.stage)}</td></tr>"
        )
    return f"<table class='verdicts'>{''.join(rows)}</table>"


def legend_html(verdicts: tuple[Verdict, ...], unit_of) -> str:
    rows = []
    for v in verdicts:
        good, bad = v.rule()
        unit = unit_of(v.key) or ""
        numeric = not isinstance(v.good, bool) and not isinstance(v.bad, bool)
        good, bad = (
            (f"{good} {unit}".strip(), f"{bad} {unit}".strip()) if numeric and unit else (good, bad)
        )
        where = "".join(f" ({k}: {val})" for k, val in v.where.items())
        stage = "trajectory" if v.stage == "trajectory" else f"{v.stage}{where}"
        judged = v.good is not None or v.bad is not None
        rule = (
            f"<td class='s-good'>{esc(good)}</td><td class='s-bad'>{esc(bad)}</td>"
            if judged
            else "<td colspan='2' class='s-info'>shown, not judged</td>"
        )
        rows.append(
            f"<tr><td>{esc(v.label)}<br><code>{esc(v.key)}</code></td><td>{esc(stage)}</td>{rule}</tr>"
        )
    return (
        "<div class='legend'><h3>Legend</h3>"
        "<p>Each half of a cell takes the worst colour of its metrics: <span class='s-good'>good</span>"
        " <span class='s-warn'>borderline</span> (between the thresholds)"
        " <span class='s-bad'>bad</span> <span class='s-failed'>failed</span> (a stage failed;"
        " the hover box has its error). A metric no stage wrote is left out. Thresholds and"
        ' their reasons: docs/metrics.md, "Verdicts" (configured in stages/report/report.yaml).</p>'
        "<table><tr><th>metric</th><th>from stage</th><th>good if</th><th>bad if</th></tr>"
        f"{''.join(rows)}</table></div>"
    )


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"
