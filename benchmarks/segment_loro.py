"""Leave-one-recording-out evaluation of the segmentation threshold (docs/segmentation.md).

For each labelled recording, the detector's threshold value is chosen on the *other*
labelled recordings (the grid value with the best pooled F1 of cut precision and recall;
among equal F1 the middle of the tied values, i.e. the centre of the plateau) and scored
on the held-out one: cut precision / recall at +-0.5 s (one-to-one) and the ACA-style
frame accuracy (Hungarian-matched segments). A second pass chooses the windows too
(quantile x window_s x model_s) the same way. The same is done for the fixed-ratio
detector and for the raw-quaternion baseline features, in the same run. The unlabelled
shipped clips' cut counts at the defaults are printed as a sanity check.

    OMP_NUM_THREADS=1 python benchmarks/segment_loro.py [--json benchmarks/segment_loro.json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT / "datasets" / "cmu"
LABELLED = {"86_01": CMU / "asf_amc" / "86_01.amc", "13_30": CMU / "asf_amc" / "13_30.amc"}
UNLABELLED = {
    "01_01": CMU / "bvh" / "01_01.bvh",
    "131_01": CMU / "bvh" / "131_01.bvh",
    "131_03": CMU / "bvh" / "131_03.bvh",
    "bandai_wave": ROOT / "datasets/bandai/dataset-2_wave-left-hand_normal_001.bvh",
}
GRIDS = {  # threshold mode -> the values tried
    "chi2": [0.99, 0.999, 0.9999, 0.99999, 0.999999],
    "ratio": [1.5, 1.75, 2.0, 2.5, 3.0],
}
TOLERANCE_S = 0.5


def features(items: dict[str, Path], work: Path) -> dict[str, Path]:
    """Ingest + features of each file, as the default pipeline does; item -> folder."""
    from runner.stage import Inputs
    from stages.features.stage import FeaturesStage
    from stages.ingest.stage import IngestStage

    out = {}
    for item, path in items.items():
        ing, feat = work / "ingest" / item, work / "features" / item
        ing.mkdir(parents=True)
        feat.mkdir(parents=True)
        params = {"asf": str(CMU / "asf_amc" / "86.asf")} if path.suffix == ".amc" else {}
        if path.suffix == ".bvh" and "bandai" not in item:
            params["drop_tpose"] = True
        IngestStage().run(
            Inputs(item=item, paths={item: path}, root=ROOT), IngestStage.Params(**params), ing
        )
        FeaturesStage().run(
            Inputs(item=item, paths={item: ing}, root=ROOT), FeaturesStage.Params(plot=False), feat
        )
        out[item] = feat
    return out


def score(folder: Path, kind: str, params, labels) -> dict:
    """Cuts of one clip and, when labelled, A / Q / M and the frame accuracy."""
    from stages.feature_matrix import load_feature_matrix
    from stages.segment.run import segment_matrix
    from stages.segment.sweep import labelled_clip, score_setting

    fm = load_feature_matrix(folder, kind)
    item = folder.name
    if item not in labels:
        cuts = [c / fm.fps for c in segment_matrix(fm, params).cuts]
        return {"cuts_s": [round(c, 3) for c in cuts], "seconds": len(fm.data) / fm.fps}
    res = score_setting({item: labelled_clip(fm, labels[item], 120.0, None)}, params, TOLERANCE_S)
    return {"A": res.A, "Q": res.Q, "M": res.M, "accuracy": res.frame_accuracy}


def f1(rows: list[dict]) -> float:
    a, q, m = (sum(r[k] for r in rows) for k in "AQM")
    p, r = (a / q if q else 0.0), (a / m if m else 1.0)
    return 2 * p * r / (p + r) if p + r else 0.0


def choose(values: list, results: dict, index: dict | None = None):
    """Best pooled F1; among ties the one with the most tied grid neighbours (the inside of
    the plateau; first in grid order on equal counts). ``index``: value -> grid position
    tuple (default: the position in ``values``)."""
    index = index or {v: (k,) for k, v in enumerate(values)}
    best = max(f1(results[v]) for v in values)
    tied = [v for v in values if f1(results[v]) >= best - 1e-12]

    def neighbours(v) -> int:
        return sum(max(abs(a - b) for a, b in zip(index[v], index[u])) == 1 for u in tied)

    return max(tied, key=neighbours)


WINDOW_GRID = {"window_s": [1.5, 2.0, 2.5], "model_s": [0.75, 1.0, 1.25]}


def windows_loro(folders: dict[str, Path], labels) -> list[dict]:
    """Leave-one-recording-out over quantile x window_s x model_s (69-dim, chi2 rule)."""
    import itertools

    from stages.segment.params import SegmentParams

    axes = [GRIDS["chi2"], WINDOW_GRID["window_s"], WINDOW_GRID["model_s"]]
    grid = list(itertools.product(*axes))
    index = {g: tuple(ax.index(v) for ax, v in zip(axes, g)) for g in grid}
    res = {
        g: {i: score(folders[i], "spatiotemporal", SegmentParams(
                quantile=g[0], window_s=g[1], model_s=g[2], plot=False), labels)
            for i in LABELLED}
        for g in grid
    }  # fmt: skip
    out = []
    print("\nquantile x window_s x model_s, chosen on the other recording:")
    for held in LABELLED:
        train = [i for i in LABELLED if i != held]
        g = choose(grid, {k: [res[k][i] for i in train] for k in grid}, index)
        r = res[g][held]
        p, rc = (r["A"] / r["Q"] if r["Q"] else 0.0), r["A"] / r["M"]
        perfect = sum(f1([res[k][i] for i in train]) == 1.0 for k in grid)
        print(
            f"  held out {held}: quantile {g[0]:g}, window {g[1]} s, model {g[2]} s"
            f" (P = R = 1 on the other at {perfect} of {len(grid)} settings) ->"
            f" {r['A']}/{r['Q']}/{r['M']}  P {p:.3f}  R {rc:.3f}  acc {r['accuracy']:.3f}"
        )
        out.append({
            "held_out": held, "quantile": g[0], "window_s": g[1], "model_s": g[2],
            "A": r["A"], "Q": r["Q"], "M": r["M"], "precision": p, "recall": rc,
            "frame_accuracy": r["accuracy"], "perfect_on_training": perfect,
            "grid": {f"{k[0]:g},{k[1]},{k[2]}": res[k] for k in grid},
        })  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "segment_loro.json")
    args = ap.parse_args()
    from stages.labels import read_labels
    from stages.segment.params import SegmentParams

    labels = read_labels(CMU / "labels.csv")
    report: dict = {"tolerance_s": TOLERANCE_S, "loro": [], "unlabelled": {}}
    with tempfile.TemporaryDirectory() as tmp:
        folders = features({**LABELLED, **UNLABELLED}, Path(tmp))
        print(
            f"{'features':15s} {'mode':6s} {'held out':8s} {'chosen':>9s}  A/Q/M    P      R      acc"
        )
        for kind in ("spatiotemporal", "quaternion"):
            for mode, grid in GRIDS.items():
                key = {"chi2": "quantile", "ratio": "R_ratio"}[mode]
                res = {
                    v: {
                        i: score(folders[i], kind, SegmentParams(
                            features=kind, threshold=mode, plot=False, **{key: v}), labels)
                        for i in LABELLED
                    }
                    for v in grid
                }  # fmt: skip
                for held in LABELLED:
                    train = [i for i in LABELLED if i != held]
                    v = choose(grid, {g: [res[g][i] for i in train] for g in grid})
                    r = res[v][held]
                    p = r["A"] / r["Q"] if r["Q"] else 0.0
                    rc = r["A"] / r["M"]
                    print(
                        f"{kind:15s} {mode:6s} {held:8s} {v:9g}  {r['A']}/{r['Q']}/{r['M']}"
                        f"  {p:.3f}  {rc:.3f}  {r['accuracy']:.3f}"
                    )
                    report["loro"].append({
                        "features": kind, "mode": mode, "held_out": held, "trained_on": train,
                        "chosen": v, "A": r["A"], "Q": r["Q"], "M": r["M"], "precision": p,
                        "recall": rc, "frame_accuracy": r["accuracy"],
                        "grid": {str(g): {i: res[g][i] for i in LABELLED} for g in grid},
                    })  # fmt: skip
        report["windows"] = windows_loro(folders, labels)
        d = SegmentParams(plot=False)
        print(f"\nunlabelled clips at the defaults (threshold {d.threshold}, "
              f"quantile {d.quantile}, window {d.window_s} s, model {d.model_s} s):")  # fmt: skip
        for item in UNLABELLED:
            r = score(folders[item], "spatiotemporal", d, labels)
            report["unlabelled"][item] = r
            print(f"  {item:12s} {r['seconds']:6.1f} s  {len(r['cuts_s'])} cuts  {r['cuts_s']}")
    args.json.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
