"""The ``preview`` stage: a small rendered picture of a robot trajectory, without physics.

For clips that no validation stage rendered, the report shows this strip of frames so
that every clip x robot pair has a picture. It plays the trajectory kinematically (the
base pose and joints as given, no simulation) through the same offscreen MuJoCo renderer
as ``validate`` (``render.FrameRenderer``: EGL, visual geoms only), a handful of small
frames, so it costs about a second per clip on one core. Output:
``outputs/<stage>/<item>/preview.png``.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from runner.stage import Inputs, Params
from stages.trajectory_input import TrajectoryStage


class PreviewParams(Params):
    """Params of ``preview``."""

    robot: str = ""  # robot name or robot.yaml path; "" = the trajectory's own ``robot``
    frames: int = Field(default=5, ge=1, le=12)  # evenly spaced over the clip
    width: int = Field(default=192, ge=64, le=640)  # of one frame, pixels
    height: int = Field(default=240, ge=64, le=640)


class PreviewStage(TrajectoryStage):
    """Render a few frames of a trajectory, kinematically, into one strip."""

    name = "preview"
    Params = PreviewParams
    outputs = ("preview.png",)
    libraries = ("numpy", "mujoco", "pin", "matplotlib", "pyyaml")

    def run(self, inputs: Inputs, params: PreviewParams, out_dir: Path) -> None:
        import numpy as np

        from runner.errors import StageError
        from stages.trajectory_input import trajectory_for_robot
        from stages.validate.render import FrameRenderer, egl_available

        traj, robot, _, _ = trajectory_for_robot(inputs, params.robot, self.name)
        why = egl_available()
        if why is not None:
            raise StageError(
                f"item {inputs.item}: preview needs headless OpenGL (EGL): {why}; install Mesa"
                " EGL (libegl1) or leave the preview stage out of the pipeline"
            )
        picks = np.linspace(0, traj.n_frames - 1, params.frames).round().astype(int)
        ren = FrameRenderer(robot, params.width, params.height, ghost=False)
        base_z = max(float(np.median(traj.base_pos_m[:, 2])), 0.3)
        ren.cam.distance = 2.6 * base_z + 0.5  # the whole robot in a portrait frame
        try:
            images = []
            for i in picks:
                x, y, _ = traj.base_pos_m[i]
                q = robot.qpos_mj(traj.base_pos_m[i], traj.base_quat_wxyz[i], traj.joints_rad[i])
                images.append(ren.frame(q, lookat_m=(x, y, 0.8 * base_z)))
        finally:
            ren.close()
        write_strip(
            out_dir / "preview.png", images, picks / traj.fps, f"{robot.name} · {inputs.item}"
        )


def write_strip(path: Path, images: list, times_s, title: str) -> None:
    """Frames side by side with their times, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = images[0].shape[:2]
    fig, axes = plt.subplots(
        1, len(images), figsize=(len(images) * w / 100, h / 100 + 0.3), squeeze=False
    )
    for ax, img, t in zip(axes[0], images, times_s):
        ax.imshow(img)
        ax.axis("off")
        ax.text(
            0.03, 0.97, f"{t:.1f} s", transform=ax.transAxes, fontsize=8, va="top", color="white"
        )
    fig.suptitle(f"{title} (kinematic, no physics)", fontsize=8)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=1 - 0.3 / (h / 100 + 0.3), wspace=0.02)
    fig.savefig(path, dpi=100)
    plt.close(fig)
