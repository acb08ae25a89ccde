"""Batch throughput: every shipped clip x both robots (ingest + retarget), run serially, with a
local process pool and on a local Dask cluster; checks that all three give the same
trajectories byte for byte and prints clips/minute and output frames/second.

    python benchmarks/batch_bench.py [--jobs 2] [--end-s SECONDS]

Writes outputs/benchmarks/batch_bench.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def pipeline(end_s: float | None) -> str:
    trim = f", end_s: {end_s}" if end_s else ""
    return f"""
datasets:
  clips: {{path: "{ROOT}/datasets/cmu/bvh"}}
  openloong: {{path: "{ROOT}/datasets/loong_retarget/goose-step/*.bvh"}}
  bandai: {{path: "{ROOT}/datasets/bandai/*.bvh"}}
stages:
  ingest: {{uses: ingest, input: [clips, openloong], params: {{drop_tpose: true{trim}}}}}
  ingest_bandai: {{uses: ingest, input: bandai{", params: {" + trim[2:] + "}" if trim else ""}}}
  qinglong: {{uses: retarget, input: [ingest, ingest_bandai], params: {{robot: qinglong}}}}
  g1: {{uses: retarget, input: [ingest, ingest_bandai], params: {{robot: unitree_g1}}}}
"""


def run(folder: Path, text: str, *args: str) -> tuple[float, dict]:
    folder.mkdir(parents=True)
    (folder / "pipeline.yaml").write_text(text)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "runner.cli", "run", "pipeline.yaml", "--summary-json", "s.json", *args],
                   cwd=folder, check=True, capture_output=True)
    return time.perf_counter() - start, json.loads((folder / "s.json").read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--end-s", type=float, default=None, help="trim every clip to this many seconds")
    ap.add_argument("--json", type=Path, default=ROOT / "outputs" / "benchmarks" / "batch_bench.json")
    args = ap.parse_args()
    text = pipeline(args.end_s)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        for name, extra in (("serial", ["--executor", "serial"]),
                            ("process", ["--executor", "process", "--jobs", str(args.jobs)]),
                            ("dask", ["--executor", "dask", "--jobs", str(args.jobs)])):
            wall, summary = run(base / name, text, *extra)
            trajs = sorted((base / name).glob("outputs/*/*/trajectory.npz"))
            frames = sum(int(np.load(p)["qpos"].shape[0]) for p in trajs)
            rows.append({"executor": name, "wall_s": wall, "tasks": len(summary["tasks"]),
                         "trajectories": len(trajs), "output_frames": frames,
                         "clips_per_min": 60 * len(trajs) / wall, "frames_per_s": frames / wall})
        ref = {p.relative_to(base / "serial"): p.read_bytes() for p in (base / "serial").glob("outputs/*/*/trajectory.npz")}
        for row in rows[1:]:
            folder = base / row["executor"]
            row["same_as_serial"] = all((folder / rel).read_bytes() == data for rel, data in ref.items())
        rows[0]["same_as_serial"] = True
    cols = ["executor", "wall_s", "trajectories", "output_frames", "clips_per_min", "frames_per_s", "same_as_serial"]
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(f"{r[c]:.2f}" if isinstance(r[c], float) else str(r[c]) for c in cols))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"rows": rows, "end_s": args.end_s, "jobs": args.jobs}, indent=2))
    return 0 if all(r["same_as_serial"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
