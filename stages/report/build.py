"""Build the domain sections of the report: the verdict matrix, the segmentation and
synthesis summaries, and one page per clip."""

from __future__ import annotations

import shutil
from pathlib import Path

from runner.errors import StageError
from runner.report import CSS, ReportContext, Section, write_atomic
from stages.report.clip_page import CLIPS_DIR, clip_href, item_stages, safe_name, write_clip_page
from stages.report.config import report_config
from stages.report.fmt import esc, unit_of
from stages.report.matrix import RANK, Matrix, build_matrix
from stages.report.matrix_html import counts_html, legend_html, matrix_html
from stages.report.player_html import clip_tracks, human_dir, player_html
from stages.report.summaries import segmentation_html, synthesis_html

HERE = Path(__file__).resolve().parent
SHIPPED_VENDOR = ("player-vendor.min.js", "uPlot.iife.min.js", "uPlot.min.css", "LICENSE.three",
                  "LICENSE.uplot", "LICENSE.urdf-loader", "README.md")  # fmt: skip
ASSETS = "assets"
MAX_ROWS = 200  # clips in the matrix and with a page; a bigger batch shows its worst ones


def build_sections(ctx: ReportContext) -> list[Section]:
    config = report_config()
    assets = ctx.report_dir / ASSETS
    _copy_static(assets)
    write_atomic(assets / "page.css", CSS)
    m = build_matrix(ctx, config)
    shown = shown_rows(m)
    out: list[Section] = []
    if m.rows:
        robot_js: dict[str, Path] = {}
        pages = []
        for item in shown:
            try:
                player = _player(ctx, m, item, config.trajectory_stages, assets, robot_js)
            except (OSError, ValueError, KeyError, StageError) as exc:  # the page without a player
                player = f"<p class='s-failed'>No 3D player for this clip: {esc(exc)}</p>"
            pages.append(write_clip_page(ctx, m, item, config.trajectory_stages, player=player))
        _remove_stale(ctx.report_dir / CLIPS_DIR, pages)

        def href(item: str, column) -> str:
            return clip_href(item) + (f"#{column.anchor}" if column is not None else "")

        rows = set(m.rows)  # every stage with a clip of the matrix is on the clip pages
        covered = tuple(s for s in ctx.stages if rows & set(ctx.items(s)))
        body = (
            f"<link rel='stylesheet' href='{ASSETS}/report.css'>"
            f"<h2>Which clip can which robot perform?</h2>{counts_html(m, len(shown))}"
            f"<div class='two'><div>{matrix_html(m, shown, href)}</div>"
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


def shown_rows(m: Matrix) -> list[str]:
    """Every clip, or for a big batch the ``MAX_ROWS`` worst (failed first), in id order."""
    if len(m.rows) <= MAX_ROWS:
        return m.rows

    def badness(item: str) -> int:
        found = [RANK[c.status] for c in (m.cell(item, col) for col in m.columns) if c.status]
        return max(found, default=-2)

    keep = set(sorted(m.rows, key=lambda i: -badness(i))[:MAX_ROWS])
    return [i for i in m.rows if i in keep]


def _player(
    ctx: ReportContext,
    m: Matrix,
    item: str,
    kinds: tuple[str, ...],
    assets: Path,
    robot_js: dict[str, Path],
) -> str:
    """Write the clip's player data (and each robot's shared asset once); return the markup."""
    from stages.report.player_data import write_clip_data
    from stages.report.robot_assets import robot_asset

    tracks = clip_tracks(ctx, m, item, item_stages(ctx, item, kinds))
    if not tracks:
        return ""
    for t in tracks:
        if t.robot not in robot_js:
            robot_js[t.robot] = robot_asset(t.robot, assets)[0]
    clips = ctx.report_dir / CLIPS_DIR
    clips.mkdir(parents=True, exist_ok=True)
    data_file = clips / f"{safe_name(item)}.data.js"
    human = human_dir(ctx, item, tracks[0].trajectory_stage)
    facts = write_clip_data(data_file, item, tracks, human, ctx.item_dir)
    links = {r: ctx.rel(robot_js[r], clips) for r in facts["robots"]}
    return player_html(
        data_file.name, tracks, links, facts["frames"], facts["fps"], human is not None
    )


def _copy_static(assets: Path) -> None:
    """Copy the static files (CSS, scripts, vendored libraries with their licences) when they
    changed; a no-op run copies nothing."""
    files = [(p, assets / p.name) for p in (HERE / "static").iterdir() if p.is_file()]
    files += [(HERE / "vendor" / n, assets / "vendor" / n) for n in SHIPPED_VENDOR]
    for src, dst in files:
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


def _remove_stale(clips: Path, pages: list[Path]) -> None:
    """Drop the pages and player data of clips that are no longer in the matrix."""
    keep = set()
    for page in pages:
        name = page.name[: -len(".html")]
        keep |= {page.name, f"{name}.data.js", f".{name}.data.js.json"}
    for p in clips.iterdir() if clips.is_dir() else ():
        if p.name not in keep:
            p.unlink()
