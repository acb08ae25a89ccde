"""Retargeting: human motion onto a robot (docs/retargeting.md).

``stage.RetargetStage`` (type ``retarget``) is the whole-trajectory retargeter (the NLP
and its solver backends: ``solver/``); ``solve.retarget_nlp`` is its entry point for
scripts and benchmarks.
Heavy libraries are imported by the submodules, not here.
"""
