"""Retargeting: profiles, mapping, contacts, per-frame model, NLP constraints, stage outputs.

Real data: the shipped CMU BVH/AMC, Bandai and OpenLoong clips (short slices), both robots.
References are independent of the code under test: Pinocchio FK for the CasADi-built
per-frame functions, finite differences for their Jacobians, measured robot lengths for
the mapping, hand-made foot tracks for the contact detector.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from runner.errors import StageError
from runner.stage import Inputs
from stages.ingest.stage import IngestStage
from stages.motion import Motion, load_motion
from stages.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "datasets"
CLIPS = {
    "01_01": (DATA / "cmu/bvh/01_01.bvh", {"drop_tpose": True}),
    "131_01": (DATA / "cmu/bvh/131_01.bvh", {"drop_tpose": True}),
    "131_03": (DATA / "cmu/bvh/131_03.bvh", {"drop_tpose": True}),
    "86_01": (DATA / "cmu/asf_amc/86_01.amc", {}),
    "bandai": (DATA / "bandai/dataset-2_wave-left-hand_normal_001.bvh", {}),
    "goose": (DATA / "loong_retarget/goose-step/goose-step184_Skeleton0.bvh", {"drop_tpose": True}),
}
PROFILE_OF = {"01_01": "cmu_bvh_motionbuilder", "131_01": "cmu_bvh_3dsmax",
              "131_03": "cmu_bvh_3dsmax", "86_01": "cmu_asf",
              "bandai": "bandai", "goose": "openloong"}  # fmt: skip


@pytest.fixture(scope="module")
def motions(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Motion]:
    out = {}
    for name, (path, params) in CLIPS.items():
        d = tmp_path_factory.mktemp(name)
        IngestStage().run(
            Inputs(item=name, paths={name: path}, root=ROOT), IngestStage.Params(**params), d
        )
        out[name] = load_motion(d)
    return out


@pytest.fixture(scope="module")
def robots() -> dict:
    return {n: load_robot(n) for n in ("qinglong", "unitree_g1")}


def _slice(m: Motion, start: int, n: int) -> Motion:
    return m.replace(
        root_pos=m.root_pos[start : start + n], rotations=m.rotations[start : start + n]
    )


# ---------------------------------------------------------------- profiles / mapping


def test_profiles_detected_from_joint_names(motions: dict[str, Motion]) -> None:
    from stages.motion.skeleton import RETARGET_ROLES, map_skeleton

    for name, m in motions.items():
        assert map_skeleton(m.joint_names, required=RETARGET_ROLES).family == PROFILE_OF[name]


def test_mapped_segments_have_robot_lengths(motions: dict[str, Motion], robots: dict) -> None:
    """alpha = L_r / L_h: the median mapped segment length equals the robot's measured one."""
    from stages.retarget.mapping import PARENT, map_motion, robot_reference

    for rname, robot in robots.items():
        ref = robot_reference(robot)["pos"]
        names = list(robot.keypoint_names)
        for clip in ("131_01", "bandai"):
            t = map_motion(_slice(motions[clip], 0, 300), robot, 30.0)
            for child, parent in PARENT.items():
                chain = [
                    c
                    for c, ch in robot.config.chains.items()
                    if parent in ch.points and child in ch.points
                ]
                if chain and len(robot.config.chains[chain[0]].points) > 2:
                    continue  # trunk: one alpha for two segments, checked as a sum below
                seg = t.positions_m[:, names.index(child)] - t.positions_m[:, names.index(parent)]
                want = np.linalg.norm(ref[child] - ref[parent])
                assert np.median(np.linalg.norm(seg, axis=-1)) == pytest.approx(want, rel=1e-6), (
                    rname,
                    clip,
                    child,
                )
            trunk = sum(
                np.median(
                    np.linalg.norm(
                        t.positions_m[:, names.index(b)] - t.positions_m[:, names.index(a)], axis=-1
                    )
                )
                for a, b in (("pelvis", "chest"), ("chest", "head"))
            )
            assert trunk == pytest.approx(
                np.linalg.norm(ref["chest"] - ref["pelvis"])
                + np.linalg.norm(ref["head"] - ref["chest"]),
                rel=0.05,
            )


def test_mapping_overrides_and_frames(motions: dict[str, Motion], robots: dict) -> None:
    from stages.retarget.mapping import frame_xz, frame_yz, map_motion

    m = _slice(motions["131_01"], 0, 120)
    base = map_motion(m, robots["qinglong"], 30.0)
    over = map_motion(m, robots["qinglong"], 30.0, overrides={"alpha": {"left_forearm": 1.0},
                                                               "beta_m": {"pelvis": [0, 0, 0.1]}})  # fmt: skip
    assert over.mapping.alpha["left_elbow->left_hand"] == 1.0
    assert np.allclose(over.positions_m[:, 0, 2] - base.positions_m[:, 0, 2], 0.1)
    with pytest.raises(ValueError, match="unknown 'nope'"):
        map_motion(m, robots["qinglong"], 30.0, overrides={"alpha": {"nope": 1.0}})
    rng = np.random.default_rng(0)
    for f in (frame_yz(rng.normal(size=(50, 3)), rng.normal(size=(50, 3))),
              frame_xz(rng.normal(size=(50, 3)), rng.normal(size=(50, 3)))):  # fmt: skip
        assert np.allclose(f @ np.swapaxes(f, 1, 2), np.eye(3), atol=1e-12)
        assert np.allclose(np.linalg.det(f), 1.0)
    # Rotation targets are proper rotations, and upright standing maps to an upright pelvis.
    R = base.rotations
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-9)
    assert np.median(R[:, 0, 2, 2]) > 0.95


