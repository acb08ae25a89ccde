"""``dynamics.png``: residual wrench, ZMP excursion, torques and friction over time, with
the contact phases shaded (green both feet, blue / orange one foot, red flight)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stages.robot.dynamics import Dynamics

PHASE_COLOURS = {"double": "#d8f0d8", "first": "#d6e4f5", "second": "#fbe3cc", "flight": "#f7d4d4"}


def _phase(foot: np.ndarray) -> np.ndarray:
    """Per frame: 'double', 'first' (only the first foot), 'second', 'flight', or 'other'."""
    n = foot.sum(axis=1)
    out = np.full(len(foot), "other", dtype=object)
    out[n == 0] = "flight"
    if foot.shape[1] >= 2:
        out[n >= 2] = "double"
        out[(n == 1) & foot[:, 0]] = "first"
        out[(n == 1) & ~foot[:, 0]] = "second"
    return out


def _shade(ax, t: np.ndarray, phase: np.ndarray) -> None:
    dt = t[1] - t[0] if len(t) > 1 else 1.0
    start = 0
    for k in range(1, len(t) + 1):
        if k == len(t) or phase[k] != phase[start]:
            colour = PHASE_COLOURS.get(phase[start])
            if colour:
                ax.axvspan(t[start] - dt / 2, t[k - 1] + dt / 2, color=colour, lw=0, zorder=0)
            start = k


def plot_dynamics(dyn: Dynamics, path: Path, title: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    t = dyn.t_s
    phase = _phase(dyn.contacts.foot)
    names = dyn.contacts.foot_names
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    res_f = np.linalg.norm(dyn.residual_wrench[:, :3], axis=1) / dyn.weight_n
    res_t = np.linalg.norm(dyn.residual_wrench[:, 3:], axis=1)
    ratio = (np.abs(dyn.joint_torque_nm) / dyn.torque_limit_nm).max(axis=1)
    axes[0].plot(t, res_f, "k")
    axes[0].axhline(0.05, color="r", ls=":", lw=1)
    axes[0].set_ylabel("residual force\n/ body weight")
    axes[1].plot(t, res_t, "k")
    axes[1].set_ylabel("residual moment\nabout COM (N m)")
    axes[2].plot(t, 100.0 * dyn.zmp_outside_m, "k")
    axes[2].set_ylabel("ZMP outside\nsupport (cm)")
    axes[3].plot(t, ratio, "k", label="worst |tau| / limit")
    axes[3].plot(t, dyn.friction_use, "m", label="friction use")
    axes[3].axhline(1.0, color="r", ls=":", lw=1)
    axes[3].set_ylabel("ratio")
    axes[3].legend(loc="upper right", fontsize=8)
    axes[3].set_xlabel("time (s)")
    for ax in axes:
        _shade(ax, t, phase)
        ax.grid(alpha=0.3)
    legend = [
        Patch(color=PHASE_COLOURS["double"], label="both feet"),
        Patch(color=PHASE_COLOURS["flight"], label="flight"),
    ]
    if len(names) >= 2:
        legend[1:1] = [
            Patch(color=PHASE_COLOURS["first"], label=f"{names[0]} only"),
            Patch(color=PHASE_COLOURS["second"], label=f"{names[1]} only"),
        ]
    axes[0].legend(handles=legend, loc="upper right", fontsize=8, ncol=4)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name
