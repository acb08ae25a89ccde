"""Random-walk synthesis (``mode: random, seconds: 20``) on sets of ordinary clips.

Each set is a handful of whole clips (no segmentation, no labels), as a user would give
them: the shipped Bandai Namco clip, the CMU BVHs, the CMU ASF/AMC recordings, and mixed
sets whose skeletons differ. Per set: whether it succeeded (or the one-line error), the
output length, the adaptive threshold, the clips joined and left out, and the two
smoothness goals: peak transition acceleration over the sources' 99th percentile
(goal <= 1.5) and the root jump beyond the sources' fastest step (goal <= 0.01 m).

    OMP_NUM_THREADS=1 python benchmarks/synthesis_sets.py [--json benchmarks/synthesis_sets.json]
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
CLIPS = {
    "bandai_wave": (ROOT / "datasets/bandai/dataset-2_wave-left-hand_normal_001.bvh", {}),
    "01_01": (CMU / "bvh/01_01.bvh", {"drop_tpose": True}),
    "131_01": (CMU / "bvh/131_01.bvh", {"drop_tpose": True}),
    "131_03": (CMU / "bvh/131_03.bvh", {"drop_tpose": True}),
    "86_01": (CMU / "asf_amc/86_01.amc", {"asf": str(CMU / "asf_amc/86.asf")}),
    "13_30": (CMU / "asf_amc/13_30.amc", {"asf": str(CMU / "asf_amc/86.asf")}),
    "goose": (ROOT / "datasets/loong_retarget/goose-step/goose-step184_Skeleton0.bvh",
              {"drop_tpose": True}),
}  # fmt: skip
SETS = {
    "bandai (1 clip, loops within it)": ["bandai_wave"],
    "CMU BVH 131_01 + 131_03 (walk, hop)": ["131_01", "131_03"],
    "CMU ASF 86_01 + 13_30 (whole recordings)": ["86_01", "13_30"],
    "CMU BVH 01_01 + 131_01 + 131_03 (two skeletons)": ["01_01", "131_01", "131_03"],
    "mixed: bandai + OpenLoong + CMU 131_01 (three skeletons)": ["bandai_wave", "goose", "131_01"],
}


def ingest(work: Path) -> dict[str, Path]:
    from runner.stage import Inputs
    from stages.ingest.stage import IngestStage

    out = {}
    for item, (path, params) in CLIPS.items():
        d = work / "ingest" / item
        d.mkdir(parents=True)
        IngestStage().run(
            Inputs(item=item, paths={item: path}, root=ROOT), IngestStage.Params(**params), d
        )
        out[item] = d
    return out


def run_set(folders: dict[str, Path], items: list[str], work: Path) -> dict:
    import warnings

    from runner.errors import StageError
    from runner.stage import Inputs
    from stages.synthesis.stage import SynthesizeStage

    out = work / "synth" / "_".join(items)
    out.mkdir(parents=True)
    p = SynthesizeStage.Params(mode="random", seconds=20, seed=7, plot=False)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            SynthesizeStage().run(
                Inputs(item="synth", paths={i: folders[i] for i in items}, root=ROOT), p, out
            )
    except StageError as exc:
        return {"ok": False, "error": str(exc)}
    m = json.loads((out / "metrics.json").read_text())
    return {
        "ok": True, "seconds": m["seconds"], "threshold": m["threshold"],
        "threshold_quantile": m["threshold_quantile"], "n_transitions": m["n_transitions"],
        "sources_used": m["sources_used"], "clips_not_joined": m.get("clips_not_joined", []),
        "transition_accel_ratio_max": m["transition_accel_ratio_max"],
        "root_jump_max_m": m["root_jump_max_m"], "notes": [str(w.message) for w in caught],
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "synthesis_sets.json")
    args = ap.parse_args()
    report = {}
    with tempfile.TemporaryDirectory() as tmp:
        folders = ingest(Path(tmp))
        for name, items in SETS.items():
            r = report[name] = {"clips": items, **run_set(folders, items, Path(tmp))}
            if not r["ok"]:
                print(f"{name}: FAILED {r['error']}")
                continue
            print(
                f"{name}: {r['seconds']:.1f} s, {r['n_transitions']} transitions, threshold"
                f" {r['threshold']:.3f} (q {r['threshold_quantile']}), accel ratio max"
                f" {r['transition_accel_ratio_max']:.2f} (goal <= 1.5), root jump"
                f" {100 * r['root_jump_max_m']:.2f} cm (goal <= 1), used {r['sources_used']},"
                f" not joined {r['clips_not_joined']}"
            )
    args.json.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
