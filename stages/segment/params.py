"""Params of the segmentation (shared by the ``segment`` stage and the parameter sweep).

Defaults are the seed's (section 3.4, Table 3), each with its reason:
    tau = 0.9   PPCA keeps the fewest components holding 90 % of the variance: enough to
                model one behaviour, few enough that a new one shows up as off-model energy.
    T = 300     frames in the evaluated window: 2.5 s at 120 fps, about two gait cycles, so
                one window holds a full period of a cyclic behaviour and H does not peak
                inside it.
    k = T       the first model after a (re)start is as long as the window: no behaviour
                shorter than T can be its own segment, and the first covariance is fitted
                on 300 frames, not on a handful.
    l = 10      H is evaluated every 10 frames (Barbic's step): cuts land on a 1/12 s grid,
                far finer than the +-0.5 s tolerance, and the cost is T/l times lower.
    R = 60000   the seed's absolute rise/fall of H (its unscaled 69-dim features); used in
                ``threshold: absolute``.
Frame counts are read at ``seed_fps`` (120, the CMU rate) and rescaled to the clip's fps,
so they keep meaning 2.5 s and 1/12 s.

    direction   "both" (default): the online detector runs forward and on the reversed
                clip and the cut sets are merged (stages.segment.barbic.merge_cuts); the
                forward pass alone cannot cut within k + T of the start or of a restart
                (it needs a valley first), the backward pass is blind at the other end,
                so together they cover the whole clip. "forward": the seed's one pass.

Recommended: ``direction: both``, ``threshold: ratio`` (both defaults) on standardised
features, R_ratio = 2 (H must double from its valley and halve again after the peak: a
scale-free "the new frames are twice as improbable as the old ones"), and T = 240,
k = 120 (2 s window, 1 s first model: the seed's k = T = 2.5 s forbids any segment
shorter than 2.5 s, e.g. 13_30's 1.8 s of jumping jacks). On 86_01 + 13_30 every T in
210..270 x k in 90..150 x R_ratio in 1.75..2 at tau 0.9 gives pooled P, R >= 0.9
(docs/segmentation.md has the grid, its edges and where it breaks).
Seed-faithful: ``direction: forward, threshold: absolute, standardize: false`` with the
defaults T 300, k = T, R 60000.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from runner.stage import Params


class SegmentParams(Params):
    """Params of the segment stage."""

    features: Literal["spatiotemporal", "quaternion"] = "spatiotemporal"
    direction: Literal["both", "forward"] = (
        "both"  # both: run forward and on the time-reversed clip
    )
    standardize: bool = True  # z-score each column over the clip (scale-free PPCA noise)
    tau: float = Field(0.9, gt=0, lt=1)
    T: int = Field(300, ge=10)
    k: int | None = Field(None, ge=10)  # None: k = T
    l: int = Field(10, ge=1)
    threshold: Literal["ratio", "absolute"] = "ratio"
    R: float = Field(60000.0, gt=0)  # absolute mode (seed)
    R_ratio: float = Field(2.0, gt=1)  # ratio mode (scale-free, recommended)
    seed_fps: float = Field(120.0, gt=0)  # T, k, l are frames at this rate
    labels: str | None = None  # labels.csv, only to draw true transitions in the PNG
    label_first_frame: int | None = None  # label frame number of motion frame 0
    plot: bool = True
