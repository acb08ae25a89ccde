# yaml-language-server: $schema=pipeline.schema.json
# The default pipeline: the shipped real data through every stage, on both robots.
#   runner run pipeline.yaml          -> outputs/<stage>/<item>/ and outputs/report/index.html
# Each stage's params are documented in docs/ (one page per stage family).
datasets:
  clips: {path: datasets/cmu/bvh}                         # CMU BVH (cgspeed conversions, 120 fps)
  labelled: {path: "datasets/cmu/asf_amc/*.amc"}          # CMU ASF/AMC with segmentation ground truth
  openloong: {path: "datasets/loong_retarget/goose-step/*.bvh"}  # OpenLoong's own retargeting sample
  bandai: {path: "datasets/bandai/*.bvh"}                 # Bandai Namco arm wave (CC BY-NC 4.0)

stages:
  # --- ingest: every format into one motion artifact (metres, Z up, X forward) ---
  ingest: {uses: ingest, input: clips, params: {drop_tpose: true}}
  ingest_openloong: {uses: ingest, input: openloong, params: {drop_tpose: true}}
  ingest_bandai: {uses: ingest, input: bandai}
  ingest_amc:   # 13_30 has no ASF of its own; 86.asf has the same DOF layout (datasets/cmu/README.md)
    {uses: ingest, input: labelled, params: {asf: datasets/cmu/asf_amc/86.asf}}

  # --- features and behaviour segmentation, scored against the labels ---
  features: {uses: features, input: ingest_amc}
  segment:
    uses: segment
    input: features
    # defaults: chi2 threshold (quantile 0.9999), 2 s window, 1 s first model (docs/segmentation.md)
    params: {labels: datasets/cmu/labels.csv}
  segment_baseline:   # Barbič-style raw-quaternion baseline, same detector, for comparison
    uses: segment
    input: features
    params: {features: quaternion, labels: datasets/cmu/labels.csv}
  score: {uses: score_segments, input: segment}
  score_baseline: {uses: score_segments, input: segment_baseline, params: {name: scores_baseline}}

  # --- synthesis: a 20 s random walk through the motion graph of the segments ---
  synthesize:
    uses: synthesize
    input: ingest_amc
    side_inputs: {segments: segment}
    params: {mode: random, seconds: 20, seed: 7, labels: datasets/cmu/labels.csv}

  # --- retargeting onto both robots (whole-trajectory NLP) ---
  retarget:   # Qinglong, the seed's robot
    uses: retarget
    input: [ingest, ingest_openloong, ingest_bandai, synthesize]
    params: {robot: qinglong, fps: 30, self_collision: true}   # arms kept 1 cm off the body (5 mm two joints apart)
  retarget_g1:
    uses: retarget
    input: [ingest, ingest_openloong, ingest_bandai, synthesize]
    params: {robot: unitree_g1, fps: 30, self_collision: true}

  # --- keyframe design: the seed's arm wave, Bezier-interpolated ---
  keyframes: {uses: keyframes, params: {file: datasets/keyframes/arm_wave_qinglong.yaml}}

  # --- contact-consistent inverse dynamics: is each motion physically possible? ---
  dynamics: {uses: dynamics, input: retarget}
  dynamics_g1: {uses: dynamics, input: retarget_g1}
  dynamics_keyframes: {uses: dynamics, input: keyframes}

  # --- physics validation in MuJoCo (free floating base) ---
  # free base: does the robot stay up? videos for the synthesised sequence and the OpenLoong sample
  # (the whole-body controller balances; docs/validation.md, "Whole-body controller")
  validate:   # Qinglong
    uses: validate
    input: retarget
    params: {mode: free, controller: wbc, render: [synth, goose-step184_Skeleton0], video_fps: 15}
  validate_g1:
    uses: validate
    input: retarget_g1
    params: {mode: free, controller: wbc, render: [synth, goose-step184_Skeleton0], video_fps: 15}
  # assisted base: how much help (residual force) each motion needs
  assist: {uses: validate, input: retarget, params: {mode: assisted}}
  assist_g1: {uses: validate, input: retarget_g1, params: {mode: assisted}}
  validate_keyframes: {uses: validate, input: keyframes, params: {mode: free, controller: wbc, render: true, video_fps: 15}}
  # kinematic pictures (no physics) for the report's clips that have no validation video
  preview: {uses: preview, input: retarget}
  preview_g1: {uses: preview, input: retarget_g1}

  # --- exports for ROS tools and Foxglove ---
  mcap_qinglong: {uses: export_mcap, input: retarget}
  mcap_g1: {uses: export_mcap, input: retarget_g1}
  rosbag_qinglong: {uses: export_rosbag, input: retarget}
  rosbag_g1: {uses: export_rosbag, input: retarget_g1}

  # --- the robot models: reachable workspace of each limb (seed 2.7) ---
  workspace_qinglong: {uses: workspace, params: {robot: qinglong}}
  workspace_g1:   # G1 samples 6 arm joints: 20 degree steps keep it to seconds (15: 28 M points)
    {uses: workspace, params: {robot: unitree_g1, step_deg: 20}}
