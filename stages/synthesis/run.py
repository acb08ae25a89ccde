"""The synthesize stage's work: inputs -> graph -> plan -> motion -> checks -> files."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from runner.errors import StageError
from runner.stage import Inputs
from stages.motion import Motion, save_motion
from stages.motion.body import body_geometry
from stages.motion.contacts import ContactParams, foot_contacts
from stages.motion.skeleton import SkeletonError, SkeletonMap, map_skeleton
from stages.synthesis import smoothness
from stages.synthesis.assemble import Assembled, assemble, lock_feet
from stages.synthesis.graph import (
    GraphParams,
    MotionGraph,
    common_skeleton,
    largest_strong_component,
    topology_key,
)
from stages.synthesis.nodes import behaviour_spans, load_inputs, make_nodes
from stages.synthesis.plan import random_walk, resolve_entry, sequence_plan

PLOT_LANDMARKS = ("l_shoulder", "l_elbow", "l_knee", "r_shoulder", "r_elbow", "r_knee")


def synthesize(inputs: Inputs, params, out_dir: Path) -> None:
    loaded, segments = load_inputs(inputs)
    motions = common_skeleton(loaded)
    rescaled = sorted(i for i in motions if motions[i] is not loaded[i])
    items = list(motions)
    fps_any = next(iter(motions.values())).fps
    w = max(int(round(params.blend_s * fps_any)), 2)
    search = max(int(round(params.search_s * fps_any)), 1)
    min_frames = {
        i: max(int(round(params.min_node_s * m.fps)), 2 * w + 4) for i, m in motions.items()
    }
    behaviours = {}
    if params.labels:
        path = inputs.resolve(params.labels)
        behaviours = {i: behaviour_spans(path, m, i, params.label_fps) for i, m in motions.items()}
    names = {n for m in motions.values() for n in m.joint_names}
    bad = sorted(set(params.joint_weights) - names)
    if bad:
        raise StageError(
            f"synthesize.params.joint_weights: no joint {bad[0]!r} in any clip; joints: {', '.join(sorted(names))}"
        )
    chunk = {i: max(int(round(params.node_s * m.fps)), min_frames[i]) for i, m in motions.items()}
    nodes, notes = make_nodes(motions, segments, min_frames, behaviours, chunk)
    if not nodes:
        raise StageError(
            f"synthesize: no clip is longer than min_node_s / 2 blend windows ({min_frames} frames)"
        )
    gp = GraphParams(
        params.distance, w, search, params.stride, params.window_samples,
        dict(params.joint_weights), params.default_weight, params.calm_ratio,
        smoothness.smooth_frames(params.smooth_s, fps_any),
    )  # fmt: skip
    graph = MotionGraph(motions, nodes, gp)
    minima = graph.local_minima_costs()
    if params.threshold is not None:
        threshold, quantile = params.threshold, None
    else:
        quantile = params.threshold_quantile
        threshold = float(np.quantile(minima, quantile)) if len(minima) else 0.0
    info: dict = {
        "n_nodes": len(nodes), "threshold": threshold, "threshold_quantile": quantile,
        "n_candidate_transitions": int(len(minima)), "rescaled_to_common_skeleton": rescaled,
    }  # fmt: skip
    if params.mode == "random":
        g = walk_graph(graph, motions, minima, threshold, quantile, params.join_quantile, notes)
        kept = g.nodes
        info.update(
            threshold=g.threshold, threshold_quantile=g.quantile, n_edges=g.n_edges,
            n_nodes_kept=len(kept), n_edges_kept=len(g.edges),
            rough_windows_allowed=g.rough, clips_not_joined=g.left_out,
        )  # fmt: skip
        threshold = g.threshold
        n_out = int(round(params.seconds * motions[kept[0].item].fps))
        visits = random_walk(kept, g.edges, n_out, w, params.seed)
    else:
        entries = [resolve_entry(e, nodes, items) for e in params.sequence]
        visits = sequence_plan(graph, entries)
    used = sorted({v.item for v in visits}, key=items.index)
    out = assemble(motions, visits, w, params.blend, items)
    base = motions[visits[0].item]
    motion = Motion(
        base.fps, base.joint_names, base.parents, base.offsets, out.root_pos, out.rotations
    )
    positions = motion.positions()
    smap = _skeleton_map(base.joint_names, params.skeleton)
    feet = None
    if smap is not None:
        feet = [[smap.index[f"{s}_ankle"], smap.index[f"{s}_toe"]] for s in ("l", "r")]
        feet = [[j for j in f if j >= 0] for f in feet]
        if params.foot_lock:
            key = topology_key(base)
            contacts = [
                _contacts(motions[i], smap)
                if topology_key(motions[i]) == key
                else np.zeros((motions[i].n_frames, 2), dtype=bool)  # never in the output
                for i in items
            ]
            out, positions = lock_feet(out, positions, feet, contacts)
    motion = motion.replace(
        root_pos=out.root_pos,
        provenance={
            "synthesized": True,
            "mode": params.mode,
            "seed": params.seed if params.mode == "random" else None,
            "sequence": list(params.sequence),
            "skeleton_from": visits[0].item,
            "sources": {i: motions[i].provenance.get("source", i) for i in used},
            "blend": params.blend,
            "blend_frames": w,
        },
    )
    save_motion(motion, out_dir, positions=positions)
    _write_sources(out_dir / "sources.csv", out)
    metrics = _metrics(motions, items, used, out, positions, feet, motion.fps, params.smooth_s)
    metrics.update(info, warnings=notes, foot_lock_max_m=out.foot_lock_max_m)
    for t in metrics["transitions"]:
        if t["cost"] > threshold:
            warnings.warn(
                f"transition {t['from']} -> {t['to']} distance {t['cost']:.3f} > threshold"
                f" {threshold:g}",
                stacklevel=2,
            )
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
    if params.plot:
        from stages.synthesis.plot import plot_transitions

        joints = {lm: smap.index[lm] for lm in PLOT_LANDMARKS if smap.has(lm)} if smap else {}
        plot_transitions(
            out_dir / "transitions.png", motion.rotations, motion.fps, joints, out.windows
        )
    for msg in notes:
        warnings.warn(msg, stacklevel=2)


class WalkGraph(NamedTuple):
    """The component a random walk runs on, and how the threshold was reached."""

    nodes: list
    edges: list
    n_edges: int  # before pruning
    threshold: float
    quantile: float | None  # None: absolute threshold
    rough: bool  # blends through windows with impacts were needed
    left_out: list[str]  # clips outside the component


def walk_graph(
    graph: MotionGraph, motions: dict[str, Motion], minima: np.ndarray, threshold: float,
    quantile: float | None, join_quantile: float, notes: list[str],
) -> WalkGraph:  # fmt: skip
    """Prune the graph to its largest strongly connected component at the threshold.

    Fallbacks, each recorded in ``notes``: with no cycle, first allow blends through rough
    windows, then (adaptive threshold only) raise the quantile half-way to 1 at a time; and
    while clips of the component's skeleton stay outside it, raise the quantile up to
    ``join_quantile``, so every clip given is used when it can be.
    """
    items = list(motions)
    rough = False

    def prune() -> tuple[list, list, int]:
        edges = graph.edges(threshold, allow_rough=rough)
        return (*largest_strong_component(graph.nodes, edges), len(edges))

    def raise_quantile(cap: float, why: str) -> None:
        nonlocal quantile, threshold
        quantile = min(cap, quantile + max((1.0 - quantile) / 2, 0.05))
        threshold = float(np.quantile(minima, quantile))
        notes.append(f"threshold quantile raised to {quantile:g} {why}")

    kept, kept_edges, n_edges = prune()
    while not kept:
        if not rough:
            rough = True
            notes.append("no cycle through calm windows; windows with impacts allowed")
        elif quantile is not None and quantile < 1.0 and len(minima):
            raise_quantile(1.0, "to find a cycle")
        else:
            raise StageError(_no_cycle_message(motions, minima, threshold))
        kept, kept_edges, n_edges = prune()
    while quantile is not None and quantile < join_quantile:
        key = topology_key(motions[kept[0].item])
        joined = {n.item for n in kept}
        if all(i in joined for i in items if topology_key(motions[i]) == key):
            break
        raise_quantile(join_quantile, "to join more clips")
        kept, kept_edges, n_edges = prune()
    joined = {n.item for n in kept}
    left_out = [i for i in items if i not in joined]
    if left_out:
        notes.append(
            f"clips not joined to the graph: {', '.join(left_out)}"
            f" ({_why_apart(motions, left_out, sorted(joined))})"
        )
    return WalkGraph(kept, kept_edges, n_edges, threshold, quantile, rough, left_out)


def _why_apart(motions: dict[str, Motion], apart: list[str], joined: list[str]) -> str:
    """Why clips are outside the graph: another skeleton, or no cheap enough transition."""
    keys = {topology_key(motions[i]) for i in joined}
    other = [i for i in apart if topology_key(motions[i]) not in keys]
    if other:
        return (
            f"{', '.join(other)}: other joints or frame rate than {', '.join(joined)};"
            " ingest them onto one skeleton and rate first"
        )
    return "no transition into and out of them at the threshold"


def _no_cycle_message(motions: dict[str, Motion], minima: np.ndarray, threshold: float) -> str:
    """The error when no cycle exists: which clips could not be joined and why."""
    items = list(motions)
    groups: dict[tuple, list[str]] = {}
    for i in items:
        groups.setdefault(topology_key(motions[i]), []).append(i)
    if len(minima) == 0:
        parts = [", ".join(g) for g in groups.values()]
        why = (
            "their skeletons or frame rates differ (groups: " + "; ".join(parts) + ")"
            if len(groups) > 1
            else "their nodes are too short for two blend windows, or every window is rough"
        )
        return f"synthesize: clips {', '.join(items)} could not be joined: no candidate transition, {why}"
    return (
        f"synthesize: clips {', '.join(items)} could not be joined into a cycle of transitions"
        f" with distance <= {threshold:g} (cheapest candidate {minima.min():.3g}); raise"
        " params.threshold or leave it unset (adaptive)"
    )


def _skeleton_map(joint_names: tuple[str, ...], overrides: dict[str, str]) -> SkeletonMap | None:
    """The roles of the output skeleton; None (no foot lock, no plot) when it has no feet."""
    try:
        return map_skeleton(joint_names, overrides)
    except SkeletonError as exc:
        warnings.warn(f"synthesize: no foot lock or joint plot: {exc}", stacklevel=2)
        return None


def _contacts(m: Motion, smap: SkeletonMap) -> np.ndarray:
    """(T, 2) support flags of the left and right foot (the shared contact rule)."""
    c = foot_contacts(body_geometry(m, smap, m.positions()), m.fps, ContactParams())
    return np.stack([c["l"], c["r"]], axis=1)


def _write_sources(path: Path, out: Assembled) -> None:
    lines = ["out_start,out_end,source_item,src_start,src_end"]
    lines += [f"{a},{b},{item},{s},{e}" for a, b, item, s, e in out.rows]
    path.write_text("\n".join(lines) + "\n")


def _metrics(
    motions: dict[str, Motion], items: list[str], used: list[str], out: Assembled,
    positions: np.ndarray, feet: list[list[int]] | None, fps: float, smooth_s: float,
) -> dict:  # fmt: skip
    """Transition ratios against the used clips' 99th percentiles, and jump excesses."""
    sm = smoothness.smooth_frames(smooth_s, fps)
    src = {i: smoothness.joint_speed_accel(motions[i].rotations, fps, sm) for i in used}
    raw = {i: smoothness.joint_speed_accel(motions[i].rotations, fps)[1] for i in used}
    ref = smoothness.source_reference([src[i][0] for i in used], [src[i][1] for i in used])
    ref_raw = smoothness.source_reference([src[i][0] for i in used], [raw[i] for i in used])
    speed, accel = smoothness.joint_speed_accel(out.rotations, fps, sm)
    _, accel_raw = smoothness.joint_speed_accel(out.rotations, fps)
    names = motions[used[0]].joint_names
    transitions = []
    for win in out.windows:
        rs, ra, j = smoothness.transition_ratios(speed, accel, ref, win.out_start, win.n_frames)
        _, ra_raw, _ = smoothness.transition_ratios(
            speed, accel_raw, ref_raw, win.out_start, win.n_frames
        )
        # the same frames of the two source clips, unblended, for comparison
        own = max(
            float((src[it][1][smoothness.around(f, win.n_frames)] / ref.accel_p99).max(initial=0.0))
            for it, f in ((win.from_item, win.from_frame), (win.to_item, win.to_frame))
        )
        transitions.append({
            "out_start": win.out_start, "n_frames": win.n_frames, "from": win.from_item,
            "from_frame": win.from_frame, "to": win.to_item, "to_frame": win.to_frame,
            "cost": round(win.cost, 5), "speed_ratio": round(rs, 4), "accel_ratio": round(ra, 4),
            "accel_ratio_raw": round(ra_raw, 4), "source_accel_ratio": round(own, 4),
            "accel_peak_joint": names[j] if j >= 0 else None,
        })  # fmt: skip
    src_pos = {i: motions[i].positions() for i in items if i in used}
    zeros = [np.zeros((motions[i].n_frames, 1, 3)) for i in items]
    roots = [src_pos[i][:, :1] if i in src_pos else z for i, z in zip(items, zeros)]
    root_jump = smoothness.excess_steps(positions[:, :1], roots, out.primary, out.secondary)
    result = {
        "transition_accel_ratio_max": max((t["accel_ratio"] for t in transitions), default=0.0),
        "transition_speed_ratio_max": max((t["speed_ratio"] for t in transitions), default=0.0),
        "transition_accel_ratio_raw_max": max(
            (t["accel_ratio_raw"] for t in transitions), default=0.0
        ),
        "root_jump_max_m": float(root_jump.max(initial=0.0)),
    }
    if feet:
        fj = [j for f in feet for j in f]
        fsrc = [
            src_pos[i][:, fj] if i in src_pos else np.zeros((motions[i].n_frames, len(fj), 3))
            for i in items
        ]
        result["feet_jump_max_m"] = float(
            smoothness.excess_steps(positions[:, fj], fsrc, out.primary, out.secondary).max(
                initial=0.0
            )
        )
    result.update(
        n_frames=int(len(out.root_pos)), fps=fps, seconds=(len(out.root_pos) - 1) / fps,
        n_transitions=len(transitions), sources_used=used,
        reference_accel_p99_median=float(np.median(ref.accel_p99)), accel_smooth_frames=sm,
        transitions=transitions,
    )  # fmt: skip
    return result
