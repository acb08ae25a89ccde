"""The window loop shared by every backend, and its split over processes.

A clip is solved in overlapping windows of ``window`` frames, so time and memory grow
linearly with its length. Window k + 1 starts ``context`` frames before the first frame
window k did not commit; those frames are held at their committed values (continuity of
velocity and acceleration), and the last ``overlap - context`` frames of a window are
solved again by the next one, which sees their future. Before each window the frames no
window has seen yet get the warm start (``warmstart.py``), continuing from the last
solved frame; the backend's state of the overlapping frames (the banded solver's
multipliers) is carried into the next window.

A window whose result does not converge (by the backend's own test and by every
constraint family's violation measure, ``constraints.py``) is retried, in this order:
``more_iterations`` (the same solve continued with 4x the iteration limit; skipped after
a stall, where more iterations do not help), ``reinitialised`` (a fresh warm start of its
free frames, one frame per chunk with twice the IK iterations, then 4x the iterations),
``smaller_window`` (its free frames solved in windows of half the length, each with the
first two retries). The attempt that converged, or else the least violating one, is kept,
and ``WindowStats`` records every attempt taken.

``workers`` > 1 cuts the clip into segments solved in forked processes (windows depend on
their predecessor, segments do not), then re-solves a seam window around every cut from
the stitched result with ``context`` frames held at both ends, so every hard constraint
holds across the cuts.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import numpy as np

from stages.retarget.solver.constraints import FAMILIES, violated, violations
from stages.retarget.solver.problem import (
    CONVERGED,
    STALLED,
    Problem,
    Window,
    WindowInfo,
    WindowStats,
)
from stages.retarget.solver.warmstart import DEFAULT_WARM_START, WarmStart, warm_start

#: Shortest segment a worker gets (frames): below this the seams cost more than they save.
MIN_SEGMENT = 90
#: The retries of a window that did not converge, in order.
RETRIES: tuple[str, ...] = ("more_iterations", "reinitialised", "smaller_window")
#: Iteration limit of a retry, times the backend's own.
RETRY_EFFORT = 4
#: A window is split for the ``smaller_window`` retry only if its halves are this long.
MIN_RETRY_WINDOW = 30
#: Status of a window the backend called converged whose constraints still do not hold.
VIOLATED = "violated"


class Backend(Protocol):
    """A solver of one window NLP."""

    name: str

    def solve(
        self, win: Window, X0: np.ndarray, carry: Any, effort: int = 1
    ) -> tuple[np.ndarray, Any, WindowInfo]:
        """Solve ``win`` from X0 (W, nx) (held frames unchanged) with ``effort`` x the
        iteration limit; return (X, state, info)."""
        ...

    def carry_over(self, state: Any, offset: int, w: int) -> Any:
        """The state for a window starting ``offset`` frames later, ``w`` frames long."""
        ...


class Windowing(NamedTuple):
    """How a clip is cut into windows (frames)."""

    window: int = 200  # chosen on the shipped clips (docs/retargeting.md, "Window length")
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
        state, st = solve_window(pr, backend, x_out, start, end, committed - start, 0, carry, warm)
        stats.append(st)
        prev_start, solved_to = start, end
        committed = end if end == t_total else end - (wd.overlap - context)
    return x_out, stats


class _Attempt(NamedTuple):
    X: np.ndarray
    state: Any
    info: WindowInfo
    violation: dict[str, float]
    status: str

    @property
    def badness(self) -> tuple[bool, float]:
        """Sort key: converged first, then the smallest violation relative to tolerance."""
        rel = max(self.violation[f.key] / f.tolerance for f in FAMILIES)
        return (self.status != CONVERGED, rel)


def _attempt(
    pr: Problem, backend: Backend, win: Window, X0: np.ndarray, carry: Any, effort: int
) -> _Attempt:
    X, state, info = backend.solve(win, X0, carry, effort)
    v = violations(pr.fm, X, win)
    status = info.status
    if status == CONVERGED and violated(v):
        status = VIOLATED
    return _Attempt(X, state, info, v, status)


def solve_window(
    pr: Problem,
    backend: Backend,
    x_out: np.ndarray,
    start: int,
    end: int,
    n_fixed: int,
    n_fixed_tail: int,
    carry: Any,
    warm: WarmStart,
    split: bool = True,
) -> tuple[Any, WindowStats]:
    """Solve frames [start, end) of ``x_out`` in place (its values there are the start),
    with the retries of ``RETRIES``; returns the backend state for the next window."""
    win = pr.window(start, end, n_fixed, n_fixed_tail)
    X0 = x_out[start:end].copy()
    tried = [_attempt(pr, backend, win, X0, carry, 1)]
    names: list[str] = []
    if tried[-1].status != CONVERGED and tried[-1].status != STALLED:
        names.append(RETRIES[0])
        tried.append(_attempt(pr, backend, win, tried[-1].X, tried[-1].state, RETRY_EFFORT))
    if tried[-1].status != CONVERGED:
        names.append(RETRIES[1])
        fresh = x_out.copy()
        fresh[start:end] = X0
        again = warm._replace(chunk=1, iterations=2 * warm.iterations)
        warm_start(pr, fresh, start + max(n_fixed, 1), end - n_fixed_tail, again)
        tried.append(_attempt(pr, backend, win, fresh[start:end], None, RETRY_EFFORT))
    best = min(tried, key=lambda a: a.badness)
    state = best.state
    x_out[start:end] = best.X
    iterations = sum(a.info.iterations for a in tried)
    seconds = sum(a.info.seconds for a in tried)
    status, viol, detail = best.status, best.violation, best.info.detail
    free = end - start - n_fixed - n_fixed_tail
    if status != CONVERGED and split and free >= 2 * MIN_RETRY_WINDOW:
        # Two windows: the first holds the leading frames, the second the first one's
        # last frames (continuity) and the trailing ones; at least two, so that every
        # acceleration (and a dynamics row, three frames) at the cut is in one window.
        names.append(RETRIES[2])
        x_out[start:end] = X0
        mid, context = start + n_fixed + free // 2, max(n_fixed, 2)
        halves = ((start, mid, n_fixed, 0), (mid - context, end, context, n_fixed_tail))
        parts = [solve_window(pr, backend, x_out, a, b, k0, k1, None, warm, split=False)[1]
                 for a, b, k0, k1 in halves]  # fmt: skip
        iterations += sum(p.iterations for p in parts)
        seconds += sum(p.seconds for p in parts)
        worst = max(parts, key=lambda p: p.status != CONVERGED)
        status, detail, state = worst.status, worst.detail, None
        viol = {k: max(p.max_violation[k] for p in parts) for k in viol}
    return state, WindowStats(start, end, status, iterations, seconds, tuple(names), viol, detail)


def segments(t_total: int, workers: int, pad: int) -> list[tuple[int, int, int, int]]:
    """(solve start, solve end, keep start, keep end) of each worker's segment.

    The clip is cut into ``workers`` equal parts (fewer if a part would be shorter than
    ``MIN_SEGMENT``); each part is solved with ``pad`` extra frames on both sides so that
    the frames it keeps see their neighbours, as the window overlap does.
    """
    n = max(1, min(workers, t_total // MIN_SEGMENT))
    cuts = np.linspace(0, t_total, n + 1).round().astype(int).tolist()  # ints for metrics.json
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
        stats.append(solve_window(pr, backend, x, s0, s1, k, k, None, warm)[1])
    return x, stats
