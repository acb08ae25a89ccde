"""One BLAS/OpenMP thread per task, whatever executor runs it.

A numerical library's result can depend on how many threads split its work (a BLAS sum
reduced in a different order rounds differently), so "the same keys and bytes whatever
executor ran" needs the same thread count in every task: the driver (serial executor),
a process-pool worker and a Dask worker alike. The engine fixes it at ``TASK_THREADS``:

* ``pin_thread_env`` sets the thread variables that BLAS and OpenMP libraries read when
  they are loaded; child processes (process pool, local Dask workers) inherit them;
* ``limit_task_threads``, called before every task, also sets the pools already loaded in
  this process to ``TASK_THREADS`` (threadpoolctl), e.g. a numpy imported before the
  variables were set, or a worker of an existing cluster started without them. That is
  done once per process (about a millisecond): pools loaded later read the variables.

Parallelism comes from running tasks side by side (``--jobs``), never from threads inside
one task, so N workers on N cores do not oversubscribe them.
"""

from __future__ import annotations

import os

TASK_THREADS = 1
THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)
_pools_limited = False  # the pools loaded before the first task of this process


def pin_thread_env() -> None:
    """Set every thread variable to ``TASK_THREADS`` for libraries loaded from now on."""
    for var in THREAD_VARS:
        os.environ[var] = str(TASK_THREADS)


def limit_task_threads() -> None:
    """Make the next task of this process run with ``TASK_THREADS`` BLAS/OpenMP threads."""
    global _pools_limited
    pin_thread_env()
    if not _pools_limited:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=TASK_THREADS)
        _pools_limited = True
