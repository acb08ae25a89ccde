"""The whole-body controller's balance pieces (stages/validate/balance.py) on analytic
cases: the DCM plan of a linear-inverted-pendulum reference, the clamp of an infeasible
one, the DCM tracking law, and the centre-of-pressure region the ankle torques allow."""

import numpy as np
import pytest

from stages.robot.dynamics import GRAVITY_M_S2
from stages.validate.balance import (
    PLAN_MARGIN_FRACTION,
    ankle_cop_limits,
    dcm_plan,
    dcm_zmp_command,
)

DT = 0.002
Z0 = 0.8  # COM height above the soles
HALF = np.array([[0.1, 0.1, 0.05, 0.05], [0.1, 0.1, 0.05, 0.05]])  # front back left right


def _reference(amplitude_m: float, seconds: float = 4.0, freq_hz: float = 0.5):
    """Both feet planted (y = +-0.1, axes aligned), the COM swaying sideways by a sine at
    constant height: ZMP = c - c'' / w^2 = c (1 + (2 pi f)^2 / w^2)."""
    t = np.arange(int(round(seconds / DT))) * DT
    N = len(t)
    w = 2 * np.pi * freq_hz
    com = np.zeros((N, 3))
    com[:, 1] = amplitude_m * np.sin(w * t)
    com[:, 2] = Z0
    com_acc = np.zeros((N, 3))
    com_acc[:, 1] = -(w**2) * com[:, 1]
    feet = np.zeros((N, 2, 3))
    feet[:, 0, 1], feet[:, 1, 1] = 0.1, -0.1
    rot = np.tile(np.eye(3), (N, 2, 1, 1))
    stance = np.ones((N, 2), dtype=bool)
    return t, com, com_acc, feet, rot, stance, w


def test_a_feasible_pendulum_reference_is_its_own_plan():
    t, com, acc, feet, rot, stance, w = _reference(0.02)  # ZMP within 2.5 cm: inside
    plan = dcm_plan(com, acc, feet, rot, stance, HALF, DT)
    omega = np.sqrt(GRAVITY_M_S2 / Z0)
    assert plan.omega == pytest.approx(omega)
    np.testing.assert_allclose(plan.zmp, com[:, :2] - acc[:, :2] / omega**2, atol=1e-12)
    # the bounded DCM of that ZMP is the reference's own c + c'/w (away from the last
    # instant, where the plan is brought to rest: its effect decays as exp(-w (T - t)))
    dcm_ref = com[:, 1] + 0.02 * w * np.cos(w * t) / omega
    first_half = t < t[-1] / 2
    err = np.abs(plan.dcm[first_half, 1] - dcm_ref[first_half]).max()
    assert err < 1e-4  # measured 2e-5 m: the step's discretisation
    np.testing.assert_allclose(plan.dcm_rate, omega * (plan.dcm - plan.zmp))


