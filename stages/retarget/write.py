"""Write one retargeted item: trajectory.npz, trajectory.csv (in a selectable layout,
``csv_layouts.py``), trajectory_info.csv (seed Table 7), metrics.json, joints.png.

Shared by the ``retarget`` stage and its per-frame baselines so that every retargeter's
outputs have the same files and keys.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from stages.trajectory import RobotTrajectory, save_trajectory

#: Joints drawn in joints.png when present (substring match on the joint name).
PLOT_JOINTS: tuple[str, ...] = ("knee", "hip_l_pitch", "left_hip_pitch", "arm_l_04", "left_elbow")


def plot_joints(path: Path, traj: RobotTrajectory, robot: Any) -> None:
    """A few joint curves with their limits (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    picks = [i for i, n in enumerate(traj.joint_names) if any(p in n for p in PLOT_JOINTS)][:4]
    picks = picks or list(range(min(4, len(traj.joint_names))))
    t = np.arange(traj.n_frames) / traj.fps
    fig, axes = plt.subplots(len(picks), 1, figsize=(8, 1.8 * len(picks)), sharex=True)
    for ax, i in zip(np.atleast_1d(axes), picks):
        ax.plot(t, traj.joints_rad[:, i], lw=1.2)
        for b in (robot.limits.lower_rad[i], robot.limits.upper_rad[i]):
            ax.axhline(b, ls="--", lw=0.8, color="grey")
        ax.set_ylabel(f"{traj.joint_names[i]}\nrad", fontsize=8)
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def check_layout(csv_layout: str, fps: float, robot_name: str) -> str:
    """The resolved CSV layout, or a StageError before any solving (bad name, fps not 30)."""
    from runner.errors import StageError
    from stages.retarget.csv_layouts import UNITREE_FPS, CsvLayoutError, resolve_layout

    try:
        layout = resolve_layout(csv_layout, robot_name)
    except CsvLayoutError as exc:
        raise StageError(f"params.csv_layout: {exc}") from None
    if layout == "unitree_lafan" and abs(fps - UNITREE_FPS) > 1e-9:
        raise StageError(
            f"params.csv_layout: unitree_lafan is {UNITREE_FPS:g} fps by definition but params.fps"
            f" is {fps:g}; set fps: 30 or csv_layout: plain (or openloong)"
        )
    return layout


def write_item(
    out_dir: Path,
    robot: Any,
    qpos: np.ndarray,
    fps: float,
    metrics: dict[str, Any],
    provenance: dict[str, Any],
    csv_layout: str = "auto",
    schedule: tuple[np.ndarray, tuple[str, ...]] | None = None,
) -> None:
    """Write the five output files of one retargeted item into ``out_dir``.

    ``csv_layout``: ``auto`` (the robot's default, ``csv_layouts.DEFAULT_LAYOUT``) or one of
    ``csv_layouts.LAYOUTS``; the layout used is recorded in the provenance. ``schedule``:
    the stance schedule ``(contacts (T, F) bool, foot_names)`` written into trajectory.npz.
    """
    from stages.retarget.csv_layouts import (
        resolve_layout,
        write_trajectory_csv,
        write_trajectory_info,
    )

    layout = resolve_layout(csv_layout, robot.name)
    traj = RobotTrajectory(
        fps=fps,
        joint_names=robot.joint_names,
        qpos=qpos,
        robot=robot.name,
        base_body=robot.config.base_body,
        base_known=True,
        provenance={**provenance, "csv_layout": layout},
        contacts=schedule[0] if schedule is not None else None,
        foot_names=schedule[1] if schedule is not None else (),
    )
    save_trajectory(traj, out_dir)
    write_trajectory_csv(Path(out_dir) / "trajectory.csv", traj, robot, layout)
    write_trajectory_info(Path(out_dir) / "trajectory_info.csv", traj, robot)
    Path(out_dir, "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    plot_joints(Path(out_dir) / "joints.png", traj, robot)
