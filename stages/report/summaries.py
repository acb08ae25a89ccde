"""Compact summaries of the stages that are not clip x robot: segmentation scores per
recording, and the synthesised sequence's sources as a timeline."""

from __future__ import annotations

import csv
from pathlib import Path

from runner.report import ReportContext
from stages.report.clip_page import clip_href
from stages.report.fmt import esc, value

PALETTE = ("#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2", "#edc948", "#b07aa1", "#ff9da7")


def segmentation_html(ctx: ReportContext, score_stages: list[str]) -> str:
    """One row per recording, one column group per scoring stage: precision, recall, A/Q/M,
    and the detected vs labelled cut times on a small timeline."""
    scores = {}
    for s in score_stages:
        for item in ctx.items(s):
            data = ctx.read_json(ctx.item_dir(s, item) / "scores.json")
            if isinstance(data, dict) and isinstance(data.get("items"), dict):
                scores[s] = data
    if not scores:
        return ""
    recordings = sorted({r for d in scores.values() for r in d["items"]})
    head = "".join(
        f"<th>{esc(s)}<br><small>precision · recall (A/Q/M)</small></th>" for s in scores
    )
    rows = []
    for r in recordings:
        tds = []
        for data in scores.values():
            x = data["items"].get(r)
            if not isinstance(x, dict):
                tds.append("<td>–</td>")
                continue
            tds.append(
                f"<td>{value(x.get('precision'), 'precision')} · {value(x.get('recall'), 'recall')}"
                f" ({x.get('A')}/{x.get('Q')}/{x.get('M')})<br>{_cuts_svg(x, data.get('tolerance_s'))}</td>"
            )
        rows.append(f"<tr><td>{esc(r)}</td>{''.join(tds)}</tr>")
    pooled = "".join(
        f"<td><b>{value(d.get('pooled', {}).get('precision'), 'precision')} ·"
        f" {value(d.get('pooled', {}).get('recall'), 'recall')}</b></td>"
        for d in scores.values()
    )
    tol = next((d.get("tolerance_s") for d in scores.values() if d.get("tolerance_s")), None)
    return (
        "<h2>Segmentation</h2><p>Behaviour cuts detected vs labelled, matched one-to-one within"
        f' {value(tol, "tolerance_s")} (docs/segmentation.md, "Scoring"). A = matched cuts,'
        " Q = detected, M = labelled. Timeline: <span style='color:#222'>▲ labelled</span>,"
        " <span style='color:#e15759'>▼ detected</span>.</p>"
        f"<table class='compact'><tr><th>recording</th>{head}</tr>{''.join(rows)}"
        f"<tr><td><b>pooled</b></td>{pooled}</tr></table>"
    )


def _cuts_svg(x: dict, tolerance_s: float | None) -> str:
    true_s = [float(t) for t in x.get("true_s") or []]
    det_s = [float(t) for t in x.get("detected_s") or []]
    end = max(true_s + det_s + [1.0]) * 1.08
    w, h = 260, 26
    sx = w / end

    def tick(t: float, up: bool) -> str:
        px = t * sx
        if up:
            return f"<path d='M{px:.1f} 13 l-4 8 h8 z' fill='#222'><title>labelled {t:.2f} s</title></path>"
        return f"<path d='M{px:.1f} 13 l-4 -8 h8 z' fill='#e15759'><title>detected {t:.2f} s</title></path>"

    band = ""
    if tolerance_s:
        band = "".join(
            f"<rect x='{(t - tolerance_s) * sx:.1f}' y='4' width='{2 * tolerance_s * sx:.1f}'"
            " height='18' fill='#0001'/>"
            for t in true_s
        )
    marks = "".join(tick(t, True) for t in true_s) + "".join(tick(t, False) for t in det_s)
    return (
        f"<svg class='timeline' width='{w}' height='{h}' viewBox='0 0 {w} {h}'>"
        f"<line x1='0' y1='13' x2='{w}' y2='13' stroke='#999'/>{band}{marks}"
        f"<text x='{w - 2}' y='24' text-anchor='end' fill='#666'>{end:.0f} s</text></svg>"
    )


