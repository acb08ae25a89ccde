"""One page per clip: the human motion and each robot's result side by side (videos,
pictures, metrics grouped by stage with units) and the run's provenance."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from runner.report import ReportContext, flatten, write_atomic
from stages.report.fmt import esc, value
from stages.report.matrix import Cell, Matrix, trajectory_ancestors
from stages.report.matrix_html import STATUS_WORD, verdict_table

CLIPS_DIR = "clips"
MAX_PICTURES = 8
PREVIEW = "preview.png"  # the preview stage's kinematic picture (stages/validate/preview.py)


def clip_href(item: str) -> str:
    """Link from the report folder to a clip's page."""
    return f"{CLIPS_DIR}/{safe_name(item)}.html"


def safe_name(item: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in item)


def write_clip_page(
    ctx: ReportContext, m: Matrix, item: str, kinds: tuple[str, ...], player: str
) -> Path:
    page = ctx.report_dir / clip_href(item)
    page_dir = page.parent
    chains = item_stages(ctx, item, kinds)
    columns = []
    for col in m.columns:
        cell = m.cell(item, col)
        if cell.empty:
            continue
        stages = [s for s, traj in chains.items() if traj & set(col.trajectory_stages)]
        columns.append(_robot_block(ctx, cell, stages, page_dir))
    human = [s for s, traj in chains.items() if not traj and _has(ctx, s, item)]
    body = [
        f"<p><a href='../index.html'>← verdict matrix</a></p><h1>{esc(item)}</h1>",
        player,
        f"<div class='two'>{''.join(columns)}</div>",
        _human_block(ctx, item, human, page_dir),
        _provenance(ctx, item, list(chains)),
    ]
    html_page = (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width,initial-scale=1'>"
        f"<title>{esc(item)} · report</title><link rel='stylesheet' href='../assets/page.css'>"
        f"<link rel='stylesheet' href='../assets/report.css'></head><body>{''.join(body)}</body></html>\n"
    )
    write_atomic(page, html_page)
    return page


def item_stages(ctx: ReportContext, item: str, kinds: tuple[str, ...]) -> dict[str, set[str]]:
    """Every stage that has (or failed on) ``item``, with the trajectory stages above it."""
    out = {}
    for name in ctx.stages:
        if _has(ctx, name, item) or ctx.status(name, item):
            out[name] = trajectory_ancestors(ctx.stages, name, kinds)
    return out


def _has(ctx: ReportContext, stage: str, item: str) -> bool:
    return ctx.item_dir(stage, item).is_dir()


def _robot_block(ctx: ReportContext, cell: Cell, stages: list[str], page_dir: Path) -> str:
    col = cell.column
    status = cell.status or "none"
    parts = [
        f"<section class='robot' id='{esc(col.anchor)}'><h2>{esc(col.label)}"
        f" <span class='chip s-{status}'>{esc(STATUS_WORD[status])}</span></h2>",
        verdict_table(cell),
        _media(ctx, stages, cell.item, page_dir),
    ]
    parts.append("<h3>Metrics by stage</h3>")
    parts += [_metrics_table(ctx, s, cell.item) for s in stages]
    parts.append("</section>")
    return "".join(parts)


def _human_block(ctx: ReportContext, item: str, stages: list[str], page_dir: Path) -> str:
    if not stages:
        return ""
    tables = "".join(_metrics_table(ctx, s, item) for s in stages)
    return f"<h2>Human motion</h2>{_media(ctx, stages, item, page_dir)}{tables}"


