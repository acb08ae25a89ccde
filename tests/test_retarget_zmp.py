"""The ``zmp`` constraint family (``stages/retarget/solver/zmp.py``, ``dynamics: zmp``).

Analytic cases of its point-mass multi-body ZMP, checked against the dynamics stage's exact
ZMP (RNEA, ``stages.robot.dynamics``) too: a static pose has its ZMP at the COM's ground
projection; the rigid rest pose at a known horizontal acceleration a has it at
``-z_com a / g`` from there. And the ``retarget`` stage with ``dynamics: zmp`` on a real
clip: the output's ZMP by the dynamics stage's code stays inside the support polygon.
"""

from __future__ import annotations

import numpy as np
import pytest

from stages.retarget.solver.body import body_model, shrunk_sole_points
from stages.retarget.solver.zmp import frame_variables, point_mass_zmp
from stages.robot import load_robot
from stages.robot.dynamics import GRAVITY_M_S2, inverse_dynamics, sole_points
from stages.validate.placement import standing_trajectory

FPS = 50.0


@pytest.fixture(scope="module", params=["unitree_g1", "qinglong"])
def robot(request):
    return load_robot(request.param)


def test_static_and_accelerating_zmp_are_analytic(robot):
    zm = body_model(robot, FPS, 0.02)
    traj = standing_trajectory(robot, 0.5, fps=FPS)
    dyn = inverse_dynamics(robot, traj.qpos, FPS)
    zmp, acc, _ = point_mass_zmp(zm, *frame_variables(robot, traj.qpos))
    np.testing.assert_allclose(zmp[1:-1], dyn.com_m[1:-1, :2], atol=1e-9)
    np.testing.assert_allclose(acc[1:-1], 0.0, atol=1e-6)
    a = 0.5
    qpos = traj.qpos.copy()
    qpos[:, 0] += 0.5 * a * (np.arange(len(qpos)) / FPS) ** 2
    zmp, acc, _ = point_mass_zmp(zm, *frame_variables(robot, qpos))
    com = inverse_dynamics(robot, qpos, FPS).com_m
    expected = com[1:-1, 0] - com[1:-1, 2] * a / GRAVITY_M_S2
    np.testing.assert_allclose(zmp[1:-1, 0], expected, atol=1e-6)
    np.testing.assert_allclose(acc[1:-1], [[a, 0.0, 0.0]] * (len(qpos) - 2), atol=1e-6)
    # the dynamics stage's exact multi-body ZMP agrees (no rotation: no inertia term)
    exact = inverse_dynamics(
        robot, qpos, FPS, schedule=(np.ones((len(qpos), 2), bool), ("left", "right"))
    ).zmp_m
    np.testing.assert_allclose(zmp[1:-1], exact[1:-1], atol=1e-6)


def test_sole_points_shrink_by_the_margin(robot):
    soles = sole_points(robot)
    shrunk = shrunk_sole_points(robot, 0.02)
    for fi in range(len(soles.foot_names)):
        sel = soles.point_foot == fi
        span = np.ptp(soles.local_m[sel, :2], axis=0)
        np.testing.assert_allclose(np.ptp(shrunk[sel, :2], axis=0), span - 0.04, atol=1e-12)


@pytest.mark.slow
def test_stage_with_zmp_keeps_the_zmp_in_the_support_polygon(tmp_path):
    """``retarget`` with ``dynamics: zmp`` on one second of CMU 01_01 (walking onto a
    box): the dynamics stage's exact ZMP of the output stays in the support polygon."""
    import json
    from pathlib import Path

    from runner.stage import Inputs
    from stages.ingest.stage import IngestStage
    from stages.motion import load_motion, save_motion
    from stages.retarget.stage import RetargetStage

    root = Path(__file__).resolve().parents[1]
    src = tmp_path / "in"
    IngestStage().run(Inputs(item="c", paths={"c": root / "datasets/cmu/bvh/01_01.bvh"}, root=root),
                      IngestStage.Params(drop_tpose=True), src)  # fmt: skip
    m = load_motion(src)
    n = int(m.fps)  # one second
    save_motion(m.replace(root_pos=m.root_pos[:n], rotations=m.rotations[:n]), src)
    out = {}
    for mode in ("none", "zmp"):
        out[mode] = tmp_path / mode
        out[mode].mkdir()
        params = RetargetStage.Params(robot="qinglong", dynamics=mode, allow_unconverged=True,
                                      solver="ipopt" if mode == "zmp" else "banded")  # fmt: skip
        RetargetStage().run(Inputs(item="c", paths={"c": src}, root=root), params, out[mode])
    zmp = json.loads((out["zmp"] / "metrics.json").read_text())
    none = json.loads((out["none"] / "metrics.json").read_text())
    # IPOPT may stop at its iteration limit (window status max_iter) with every family held
    assert zmp["max_violation"]["zmp_m"] <= 1e-3
    assert none["zmp_outside_pct"] > 5.0  # the kinematic retarget leaves the polygon
    assert zmp["zmp_outside_pct"] <= 1.0 and zmp["residual_force_mean_bw"] <= 0.05
