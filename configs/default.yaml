# monohazard default configuration (version 1). Every field is documented in
# monohazard/config.py and `monohazard cues` lists each cue's parameters.
version: 1

input:                       # how INPUT is read; each field is overridden by its `monohazard run` flag
  format: null               # detected: folder, ros1 (.bag), ros2 (.db3/.mcap), video, euroc, kitti
  image_topic: null          # bags: null = the only Image/CompressedImage topic
  odometry: auto             # external poses: auto | topic (nav_msgs/Odometry) | tf (odom_frame -> base_frame) | none
  base_frame: base_link
  odom_frame: odom

camera:
  camera_info: auto          # the input folder's camera_info.yaml; or a path; or inline fx/fy/cx/cy/width/height

mounting:
  auto: true                 # the input folder's mounting.yaml when present, else the values below
  height: 1.0                # m, optical centre above the floor
  pitch_deg: 0.0             # downward tilt

grid:
  mode: odom                 # odom (rolling metric grid) | image (the paper's image-space grid)
  resolution: 0.05           # m
  size: 12.0                 # m, window side
  clamp_min: -2.0            # OctoMap's clamping
  clamp_max: 3.5
  decay: 0.02
  smoothing_sigma: 0.7       # cells
  lethal_probability: 0.8
  free_probability: 0.45     # free only at p <= 0.45 (log-odds -0.2); observed cells in (0.45, 0.5] are unknown
  free_margin: 0.1           # m; free within this of a lethal cell of the same layer is published unknown (docs/SAFETY.md 11)
  min_viewpoint_change: 0.01 # m; a frame that moved less (and turned < min_viewpoint_turn_deg) adds no evidence
  min_viewpoint_turn_deg: 0.5

hazard:
  band_min: 0.05             # m above the floor: overhang height band
  band_max: 1.6
  max_range: 4.0             # m

odometry:
  sources:                   # fallback order
    - kind: external         # poses the robot already has (groundtruth.txt, a bag's odometry or tf)
    - kind: vo               # GTSAM visual odometry when the input has no poses (or they have a gap)
  max_speed: 3.0             # m/s; faster steps are rejected as pose jumps, 10 in a row stop the run (car: 15)

cues:                        # every monocular cue but box_model on (docs/CUES.md); weights per cue and class
  # Overhang weights: only the flow discontinuity's (1.0). The sweep's overhang evidence (slope / standing /
  # see-through tests, session 4) is built but off: at 0.5 it added overhang R 0.05 at P 0.38 on train with
  # overhang false alarms +0.24 % (12 hazard-free rooms), and 1.6-2.2 % in the standard suite's cafe and open
  # rooms (stools, chairs); configs/bench/fused_sweep_overhang.yaml keeps it at 0.5 (BENCHMARKS.md top section).
  - cue: multibaseline_sweep  # keyframes by baseline, multi-baseline plane sweep, per-cell height filters: carries
    weight: {dropoff: 1.0, overhang: 0.0}  # the drop-off layer (chosen on train + standard, BENCHMARKS.md; planes to
    # -1.3 m and dim-texture thresholds are the cue's code defaults since session 3 round 2, chosen on train;
    # session 4: the fattened-floor fill over featureless lower levels and edge_fill 1.2 m, chosen on train)
  - cue: plane_sweep        # the single-pair dense sweep it replaced (train: worse on every drop-off figure)
    enabled: false
    weight: {dropoff: 1.0, overhang: 0.0}
  - cue: epipolar_depth     # per-feature inverse-depth Kalman filters -> point sensor model: off, it made the
    enabled: false           # default's drop-off false alarms (train, 14 scenes: 2.25 % with it at 0.3, 0.22 % at 0.1,
    weight: {dropoff: 0.0, overhang: 0.0}  # 0.06 % without; recall 0.39 / 0.33 / 0.31; BENCHMARKS.md session 3)
  - cue: expected_flow      # KLT flow vs. floor / room-model hypotheses under the known motion: off, the
    enabled: false           # fusion is as good or better without it and it cost ~10 ms/frame with its tracker
    weight: {dropoff: 0.3, overhang: 0.0}  # (train, 35 scenes: drop R 0.48/0.67 vs 0.47/0.64; BENCHMARKS.md session 3 top)
  - cue: flow_discontinuity # the first paper's cue, with its weaknesses fixed
    weight: {dropoff: 0.5, overhang: 1.0}
  - cue: box_model          # IDE-3D box model: its grid evidence is calibrated to 0 and nothing reads its layout
    enabled: false           # (docs/CUES.md: fused figures identical with and without it, ~8 % of the frame time)
    params: {every_n_frames: 15}
  - cue: depth_oracle       # ground-truth / RGB-D depth from the input folder: the benchmark's upper bound
    enabled: false
  - cue: cnn_depth          # an exported ONNX depth network (docs/CNN.md); needs params.model.path
    enabled: false
    params: {every_n_frames: 6, stride: 4, model: {path: null, kind: inverse_relative, input_size: [256, 256]}}

output:
  frame_every: 0
  maps: true
  checkpoint_every: 0        # rewrite the maps and run.json every N frames (bounds what a kill -9 loses; docs/SAFETY.md)