def _media(ctx: ReportContext, stages: list[str], item: str, page_dir: Path) -> str:
    videos, pictures = [], []
    found = [
        (s, p)
        for s in stages
        if ctx.item_dir(s, item).is_dir()
        for p in sorted(ctx.item_dir(s, item).iterdir())
        if p.suffix in (".mp4", ".png")
    ]
    if any(p.suffix == ".mp4" for _, p in found):  # a simulation video beats the kinematic picture
        found = [(s, p) for s, p in found if p.name != PREVIEW]
    else:  # the kinematic picture first, where nothing was filmed
        found.sort(key=lambda sp: sp[1].name != PREVIEW)
    for s, p in found:
        rel = esc(ctx.rel(p, page_dir))
        cap = f"<figcaption>{esc(s)} / {esc(p.name)}</figcaption>"
        if p.suffix == ".mp4":
            videos.append(
                f"<figure><video controls muted preload='metadata' src='{rel}'></video>{cap}</figure>"
            )
        elif len(pictures) < MAX_PICTURES:
            wide = " class='wide'" if p.name == PREVIEW else ""
            pictures.append(
                f"<figure{wide}><a href='{rel}'><img loading='lazy' src='{rel}' alt='{esc(p.stem)}'></a>{cap}</figure>"
            )
    if not videos and not pictures:
        return ""
    return f"<div class='gallery'>{''.join(videos + pictures)}</div>"


def _metrics_table(ctx: ReportContext, stage: str, item: str) -> str:
    folder = ctx.item_dir(stage, item)
    data = ctx.read_json(folder / "metrics.json") if folder.is_dir() else None
    if not isinstance(data, dict):
        return ""
    flat, nested = [], []
    for key, v in data.items():
        if isinstance(v, dict):
            rows = "".join(
                f"<tr><td>{esc(k)}</td><td>{value(x, f'{key}.{k}')}</td></tr>"
                for k, x in flatten(v).items()
            )
            nested.append(
                f"<tr><td colspan='2'><details><summary>{esc(key)} ({len(v)})</summary>"
                f"<table>{rows}</table></details></td></tr>"
            )
        elif key != "files":
            flat.append(f"<tr><td>{esc(key)}</td><td>{value(v, key)}</td></tr>")
    uses = ctx.stages[stage].uses if stage in ctx.stages else "?"
    return (
        f"<details open><summary>{esc(stage)} <small>({esc(uses)})</small></summary>"
        f"<table class='metrics'>{''.join(flat + nested)}</table></details>"
    )


def _provenance(ctx: ReportContext, item: str, stages: list[str]) -> str:
    rows = []
    for s in stages:
        info = ctx.stages[s]
        found = ctx.task_key_parts(s, item)
        key, parts = found if found else ("", {})
        files = ctx.task_inputs(s, item)
        inputs = "<br>".join(f"{esc(_shown_path(ctx, p))}" for p in files.values())
        hashes = "<br>".join(
            f"{esc(i)}: <code>{esc(h[:12])}</code>" for i, h in _input_hashes(parts)
        )
        libs = ", ".join(f"{k} {v}" for k, v in (parts.get("libraries") or {}).items())
        params = json.dumps(info.params, sort_keys=True, separators=(", ", ": "))
        rows.append(
            f"<tr><td>{esc(s)}</td><td>{esc(info.uses)} v{esc(info.version)}</td>"
            f"<td><code>{esc(key[:12])}</code></td><td class='wrap'>{inputs or hashes}</td>"
            f"<td class='wrap'><code>{esc(params)}</code></td><td class='wrap'>{esc(libs)}</td></tr>"
        )
    return (
        "<h2>Provenance</h2><p>Each stage of this clip as it last ran: type and version, cache"
        " key, its input file (or the content hashes of its inputs), params and library"
        " versions (the cache key hashes all of them and the code).</p>"
        "<table class='prov'><tr><th>stage</th><th>type</th><th>key</th><th>input</th><th>params</th>"
        f"<th>libraries</th></tr>{''.join(rows)}</table>"
    )


def _input_hashes(parts: dict[str, Any]) -> list[tuple[str, str]]:
    out = list((parts.get("inputs") or {}).items())
    for name, hashes in (parts.get("side_inputs") or {}).items():
        out += [(f"{name}/{i}", h) for i, h in hashes.items()]
    return out


def _shown_path(ctx: ReportContext, path: Path) -> str:
    """A dataset path relative to the pipeline's folder when it is inside it."""
    try:
        return path.resolve().relative_to(ctx.root.resolve()).as_posix()
    except ValueError:
        return str(path)