def test_an_infeasible_reference_gets_its_zmp_clamped_into_the_shrunk_soles():
    t, com, acc, feet, rot, stance, w = _reference(0.12)  # ZMP swings to 15 cm: outside
    stance[len(t) // 2 :, 0] = False  # the second half on the right foot alone
    plan = dcm_plan(com, acc, feet, rot, stance, HALF, DT)
    y_max_both = 0.1 + (1 - PLAN_MARGIN_FRACTION) * 0.05
    right = (-0.1 - (1 - PLAN_MARGIN_FRACTION) * 0.05, -0.1 + (1 - PLAN_MARGIN_FRACTION) * 0.05)
    both = stance[:, 0]
    assert np.all(np.abs(plan.zmp[both, 1]) <= y_max_both + 1e-12)
    one = ~both
    assert np.all((plan.zmp[one, 1] >= right[0] - 1e-12) & (plan.zmp[one, 1] <= right[1] + 1e-12))
    # where the reference's own ZMP is inside, it is kept
    ref_zmp = com[:, 1] - acc[:, 1] / plan.omega**2
    inside = both & (np.abs(ref_zmp) < y_max_both - 1e-9)
    np.testing.assert_allclose(plan.zmp[inside, 1], ref_zmp[inside], atol=1e-12)
    # and the DCM stays bounded: within the span of the planned ZMP
    assert np.abs(plan.dcm[:, 1]).max() <= np.abs(plan.zmp[:, 1]).max() + 1e-9


def test_the_tracking_law_makes_the_dcm_error_decay_at_its_gain():
    """xi' = w (xi - p): with p = p_d + (1 + k / w)(xi - xi_d), the error e = xi - xi_d
    obeys e' = -k e."""
    t, com, acc, feet, rot, stance, w = _reference(0.02)
    plan = dcm_plan(com, acc, feet, rot, stance, HALF, DT)
    k = 2 * np.pi
    xi = plan.dcm[0] + np.array([0.0, 0.01])
    grow = np.exp(plan.omega * DT)
    for i in range(500):  # 1 s, the pendulum integrated exactly over each step (p held)
        p = dcm_zmp_command(xi, plan, i, k, np.zeros(2))
        xi = p + (xi - p) * grow
    err = np.linalg.norm(xi - plan.dcm[500])
    # per step e <- e (1 + (k / w)(1 - exp(w dt))) = e (1 - k dt + O(dt^2)): exp(-k) over 1 s
    assert err == pytest.approx(0.01 * (1 + k / plan.omega * (1 - grow)) ** 500, rel=1e-6)
    assert err == pytest.approx(0.01 * np.exp(-k * 1.0), rel=0.1)  # 6 % at this step


def test_ankle_torque_limits_cut_the_sole_where_they_cannot_hold_the_weight():
    half = np.array([0.12, 0.12, 0.04, 0.04])
    weight = 800.0
    axes = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # pitch, roll, yaw
    origins = np.array([[-0.05, 0.0, 0.07], [-0.05, 0.01, 0.07], [0.0, 0.0, 0.3]])
    limits = np.array([60.0, 60.0, 10.0])
    front, back, left, right = ankle_cop_limits(half, axes, origins, limits, weight)
    reach = 60.0 / weight  # 7.5 cm either side of each axis
    assert front == pytest.approx(-0.05 + reach)  # 2.5 cm: the pitch limit binds
    assert back == pytest.approx(0.12)  # 12.5 cm allowed, the sole ends first
    assert left == pytest.approx(0.04) and right == pytest.approx(0.04)  # roll: 7.5 cm
    # a weak roll joint cuts the width too; a joint along the sole normal never does
    _, _, left, right = ankle_cop_limits(half, axes, origins, np.array([60.0, 16.0, 0.1]), weight)
    assert left == pytest.approx(0.01 + 0.02) and right == pytest.approx(0.02 - 0.01)


@pytest.mark.parametrize("name", ["qinglong", "unitree_g1"])
def test_the_controller_model_cuts_each_sole_at_its_ankle_limits(name):
    """Qinglong's 58.5 N m ankle pitch holds its 759 N weight 7.7 cm from the axis, which
    sits 4.8 cm behind its sole centre: 2.9 cm of sole in front of the centre (of 12.3)."""
    import pinocchio as pin

    from stages.robot import load_robot
    from stages.validate.sim import build_model
    from stages.validate.wbc import controller_model

    robot = load_robot(name)
    zeros = np.zeros(robot.n_joints)
    sm = build_model(robot, "free", zeros, zeros, np.zeros(3), np.array([1.0, 0, 0, 0]))
    frames = controller_model(robot, sm.model, sm.torque_limit_nm)
    model, data = frames.model, frames.model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    weight = sum(i.mass for i in model.inertias) * GRAVITY_M_S2
    for f, fid in enumerate(frames.sole):
        pitch = model.frames[fid].parentJoint  # the foot's joint is the roll, its parent the pitch
        pitch = model.parents[pitch]
        o = data.oMf[fid].actInv(data.oMi[pitch].translation)
        name_j = model.names[pitch]
        limit = sm.torque_limit_nm[robot.joint_names.index(name_j)]
        expected = min(frames.sole_half_m[f, 0], o[0] + limit / weight)
        assert frames.cop_half_m[f, 0] == pytest.approx(expected, abs=1e-9)
    if name == "qinglong":
        assert frames.cop_half_m[0, 0] == pytest.approx(0.029, abs=0.002)
