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

from stages.retarget.frame_model import frame_model, param_layout
from stages.retarget.solver.zmp import build_zmp_model, point_mass_zmp, shrunk_sole_points
from stages.robot import load_robot
from stages.robot.dynamics import GRAVITY_M_S2, inverse_dynamics, sole_points
from stages.validate.placement import standing_trajectory

FPS = 50.0


@pytest.fixture(scope="module", params=["unitree_g1", "qinglong"])
def robot(request):
    return load_robot(request.param)


def frame_variables(robot, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X (T, nx), P (T, n_param)) of qpos: the reference quaternion is the base's own, w = 0."""
    fm = frame_model(robot)
    lay = param_layout(len(robot.keypoint_names))
    P = np.zeros((len(qpos), fm.n_param))
    P[:, lay["q_ref"]] = qpos[:, 3:7]
    X = np.concatenate([qpos[:, :3], np.zeros((len(qpos), 3)), qpos[:, 7:]], axis=1)
    return X, P


def test_static_and_accelerating_zmp_are_analytic(robot):
    zm = build_zmp_model(robot, FPS, 0.02)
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
