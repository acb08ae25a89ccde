"""Features stage: mass tables, COM, derivatives, pendulum, support, rotations (analytic cases)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from runner.stage import Inputs
from stages.feature_matrix import load_feature_matrix
from stages.features import gait
from stages.features.compute import compute_features
from stages.features.mass_tables import MASS_TABLES, table_weights
from stages.features.stage import FeaturesStage
from stages.features.vector import column_names
from stages.motion import Motion, quat, save_motion
from stages.motion.body import smoothed_derivatives

# A CMU-ASF-named humanoid in metres, Z up, X forward, Y left; rest pose = T-pose.
JOINTS = [
    ("root", -1, (0, 0, 0)),
    ("lfemur", 0, (0, 0.1, -0.05)), ("ltibia", 1, (0, 0, -0.42)), ("lfoot", 2, (0, 0, -0.42)),
    ("ltoes", 3, (0.15, 0, -0.06)),
    ("rfemur", 0, (0, -0.1, -0.05)), ("rtibia", 5, (0, 0, -0.42)), ("rfoot", 6, (0, 0, -0.42)),
    ("rtoes", 7, (0.15, 0, -0.06)),
    ("lowerback", 0, (0, 0, 0.05)), ("thorax", 9, (0, 0, 0.25)), ("lowerneck", 10, (0, 0, 0.2)),
    ("head", 11, (0, 0, 0.1)), ("head_End", 12, (0, 0, 0.2)),
    ("lclavicle", 10, (0, 0.02, 0.18)), ("lhumerus", 14, (0, 0.17, 0)),
    ("lradius", 15, (0, 0.28, 0)), ("lwrist", 16, (0, 0.25, 0)),
    ("rclavicle", 10, (0, -0.02, 0.18)), ("rhumerus", 18, (0, -0.17, 0)),
    ("rradius", 19, (0, -0.28, 0)), ("rwrist", 20, (0, -0.25, 0)),
]  # fmt: skip
GROUND_Z = 0.99  # root height putting the toes 0.0 m above z = 0


def make_motion(n: int = 240, fps: float = 120.0, root_pos=None, rotations=None) -> Motion:
    names = [j[0] for j in JOINTS]
    parents = np.array([j[1] for j in JOINTS])
    offsets = np.array([j[2] for j in JOINTS], dtype=float)
    if root_pos is None:
        root_pos = np.tile([0.0, 0.0, GROUND_Z], (n, 1))
    if rotations is None:
        rotations = quat.identity((n, len(names)))
    return Motion(fps, tuple(names), parents, offsets, root_pos, rotations, {"frame_range": [1, n]})


def test_de_leva_sums_to_100_and_seed_table_is_normalised_with_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, w = table_weights("de_leva_1996")  # no warning: sums to 100 %
    assert w.sum() == pytest.approx(1.0)
    assert sum(s.mass_pct for s in MASS_TABLES["de_leva_1996"]) == pytest.approx(100.0, abs=0.05)
    with pytest.warns(UserWarning, match="139.99 %"):
        _, w = table_weights("seed_table2")
    assert w.sum() == pytest.approx(1.0)


def test_com_of_symmetric_pose_is_on_the_midplane_and_moves_rigidly():
    m = make_motion(n=50)
    f = compute_features(m)
    com = f.com_m
    assert np.allclose(com[:, 1], 0.0, atol=1e-12)  # left/right symmetric T-pose
    # between the hips and the neck, closer to the hips (legs are ~1/3 of the mass)
    assert 0.9 < com[0, 2] < 1.2
    shifted = compute_features(make_motion(n=50, root_pos=m.root_pos + [1.0, -2.0, 0.3]))
    assert np.allclose(shifted.com_m - com, [1.0, -2.0, 0.3], atol=1e-12)


def test_smoothed_derivatives_of_a_parabola_are_exact():
    fps = 120.0
    t = np.arange(600) / fps
    x = np.column_stack([3.0 * t, 0.5 * 2.0 * t**2, np.sin(t)])
    v, a = smoothed_derivatives(x, fps, 0.15)
    assert np.allclose(v[:, 0], 3.0, atol=1e-9)
    assert np.allclose(v[:, 1], 2.0 * t, atol=1e-9)
    assert np.allclose(a[:, 1], 2.0, atol=1e-9)
    assert np.allclose(a[10:-10, 2], -np.sin(t[10:-10]), atol=1e-3)


def test_com_velocity_of_constant_speed_walk_forward():
    n, fps = 360, 120.0
    root = np.tile([0.0, 0.0, GROUND_Z], (n, 1))
    root[:, 0] = 1.2 * np.arange(n) / fps
    f = compute_features(make_motion(n, fps, root))
    col = {c: i for i, c in enumerate(f.columns)}
    assert np.allclose(f.vector[:, col["com_vx_mps"]], 1.2, atol=1e-9)
    assert np.allclose(f.vector[:, col["com_ax_mps2"]], 0.0, atol=1e-8)
    # h_s: the mid-hip covers 1.2 m in a 1 s window
    assert np.median(f.vector[:, col["h_s_m"]]) == pytest.approx(1.2, rel=0.02)


def test_pendulum_length_and_angle_analytic():
    com = np.array([[0.3, 0.0, 1.0], [0.0, 5.0, 0.8], [-0.4, 0.0, 0.3]])
    foot = np.zeros((3, 3))
    fwd = np.tile([1.0, 0.0, 0.0], (3, 1))
    r, th = gait.pendulum(com, foot, fwd)
    assert np.allclose(r, [np.hypot(0.3, 1.0), 0.8, 0.5])  # lateral offset ignored
    assert np.allclose(th, [np.arctan2(0.3, 1.0), 0.0, np.arctan2(-0.4, 0.3)])


def test_support_state_from_one_raised_foot():
    n = 240
    rot = quat.identity((n, len(JOINTS)))
    # frames 120+: bend the right knee 90 deg about Y (shank backwards/up): right foot lifts
    knee = [j[0] for j in JOINTS].index("rtibia")
    rot[120:, knee] = quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), -np.pi / 2)
    f = compute_features(make_motion(n, rotations=rot))
    assert np.all(f.support[:110] == gait.DOUBLE)
    assert np.all(f.support[130:] == gait.LEFT)
    col = f.columns.index("d_h_m")
    assert f.vector[-1, col] > 0.3  # the raised ankle is ~0.4 m above its floor


def test_flight_phase_is_no_support():
    n, fps = 480, 120.0
    root = np.tile([0.0, 0.0, GROUND_Z], (n, 1))
    root[200:280, 2] += 0.3  # the whole body 30 cm up for 2/3 s
    f = compute_features(make_motion(n, fps, root))
    assert np.all(f.support[210:270] == gait.NONE)
    assert np.all(f.support[:190] == gait.DOUBLE)


def test_vector_has_69_named_columns_and_joint_rotation_round_trip():
    cols = column_names()
    assert len(cols) == 69 and len(set(cols)) == 69
    n = 100
    rot = quat.identity((n, len(JOINTS)))
    elbow = [j[0] for j in JOINTS].index("lradius")
    angle = np.linspace(0, 1.5, n)
    rot[:, elbow] = quat.from_axis_angle(np.array([0.0, 0.0, 1.0]), angle)
    f = compute_features(make_motion(n, rotations=rot))
    c = cols.index("rot_l_elbow_z_rad")
    assert np.allclose(f.vector[:, c], angle, atol=1e-9)
    assert np.allclose(f.vector[:, cols.index("rot_r_elbow_z_rad")], 0.0, atol=1e-12)


def test_continuous_quaternions_remove_sign_flips():
    q = quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.linspace(0, 6, 200))[:, None]
    flipped = quat.canonical(q)  # hemisphere jumps
    cont = quat.continuous(flipped)
    assert np.max(np.linalg.norm(np.diff(cont, axis=0), axis=-1)) < 0.05
    assert np.allclose(np.abs(np.einsum("tjk,tjk->tj", cont, q)), 1.0)


def test_stage_writes_npz_csv_png_and_cycles(tmp_path: Path):
    n, fps = 480, 120.0
    t = np.arange(n) / fps
    rot = quat.identity((n, len(JOINTS)))
    names = [j[0] for j in JOINTS]
    # alternate knee lifts, 1 s period: left up in the first half second, right in the second
    phase = (t % 1.0) < 0.5
    lift = quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), -1.2)
    rot[phase, names.index("ltibia")] = lift
    rot[~phase, names.index("rtibia")] = lift
    src = tmp_path / "ingest"
    save_motion(make_motion(n, fps, rotations=rot), src)
    out = tmp_path / "out"
    out.mkdir()
    FeaturesStage().run(Inputs(item="x", paths={"x": src}), FeaturesStage.Params(), out)
    fm = load_feature_matrix(out)
    assert fm.data.shape == (n, 69) and fm.columns == column_names()
    assert fm.info["skeleton_family"] == "cmu_asf"
    header = (out / "features.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["frame", "time_s", "support"] and len(header) == 72
    assert (out / "features.png").stat().st_size > 10_000
    rows = (out / "gait_cycles.csv").read_text().splitlines()
    durations = [float(r.split(",")[4]) for r in rows[1:]]
    assert len(durations) >= 4 and np.allclose(durations, 1.0, atol=0.02)
    q = load_feature_matrix(out, "quaternion")
    assert q.data.shape == (n, 8) and q.columns[0] == "ltibia.w"


def test_two_footed_hops_make_no_gait_cycles_but_alternating_steps_do():
    n, fps = 600, 120.0
    t = np.arange(n) / fps
    root = np.tile([0.0, 0.0, GROUND_Z], (n, 1))
    root[(t % 1.0) > 0.6, 2] += 0.3  # both feet leave and land together, once a second
    f = compute_features(make_motion(n, fps, root))
    downs = gait.touch_downs(f.contacts["l"])
    assert np.array_equal(downs, gait.touch_downs(f.contacts["r"])) and len(downs) == 4
    assert f.cycles == []
    every = compute_features(
        make_motion(n, fps, root), gait_params=gait.GaitParams(alternation_phase=0)
    )
    assert len(every.cycles) == 6  # 3 per foot without the alternation rule
    assert np.allclose([c.duration_s for c in every.cycles], 1.0, atol=0.02)
    # the same touch-down times with the feet half a cycle apart are gait
    assert gait._alternates(0, 120, np.array([60]), 0.2)
    assert not gait._alternates(0, 120, np.array([2, 119]), 0.2)