# ---------------------------------------------------------------- contacts


def test_contacts_on_a_hand_made_step() -> None:
    from stages.retarget.contacts import contact_phases, foot_contacts

    t = np.arange(60)
    ankle = np.zeros((60, 3))
    ankle[:, 2] = 0.08
    swing = (t >= 20) & (t < 40)
    ankle[swing, 0] = np.linspace(0, 0.6, swing.sum())  # 0.9 m/s at 30 fps
    ankle[swing, 2] += 0.1 * np.sin(np.linspace(0, np.pi, swing.sum()))
    ankle[t >= 40, 0] = 0.6
    toe = ankle + [0.15, 0, -0.06]
    feet = {
        "left": np.stack([ankle, toe], 1),
        "right": np.stack([ankle + [0, -0.2, 0], toe + [0, -0.2, 0]], 1),
    }
    c = foot_contacts(feet, 30.0)
    assert c[:18, 0].all() and c[42:, 0].all() and not c[22:38, 0].any()
    assert [p[0] for p in contact_phases(c)] == [0, 0, 1, 1]


# ---------------------------------------------------------------- per-frame model


@pytest.mark.parametrize("rname", ["qinglong", "unitree_g1"])
def test_frame_model_matches_pinocchio_and_fd(robots: dict, rname: str) -> None:
    from stages.retarget.compiled import compiled_frame_model
    from stages.robot.kinematics import kinematics

    robot = robots[rname]
    fm = compiled_frame_model(robot)
    kin = kinematics(robot)
    rng = np.random.default_rng(1)
    lim = robot.limits
    p = np.zeros(fm.n_param)
    q_ref = rng.normal(size=4)
    p[0:4] = q_ref / np.linalg.norm(q_ref)
    p[4:] = rng.normal(size=fm.n_param - 4)
    x = np.concatenate(
        [rng.normal(size=3), 0.3 * rng.normal(size=3), rng.uniform(lim.lower_rad, lim.upper_rad)]
    )
    q = np.asarray(fm.q_full(x, p)).ravel()
    quat = q[3:7] / np.linalg.norm(q[3:7])
    pose = kin.keypoints(kin.q(q[7:], q[0:3], quat))
    assert np.allclose(np.asarray(fm.keypoints(x, p)).T, pose.positions_m, atol=1e-9)
    r, J, _ = fm.gn(x, p)
    eps = 1e-6
    J_fd = np.stack([(np.asarray(fm.residual(x + eps * e, p)) - np.asarray(fm.residual(x - eps * e, p))).ravel()
                     / (2 * eps) for e in np.eye(fm.nx)], axis=1)  # fmt: skip
    assert np.abs(np.asarray(J) - J_fd).max() < 1e-5
    g, Jg = fm.ground(x, p)
    sole = robot.config.feet["left"]
    import pinocchio as pin

    data = robot.pin_model.createData()
    qp = kin.q(q[7:], q[0:3], quat)
    pin.framesForwardKinematics(robot.pin_model, data, qp)
    M = data.oMf[robot.pin_model.getFrameId(sole.body, pin.FrameType.BODY)]
    assert np.asarray(g).ravel()[0] == pytest.approx(
        (M.act(np.array(sole.sole_points_m[0])))[2], abs=1e-9
    )


def test_a_library_written_by_older_code_is_rebuilt(robots: dict, tmp_path, monkeypatch) -> None:
    """A cached library whose sizes do not match the current code's frame model (a process
    that ran older code wrote it under the new key) is compiled again, not loaded."""
    import shutil

    from stages.retarget import compiled

    robot = robots["unitree_g1"]
    real = compiled.library_path(robot)
    compiled.compiled_frame_model(robot)  # compiles into the user cache when missing
    monkeypatch.setenv("MOTIONFORGE_CACHE", str(tmp_path))
    monkeypatch.setattr(compiled, "_CACHE", {})
    stale = compiled.library_path(robot)
    stale.parent.mkdir(parents=True)
    shutil.copy(real, stale)
    meta = json.loads(real.with_suffix(".json").read_text())
    stale.with_suffix(".json").write_text(json.dumps({**meta, "n_param": meta["n_param"] - 5}))
    rebuilt = []

    def compile_again(fm: object, lib: Path) -> None:  # gcc's output is the real library
        rebuilt.append(lib)
        shutil.copy(real.with_suffix(".json"), lib.with_suffix(".json"))

    monkeypatch.setattr(compiled, "_compile", compile_again)
    fm = compiled.compiled_frame_model(robot)
    assert rebuilt == [stale]
    assert (fm.nx, fm.n_param) == (meta["nx"], meta["n_param"])


