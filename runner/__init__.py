"""The pipeline engine: stage contract, spec, DAG, cache, executors and CLI.

It knows nothing about motion; domain stages live in ``stages/`` and ``plugins/``.
"""

from runner.errors import RunnerError, SpecError, StageError
from runner.stage import Inputs, NoParams, ParamProblem, Params, Stage, stage

__all__ = [
    "Inputs",
    "NoParams",
    "ParamProblem",
    "Params",
    "RunnerError",
    "SpecError",
    "Stage",
    "StageError",
    "stage",
]
