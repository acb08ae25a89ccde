"""The retarget benchmark's CPU budget: a solve past its budget is stopped and recorded."""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from retarget_bench import _with_cpu_budget  # noqa: E402


def _spin() -> int:
    while True:
        time.process_time()


def test_cpu_budget_stops_a_long_solve_and_passes_a_short_one_through() -> None:
    tic = time.perf_counter()
    assert _with_cpu_budget(_spin, 1.0) is None  # killed by SIGXCPU at 1 CPU-second
    assert time.perf_counter() - tic < 60.0
    assert _with_cpu_budget(lambda: {"frames": 31}, 5.0) == {"frames": 31}
