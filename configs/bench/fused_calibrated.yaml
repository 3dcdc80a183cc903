# configs/default.yaml (multibaseline_sweep default, 2026-12-15) with per-class cue weights fitted on TRAIN by
#   python3 -m monohazard calibrate --suite train --max-scenes 16 --jobs 1 --out /tmp/bench11/cal_train
# on train seeds 1000-1015 (15 scored: 1004 is a dim room whose every frame the input gate skips as too dark).
# Only 16 of the 64 train scenes: the full 64 did not fit the session's CPU budget (BENCHMARKS.md).
# Never fitted on validation. Disabled entries stay as in the default.
version: 1
input:
  format: null
  image_topic: null
  odometry: auto
  base_frame: base_link
  odom_frame: odom
camera:
  camera_info: auto
mounting:
  auto: true
  height: 1.0
  pitch_deg: 0.0
grid:
  mode: odom
  resolution: 0.05
  size: 12.0
  clamp_min: -2.0
  clamp_max: 3.5
  decay: 0.02
  smoothing_sigma: 0.7
  lethal_probability: 0.8
hazard:
  band_min: 0.05
  band_max: 1.6
  max_range: 4.0
odometry:
  sources:
  - kind: external
  - kind: vo
cues:
- cue: multibaseline_sweep
  weight:
    dropoff: 2.9253
    overhang: 0.3835
- cue: plane_sweep
  enabled: false
  weight:
    dropoff: 1.0
    overhang: 0.0
- cue: epipolar_depth
  weight:
    dropoff: 0.0
    overhang: 1.4841
- cue: expected_flow
  weight:
    dropoff: 0.6932
    overhang: 0.3349
- cue: flow_discontinuity
  weight:
    dropoff: 0.2874
    overhang: 0.6585
- cue: box_model
  enabled: false
  params:
    every_n_frames: 15
- cue: depth_oracle
  enabled: false
- cue: cnn_depth
  enabled: false
  params:
    every_n_frames: 6
    stride: 4
    model:
      path: null
      kind: inverse_relative
      input_size:
      - 256
      - 256
output:
  frame_every: 0
  maps: true
  checkpoint_every: 0
