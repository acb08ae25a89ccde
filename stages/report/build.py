"""Build the domain sections of the report: the verdict matrix, the segmentation and
synthesis summaries, and one page per clip."""

from __future__ import annotations

import shutil
from pathlib import Path

from runner.report import CSS, ReportContext, Section, write_atomic
from stages.report.clip_page import clip_href, write_clip_page
from stages.report.config import report_config
from stages.report.fmt import unit_of
from stages.report.matrix import build_matrix
from stages.report.matrix_html import counts_html, legend_html, matrix_html
from stages.report.summaries import segmentation_html, synthesis_html

STATIC = Path(__file__).resolve().parent / "static"
ASSETS = "assets"


def build_sections(ctx: ReportContext) -> list[Section]:
    config = report_config()
    assets = ctx.report_dir / ASSETS
    _copy_static(assets)
    write_atomic(assets / "page.css", CSS)
    m = build_matrix(ctx, config)
    out: list[Section] = []
    if m.rows:
        for item in m.rows:
            write_clip_page(ctx, m, item, config.trajectory_stages, player="")

        def href(item: str, column) -> str:
            return clip_href(item) + (f"#{column.anchor}" if column is not None else "")

        covered = tuple(
            dict.fromkeys(
                [s for c in m.columns for s in c.trajectory_stages]
                + [s for pairs in m.verdict_stages.values() for _, s in pairs]
            )
        )
        body = (
            f"<link rel='stylesheet' href='{ASSETS}/report.css'>"
            f"<h2>Which clip can which robot perform?</h2>{counts_html(m)}"
            f"<div class='two'><div>{matrix_html(m, href)}</div>"
            f"{legend_html(config.verdicts, unit_of)}</div>"
        )
        out.append(Section("verdicts", body, "verdicts", covered))
    seg_stages = [s.name for s in ctx.stages.values() if s.uses in config.segment_score_stages]
    seg = segmentation_html(ctx, seg_stages)
    if seg:
        out.append(Section("segmentation", seg, "segmentation", tuple(seg_stages)))
    syn_stages = [s.name for s in ctx.stages.values() if s.uses in config.synthesis_stages]
    syn = synthesis_html(ctx, syn_stages)
    if syn:
        out.append(Section("synthesis", syn, "synthesis", tuple(syn_stages)))
    return out


def _copy_static(assets: Path) -> None:
    """Copy the static files (CSS, scripts) when they changed; a no-op run copies nothing."""
    assets.mkdir(parents=True, exist_ok=True)
    for src in STATIC.rglob("*"):
        if not src.is_file():
            continue
        dst = assets / src.relative_to(STATIC)
        if (
            dst.is_file()
            and dst.stat().st_size == src.stat().st_size
            and dst.read_bytes() == src.read_bytes()
        ):
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_name(f".{dst.name}.tmp")
        shutil.copyfile(src, tmp)
        tmp.replace(dst)
