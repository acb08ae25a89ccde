"""Limb workspaces by joint-space sampling (seed 2.7), vectorised.

The seed samples each limb's joints at 15 degree steps ("recursive assignment") and
plots the reachable end points. The number of samples is the product of the steps over
the joints, so only the joints that actually move the end point are sampled
(``kinematics.moving_joints``): a wrist roll whose axis passes through the wrist centre adds
nothing but a factor of 16. The grid is expanded joint by joint along the chain, like
the seed's recursion but on whole arrays: level ``k`` holds the poses of every sampled
combination of the first ``k`` joints, so each placement is composed once per prefix,
not once per sample. The outermost joint is looped over to bound memory.

Points are expressed in the base keypoint's frame (origin at the shoulder or hip, axes
of the chest or pelvis body), so extents read as reach from the shoulder or hip.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from stages.robot.tree import axis_rotation, joint_kind

if TYPE_CHECKING:
    from stages.robot.model import Robot


class LimbWorkspace(NamedTuple):
    """The sampled workspace of one limb."""

    limb: str
    joints: tuple[str, ...]  # the sampled joints
    n_points: int  # samples = reachable end points computed
    extent_m: tuple[float, float, float]  # max - min along x, y, z of the base frame
    lower_m: np.ndarray  # (3,) bounding box corner
    voxel_size_m: float
    voxels: np.ndarray  # (V, 3) int, occupied voxel indices (floor(p / voxel_size))
    volume_m3: float  # V * voxel_size^3
    sample_m: np.ndarray  # (S, 3) float32 uniform random subset of the points (S <= max_sample)
    seconds: float


def joint_grid(lower: float, upper: float, step_rad: float) -> np.ndarray:
    """Values from ``lower`` to ``upper`` inclusive with spacing at most ``step_rad``."""
    n = int(np.ceil((upper - lower) / step_rad - 1e-9)) + 1
    return np.linspace(lower, upper, max(n, 2))


def limb_points(
    robot: Robot,
    base: str,
    end: str,
    grids: dict[str, np.ndarray],
    first_value: float | None = None,
):
    """End points ``(N, 3)`` in the base keypoint frame for the product of ``grids``.

    Joints on the path that are not in ``grids`` are held at the rest pose. When
    ``first_value`` is given the first sampled joint takes only that value (chunking).
    """
    m = robot.pin_model
    kb, ke = robot.keypoints[base], robot.keypoints[end]
    path = robot.path_joints(kb.moving_body, ke.moving_body)
    rest = robot.rest_pose
    R = np.eye(3)[None]  # (M, 3, 3) poses of every sampled prefix, in the base moving body
    p = np.zeros((1, 3))
    first = next(j for j in path if j in grids)
    for k, name in enumerate(path):
        jid = m.getJointId(name)
        M = m.jointPlacements[jid]
        p = p + R @ M.translation  # (M, 3)
        R = R @ M.rotation
        values = grids.get(name, np.array([rest[robot.joint_index(name)]]))
        if name == first and first_value is not None:
            values = np.array([first_value])
        _, axis = joint_kind(m.joints[jid])
        rot = axis_rotation(axis, values)  # (V, 3, 3)
        if k == len(path) - 1:  # last joint: only the end point is needed, not (M*V, 3, 3)
            w = rot @ ke.offset_m  # (V, 3)
            p = (p[:, :, None] + R @ w.T).transpose(0, 2, 1).reshape(-1, 3)  # (M*V, 3)
            break
        R = (R[:, None] @ rot[None]).reshape(-1, 3, 3)
        p = np.repeat(p, len(values), axis=0)
    return (p - kb.offset_m) @ kb.rotation  # rows: rotation.T @ (p - offset)


def _voxel_keys(pts: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """Unique int64 keys of the voxels holding ``pts`` (21 bits per axis)."""
    v = np.floor(pts / voxel_size_m).astype(np.int64) + (1 << 20)
    return np.unique((v[:, 0] << 42) | (v[:, 1] << 21) | v[:, 2])


def _voxel_indices(keys: np.ndarray) -> np.ndarray:
    mask = (1 << 21) - 1
    return np.stack([(keys >> 42) & mask, (keys >> 21) & mask, keys & mask], axis=1) - (1 << 20)


def sample_limb(
    robot: Robot,
    limb: str,
    step_deg: float = 15.0,
    voxel_size_m: float = 0.05,
    max_sample: int = 200_000,
    seed: int = 0,
) -> LimbWorkspace:
    """Sample one configured limb (``robot.config.workspace[limb]``)."""
    from stages.robot.kinematics import moving_joints

    t0 = time.perf_counter()
    spec = robot.config.workspace[limb]
    joints = moving_joints(robot, spec.base, spec.end)
    lim = robot.limits
    step = np.deg2rad(step_deg)
    grids = {
        j: joint_grid(
            lim.lower_rad[robot.joint_index(j)], lim.upper_rad[robot.joint_index(j)], step
        )
        for j in joints
    }
    total = int(np.prod([len(g) for g in grids.values()]))
    keep = min(1.0, max_sample / total)
    rng = np.random.default_rng(seed)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    keys, samples = [], []
    for v in grids[joints[0]]:  # bound memory: one value of the first joint at a time
        pts = limb_points(robot, spec.base, spec.end, grids, first_value=v)
        lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
        keys.append(_voxel_keys(pts, voxel_size_m))
        pick = rng.random(len(pts)) < keep
        samples.append(pts[pick].astype(np.float32))
    voxels = _voxel_indices(np.unique(np.concatenate(keys)))
    return LimbWorkspace(
        limb,
        joints,
        total,
        tuple(float(x) for x in hi - lo),
        lo,
        voxel_size_m,
        voxels,
        float(len(voxels) * voxel_size_m**3),
        np.concatenate(samples),
        time.perf_counter() - t0,
    )


def plot_limb(ws: LimbWorkspace, robot_name: str, path) -> None:
    """Three orthogonal projections (front YZ, side XZ, top XY) of a limb's points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4))
    pts = ws.sample_m
    for ax, (i, j, title) in zip(
        axes, ((1, 2, "front (y-z)"), (0, 2, "side (x-z)"), (0, 1, "top (x-y)"))
    ):
        ax.scatter(pts[:, i], pts[:, j], s=0.3, alpha=0.25, linewidths=0, color="tab:blue")
        ax.plot([0], [0], "r+", markersize=10)
        ax.set_title(title)
        ax.set_xlabel("xyz"[i] + " (m)")
        ax.set_ylabel("xyz"[j] + " (m)")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"{robot_name} {ws.limb}: {ws.n_points} points over {len(ws.joints)} joints,"
        f" volume ~{ws.volume_m3:.3f} m^3 (voxels {ws.voxel_size_m} m); + = base keypoint"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
