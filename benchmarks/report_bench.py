"""Size and write time of the HTML report of a pipeline that has run.

    python benchmarks/report_bench.py [pipeline.yaml] [--repeat 5]

Prints the size of outputs/report/ by part (videos and pictures stay where the stages wrote
them and are counted separately, as the report links to them), of the `runner report --zip`
bundle (the report and every file it links to, compressed)
and the median wall time of `runner report` cold (robot meshes decimated, every clip's
player data written) and warm (nothing changed, what every `runner run` pays).
Writes outputs/benchmarks/report_bench.json (a copy of a run: benchmarks/report_bench.json).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from runner.report import write_bundle  # noqa: E402


def size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def linked_media(report: Path) -> int:
    """Bytes of the videos and pictures under outputs/ that the report's pages link to."""
    import re

    seen: set[Path] = set()
    for page in [report / "index.html", *(report / "clips").glob("*.html")]:
        for ref in re.findall(r"(?:src|href)='([^'#]+\.(?:mp4|png))'", page.read_text()):
            seen.add((page.parent / ref).resolve())
    return sum(p.stat().st_size for p in seen if p.is_file())


def timed_report(pipeline: Path) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "runner.cli", "report", str(pipeline)],
        check=True, capture_output=True, cwd=pipeline.parent,
    )  # fmt: skip
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pipeline", nargs="?", type=Path, default=ROOT / "pipeline.yaml")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    pipeline = args.pipeline.resolve()
    report = pipeline.parent / "outputs" / "report"
    if not (pipeline.parent / "outputs" / ".runner" / "last_run.json").is_file():
        sys.exit(f"{pipeline}: run it first (runner run {pipeline.name})")
    cold = []
    for _ in range(max(1, args.repeat // 2)):
        shutil.rmtree(report, ignore_errors=True)
        cold.append(timed_report(pipeline))
    warm = [timed_report(pipeline) for _ in range(args.repeat)]
    parts = {
        "total": size(report),
        "index.html": size(report / "index.html"),
        "clips/ (pages + player data)": size(report / "clips"),
        "assets/robots/ (meshes, shared)": size(report / "assets" / "robots"),
        "assets/vendor/ (three.js, uPlot, licences)": size(report / "assets" / "vendor"),
        "linked videos and pictures (in outputs/<stage>/)": linked_media(report),
    }
    with tempfile.TemporaryDirectory() as tmp:  # what `runner report --zip` writes
        bundle = Path(tmp) / "report.zip"
        write_bundle(report, pipeline.parent / "outputs", bundle)
        parts["runner report --zip (compressed)"] = bundle.stat().st_size
    clips = sorted((report / "clips").glob("*.html"))
    result = {
        "pipeline": str(pipeline.relative_to(ROOT) if pipeline.is_relative_to(ROOT) else pipeline),
        "clip_pages": len(clips),
        "bytes": parts,
        "report_seconds_cold_median": statistics.median(cold),
        "report_seconds_warm_median": statistics.median(warm),
        "cpus": os.cpu_count(),
    }
    print(f"report of {result['pipeline']}: {len(clips)} clip pages")
    print(f"{'part':52s} {'MB':>8s}")
    for name, b in parts.items():
        print(f"{name:52s} {b / 1e6:8.2f}")
    print(f"runner report: cold {result['report_seconds_cold_median']:.2f} s, warm "
          f"{result['report_seconds_warm_median']:.2f} s (medians)")  # fmt: skip
    out = ROOT / "outputs" / "benchmarks" / "report_bench.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
