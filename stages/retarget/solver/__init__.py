"""The whole-trajectory retargeting solver: one problem, one window loop, several backends.

* ``problem.py``: ``Problem`` (one clip: per-frame parameters, start guess, bounds,
  velocity limits, contacts) and ``Window`` (the slice one window NLP solves);
* ``warmstart.py``: the velocity-boxed per-frame IK every backend starts from;
* ``windows.py``: the window loop (``solve``) and its split over forked processes;
* backends, each solving one ``Window``: ``banded.py`` (augmented Lagrangian on the banded
  Gauss-Newton system) and ``ipopt.py`` (CasADi + IPOPT).
"""

from __future__ import annotations

from typing import Any

from stages.retarget.frame_model import FrameModel
from stages.retarget.solver.problem import Problem, Window, WindowInfo, WindowStats
from stages.retarget.solver.windows import Backend, Windowing, solve

#: Names of the backends (param ``solver`` of the retarget stage).
BACKENDS: tuple[str, ...] = ("banded", "ipopt")


def make_backend(name: str, fm: FrameModel, options: dict[str, Any] | None = None) -> Backend:
    """The backend called ``name``; ``options`` are IPOPT options for ``ipopt``."""
    if name == "banded":
        from stages.retarget.solver.banded import Banded

        return Banded(fm)
    if name == "ipopt":
        from stages.retarget.solver.ipopt import Ipopt

        return Ipopt(fm, options)
    raise ValueError(f"solver {name!r}: use one of {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "Backend", "Problem", "Window", "WindowInfo", "WindowStats", "Windowing",
           "make_backend", "solve"]  # fmt: skip
