# What the report's domain sections show (stages/report/). docs/metrics.md, "Verdicts", says
# why each threshold is what it is; tests/report/test_report_config.py keeps that table and this
# file equal. A new verdict column is one line under `verdicts:`.
#
# segment_score_stages: stage types writing scores.json (per-recording A/Q/M, precision, recall)
# synthesis_stages: stage types writing a synthesised motion with sources.csv

# trajectory_stages: stage types whose items are a clip on a robot (they write trajectory.npz);
#   each of them is a column, named by its robot. Every other stage downstream of one of them
#   (its `input`, followed upwards) adds its metrics to that column's cells.
# verdicts: one line per metric of a cell.
#   group      kinematic | physical: the two halves of a cell
#   stage      the stage type whose outputs/<stage>/<item>/metrics.json holds the key;
#              `trajectory` = the column's own trajectory stage
#   where      params the stage must have (e.g. {mode: free}); optional
#   key        the metrics.json key (a.b for nested keys)
#   good, bad  numbers: <= good is good, > bad is bad, between is warn (`higher: true` flips it);
#              booleans: the value that is good (`good: true`) or bad (`bad: true`)
#   label      short name in the legend and the hover box
#   no value   (stage not in the pipeline, key not written yet): the metric is left out of the cell
trajectory_stages: [retarget, retarget_mink, retarget_ccd, keyframes]
segment_score_stages: [score_segments]
synthesis_stages: [synthesize]
verdicts:
  - {group: kinematic, label: keypoint error, stage: trajectory, key: keypoint_err_mean_m, good: 0.03, bad: 0.06}
  - {group: kinematic, label: floor penetration, stage: trajectory, key: penetration_max_m, good: 0.01, bad: 0.03}
  - {group: kinematic, label: joint speed / limit, stage: trajectory, key: max_joint_speed_ratio, good: 1.0, bad: 1.2}
  - {group: kinematic, label: solver converged, stage: trajectory, key: converged, good: true}
  - {group: physical, label: passed, stage: validate, where: {mode: free}, key: passed, good: true}
  - {group: physical, label: fell (free base), stage: validate, where: {mode: free}, key: fell, bad: true}
  - {group: physical, label: survived, stage: validate, where: {mode: free}, key: survived_s}
  - {group: physical, label: fall time, stage: validate, where: {mode: free}, key: fall_time_s}
  - {group: physical, label: assist force / weight, stage: validate, where: {mode: assisted}, key: assist_force_mean_weight_ratio, good: 0.1, bad: 0.3}
  - {group: physical, label: residual force / weight, stage: dynamics, key: residual_force_mean_bw, good: 0.05, bad: 0.2}
