"""The self-collision constraint family (stages/retarget/solver/selfcollision.py): distances
and Jacobians against analytic values and finite differences, the clearance rule, and a
retarget of a real clip that self-collides without the family and not with it."""

from __future__ import annotations

import tempfile
from pathlib import Path

import mujoco
import numpy as np
import pytest

from runner.stage import Inputs
from stages.ingest.stage import IngestStage
from stages.motion import Motion, load_motion, quat
from stages.retarget.solver.selfcollision import (
    DETECT_BUFFER_M,
    NEAR_CHAIN_CLEARANCE_M,
    NEAR_CHAIN_JOINTS,
    base_quaternion,
    self_collision_model,
)
from stages.robot import load_robot
from stages.robot.collision import scan_contacts

ROOT = Path(__file__).resolve().parents[1]


def _frame(robot, rng: np.random.Generator, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """Frame variables x (base xyz, w, joints) and a reference quaternion, base turned."""
    w = rng.normal(0.0, 0.2, 3)
    q_ref = quat.normalize(rng.normal(size=4))
    x = np.concatenate([rng.normal(0.0, 0.3, 3) + [0, 0, 1.0], w, joints])
    return x, q_ref


def _distance(sc, x: np.ndarray, q_ref: np.ndarray, k: int) -> float:  # noqa: ANN001
    """MuJoCo's distance of candidate pair k at frame variables x."""
    d = sc.data
    d.qpos[:] = sc.robot.qpos_mj(x[:3], base_quaternion(q_ref, x[3:6]), x[6:])
    mujoco.mj_kinematics(sc.model, d)
    return mujoco.mj_geomDistance(sc.model, d, *sc.pairs[k], 1.0, np.zeros(6))


def test_two_spheres_distance_and_jacobian() -> None:
    """G1's feet carry collision spheres: two spheres on the two feet, brought within
    a few cm, have the analytic distance |c_a - c_b| - r_a - r_b (clearance subtracted),
    and the row's Jacobian equals central differences of MuJoCo's distance."""
    robot = load_robot("unitree_g1")
    sc = self_collision_model(robot, 0.01)
    m = sc.model
    sphere = m.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE
    names = [m.body(b).name for b in range(m.nbody)]
    k = next(i for i, (a, b) in enumerate(sc.pairs) if sphere[a] and sphere[b]
             and {names[m.geom_bodyid[a]], names[m.geom_bodyid[b]]}
             == {"left_ankle_roll_link", "right_ankle_roll_link"})  # fmt: skip
    q = robot.rest_pose.copy()
    q[robot.joint_index("left_hip_roll_joint")] = -0.25  # legs crossed: feet together
    q[robot.joint_index("right_hip_roll_joint")] = 0.25
    rng = np.random.default_rng(1)
    x, q_ref = _frame(robot, rng, q)
    X, P = x[None], q_ref[None]
    lin = sc.linearise(X, P, np.zeros((1, sc.n_pairs)) + np.eye(sc.n_pairs)[k][None])
    row = int(np.flatnonzero(lin.pair == k)[0])
    d = sc.data
    ga, gb = sc.pairs[k]
    analytic = (
        np.linalg.norm(d.geom_xpos[ga] - d.geom_xpos[gb]) - m.geom_size[ga, 0] - m.geom_size[gb, 0]
    )
    assert 0.0 < analytic < 0.2  # near, not touching
    assert lin.c0[row] == pytest.approx(analytic - sc.clearance[k], abs=1e-9)
    h = 1e-6
    for _ in range(5):
        v = rng.normal(size=x.shape)
        fd = (_distance(sc, x + h * v, q_ref, k) - _distance(sc, x - h * v, q_ref, k)) / (2 * h)
        assert lin.J[row] @ v == pytest.approx(fd, rel=1e-5, abs=1e-8)


@pytest.mark.parametrize("robot_name", ["qinglong", "unitree_g1"])
def test_mesh_pairs_jacobian_and_tracking(robot_name: str) -> None:
    """Every near pair of a pose with the arms hanging into the body: Jacobian rows
    against central differences (base turned, all joints), and ``track`` (witness points
    carried by the bodies) equals the exact distance to first order."""
    robot = load_robot(robot_name)
    sc = self_collision_model(robot, 0.01)
    rng = np.random.default_rng(0)
    lo, hi = robot.limits.lower_rad, robot.limits.upper_rad
    q = np.clip(robot.rest_pose + rng.normal(0.0, 0.15, robot.n_joints), lo, hi)
    x, q_ref = _frame(robot, rng, q)
    lin = sc.linearise(x[None], q_ref[None])
    assert len(lin.c0) >= 3
    h = 1e-6
    v = rng.normal(size=x.shape)
    fd = np.array([(_distance(sc, x + h * v, q_ref, k) - _distance(sc, x - h * v, q_ref, k))
                   / (2 * h) for k in lin.pair])  # fmt: skip
    smooth = np.abs(fd) < 10.0  # a witness feature switch makes a kink: none expected here
    np.testing.assert_allclose((lin.J @ v)[smooth], fd[smooth], rtol=1e-3, atol=1e-5)
    step = 1e-3 * v / np.abs(v).max()
    moved = sc.track(lin, (x + step)[None], q_ref[None])
    exact = np.array([_distance(sc, x + step, q_ref, k) for k in lin.pair]) - sc.clearance[lin.pair]
    linear = lin.c0 + lin.J @ step
    assert np.abs(moved.c0 - exact).max() < 2e-4  # mm steps: tracking within 0.2 mm
    assert np.median(np.abs(moved.c0 - exact)) <= np.median(np.abs(linear - exact)) + 1e-9


def _joints_between(m, a: int, b: int) -> int:  # noqa: ANN001
    """Hinge joints on the tree path between bodies a and b (walked up to their common
    ancestor): what moves one of them and not the other."""
    up = lambda x: [x] + (up(int(m.body_parentid[x])) if x else [])  # noqa: E731
    pa, pb = up(a), up(b)
    common = next(x for x in pa if x in pb)
    path = pa[: pa.index(common)] + pb[: pb.index(common)]
    return sum(int(m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE)
               for x in path for j in range(m.body_jntadr[x], m.body_jntadr[x] + m.body_jntnum[x]))  # fmt: skip


def test_clearance_is_half_the_rest_distance_for_pairs_near_at_rest() -> None:
    """Pairs nearer than twice the margin at rest are held to half their rest distance
    (never pushed apart from the rest pose), pairs at most two joints apart (G1's pelvis
    and hip-roll links) to 5 mm at most; the detection range adds the buffer."""
    robot = load_robot("unitree_g1")
    sc = self_collision_model(robot, 0.01)
    m = sc.model
    near = np.array(
        [_joints_between(m, *sc.body[k]) <= NEAR_CHAIN_JOINTS for k in range(sc.n_pairs)]
    )
    names = sc.pair_names()
    assert near[names.index("pelvis|right_hip_roll_link")]
    assert not near[names.index("left_shoulder_yaw_link|torso_link")]  # three joints apart
    cap = np.where(near, NEAR_CHAIN_CLEARANCE_M, np.inf)
    np.testing.assert_allclose(
        sc.clearance, np.minimum(np.minimum(0.01, sc.rest_distance / 2), cap)
    )
    assert (sc.rest_distance > 0).all()  # the rest pose is free of self-contact
    assert (sc.clearance < 0.01).any()  # G1's wrist links are 9.5 mm apart at rest
    np.testing.assert_allclose(sc.detect, sc.clearance + DETECT_BUFFER_M)


@pytest.mark.parametrize("robot_name", ["qinglong", "unitree_g1"])
def test_relative_motion_bounds_the_change_of_distance(robot_name: str) -> None:
    """``_moved_by`` (how far a pair's geoms moved relative to each other, from the two
    bodies' relative poses) bounds the change of MuJoCo's distance of every candidate pair
    under random joint changes of up to 0.3 rad, and is not loose by orders of magnitude."""
    robot = load_robot(robot_name)
    sc = self_collision_model(robot, 0.01)
    rng = np.random.default_rng(2)
    lo, hi = robot.limits.lower_rad, robot.limits.upper_rad
    every = np.arange(sc.n_pairs)
    ratios = []
    for _ in range(4):
        q0 = np.clip(robot.rest_pose + rng.normal(0.0, 0.3, robot.n_joints), lo, hi)
        q1 = np.clip(q0 + rng.uniform(-0.3, 0.3, robot.n_joints), lo, hi)
        x0, q_ref = _frame(robot, rng, q0)
        x1 = np.concatenate([x0[:6] + rng.normal(0.0, 0.1, 6), q1])  # the base moves too
        k0 = sc._kinematics(x0[None], q_ref[None])
        k1 = sc._kinematics(x1[None], q_ref[None])
        zero = np.zeros(sc.n_pairs, int)
        bound = sc._moved_by(every, *sc._relative(k0, zero, every), *sc._relative(k1, zero, every))
        d0 = np.array([_distance(sc, x0, q_ref, k) for k in every])
        d1 = np.array([_distance(sc, x1, q_ref, k) for k in every])
        near = np.minimum(d0, d1) < 0.5  # mj_geomDistance stops at 1 m
        assert (np.abs(d1 - d0)[near] <= bound[near] + 1e-9).all()
        moving = near & (bound > 1e-3)
        ratios += list(np.abs(d1 - d0)[moving] / bound[moving])
    assert np.median(ratios) > 0.05


def test_verified_rows_give_the_exact_violation() -> None:
    """After rows are moved to a perturbed pose (``update``: some carried, some re-run),
    ``verify`` leaves every pair within its clearance as an exact row: the per-frame
    violation the rows show is MuJoCo's own (``violation``: a fresh narrow phase)."""
    robot = load_robot("unitree_g1")
    sc = self_collision_model(robot, 0.01)
    rng = np.random.default_rng(3)
    lo, hi = robot.limits.lower_rad, robot.limits.upper_rad
    Q = np.clip(robot.rest_pose + rng.normal(0.0, 0.25, (6, robot.n_joints)), lo, hi)
    frames = [_frame(robot, rng, q) for q in Q]
    X = np.stack([f[0] for f in frames])
    P = np.stack([f[1] for f in frames])
    mu = np.zeros((len(X), sc.n_pairs))
    lin = sc.linearise(X, P, mu)
    X1 = X.copy()
    X1[:, 6:] = np.clip(X[:, 6:] + rng.uniform(-0.02, 0.02, Q.shape), lo, hi)
    lin = sc.update(lin, X1, P, mu)
    X2 = X1.copy()
    X2[:, 6:] = np.clip(X1[:, 6:] + rng.uniform(-0.02, 0.02, Q.shape), lo, hi)
    ver = sc.verify(sc.update(lin, X2, P, mu), X2, P, mu)
    shown = np.zeros(len(X))
    np.maximum.at(shown, ver.frame, np.maximum(-ver.c0, 0.0))
    exact = sc.violation(X2, P)
    assert exact.max() > 0.005  # the arms hang into the body here
    np.testing.assert_allclose(shown, exact, atol=1e-9)


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Motion:
    d = tmp_path_factory.mktemp("131_03")
    IngestStage().run(Inputs(item="c", paths={"c": ROOT / "datasets/cmu/bvh/131_03.bvh"},
                             root=ROOT), IngestStage.Params(drop_tpose=True), d)  # fmt: skip
    m = load_motion(d)
    n = int(1.5 * m.fps)
    return m.replace(root_pos=m.root_pos[:n], rotations=m.rotations[:n])


def test_retarget_clears_a_clip_that_self_collides(clip: Motion) -> None:
    """131_03's first 1.5 s onto G1: the arms hang into the torso and hips without the
    family; with it MuJoCo finds no self-contact in any frame, every window converges and
    the other hard constraints still hold."""
    from stages.retarget.solve import retarget_nlp

    robot = load_robot("unitree_g1")
    off = retarget_nlp(clip, robot, 30.0)
    on = retarget_nlp(clip, robot, 30.0, self_collision=True)
    touching = lambda r: sum(bool(f) for f in scan_contacts(robot, r.qpos).self_pairs)  # noqa: E731
    assert touching(off) > 0.5 * len(off.qpos)
    assert touching(on) == 0
    assert on.converged
    assert on.max_violation["self_collision_m"] <= 1e-3
    assert on.max_violation["ground_m"] <= 1e-3 and on.max_violation["velocity_ratio"] <= 3e-3


def test_other_backends_refuse_the_family(clip: Motion) -> None:
    from stages.retarget.solve import retarget_nlp

    with pytest.raises(ValueError, match="no self_collision family"):
        retarget_nlp(clip, load_robot("unitree_g1"), 30.0, solver="ipopt", self_collision=True)


def test_stage_refuses_the_family_on_other_solvers(clip: Motion, tmp_path: Path) -> None:
    """The stage says which solver has the family, before any solving, and writes nothing."""
    from runner.errors import StageError
    from stages.motion import save_motion
    from stages.retarget.stage import RetargetStage

    save_motion(clip, tmp_path / "in")
    (tmp_path / "out").mkdir()
    params = RetargetStage.Params(robot="unitree_g1", solver="ipopt", self_collision=True)
    with pytest.raises(StageError, match="self_collision: true needs solver: banded"):
        RetargetStage().run(Inputs(item="c", paths={"c": tmp_path / "in"}, root=ROOT), params,
                            tmp_path / "out")  # fmt: skip
    assert not any((tmp_path / "out").iterdir())


def test_the_family_on_other_solvers_is_refused_at_load() -> None:
    """The pipeline's load check names the param before any task runs."""
    from stages.retarget.stage import RetargetStage

    P = RetargetStage.Params
    assert RetargetStage.check(P(robot="unitree_g1", self_collision=True), ROOT) == []
    bad = RetargetStage.check(P(robot="unitree_g1", solver="fatrop", self_collision=True), ROOT)
    assert [p.param for p in bad] == ["self_collision"]
    assert "needs solver: banded" in bad[0].message and "fatrop" in bad[0].message


@pytest.mark.slow
def test_two_workers_match_one_process_with_the_family() -> None:
    """``workers: 2`` with the family on (two segments and a seam window) stays within a
    mean 0.02 rad of the one-process solve, as without the family; before pairs two joints
    apart were capped (G1's pelvis / hip-roll link crawling at a vanishing gradient) the two
    ended in different local optima: 0.027 rad mean, 2.3 rad at most."""
    from stages.retarget.solve import retarget_nlp

    robot = load_robot("unitree_g1")
    with tempfile.TemporaryDirectory() as tmp:
        IngestStage().run(Inputs(item="c", paths={"c": ROOT / "datasets/cmu/bvh/131_01.bvh"},
                                 root=ROOT), IngestStage.Params(drop_tpose=True), Path(tmp))  # fmt: skip
        m = load_motion(tmp)
    m = m.replace(root_pos=m.root_pos[100:900], rotations=m.rotations[100:900])  # 200 frames
    one = retarget_nlp(m, robot, 30.0, self_collision=True)
    two = retarget_nlp(m, robot, 30.0, workers=2, self_collision=True)
    assert len(two.windows) == 3  # two segments and the seam
    assert one.converged and two.converged
    assert np.abs(two.qpos[:, 7:] - one.qpos[:, 7:]).mean() < 0.02
