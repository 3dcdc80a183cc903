# monohazard default configuration (version 1). Every field is documented in
# monohazard/config.py and `monohazard cues` lists each cue's parameters.
version: 1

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

hazard:
  band_min: 0.05             # m above the floor: overhang height band
  band_max: 1.6
  max_range: 4.0             # m

odometry:
  sources:                   # fallback order
    - kind: external         # poses the robot already has (the input folder's groundtruth.txt)

cues:
  - name: depth_oracle       # needs depth/ in the input folder: the benchmark's upper bound
    enabled: true
    weight: {dropoff: 1.0, overhang: 1.0}
    params: {stride: 6}

  - name: cnn_depth          # an exported ONNX depth network (docs/CNN.md); needs params.model.path
    enabled: false
    weight: {dropoff: 1.0, overhang: 1.0}
    params: {every_n_frames: 6, stride: 4, model: {path: null, kind: inverse_relative, input_size: [256, 256]}}

  - name: expected_flow      # KLT flow vs. floor / room-model hypotheses under the known motion (docs/CUES.md)
    enabled: true
    weight: {dropoff: 1.0, overhang: 1.0}
    params: {baseline_frames: 8, sigma_px: 0.5, evidence_scale: 0.4}

  - name: epipolar_depth     # per-feature inverse-depth Kalman filters -> point sensor model (docs/CUES.md)
    enabled: true
    weight: {dropoff: 1.0, overhang: 1.0}
    params: {sigma_px: 0.7, converge_rel_sigma: 0.05}

output:
  frame_every: 0
  maps: true