def test_direction_residual_is_the_limb_angle(robots: dict) -> None:
    """The limb-direction rows: 0 when the targets are the robot's own keypoints (Pinocchio
    FK), and 2 sqrt(w) sin(theta / 2) when one target segment is turned by theta."""
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.fidelity import LIMB_SEGMENTS
    from stages.retarget.frame_model import pack_params, positions_only
    from stages.retarget.mapping import ORIENTED
    from stages.robot.kinematics import kinematics

    robot = robots["unitree_g1"]
    fm = compiled_frame_model(robot)
    kin = kinematics(robot)
    rng = np.random.default_rng(3)
    lim = robot.limits
    joints = rng.uniform(lim.lower_rad, lim.upper_rad)
    pos = kin.keypoints(kin.q(joints, np.array([0.1, -0.2, 0.8]), np.array([1.0, 0, 0, 0])))
    names = list(robot.keypoint_names)
    K, M = len(names), len(ORIENTED)
    x = np.concatenate([[0.1, -0.2, 0.8], np.zeros(3), joints])

    def rows(targets: np.ndarray, w_dir: float) -> np.ndarray:
        P = pack_params(targets[None], np.tile(np.eye(3), (1, M, 1, 1)), np.array([[1.0, 0, 0, 0]]),
                        np.zeros(K), np.zeros(M), np.zeros(M), 0.0, 0.0, w_dir)  # fmt: skip
        r = np.asarray(fm.residual(x, P[:, 0])).ravel()
        assert np.all(np.asarray(fm.residual(x, positions_only(P.T)[0])).ravel() == 0.0)
        return r[3 * K + 9 * M : 3 * K + 9 * M + 3 * len(LIMB_SEGMENTS)].reshape(-1, 3)

    w = 16.0
    assert np.abs(rows(pos.positions_m, w)).max() < 1e-9
    limb = list(LIMB_SEGMENTS).index("left_forearm")
    a, b = (names.index(k) for k in LIMB_SEGMENTS["left_forearm"])
    theta = np.radians(30.0)
    v = pos.positions_m[b] - pos.positions_m[a]
    axis = np.cross(v, [0.2, 0.3, 1.0])
    axis /= np.linalg.norm(axis)
    turned = v * np.cos(theta) + np.cross(axis, v) * np.sin(theta)  # axis is normal to v
    targets = pos.positions_m.copy()
    targets[b] = targets[a] + 1.7 * turned  # longer than the robot's: only the direction counts
    r = rows(targets, w)
    assert np.linalg.norm(r[limb]) == pytest.approx(2 * np.sqrt(w) * np.sin(theta / 2), rel=1e-9)
    ends = [(names.index(p_), names.index(c)) for p_, c in LIMB_SEGMENTS.values()]
    moved = [i for i, pair in enumerate(ends) if b in pair]
    assert np.abs(np.delete(r, moved, axis=0)).max() < 1e-9


# ---------------------------------------------------------------- NLP


def _sole_heights(robot, qpos: np.ndarray) -> np.ndarray:
    """Pinocchio (independent of the CasADi model) heights of every sole point, (T, n)."""
    import pinocchio as pin

    from stages.robot.kinematics import kinematics

    kin = kinematics(robot)
    data = robot.pin_model.createData()
    out = []
    for row in qpos:
        pin.framesForwardKinematics(robot.pin_model, data, kin.q(row[7:], row[:3], row[3:7]))
        hs = []
        for foot in robot.config.feet.values():
            M = data.oMf[robot.pin_model.getFrameId(foot.body, pin.FrameType.BODY)]
            hs += [M.act(np.array(pt))[2] for pt in foot.sole_points_m]
        out.append(hs)
    return np.array(out)


@pytest.mark.parametrize("rname", ["qinglong", "unitree_g1"])
def test_nlp_respects_hard_constraints(
    motions: dict[str, Motion], robots: dict, rname: str
) -> None:
    from stages.retarget.contacts import contact_phases
    from stages.retarget.metrics import robot_keypoints
    from stages.retarget.solve import retarget_nlp

    robot = robots[rname]
    m = _slice(motions["131_01"], 300, 160)  # 1.33 s of walking -> 40 frames at 30 fps
    res = retarget_nlp(m, robot, 30.0)
    q = res.qpos[:, 7:]
    lim = robot.limits
    assert np.all(q >= lim.lower_rad - 1e-9) and np.all(q <= lim.upper_rad + 1e-9)
    assert np.max(np.abs(np.diff(q, axis=0)) * 30.0 / lim.velocity_rad_s) <= 1.0 + 1e-6
    assert _sole_heights(robot, res.qpos).min() > -1e-4
    kp = robot_keypoints(robot, res.qpos)
    names = list(robot.keypoint_names)
    phases = contact_phases(res.contact)
    assert phases, "a walk has stance phases"
    for side, s, e in phases:
        xy = kp[s:e, names.index(("left_foot", "right_foot")[side]), :2]
        assert np.abs(xy - xy[0]).max() < 1e-3
    assert np.linalg.norm(kp - res.targets.positions_m, axis=-1).mean() < 0.06
    assert np.allclose(np.linalg.norm(res.qpos[:, 3:7], axis=1), 1.0)


def test_windows_stitch_like_one_solve(motions: dict[str, Motion], robots: dict) -> None:
    """Three overlapping windows give (nearly) the single-window trajectory, limits intact.
    Without the self-collision family: its distances are not smooth (witness features
    switch), and a window may settle its arm on another side of a clearance."""
    from stages.retarget.solve import retarget_nlp

    robot = robots["unitree_g1"]
    m = _slice(motions["131_01"], 300, 200)  # 50 frames
    one = retarget_nlp(m, robot, 30.0, window=300, self_collision=False)
    win = retarget_nlp(m, robot, 30.0, window=24, overlap=8, self_collision=False)
    assert len(win.windows) >= 3 and len(one.windows) == 1
    v = np.abs(np.diff(win.qpos[:, 7:], axis=0)) * 30.0 / robot.limits.velocity_rad_s
    assert v.max() <= 1.0 + 1e-6
    assert np.abs(win.qpos[:, 7:] - one.qpos[:, 7:]).mean() < 0.05


