"""Online PPCA segmentation (Barbic et al. 2004, PPCA variant; seed 3.4), run both ways.

Walk k forward from the current segment start s in steps of ``step`` frames. At each k
fit PPCA to frames [s, k) and compute H(k), the mean Mahalanobis distance of the next T
frames [k, k+T) (:mod:`stages.segment.ppca`). While the window holds the same behaviour
as the model, H stays low; when a new behaviour enters the window, H rises, and it falls
again once k passes the transition and the model starts to absorb the new frames. So a
transition is a *peak* of H: the algorithm cuts at the peak's k, restarts with s at the
cut and k = s + k0, and repeats.

A peak is confirmed when H has risen from its lowest value since the restart (the
valley) and fallen back after the peak, both by the threshold:
    * ``mode="absolute"`` (the seed): H_peak - H_valley >= R and H_peak - H_now >= R.
    * ``mode="ratio"`` (scale-free): H_peak / H_valley >= R and H_peak / H_now >= R.
      Multiplying every feature (or H) by a constant leaves the ratios unchanged, so one R
      serves any units and any feature set.
    * ``mode="chi2"`` (scale-free, the default): for frames of the modelled behaviour the
      squared Mahalanobis distance under the PPCA model is chi-square distributed: its
      principal part with s degrees of freedom, its residual part (off the subspace, over
      the noise variance) with D - s, the whole with D. The ratio test above is used with
      R = chi2.ppf(q, D) / D: the window's mean distance must rise from the valley (and
      fall after the peak) by as much as the q-quantile of one model frame exceeds its
      mean. One frame, not a mean of T: mocap frames 1/120 s apart are so correlated
      that a window carries about one frame's worth of independent evidence, and the
      single-frame quantile is the conservative end of that. The whole distance, not the
      residual alone: a new behaviour can move along the model's own principal axes (a
      walk speeding up into a jog), which the residual does not see. R follows the
      dimension of the features (more dimensions: a tighter distribution, a lower R);
      ``threshold`` is the quantile q.
The fall is tested against the valley *before* a new low replaces it: a drop straight
below the old valley is the clearest fall there is.

The online pass is blind near its own starts: it cannot cut within k0 + T of the clip
start or of a restart, because it needs a valley (a window still inside the old
behaviour) before the peak. :func:`segment_both` therefore runs the same detector on the
time-reversed clip too, where those places are far from the (reversed) start, and merges
the two cut sets (:func:`merge_cuts`).
"""

from __future__ import annotations

from functools import cache
from typing import NamedTuple

import numpy as np

from stages.segment.ppca import RunningStats, ppca_precision, window_mahalanobis

MODES = ("chi2", "ratio", "absolute")


@cache
def chi2_ratio(quantile: float, dof: int) -> float:
    """chi2.ppf(quantile, dof) / dof: how far one chi-square draw exceeds its mean."""
    from scipy.stats import chi2

    return float(chi2.ppf(quantile, max(dof, 1)) / max(dof, 1))


class Trace(NamedTuple):
    """The H sequence: per evaluated k, the segment start it was measured from."""

    k: np.ndarray  # (N,) frame index of the window start (the candidate cut)
    h: np.ndarray  # (N,) mean squared Mahalanobis distance
    start: np.ndarray  # (N,) segment start s of the model
    dims: np.ndarray  # (N,) PPCA components kept


def segment_ppca(
    x: np.ndarray,
    tau: float,
    window: int,
    k0: int,
    step: int,
    threshold: float,
    mode: str = "ratio",
    min_window: int | None = None,
) -> tuple[list[int], Trace]:
    """Cut frames (0-based, each the first frame of a new segment) and the H trace.

    Args:
        x: (T, D) features, already centred/standardised as wanted.
        tau: PPCA energy threshold in (0, 1).
        window: T, frames in the evaluated window.
        k0: frames in the first model after a (re)start (the seed's k = T).
        step: frames between evaluated k (the seed's l).
        threshold: R (difference in "absolute" mode, factor > 1 in "ratio" mode, the
            quantile q in (0, 1) in "chi2" mode).
        min_window: at the clip's end the window may shrink down to this many frames
            (None: it never shrinks, the seed's rule; then nothing is cut in the last T).
    """
    if mode not in MODES:
        raise ValueError(f"unknown threshold mode {mode!r}; use one of {', '.join(MODES)}")
    n, d = x.shape
    mw = window if min_window is None else min(min_window, window)
    cuts: list[int] = []
    ks: list[int] = []
    hs: list[float] = []
    starts: list[int] = []
    dims: list[int] = []
    s = 0
    while s + k0 + mw <= n:
        model, win = RunningStats(d), RunningStats(d)
        model.add(x[s : s + k0])
        k = s + k0
        win.add(x[k : min(k + window, n)])
        r = chi2_ratio(threshold, d) if mode == "chi2" else threshold
        tracker = PeakTracker(r, "absolute" if mode == "absolute" else "ratio")
        cut = -1
        while True:
            prec, dim = ppca_precision(model.covariance(), tau)
            h = window_mahalanobis(win, model.mean(), prec)
            ks.append(k)
            hs.append(h)
            starts.append(s)
            dims.append(dim)
            found = tracker.update(k, h)
            if found is not None:
                cut = found
                break
            nxt = min(step, n - mw - k)
            if nxt <= 0:
                break
            model.add(x[k : k + nxt])
            end_old, end_new = min(k + window, n), min(k + nxt + window, n)
            win.add(x[end_old:end_new])
            win.add(x[k : k + nxt], sign=-1)
            k += nxt
        if cut < 0:
            break
        cuts.append(cut)
        s = cut
    trace = Trace(np.array(ks), np.array(hs), np.array(starts), np.array(dims))
    return cuts, trace


