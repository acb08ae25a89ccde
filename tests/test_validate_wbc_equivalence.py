"""The whole-body controller's computational form (how its QP is assembled and solved)
keeps its control law: replayed from the states of stored reference runs
(tests/wbc_reference.py), it makes the same stance decisions and task errors, its QP has
the same optimum, and its torques are as close to that optimum as the reference's were.

The runs are compared open loop, step by step: a closed loop through MuJoCo's contacts
would amplify a rounding difference into a different motion within a second. A deliberate
change of the control law rewrites the references: ``python tests/wbc_reference.py``."""

import numpy as np
import pytest
from wbc_reference import CASES, FIXTURES, LOGGED, controller_for, replay, trajectory_of

from stages.robot import load_robot

# the exact optima agree to round-off amplified by the QP's conditioning (measured: 2e-10
# of the run's largest torque)
LAW_RTOL = 1e-8
# the iterative solver stops within its tolerance of the optimum: the torques' distance to
# it may differ from the reference's by that much (measured: p95 1.4e-5 to 2e-5 N m)
SOLVER_SLACK = 3.0


@pytest.fixture(scope="module", params=sorted(CASES))
def replayed(request):
    with np.load(FIXTURES / f"{request.param}.npz") as z:
        ref = {k: z[k] for k in z.files}
    robot = load_robot(str(ref["robot"]))
    _, _, ctrl = controller_for(robot, trajectory_of(ref))
    tau, tau_exact = replay(ctrl, ref["in_qpos"], ref["in_qvel"], ref["in_touching"])
    return ref, ctrl, tau, tau_exact


def test_stance_decisions_and_task_errors_are_the_reference_ones(replayed):
    ref, ctrl, tau, _ = replayed
    for key in LOGGED:
        got, want = getattr(ctrl.log, key)[: len(tau)], ref[key]
        if want.dtype == bool:
            assert np.array_equal(got, want), key
        else:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, equal_nan=True, err_msg=key)


def test_qp_optimum_is_the_reference_one(replayed):
    ref, _, _, tau_exact = replayed
    scale = np.abs(ref["tau"]).max()
    assert np.isfinite(tau_exact).all() and np.isfinite(ref["tau_exact"]).all()
    err = np.abs(tau_exact - ref["tau_exact"]).max(axis=1)
    worst = int(np.argmax(err))
    assert err[worst] <= LAW_RTOL * scale, (
        f"step {worst}: optimum's torques differ by {err[worst]:.2e} N m"
    )


def test_torques_are_as_close_to_the_optimum_as_the_reference(replayed):
    ref, ctrl, tau, _ = replayed
    solved = ref["qp_ok"] & ctrl.log.qp_ok[: len(tau)]
    assert np.array_equal(solved, ref["qp_ok"])  # no step newly failed
    ours = np.abs(tau - ref["tau_exact"]).max(axis=1)[solved]
    theirs = np.abs(ref["tau"] - ref["tau_exact"]).max(axis=1)[solved]
    for q in (50, 95):
        assert np.percentile(ours, q) <= SOLVER_SLACK * np.percentile(theirs, q) + 1e-12, q
    assert ours.max() <= 1e-4 * np.abs(ref["tau"]).max()
