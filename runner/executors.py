"""Where tasks run: in the driver, in a local process pool, or on a Dask cluster.

Each executor only supplies ``submit`` and ``wait``; the scheduling loop is shared
(scheduler.py), so the three give the same keys and bytes.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import signal
from typing import Any

from runner.errors import RunnerError
from runner.threads import pin_thread_env
from runner.worker import TaskResult, TaskSpec, execute

POLL_S = 0.2


class SerialExecutor:
    """Runs each task in the driver process as it is submitted."""

    name = "serial"
    slots = 1

    def submit(self, spec: TaskSpec) -> cf.Future:
        future: cf.Future = cf.Future()
        future.set_result(execute(spec))
        return future

    def wait(self, handles: list[Any]) -> list[Any]:
        return [h for h in handles if h.done()]

    def result(self, handle: Any) -> TaskResult:
        return handle.result()

    def shutdown(self, cancel: bool = False) -> None:
        """Nothing to stop."""


class ProcessExecutor(SerialExecutor):
    """A pool of worker processes on this machine (``--jobs N``)."""

    name = "process"

    def __init__(self, jobs: int) -> None:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["runner.worker"])
        pin_thread_env()  # inherited by the workers: one BLAS thread per task
        self.slots = jobs
        self.pool = cf.ProcessPoolExecutor(
            max_workers=jobs, mp_context=context, initializer=_ignore_sigint
        )

    def submit(self, spec: TaskSpec) -> cf.Future:
        return self.pool.submit(execute, spec)

    def wait(self, handles: list[Any]) -> list[Any]:
        done, _ = cf.wait(handles, timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def result(self, handle: Any) -> TaskResult:
        try:
            return handle.result()
        except cf.process.BrokenProcessPool as exc:
            raise RunnerError(f"a worker process died ({exc}); rerun to redo its task") from None

    def shutdown(self, cancel: bool = False) -> None:
        """Stop the pool; on Ctrl-C (``cancel``) the running workers are terminated."""
        if cancel:
            workers = list((self.pool._processes or {}).values())
            for proc in workers:
                proc.terminate()
            for proc in workers:
                proc.join(timeout=10)
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the driver, which stops them and keeps what finished."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class DaskExecutor(SerialExecutor):
    """Tasks on a Dask cluster: an existing one (``--dask-address``) or a local one.

    Workers must see the cache folder and the inputs at the same paths (a shared
    filesystem), because they publish entries into the cache themselves.
    """

    name = "dask"

    def __init__(self, jobs: int, address: str | None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise RunnerError(
                "--executor dask needs dask[distributed]: pip install 'dask[distributed]'"
            ) from None
        self._cluster = None
        if address:
            try:
                self.client = Client(address, timeout="10s")
            except OSError as exc:
                raise RunnerError(f"--dask-address {address}: cannot connect ({exc})") from None
        else:
            pin_thread_env()  # inherited by the local workers
            self._cluster = LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.client = Client(self._cluster)
        self.slots = max(1, sum(self.client.nthreads().values()))

    def submit(self, spec: TaskSpec) -> Any:
        return self.client.submit(execute, spec, pure=False, key=f"{spec.task_id}-{spec.key}")

    def wait(self, handles: list[Any]) -> list[Any]:
        from distributed import wait

        try:
            done, _ = wait(handles, timeout=POLL_S, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        return list(done)

    def result(self, handle: Any) -> TaskResult:
        return handle.result()

    def shutdown(self, cancel: bool = False) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind: str, jobs: int, dask_address: str | None) -> SerialExecutor:
    if kind == "serial" or (kind == "process" and jobs == 1):
        return SerialExecutor()
    if kind == "process":
        return ProcessExecutor(jobs)
    if kind == "dask":
        return DaskExecutor(jobs, dask_address)
    raise RunnerError(f"--executor {kind}: expected serial, process or dask")
