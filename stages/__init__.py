"""Built-in domain stages.

``BUILTIN`` maps each stage type name to ``"module:Class"``. The engine reads this table
to list and load built-in stages lazily, so that a pipeline imports only the stage
modules it uses. Add one line here when you add a built-in stage.

``REPORT`` lists the modules that add sections to the engine's HTML report
(``runner.report``: a module with ``sections(ctx)`` and ``unit(key)``).
"""

BUILTIN: dict[str, str] = {
    "workspace": "stages.robot.stage:WorkspaceStage",
    "ingest": "stages.ingest.stage:IngestStage",
    "features": "stages.features.stage:FeaturesStage",
    "segment": "stages.segment.stage:SegmentStage",
    "score_segments": "stages.score.stage:ScoreSegmentsStage",
    "segment_sweep": "stages.segment.sweep:SegmentSweepStage",
    "retarget": "stages.retarget.stage:RetargetStage",
    "retarget_mink": "stages.retarget.baselines:RetargetMinkStage",
    "retarget_ccd": "stages.retarget.baselines:RetargetCcdStage",
    "synthesize": "stages.synthesis.stage:SynthesizeStage",
    "keyframes": "stages.keyframes.stage:KeyframesStage",
    "validate": "stages.validate.stage:ValidateStage",
    "preview": "stages.validate.preview:PreviewStage",
    "dynamics": "stages.dynamics.stage:DynamicsStage",
    "export_mcap": "stages.export.stage:ExportMcapStage",
    "export_rosbag": "stages.export.stage:ExportRosbagStage",
    "export_motion_mcap": "stages.export.stage:ExportMotionMcapStage",
}

REPORT: list[str] = ["stages.report"]