# ---------------------------------------------------------------- stage


def test_stage_writes_contract_outputs(motions: dict[str, Motion], tmp_path: Path) -> None:
    from stages.motion import save_motion
    from stages.retarget.stage import RetargetStage
    from stages.trajectory import load_trajectory

    src = tmp_path / "in"
    save_motion(_slice(motions["goose"], 100, 120), src)
    out = tmp_path / "out"
    out.mkdir()
    RetargetStage().run(
        Inputs(item="g", paths={"g": src}, root=ROOT), RetargetStage.Params(robot="qinglong"), out
    )
    traj = load_trajectory(out)
    assert traj.robot == "qinglong" and traj.base_body == "base_link" and traj.fps == 30.0
    assert traj.qpos.shape == (30, 38) and traj.joint_names == load_robot("qinglong").joint_names
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("keypoint_err_mean_m", "limit_violations", "max_joint_speed_ratio", "penetration_frames_pct",
                "stance_slide_max_m", "jerk_mean", "solve_seconds", "fps_solved"):  # fmt: skip
        assert key in metrics
    assert metrics["limit_violations"] == 0 and metrics["max_joint_speed_ratio"] <= 1.0
    # issue 14's contract: fidelity to the human and self-collision
    limbs = metrics["limb_dir_err_deg"]
    assert set(limbs) >= {"left_upper_arm", "right_forearm", "trunk", "overall"}
    assert 0.0 <= limbs["overall"] < 20.0
    assert metrics["foot_lift_ratio"] is None or metrics["foot_lift_ratio"] > 0
    assert 0.0 <= metrics["self_collision_frames_pct"] <= 100.0
    assert (out / "trajectory.csv").read_text().count("\n") == 31 and (
        out / "joints.png"
    ).stat().st_size > 1000
    # The stance schedule: heel and toe of each robot foot, the human's contacts.
    assert traj.foot_names == ("left_heel", "left_toe", "right_heel", "right_toe")
    assert traj.contacts.shape == (30, 4) and traj.contacts.any()
    # Its dynamics metrics are the dynamics stage's on the written trajectory.
    from stages.dynamics.stage import DynamicsStage

    dyn_out = tmp_path / "dyn"
    dyn_out.mkdir()
    DynamicsStage().run(
        Inputs(item="g", paths={"g": out}, root=ROOT), DynamicsStage.Params(plots=False), dyn_out
    )
    dyn = json.loads((dyn_out / "metrics.json").read_text())
    assert dyn["contacts_source"] == "trajectory"
    for key in ("zmp_outside_pct", "residual_force_mean_bw"):
        assert metrics[key] == pytest.approx(dyn[key], rel=1e-6, abs=1e-9)  # json rounding


def test_stage_rejects_non_motion_input(tmp_path: Path) -> None:
    from stages.retarget.stage import RetargetStage

    with pytest.raises(StageError, match="no motion.npz"):
        RetargetStage().run(
            Inputs(item="x", paths={"x": tmp_path}, root=ROOT), RetargetStage.Params(), tmp_path
        )


# ---------------------------------------------------------------- foot geometry / banded solver


def test_foot_points_are_the_mujoco_collision_box_corners(robots: dict) -> None:
    """Qinglong's 8 foot-box corners (the top ones were unconstrained before), placed by
    Pinocchio through the CasADi ground function, equal MuJoCo's own box geometry."""
    import mujoco

    from stages.retarget.frame_model import foot_ground_points, frame_model

    robot = robots["qinglong"]
    pts = foot_ground_points(robot)
    assert len(pts) == 16 and sum(p[1][2] > 0 for p in pts) == 8  # 4 top corners per foot
    fm = frame_model(robot)
    rng = np.random.default_rng(3)
    lim = robot.limits
    x = np.concatenate(
        [[0.1, -0.2, 0.9], 0.2 * rng.normal(size=3), rng.uniform(lim.lower_rad, lim.upper_rad)]
    )
    p = np.zeros(fm.n_param)
    p[0] = 1.0
    q = np.asarray(fm.q_full(x, p)).ravel()
    g = np.asarray(fm.ground(x, p)[0]).ravel()[:16]
    m = robot.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.qpos_mj(q[:3], q[3:7] / np.linalg.norm(q[3:7]), q[7:])
    mujoco.mj_kinematics(m, d)
    corners = []
    for gid in range(m.ngeom):
        if (
            m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX
            and "ankle" in m.body(m.geom_bodyid[gid]).name
        ):
            R = d.geom_xmat[gid].reshape(3, 3)
            s = m.geom_size[gid]
            corners += [d.geom_xpos[gid] + R @ (np.array(c) * s)
                        for c in np.ndindex(2, 2, 2) for c in [np.array(c) * 2 - 1]]  # fmt: skip
    assert np.allclose(np.sort(g), np.sort([c[2] for c in corners]), atol=2e-3)


def test_compiled_window_loop_equals_casadi_map(robots: dict) -> None:
    from stages.retarget.compiled import compiled_frame_model, evaluate_full
    from stages.retarget.frame_model import FULL_OUTPUTS, frame_model

    robot = robots["unitree_g1"]
    fm = compiled_frame_model(robot)
    assert fm.loop is not None
    rng = np.random.default_rng(5)
    X = 0.3 * rng.normal(size=(7, fm.nx))
    P = rng.normal(size=(7, fm.n_param))
    a = evaluate_full(fm, X, P)
    b = evaluate_full(frame_model(robot)._replace(loop=None), X, P)
    assert len(a) == len(b) == len(FULL_OUTPUTS)
    for name, u, v in zip(FULL_OUTPUTS, a, b):
        assert u.shape == v.shape and u.shape[0] == 7, name
        np.testing.assert_allclose(u, v, atol=1e-10, err_msg=name)
    assert np.abs(a[1]).max() > 0 and np.abs(a[4]).max() > 0


