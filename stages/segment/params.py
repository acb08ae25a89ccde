"""Params of the segmentation (shared by the ``segment`` stage and the parameter sweep).

Windows are in seconds, so they mean the same at any frame rate:
    window_s = 2.0   the evaluated window (the seed's T): about two gait cycles, so one
                     window holds a full period of a cyclic behaviour and H does not peak
                     inside it.
    model_s = 1.0    the first model after a (re)start (the seed's k): the shortest
                     segment the detector can produce; 1 s still spans a full walking
                     cycle (the seed's k = T = 2.5 s forbids any segment shorter than
                     2.5 s, e.g. 13_30's 1.8 s of jumping jacks).
    step_s = 1/12    H is evaluated every 1/12 s (Barbic's 10 frames at 120 fps): cuts
                     land far finer than the +-0.5 s tolerance, at T / l times less cost.
``T``, ``k``, ``l`` (frames at ``seed_fps`` 120) override the seconds when given: that is
how the seed's own settings (T 300, k = T, l 10) are reproduced.

    tau = 0.9        PPCA keeps the fewest components holding 90 % of the variance.
    threshold        "chi2" (default, scale-free; stages.segment.barbic): a peak of the
                     PPCA Mahalanobis distance must rise and fall by the ratio
                     chi2.ppf(quantile, D) / D, D = the feature columns used, so the
                     threshold follows the model rather than the data's units; "ratio":
                     a fixed factor R_ratio; "absolute": the seed's difference R (60000
                     on its unscaled features).
    quantile = 0.9999 of chi2; chosen on 86_01 + 13_30 (docs/segmentation.md, leave-one-
                     recording-out: benchmarks/segment_loro.py).
    direction        "both" (default): the online detector runs forward and on the
                     reversed clip and the cut sets are merged (barbic.merge_cuts); the
                     forward pass alone cannot cut within k + T of the start or of a
                     restart, the backward pass is blind at the other end. "forward":
                     the seed's one pass.
Seed-faithful: ``direction: forward, threshold: absolute, standardize: false, T: 300,
k: 300, l: 10, R: 60000``.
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
    window_s: float = Field(2.0, gt=0)  # evaluated window (the seed's T)
    model_s: float = Field(1.0, gt=0)  # first model after a (re)start (the seed's k)
    step_s: float = Field(1 / 12, gt=0)  # step between evaluations (the seed's l)
    T: int | None = Field(None, ge=10)  # frames at seed_fps; overrides window_s
    k: int | None = Field(None, ge=10)  # frames at seed_fps; overrides model_s
    l: int | None = Field(None, ge=1)  # frames at seed_fps; overrides step_s
    threshold: Literal["chi2", "ratio", "absolute"] = "chi2"
    quantile: float = Field(0.9999, gt=0.5, lt=1)  # chi2 mode (docs/segmentation.md)
    R: float = Field(60000.0, gt=0)  # absolute mode (seed)
    R_ratio: float = Field(2.0, gt=1)  # ratio mode
    seed_fps: float = Field(120.0, gt=0)  # the rate T, k, l are counted at
    labels: str | None = None  # labels.csv, only to draw true transitions in the PNG
    label_first_frame: int | None = None  # label frame number of motion frame 0
    plot: bool = True

    def detector_value(self) -> float:
        """The number the detector's threshold mode reads (quantile, R_ratio or R)."""
        return {"chi2": self.quantile, "ratio": self.R_ratio, "absolute": self.R}[self.threshold]

    def frames(self, fps: float) -> dict[str, int]:
        """T, k, l in frames of a clip at ``fps``."""

        def at(frames: int | None, seconds: float) -> int:
            s = seconds if frames is None else frames / self.seed_fps
            return max(1, int(round(s * fps)))

        return {"T": at(self.T, self.window_s), "k": at(self.k, self.model_s),
                "l": at(self.l, self.step_s)}  # fmt: skip
