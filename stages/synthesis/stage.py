"""The ``synthesize`` stage: splice clips or segments into a new motion through a motion
graph (seed 3.5). A gather: one task receives every item of its input.

Inputs (either way round, because a segment folder holds no motion):
    * ``input: ingest`` (or any stage writing ``motion.npz``) with the optional side input
      ``segments: segment`` -> nodes are the segments; without it, whole clips;
    * ``input: segment`` with the side input ``motion: ingest``.

Outputs in ``outputs/<stage>/<name>/``: ``motion.npz`` (the ingest format),
``sources.csv`` (``out_start,out_end,source_item,src_start,src_end``, 0-based inclusive;
a blend window belongs to the row it leads into), ``metrics.json``, ``transitions.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from runner.stage import Inputs, Params, Stage


class SynthesizeParams(Params):
    """Params of ``synthesize`` (durations in s, distances RMS rad or m)."""

    name: str = "synth"  # the output item id
    mode: Literal["random", "sequence"] = "random"
    seconds: float = Field(20.0, gt=0)  # random: length of the walk
    seed: int = 0  # random: walk seed
    sequence: list[str] = []  # sequence: clip names, item:label, or behaviour labels
    distance: Literal["joint_angle", "point_cloud"] = "joint_angle"
    joint_weights: dict[str, float] = {}  # joint name -> weight (joint_angle distance)
    default_weight: float = Field(1.0, ge=0)  # weight of joints not listed
    threshold: float | None = Field(None, gt=0)  # absolute: edge if distance <= this
    # threshold unset: the quantile of all candidate transitions' distances (local minima)
    threshold_quantile: float = Field(0.25, gt=0, le=1)
    # ... raised up to this quantile while clips of the same skeleton stay unjoined
    join_quantile: float = Field(0.75, gt=0, le=1)
    blend: Literal["slerp", "squad"] = "slerp"
    blend_s: float = Field(0.8, gt=0)  # blend window length
    search_s: float = Field(
        1.0, gt=0
    )  # exits searched in a node's last search_s, entries in its first
    stride: int = Field(2, ge=1)  # candidate frame step of the search
    window_samples: int = Field(6, ge=1)  # frames of the window compared
    calm_ratio: float | None = Field(1.0, gt=0)  # windows peaking above this x p99 are not blended
    min_node_s: float = Field(1.5, gt=0)  # shorter segments are merged into their neighbour
    node_s: float = Field(3.0, gt=0)  # a clip without segments: nodes of this length
    labels: str | None = None  # behaviour labels (file,start_frame,end_frame,label) naming nodes
    label_fps: float = Field(120.0, gt=0)  # frame rate of the labels file's frame numbers
    foot_lock: bool = True
    skeleton: dict[str, str] = {}  # role -> joint overrides of the output skeleton (feet, plot)
    smooth_s: float = Field(0.1, ge=0)  # Savitzky-Golay window of the acceleration check
    plot: bool = True

    @model_validator(mode="after")
    def _check(self) -> SynthesizeParams:
        if self.mode == "sequence" and not self.sequence:
            raise ValueError("mode sequence needs a non-empty 'sequence' list")
        if any(w < 0 for w in self.joint_weights.values()):
            raise ValueError("joint_weights must be >= 0")
        return self


class SynthesizeStage(Stage):
    """Motion graph synthesis: random walk or a given sequence, smooth transitions."""

    name = "synthesize"
    version = "1"
    Params = SynthesizeParams
    gather = True
    outputs = ("motion.npz", "sources.csv", "metrics.json", "transitions.png")
    file_params = ("labels",)
    libraries = ("numpy", "scipy", "matplotlib")

    def run(self, inputs: Inputs, params: SynthesizeParams, out_dir: Path) -> None:
        from stages.synthesis.run import synthesize

        synthesize(inputs, params, out_dir)