class PeakTracker:
    """Valley and peak of H since a restart; reports the peak's k once it is confirmed."""

    def __init__(self, threshold: float, mode: str) -> None:
        self.r, self.mode = threshold, mode
        self.valley, self.peak, self.peak_k = np.inf, -np.inf, -1

    def update(self, k: int, h: float) -> int | None:
        """Feed H(k); the confirmed peak's k, or None. The fall is tested before a new
        low replaces the valley (a drop below the old valley confirms the peak)."""
        if _confirmed(self.valley, self.peak, h, self.r, self.mode):
            return self.peak_k
        if h < self.valley:  # a new low: the valley moves, the peak search restarts
            self.valley, self.peak, self.peak_k = h, h, k
        elif h > self.peak:
            self.peak, self.peak_k = h, k
        return None


def _confirmed(valley: float, peak: float, now: float, r: float, mode: str) -> bool:
    if not np.isfinite(valley) or peak <= valley:
        return False
    if mode == "absolute":
        return peak - valley >= r and peak - now >= r
    return peak >= r * valley and peak >= r * max(now, 1e-300)


class BothWays(NamedTuple):
    """Merged cuts and what each pass found (all in forward frame indices)."""

    cuts: list[int]
    forward: list[int]
    backward: list[int]
    both: list[int]  # merged cuts that both passes found (paired)
    forward_trace: Trace
    backward_trace: Trace  # k / start mapped to forward frames (boundary positions)


def segment_both(
    x: np.ndarray,
    tau: float,
    window: int,
    k0: int,
    step: int,
    threshold: float,
    mode: str = "ratio",
) -> BothWays:
    """The online detector forward and on the reversed clip, merged by :func:`merge_cuts`.

    Both passes let the window shrink to k0 frames at the clip's end, so the shortest
    segment either pass can produce, first or last, is k0 long, the same as after a
    restart. The backward pass's cut c' (first frame of a new segment in reversed time)
    is the boundary n - c' in forward time.
    """
    n = len(x)
    fwd, ftr = segment_ppca(x, tau, window, k0, step, threshold, mode, min_window=k0)
    rev, rtr = segment_ppca(x[::-1].copy(), tau, window, k0, step, threshold, mode, k0)
    bwd = sorted(n - c for c in rev)
    btr = Trace(n - rtr.k, rtr.h, n - rtr.start, rtr.dims)
    cuts, paired = merge_cuts(fwd, bwd, pair_distance=window // 2, min_gap=k0)
    return BothWays(cuts, fwd, bwd, paired, ftr, btr)


def merge_cuts(
    forward: list[int], backward: list[int], pair_distance: int, min_gap: int
) -> tuple[list[int], list[int]]:
    """Merge the cut sets of the two passes. Returns (cuts, the cuts both passes found).

    1. Pair forward and backward cuts one to one, closest pairs first, when they are at
       most ``pair_distance`` (T / 2) apart: each pass puts a transition where its own
       model stops explaining the window, so the two estimates of one transition bracket
       it, and a window of T frames cannot tell apart transitions closer than T / 2.
       A pair keeps the forward position (the seed's estimate: where the old behaviour's
       model first fails).
    2. Keep every unpaired cut of either pass: it lies where the other pass was blind
       (near that pass's start or restart) or the other pass missed it.
    3. Non-maximum suppression at ``min_gap`` (k0, the shortest segment a restart allows):
       paired cuts first, then single ones in time order; a cut closer than ``min_gap``
       to one already kept is dropped.
    """
    f, b = sorted(forward), sorted(backward)
    cand = sorted(
        (abs(x - y), i, j) for i, x in enumerate(f) for j, y in enumerate(b)
        if abs(x - y) <= pair_distance
    )  # fmt: skip
    used_f: set[int] = set()
    used_b: set[int] = set()
    paired = []
    for _, i, j in cand:
        if i in used_f or j in used_b:
            continue
        used_f.add(i)
        used_b.add(j)
        paired.append(f[i])
    singles = [x for i, x in enumerate(f) if i not in used_f]
    singles += [y for j, y in enumerate(b) if j not in used_b]
    kept: list[int] = []
    for c in sorted(paired) + sorted(singles):
        if all(abs(c - k) >= min_gap for k in kept):
            kept.append(c)
    return sorted(kept), sorted(paired)
