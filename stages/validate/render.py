"""Offscreen pictures of a run: an MP4 from a tracking camera and a contact sheet PNG.

Rendering uses MuJoCo's EGL context directly (``mujoco.egl.GLContext``, headless, Mesa
works) and the low-level ``mjr_*`` calls, so it works whatever ``MUJOCO_GL`` was when
MuJoCo was first imported in the process. Frames are drawn from the *logged* states after
the simulation, so rendering never slows the physics or changes the realtime factor.
The reference pose can be drawn beside the robot as a translucent ghost
(``ghost_offset_m`` to the robot's left), composited at ``GHOST_ALPHA`` opacity
(``FrameRenderer`` says why). Only the visual geoms are drawn, without floor reflection
and multisampling: software EGL rasterises every triangle on the CPU (Qinglong's meshes:
~260k mesh vertices), and those three cuts make a 480 x 352 frame ~6x cheaper (0.84 -> 0.12 s,
measured on this machine under load). The MP4 is H.264 via imageio-ffmpeg's ffmpeg.
After ``SLOW_RENDER_PROBE`` frames the whole video's time is estimated; above
``SLOW_RENDER_S`` a warning (shown in the run's notes) gives the estimate and the fix.
"""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stages.validate.reference import Reference
from stages.validate.sim import SimLog, SimModel

if TYPE_CHECKING:
    from stages.robot import Robot

GHOST_RGB = (0.35, 0.75, 1.0)
GHOST_ALPHA = 0.4  # opacity of the composited ghost
#: Frames timed before estimating the whole video; a warning when it will take longer.
SLOW_RENDER_PROBE = 5
SLOW_RENDER_S = 60.0


def egl_available() -> str | None:
    """None when an EGL context can be made here, else the reason it cannot."""
    try:
        ctx = _gl_context(64, 64)
        ctx.free()
        return None
    except Exception as exc:  # any failure means: no headless GL on this machine
        return f"{type(exc).__name__}: {exc}"


