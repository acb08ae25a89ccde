"""The 3D player's markup on a clip page, and the tracks (robot columns) it plays."""

from __future__ import annotations

from pathlib import Path

from runner.report import ReportContext
from stages.motion.motion import MOTION_FILE
from stages.report.fmt import esc
from stages.report.matrix import Matrix
from stages.report.player_data import SIM_LOG, RobotTrack
from stages.trajectory import TRAJECTORY_FILE

VENDOR = ("vendor/player-vendor.min.js", "vendor/uPlot.iife.min.js")


def clip_tracks(
    ctx: ReportContext, m: Matrix, item: str, chains: dict[str, set[str]]
) -> list[RobotTrack]:
    """The robot columns of ``item`` that have a trajectory, with their simulations."""
    tracks = []
    for col in m.columns:
        cell = m.cell(item, col)
        traj = cell.trajectory_stage
        if traj is None or not (ctx.item_dir(traj, item) / TRAJECTORY_FILE).is_file():
            continue
        sims = tuple(
            (s, str(ctx.stages[s].params.get("mode", "")))
            for s, above in chains.items()
            if traj in above and (ctx.item_dir(s, item) / SIM_LOG).is_file()
        )
        tracks.append(RobotTrack(col.label, col.anchor, col.robot, traj, sims))
    return tracks


def human_dir(ctx: ReportContext, item: str, trajectory_stage: str) -> Path | None:
    """The nearest stage upstream of the trajectory stage with the item's human motion."""
    todo, seen = list(ctx.stages[trajectory_stage].input), set()
    while todo:
        s = todo.pop(0)
        if s in seen or s not in ctx.stages:
            continue
        seen.add(s)
        if (ctx.item_dir(s, item) / MOTION_FILE).is_file():
            return ctx.item_dir(s, item)
        todo += list(ctx.stages[s].input)
    return None


def player_html(
    data_file: str,
    tracks: list[RobotTrack],
    robot_js: dict[str, str],
    frames: int,
    fps: float,
    has_human: bool,
) -> str:
    """Markup + scripts; ``robot_js`` maps robot name -> path from the clip page."""
    lanes = (["human (skeleton)"] if has_human else []) + [t.label for t in tracks]
    has_sim = any(t.sim_stages for t in tracks)
    sim_box = (
        "<label><input type='checkbox' id='mf-sim'> simulated robot (orange, MuJoCo free base)</label>"
        if has_sim
        else ""
    )
    scripts = [f"<script src='../assets/{v}'></script>" for v in VENDOR]
    scripts.append("<script src='../assets/player.js'></script>")
    scripts += [f"<script src='{esc(p)}'></script>" for p in robot_js.values()]
    scripts.append(f"<script src='{esc(data_file)}'></script>")
    return (
        "<link rel='stylesheet' href='../assets/vendor/uPlot.min.css'>"
        "<section id='player'><h2>3D playback</h2>"
        "<div class='mf-controls'><button id='mf-play' type='button'>▶ play</button>"
        f"<input id='mf-slider' type='range' min='0' max='{frames - 1}' value='0' aria-label='frame'>"
        f"<span>frame <b id='mf-frame' data-frame='0'>0</b> / {frames - 1}</span>"
        f"<span id='mf-time'>0.00 s</span><span>{fps:g} frames/s</span>"
        "<label>speed <select id='mf-speed'><option>0.25</option><option>0.5</option>"
        "<option selected>1</option><option>2</option></select></label>"
        f"{sim_box}<label><input type='checkbox' id='mf-follow' checked> follow</label>"
        "<span id='mf-status'></span></div>"
        "<div class='mf-stage'><div id='mf-view'></div><div id='mf-plots'></div></div>"
        f"<p class='mf-lanes'>Left to right: {esc(' | '.join(lanes))}."
        " Drag to orbit, scroll to zoom; space plays, arrow keys step; click a plot to seek."
        " Blue discs: feet in contact in the simulation.</p></section>" + "".join(scripts)
    )
