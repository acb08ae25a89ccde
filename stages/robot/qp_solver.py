"""proxsuite, loaded as its portable (SSE2) build: the same QP gives the same bits.

proxsuite's package picks its AVX-512 or AVX2 build when the CPU has them. The AVX2 build's
solutions depend, in their last bits (~1e-11 on the whole-body controller's QP), on where
the solver's buffers land in memory, so the same QP solved at two moments of one process
can differ. A simulation that closes its loop through the QP amplifies that into a
different verdict (a Qinglong arm wave passed or fell at 2.43 s depending on what the
worker ran before it). The portable build is bit-reproducible
(tests/test_validate_determinism.py) at ~15 % more controller time per step (one
measurement: 1.4 vs 1.2 ms).
"""

from __future__ import annotations

import sys
import types
from typing import Any

PORTABLE_BUILD = "proxsuite_pywrap"


def load_proxsuite() -> Any:
    """The ``proxsuite`` module, its portable build when this is its first import in the
    process (an earlier plain ``import proxsuite`` has fixed the build: see ``qp_build``)."""
    if "proxsuite" not in sys.modules:
        no_simd = types.ModuleType("proxsuite.instructionset")
        no_simd.has_AVX512F = no_simd.has_AVX2 = lambda: False  # type: ignore[attr-defined]
        sys.modules["proxsuite.instructionset"] = no_simd
        try:
            import proxsuite as module
        finally:
            del sys.modules["proxsuite.instructionset"]
        return module
    import proxsuite as module

    return module


def qp_build() -> str:
    """The proxsuite build in use: ``proxsuite_pywrap`` (portable, reproducible) or
    ``proxsuite_pywrap_avx2`` / ``_avx512`` (rounding depends on memory placement)."""
    sub = getattr(load_proxsuite(), "_submodule", None)
    return sub.__name__.rsplit(".", 1)[-1] if sub is not None else "unknown"
