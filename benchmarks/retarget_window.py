"""Window length of the retarget NLP, chosen on the shipped clips longer than one window.

The shipped clips 01_01 (688 output frames) and 86_01 (1145) are retargeted onto both
robots with windows of 150, 200 and 300 frames (overlap 30), twice; the table gives the
median output frames per CPU-second, convergence, keypoint error and the NLP objective.
The stress set (``stress_set.py``), on which docs/retargeting.md reports, is not used
here (it is made of the same clips transformed: held out, not independent).

    python benchmarks/retarget_window.py          # table + benchmarks/retarget_window.json
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CLIPS = ("01_01", "86_01")
ROBOTS = ("qinglong", "unitree_g1")
WINDOWS = (150, 200, 300)
REPEATS = 2


def main() -> None:
    from benchmarks.retarget_bench import load_clip
    from stages.retarget.metrics import trajectory_metrics
    from stages.retarget.solve import retarget_nlp
    from stages.robot import load_robot

    clips = {c: load_clip(c, None) for c in CLIPS}
    robots = {r: load_robot(r) for r in ROBOTS}
    rows = []
    for rep in range(REPEATS):  # interleaved, so load changes hit every window length alike
        for win in WINDOWS:
            for c, m in clips.items():
                for rn, robot in robots.items():
                    res = retarget_nlp(m, robot, 30.0, window=win)
                    met = trajectory_metrics(
                        robot, res.qpos, 30.0, res.targets.positions_m, res.contact
                    )
                    rows.append({"rep": rep, "window": win, "clip": c, "robot": rn,
                                 "fps_cpu": res.qpos.shape[0] / res.seconds["cpu"],
                                 "converged": bool(res.converged), "kp": met["keypoint_err_mean_m"],
                                 "obj": res.objective, "its": sum(w.iterations for w in res.windows)})  # fmt: skip
                    print(rows[-1], flush=True)
    (ROOT / "benchmarks" / "retarget_window.json").write_text(json.dumps(rows, indent=1))
    print_table(rows)


def print_table(rows: list[dict]) -> None:
    print(
        "\n| clip | robot | window | cpu fps (median) | vs 300 | converged | kp err cm | objective |"
    )
    print("|---|---|---|---|---|---|---|---|")
    gain = {w: [] for w in WINDOWS}
    for c in CLIPS:
        for r in ROBOTS:
            mine = {
                w: [x for x in rows if x["clip"] == c and x["robot"] == r and x["window"] == w]
                for w in WINDOWS
            }
            ref = np.median([x["fps_cpu"] for x in mine[300]])
            for w in WINDOWS:
                fps = np.median([x["fps_cpu"] for x in mine[w]])
                gain[w].append(fps / ref)
                x = mine[w][0]
                print(f"| {c} | {r} | {w} | {fps:.0f} | {fps / ref:.2f} | {all(y['converged'] for y in mine[w])} |"
                      f" {100 * x['kp']:.2f} | {x['obj']:.1f} |")  # fmt: skip
    for w in WINDOWS:
        print(f"window {w}: geometric mean cpu fps vs 300: {np.exp(np.mean(np.log(gain[w]))):.2f}")


if __name__ == "__main__":
    if sys.argv[1:] == ["--table"]:  # the table of the stored run
        print_table(json.loads((ROOT / "benchmarks" / "retarget_window.json").read_text()))
    else:
        main()
