"""The peer benchmark's adapters (benchmarks/holosoma_bench.py), without the peer itself:
our motion in the peer's lafan layout, and the peer's qpos back onto our G1 by joint name."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import holosoma_bench as hb  # noqa: E402


def test_lafan_layout_is_our_roles_after_the_peers_axis_swap() -> None:
    """The peer maps (x, y, z) -> (x, z, y); applied to the layout it gives our world roles."""
    from retarget_bench import load_clip

    from stages.motion.skeleton import RETARGET_ROLES, map_skeleton
    from stages.retarget.mapping import human_points, resample_positions

    motion = load_clip("goose_step", 0.5)
    lafan = hb.lafan_layout(motion)
    assert lafan.shape[1:] == (len(hb.LAFAN_JOINTS), 3) == (22, 3)
    ours = lafan[..., [0, 2, 1]]  # the peer's transform_y_up_to_z_up
    smap = map_skeleton(motion.joint_names, required=RETARGET_ROLES)
    pts = human_points(smap, resample_positions(motion.positions(), motion.fps, 30.0))
    for joint, role in hb.ROLE_OF.items():
        assert np.allclose(ours[:, hb.LAFAN_JOINTS.index(joint)], pts[role]), joint
    spine1 = ours[:, hb.LAFAN_JOINTS.index("Spine1")]
    assert np.allclose(spine1, pts["pelvis"] + 0.4 * (pts["chest"] - pts["pelvis"]))


def test_peer_qpos_maps_by_joint_name() -> None:
    from stages.robot import load_robot

    robot = load_robot("unitree_g1")
    rng = np.random.default_rng(0)
    names = list(robot.joint_names)[::-1]  # the peer's own (here: reversed) joint order
    joints = rng.uniform(-0.5, 0.5, (4, len(names)))
    quat = np.array([[2.0, 0, 0, 0]] * 4)  # not unit: normalised on the way
    qpos = np.hstack([rng.normal(size=(4, 3)), quat, joints])
    peer = {"qpos": qpos, "joint_names": names, "qpos_adr": list(range(7, 7 + len(names)))}
    ours = hb.to_our_qpos(robot, peer)
    assert np.allclose(ours[:, 3:7], [1, 0, 0, 0])
    for i, name in enumerate(robot.joint_names):
        assert np.allclose(ours[:, 7 + i], joints[:, names.index(name)])
