"""Every task sees one BLAS/OpenMP thread, whichever executor runs it (runner/threads.py).

The stage below reports the thread pools loaded in its process, including scipy's own
BLAS that it loads during the task. The runs start from an environment that asks for two
threads (as a fresh multi-core machine gives by default), which the engine must override.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from runner.threads import THREAD_VARS
from tests.runner.conftest import run_cli

pytest.importorskip("threadpoolctl")

PLUGIN = '''
import json
from pathlib import Path

from runner import Inputs, Stage


class ThreadReport(Stage):
    """Write the BLAS/OpenMP thread pools this task sees."""

    name = "thread_report"

    def run(self, inputs: Inputs, params, out_dir: Path) -> None:
        import numpy as np
        import scipy.linalg
        from threadpoolctl import threadpool_info

        a = np.random.default_rng(0).normal(size=(64, 64))
        scipy.linalg.solve(a @ a.T + np.eye(64), np.ones(64))
        pools = [{"api": i["internal_api"], "threads": i["num_threads"]} for i in threadpool_info()]
        (out_dir / "pools.json").write_text(json.dumps(pools))
'''

PIPELINE = """
plugins: [thread_report.py]
datasets:
  texts: {path: data}
stages:
  pools: {uses: thread_report, input: texts}
"""


@pytest.mark.parametrize("executor", ["serial", "process", "dask"])
def test_every_task_sees_one_blas_thread(tmp_path: Path, executor: str) -> None:
    if executor == "dask":
        pytest.importorskip("distributed")
    (tmp_path / "thread_report.py").write_text(PLUGIN)
    (tmp_path / "pipeline.yaml").write_text(PIPELINE)
    (tmp_path / "data").mkdir()
    for k in range(3):
        (tmp_path / "data" / f"t{k}.txt").write_text("x")
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    env.update(OMP_NUM_THREADS="2", OPENBLAS_NUM_THREADS="2")
    rc, summary, out = run_cli(
        tmp_path, "run", "pipeline.yaml", "--executor", executor, "--jobs", "2", env=env
    )
    assert rc == 0, out
    assert [t["status"] for t in summary["tasks"]] == ["ran"] * 3
    for k in range(3):
        pools = json.loads((tmp_path / f"outputs/pools/t{k}/pools.json").read_text())
        assert any(p["api"] in ("openblas", "mkl", "blis") for p in pools), pools
        assert all(p["threads"] == 1 for p in pools), (k, pools)