def _banded_case(robots: dict):  # noqa: ANN202
    """A 10-frame Qinglong window with every constraint kind active somewhere, self-collision
    rows too and two held leading frames: (B, fm, X, pr, o, mu, lin, ev, tm, band, G)."""
    import stages.retarget.solver.banded as B
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.solver.problem import Window
    from stages.retarget.solver.selfcollision import Linearisation

    robot = robots["qinglong"]
    fm = compiled_frame_model(robot)
    rng = np.random.default_rng(0)
    w, nx = 10, fm.nx
    lim = robot.limits
    X = np.zeros((w, nx))
    X[:, 2] = 0.9 + 0.01 * rng.normal(size=w)
    X[:, 3:6] = 0.05 * rng.normal(size=(w, 3))
    X[:, 6:] = robot.rest_pose + 0.05 * rng.normal(size=(w, nx - 6))
    P = np.zeros((w, fm.n_param))
    P[:, 0] = 1.0
    P[:, 4:] = 0.3 * rng.normal(size=(w, fm.n_param - 4))
    lower = np.concatenate([np.full(6, -np.inf), lim.lower_rad])
    upper = np.concatenate([np.full(6, np.inf), lim.upper_rad])
    stance = np.zeros((w - 1, 2), bool)
    stance[2:7, 0] = True
    stance[5:9, 1] = True
    pr = Window(P, np.full(nx, 3.0), lower, upper, np.full(nx - 6, 0.02),
                   fm.ground_lower_m + 0.85, stance, 2)  # fmt: skip
    o = B.Options(rho_ground=1e3, rho_stance=1e3, rho_velocity=1e3, rho_bounds=1e3,
                  rho_self=1e3)  # fmt: skip
    n_pairs, rows = 6, 12  # self-collision rows (selfcollision.Linearisation), some active
    mu = B.Multipliers(*(np.abs(rng.normal(size=z.shape))  # the built-in families' arrays
                         for z in B.Multipliers.zeros(w, nx, fm.n_ground, n_pairs)[:-1]))  # fmt: skip
    z3 = np.zeros((rows, 3))
    lin = Linearisation(X.copy(), np.sort(rng.integers(0, w, rows)), rng.integers(0, n_pairs, rows),
                        1e-3 * rng.normal(size=rows), rng.normal(size=(rows, nx)), z3, z3, z3,
                        np.zeros((rows, 3, 3)), z3, np.zeros(rows), X, np.zeros((w, n_pairs)),
                        np.zeros((w, 0, 3, 3)), np.zeros((w, 0, 3)))  # fmt: skip
    ev = B._evaluate(fm, X, pr)
    tm = B._terms(X, ev, pr, mu, o, lin)
    band = B._Band(w, nx)
    G0, _ = B._base_system(ev, tm, pr, o, band)
    G = B._with_inequalities(G0, band, tuple(pi > 0 for pi in tm.pi), tm, ev, mu, pr, o,
                             (lin, tm.pi_self > 0))  # fmt: skip
    return B, fm, X, pr, o, mu, lin, ev, tm, band, G


def test_banded_gradient_matches_finite_differences(robots: dict) -> None:
    """The assembled gradient of the augmented-Lagrangian merit (tracking, accelerations,
    every constraint kind active somewhere, self-collision rows too, fixed leading frames)
    vs central differences; the band matrix is symmetric positive definite."""
    B, fm, X, pr, o, mu, lin, ev, tm, band, G = _banded_case(robots)
    assert all(int((pi > 0).sum()) > 0 for pi in tm.pi[:4])
    assert 0 < int((tm.pi_self > 0).sum()) < len(lin.frame)
    rng = np.random.default_rng(1)
    d = rng.normal(size=X.shape)
    d[:2] = 0.0
    eps = 1e-6
    phi = [B._terms(Y, B._evaluate(fm, Y, pr), pr, mu, o, lin).phi
           for Y in (X + eps * d, X - eps * d)]  # fmt: skip
    assert (phi[0] - phi[1]) / (2 * eps) == pytest.approx(float(np.sum(G * d)), rel=1e-6)
    M = band.dense()
    assert np.linalg.eigvalsh(M).min() > 0
    # the in-place banded Cholesky on that storage solves the dense system
    np.testing.assert_allclose(band.factor_solve(G), np.linalg.solve(M, G.ravel()), rtol=1e-8)


