"""The window loop shared by every backend, and its split over processes.

A clip is solved in overlapping windows of ``window`` frames, so time and memory grow
linearly with its length. Window k + 1 starts ``context`` frames before the first frame
window k did not commit; those frames are held at their committed values (continuity of
velocity and acceleration), and the last ``overlap - context`` frames of a window are
solved again by the next one, which sees their future. Before each window the frames no
window has seen yet get the warm start (``warmstart.py``), continuing from the last
solved frame; the backend's state of the overlapping frames (the banded solver's
multipliers) is carried into the next window.

``workers`` > 1 cuts the clip into segments solved in forked processes (windows depend on
their predecessor, segments do not), then re-solves a seam window around every cut from
the stitched result with ``context`` frames held at both ends, so every hard constraint
holds across the cuts.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import numpy as np

from stages.retarget.solver.problem import Problem, Window, WindowInfo, WindowStats
from stages.retarget.solver.warmstart import DEFAULT_WARM_START, WarmStart, warm_start

#: Shortest segment a worker gets (frames): below this the seams cost more than they save.
MIN_SEGMENT = 90


class Backend(Protocol):
    """A solver of one window NLP."""

    name: str

    def solve(self, win: Window, X0: np.ndarray, carry: Any) -> tuple[np.ndarray, Any, WindowInfo]:
        """Solve ``win`` from X0 (W, nx) (held frames unchanged); return (X, state, info)."""
        ...

    def carry_over(self, state: Any, offset: int, w: int) -> Any:
        """The state for a window starting ``offset`` frames later, ``w`` frames long."""
        ...


class Windowing(NamedTuple):
    """How a clip is cut into windows (frames)."""

    window: int = 300
    overlap: int = 30  # frames the next window solves again
    context: int = 3  # committed frames the next window holds


DEFAULT_WINDOWING = Windowing()


def solve(
    pr: Problem,
    backend: Backend,
    windowing: Windowing = DEFAULT_WINDOWING,
    workers: int = 1,
    warm: WarmStart = DEFAULT_WARM_START,
) -> tuple[np.ndarray, list[WindowStats]]:
    """Solve the clip window by window; returns x (T, nx) and one ``WindowStats`` per window."""
    if workers > 1:
        return _solve_parallel(pr, backend, windowing, workers, warm)
    return _solve_sequential(pr, backend, windowing, warm)


def _solve_sequential(
    pr: Problem, backend: Backend, wd: Windowing, warm: WarmStart
) -> tuple[np.ndarray, list[WindowStats]]:
    t_total = pr.n_frames
    x_out = pr.x_init.copy()
    stats: list[WindowStats] = []
    committed, solved_to, state, prev_start = 0, 0, None, 0
    context = max(1, min(wd.context, wd.overlap)) if t_total > wd.window else 0
    while committed < t_total:
        start = max(committed - context, 0) if committed > 0 else 0
        end = min(start + wd.window, t_total)
        warm_start(pr, x_out, solved_to, end, warm)
        carry = (
            backend.carry_over(state, start - prev_start, end - start)
            if state is not None
            else None
        )
        X, state, info = backend.solve(
            pr.window(start, end, committed - start), x_out[start:end], carry
        )
        x_out[start:end] = X
        stats.append(WindowStats(start, end, *info))
        prev_start, solved_to = start, end
        committed = end if end == t_total else end - (wd.overlap - context)
    return x_out, stats


def segments(t_total: int, workers: int, pad: int) -> list[tuple[int, int, int, int]]:
    """(solve start, solve end, keep start, keep end) of each worker's segment.

    The clip is cut into ``workers`` equal parts (fewer if a part would be shorter than
    ``MIN_SEGMENT``); each part is solved with ``pad`` extra frames on both sides so that
    the frames it keeps see their neighbours, as the window overlap does.
    """
    n = max(1, min(workers, t_total // MIN_SEGMENT))
    cuts = np.linspace(0, t_total, n + 1).round().astype(int)
    return [(max(a - pad, 0), min(b + pad, t_total), a, b) for a, b in zip(cuts[:-1], cuts[1:])]


def _can_fork() -> bool:
    import multiprocessing as mp

    return "fork" in mp.get_all_start_methods() and not mp.current_process().daemon


def _segment_worker(
    pr: Problem, backend: Backend, wd: Windowing, warm: WarmStart, conn: Any
) -> None:
    """Child process: solve one segment, send (x, stats) or the exception back."""
    try:
        conn.send(_solve_sequential(pr, backend, wd, warm))
    except BaseException as exc:  # re-raised in the parent with its type and message
        conn.send(exc)
    finally:
        conn.close()


def _solve_segments(
    parts: list[Problem], backend: Backend, wd: Windowing, warm: WarmStart
) -> list[tuple[np.ndarray, list[WindowStats]]]:
    """Each segment in a forked process (the compiled model is inherited, nothing is
    pickled but the results); in turn when the process cannot fork (no ``fork``, or a
    daemonic pool worker, which may not start children)."""
    if not _can_fork():
        return [_solve_sequential(p, backend, wd, warm) for p in parts]
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    procs, conns = [], []
    for p in parts:
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_segment_worker, args=(p, backend, wd, warm, send))
        proc.start()
        send.close()
        procs.append(proc)
        conns.append(recv)
    results = [c.recv() for c in conns]
    for proc in procs:
        proc.join()
    for r in results:
        if isinstance(r, BaseException):
            raise r
    return results


def _solve_parallel(
    pr: Problem, backend: Backend, wd: Windowing, workers: int, warm: WarmStart
) -> tuple[np.ndarray, list[WindowStats]]:
    t_total = pr.n_frames
    segs = segments(t_total, workers, wd.overlap)
    if len(segs) == 1:
        return _solve_sequential(pr, backend, wd, warm)
    parts = _solve_segments([pr.segment(a, b) for a, b, _, _ in segs], backend, wd, warm)
    x = np.empty_like(pr.x_init)
    stats: list[WindowStats] = []
    for (a, _, ka, kb), (xs, st) in zip(segs, parts):
        x[ka:kb] = xs[ka - a : kb - a]
        stats += [w._replace(start=w.start + a, end=w.end + a) for w in st]
    k = max(1, min(wd.context, wd.overlap))
    for _, _, cut, _ in segs[1:]:  # seams: re-solve around each cut, both ends held
        s0, s1 = max(cut - wd.overlap, 0), min(cut + wd.overlap, t_total)
        X, _, info = backend.solve(pr.window(s0, s1, k, k), x[s0:s1], None)
        x[s0:s1] = X
        stats.append(WindowStats(s0, s1, *info))
    return x, stats
