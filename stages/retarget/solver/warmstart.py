"""The warm start every backend starts from: per-frame IK, boxed by the velocity limits.

Frames are solved in chunks of a few frames, each chunk started from the last solved
frame (its base moved with the start guess), by Levenberg-Marquardt on the per-frame
residual batched over the chunk (one compiled evaluation and one batched solve per
iteration). Rules:

* Continuity: a chunk starts from the previous frame, so the pass follows one branch of
  the inverse kinematics. Independent frames can settle in different branches (an arm
  flipped to the mirrored shoulder decomposition), which a velocity-limited solve cannot
  undo.
* Velocity box: frame ``a + k`` of a chunk may move at most ``(k + 1) vmax`` from the
  frame before the chunk, and the chunk is then clamped frame after frame to ``vmax``, so
  the start respects the velocity limits as the solution must. Near a singular arm pose
  the unbounded IK step jumps branches in one frame; the box forbids that. Chunks are
  short because the box of the k-th frame is k times wider.
* Branch first: the clip's first frame has no previous frame to follow, and the IK from
  the rest pose can settle on a branch the later frames then inherit. So it is solved by
  the keypoint positions alone from the rest pose and from ``starts - 1`` random joint
  configurations (seeded) at once, the best-tracking start kept, then with every term.
  From the rest pose alone: on Qinglong 01_01 mirrored (right elbow bent 145 deg at frame
  0) the upper-arm twist went to +2.6 rad where mink's IK finds -2.0, and the right arm was
  40-55 deg off the human's for 5 s; with the limb-direction residuals in the first solve
  an arm could fold through its limits (G1 01_01: upper arm 20 deg off for the whole clip).
* Off the limits: each chunk starts ``margin`` x the range inside the joint limits and the
  IK keeps every joint ``inset`` x its range inside them (the coupled solve may use the
  whole range). A joint on a limit hides the joints above it from the keypoints (an elbow
  straight at 0 gives the upper-arm twist no gradient), so a pass that parks a joint on a
  limit cannot bring it back. The first frame's solve keeps the inset too: from the rest
  pose without it, Qinglong's right upper-arm twist went onto its limit on the mirrored
  131_01 and stayed on that branch for the clip (keypoint error 3.4 cm, mink 2.0).

The values (chunk 2, margin 0.08, inset 0.06) were measured on the shipped clips
(docs/retargeting.md, "Warm start").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.retarget.compiled import evaluate_full
from stages.retarget.frame_model import FrameModel, positions_only
from stages.retarget.solver.problem import Problem


class WarmStart(NamedTuple):
    """Settings of the warm start."""

    first_iterations: int = 40  # the clip's first frame, from the rest pose
    starts: int = 16  # the first frame's IK starts: the rest pose and random configurations
    iterations: int = 6  # every later chunk, from the previous frame
    chunk: int = 2  # frames per batched solve
    margin: float = 0.08  # start of a chunk, fraction of each joint range inside the limits
    inset: float = 0.06  # the IK's bounds, fraction of each joint range inside the limits


DEFAULT_WARM_START = WarmStart()


def warm_start(
    pr: Problem, x_out: np.ndarray, begin: int, end: int, ws: WarmStart = DEFAULT_WARM_START
) -> None:
    """Write the warm start of frames [begin, end) into ``x_out`` (T, nx), in place.

    Frame ``begin - 1`` must already hold a solution (the previous window's) unless
    ``begin`` is 0.
    """
    fm, P, lower, upper = pr.fm, pr.P, pr.lower, pr.upper
    rng = np.where(np.isfinite(upper - lower), upper - lower, 0.0)
    span = rng * ws.margin
    lower, upper = lower + rng * ws.inset, upper - rng * ws.inset
    if begin == 0:
        x_out[0:1] = first_frame(fm, x_out[0], P[0], lower, upper, ws)
        begin = 1
    nx = x_out.shape[1]
    step = np.concatenate([np.full(nx - len(pr.vmax), np.inf), pr.vmax])
    for a in range(begin, end, ws.chunk):
        b = min(a + ws.chunk, end)
        ref = x_out[a - 1].copy()
        x_out[a:b] = np.clip(ref, lower + span, upper - span)
        k = np.arange(1, b - a + 1)[:, None]
        lo = np.minimum(np.maximum(lower, ref - k * step), upper)
        hi = np.maximum(np.minimum(upper, ref + k * step), lower)
        x_out[a:b] = np.clip(x_out[a:b], lo, hi)
        x_out[a:b, 0:3] += pr.x_init[a:b, 0:3] - pr.x_init[a - 1, 0:3]
        x_out[a:b] = batched_frame_solve(fm, x_out[a:b], P[a:b], lo, hi, ws.iterations)
        for t in range(a, b):
            np.clip(x_out[t], x_out[t - 1] - step, x_out[t - 1] + step, out=x_out[t])


def first_frame(
    fm: FrameModel,
    x0: np.ndarray,
    p: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    ws: WarmStart = DEFAULT_WARM_START,
) -> np.ndarray:
    """The clip's first frame (1, nx) from the start guess ``x0`` (nx,) and its parameters ``p``.

    Positions-only IK from ``x0`` and from ``ws.starts - 1`` random joint configurations
    inside the bounds (seeded), batched; the start that tracks best is then solved with
    every term.
    """
    X = np.repeat(x0[None], ws.starts, axis=0)
    bounded = np.isfinite(lower) & np.isfinite(upper)
    rng = np.random.default_rng(0)
    X[1:, bounded] = rng.uniform(lower[bounded], upper[bounded], (ws.starts - 1, bounded.sum()))
    P_pos = np.repeat(positions_only(p[None]), ws.starts, axis=0)
    X = batched_frame_solve(fm, X, P_pos, lower, upper, ws.first_iterations)
    r = evaluate_full(fm, X, P_pos)[0][:, :, 0]
    best = int(np.argmin(np.einsum("ti,ti->t", r, r)))
    return batched_frame_solve(fm, X[best : best + 1], p[None], lower, upper, ws.first_iterations)


def batched_frame_solve(
    fm: FrameModel,
    X: np.ndarray,
    P: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    iterations: int,
    lam: float = 1e-2,
) -> np.ndarray:
    """Levenberg-Marquardt IK of independent frames at once: X (W, nx) start, P (W, n_param).

    Each iteration is one compiled evaluation over all frames and one batched nx x nx
    solve. Each frame keeps its own damping and only accepts steps that lower its cost;
    steps are projected on the bounds (scalars or (W, nx) per-frame boxes).
    """
    X = X.copy()
    w, nx = X.shape
    r, H, g = evaluate_full(fm, X, P)[:3]
    H, g = _sym_batch(H), g[:, :, 0]
    cost = 0.5 * np.einsum("ti,ti->t", r[:, :, 0], r[:, :, 0])
    lam_t = np.full(w, lam)
    for _ in range(iterations):
        A = H.copy()
        diag = A.reshape(w, nx * nx)[:, :: nx + 1]  # a view of every frame's diagonal
        diag += lam_t[:, None] * (diag + 1e-6)
        dx = np.linalg.solve(A, g[:, :, None])[:, :, 0]
        Xn = np.clip(X - dx, lower, upper)
        rn, Hn, gn = evaluate_full(fm, Xn, P)[:3]
        cn = 0.5 * np.einsum("ti,ti->t", rn[:, :, 0], rn[:, :, 0])
        ok = cn < cost
        if ok.all():  # the common case: no masked copies
            X, H, g, cost = Xn, _sym_batch(Hn), gn[:, :, 0], cn
            lam_t = np.maximum(lam_t / 3.0, 1e-7)
            continue
        X[ok], H[ok], g[ok], cost[ok] = Xn[ok], _sym_batch(Hn[ok]), gn[ok, :, 0], cn[ok]
        lam_t = np.where(ok, np.maximum(lam_t / 3.0, 1e-7), lam_t * 5.0)
    return X


def _sym_batch(h_triu: np.ndarray) -> np.ndarray:
    """(W, n, n) upper triangles -> symmetric matrices."""
    h = h_triu + h_triu.transpose(0, 2, 1)
    n = h.shape[1]
    h.reshape(len(h), n * n)[:, :: n + 1] *= 0.5
    return h