def test_banded_matrix_is_the_dense_gauss_newton_matrix(robots: dict) -> None:
    """The band equals the Gauss-Newton matrix of the merit's quadratic model assembled
    densely, term by term, from the per-frame Jacobians: tracking blocks, second
    differences, stance pairs, active ground, self-collision, velocity and bound rows;
    held frames are identity rows."""
    B, fm, X, pr, o, mu, lin, ev, tm, band, _ = _banded_case(robots)
    w, nx = X.shape
    n = w * nx
    M = np.zeros((n, n))

    def at(t: int) -> slice:
        return slice(t * nx, (t + 1) * nx)

    def add_rows(J: np.ndarray, rho: float) -> None:  # rows (k, n) of a penalty
        M[:] += rho * J.T @ J

    for t in range(w):
        H = np.triu(ev.H[t])
        M[at(t), at(t)] += H + np.triu(H, 1).T
    D2 = np.zeros((w - 2, w))
    for t in range(w - 2):
        D2[t, t : t + 3] = (1.0, -2.0, 1.0)
    M[:] += np.kron(D2.T @ D2, np.diag(pr.s_acc**2))
    for t in range(w - 1):
        for foot in range(2):
            if pr.stance[t, foot]:
                J = np.zeros((2, n))
                J[:, at(t + 1)] = ev.JF[t + 1, 2 * foot : 2 * foot + 2]
                J[:, at(t)] -= ev.JF[t, 2 * foot : 2 * foot + 2]
                add_rows(J, o.rho_stance)
    for t, i in zip(*np.nonzero(tm.pi[0] > 0)):
        J = np.zeros((1, n))
        J[0, at(t)] = ev.Jg[t, i]
        add_rows(J, o.rho_ground)
    for r in np.flatnonzero(tm.pi_self > 0):
        J = np.zeros((1, n))
        J[0, at(lin.frame[r])] = lin.J[r]
        add_rows(J, o.rho_self)
    for pi in tm.pi[1:3]:  # velocity rows x[t + 1] - x[t] of the joints
        for t, j in zip(*np.nonzero(pi > 0)):
            J = np.zeros((1, n))
            J[0, (t + 1) * nx + 6 + j], J[0, t * nx + 6 + j] = 1.0, -1.0
            add_rows(J, o.rho_velocity)
    for pi in tm.pi[3:5]:
        M[np.diag_indices(n)] += o.rho_bounds * (pi > 0).ravel()
    held = np.arange(pr.n_fixed * nx)
    M[held, :] = 0.0
    M[:, held] = 0.0
    M[held, held] = 1.0
    np.testing.assert_allclose(band.dense(), M, rtol=1e-10, atol=1e-8 * np.abs(M).max())


def test_banded_and_ipopt_solve_the_same_problem(motions: dict[str, Motion], robots: dict) -> None:
    """Both solvers converge, every hard constraint holds; tracking errors within 1 cm and
    the same objective (0.2 %)."""
    from stages.retarget.metrics import robot_keypoints
    from stages.retarget.solve import retarget_nlp

    robot = robots["unitree_g1"]
    m = _slice(motions["01_01"], 200, 120)
    err, cost = {}, {}
    for solver in ("banded", "ipopt"):
        res = retarget_nlp(m, robot, 30.0, solver=solver)
        assert res.converged, solver
        cost[solver] = res.objective
        q = res.qpos[:, 7:]
        assert np.max(np.abs(np.diff(q, axis=0)) * 30.0 / robot.limits.velocity_rad_s) <= 1.0
        assert _sole_heights(robot, res.qpos).min() > -1e-4
        kp = robot_keypoints(robot, res.qpos)
        err[solver] = np.linalg.norm(kp - res.targets.positions_m, axis=-1).mean()
    assert abs(err["banded"] - err["ipopt"]) < 0.01
    assert cost["banded"] == pytest.approx(cost["ipopt"], rel=2e-3)


def _fast_131_03(motions: dict[str, Motion]) -> Motion:
    """A stress-set-like piece: 131_03 (arm swings, turns) at twice its speed, 138 frames at
    30 fps (one window)."""
    from stages.motion.transforms import speed_up

    return _slice(speed_up(motions["131_03"], 2), 0, 600)


def test_banded_converges_on_a_fast_clip_without_retries(
    motions: dict[str, Motion], robots: dict
) -> None:
    """Qinglong on 131_03 at 2x speed: the window converges at the first attempt, every
    constraint family holds and nothing is repaired after the solve."""
    from stages.retarget.solve import retarget_nlp

    res = retarget_nlp(_fast_131_03(motions), robots["qinglong"], 30.0)
    assert res.converged
    assert all(w.status == "converged" and not w.attempts for w in res.windows)
    assert res.repair.lift_m.max() <= 1e-3 and res.repair.clip_rad.max() <= 1e-4


@pytest.mark.slow
def test_banded_objective_matches_ipopt_on_a_fast_clip(
    motions: dict[str, Motion], robots: dict
) -> None:
    """The same fast Qinglong piece: the banded solver's objective is within 0.5 % of
    IPOPT's on the same NLP (IPOPT: ~15 CPU-s)."""
    from stages.retarget.solve import retarget_nlp

    m = _fast_131_03(motions)
    b, i = (retarget_nlp(m, robots["qinglong"], 30.0, solver=s) for s in ("banded", "ipopt"))
    assert b.converged and i.converged
    assert b.objective == pytest.approx(i.objective, rel=5e-3)


