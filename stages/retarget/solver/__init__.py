"""The whole-trajectory retargeting solver: one problem, one window loop, several backends.

* ``problem.py``: ``Problem`` (one clip: per-frame parameters, start guess, bounds,
  velocity limits, contacts) and ``Window`` (the slice one window NLP solves);
* ``warmstart.py``: the velocity-boxed per-frame IK every backend starts from;
* ``windows.py``: the window loop (``solve``) and its split over forked processes;
* ``constraints.py``: the constraint families and their violation measures, by which
  every backend's result is judged;
* backends, each solving one ``Window``: ``banded.py`` (augmented Lagrangian on the banded
  Gauss-Newton system), ``fatrop.py`` (the same NLP as an optimal-control problem for
  fatrop) and ``ipopt.py`` (CasADi + IPOPT).
"""

from __future__ import annotations

from typing import Any

from stages.retarget.frame_model import FrameModel
from stages.retarget.solver.problem import Problem, Window, WindowInfo, WindowStats
from stages.retarget.solver.windows import Backend, Windowing, solve

#: Names of the backends (param ``solver`` of the retarget stage).
BACKENDS: tuple[str, ...] = ("banded", "fatrop", "ipopt")


#: The backends that take the ``zmp`` constraint family (``dynamics: zmp``).
ZMP_BACKENDS: tuple[str, ...] = ("ipopt",)


def make_backend(
    name: str, fm: FrameModel, robot: Any, options: dict[str, Any] | None = None, zm: Any = None
) -> Backend:
    """The backend called ``name`` for the robot whose (compiled) frame model is ``fm``;
    ``options`` are the solver's own options (IPOPT's ``ipopt.*``, fatrop's names); ``zm``
    the ``zmp.ZmpModel`` when the zmp family is on (``ZMP_BACKENDS`` only)."""
    if zm is not None and name not in ZMP_BACKENDS:
        raise ValueError(
            f"solver {name!r} has no zmp constraint family; use solver: {ZMP_BACKENDS[0]}"
        )
    if name == "banded":
        from stages.retarget.solver.banded import Banded

        return Banded(fm)
    if name == "ipopt":
        from stages.retarget.solver.ipopt import Ipopt

        return Ipopt(fm, options, zm)
    if name == "fatrop":
        from stages.retarget.frame_model import frame_model
        from stages.retarget.solver.fatrop import Fatrop

        return Fatrop(frame_model(robot), options)  # CasADi differentiates the SX model
    raise ValueError(f"solver {name!r}: use one of {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "ZMP_BACKENDS", "Backend", "Problem", "Window", "WindowInfo", "WindowStats", "Windowing",
           "make_backend", "solve"]  # fmt: skip