def synthesis_html(ctx: ReportContext, synth_stages: list[str]) -> str:
    """Each synthesised sequence as a timeline of its source clips and transitions."""
    parts = []
    for s in synth_stages:
        for item in ctx.items(s):
            folder = ctx.item_dir(s, item)
            sources = _read_sources(folder / "sources.csv")
            metrics = ctx.read_json(folder / "metrics.json") or {}
            if not sources:
                continue
            fps = float(metrics.get("fps") or 0) or None
            parts.append(_synth_block(s, item, sources, metrics, fps, ctx.report_dir))
    if not parts:
        return ""
    return (
        "<h2>Synthesis</h2><p>Where each second of a synthesised sequence comes from: one bar per"
        " source span (hover for the source frames), hatched where a transition blends two"
        " spans (docs/synthesis.md).</p>" + "".join(parts)
    )


def _read_sources(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _synth_block(
    stage: str, item: str, sources: list[dict], metrics: dict, fps: float | None, report_dir: Path
) -> str:
    n = max(int(r["out_end"]) for r in sources) + 1
    rate = fps or 1.0
    unit = "s" if fps else "frames"
    w, h = 900, 46
    sx = w / n
    colours: dict[str, str] = {}
    bars = []
    for r in sources:
        a, b = int(r["out_start"]), int(r["out_end"]) + 1
        src = r["source_item"]
        colour = colours.setdefault(src, PALETTE[len(colours) % len(PALETTE)])
        label = f"{src} {int(r['src_start'])}–{int(r['src_end'])}"
        tip = f"{a / rate:.2f}–{b / rate:.2f} {unit}: {src} frames {r['src_start']}–{r['src_end']}"
        bars.append(
            f"<g><rect x='{a * sx:.1f}' y='4' width='{(b - a) * sx:.1f}' height='22' fill='{colour}'"
            f" stroke='#fff'><title>{esc(tip)}</title></rect>"
            f"<text x='{(a + 3) * sx:.1f}' y='19' fill='#fff'>{esc(label) if (b - a) * sx > 90 else ''}</text></g>"
        )
    for t in metrics.get("transitions") or []:
        a, k = int(t.get("out_start", 0)), int(t.get("n_frames", 0))
        tip = (
            f"transition {t.get('from')}:{t.get('from_frame')} → {t.get('to')}:{t.get('to_frame')}"
        )
        bars.append(
            f"<rect x='{a * sx:.1f}' y='2' width='{max(k * sx, 2):.1f}' height='26'"
            f" fill='url(#hatch)'><title>{esc(tip)}</title></rect>"
        )
    seconds = n / rate
    ticks = "".join(
        f"<text x='{t * rate * sx:.1f}' y='42' fill='#666'>{t:g} {unit}</text>"
        for t in _nice_ticks(seconds)
    )
    svg = (
        f"<svg class='timeline' width='{w}' height='{h}' viewBox='0 0 {w} {h}'>"
        "<defs><pattern id='hatch' width='6' height='6' patternUnits='userSpaceOnUse'"
        " patternTransform='rotate(45)'><rect width='3' height='6' fill='#0006'/></pattern></defs>"
        f"{''.join(bars)}{ticks}</svg>"
    )
    keys = (
        "seconds",
        "n_transitions",
        "transition_accel_ratio_max",
        "root_jump_max_m",
        "feet_jump_max_m",
    )
    facts = " · ".join(f"{esc(k)} {value(metrics[k], k)}" for k in keys if k in metrics)
    page = clip_href(item)
    link = (
        f" · <a href='{esc(page)}'>its clip page and 3D player</a>"
        if (report_dir / page).is_file()
        else ""
    )
    return f"<h3>{esc(stage)} / {esc(item)}</h3><p>{facts}{link}</p>{svg}"


def _nice_ticks(end: float) -> list[float]:
    step = next(s for s in (1, 2, 5, 10, 20, 30, 60, 120, 300, 600, 1e9) if end / s <= 10)
    return [k * step for k in range(int(end // step) + 1)]
