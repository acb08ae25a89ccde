# The unit of every metric key the report shows (docs/metrics.md defines the keys).
# Lookup: the exact key, then the longest matching suffix; a nested key (a.b) takes the unit
# of its last part, else of its parent (tracking_rmse_per_joint_rad.J_knee -> rad).
# "" means: a name or a flag, no unit. A number whose key matches nothing is shown with "?".
keys:
  frames: frames
  trajectory_frames: frames
  trajectory_fps: frames/s
  fps_solved: frames/s
  windows: count
  solver_iterations: count
  window_iterations: count
  window_frames: frames
  window_status: ""
  window_retries: ""
  solver_status: ""
  velocity_ratio: × bound
  post_lift_frames: frames
  post_clip_values: count
  objective: ""
  limit_violations: count
  velocity_violations: count
  stance_phases: count
  n_steps: count
  self_collision_contacts_max: contacts
  max_joint_speed_ratio: × limit
  torque_ratio_max: × limit
  torque_ratio_p95: × limit
  torque_ratio_max_per_joint: × limit
  jerk_mean: rad/s³
  seconds: s
  realtime_factor: × real time
  realtime_factor_cpu: × real time
  transition_accel_ratio_max: × reference
  transition_accel_ratio_raw_max: × reference
  transition_speed_ratio_max: × reference
  source_accel_ratio: × reference
  speed_ratio: × reference
  accel_ratio: × reference
  accel_ratio_raw: × reference
  reference_accel_p99_median: rad/s²
  threshold: (graph cost)
  fps: frames/s
  n_nodes: count
  n_nodes_kept: count
  n_edges: count
  n_edges_kept: count
  n_candidate_transitions: count
  threshold_quantile: (quantile)
  join_quantile: (quantile)
  quantile: (quantile)
  rough_windows_allowed: ""
  frame_accuracy: (fraction of labelled time)
  points: points
  foot_lift_ratio: × human
  foot_height_corr: (Pearson r)
  mu: (friction coefficient)
  friction_use_mean: × μ
  friction_use_p95: × μ
  friction_use_max: × μ
  post_clip_joints: rad
  precision: ""
  recall: ""
  A: count
  Q: count
  M: count
  converged: ""
  passed: ""
  fell: ""
  base_known: ""
  stopped_on_fall: ""
  gains_raised_kp: N·m/rad
  kp: N·m/rad
  kd: N·m·s/rad
  mjcf_actuators: count
  n_frames: frames
  n_transitions: count
  used_columns: count
  cost: (graph cost)
  wbc_qp_failed_steps: steps
  wbc_step_us_mean: µs
  wbc_weights: (task weight)
suffixes:
  _m: m
  _mm: mm
  _m_s: m/s
  _m_s2: m/s²
  _rad: rad
  _rad_s: rad/s
  _deg: deg
  _s: s
  _seconds: s
  _ms: ms
  _hz: Hz
  _pct: "%"
  _n: N
  _nm: N·m
  _kg: kg
  _kg_m2: kg·m²
  _m3: m³
  _n_m: N/m
  _n_s_m: N·s/m
  _nm_rad: N·m/rad
  _nm_s_rad: N·m·s/rad
  _bw: × body weight
  _weight_ratio: × body weight
  _frames: frames
  _count: count
  _points: points
