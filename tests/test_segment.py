"""Segmentation: PPCA maths, synthetic change points, matching, and the real CMU labels."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from runner.errors import StageError
from runner.stage import Inputs
from stages.feature_matrix import FeatureMatrix
from stages.labels import match_cuts, read_labels, source_frame_of_first, true_cuts_s
from stages.segment.barbic import PeakTracker, merge_cuts, segment_both, segment_ppca
from stages.segment.params import SegmentParams
from stages.segment.ppca import RunningStats, ppca_precision, window_mahalanobis
from stages.segment.run import segment_matrix, segments_table

ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT / "datasets/cmu"
RECOMMENDED: dict = {}  # the defaults: chi2 quantile 0.9999, 2 s window, 1 s first model


def test_ppca_precision_is_the_inverse_of_the_tipping_bishop_covariance():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 6)) @ rng.normal(size=(6, 6))
    cov = np.cov(x.T)
    prec, s = ppca_precision(cov, 0.9)
    lam, vec = np.linalg.eigh(cov)
    lam, vec = lam[::-1], vec[:, ::-1]
    assert s == int(np.searchsorted(np.cumsum(lam) / lam.sum(), 0.9, side="right") + 1)
    sigma2 = lam[s:].mean()
    c = vec[:, :s] @ np.diag(lam[:s] - sigma2) @ vec[:, :s].T + sigma2 * np.eye(6)
    assert np.allclose(prec @ c, np.eye(6), atol=1e-9)


def test_window_mahalanobis_from_running_sums_equals_direct_sum():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(300, 5))
    win = RunningStats(5)
    win.add(x[:200])
    win.add(x[:50], sign=-1)  # slide: frames 50..199
    mu = rng.normal(size=5)
    a = rng.normal(size=(5, 5))
    prec = a @ a.T + np.eye(5)
    y = x[50:200] - mu
    direct = np.einsum("ij,jk,ik->i", y, prec, y).mean()
    assert window_mahalanobis(win, mu, prec) == pytest.approx(direct, rel=1e-10)
    assert np.allclose(win.covariance(), np.cov(x[50:200].T))


def synthetic_behaviours(seed: int = 0) -> tuple[np.ndarray, list[int]]:
    """Three 'behaviours' of 8 s, 6 s, 7 s at 120 fps: different periodic patterns."""
    rng = np.random.default_rng(seed)
    fps, parts, out, cuts = 120.0, [(8, 1.0, 0), (6, 2.3, 3), (7, 0.6, 6)], [], []
    for dur, hz, shift in parts:
        t = np.arange(int(dur * fps)) / fps
        x = np.zeros((len(t), 10))
        x[:, shift : shift + 3] = np.column_stack(
            [np.sin(2 * np.pi * hz * t), np.cos(2 * np.pi * hz * t), np.sin(4 * np.pi * hz * t)]
        )
        out.append(x + 0.05 * rng.normal(size=x.shape))
        cuts.append(cuts[-1] + len(t) if cuts else len(t))
    return np.concatenate(out), cuts[:-1]


def test_synthetic_transitions_found_within_half_a_second_and_scale_free():
    x, truth = synthetic_behaviours()
    p = SegmentParams(plot=False, **RECOMMENDED)
    seg = segment_matrix(FeatureMatrix(120.0, x, [], {}), p)
    m = match_cuts([c / 120 for c in seg.cuts], [c / 120 for c in truth], 0.5)
    assert (m.correct, m.detected) == (2, 2), seg.cuts
    scaled = x * np.logspace(-3, 3, 10) + 1e4  # any units, any offsets
    seg2 = segment_matrix(FeatureMatrix(120.0, scaled, [], {}), p)
    assert seg2.cuts == seg.cuts
    # the seed's absolute R depends on the scale of H: raw features, R = 60000 finds nothing here
    raw = segment_matrix(
        FeatureMatrix(120.0, x, [], {}),
        SegmentParams(plot=False, threshold="absolute", standardize=False),
    )
    assert raw.cuts == []


def test_backward_pass_cuts_a_short_first_behaviour_the_forward_pass_cannot():
    x, truth = synthetic_behaviours()
    x = x[960 - 216 :]  # the first behaviour lasts 1.8 s (< k + T = 3 s): forward is blind
    cut = 216
    fwd, _ = segment_ppca(x, 0.9, 240, 120, 10, 2.0)
    assert all(abs(c - cut) > 60 for c in fwd)
    res = segment_both(x, 0.9, 240, 120, 10, 2.0)
    assert any(abs(c - cut) <= 60 for c in res.backward)
    m = match_cuts([c / 120 for c in res.cuts], [cut / 120, (truth[1] - 744) / 120], 0.5)
    assert (m.correct, m.detected) == (2, 2), res
    # the reversed trace is in forward frame indices: its model starts at the clip's end
    assert res.backward_trace.start[0] == len(x)


def test_merge_pairs_within_half_a_window_keeps_singles_and_a_minimum_gap():
    # 100 / 130 pair (kept at the forward 100); 400 only forward; 700 only backward;
    # 760 (backward) is within min_gap 120 of the kept 700 single and is dropped
    cuts, both = merge_cuts([100, 400], [130, 700, 760], pair_distance=120, min_gap=120)
    assert cuts == [100, 400, 700] and both == [100]
    # one to one: two forward cuts near one backward cut pair once, the closest
    cuts, both = merge_cuts([100, 190], [180], pair_distance=120, min_gap=50)
    assert both == [190] and cuts == [100, 190]


def test_peak_confirmed_when_h_falls_straight_below_the_old_valley():
    def first_cut(hs, r=2.0, mode="ratio"):
        t = PeakTracker(r, mode)
        return next((c for k, h in enumerate(hs) if (c := t.update(k, h)) is not None), None)

    # valley 10, peak 30 at k 2, then a drop to 5: below the old valley, a clear fall
    assert first_cut([10, 20, 30, 5]) == 2
    assert first_cut([10, 20, 30, 16]) is None  # 30 / 16 < 2: not fallen enough
    assert first_cut([10, 20, 30, 15]) == 2
    assert first_cut([10, 18, 19, 5]) is None  # never rose by 2 x: the valley moves to 5
    assert first_cut([10, 5, 30, 14], mode="absolute", r=15.0) == 2
    # scale-free: multiplying H leaves the ratio decision unchanged
    assert first_cut([1e6 * v for v in (10, 20, 30, 5)]) == 2


def test_frame_counts_are_durations_at_other_fps():
    x, _ = synthetic_behaviours()
    seg = segment_matrix(
        FeatureMatrix(60.0, x[::2], [], {}), SegmentParams(plot=False, **RECOMMENDED)
    )
    assert seg.frames == {"T": 120, "k": 60, "l": 5}


def test_seed_frame_counts_override_the_seconds():
    p = SegmentParams(plot=False, T=300, k=300, l=10)
    assert p.frames(120.0) == {"T": 300, "k": 300, "l": 10}
    assert p.frames(30.0) == {"T": 75, "k": 75, "l": 2}  # 2.5 s, 2.5 s, 1/12 s at 30 fps


def test_chi2_threshold_follows_the_dimension():
    """R = chi2.ppf(q, D) / D: a tighter distribution (more dims) gives a lower ratio."""
    from scipy.stats import chi2

    from stages.segment.barbic import chi2_ratio

    assert chi2_ratio(0.9999, 49) == pytest.approx(chi2.ppf(0.9999, 49) / 49)
    assert chi2_ratio(0.9999, 200) < chi2_ratio(0.9999, 49) < chi2_ratio(0.9999, 10)
    assert chi2_ratio(0.999, 49) < chi2_ratio(0.9999, 49)
    # H of frames the PPCA model describes sits at the mean of chi2(D), D: ratio ~ 1
    rng = np.random.default_rng(2)
    x = rng.normal(size=(20000, 12)) * np.r_[10.0, 8.0, 6.0, np.ones(9)]
    stats = RunningStats(12)
    stats.add(x)
    prec, _ = ppca_precision(stats.covariance(), 0.5)
    assert window_mahalanobis(stats, stats.mean(), prec) / 12 == pytest.approx(1.0, abs=0.02)


def test_frame_accuracy_matches_segments_one_to_one():
    from stages.labels import detected_accuracy, frame_accuracy, segment_spans

    truth = [(0.0, 4.0), (4.0, 10.0)]
    assert detected_accuracy([4.0], truth) == 1.0
    assert detected_accuracy([5.0], truth) == pytest.approx(9.0 / 10.0)  # 1 s on the wrong side
    assert detected_accuracy([], truth) == pytest.approx(6.0 / 10.0)  # one segment: the longer
    # an extra cut splits a true segment: only its larger piece can match
    assert detected_accuracy([4.0, 6.0], truth) == pytest.approx(8.0 / 10.0)
    assert segment_spans([4.0, 12.0], 0.0, 10.0) == truth
    # one-to-one: two detected segments cannot both claim the same true one
    assert frame_accuracy([(0.0, 5.0), (5.0, 10.0)], [(0.0, 10.0)]) == 0.5


def test_segments_table_covers_clip_without_gaps():
    rows = segments_table([100, 250], 400)
    assert rows == [(0, 99), (100, 249), (250, 399)]
    assert segments_table([], 5) == [(0, 4)]


def test_matching_is_one_to_one_within_tolerance():
    m = match_cuts([9.7, 10.0, 10.3, 20.6], [10.0, 20.0], 0.5)
    assert (m.correct, m.detected, m.manual) == (1, 4, 2)
    assert m.pairs == [(10.0, 10.0)]
    # a detection between two truths is used once, leaving the better pairing
    m = match_cuts([1.0, 1.4], [0.9, 1.8], 0.5)
    assert m.correct == 2 and m.pairs == [(1.0, 0.9), (1.4, 1.8)]
    assert match_cuts([], [1.0], 0.5).recall == 0.0


def test_labels_file_and_frame_numbering(tmp_path: Path):
    labels = read_labels(CMU / "labels.csv")
    assert len(labels["86_01"]) == 7 and len(labels["13_30"]) == 5
    # AMC: motion frame 0 is AMC frame 1; the jump starts at AMC frame 551 = motion frame 550
    first = source_frame_of_first({"frame_range": [0, 4579], "first_frame_number": 1})
    assert first == 1
    assert true_cuts_s(labels["86_01"], 120.0, first)[0] == pytest.approx(550 / 120)
    # cgspeed BVH with its T-pose kept: file frame k is AMC frame k
    assert source_frame_of_first({"frame_range": [0, 4580]}) == 0
    bad = tmp_path / "bad.csv"
    bad.write_text("file,start,end,label\n")
    with pytest.raises(StageError, match="bad.csv:1: header"):
        read_labels(bad)


@pytest.fixture(scope="module")
def cmu_features(tmp_path_factory) -> dict[str, Path]:
    """86_01 and 13_30 ingested from ASF/AMC and run through the features stage."""
    from stages.features.stage import FeaturesStage
    from stages.ingest.asf_amc import read_amc, read_asf
    from stages.motion import save_motion

    base = tmp_path_factory.mktemp("cmu")
    asf = read_asf(CMU / "asf_amc/86.asf")
    out = {}
    for item in ("86_01", "13_30"):
        save_motion(read_amc(CMU / f"asf_amc/{item}.amc", asf), base / "ingest" / item)
        (base / "features" / item).mkdir(parents=True)
        FeaturesStage().run(
            Inputs(item=item, paths={item: base / "ingest" / item}),
            FeaturesStage.Params(plot=False), base / "features" / item,
        )  # fmt: skip
        out[item] = base / "features" / item
    return out


def _segment_and_score(cmu_features: dict[str, Path], tmp: Path, **params) -> dict:
    from stages.score.stage import ScoreSegmentsStage
    from stages.segment.stage import SegmentStage

    segs = {}
    for item, folder in cmu_features.items():
        out = tmp / item
        out.mkdir(parents=True)
        p = SegmentStage.Params(labels=str(CMU / "labels.csv"), **params)
        SegmentStage().run(Inputs(item=item, paths={item: folder}), p, out)
        segs[item] = out
    score_dir = tmp / "score"
    score_dir.mkdir()
    ScoreSegmentsStage().run(
        Inputs(item="scores", paths=segs), ScoreSegmentsStage.Params(labels=str(CMU / "labels.csv")),
        score_dir,
    )  # fmt: skip
    return {"segs": segs, "report": json.loads((score_dir / "scores.json").read_text())}


def test_cmu_recordings_precision_recall_beat_quaternion_baseline(cmu_features, tmp_path: Path):
    ours = _segment_and_score(cmu_features, tmp_path / "st", **RECOMMENDED)
    base = _segment_and_score(cmu_features, tmp_path / "q", features="quaternion", **RECOMMENDED)
    po, pb = ours["report"]["pooled"], base["report"]["pooled"]
    assert po["M"] == 10
    for item in ("86_01", "13_30"):  # each recording on its own, not only pooled
        r = ours["report"]["items"][item]
        assert r["precision"] >= 0.9 and r["recall"] >= 0.9, (item, r)
    assert po["precision"] > pb["precision"] and po["recall"] > pb["recall"], (po, pb)
    assert po["frame_accuracy"] >= 0.9 and po["frame_accuracy"] > pb["frame_accuracy"], (po, pb)
    # the seed's single forward pass is kept: it misses 13_30's cut at 1.8 s (k + T = 3 s)
    fwd = _segment_and_score(cmu_features, tmp_path / "fwd", direction="forward", **RECOMMENDED)
    r = fwd["report"]["items"]["13_30"]
    assert (r["A"], r["Q"], r["M"]) == (3, 3, 4)
    # segments.csv contract: 0-based inclusive, contiguous, covering every frame
    for folder in ours["segs"].values():
        lines = (folder / "segments.csv").read_text().splitlines()
        assert lines[0] == "start_frame,end_frame,label"
        rows = [tuple(int(v) for v in ln.split(",")[:2]) for ln in lines[1:]]
        n = json.loads((folder / "segment.json").read_text())["n_frames"]
        assert rows[0][0] == 0 and rows[-1][1] == n - 1
        assert all(b[0] == a[1] + 1 for a, b in zip(rows, rows[1:]))
        assert (folder / "segment.png").stat().st_size > 5_000


def test_sweep_writes_the_seed_table3(cmu_features, tmp_path: Path):
    from stages.segment.sweep import SegmentSweepStage

    p = SegmentSweepStage.Params(
        labels=str(CMU / "labels.csv"), R_values=[2.0], tau_values=[0.9], T_values=[240],
        k_values=[120], segment=SegmentParams(plot=False, threshold="ratio"),
    )  # fmt: skip
    SegmentSweepStage().run(Inputs(item="sweep", paths=cmu_features), p, tmp_path)
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    head = "features,direction,threshold,R,tau,T,k,l,A,Q,M,precision,recall"
    assert rows[0] == head + ",worst_precision,worst_recall,frame_accuracy"
    assert rows[1].startswith("spatiotemporal,both,ratio,2,0.9,240,120,10,10,10,10" + ",1.0000" * 4)
    assert float(rows[1].rsplit(",", 1)[1]) > 0.95


def test_segment_stage_rejects_a_folder_without_features(tmp_path: Path):
    from stages.segment.stage import SegmentStage

    with pytest.raises(StageError, match="no features.npz"):
        SegmentStage().run(Inputs(item="x", paths={"x": tmp_path}), SegmentStage.Params(), tmp_path)


@pytest.mark.slow
def test_runner_pipeline_end_to_end(tmp_path: Path):
    """ingest -> features -> segment -> score_segments through `runner run`."""
    import subprocess
    import sys

    amc = CMU / "asf_amc"
    (tmp_path / "pipeline.yaml").write_text(
        "datasets:\n"
        f"  amc: {{path: {amc}/13_30.amc}}\n"
        "stages:\n"
        f"  ingest: {{uses: ingest, input: amc, params: {{asf: {amc}/86.asf}}}}\n"
        "  features: {uses: features, input: ingest}\n"
        "  segment: {uses: segment, input: features, params: {T: 240, k: 120}}\n"
        f"  score: {{uses: score_segments, input: segment, params: {{labels: {CMU}/labels.csv}}}}\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", "from runner.cli import main; main()", "run", "pipeline.yaml"], cwd=tmp_path,
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    scores = (tmp_path / "outputs/score/scores/scores.csv").read_text().splitlines()
    assert scores[1] == "13_30,4,4,4,1.0000,1.0000"
