"""Dynamics in the banded solver: the point-mass body model (``solver/body.py``), the ZMP
family's rows (``solver/zmp_banded.py``) and the dynamics/solver check at load.

Jacobians are checked against central finite differences of the same functions; the
needed wrench against the multi-body ZMP the ``zmp`` family's IPOPT form uses
(``zmp.point_mass_zmp``); the family's rows against the polygon distance they stand for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stages.retarget.solver.body import body_model, needed_wrench
from stages.retarget.solver.families import ABSENT, EQUALITY, INEQUALITY
from stages.retarget.solver.zmp import frame_variables, point_mass_zmp
from stages.retarget.solver.zmp_banded import DynamicsModel, ZmpFamily, hull_edges
from stages.robot import load_robot
from stages.validate.placement import standing_trajectory

FPS = 30.0


@pytest.fixture(scope="module")
def g1():
    return load_robot("unitree_g1")


@pytest.fixture(scope="module")
def window(g1):
    """A perturbed standing pose over 8 frames, its parameters with a pelvis target."""
    traj = standing_trajectory(g1, 8 / FPS, fps=FPS)
    X, P = frame_variables(g1, traj.qpos[:8])
    rng = np.random.default_rng(3)
    X = X + rng.normal(0.0, 0.01, X.shape)
    bm = body_model(g1, FPS, 0.02)
    P[:, bm.pelvis] = X[:, :3] + [0.02, -0.01, 0.0]
    return bm, X, P


def test_needed_wrench_jacobian_and_zmp(window) -> None:
    bm, X, P = window
    wr = needed_wrench(bm, X, P)
    # the ZMP of the needed wrench is the point-mass multi-body ZMP
    f = wr.w[:, :3] * bm.mass * 9.81
    n = wr.w[:, 3:] * bm.mass * 9.81 * bm.lever_m + np.cross(wr.origin, f)  # about (0, 0, 0)
    zmp = np.stack([-n[:, 1] / f[:, 2], n[:, 0] / f[:, 2]], axis=1)
    np.testing.assert_allclose(zmp, point_mass_zmp(bm, X, P)[0][1:-1], atol=1e-9)
    eps = 1e-6
    for t, k in [(2, 0), (3, 2), (4, 5), (3, 12), (5, 20)]:
        Xp, Xm = X.copy(), X.copy()
        Xp[t, k] += eps
        Xm[t, k] -= eps
        fd = (needed_wrench(bm, Xp, P).w - needed_wrench(bm, Xm, P).w) / (2 * eps)
        for a in range(3):  # group t - 1 - a + 1 has frame t at offset a
            g = t - a
            if 0 <= g < len(wr.w):
                np.testing.assert_allclose(wr.J[g, :, a, k], fd[g], rtol=1e-5, atol=1e-5)


def test_zmp_rows_jacobian_and_meaning(window) -> None:
    bm, X, P = window
    w = len(X)
    support = np.ones((w, len(bm.point_foot)), bool)
    support[2] = False
    support[2, 2:4] = True  # the left heel edge alone: a segment
    support[3] = False
    support[3, 0] = True  # one toe point
    support[4] = bm.point_foot == 0  # left foot only
    support[5] = False  # flight
    win = type("Win", (), {"P": P, "support": support})()
    fam = ZmpFamily(DynamicsModel("zmp", bm))
    rows = fam.rows(X, win)
    Pn = len(bm.point_foot)
    assert (rows.kind[4, Pn + 3 :] == EQUALITY).all()  # frame 5 in flight: f = 0
    assert (rows.kind[0, Pn + 3 :] == ABSENT).all() and rows.kind[0, Pn + 2] == INEQUALITY
    assert (rows.kind[1, Pn : Pn + 2] == INEQUALITY).all()  # the segment's two ends
    assert (rows.kind[2, Pn : Pn + 2] == EQUALITY).all()  # the ZMP on the point
    # an edge row is the ZMP's distance inside that edge times the vertical force
    zmp = point_mass_zmp(bm, X, P)[0]
    wr = needed_wrench(bm, X, P)
    S = wr.kin.soles[:, :, :2]
    nxt, has = hull_edges(S[1:-1], support[1:-1])
    for r in (0, 3):
        for j in np.flatnonzero(has[r]):
            a, b = S[r + 1, j], S[r + 1, nxt[r, j]]
            e = (b - a) / np.linalg.norm(b - a)
            d = e[0] * (zmp[r + 1, 1] - a[1]) - e[1] * (zmp[r + 1, 0] - a[0])
            assert rows.c[r, j] == pytest.approx(d * wr.w[r, 2], abs=1e-9)
    eps = 1e-6
    for t, k in [(2, 0), (3, 1), (3, 9), (4, 16), (5, 2), (6, 22)]:
        Xp, Xm = X.copy(), X.copy()
        Xp[t, k] += eps
        Xm[t, k] -= eps
        rp, rm = fam.rows(Xp, win), fam.rows(Xm, win)
        for a in range(3):
            g = t - a
            if 0 <= g < len(rows.c):
                same = (rp.kind[g] == rows.kind[g]) & (rm.kind[g] == rows.kind[g])
                fd = (rp.c[g] - rm.c[g]) / (2 * eps)
                np.testing.assert_allclose(rows.J[g, same, a, k], fd[same], rtol=1e-4, atol=1e-5)


def test_dynamics_solver_combinations_checked_at_load() -> None:
    from stages.retarget.stage import RetargetStage

    root = Path(__file__).resolve().parents[1]
    P = RetargetStage.Params
    assert RetargetStage.check(P(dynamics="zmp"), root) == []
    assert RetargetStage.check(P(dynamics="zmp", solver="ipopt"), root) == []
    bad = RetargetStage.check(P(dynamics="zmp", solver="fatrop"), root)
    assert [p.param for p in bad] == ["dynamics"] and "banded or ipopt" in bad[0].message
    bad = RetargetStage.check(P(dynamics="centroidal"), root)
    assert [p.param for p in bad] == ["dynamics"] and "not implemented" in bad[0].message


def test_runner_clean_keeps_the_body_model_library_a_zmp_retarget_uses(window) -> None:
    """``own_cache_files`` names the compiled body model (written when ``window`` built it)
    only when the NLP has dynamics."""
    from stages.retarget.compiled import cache_dir
    from stages.retarget.stage import RetargetStage

    root = Path(__file__).resolve().parents[1]
    P = RetargetStage.Params
    kinematic = RetargetStage.own_cache_files(P(robot="unitree_g1"), root)
    zmp = RetargetStage.own_cache_files(P(robot="unitree_g1", dynamics="zmp"), root)
    body = zmp - kinematic
    assert len(body) == 4 and all(name.startswith("body_") for name in body)
    assert {name.split("-")[1] for name in body} == {"unitree_g1"}
    assert all((cache_dir() / name).exists() for name in body)


def test_banded_merit_gradient_with_the_zmp_family(g1, window) -> None:
    """The banded solver's assembled gradient with the ZMP family (inequalities active and
    not, flight equalities, two held frames) vs central differences of its merit; the band
    of half-width 3 nx - 1 is symmetric positive definite."""
    import stages.retarget.solver.banded as B
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.solver.problem import Window

    bm, X, P0 = window
    fm = compiled_frame_model(g1)
    w, nx = X.shape
    P = np.zeros((w, fm.n_param))
    P[:, 0] = 1.0
    P[:, bm.pelvis] = P0[:, bm.pelvis]
    support = np.ones((w, len(bm.point_foot)), bool)
    support[4:6] = False  # flight
    lim = g1.limits
    lower = np.concatenate([np.full(6, -np.inf), lim.lower_rad])
    upper = np.concatenate([np.full(6, np.inf), lim.upper_rad])
    pr = Window(P, np.full(nx, 3.0), lower, upper, np.full(nx - 6, 0.5), fm.ground_lower_m - 1.0,
                np.zeros((w - 1, 2), bool), 2, 0, support, DynamicsModel("zmp", bm))  # fmt: skip
    fam = (ZmpFamily(pr.dynamics, rho=10.0),)
    rng = np.random.default_rng(5)
    mu = B.Multipliers.zeros(w, nx, fm.n_ground, 0, fam)
    mu = mu._replace(family=(np.abs(rng.normal(size=mu.family[0].shape)) * 0.1,))
    o = B.Options(rho_family=1.0)
    ev = B._evaluate(fm, X, pr, fam)
    tm = B._terms(X, ev, pr, mu, o, None, fam)
    act = tuple(p > 0 for p in tm.pi) + ((ev.fam[0].kind == INEQUALITY) & (tm.fmu[0] > 0),)
    assert act[-1].any() and (~act[-1] & (ev.fam[0].kind == INEQUALITY)).any()
    band = B._Band(w, nx, B._half_width(nx, fam))
    G0, _ = B._base_system(ev, tm, pr, o, band)
    G = B._with_inequalities(G0, band, act, tm, ev, mu, pr, o, None, fam)
    d = rng.normal(size=(w, nx))
    d[:2] = 0.0
    eps = 1e-6
    phi = [B._terms(Y, B._evaluate(fm, Y, pr, fam), pr, mu, o, None, fam).phi
           for Y in (X + eps * d, X - eps * d)]  # fmt: skip
    assert (phi[0] - phi[1]) / (2 * eps) == pytest.approx(float(np.sum(G * d)), rel=1e-5)
    M = band.dense()
    np.testing.assert_allclose(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0


def test_flight_rows_vanish_on_a_ballistic_arc(g1) -> None:
    """The rigid standing pose thrown along a parabola (a = (0, 0, -g)): the flight rows
    are zero; carried at constant height instead, the vertical row is the whole weight
    (one body weight times the lever)."""
    bm = body_model(g1, FPS, 0.02)
    traj = standing_trajectory(g1, 10 / FPS, fps=FPS)
    t = np.arange(10) / FPS
    qpos = traj.qpos[:10].copy()
    qpos[:, 0] += 0.8 * t
    qpos[:, 2] += 2.0 * t - 0.5 * 9.81 * t**2
    X, P = frame_variables(g1, qpos)
    P[:, bm.pelvis] = X[:, :3]
    win = type("Win", (), {"P": P, "support": np.zeros((10, len(bm.point_foot)), bool)})()
    fam = ZmpFamily(DynamicsModel("zmp", bm))
    Pn = len(bm.point_foot)
    rows = fam.rows(X, win)
    assert (rows.kind[:, Pn + 3 :] == EQUALITY).all() and (rows.kind[:, : Pn + 3] == ABSENT).all()
    np.testing.assert_allclose(rows.c[:, Pn + 3 :], 0.0, atol=1e-9)
    X2, _ = frame_variables(g1, traj.qpos[:10])
    rows = fam.rows(X2, win)
    np.testing.assert_allclose(rows.c[:, Pn + 3 : Pn + 5], 0.0, atol=1e-9)
    np.testing.assert_allclose(rows.c[:, Pn + 5], bm.lever_m, rtol=1e-9)


def test_static_stance_rows_hold_and_the_residual_is_zero(g1) -> None:
    """Standing still on both feet: the needed force is one body weight straight up, the
    ZMP (at the COM's ground projection) is inside every hull edge, and the dynamics
    stage's contact forces supply the needed wrench exactly (zero residual)."""
    from stages.robot.dynamics import inverse_dynamics

    bm = body_model(g1, FPS, 0.02)
    traj = standing_trajectory(g1, 10 / FPS, fps=FPS)
    X, P = frame_variables(g1, traj.qpos[:10])
    P[:, bm.pelvis] = X[:, :3]
    win = type("Win", (), {"P": P, "support": np.ones((10, len(bm.point_foot)), bool)})()
    rows = ZmpFamily(DynamicsModel("zmp", bm)).rows(X, win)
    wr = needed_wrench(bm, X, P)
    np.testing.assert_allclose(wr.w[:, :3], [[0.0, 0.0, 1.0]] * 8, atol=1e-9)
    edges = rows.kind[:, : len(bm.point_foot)] == INEQUALITY
    assert edges.sum(axis=1).min() >= 3 and (rows.c[:, : len(bm.point_foot)][edges] > 0).all()
    dyn = inverse_dynamics(g1, traj.qpos, FPS, schedule=(np.ones((len(traj.qpos), 2), bool),
                                                          ("left", "right")))  # fmt: skip
    assert np.abs(dyn.residual_wrench[1:-1]).max() < 1e-6 * dyn.weight_n


@pytest.mark.slow
def test_zmp_retarget_of_a_jump_converges(g1) -> None:
    """``dynamics: zmp`` on the banded solver, CMU 01_01's first 2.5 s (a 0.5-s jump):
    every window converges, the family holds by its own measure, the COM follows the
    ballistic arc in flight and the dynamics stage's residual force is small."""
    import sys
    import tempfile

    from stages.retarget.contacts import stance_schedule
    from stages.retarget.solve import retarget_nlp
    from stages.retarget.solver.zmp import support_schedule
    from stages.robot.dynamics import dynamics_metrics, inverse_dynamics

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from shipped_clips import ingest

    with tempfile.TemporaryDirectory() as td:
        m = ingest("01_01", Path(td))
    n = int(2.5 * m.fps)
    m = m.replace(root_pos=m.root_pos[:n], rotations=m.rotations[:n])
    res = retarget_nlp(m, g1, FPS, dynamics="zmp")
    assert res.converged and res.max_violation["zmp_m"] <= 1e-3
    schedule = stance_schedule(g1, res.targets.human_feet_m, FPS)
    support = support_schedule(g1, *schedule)
    flight = ~support.any(axis=1)
    assert flight.sum() >= 10
    acc = point_mass_zmp(body_model(g1, FPS, 0.02), *frame_variables(g1, res.qpos))[1]
    inner = flight.copy()
    inner[[0, -1]] = False
    np.testing.assert_allclose(acc[inner], [[0.0, 0.0, -9.81]] * inner.sum(), atol=1.0)
    dm = dynamics_metrics(inverse_dynamics(g1, res.qpos, FPS, 0.8, schedule), g1.joint_names)
    assert dm["residual_force_mean_bw"] <= 0.05


def test_body_model_zmp_is_the_exact_multi_body_zmp_on_a_real_trajectory() -> None:
    """On the official Qinglong goose-step retarget (loong_retarget CSV, 120 -> 30 fps, 4 s)
    the body model's ZMP with the links' rotational inertia is the ``dynamics`` stage's
    exact (RNEA) ZMP up to the finite differences' error; point masses alone are not."""
    from stages.retarget.csv_layouts import read_openloong_csv
    from stages.robot.dynamics import inverse_dynamics

    robot = load_robot("qinglong")
    root = Path(__file__).resolve().parents[1]
    csv = root / "datasets/loong_retarget/goose-step/goose-step184_Skeleton0.csv"
    qpos = read_openloong_csv(csv, robot).qpos[1::4][:120]  # row 0 is the home keyframe
    exact = inverse_dynamics(robot, qpos, FPS).zmp_m
    X, P = frame_variables(robot, qpos)
    err = {}
    for rotational in (True, False):
        zmp = point_mass_zmp(body_model(robot, FPS, 0.02, rotational), X, P)[0]
        d = np.linalg.norm(zmp - exact, axis=1)
        err[rotational] = d[np.isfinite(d)]
    assert len(err[True]) > 100  # frames with contact and a defined ZMP
    # measured: 0.2 mm median, 0.9 mm mean (12 mm at worst: the two finite-difference
    # schemes, link positions here, joint velocities in the RNEA); point masses 1.1 / 1.7 mm
    assert np.median(err[True]) < 0.5e-3 and err[True].mean() < 1.5e-3
    assert np.median(err[False]) > 2 * np.median(err[True])
    assert err[False].mean() > 1.5 * err[True].mean()
