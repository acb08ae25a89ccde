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


#: The backends that take each ``dynamics`` constraint family (retarget param ``dynamics``).
DYNAMICS_BACKENDS: dict[str, tuple[str, ...]] = {
    "none": BACKENDS,
    "zmp": ("banded", "ipopt"),
    "centroidal": (),  # not built yet (docs/retargeting.md, "Dynamics in the NLP")
}


def unsupported(dynamics: str, solver: str) -> str | None:
    """Why ``solver`` cannot run ``dynamics`` (one line), or None when it can."""
    ok = DYNAMICS_BACKENDS.get(dynamics)
    if ok is None:
        return f"dynamics {dynamics!r}: use one of {', '.join(DYNAMICS_BACKENDS)}"
    if not ok:
        return f"dynamics: {dynamics} is not implemented on any solver yet; use dynamics: zmp"
    if solver not in ok:
        return f"dynamics: {dynamics} runs on solver {' or '.join(ok)}, not {solver}"
    return None


def make_backend(
    name: str,
    fm: FrameModel,
    robot: Any,
    options: dict[str, Any] | None = None,
    dynamics: Any = None,
) -> Backend:
    """The backend called ``name`` for the robot whose (compiled) frame model is ``fm``;
    ``options`` are the solver's own options (IPOPT's ``ipopt.*``, fatrop's names);
    ``dynamics`` the ``zmp_banded.DynamicsModel`` of ``dynamics: zmp``
    (``DYNAMICS_BACKENDS``)."""
    if dynamics is not None and (why := unsupported(dynamics.mode, name)):
        raise ValueError(why)
    if name == "banded":
        from stages.retarget.solver.banded import Banded
        from stages.retarget.solver.zmp_banded import ZmpFamily

        return Banded(fm, families=() if dynamics is None else (ZmpFamily(dynamics),))
    if name == "ipopt":
        from stages.retarget.solver.ipopt import Ipopt

        zm = None
        if dynamics is not None:
            from stages.retarget.solver.zmp import build_zmp_model

            zm = build_zmp_model(robot, dynamics.body.fps, dynamics.body.margin_m)
        return Ipopt(fm, options, zm)
    if name == "fatrop":
        from stages.retarget.frame_model import frame_model
        from stages.retarget.solver.fatrop import Fatrop

        return Fatrop(frame_model(robot), options)  # CasADi differentiates the SX model
    raise ValueError(f"solver {name!r}: use one of {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "DYNAMICS_BACKENDS", "Backend", "Problem", "Window", "WindowInfo",
           "WindowStats", "Windowing", "make_backend", "solve", "unsupported"]  # fmt: skip