class FrameRenderer:
    """Draws a robot state (and optionally a ghost state) into an RGB array.

    The ghost is composited, not drawn with a translucent colour: MuJoCo's per-geom alpha
    blends every surface a ray crosses (front and back faces, overlapping links), so a
    mesh robot at alpha 0.3 covers its background by 0.64-0.71 (measured) and looks solid.
    Instead the frame is drawn twice, without the ghost (``A``) and with an opaque ghost
    (``B``), and blended ``A + ghost_alpha (B - A)``: exactly
    ``ghost_alpha`` opacity everywhere, occlusion between robot and ghost kept from ``B``.
    It doubles the rendering time of a frame with a ghost.
    """

    def __init__(
        self,
        robot: Robot,
        width: int,
        height: int,
        ghost: bool,
        ghost_alpha: float = GHOST_ALPHA,
        ghost_rgb: tuple[float, float, float] = GHOST_RGB,
    ) -> None:
        import copy

        import mujoco

        self.robot = robot
        self.m = copy.copy(robot.mj_model)
        self.m.vis.quality.offsamples = 0  # no MSAA: 2.5x faster in software GL
        self.m.geom_rgba[hidden_geoms(self.m), 3] = 0.0  # MuJoCo skips invisible geoms
        self.m.vis.global_.offwidth = max(width, self.m.vis.global_.offwidth)
        self.m.vis.global_.offheight = max(height, self.m.vis.global_.offheight)
        self.width, self.height = width, height
        self.ctx = _gl_context(width, height)
        self.d = mujoco.MjData(self.m)
        self.d_ghost = mujoco.MjData(self.m) if ghost else None
        self.scene = mujoco.MjvScene(self.m, maxgeom=4 * self.m.ngeom + 100)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.azimuth, self.cam.elevation = 160.0, -12.0
        self.cam.distance = 3.2 * max(float(self.m.stat.extent), 0.6) + (1.0 if ghost else 0.0)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = (
            0  # no mirrored second render of the scene
        )
        self.opt = mujoco.MjvOption()
        self.ghost_alpha = float(ghost_alpha)
        self.ghost_rgba = np.array([*ghost_rgb, 1.0], dtype=np.float32)
        self.pert = mujoco.MjvPerturb()
        self.con = mujoco.MjrContext(self.m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        self.viewport = mujoco.MjrRect(0, 0, width, height)
        self.rgb = np.zeros((height, width, 3), dtype=np.uint8)
        self.base = self.m.body(robot.config.base_body).id

    def frame(
        self, qpos: np.ndarray, qpos_ghost: np.ndarray | None = None, lookat_m=None
    ) -> np.ndarray:
        """RGB ``(height, width, 3)`` uint8 of MuJoCo ``qpos`` (free-base model layout).

        The camera looks at the midpoint of robot and ghost, or at ``lookat_m`` if given."""
        import mujoco

        m, d = self.m, self.d
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        look = d.xpos[self.base].copy()
        ghost = qpos_ghost is not None and self.d_ghost is not None
        if ghost:
            self.d_ghost.qpos[:] = qpos_ghost
            mujoco.mj_kinematics(m, self.d_ghost)
            look = 0.5 * (look + self.d_ghost.xpos[self.base])
        self.cam.lookat[:] = (
            (look[0], look[1], 0.55 * max(look[2], 0.3)) if lookat_m is None else lookat_m
        )
        mujoco.mjv_updateScene(
            m, d, self.opt, self.pert, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )
        without = self._draw()
        if not ghost:
            return without
        n0 = self.scene.ngeom
        mujoco.mjv_addGeoms(
            m, self.d_ghost, self.opt, self.pert, mujoco.mjtCatBit.mjCAT_DYNAMIC, self.scene
        )
        for g in range(n0, self.scene.ngeom):
            self.scene.geoms[g].rgba[:] = self.ghost_rgba
        with_ghost = self._draw()
        a = self.ghost_alpha
        mixed = (1.0 - a) * without + a * with_ghost.astype(np.float32)
        return np.rint(mixed).astype(np.uint8)

    def _draw(self) -> np.ndarray:
        import mujoco

        mujoco.mjr_render(self.viewport, self.scene, self.con)
        mujoco.mjr_readPixels(self.rgb, None, self.viewport, self.con)
        return np.flipud(self.rgb).copy()

    def close(self) -> None:
        self.con.free()
        self.ctx.free()


def hidden_geoms(m) -> np.ndarray:
    """``(ngeom,)`` mask of the robot's collision geoms, when it has visual-only geoms
    (contype = conaffinity = 0) to show instead: the same meshes drawn twice cost twice
    the (software) rasterisation, and under a translucent colour they doubled every layer.
    The world's geoms (the floor) stay."""
    collides = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
    on_robot = m.body_rootid[m.geom_bodyid] != 0
    visual = ~collides & on_robot & (m.geom_rgba[:, 3] > 0)
    return collides & on_robot if visual.any() else np.zeros(m.ngeom, dtype=bool)


def render_run(
    robot: Robot,
    sm: SimModel,
    log: SimLog,
    ref: Reference,
    out_dir: Path,
    fps: float = 25.0,
    width: int = 480,
    height: int = 360,
    ghost: bool = True,
    ghost_offset_m: float = 1.0,
    sheet_frames: int = 8,
) -> list[str]:
    """Write ``video.mp4`` and ``contact_sheet.png``; return their names."""
    import imageio_ffmpeg

    width, height = width - width % 16, height - height % 16  # H.264 macro blocks
    qpos = _qpos(robot, log.base_pos_m, log.base_quat_wxyz, log.joints_rad)
    ghost_pos = ref.base_pos_m + np.array([0.0, ghost_offset_m, 0.0])
    qpos_ref = _qpos(robot, ghost_pos, ref.base_quat_wxyz, ref.joints_rad) if ghost else None
    times = np.arange(0.0, log.t_s[-1] + 1e-9, 1.0 / fps)
    idx = np.searchsorted(log.t_s, times).clip(0, len(log.t_s) - 1)

    ren = FrameRenderer(robot, width, height, ghost)
    try:
        writer = imageio_ffmpeg.write_frames(
            str(out_dir / "video.mp4"),
            (width, height),
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            quality=6,
            macro_block_size=16,
            ffmpeg_log_level="error",
        )
        writer.send(None)
        sheet_at = set(np.linspace(0, len(idx) - 1, max(1, sheet_frames)).round().astype(int))
        sheet: list[tuple[float, np.ndarray]] = []
        t0 = time.perf_counter()
        for f, i in enumerate(idx):
            img = ren.frame(qpos[i], None if qpos_ref is None else qpos_ref[i])
            writer.send(np.ascontiguousarray(img))
            if f in sheet_at:
                sheet.append((float(log.t_s[i]), img))
            if f == SLOW_RENDER_PROBE - 1:
                _warn_if_slow((time.perf_counter() - t0) / SLOW_RENDER_PROBE, len(idx), fps)
        writer.close()
    finally:
        ren.close()
    _contact_sheet(sheet, out_dir / "contact_sheet.png", f"{robot.name}, {sm.mode} base")
    return ["video.mp4", "contact_sheet.png"]


def _warn_if_slow(seconds_per_frame: float, n_frames: int, fps: float) -> None:
    """Warn (in the run's notes) when the whole video will take longer than SLOW_RENDER_S."""
    total = seconds_per_frame * n_frames
    if total > SLOW_RENDER_S:
        warnings.warn(
            f"rendering {n_frames} frames at {seconds_per_frame:.2f} s each (software EGL): about"
            f" {total:.0f} s; lower video_fps (now {fps:g}) or render fewer items",
            stacklevel=2,
        )


def _qpos(robot: Robot, base_pos_m, base_quat_wxyz, joints_rad) -> np.ndarray:
    """``(L, nq)`` free-base MuJoCo qpos rows (the rendering model keeps the free joint)."""
    q = np.zeros((len(joints_rad), robot.mj_model.nq))
    q[:, :3] = base_pos_m
    q[:, 3:7] = base_quat_wxyz
    q[:, robot.mj_qpos_index] = joints_rad
    return q


def _contact_sheet(frames: list[tuple[float, np.ndarray]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(4, len(frames))
    rows = -(-len(frames) // cols)
    h, w = frames[0][1].shape[:2]
    fig, axes = plt.subplots(
        rows, cols, figsize=(cols * w / 100, rows * h / 100 + 0.4), squeeze=False
    )
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (t, img) in zip(axes.ravel(), frames):
        ax.imshow(img)
        ax.text(  # inside the frame: titles of a lower row can hide under the row above
            0.02, 0.97, f"t = {t:.2f} s", transform=ax.transAxes, color="white",
            fontsize=9, va="top",
        )  # fmt: skip
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _gl_context(width: int, height: int):
    """A current headless EGL context (MuJoCo's own wrapper)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from mujoco.egl import GLContext

    ctx = GLContext(width, height)
    ctx.make_current()
    return ctx
