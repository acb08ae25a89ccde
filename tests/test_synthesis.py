"""Synthesis: squad / slerp maths, transitions, motion graph, and the stage on CMU data."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from runner.errors import StageError
from runner.stage import Inputs
from stages.motion import load_motion, quat
from stages.synthesis import interpolation as ip
from stages.synthesis import transition as tr

ROOT = Path(__file__).resolve().parents[1]
AMC = ROOT / "datasets/cmu/asf_amc"
WAVE_FILE = "datasets/keyframes/arm_wave_qinglong.yaml"
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])


def _ang_vel(f, t: float, h: float = 1e-5) -> np.ndarray:
    """Body-frame angular velocity of a quaternion curve f(t) by a one-sided difference."""
    return ip.relative_rotvec(f(t), f(t + h)) / h


def test_slerp_has_constant_angular_velocity_between_two_rotations():
    a = quat.from_axis_angle(AXIS, 0.2)
    b = -quat.from_axis_angle(AXIS, 1.4)  # the other hemisphere: same rotation
    t = np.linspace(0, 1, 11)
    q = quat.slerp(a, b, t)
    expected = quat.from_axis_angle(AXIS, 0.2 + 1.2 * t)
    assert np.allclose(quat.angle_between(q, expected), 0.0, atol=1e-7)


def test_squad_through_evenly_spaced_coaxial_keys_is_uniform_rotation():
    angles = 0.1 + 0.35 * np.arange(5)
    keys = quat.from_axis_angle(AXIS, angles)
    keys[[1, 3]] *= -1.0  # hemisphere flips must not matter
    s = ip.squad_aux(keys)
    assert np.allclose(quat.angle_between(s, quat.continuous(keys)), 0.0, atol=1e-7)
    t = np.linspace(0, 4, 41)
    q = ip.squad_spline(keys, t)
    assert np.allclose(
        quat.angle_between(q, quat.from_axis_angle(AXIS, 0.1 + 0.35 * t)), 0.0, atol=1e-7
    )


def test_squad_spline_is_c1_at_inner_keys_and_piecewise_slerp_is_not():
    rng = np.random.default_rng(4)
    keys = quat.exp(rng.normal(scale=0.6, size=(6, 3)))
    spline = lambda t: ip.squad_spline(keys, np.array([t]))[0]  # noqa: E731
    hk = quat.continuous(keys)

    def lerp(t):
        i = min(int(np.floor(t)), len(keys) - 2)
        return quat.slerp(hk[i], hk[i + 1], t - i)

    for i in range(1, 5):
        assert quat.angle_between(spline(float(i)), keys[i]) < 1e-9  # passes through the key
        left, right = _ang_vel(spline, i - 1e-6, 1e-6), _ang_vel(spline, float(i), 1e-6)
        assert np.linalg.norm(left - right) < 1e-4 * np.linalg.norm(right)
        jump = np.linalg.norm(_ang_vel(lerp, i - 1e-6, 1e-6) - _ang_vel(lerp, float(i), 1e-6))
        assert jump > 0.05  # the check can fail: slerp segments kink at the keys


def test_hermite_aux_gives_squad_the_requested_end_velocities():
    rng = np.random.default_rng(1)
    q0, q1 = quat.exp(rng.normal(scale=0.5, size=(2, 3)))
    w0, w1 = rng.normal(scale=0.4, size=(2, 3))
    s0, s1 = ip.hermite_aux(q0, q1, w0, w1)
    f = lambda t: ip.squad(q0, q1, s0, s1, np.asarray(t))  # noqa: E731
    assert np.allclose(_ang_vel(f, 0.0, 1e-6), w0, atol=1e-4)
    assert np.allclose(_ang_vel(f, 1.0 - 1e-6, 1e-6), w1, atol=1e-4)
    # the seed's s_i is the special case of central-difference velocities
    keys = quat.exp(rng.normal(scale=0.5, size=(3, 3)))
    w = 0.5 * (ip.relative_rotvec(keys[1], keys[2]) - ip.relative_rotvec(keys[1], keys[0]))
    s_seed = ip.squad_aux(keys)[1]
    s_h, _ = ip.hermite_aux(keys[1], keys[2], w, w)
    assert quat.angle_between(s_seed, s_h) < 1e-9


def test_alignment_puts_b_onto_a_heading_and_ground_position():
    qa = quat.multiply(tr.yaw_quat(1.1), quat.from_axis_angle(np.array([1.0, 0, 0]), 0.2))
    qb = quat.multiply(tr.yaw_quat(-2.0), quat.from_axis_angle(np.array([1.0, 0, 0]), 0.2))
    pa, pb = np.array([1.0, 2.0, 0.9]), np.array([-3.0, 0.5, 1.0])
    place = tr.align(pa, qa, pb, qb)
    p, q = tr.apply(place, pb[None], qb[None])
    assert np.allclose(p[0], [1.0, 2.0, 1.0])  # x-y of A, height of B
    assert quat.angle_between(q[0], qa) < 1e-9


def test_foot_lock_pins_a_foot_that_supports_in_both_streams():
    w = 10
    feet = np.zeros((w, 2, 2))
    feet[:, 0, 0] = np.linspace(0, 0.05, w)  # left foot slides 5 cm during the blend
    feet[:, 1, 1] = np.linspace(0, 0.3, w)  # right foot swings
    stance = np.zeros((w, 2), bool)
    stance[:, 0] = True
    off = tr.foot_lock_offsets(feet, stance)
    assert np.allclose(feet[:, 0] + off, feet[0, 0], atol=1e-12)


# --- data fixtures -------------------------------------------------------------------


@pytest.fixture(scope="module")
def cmu(tmp_path_factory):
    """86_01 and 13_30 ingested (one skeleton, 86.asf) and segmented by the real stages."""
    from stages.features.stage import FeaturesStage
    from stages.ingest.stage import IngestStage
    from stages.segment.stage import SegmentStage

    base = tmp_path_factory.mktemp("cmu")
    ing, seg = {}, {}
    for item in ("86_01", "13_30"):
        d = {k: base / k / item for k in ("ingest", "features", "segment")}
        for p in d.values():
            p.mkdir(parents=True)
        IngestStage().run(
            Inputs(item, {item: AMC / f"{item}.amc"}, root=ROOT),
            IngestStage.Params(asf=str(AMC / "86.asf")), d["ingest"],
        )  # fmt: skip
        FeaturesStage().run(
            Inputs(item, {item: d["ingest"]}), FeaturesStage.Params(plot=False), d["features"]
        )
        SegmentStage().run(
            Inputs(item, {item: d["features"]}),
            SegmentStage.Params(T=240, k=120, plot=False),
            d["segment"],
        )
        ing[item], seg[item] = d["ingest"], d["segment"]
    return ing, seg


def _run(cmu, tmp_path: Path, **params) -> tuple[Path, dict]:
    from stages.synthesis.stage import SynthesizeStage

    ing, seg = cmu
    out = tmp_path / "out"
    out.mkdir()
    SynthesizeStage().run(
        Inputs("synth", dict(ing), side={"segments": dict(seg)}, root=ROOT),
        SynthesizeStage.Params(**params), out,
    )  # fmt: skip
    return out, json.loads((out / "metrics.json").read_text())


def _rows(out: Path) -> list[dict]:
    with open(out / "sources.csv") as fh:
        return [
            {k: (v if k == "source_item" else int(v)) for k, v in r.items()}
            for r in csv.DictReader(fh)
        ]


def test_random_walk_meets_the_smoothness_goal_on_cmu(cmu, tmp_path):
    out, m = _run(cmu, tmp_path, mode="random", seconds=40, seed=3)
    assert m["n_transitions"] >= 2
    assert m["transition_accel_ratio_max"] <= 1.5
    assert m["root_jump_max_m"] < 0.01 and m["feet_jump_max_m"] < 0.01
    motion = load_motion(out)
    assert motion.n_frames == round(40 * 120)
    rows = _rows(out)
    assert rows[0]["out_start"] == 0 and rows[-1]["out_end"] == motion.n_frames - 1
    windows = {t["out_start"]: t["n_frames"] for t in m["transitions"]}
    src = {i: load_motion(p) for i, p in cmu[0].items()}
    for prev, row in zip([None, *rows], rows):
        assert row["out_end"] - row["out_start"] == row["src_end"] - row["src_start"]
        if prev is not None:
            assert row["out_start"] == prev["out_end"] + 1
        # outside blend windows every non-root joint is the source's own rotation
        skip = windows.get(row["out_start"], 0)
        o = np.arange(row["out_start"] + skip, row["out_end"] + 1)
        s = np.arange(row["src_start"] + skip, row["src_end"] + 1)
        a, b = motion.rotations[o, 1:], src[row["source_item"]].rotations[s, 1:]
        assert np.minimum(np.abs(a - b), np.abs(a + b)).max() < 1e-12  # same up to the sign
    assert (out / "transitions.png").stat().st_size > 10_000


def test_sequence_by_behaviour_labels(cmu, tmp_path):
    out, m = _run(cmu, tmp_path, mode="sequence", sequence=["punch", "Squat", "86_01:seg2"],
                  labels="datasets/cmu/labels.csv")  # fmt: skip
    rows = _rows(out)
    assert [r["source_item"] for r in rows] == ["86_01", "13_30", "86_01"]
    # the punch node overlaps the labelled punch (AMC frames 1981-2500 / 4066-4579 -> 0-based -1)
    assert rows[0]["src_start"] >= 1980 - 200 and rows[0]["src_end"] <= 4578
    assert 1379 <= rows[1]["src_start"] <= rows[1]["src_end"] <= 1939 + 60  # 13_30's Squat segment
    assert m["n_transitions"] == 2 and m["root_jump_max_m"] < 0.01


def test_blending_two_copies_of_a_clip_yields_the_clip(cmu):
    from stages.synthesis.assemble import assemble
    from stages.synthesis.graph import Edge, Node
    from stages.synthesis.plan import Visit

    m = load_motion(cmu[0]["13_30"])
    motions = {"a": m, "b": m}
    na, nb = (
        Node(0, "a", 0, m.n_frames - 1, "clip", ""),
        Node(1, "b", 0, m.n_frames - 1, "clip", ""),
    )
    a = 1200
    visits = [Visit(na, 0, a, None), Visit(nb, a, m.n_frames, Edge(0, 1, a, a, 0.0, False))]
    out = assemble(motions, visits, 96, "slerp", ["a", "b"])
    assert len(out.windows) == 1
    assert np.abs(out.root_pos - m.root_pos).max() < 1e-9
    assert quat.angle_between(out.rotations, m.rotations).max() < 1e-6


def test_dead_ends_are_pruned():
    from stages.synthesis.graph import Edge, Node, largest_strong_component

    nodes = [Node(i, "x", 100 * i, 100 * i + 99, f"seg{i}", "") for i in range(4)]
    e = lambda a, b: Edge(a, b, 0, 0, 0.1, False)  # noqa: E731
    kept, edges = largest_strong_component(nodes, [e(0, 1), e(1, 0), e(1, 2), e(3, 0)])
    assert [n.id for n in kept] == [0, 1]  # 2 is a dead end, 3 cannot be reached
    assert {(x.src, x.dst) for x in edges} == {(0, 1), (1, 0)}


def test_bad_inputs_name_the_fix(cmu, tmp_path):
    from stages.synthesis.stage import SynthesizeStage

    with pytest.raises(StageError, match="matches no clip or node"):
        _run(cmu, tmp_path, mode="sequence", sequence=["moonwalk"])
    with pytest.raises(StageError, match="side_inputs: {motion"):
        SynthesizeStage().run(Inputs("s", dict(cmu[1])), SynthesizeStage.Params(), tmp_path)
    with pytest.raises(ValueError, match="non-empty"):
        SynthesizeStage.Params(mode="sequence")


def test_runner_pipeline_end_to_end(tmp_path: Path):
    """datasets -> ingest -> features -> segment, synthesize with side inputs, keyframes."""
    import subprocess
    import sys

    (tmp_path / "pipeline.yaml").write_text(
        "datasets:\n"
        f"  amc: {{path: '{AMC}/*.amc'}}\n"
        "stages:\n"
        f"  ingest: {{uses: ingest, input: amc, params: {{asf: {AMC}/86.asf}}}}\n"
        "  features: {uses: features, input: ingest, params: {plot: false}}\n"
        "  segment: {uses: segment, input: features, params: {T: 240, k: 120, plot: false}}\n"
        "  synth: {uses: synthesize, input: ingest, side_inputs: {segments: segment},"
        " params: {seconds: 10, seed: 1}}\n"
        "  wave: {uses: synthesize, input: segment, side_inputs: {motion: ingest},"
        " params: {name: seq, mode: sequence, sequence: ['86_01:seg3', '13_30:seg2'], plot: false}}\n"
        f"  arm: {{uses: keyframes, params: {{file: {ROOT / WAVE_FILE}, plot: false}}}}\n"
    )
    cmd = [sys.executable, "-c", "from runner.cli import main; main()", "run", "pipeline.yaml"]
    run = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    out = tmp_path / "outputs"
    m = json.loads((out / "synth/synth/metrics.json").read_text())
    assert 1200 <= load_motion(out / "synth/synth").n_frames < 1200 + 96  # never ends mid-blend
    assert m["transition_accel_ratio_max"] <= 1.5 and m["root_jump_max_m"] < 0.01
    rows = _rows(out / "wave/seq")
    assert [r["source_item"] for r in rows] == ["86_01", "13_30"]
    assert (out / "arm/arm_wave_qinglong/trajectory.npz").exists()


# --- motion graphs over any set of clips ----------------------------------------------


@pytest.fixture(scope="module")
def ordinary(tmp_path_factory):
    """Whole clips as a user gives them: CMU walk and hop (one skeleton), the Bandai wave."""
    from stages.ingest.stage import IngestStage

    base = tmp_path_factory.mktemp("ordinary")
    files = {
        "131_01": (ROOT / "datasets/cmu/bvh/131_01.bvh", {"drop_tpose": True}),
        "131_03": (ROOT / "datasets/cmu/bvh/131_03.bvh", {"drop_tpose": True}),
        "bandai": (ROOT / "datasets/bandai/dataset-2_wave-left-hand_normal_001.bvh", {}),
    }
    out = {}
    for item, (path, params) in files.items():
        d = base / item
        d.mkdir()
        IngestStage().run(Inputs(item, {item: path}, root=ROOT), IngestStage.Params(**params), d)
        out[item] = d
    return out


def _random(paths: dict[str, Path], tmp_path: Path, **params) -> dict:
    from stages.synthesis.stage import SynthesizeStage

    SynthesizeStage().run(
        Inputs("synth", paths, root=ROOT),
        SynthesizeStage.Params(mode="random", seconds=20, seed=7, plot=False, **params),
        tmp_path,
    )
    return json.loads((tmp_path / "metrics.json").read_text())


def test_random_walk_over_ordinary_clips_of_two_skeletons(ordinary, tmp_path):
    """CMU walk + hop + the Bandai wave: the two CMU clips are joined (adaptive threshold,
    transitions within and between clips), the Bandai clip of another skeleton is named."""
    with pytest.warns(UserWarning, match="clips not joined to the graph: bandai"):
        m = _random(ordinary, tmp_path)
    assert m["seconds"] == pytest.approx(20.0, abs=0.05)
    assert set(m["sources_used"]) == {"131_01", "131_03"}
    assert m["clips_not_joined"] == ["bandai"]
    assert m["threshold_quantile"] is not None and m["n_candidate_transitions"] > 10
    assert m["transition_accel_ratio_max"] <= 1.5 and m["root_jump_max_m"] <= 0.01
    assert load_motion(tmp_path).n_frames == round(20 * 120)


def test_one_clip_loops_through_its_own_transitions(ordinary, tmp_path):
    m = _random({"bandai": ordinary["bandai"]}, tmp_path)
    assert m["n_transitions"] >= 2 and {t["from"] for t in m["transitions"]} == {"bandai"}
    assert m["transition_accel_ratio_max"] <= 1.5 and m["root_jump_max_m"] <= 0.01


def test_clips_that_cannot_be_joined_are_named(ordinary, tmp_path):
    """An absolute threshold below every candidate: the error names the clips and the fix."""
    with pytest.raises(StageError, match=r"clips 131_01, 131_03 could not be joined into a cycle"):
        _random({k: ordinary[k] for k in ("131_01", "131_03")}, tmp_path, threshold=1e-6)