def test_parallel_segments_keep_constraints_across_seams(
    motions: dict[str, Motion], robots: dict
) -> None:
    """workers=2: two forked segments + a seam window with both ends held; every hard
    constraint holds across the cut and the result is close to the one-process solve."""
    from stages.retarget.solve import retarget_nlp
    from stages.retarget.solver.windows import segments

    robot = robots["unitree_g1"]
    m = _slice(motions["131_01"], 100, 760)  # 190 frames at 30 fps: two segments of 95
    assert len(segments(190, 2, 30)) == 2 and len(segments(150, 2, 30)) == 1
    json.dumps(segments(190, 2, 30))  # window stats carry them into metrics.json
    one = retarget_nlp(m, robot, 30.0)
    two = retarget_nlp(m, robot, 30.0, workers=2)
    seams = [w for w in two.windows if w.end - w.start == 60]
    assert seams and all(w.status == "converged" for w in two.windows)
    q = two.qpos[:, 7:]
    assert np.all(q >= robot.limits.lower_rad - 1e-9) and np.all(q <= robot.limits.upper_rad + 1e-9)
    assert np.max(np.abs(np.diff(q, axis=0)) * 30.0 / robot.limits.velocity_rad_s) <= 1.0
    assert _sole_heights(robot, two.qpos).min() > -1e-4
    acc = np.abs(np.diff(q, 2, axis=0))  # no kink at the cut (frame 95): as one solve
    acc_one = np.abs(np.diff(one.qpos[:, 7:], 2, axis=0))
    assert acc[85:105].max() <= 1.5 * acc_one[85:105].max() + 1e-3
    assert np.abs(q - one.qpos[:, 7:]).mean() < 0.02


def test_banded_tail_frames_stay_fixed(robots: dict) -> None:
    """Problem.n_fixed_tail: the trailing frames keep their start values exactly."""
    import stages.retarget.solver.banded as B
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.solver.problem import Window

    robot = robots["unitree_g1"]
    fm = compiled_frame_model(robot)
    rng = np.random.default_rng(1)
    w, nx = 12, fm.nx
    lim = robot.limits
    X = np.zeros((w, nx))
    X[:, 2] = 0.8
    X[:, 6:] = robot.rest_pose + 0.05 * rng.normal(size=(w, nx - 6))
    X[:, 6:] = np.clip(X[:, 6:], lim.lower_rad, lim.upper_rad)
    P = np.zeros((w, fm.n_param))
    P[:, 0] = 1.0
    P[:, 4:] = 0.3 * rng.normal(size=(w, fm.n_param - 4))
    lower = np.concatenate([np.full(6, -np.inf), lim.lower_rad])
    upper = np.concatenate([np.full(6, np.inf), lim.upper_rad])
    pr = Window(P, np.full(nx, 3.0), lower, upper, np.full(nx - 6, 0.2),
                   fm.ground_lower_m - 5.0, np.zeros((w - 1, 2), bool), 2, 3)  # fmt: skip
    Y, _, info = B.solve_window(fm, X, pr)
    assert np.array_equal(Y[:2], X[:2]) and np.array_equal(Y[-3:], X[-3:])
    assert np.abs(Y[2:-3] - X[2:-3]).max() > 1e-3  # the free frames moved


def test_warm_start_keeps_velocity_limits_and_the_arm_branch(
    motions: dict[str, Motion], robots: dict
) -> None:
    """Qinglong 131_03: the human right arm passes a singular pose at frames ~55-60. The
    velocity-boxed warm start moves no joint faster than its limit and stays on the
    shoulder branch of per-frame mink IK (which is velocity-limited too); the unbounded
    pass jumped to the mirrored branch (shoulder pitch on its limit, 52x the velocity
    limit) and the NLP tracked 3.1 cm vs mink 1.7 cm. Now within 1 cm of mink."""
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.metrics import robot_keypoints
    from stages.retarget.mink_ik import retarget_mink
    from stages.retarget.solve import (
        DEFAULT_WEIGHTS,
        base_reference,
        make_params,
        retarget_nlp,
        to_qpos,
    )
    from stages.retarget.solver.problem import Problem
    from stages.retarget.solver.warmstart import warm_start

    robot = robots["qinglong"]
    m = motions["131_03"]
    res = retarget_nlp(m, robot, 30.0)
    fm = compiled_frame_model(robot)
    P, q_ref = make_params(robot, res.targets, DEFAULT_WEIGHTS)
    _, base = base_reference(robot, res.targets)
    lim = robot.limits
    lower = np.concatenate([np.full(6, -np.inf), lim.lower_rad])
    upper = np.concatenate([np.full(6, np.inf), lim.upper_rad])
    n = P.shape[1]
    x0 = np.zeros((fm.nx, n))
    x0[0:3] = base.T
    margin = 0.1 * (lim.upper_rad - lim.lower_rad)
    rest = np.clip(robot.rest_pose, lim.lower_rad + margin, lim.upper_rad - margin)
    x0[6:] = rest[:, None]
    vmax = lim.velocity_rad_s * 0.99 / 30.0
    pr = Problem(fm, np.ascontiguousarray(P.T), x0.T.copy(), np.zeros(fm.nx), lower, upper, vmax,
                 res.contact)  # fmt: skip
    xw = pr.x_init.copy()
    warm_start(pr, xw, 0, n)
    dq = np.abs(np.diff(xw[:, 6:], axis=0))
    assert dq.max() <= vmax.max() and np.all(dq <= vmax + 1e-12)
    assert np.all(xw[:, 6:] >= lim.lower_rad) and np.all(xw[:, 6:] <= lim.upper_rad)
    mk = retarget_mink(robot, res.targets, np.concatenate([base[0], q_ref[0], rest]))
    jn = list(robot.joint_names)
    pitch, roll = jn.index("J_arm_r_01"), jn.index("J_arm_r_02")
    qw = to_qpos(fm, xw.T.copy(), P)
    for q in (qw, res.qpos):  # same sign of the shoulder roll as mink on the hard stretch
        same = np.sign(q[60:200, 7 + roll]) == np.sign(mk.qpos[60:200, 7 + roll])
        assert same.mean() > 0.9
        assert np.mean(q[60:200, 7 + pitch] >= lim.upper_rad[pitch] - 1e-3) < 0.05
    err = {}
    for k, q in (("nlp", res.qpos), ("mink", mk.qpos)):
        kp = robot_keypoints(robot, q)
        err[k] = np.linalg.norm(kp - res.targets.positions_m, axis=-1).mean()
    assert err["nlp"] < err["mink"] + 0.01


