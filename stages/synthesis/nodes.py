"""Read the stage's inputs (motions, optional segments, optional behaviour labels) and
make the graph's nodes."""

from __future__ import annotations

import csv
from pathlib import Path

from runner.errors import StageError
from runner.stage import Inputs
from stages.motion import MOTION_FILE, Motion, load_motion
from stages.synthesis.graph import Node

SEGMENTS_FILE = "segments.csv"


def read_segments(path: Path) -> list[tuple[int, int, str]]:
    """``start_frame,end_frame,label`` rows (0-based inclusive) of a segment stage."""
    with open(path, newline="") as fh:
        rows = csv.reader(fh)
        header = [h.strip() for h in next(rows, [])]
        if header[:3] != ["start_frame", "end_frame", "label"]:
            raise StageError(f"{path}:1: header must be start_frame,end_frame,label")
        out = []
        for line, row in enumerate(rows, 2):
            if not row:
                continue
            try:
                out.append((int(row[0]), int(row[1]), row[2].strip()))
            except (IndexError, ValueError):
                raise StageError(
                    f"{path}:{line}: expected int,int,label, got {','.join(row)!r}"
                ) from None
    return sorted(out)


def load_inputs(
    inputs: Inputs,
) -> tuple[dict[str, Motion], dict[str, list[tuple[int, int, str]]] | None]:
    """Motions per item and, when given, segments per item (see the stage docstring)."""
    unknown = set(inputs.side) - {"segments", "motion"}
    if unknown:
        raise StageError(
            f"synthesize: unknown side input(s) {', '.join(sorted(unknown))}; use"
            " 'segments: <segment stage>' or 'motion: <ingest stage>'"
        )
    paths = dict(inputs.paths)
    if not paths:
        raise StageError("synthesize: the input has no items")
    first = next(iter(paths.values()))
    if (first / SEGMENTS_FILE).exists():
        if "motion" not in inputs.side:
            raise StageError(
                f"{first}: input is a segment stage (segments.csv, no motion.npz); add"
                " 'side_inputs: {motion: <ingest stage>}' or use 'input: <ingest stage>' with"
                " 'side_inputs: {segments: <segment stage>}'"
            )
        seg_paths, motion_paths = paths, dict(inputs.side["motion"])
    else:
        seg_paths, motion_paths = inputs.side.get("segments"), paths
    motions = {}
    for item in sorted(motion_paths):
        p = motion_paths[item]
        if not (p / MOTION_FILE).exists() and not str(p).endswith(".npz"):
            raise StageError(
                f"{p}: no {MOTION_FILE}; give synthesize an ingest stage as motion input"
            )
        motions[item] = load_motion(p)
    segments = None
    if seg_paths is not None:
        segments = {}
        for item, p in seg_paths.items():
            if item in motions:
                f = p / SEGMENTS_FILE if p.is_dir() else p
                if not f.exists():
                    raise StageError(
                        f"{p}: no {SEGMENTS_FILE}; the segments side input must be a segment stage"
                    )
                segments[item] = read_segments(f)
    return motions, segments


def behaviour_spans(
    labels_path: Path, motion: Motion, item: str, label_fps: float
) -> list[tuple[int, int, str]]:
    """The labels file's segments of ``item`` in motion frames (0-based inclusive)."""
    from stages.labels import read_labels, source_frame_of_first

    table = read_labels(labels_path)
    first = source_frame_of_first(motion.provenance)
    k = motion.fps / label_fps
    return [
        (round((s.start_frame - first) * k), round((s.end_frame - first) * k), s.label)
        for s in table.get(item, [])
    ]


def make_nodes(
    motions: dict[str, Motion],
    segments: dict[str, list[tuple[int, int, str]]] | None,
    min_frames: dict[str, int],
    behaviours: dict[str, list[tuple[int, int, str]]],
    chunk_frames: dict[str, int],
) -> tuple[list[Node], list[str]]:
    """Nodes and warnings: segments (short ones merged into the previous), or, for a clip
    without segments, pieces of ``chunk_frames`` (the last one takes the remainder) joined
    by natural edges, so that transitions can leave and enter it all along."""
    nodes: list[Node] = []
    warnings = []
    for item, m in motions.items():
        spans = (segments or {}).get(item)
        if spans is None:
            if segments is not None:
                warnings.append(f"{item}: no segments; used as one node")
            spans = clip_pieces(m.n_frames, chunk_frames[item])
        merged: list[list] = []
        for s, e, lab in spans:
            s, e = max(s, 0), min(e, m.n_frames - 1)
            if e < s:
                continue
            if merged and (
                merged[-1][1] - merged[-1][0] + 1 < min_frames[item] or e - s + 1 < min_frames[item]
            ):
                merged[-1][1] = e  # too short on its own: extend the previous node
            else:
                merged.append([s, e, lab])
        for s, e, lab in merged:
            if e - s + 1 < min_frames[item]:
                warnings.append(f"{item}: {lab} frames {s}-{e} shorter than min_node_s; skipped")
                continue
            nodes.append(
                Node(len(nodes), item, s, e, lab, _dominant(behaviours.get(item, []), s, e))
            )
    return nodes, warnings


def clip_pieces(n_frames: int, chunk: int) -> list[tuple[int, int, str]]:
    """A clip cut into ``chunk``-frame pieces named ``clip<i>`` (the last takes the rest)."""
    starts = list(range(0, max(n_frames - chunk, 0) + 1, chunk)) or [0]
    ends = [s - 1 for s in starts[1:]] + [n_frames - 1]
    return [(s, e, f"clip{i}") for i, (s, e) in enumerate(zip(starts, ends))]


def _dominant(spans: list[tuple[int, int, str]], s: int, e: int) -> str:
    """The behaviour label overlapping frames [s, e] the most ("" when none)."""
    best, label = 0, ""
    for a, b, lab in spans:
        ov = min(b, e) - max(a, s) + 1
        if ov > best:
            best, label = ov, lab
    return label