def test_first_frame_keeps_the_best_tracking_ik_branch(
    motions: dict[str, Motion], robots: dict
) -> None:
    """Qinglong on the mirrored 01_01 starts with the right elbow bent 145 deg. From the rest
    pose alone the first frame's IK settled on the other upper-arm twist branch (+2.6 rad
    where mink's IK finds -2.0), the right upper arm far off the human's; the multi-start
    first frame keeps it on the human's, and the whole solve with it."""
    from stages.motion.transforms import mirror
    from stages.retarget.compiled import compiled_frame_model
    from stages.retarget.fidelity import angle_deg
    from stages.retarget.metrics import robot_keypoints
    from stages.retarget.solve import DEFAULT_WEIGHTS, make_params, retarget_nlp
    from stages.retarget.solver.warmstart import WarmStart, first_frame

    robot = robots["qinglong"]
    m = mirror(_slice(motions["01_01"], 0, 6 * 120))  # 6 s: the mapping is measured on them
    res = retarget_nlp(m, robot, 30.0)
    names = list(robot.keypoint_names)
    s, e = names.index("right_shoulder"), names.index("right_elbow")

    def arm_err(kp: np.ndarray, t: int) -> float:
        """Right upper arm direction, robot keypoints ``kp`` (K, 3) vs the human at frame t."""
        r, h = kp[e] - kp[s], res.targets.human_m[t, e] - res.targets.human_m[t, s]
        return float(angle_deg(r / np.linalg.norm(r), h / np.linalg.norm(h)))

    kp = robot_keypoints(robot, res.qpos)
    assert max(arm_err(kp[t], t) for t in range(len(kp))) < 10.0
    fm = compiled_frame_model(robot)
    P, _ = make_params(robot, res.targets, DEFAULT_WEIGHTS)
    lim = robot.limits
    rng = lim.upper_rad - lim.lower_rad
    lower = np.concatenate([np.full(6, -np.inf), lim.lower_rad + 0.06 * rng])
    upper = np.concatenate([np.full(6, np.inf), lim.upper_rad - 0.06 * rng])
    rest = np.clip(robot.rest_pose, lim.lower_rad + 0.1 * rng, lim.upper_rad - 0.1 * rng)
    x0 = np.concatenate([res.qpos[0, :3], np.zeros(3), rest])  # retarget_nlp's start guess
    err, twist = {}, {}
    for starts in (1, WarmStart().starts):
        x = first_frame(fm, x0, P[:, 0], lower, upper, WarmStart(starts=starts))
        err[starts] = arm_err(np.asarray(fm.keypoints(x[0], P[:, 0])).T, 0)
        twist[starts] = x[0, 6 + robot.joint_index("J_arm_r_03")]
    many = WarmStart().starts
    assert twist[1] > 1.0 and twist[many] < -1.0, twist  # the two branches
    assert err[many] < 2.0 < 5.0 < err[1], err


def test_compiled_model_cache_is_keyed_by_the_code_fingerprint_and_pruned_by_clean(
    robots: dict, tmp_path: Path
) -> None:
    """The compiled library's key covers every module the formulation imports (the
    engine's fingerprint, not a hand-written list); ``RetargetStage.own_cache_files``
    names exactly the library ``compiled_frame_model`` loads, so ``runner clean`` keeps it
    and removes the others."""
    from runner.fingerprint import CodeFingerprinter
    from stages.retarget import compiled
    from stages.retarget.stage import RetargetParams, RetargetStage

    stages_root = Path(compiled.__file__).resolve().parents[1]
    files = CodeFingerprinter().fingerprint(
        Path(compiled.__file__), compiled.__name__, [stages_root]
    )
    for module in ("retarget/frame_model.py", "retarget/mapping.py", "robot/casadi_kin.py",
                   "robot/tree.py"):  # fmt: skip
        assert f"stages/{module}" in files
    robot = robots["unitree_g1"]
    fm = compiled.compiled_frame_model(robot)
    assert fm.loop is not None
    names = RetargetStage.own_cache_files(RetargetParams(robot="unitree_g1"), tmp_path)
    lib = compiled.library_path(robot)
    assert names == {lib.name, lib.with_suffix(".json").name} and lib.is_file()
    assert RetargetStage.own_cache_dir() == lib.parent


def test_derived_robot_models_live_with_their_robot() -> None:
    """Kinematics, CasADi kinematics and the frame model are built once per Robot object,
    never shared between two robots, and do not keep a dropped robot alive."""
    import gc
    import weakref

    from stages.retarget.frame_model import frame_model
    from stages.robot import load_robot
    from stages.robot.casadi_kin import casadi_kinematics
    from stages.robot.kinematics import kinematics

    a, b = load_robot("unitree_g1"), load_robot("unitree_g1")
    for build in (kinematics, casadi_kinematics, frame_model):
        assert build(a) is build(a) and build(a) is not build(b)
    ref = weakref.ref(a)
    del a
    gc.collect()
    assert ref() is None
